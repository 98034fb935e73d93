// The learning curve: the networks being trained, scored on a held-out test
// list (eval-depth's protocol) and odometry sequence (eval-pose's 5-frame ATE)
// every eval.every steps, with the same code as the eval commands.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "sfmlearner/io/visualize.h"
#include "sfmlearner/metrics/metrics.h"
#include "sfmlearner/train/trainer.h"

namespace sfm {

struct HeldOutPoint {
  int64_t step = -1;  // -1: not evaluated yet
  bool has_depth = false, has_pose = false;
  eval::DepthMetrics depth;
  eval::AteStats ate;
  int64_t negative_scale = 0;  // moving snippets whose fitted scale is negative
};

struct HeldOutBaselines {
  bool has_depth = false, has_pose = false;
  eval::DepthMetrics mean_depth;   // the mean ground-truth depth map of eval.train_files
  eval::AteStats mean_odometry;    // the mean snippet of the sequence's ground truth
};

// Scores the trainer's networks now (eval mode; nothing trained, no RNG drawn).
// The depth baseline is computed when `baselines` lacks it.
HeldOutPoint evaluate_held_out(Trainer& trainer, HeldOutBaselines& baselines);

// The rows of a heldout.csv (steps, abs_rel and ATE; -1 where not
// evaluated); none when the file is absent.
std::vector<LearningCurvePoint> read_learning_curve(const std::filesystem::path& csv);

// Every eval.every steps, at step 0 of a fresh run and at the last step:
// heldout.csv (one row per evaluation), heldout_baselines.json and
// learning_curve.png (the curve so far, each baseline a dashed line) in
// train.out_dir; `latest` for the log hook (metrics.csv, metrics.jsonl, TensorBoard).
class HeldOutHook : public Hook {
 public:
  explicit HeldOutHook(bool write_files) : write_files_(write_files) {}
  void before_train(Trainer& t) override;
  void after_step(Trainer& t, const StepResult& r, const Batch& batch) override;
  const HeldOutPoint& latest() const { return latest_; }
  const HeldOutBaselines& baselines() const { return baselines_; }

 private:
  void run(Trainer& t);
  bool write_files_;
  HeldOutPoint latest_;
  HeldOutBaselines baselines_;
};

}  // namespace sfm
