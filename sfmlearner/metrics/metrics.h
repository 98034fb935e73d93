// Evaluation protocols of the paper's tables (PROTOCOLS.md 6-8).
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include <string>
#include <vector>

#include "sfmlearner/io/kitti.h"

namespace sfm::eval {

// ---------------------------------------------------------------- depth --

struct DepthMetrics {
  double abs_rel = 0, sq_rel = 0, rmse = 0, rmse_log = 0, a1 = 0, a2 = 0, a3 = 0;
  int64_t pixels = 0;
  double scale = 1;  // the median-scaling factor applied
  // Slope of log(predicted) on log(true) depth over the scored pixels: 1 is
  // the true range (scale aside), below 1 a map pulled towards its mean, 0 a
  // constant. Not a protocol metric: what abs_rel does not show.
  double range = 0;
};

// Sums and means of per-image metrics (the protocols average over images).
void add_metrics(DepthMetrics& sum, const DepthMetrics& m);
void divide_metrics(DepthMetrics& m, double n);

struct DepthEvalOptions {
  double min_depth = 1e-3;
  double max_depth = 80;
  kitti::GtDepth gt = kitti::GtDepth::VeloX;
  // Default (PROTOCOLS.md, the PyTorch port): scale by the median ratio, then
  // clamp to [min_depth, max_depth]. The TensorFlow reference clamps first.
  bool clamp_before_scale = false;
  bool median_scaling = true;
  bool eigen_crop = true;  // false: every pixel (Make3D crops before scoring)
};

// The Eigen crop for an image of height x width: rows [0.40810811 H, 0.99189189 H),
// columns [0.03594771 W, 0.96405229 W), each bound truncated.
cv::Rect eigen_crop(int height, int width);

// gt, pred: CV_32F at the same size (pred already resized to gt's size).
// Returns false when no pixel is valid.
bool depth_metrics(const cv::Mat& gt, const cv::Mat& pred, const DepthEvalOptions& options, DepthMetrics& out);

// One line of an Eigen test list: date/drive/image_0X/data/frame.png.
struct TestImage {
  std::string line;
  std::string image;     // full path
  std::string velodyne;  // full path
  std::string date_dir;
  int cam = 2;
  int list_line = 0;  // line in the test list
};
// The lines of a test list resolved against a KITTI raw root (format checked,
// files not looked for).
std::vector<TestImage> parse_test_files(const std::string& kitti_dir, const std::string& list);
// Resolves a test list against a KITTI raw root. Missing images or scans are
// an error listing them unless skip_missing (then *missing counts them).
std::vector<TestImage> read_test_files(const std::string& kitti_dir, const std::string& list, bool skip_missing,
                                       int64_t* missing);

// Ground truth of one test image at its own size (calibration from its date folder).
cv::Mat ground_truth(const TestImage& t, kitti::GtDepth mode);

// Table-1 rows.
std::string metrics_header_markdown();
std::string metrics_row_markdown(const std::string& name, const DepthMetrics& m);
std::string metrics_row_latex(const std::string& name, const DepthMetrics& m);

// ----------------------------------------------------------------- pose --

// Positions-only ATE of one snippet (PROTOCOLS.md 8): first positions made to
// coincide, least-squares scale, sqrt(sum ||s p - g||^2) / N. The scale may
// come out negative (a motion predicted backwards still fits): *scale gets it.
double snippet_ate(const std::vector<Eigen::Vector3d>& gt, const std::vector<Eigen::Vector3d>& pred,
                   double* scale = nullptr);

// Every snippet of `length` frames of a trajectory, each with its first frame
// as the origin: first_from_k = inv(world_from_first) * world_from_k.
std::vector<std::vector<Eigen::Matrix4d>> snippets(const std::vector<Eigen::Matrix4d>& world_from_cam, int length);

// The "mean odometry" baseline: the mean snippet (positions per offset) of the ground truth.
std::vector<Eigen::Vector3d> mean_snippet_positions(const std::vector<std::vector<Eigen::Matrix4d>>& gt);

struct AteStats {
  double mean = 0, std = 0;
  int64_t count = 0;
};
AteStats ate_stats(const std::vector<double>& values);

// A snippet as the reference's TUM file: "time tx ty tz qx qy qz qw" per frame.
std::string tum_lines(const std::vector<Eigen::Matrix4d>& first_from_k, const std::vector<double>& times);
// Reads such a file back (first_from_k per line).
std::vector<Eigen::Matrix4d> read_tum(const std::string& path);

// KITTI devkit odometry errors over segments of 100..800 m (every 10th first
// frame), after aligning the prediction's scale to the ground truth.
struct OdometryErrors {
  double t_err_percent = 0;
  double r_err_deg_per_100m = 0;
  double ate_rmse = 0;  // after 7-DoF (Umeyama) alignment of the positions
  int64_t segments = 0;
  double scale = 1;
};
// Chains snippet predictions into a trajectory world_from_cam over `frames`
// frames: snippet s covers frames s .. s+L-1 as first_from_k (k = 0..L-1);
// each frame-to-frame step is taken from the snippet whose target (middle
// frame) is nearest the pair.
std::vector<Eigen::Matrix4d> chain_snippets(const std::vector<std::vector<Eigen::Matrix4d>>& snippets, size_t frames,
                                            int seq_length);

OdometryErrors odometry_errors(const std::vector<Eigen::Matrix4d>& gt, const std::vector<Eigen::Matrix4d>& pred);

}  // namespace sfm::eval
