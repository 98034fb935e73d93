// Pictures of tensors: images, colour-mapped disparities, masks.
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <torch/torch.h>

#include <string>
#include <vector>

namespace sfm {

// [3,H,W] in [-1, 1] (RGB) -> 8-bit BGR.
cv::Mat image_to_mat(const torch::Tensor& image);
// [H,W] or [1,H,W] disparity -> magma colour map, normalised by its 95th
// percentile as the reference visualises it (8-bit BGR).
cv::Mat colorize_disparity(const torch::Tensor& disparity);
// One test frame as eval-depth --pictures draws it: the image (8-bit BGR) over
// the predicted depth (CV_32F, any size, already median-scaled) over the
// ground truth (CV_32F at the image's size, 0 where there is none: sparse
// velodyne points are drawn as 3 x 3 dots), both as inverse depth in one magma
// scale, so equal colours are equal depths: white-yellow is min_depth or
// nearer, black is far or no ground truth.
cv::Mat depth_comparison(const cv::Mat& image, const cv::Mat& pred_depth, const cv::Mat& gt_depth,
                         double min_depth = 3.0);
// [H,W] or [1,H,W] in [0, 1] -> 8-bit gray.
cv::Mat mask_to_mat(const torch::Tensor& mask);
// Top view (x right, z forward) of a predicted trajectory (red, its positions
// times `scale`) over the ground truth (green; may be empty), both relative to
// their first pose, with equal axes fitted to the paths, written as a PNG.
void draw_trajectory(const std::vector<Eigen::Matrix4d>& gt, const std::vector<Eigen::Matrix4d>& pred,
                     double scale, const std::string& path, const std::string& title = "");

struct LearningCurvePoint {
  int64_t step = 0;
  double abs_rel = -1;  // < 0: not evaluated
  double ate = -1;
};
// Held-out depth abs_rel and pose ATE (over snippets of pose_frames frames)
// against steps, each baseline (> 0) a dashed line, written as a PNG.
// `training_weights` (eval.training_weights: the raw weights of an averaged
// run), where given, is drawn as a thin line in kSecondCurve beside `points`.
inline const cv::Scalar kSecondCurve(0, 150, 240);  // BGR: orange
void draw_learning_curve(const std::vector<LearningCurvePoint>& points, double depth_baseline, double pose_baseline,
                         const std::string& path, const std::string& title = "", int pose_frames = 5,
                         const std::vector<LearningCurvePoint>& training_weights = {});

}  // namespace sfm
