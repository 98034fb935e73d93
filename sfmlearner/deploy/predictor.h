// The C++ API for users' own programs: depth from one image, motion from a
// snippet. Loads either a model written by `sfmlearner export` (depth.pt,
// pose.pt: TorchScript) or a training checkpoint (ckpt_<step>.pt, best.pt);
// which one is told from the file itself.
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <torch/torch.h>

#include <memory>
#include <string>
#include <vector>

#include "geometry/transforms.h"
#include "models/dispnet.h"
#include "models/posexpnet.h"

namespace sfm {

// BGR 8-bit image of any size -> [1,3,h,w] in [-1, 1] at the network's size (area resize).
torch::Tensor preprocess(const cv::Mat& bgr, int64_t height, int64_t width);

class DepthPredictor {
 public:
  // depth.pt from `sfmlearner export`, or a checkpoint from `sfmlearner train`.
  explicit DepthPredictor(const std::string& path, torch::Device device = torch::kCPU);
  // A network in memory (shared, not copied; the trainer's learning curve),
  // run at height x width in eval mode.
  DepthPredictor(models::DispNet net, int64_t height, int64_t width, torch::Device device = torch::kCPU);
  ~DepthPredictor();
  DepthPredictor(DepthPredictor&&) noexcept;

  // Depth (CV_32F, up to scale) at the input image's size: the network runs at
  // its training size and its depth is resized back bilinearly.
  cv::Mat predict(const cv::Mat& bgr);
  // Disparity at the network's size ([1,1,h,w] tensor).
  torch::Tensor disparity(const cv::Mat& bgr);
  int64_t height() const;
  int64_t width() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

class PoseEstimator {
 public:
  // pose.pt from `sfmlearner export`, or a checkpoint from `sfmlearner train`.
  explicit PoseEstimator(const std::string& path, torch::Device device = torch::kCPU);
  // A network in memory (shared, not copied), decoding rotations by `rotation`.
  PoseEstimator(models::PoseExpNet net, int64_t height, int64_t width, int64_t seq_length,
                geometry::RotationMode rotation, torch::Device device = torch::kCPU);
  ~PoseEstimator();
  PoseEstimator(PoseEstimator&&) noexcept;

  // frames: seq_length() BGR images in time order. Returns seq_length() 4x4
  // transforms src_from_tgt (target = the middle frame; its own is identity).
  std::vector<Eigen::Matrix4d> predict(const std::vector<cv::Mat>& frames);
  // Explainability masks [N,h,w] of the last predict() (undefined when the
  // model has none, or when set_compute_masks(false)).
  torch::Tensor last_masks() const;
  bool has_masks() const;
  void set_compute_masks(bool on);
  int64_t seq_length() const;
  int64_t height() const;
  int64_t width() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// A pose vector (tx, ty, tz, rx, ry, rz) as a 4x4 transform (Euler R = Rx Ry Rz,
// or the quaternion's vector part with the rotation mode the network was trained with).
Eigen::Matrix4d pose_vector_to_matrix(const float* v,
                                      geometry::RotationMode rotation = geometry::RotationMode::Euler);

}  // namespace sfm
