#include "models/blocks.h"

#include <cmath>

namespace sfm::models {

namespace nn = torch::nn;
namespace F = torch::nn::functional;

int64_t scaled_channels(int64_t channels, double width) {
  TORCH_CHECK(width > 0, "width multiplier must be > 0, got ", width);
  return std::max<int64_t>(1, std::llround(static_cast<double>(channels) * width));
}

nn::Sequential conv_relu(int64_t in, int64_t out, int64_t kernel, int64_t stride, bool batch_norm) {
  nn::Sequential seq(nn::Conv2d(
      nn::Conv2dOptions(in, out, kernel).stride(stride).padding((kernel - 1) / 2).bias(!batch_norm)));
  if (batch_norm) seq->push_back(nn::BatchNorm2d(out));
  seq->push_back(nn::ReLU(nn::ReLUOptions().inplace(true)));
  return seq;
}

nn::Sequential upconv_relu(int64_t in, int64_t out, int64_t kernel, bool batch_norm) {
  nn::Sequential seq(nn::ConvTranspose2d(nn::ConvTranspose2dOptions(in, out, kernel)
                                             .stride(2)
                                             .padding((kernel - 1) / 2)
                                             .output_padding(1)
                                             .bias(!batch_norm)));
  if (batch_norm) seq->push_back(nn::BatchNorm2d(out));
  seq->push_back(nn::ReLU(nn::ReLUOptions().inplace(true)));
  return seq;
}

torch::Tensor align_to(const torch::Tensor& x, const torch::Tensor& ref, Align align) {
  const int64_t h = ref.size(2), w = ref.size(3);
  if (x.size(2) == h && x.size(3) == w) return x;
  if (align == Align::Crop && x.size(2) >= h && x.size(3) >= w) {
    return x.narrow(2, 0, h).narrow(3, 0, w);
  }
  return F::interpolate(x, F::InterpolateFuncOptions()
                               .size(std::vector<int64_t>{h, w})
                               .mode(torch::kNearest));
}

void init_weights(nn::Module& module) {
  torch::NoGradGuard no_grad;
  for (auto& m : module.modules(/*include_self=*/false)) {
    if (auto* conv = m->as<nn::Conv2d>()) {
      nn::init::xavier_uniform_(conv->weight);
      if (conv->bias.defined()) nn::init::zeros_(conv->bias);
    } else if (auto* deconv = m->as<nn::ConvTranspose2d>()) {
      nn::init::xavier_uniform_(deconv->weight);
      if (deconv->bias.defined()) nn::init::zeros_(deconv->bias);
    }
  }
}

int64_t count_parameters(const nn::Module& module) {
  int64_t n = 0;
  for (const auto& p : module.parameters()) n += p.numel();
  return n;
}

}  // namespace sfm::models
