#include "sfmlearner/train/heldout.h"

#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "sfmlearner/core/text_io.h"
#include "sfmlearner/deploy/predictor.h"
#include "sfmlearner/eval/eval_tools.h"

namespace sfm {

namespace fs = std::filesystem;

HeldOutPoint evaluate_held_out(Trainer& t, HeldOutBaselines& baselines) {
  const Config& c = t.config();
  HeldOutPoint p;
  p.step = t.step();
  if (!c.eval.test_files.empty()) {
    eval::EvalDepthOptions o;
    o.kitti_dir = c.eval.kitti_dir;
    o.test_files = c.eval.test_files;
    if (!baselines.has_depth) o.train_files = c.eval.train_files;
    o.network = std::make_shared<DepthPredictor>(t.disp_net(), c.data.height, c.data.width, t.device());
    const auto r = eval::run_eval_depth(o);
    p.has_depth = true;
    p.depth = r.mean;
    if (r.has_baseline) {
      baselines.has_depth = true;
      baselines.mean_depth = r.baseline;
    }
  }
  if (!c.eval.odometry_dir.empty()) {
    eval::EvalPoseOptions o;
    o.odometry_dir = c.eval.odometry_dir;
    o.sequence = c.eval.sequence;
    o.seq_length = static_cast<int>(c.data.seq_length);
    o.network = std::make_shared<PoseEstimator>(t.pose_net(), c.data.height, c.data.width, c.data.seq_length,
                                              c.model.rotation, t.device());
    const auto r = eval::run_eval_pose(o);
    p.has_pose = true;
    p.ate = r.ate;
    p.negative_scale = r.negative_scale;
    baselines.has_pose = true;
    baselines.mean_odometry = r.mean_odometry;
  }
  return p;
}

namespace {

constexpr const char* kHeader = "step,abs_rel,sq_rel,rmse,rmse_log,a1,a2,a3,ate,ate_std,negative_scale_snippets,depth_range\n";
constexpr const char* kTrainingWeightsCsv = "heldout_training_weights.csv";

}  // namespace

std::vector<LearningCurvePoint> read_learning_curve(const std::filesystem::path& csv) {
  std::vector<LearningCurvePoint> out;
  if (!fs::exists(csv)) return out;
  std::istringstream in(read_text_file(csv.string()));
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line.rfind("step", 0) == 0) continue;
    std::vector<std::string> f;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) f.push_back(cell);
    f.resize(11);
    LearningCurvePoint p;
    p.step = std::stoll(f[0]);
    if (!f[1].empty()) p.abs_rel = std::stod(f[1]);
    if (!f[8].empty()) p.ate = std::stod(f[8]);
    out.push_back(p);
  }
  return out;
}

void HeldOutHook::before_train(Trainer& t) {
  const auto& c = t.config();
  if (c.eval.every <= 0) return;
  const fs::path dir = c.train.out_dir;
  if (write_files_) {
    truncate_log((dir / "heldout.csv").string(), t.step());
    if (c.eval.training_weights) truncate_log((dir / kTrainingWeightsCsv).string(), t.step());
  }
  if (t.step() == 0) run(t);  // the curve starts at the untrained networks
}

void HeldOutHook::after_step(Trainer& t, const StepResult& r, const Batch&) {
  const auto& c = t.config();
  if (c.eval.every <= 0 || (r.step % c.eval.every != 0 && !r.last)) return;
  run(t);
}

namespace {

std::string describe(const HeldOutPoint& p, const HeldOutBaselines* baselines) {
  std::string line;
  char b[512];
  if (p.has_depth) {
    std::snprintf(b, sizeof(b), " depth abs_rel %.4f a1 %.3f range %.2f", p.depth.abs_rel, p.depth.a1, p.depth.range);
    line += b;
    if (baselines && baselines->has_depth) {
      std::snprintf(b, sizeof(b), " (mean depth %.4f / %.3f)", baselines->mean_depth.abs_rel,
                    baselines->mean_depth.a1);
      line += b;
    }
  }
  if (p.has_pose) {
    std::snprintf(b, sizeof(b), "%s pose ATE %.4f", p.has_depth ? "," : "", p.ate.mean);
    line += b;
    if (baselines) {
      std::snprintf(b, sizeof(b), " (mean odometry %.4f)", baselines->mean_odometry.mean);
      line += b;
    }
    if (p.negative_scale > 0) line += ", " + std::to_string(p.negative_scale) + " snippets backwards";
  }
  return line;
}

// One row of a heldout.csv (kHeader's columns), appended.
void append_row(const fs::path& csv, const HeldOutPoint& p) {
  const bool fresh = !fs::exists(csv) || fs::file_size(csv) == 0;
  std::ofstream out(csv, std::ios::app);
  if (fresh) out << kHeader;
  char b[64];
  auto num = [&](bool has, double v) -> std::string {
    if (!has) return "";
    std::snprintf(b, sizeof(b), "%.6g", v);
    return b;
  };
  const auto& d = p.depth;
  const bool hd = p.has_depth, hp = p.has_pose;
  out << p.step << "," << num(hd, d.abs_rel) << "," << num(hd, d.sq_rel) << "," << num(hd, d.rmse) << ","
      << num(hd, d.rmse_log) << "," << num(hd, d.a1) << "," << num(hd, d.a2) << "," << num(hd, d.a3) << ","
      << num(hp, p.ate.mean) << "," << num(hp, p.ate.std) << ","
      << (hp ? std::to_string(p.negative_scale) : std::string()) << "," << num(hd, d.range) << "\n";
  out.close();
  if (!out) spdlog::warn("{}: the held-out row of step {} was not written; training goes on", csv.string(), p.step);
}

}  // namespace

void HeldOutHook::run(Trainer& t) {
  const auto t0 = std::chrono::steady_clock::now();
  t.with_averaged_weights([&] { latest_ = evaluate_held_out(t, baselines_); });
  // Outside with_averaged_weights the networks hold the weights training steps.
  const bool raw = t.config().eval.training_weights;  // validate() requires an average with it
  HeldOutPoint training;
  if (raw) training = evaluate_held_out(t, baselines_);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  char b[64];
  std::snprintf(b, sizeof(b), " [%.1f s]", seconds);
  spdlog::info("step {}: held-out{}{}", latest_.step, describe(latest_, &baselines_), b);
  if (raw) spdlog::info("step {}: held-out, the training weights:{}", training.step, describe(training, nullptr));
  if (!write_files_) return;
  const fs::path dir = t.config().train.out_dir;
  const fs::path csv = dir / "heldout.csv";
  append_row(csv, latest_);
  if (raw) append_row(dir / kTrainingWeightsCsv, training);
  nlohmann::json j;
  const auto& m = baselines_.mean_depth;
  if (baselines_.has_depth) {
    j["mean_depth"] = eval::depth_metrics_json(m);
  }
  if (baselines_.has_pose) {
    j["mean_odometry"] = {{"ate_mean", baselines_.mean_odometry.mean}, {"ate_std", baselines_.mean_odometry.std}};
  }
  write_file_atomic((dir / "heldout_baselines.json").string(), j.dump(2) + "\n");
  // The picture is drawn from heldout.csv (and the training weights' csv), so a failure to draw it costs
  // nothing that is not on disk already: warn and train on (the step's
  // checkpoint comes after this hook).
  fs::path name = dir.lexically_normal();
  if (name.filename().empty()) name = name.parent_path();
  const fs::path picture = dir / "learning_curve.png";
  try {
    draw_learning_curve(read_learning_curve(csv), baselines_.has_depth ? m.abs_rel : 0,
                        baselines_.has_pose ? baselines_.mean_odometry.mean : 0, picture.string(),
                        "held-out learning curve, " + name.filename().string() + ", step " +
                            std::to_string(latest_.step),
                        static_cast<int>(t.config().data.seq_length),
                        raw ? read_learning_curve(dir / kTrainingWeightsCsv) : std::vector<LearningCurvePoint>{});
  } catch (const std::exception& e) {
    spdlog::warn("{}: the learning curve was not drawn ({}); training goes on", picture.string(), e.what());
  }
}

}  // namespace sfm
