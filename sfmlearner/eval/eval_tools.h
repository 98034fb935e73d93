// The eval-depth and eval-pose runs behind the command line (and the demo).
#pragma once

#include <map>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "losses/align.h"
#include "sfmlearner/metrics/metrics.h"

namespace sfm {
class DepthPredictor;
class PoseEstimator;
}  // namespace sfm

namespace sfm::eval {

// The metrics as JSON, one spelling for every file that writes them.
nlohmann::json depth_metrics_json(const DepthMetrics& m);

struct EvalDepthOptions {
  std::string kitti_dir;
  std::string test_files;
  std::string model;             // an exported depth.pt or a training checkpoint (the file tells which)
  std::string predictions;       // or an [N,H,W] .npy of depths, one per test line
  std::shared_ptr<DepthPredictor> network;  // or a network in memory (the trainer's learning curve)
  std::string train_files;       // optional: a list for the "train set mean" baseline
  std::string out_dir;           // predictions.npy, per_image.csv, summary.md, summary.tex
  std::string name = "ours";
  bool skip_missing = false;
  bool pictures = false;         // also out_dir/pictures/LLLL_<image>.png (LLLL: its line in test_files): image,
                                 // median-scaled prediction, ground truth
  bool post_process = false;     // Godard et al. (CVPR 2017): also predict the mirrored image, mirror it back and
                                 // blend the two disparities (each alone at its own 5 % border, the mean inside)
  DepthEvalOptions protocol;
};

struct EvalDepthResult {
  DepthMetrics mean;
  DepthMetrics baseline;  // train set mean (when train_files is given)
  bool has_baseline = false;
  int64_t images = 0;
  int64_t missing = 0;
  std::string table_markdown;
};

EvalDepthResult run_eval_depth(const EvalDepthOptions& options);

// Godard et al.'s post-processing of a [1,1,h,w] disparity with the disparity of the mirrored image (not yet
// mirrored back): the mean of the two, except at the left and right 5 % of the columns, where the prediction
// that saw those columns away from its image's edge is taken alone.
torch::Tensor post_process_disparity(const torch::Tensor& disp, const torch::Tensor& disp_of_mirrored);

struct EvalPoseOptions {
  std::string odometry_dir;      // holds sequences/NN and poses/NN.txt
  std::string sequence = "09";
  std::string model;             // an exported pose.pt or a training checkpoint (the file tells which)
  std::string predictions;       // or a folder of TUM snippet files (%06d.txt by first frame)
  std::shared_ptr<PoseEstimator> network;  // or a network in memory (the trainer's learning curve)
  std::string out_dir;
  std::string write_gt_snippets; // write the ground-truth snippets (TUM) here
  int seq_length = 5;
  std::string name = "ours";
  // refine.steps > 0: each snippet's motion is refined by direct photometric
  // alignment (losses/align.h) with the target's depth from a depth network:
  // depth_model (depth.pt or a checkpoint; default: model, when it is a
  // checkpoint) or depth_network (in memory). Intrinsics: the sequence's calib.txt (P2).
  losses::AlignOptions refine;
  std::string depth_model;
  std::shared_ptr<DepthPredictor> depth_network;
};

struct EvalPoseResult {
  AteStats ate;
  AteStats mean_odometry;
  int64_t negative_scale = 0;  // snippets whose least-squares scale came out negative (motion backwards)
  OdometryErrors odometry;  // the chained full trajectory (when predicted here)
  bool has_odometry = false;
  int64_t snippets = 0;
  std::string table_markdown;
};

EvalPoseResult run_eval_pose(const EvalPoseOptions& options);

}  // namespace sfm::eval
