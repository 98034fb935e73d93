// DispNet: single-view disparity with four side outputs (Zhou et al. 2017, Fig. 4a).
#pragma once

#include <torch/torch.h>

#include <cmath>
#include <vector>

#include "models/blocks.h"

namespace sfm::models {

// DispNet's output: kDispScale * sigmoid(x) + kMinDisp, in (0.01, 10.01).
inline constexpr double kDispScale = 10.0;
inline constexpr double kMinDisp = 0.01;

// How the prediction layer's x becomes a disparity in (0.01, 10.01):
// linear, kDispScale sigmoid(x) + kMinDisp (the paper's); log,
// kMinDisp (1 + kDispScale / kMinDisp)^sigmoid(x), the same range spaced
// evenly in log disparity (FAL-net, Gonzalez & Kim, NeurIPS 2020), so a step
// in x moves near and far depths by the same factor.
enum class DispOutput { Linear, Log };
inline const double kLogDispRange = std::log1p(kDispScale / kMinDisp);  // log(10.01 / 0.01)

// The disparity of a prediction x (any shape), and the x that gives
// disparity d in (kMinDisp, kMinDisp + kDispScale).
torch::Tensor disparity_from_logit(const torch::Tensor& x, DispOutput form);
double logit_for_disparity(double d, DispOutput form);

struct DispNetOptions {
  double width = 1.0;         // channel multiplier; 1.0 is the paper's network
  bool batch_norm = false;    // the reference code uses none (its best numbers)
  Align align = Align::Resize;
  // The disparity the untrained network predicts, through the prediction
  // layers' bias; 0 keeps the reference's zero bias (10 sigmoid(0) + 0.01 = 5.01).
  double initial_disparity = 0;
  // The decoder's nonlinearity (upconvs and iconvs; the encoder keeps ReLU):
  // ReLU, the paper's, or ELU, monodepth2's decoder's.
  Activation decoder_activation = Activation::ReLU;
  DispOutput disp_output = DispOutput::Linear;
  // The padding of the decoder's 3 x 3 convolutions (iconvs and prediction
  // layers; the transposed upconvs and the encoder keep zeros): zeros, the
  // paper's, or replicate, so the border of a disparity is not computed
  // from a frame of zeros.
  ConvPadding decoder_padding = ConvPadding::Zeros;
};

struct DispNetOutput {
  // Four disparities [B,1,H/2^s,W/2^s], s = 0..3 (full resolution first), each
  // in (0.01, 10.01): 10 * sigmoid(x) + 0.01 (or its log form, DispOutput).
  // The same in train and eval mode.
  std::vector<torch::Tensor> disparities;
};

struct DispNetImpl : torch::nn::Module {
  explicit DispNetImpl(DispNetOptions options = {});

  // image [B,3,H,W] scaled to [-1, 1] -> DispNetOutput
  DispNetOutput forward(const torch::Tensor& image);

  DispNetOptions options;
  std::vector<torch::nn::Sequential> encoder;    // cnv1, cnv1b, ..., cnv7, cnv7b
  std::vector<torch::nn::Sequential> upconvs;    // upcnv7 .. upcnv1
  std::vector<torch::nn::Sequential> iconvs;     // icnv7 .. icnv1
  std::vector<torch::nn::Conv2d> disp_heads;     // disp4 .. disp1
};
TORCH_MODULE(DispNet);

}  // namespace sfm::models
