// The SfMLearner objective (Zhou et al. 2017, Eq. 1-4, reference code) and the
// variants later work added, each off by default.
#pragma once

#include <torch/torch.h>

#include <array>

#include <vector>

#include "geometry/warp.h"

namespace sfm::losses {

enum class Smoothness {
  SecondOrder,          // reference: |d_xx| + |d_xy| + |d_yx| + |d_yy| of the disparity
  EdgeAwareFirstOrder,  // monodepth2: |d_x| e^{-|I_x|} + |d_y| e^{-|I_y|} on mean-normalised disparity
};

struct LossOptions {
  int64_t num_scales = 4;
  double smooth_weight = 0.5;  // lambda_s, divided by 2^s per scale
  double exp_weight = 0.2;     // lambda_e, used when explainability logits are given
  double ssim_weight = 0.0;    // 0: plain L1 on [-1,1] (reference); 0.85: 0.85 (1-SSIM)/2 + 0.15 L1, both on [0,1]
  bool min_reprojection = false;  // per-pixel minimum over sources instead of the sum
  bool automask = false;          // drop pixels the unwarped source already explains better
  Smoothness smoothness = Smoothness::SecondOrder;
  bool smooth_on_depth = false;   // PyTorch port: smoothness on depth, weight /2.3 per scale
  bool full_res_warp = false;     // monodepth2: upsample disparities, warp at full resolution
  bool validity_mask = false;     // zero the error where samples fall outside the source
  // With validity_mask: each source's error is averaged over the pixels it
  // sees, not over all pixels, so a motion that sends pixels out of view
  // (where they would cost 0) is not rewarded for it.
  bool valid_pixel_mean = false;
  // With validity_mask and the sum over sources (the config refuses it with
  // min_reprojection): a pixel counts in every source only where every source
  // sees it. A forward drive's future sources lose the near periphery of the
  // view and its past ones do not, so each would fit its motion to other
  // pixels (and so to other depth errors); with one mask for all, every
  // source fits the same pixels.
  bool shared_validity = false;
  // > 0: each image's disparity is scaled to this mean before warping (Wang
  // et al., CVPR 2018), so the depth's scale cannot drift with the pose's.
  double disp_norm = 0;
  geometry::Padding padding = geometry::Padding::Zeros;
};

// Every term by name, so logs show each one. Scalars unless noted.
struct LossTerms {
  torch::Tensor total;
  torch::Tensor photometric;     // summed over sources and scales
  torch::Tensor explainability;  // lambda_e * cross-entropy (label 1); 0 without masks
  torch::Tensor smoothness;      // weighted, summed over scales
  torch::Tensor warped;          // [B,N,3,H,W] the sources warped at scale 0 (detached)
  torch::Tensor valid;           // [B,N,1,H,W] their own validity masks (detached; not shared_validity's)

  // The scalar terms with their names, in the order every log lists them.
  static constexpr std::array<const char*, 4> kNames = {"total", "photometric", "explainability", "smoothness"};
  std::array<torch::Tensor, 4> scalars() const { return {total, photometric, explainability, smoothness}; }
};

// target [B,3,H,W] and sources [B,N,3,H,W] in [-1, 1]; K [B,3,3] at full
// resolution; disparities: the network's scales, full resolution first,
// [B,1,H/2^s,W/2^s]; pose [B,N,6] target -> source, translation then the
// rotation encoded as `rotation` says (the pose network's model.rotation: an
// encoding of the pose, not an option of the loss); exp_logits: empty, or
// [B,2N,h_s,w_s] per scale.
LossTerms sfm_loss(const torch::Tensor& target, const torch::Tensor& sources, const torch::Tensor& K,
                   const std::vector<torch::Tensor>& disparities, const torch::Tensor& pose,
                   const std::vector<torch::Tensor>& exp_logits, const LossOptions& options,
                   geometry::RotationMode rotation = geometry::RotationMode::Euler);

// Building blocks, exposed for tests and for users composing their own loss.

// Second-order smoothness: mean|d_xx| + mean|d_xy| + mean|d_yx| + mean|d_yy|. map [B,1,h,w].
torch::Tensor second_order_smoothness(const torch::Tensor& map);
// Edge-aware first-order smoothness of mean-normalised disparity. disp [B,1,h,w], image [B,3,h,w].
torch::Tensor edge_aware_smoothness(const torch::Tensor& disp, const torch::Tensor& image);
// Per-pixel (1 - SSIM) / 2 with 3x3 windows and reflection padding. [B,C,h,w] -> [B,C,h,w].
// On the CPU one fused kernel each way (losses/ssim.cc); elsewhere the ATen form.
torch::Tensor ssim_distance(const torch::Tensor& x, const torch::Tensor& y);
// The same from ATen operations (reflect pad, 3x3 average pooling): the straightforward objective.
torch::Tensor ssim_distance_reference(const torch::Tensor& x, const torch::Tensor& y);
// Per-pixel photometric error averaged over channels: [B,C,h,w] x 2 -> [B,1,h,w].
// With ssim_weight > 0, on the CPU, one fused kernel each way (losses/ssim.cc).
torch::Tensor photometric_error(const torch::Tensor& warped, const torch::Tensor& target, double ssim_weight);
// The same from ATen operations and ssim_distance_reference: the straightforward objective.
torch::Tensor photometric_error_reference(const torch::Tensor& warped, const torch::Tensor& target,
                                          double ssim_weight);
// The fused form, CPU only: ssim_weight (1 - SSIM) / 2 + (1 - ssim_weight) |w - t| on [0, 1] intensities.
torch::Tensor photometric_error_fused(const torch::Tensor& warped, const torch::Tensor& target, double ssim_weight);
// Cross-entropy of each logit pair against label 1 ("explainable"), averaged
// over pixels and summed over sources. logits [B,2N,h,w].
torch::Tensor explainability_regulariser(const torch::Tensor& logits);

}  // namespace sfm::losses
