// Projection between pixels and camera space, and differentiable inverse
// warping of a source image into the target view:
//   p_s ~ K * src_from_tgt * (D_t(p_t) * K^-1 * p_t)
#pragma once

#include <torch/torch.h>

#include "geometry/transforms.h"

namespace sfm::geometry {

enum class Padding { Zeros, Border };

// Homogeneous pixel coordinates (u, v, 1) of an H x W image, u along the width.
// -> [1,3,H,W]. Callers that warp repeatedly at one size may keep it.
torch::Tensor pixel_grid(int64_t height, int64_t width, const torch::TensorOptions& options);

// Back-projects every pixel of `depth` to camera space.
// depth [B,1,H,W], K_inv [B,3,3] -> points [B,3,H,W]
torch::Tensor pixel_to_camera(const torch::Tensor& depth, const torch::Tensor& K_inv);

struct Projection {
  torch::Tensor pixels;  // [B,2,H,W] (u, v) in the destination image
  torch::Tensor depth;   // [B,1,H,W] z in the destination camera (not clamped)
};

// Projects camera points with a 3x4 projection matrix (K * [R|t]).
// points [B,3,H,W], projection [B,3,4] -> Projection
Projection camera_to_pixel(const torch::Tensor& points, const torch::Tensor& projection);

// Pixel coordinates to grid_sample's normalised coordinates for an image of
// size height x width with align_corners = true: 2 * u / (W - 1) - 1.
// pixels [B,2,H,W] -> grid [B,H,W,2]
torch::Tensor pixels_to_grid(const torch::Tensor& pixels, int64_t height, int64_t width);

struct WarpResult {
  torch::Tensor warped;  // [B,C,H,W] the source sampled at the projected target pixels
  torch::Tensor valid;   // [B,1,H,W] 1 where the point lands inside the source with z > 0
};

// Synthesises the target view from a source image.
// src_image [B,C,Hs,Ws], tgt_depth [B,1,H,W], src_from_tgt [B,3,4] or [B,4,4]
// (maps target-camera points into the source camera), K [B,3,3].
WarpResult inverse_warp(const torch::Tensor& src_image, const torch::Tensor& tgt_depth,
                        const torch::Tensor& src_from_tgt, const torch::Tensor& K,
                        Padding padding = Padding::Zeros);

// The same with a 6-DoF pose vector [B,6] (target -> source, as PoseExpNet predicts).
WarpResult inverse_warp_pose(const torch::Tensor& src_image, const torch::Tensor& tgt_depth,
                             const torch::Tensor& pose, const torch::Tensor& K,
                             RotationMode rotation = RotationMode::Euler,
                             Padding padding = Padding::Zeros);

}  // namespace sfm::geometry
