#include "models/posexpnet.h"

#include <ATen/Parallel.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <string>
#include <vector>

namespace sfm::models {

namespace nn = torch::nn;

namespace {
constexpr std::array<int64_t, 7> kEncChannels{16, 32, 64, 128, 256, 256, 256};
constexpr std::array<int64_t, 7> kEncKernels{7, 5, 3, 3, 3, 3, 3};
constexpr std::array<int64_t, 5> kUpChannels{256, 128, 64, 32, 16};  // upcnv5 .. upcnv1
constexpr std::array<int64_t, 5> kUpKernels{3, 3, 3, 5, 7};
}  // namespace

torch::Tensor explainability_mask(const torch::Tensor& logits) {
  TORCH_CHECK(logits.dim() == 4 && logits.size(1) % 2 == 0,
              "logits must be [B,2N,h,w], got ", logits.sizes());
  const int64_t b = logits.size(0), n = logits.size(1) / 2, h = logits.size(2), w = logits.size(3);
  return torch::softmax(logits.reshape({b, n, 2, h, w}), 2).select(2, 1);
}

PoseExpNetImpl::PoseExpNetImpl(PoseExpNetOptions opts) : options(opts) {
  TORCH_CHECK(options.num_sources >= 1, "num_sources must be >= 1, got ", options.num_sources);
  const bool bn = options.batch_norm;
  auto ch = [&](int64_t c) { return scaled_channels(c, options.width); };
  const int64_t n = options.num_sources;

  TORCH_CHECK(options.cost_radius >= 1, "PoseExpNet: cost_radius must be >= 1, got ", options.cost_radius);
  const int64_t kShifts = (2 * options.cost_radius + 1) * (2 * kCostRadiusY + 1);
  int64_t in = 3 * (n + 1) + (options.input == PoseInput::Differences ? 3 * n : 0);
  for (size_t i = 0; i < kEncChannels.size(); ++i) {
    const int64_t c = ch(kEncChannels[i]);
    encoder.push_back(register_module("conv" + std::to_string(i + 1),
                                      conv_relu(in, c, kEncKernels[i], 2, bn)));
    in = c + (i == 0 && options.input == PoseInput::CostVolume ? kShifts * n : 0);
  }
  pose_pred = register_module("pose_pred", nn::Conv2d(nn::Conv2dOptions(in, 6 * n, 1)));

  if (options.explainability) {
    in = ch(kEncChannels[4]);  // the mask decoder starts from conv5
    for (size_t j = 0; j < kUpChannels.size(); ++j) {
      const int64_t c = ch(kUpChannels[j]);
      upconvs.push_back(register_module("upcnv" + std::to_string(5 - j),
                                        upconv_relu(in, c, kUpKernels[j], bn)));
      if (j >= 1) {
        mask_preds.push_back(register_module("mask" + std::to_string(5 - j),
                                             nn::Conv2d(nn::Conv2dOptions(c, 2 * n, 3).padding(1))));
      }
      in = c;
    }
  }
  if (options.input == PoseInput::CostVolume) {
    cost_pred = register_module("cost_pred", nn::Conv2d(nn::Conv2dOptions(kShifts * n, 6 * n, 1)));
  }
  init_weights(*this);
  if (cost_pred) {
    torch::NoGradGuard no_grad;
    cost_pred->weight.zero_();
  }
  if (options.initial_speed != 0) {
    TORCH_CHECK(options.initial_speed > 0, "PoseExpNet: initial_speed must be >= 0, got ", options.initial_speed);
    torch::NoGradGuard no_grad;
    for (int64_t i = 0; i < n; ++i) {
      // pose = kPoseScale * (W x + b): the bias carries the prior's t_z.
      pose_pred->bias[6 * i + 2].fill_(-static_cast<double>(source_offset(i, n)) * options.initial_speed / kPoseScale);
    }
  }
}

int64_t source_offset(int64_t i, int64_t num_sources) {
  TORCH_CHECK(num_sources >= 1 && i >= 0 && i < num_sources, "source_offset: source ", i, " of ", num_sources);
  const int64_t half = num_sources / 2;
  return i < half ? i - half : i - half + 1;
}

torch::Tensor apply_pose_motion(const torch::Tensor& pose, PoseMotion motion) {
  if (motion == PoseMotion::Free) return pose;
  TORCH_CHECK(pose.dim() == 3 && pose.size(2) == 6, "apply_pose_motion: pose must be [B,N,6], got ", pose.sizes());
  const int64_t n = pose.size(1);
  auto tz = pose.select(2, 2);      // [B,N]
  auto rot = pose.narrow(2, 3, 3);  // [B,N,3]
  if (motion == PoseMotion::VehicleConstantSpeed || motion == PoseMotion::VehicleConstantTurn) {
    std::vector<double> offsets;
    for (int64_t i = 0; i < n; ++i) offsets.push_back(static_cast<double>(source_offset(i, n)));
    const auto k = torch::tensor(offsets, pose.options());
    const auto kk = (k * k).sum();
    tz = (tz * k).sum(1, true) / kk * k;  // the least-squares speed, times each offset
    if (motion == PoseMotion::VehicleConstantTurn) {
      const auto k3 = k.view({1, n, 1});
      rot = (rot * k3).sum(1, true) / kk * k3;  // the least-squares turn rate, times each offset
    }
  }
  // The optical axis turned by half the rotation: R(rx/2, ry/2, rz/2) z with
  // R = Rx Ry Rz (geometry::euler_to_matrix) is (sin b, -sin a cos b, cos a cos b).
  const auto a = rot.select(2, 0) * 0.5, b = rot.select(2, 1) * 0.5;
  const auto t = torch::stack({torch::sin(b), -torch::sin(a) * torch::cos(b), torch::cos(a) * torch::cos(b)}, 2) *
                 tz.unsqueeze(2);
  return torch::cat({t, rot}, 2);
}

namespace {

// photometric_cost_volume on the CPU for float images without gradient, in
// one pass each: the 2 x 2 means (ceil mode), the borders replicated by
// clamping, and each shift's channel mean, without unfold's [B N, 3 K, H W]
// windows (49 MB a step at the demo's 7-frame size, with a single-threaded
// im2col). Every sum is ATen's in ATen's order (a window's pixels row by row,
// then / count; the channels ((c0 + c1) + c2) / 3), so the volume is the ATen
// form's to the bit (FusedCostVolumeIsTheUnfoldFormBitForBit).
torch::Tensor fused_cost_volume(const torch::Tensor& target, const torch::Tensor& sources, int64_t radius_x,
                                int64_t radius_y) {
  const auto tg = target.contiguous(), sg = sources.contiguous();
  const int64_t b = tg.size(0), n = sg.size(1) / 3, H = tg.size(2), W = tg.size(3);
  const int64_t h = (H + 1) / 2, w = (W + 1) / 2, kh = 2 * radius_y + 1, kw = 2 * radius_x + 1;
  const int64_t ph = h + 2 * radius_y, pw = w + 2 * radius_x, plane = h * w, pplane = ph * pw;
  // The 2 x 2 mean of one H x W plane into an h x w one.
  const auto halve = [&](const float* in, float* out) {
    for (int64_t y = 0; y < h; ++y) {
      const int64_t y1 = std::min(2 * y + 2, H);
      for (int64_t x = 0; x < w; ++x) {
        const int64_t x1 = std::min(2 * x + 2, W);
        float sum = 0;
        for (int64_t iy = 2 * y; iy < y1; ++iy)
          for (int64_t ix = 2 * x; ix < x1; ++ix) sum += in[iy * W + ix];
        out[y * w + x] = sum / static_cast<float>((y1 - 2 * y) * (x1 - 2 * x));
      }
    }
  };
  auto t = torch::empty({b, 3, h, w}, tg.options());
  auto padded = torch::empty({b * n, 3, ph, pw}, tg.options());
  const float* tin = tg.data_ptr<float>();
  const float* sin = sg.data_ptr<float>();
  float* tp = t.data_ptr<float>();
  float* pp = padded.data_ptr<float>();
  at::parallel_for(0, b * 3 * (n + 1), 1, [&](int64_t begin, int64_t end) {
    std::vector<float> half(static_cast<size_t>(plane));
    for (int64_t job = begin; job < end; ++job) {
      if (job < b * 3) {
        halve(tin + job * H * W, tp + job * plane);
        continue;
      }
      const int64_t c = job - b * 3;  // source plane: (b n) 3 + channel
      halve(sin + c * H * W, half.data());
      float* out = pp + c * pplane;
      for (int64_t y = 0; y < ph; ++y) {
        const float* row = half.data() + std::clamp(y - radius_y, int64_t{0}, h - 1) * w;
        for (int64_t x = 0; x < pw; ++x) out[y * pw + x] = row[std::clamp(x - radius_x, int64_t{0}, w - 1)];
      }
    }
  });
  auto volume = torch::empty({b, n * kh * kw, h, w}, tg.options());
  float* op = volume.data_ptr<float>();
  at::parallel_for(0, b * n * kh, 1, [&](int64_t begin, int64_t end) {
    for (int64_t job = begin; job < end; ++job) {
      const int64_t bn = job / kh, ky = job % kh, bi = bn / n;
      const float* src = pp + bn * 3 * pplane;
      const float* tgt = tp + bi * 3 * plane;
      for (int64_t kx = 0; kx < kw; ++kx) {
        float* o = op + (bn * kh * kw + ky * kw + kx) * plane;
        for (int64_t y = 0; y < h; ++y) {
          const float* s0 = src + (y + ky) * pw + kx;
          const float* t0 = tgt + y * w;
          float* row = o + y * w;
          for (int64_t x = 0; x < w; ++x) {
            const float c = (std::abs(s0[x] - t0[x]) + std::abs(s0[x + pplane] - t0[x + plane])) +
                            std::abs(s0[x + 2 * pplane] - t0[x + 2 * plane]);
            row[x] = c / 3.0f;
          }
        }
      }
    }
  });
  return volume;
}

}  // namespace

torch::Tensor photometric_cost_volume(const torch::Tensor& target, const torch::Tensor& sources, int64_t radius_x,
                                      int64_t radius_y) {
  if (target.device().is_cpu() && target.scalar_type() == torch::kFloat && sources.scalar_type() == torch::kFloat &&
      !target.requires_grad() && !sources.requires_grad() && target.dim() == 4 && sources.dim() == 4) {
    return fused_cost_volume(target, sources, radius_x, radius_y);
  }
  namespace F = torch::nn::functional;
  const auto half = [](const torch::Tensor& x) {
    return F::avg_pool2d(x, F::AvgPool2dFuncOptions(2).ceil_mode(true));
  };
  const auto t = half(target), s = half(sources);
  const int64_t b = t.size(0), h = t.size(2), w = t.size(3), n = s.size(1) / 3;
  const int64_t kh = 2 * radius_y + 1, kw = 2 * radius_x + 1;
  const auto padded = F::pad(s.reshape({b * n, 3, h, w}),
                             F::PadFuncOptions({radius_x, radius_x, radius_y, radius_y})
                                 .mode(torch::kReplicate));
  // Every shift's window at once: [B N, 3 K, H W], channel-major, then the shifts row by row.
  const auto shifted = F::unfold(padded, F::UnfoldFuncOptions({kh, kw})).view({b, n, 3, kh * kw, h, w});
  return (shifted - t.view({b, 1, 3, 1, h, w})).abs().mean(2).reshape({b, n * kh * kw, h, w});
}

PoseExpOutput PoseExpNetImpl::forward(const torch::Tensor& target, const torch::Tensor& sources) {
  const int64_t n = options.num_sources;
  TORCH_CHECK(target.dim() == 4 && target.size(1) == 3, "PoseExpNet: target must be [B,3,H,W], got ",
              target.sizes());
  TORCH_CHECK(sources.dim() == 4 && sources.size(1) == 3 * n && sources.size(0) == target.size(0) &&
                  sources.size(2) == target.size(2) && sources.size(3) == target.size(3),
              "PoseExpNet: sources must be [B,", 3 * n, ",H,W] matching target ", target.sizes(),
              ", got ", sources.sizes());
  auto x = options.input == PoseInput::Differences
               ? torch::cat({target, sources, sources - target.repeat({1, n, 1, 1})}, 1)
               : torch::cat({target, sources}, 1);
  std::vector<torch::Tensor> feats{x};  // input, conv1 .. conv7
  torch::Tensor costs;
  for (size_t i = 0; i < encoder.size(); ++i) {
    if (i == 1 && costs.defined()) {
      // conv2 over [conv1's features, the cost volume]: the volume is a
      // constant of the step, so its channels get no input gradient.
      const auto& conv = *encoder[i]->ptr<nn::Conv2dImpl>(0);
      const auto* pad = c10::get_if<torch::ExpandingArray<2>>(&conv.options.padding());
      TORCH_CHECK(pad && c10::holds_alternative<torch::enumtype::kZeros>(conv.options.padding_mode()) &&
                      (*pad)->at(0) == (*pad)->at(1) && conv.options.stride()->at(0) == conv.options.stride()->at(1) &&
                      conv.options.dilation()->at(0) == 1 && conv.options.dilation()->at(1) == 1 &&
                      conv.options.groups() == 1,
                  "PoseExpNet conv2: conv2d_head_grad takes explicit zero padding, square strides, no dilation and "
                  "one group only");
      x = conv2d_head_grad(x, costs, conv.weight, conv.bias, conv.options.stride()->at(0), (*pad)->at(0));
      for (auto it = encoder[i]->begin() + 1; it != encoder[i]->end(); ++it) x = it->forward(x);
    } else {
      x = encoder[i]->forward(x);
    }
    feats.push_back(x);
    if (i == 0 && options.input == PoseInput::CostVolume) {
      costs = photometric_cost_volume(target, sources, options.cost_radius);
    }
  }
  auto pose = pose_pred->forward(x).mean({2, 3});
  if (costs.defined()) {
    // Each source's mean cost curve, standardised over its shifts: [B, N K, 1, 1].
    const int64_t b = costs.size(0);
    const auto curve = costs.mean({2, 3}).view({b, n, -1});
    const auto centred = curve - curve.mean(2, true);
    const auto standard = centred / (centred.pow(2).mean(2, true).sqrt() + 1e-3);
    pose = pose + cost_pred->forward(standard.view({b, -1, 1, 1})).view({b, -1});
  }
  PoseExpOutput out;
  out.pose = apply_pose_motion(kPoseScale * pose.reshape({-1, n, 6}), options.motion);

  if (options.explainability) {
    // upcnv5 .. upcnv1 are aligned to conv4 .. conv1 and the input: a no-op when
    // H and W are multiples of 32, as in the reference at 128 x 416.
    auto m = feats[5];
    for (size_t j = 0; j < upconvs.size(); ++j) {
      m = align_to(upconv_forward(upconvs[j], m), feats[4 - j], options.align);
      if (j >= 1) out.exp_logits.insert(out.exp_logits.begin(), mask_preds[j - 1]->forward(m));
    }
  }
  return out;
}

}  // namespace sfm::models
