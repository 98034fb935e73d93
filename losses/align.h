// Direct photometric alignment: refines the motion of each source by
// minimising the photometric error of warping it into the target with a fixed
// depth map (the objective of direct visual odometry, as DDVO uses it inside
// training: Wang et al., CVPR 2018). At test time it turns a depth network and
// a pose network's first guess into the motion that best explains the frames.
#pragma once

#include <torch/torch.h>

#include <vector>

namespace sfm::losses {

// What the alignment may change in each source's motion.
enum class AlignMotion {
  full,      // all six degrees of freedom
  rotation,  // the rotation alone; the translation stays as guessed
  // A vehicle's camera: the rotation and a signed distance travelled along the
  // optical axis turned half-way by that rotation (the chord of a
  // constant-curvature arc, the non-holonomic model of Scaramuzza et al., ICCV
  // 2009). A turn then moves the camera sideways as it must, and a depth error
  // cannot trade a yaw for a lateral slide.
  vehicle,
};

struct AlignOptions {
  int64_t steps = 0;          // Adam iterations per pyramid level (0: off)
  int64_t levels = 3;         // coarse to fine: 1/2^(levels-1) of the size, ..., full size
  double lr = 1e-3;           // Adam's step on the correction (depth-median units and radians)
  double ssim_weight = 0.85;  // the photometric error as the loss takes it (0: L1)
  AlignMotion motion = AlignMotion::full;
  // The frame offsets of the N sources from the target (-2, -1, 1, 2 for a
  // 5-frame snippet). Given, the vehicle model moves the snippet's sources
  // together at one speed (the source k frames away k times one frame's
  // distance), each with its own rotation, and judges them all on the pixels
  // that every one of them sees. (Fitting each distance, or an acceleration,
  // lets the depth's errors into the speeds: docs/EXPERIMENTS.md.)
  std::vector<double> offsets;
  bool search = true;         // first the best of a grid of translation scales and yaws (coarsest level)
};

// target [B,3,H,W] and sources [B,N,3,H,W] in [-1, 1]; depth [B,1,H,W] the
// target's; K [B,3,3] at H x W; src_from_tgt [B,N,4,4] the first guess.
// Returns the refined [B,N,4,4] = correction * guess, the correction (t, Euler
// angles) fitted per source to the error averaged over the pixels that source
// sees. The yaw grid turns about the camera's y axis (a vehicle's turn). The
// problems are independent: snippets may be batched freely.
torch::Tensor align_poses(const torch::Tensor& target, const torch::Tensor& sources, const torch::Tensor& depth,
                          const torch::Tensor& K, const torch::Tensor& src_from_tgt, const AlignOptions& options);

}  // namespace sfm::losses
