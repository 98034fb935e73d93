#include "models/blocks.h"

#include <algorithm>
#include <cmath>
#include <vector>

namespace sfm::models {

namespace nn = torch::nn;
namespace F = torch::nn::functional;

int64_t scaled_channels(int64_t channels, double width) {
  TORCH_CHECK(width > 0, "width multiplier must be > 0, got ", width);
  return std::max<int64_t>(1, std::llround(static_cast<double>(channels) * width));
}

namespace {
void push_activation(nn::Sequential& seq, Activation activation) {
  if (activation == Activation::ELU) {
    seq->push_back(nn::ELU(nn::ELUOptions().alpha(1.0)));
  } else {
    seq->push_back(nn::ReLU(nn::ReLUOptions().inplace(true)));
  }
}
}  // namespace

torch::nn::detail::conv_padding_mode_t conv_padding_mode(ConvPadding padding) {
  if (padding == ConvPadding::Replicate) return torch::kReplicate;
  return torch::kZeros;
}

nn::Sequential conv_relu(int64_t in, int64_t out, int64_t kernel, int64_t stride, bool batch_norm,
                         Activation activation, ConvPadding padding) {
  nn::Sequential seq(nn::Conv2d(nn::Conv2dOptions(in, out, kernel)
                                    .stride(stride)
                                    .padding((kernel - 1) / 2)
                                    .padding_mode(conv_padding_mode(padding))
                                    .bias(!batch_norm)));
  if (batch_norm) seq->push_back(nn::BatchNorm2d(out));
  push_activation(seq, activation);
  return seq;
}

nn::Sequential upconv_relu(int64_t in, int64_t out, int64_t kernel, bool batch_norm, Activation activation) {
  nn::Sequential seq(nn::ConvTranspose2d(nn::ConvTranspose2dOptions(in, out, kernel)
                                             .stride(2)
                                             .padding((kernel - 1) / 2)
                                             .output_padding(1)
                                             .bias(!batch_norm)));
  if (batch_norm) seq->push_back(nn::BatchNorm2d(out));
  push_activation(seq, activation);
  return seq;
}

namespace {

struct HeadGradConv : torch::autograd::Function<HeadGradConv> {
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& head,
                               const torch::Tensor& tail, const torch::Tensor& weight, const torch::Tensor& bias,
                               int64_t stride, int64_t padding) {
    const auto x = torch::cat({head, tail}, 1);
    ctx->save_for_backward({x, weight});
    ctx->saved_data["head_channels"] = head.size(1);
    ctx->saved_data["stride"] = stride;
    ctx->saved_data["padding"] = padding;
    // An empty bias stands for none (a custom function's inputs must all be defined).
    const bool has_bias = bias.numel() > 0;
    ctx->saved_data["bias"] = has_bias;
    return at::convolution(x, weight, has_bias ? bias : torch::Tensor(), {stride, stride}, {padding, padding}, {1, 1}, false, {0, 0}, 1);
  }

  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grads) {
    const auto saved = ctx->get_saved_variables();
    const auto &x = saved[0], &weight = saved[1];
    const int64_t c = ctx->saved_data["head_channels"].toInt(), s = ctx->saved_data["stride"].toInt(),
                  p = ctx->saved_data["padding"].toInt();
    const bool has_bias = ctx->saved_data["bias"].toBool();
    const auto& g = grads[0];
    const std::vector<int64_t> bias_sizes{weight.size(0)};
    // The weight and bias as autograd's convolution computes them, without the input's gradient.
    auto [unused_input, grad_weight, grad_bias] =
        at::convolution_backward(g, x, weight, has_bias ? c10::OptionalIntArrayRef(bias_sizes) : c10::nullopt,
                                 {s, s}, {p, p}, {1, 1}, false, {0, 0}, 1, {false, true, has_bias});
    // The input's gradient for head's channels only.
    auto grad_head = std::get<0>(at::convolution_backward(g, x.narrow(1, 0, c), weight.narrow(1, 0, c).contiguous(),
                                                          c10::nullopt, {s, s}, {p, p}, {1, 1}, false, {0, 0}, 1,
                                                          {true, false, false}));
    return {grad_head, torch::Tensor(), grad_weight, has_bias ? grad_bias : torch::Tensor(), torch::Tensor(),
            torch::Tensor()};
  }
};

}  // namespace

torch::Tensor conv2d_head_grad(const torch::Tensor& head, const torch::Tensor& tail, const torch::Tensor& weight,
                               const torch::Tensor& bias, int64_t stride, int64_t padding) {
  TORCH_CHECK(head.dim() == 4 && tail.dim() == 4 && weight.dim() == 4 &&
                  head.size(1) + tail.size(1) == weight.size(1),
              "conv2d_head_grad: head ", head.sizes(), " and tail ", tail.sizes(), " must together have the ",
              "weight's ", weight.sizes(), " input channels");
  TORCH_CHECK(!tail.requires_grad(), "conv2d_head_grad: tail must not need a gradient");
  if (!torch::GradMode::is_enabled() || !head.requires_grad()) {
    return at::convolution(torch::cat({head, tail}, 1), weight, bias, {stride, stride}, {padding, padding}, {1, 1},
                           false, {0, 0}, 1);
  }
  return HeadGradConv::apply(head, tail, weight, bias.defined() ? bias : torch::empty({0}, weight.options()), stride,
                             padding);
}

SubpixelForm subpixel_form(const torch::Tensor& weight, const torch::Tensor& bias) {
  TORCH_CHECK(weight.dim() == 4 && weight.size(2) == weight.size(3) && weight.size(2) % 2 == 1,
              "subpixel_form: expected an odd square weight [Cin,Cout,k,k], got ", weight.sizes());
  const int64_t cin = weight.size(0), cout = weight.size(1), k = weight.size(2), p = (k - 1) / 2;
  // Output 2m + a takes input m + t with kernel tap a + p - 2t, for every t
  // that gives a tap in [0, k).
  int64_t tmin = k, tmax = -k;
  for (int64_t a = 0; a < 2; ++a) {
    for (int64_t tap = (a + p) % 2; tap < k; tap += 2) {
      const int64_t t = (a + p - tap) / 2;
      tmin = std::min(tmin, t);
      tmax = std::max(tmax, t);
    }
  }
  const int64_t d = tmax - tmin + 1;
  std::vector<int64_t> taps(static_cast<size_t>(2 * d), k);  // k: the zero column appended below
  for (int64_t a = 0; a < 2; ++a) {
    for (int64_t tap = (a + p) % 2; tap < k; tap += 2) taps[a * d + (a + p - tap) / 2 - tmin] = tap;
  }
  const auto index = torch::tensor(taps, torch::dtype(torch::kLong)).to(weight.device());
  SubpixelForm f;
  f.kernel = torch::constant_pad_nd(weight, {0, 1, 0, 1})
                          .index_select(2, index)
                          .index_select(3, index)
                          .view({cin, cout, 2, d, 2, d})
                          .permute({1, 2, 4, 0, 3, 5})
                          .reshape({4 * cout, cin, d, d});
  if (bias.defined()) f.bias = bias.repeat_interleave(4);
  f.pad_before = -tmin;
  f.pad_after = tmax;
  return f;
}

torch::Tensor conv_transpose_subpixel(const torch::Tensor& x, const torch::Tensor& weight,
                                      const torch::Tensor& bias) {
  TORCH_CHECK(x.dim() == 4 && weight.dim() == 4 && x.size(1) == weight.size(0),
              "conv_transpose_subpixel: x [B,Cin,h,w] and a weight [Cin,Cout,k,k], got ", x.sizes(), " and ",
              weight.sizes());
  const auto f = subpixel_form(weight, bias);
  const int64_t a = f.pad_before, b = f.pad_after;
  const auto y = torch::conv2d(torch::constant_pad_nd(x, {a, b, a, b}), f.kernel, f.bias);
  return torch::pixel_shuffle(y, 2);
}

torch::Tensor upconv_forward(nn::Sequential& block, const torch::Tensor& x) {
  auto* conv = block->ptr(0)->as<nn::ConvTranspose2d>();
  TORCH_CHECK(conv != nullptr, "upconv_forward: the block's first layer is not a ConvTranspose2d");
  const auto& o = conv->options;
  const auto kernel = *o.kernel_size(), stride = *o.stride(), out_pad = *o.output_padding(), dilation = *o.dilation();
  const auto pad = *c10::get<torch::ExpandingArray<2>>(o.padding());
  const int64_t k = kernel[0];
  TORCH_CHECK(k == kernel[1] && k % 2 == 1 && pad[0] == k / 2 && pad[1] == k / 2 && stride[0] == 2 && stride[1] == 2 &&
                  out_pad[0] == 1 && out_pad[1] == 1 && dilation[0] == 1 && dilation[1] == 1 && o.groups() == 1,
              "upconv_forward: expects upconv_relu's transposed convolution (odd k, stride 2, padding (k - 1) / 2, "
              "output padding 1)");
  if (!x.is_cpu() || x.size(2) * x.size(3) < kSubpixelMinArea) return block->forward(x);
  auto y = conv_transpose_subpixel(x, conv->weight, conv->options.bias() ? conv->bias : torch::Tensor());
  for (auto layer = block->begin() + 1; layer != block->end(); ++layer) y = layer->forward(y);  // [BN,] ReLU or ELU
  return y;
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
