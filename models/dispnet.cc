#include "models/dispnet.h"

#include <array>
#include <cmath>
#include <string>

namespace sfm::models {

namespace nn = torch::nn;
namespace F = torch::nn::functional;

namespace {
constexpr std::array<int64_t, 7> kEncChannels{32, 64, 128, 256, 512, 512, 512};
constexpr std::array<int64_t, 7> kEncKernels{7, 5, 3, 3, 3, 3, 3};
constexpr std::array<int64_t, 7> kDecChannels{512, 512, 256, 128, 64, 32, 16};  // k = 7 .. 1
}  // namespace

torch::Tensor disparity_from_logit(const torch::Tensor& x, DispOutput form) {
  if (form == DispOutput::Log) {
    return kMinDisp * torch::exp(kLogDispRange * torch::sigmoid(x));
  }
  return kDispScale * torch::sigmoid(x) + kMinDisp;
}

double logit_for_disparity(double d, DispOutput form) {
  TORCH_CHECK(d > kMinDisp && d < kMinDisp + kDispScale, "DispNet: initial_disparity must be in (", kMinDisp, ", ",
              kMinDisp + kDispScale, "), got ", d);
  const double p = form == DispOutput::Log ? std::log(d / kMinDisp) / kLogDispRange
                                           : (d - kMinDisp) / kDispScale;  // sigmoid(logit) = p
  return std::log(p / (1 - p));
}

DispNetImpl::DispNetImpl(DispNetOptions opts) : options(opts) {
  const bool bn = options.batch_norm;
  auto ch = [&](int64_t c) { return scaled_channels(c, options.width); };

  int64_t in = 3;
  for (size_t i = 0; i < kEncChannels.size(); ++i) {
    const int64_t c = ch(kEncChannels[i]), k = kEncKernels[i];
    const std::string name = "cnv" + std::to_string(i + 1);
    encoder.push_back(register_module(name, conv_relu(in, c, k, 2, bn)));
    encoder.push_back(register_module(name + "b", conv_relu(c, c, k, 1, bn)));
    in = c;
  }
  for (size_t j = 0; j < kDecChannels.size(); ++j) {
    const int64_t level = 7 - static_cast<int64_t>(j);  // 7 .. 1
    const int64_t c = ch(kDecChannels[j]);
    const auto act = options.decoder_activation;
    upconvs.push_back(register_module("upcnv" + std::to_string(level), upconv_relu(in, c, 3, bn, act)));
    // Skip for level k is cnv(k-1)b; level 1 has none. Levels 3..1 also take
    // the upsampled coarser disparity.
    const int64_t skip = level >= 2 ? ch(kEncChannels[level - 2]) : 0;
    const int64_t disp = level <= 3 ? 1 : 0;
    const auto pad = options.decoder_padding;
    iconvs.push_back(
        register_module("icnv" + std::to_string(level), conv_relu(c + skip + disp, c, 3, 1, bn, act, pad)));
    if (level <= 4) {
      disp_heads.push_back(register_module(
          "disp" + std::to_string(level),
          nn::Conv2d(nn::Conv2dOptions(c, 1, 3).padding(1).padding_mode(conv_padding_mode(pad)))));
    }
    in = c;
  }
  init_weights(*this);
  if (options.initial_disparity > 0) {
    const double bias = logit_for_disparity(options.initial_disparity, options.disp_output);
    torch::NoGradGuard no_grad;
    for (auto& head : disp_heads) head->bias.fill_(bias);
  }
}

DispNetOutput DispNetImpl::forward(const torch::Tensor& image) {
  TORCH_CHECK(image.dim() == 4 && image.size(1) == 3, "DispNet: image must be [B,3,H,W], got ",
              image.sizes());
  std::vector<torch::Tensor> skips;  // input, cnv1b, ..., cnv6b
  skips.push_back(image);
  auto x = image;
  for (size_t i = 0; i < encoder.size(); i += 2) {
    x = encoder[i + 1]->forward(encoder[i]->forward(x));
    if (i + 2 < encoder.size()) skips.push_back(x);
  }

  DispNetOutput out;
  torch::Tensor disp;
  for (size_t j = 0; j < upconvs.size(); ++j) {
    const int64_t level = 7 - static_cast<int64_t>(j);
    const auto& skip = skips[level - 1];
    auto up = align_to(upconv_forward(upconvs[j], x), skip, options.align);
    std::vector<torch::Tensor> parts;
    parts.reserve(3);
    parts.push_back(up);
    if (level >= 2) parts.push_back(skip);
    if (disp.defined()) {
      auto up_disp = F::interpolate(disp, F::InterpolateFuncOptions()
                                              .scale_factor(std::vector<double>{2.0, 2.0})
                                              .mode(torch::kBilinear)
                                              .align_corners(false));
      parts.push_back(align_to(up_disp, skip, options.align));
    }
    x = iconvs[j]->forward(torch::cat(parts, 1));
    if (level <= 4) {
      disp = disparity_from_logit(disp_heads[4 - level]->forward(x), options.disp_output);
      out.disparities.insert(out.disparities.begin(), disp);
    }
  }
  return out;
}

}  // namespace sfm::models
