// Pictures of tensors: images, colour-mapped disparities, masks.
#pragma once

#include <opencv2/core.hpp>
#include <torch/torch.h>

namespace sfm {

// [3,H,W] in [-1, 1] (RGB) -> 8-bit BGR.
cv::Mat image_to_mat(const torch::Tensor& image);
// [H,W] or [1,H,W] disparity -> magma colour map, normalised by its 95th
// percentile as the reference visualises it (8-bit BGR).
cv::Mat colorize_disparity(const torch::Tensor& disparity);
// [H,W] or [1,H,W] in [0, 1] -> 8-bit gray.
cv::Mat mask_to_mat(const torch::Tensor& mask);

}  // namespace sfm
