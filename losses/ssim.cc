// SSIM distance as one forward and one backward kernel.
//
// The straightforward form (reflect-pad by 1, five 3 x 3 average poolings, a
// dozen element-wise ops, each with its autograd node) was the largest cost of
// the demo's training step: ATen's NCHW avg_pool2d alone took about a fifth of
// it (`sfmlearner bench --config configs/demo.yaml --profile`). Here each
// image plane is read once per pass, the window sums are taken directly and
// the backward scatters each window's gradient onto its nine pixels. The
// result equals the straightforward objective, gradients included
// (tests/losses/ssim_test.cc compares both in float64).
#include <ATen/Dispatch.h>
#include <ATen/Parallel.h>

#include <vector>

#include "losses/loss.h"

namespace sfm::losses {

namespace {

using torch::Tensor;
using torch::autograd::AutogradContext;
using torch::autograd::tensor_list;

constexpr double kC1 = 0.01 * 0.01, kC2 = 0.03 * 0.03;

// Reflect padding by one: -1 -> 1, n -> n - 2.
inline int64_t reflect(int64_t i, int64_t n) { return i < 0 ? -i : (i >= n ? 2 * n - 2 - i : i); }

// The window's moments at output pixel (i, j) of one plane.
template <typename T>
struct Moments {
  T mx, my, exx, eyy, exy;
};

template <typename T>
inline Moments<T> moments(const T* x, const T* y, int64_t h, int64_t w, int64_t i, int64_t j) {
  T sx = 0, sy = 0, sxx = 0, syy = 0, sxy = 0;
  for (int64_t di = -1; di <= 1; ++di) {
    const int64_t r = reflect(i + di, h) * w;
    for (int64_t dj = -1; dj <= 1; ++dj) {
      const int64_t k = r + reflect(j + dj, w);
      const T a = x[k], b = y[k];
      sx += a, sy += b, sxx += a * a, syy += b * b, sxy += a * b;
    }
  }
  constexpr T inv = T(1) / T(9);
  return {sx * inv, sy * inv, sxx * inv, syy * inv, sxy * inv};
}

template <typename T>
inline T ssim_value(const Moments<T>& m) {
  const T sxx = m.exx - m.mx * m.mx, syy = m.eyy - m.my * m.my, sxy = m.exy - m.mx * m.my;
  const T num = (2 * m.mx * m.my + T(kC1)) * (2 * sxy + T(kC2));
  const T den = (m.mx * m.mx + m.my * m.my + T(kC1)) * (sxx + syy + T(kC2));
  const T v = (1 - num / den) / 2;
  return v < 0 ? T(0) : (v > 1 ? T(1) : v);
}

// The gradient of one output's distance (go) with respect to its window's
// moments; false where the distance is clamped (no gradient: ATen's clamp
// passes it at the bounds).
template <typename T>
struct MomentGrads {
  T gmx, gmy, gsxx, gsyy, gsxy;
};

template <typename T>
inline bool ssim_grads(const Moments<T>& m, T go, MomentGrads<T>& out) {
  const T sxx = m.exx - m.mx * m.mx, syy = m.eyy - m.my * m.my, sxy = m.exy - m.mx * m.my;
  const T n1 = 2 * m.mx * m.my + T(kC1), n2 = 2 * sxy + T(kC2);
  const T d1 = m.mx * m.mx + m.my * m.my + T(kC1), d2 = sxx + syy + T(kC2);
  const T num = n1 * n2, den = d1 * d2;
  const T v = (1 - num / den) / 2;
  if (v < 0 || v > 1) return false;
  const T gnum = -go / (2 * den), gden = go * num / (2 * den * den);
  const T gn1 = gnum * n2, gn2 = gnum * n1, gd1 = gden * d2, gd2 = gden * d1;
  out.gsxy = 2 * gn2, out.gsxx = gd2, out.gsyy = gd2;
  out.gmx = gn1 * 2 * m.my + gd1 * 2 * m.mx - 2 * m.mx * out.gsxx - m.my * out.gsxy;
  out.gmy = gn1 * 2 * m.mx + gd1 * 2 * m.my - 2 * m.my * out.gsyy - m.mx * out.gsxy;
  return true;
}

// One plane's SSIM backward: each output pixel's gradient (gp[k] * scale)
// onto the nine pixels its window read (through the reflection, so a border
// pixel read twice gets both).
template <typename T>
void ssim_plane_backward(const T* xp, const T* yp, const T* gp, T scale, T* gxp, T* gyp, int64_t h, int64_t w) {
  for (int64_t i = 0; i < h; ++i) {
    for (int64_t j = 0; j < w; ++j) {
      const T go = gp[i * w + j] * scale;
      if (go == 0) continue;
      MomentGrads<T> mg;
      if (!ssim_grads(moments(xp, yp, h, w, i, j), go, mg)) continue;
      constexpr T inv = T(1) / T(9);
      for (int64_t di = -1; di <= 1; ++di) {
        const int64_t r = reflect(i + di, h) * w;
        for (int64_t dj = -1; dj <= 1; ++dj) {
          const int64_t k = r + reflect(j + dj, w);
          if (gxp) gxp[k] += inv * (mg.gmx + 2 * xp[k] * mg.gsxx + yp[k] * mg.gsxy);
          if (gyp) gyp[k] += inv * (mg.gmy + 2 * yp[k] * mg.gsyy + xp[k] * mg.gsxy);
        }
      }
    }
  }
}

template <typename T>
void forward_kernel(const T* x, const T* y, T* out, int64_t planes, int64_t h, int64_t w) {
  at::parallel_for(0, planes, 1, [&](int64_t begin, int64_t end) {
    for (int64_t p = begin; p < end; ++p) {
      const T *xp = x + p * h * w, *yp = y + p * h * w;
      T* op = out + p * h * w;
      for (int64_t i = 0; i < h; ++i) {
        for (int64_t j = 0; j < w; ++j) {
          op[i * w + j] = ssim_value(moments(xp, yp, h, w, i, j));
        }
      }
    }
  });
}

// d loss / d x and d y from d loss / d out, plane by plane.
template <typename T>
void backward_kernel(const T* x, const T* y, const T* g, T* gx, T* gy, int64_t planes, int64_t h, int64_t w) {
  at::parallel_for(0, planes, 1, [&](int64_t begin, int64_t end) {
    for (int64_t p = begin; p < end; ++p) {
      const int64_t off = p * h * w;
      const T *xp = x + off, *yp = y + off, *gp = g + off;
      ssim_plane_backward(xp, yp, gp, T(1), gx ? gx + off : nullptr, gy ? gy + off : nullptr, h, w);
    }
  });
}

class SsimFunction : public torch::autograd::Function<SsimFunction> {
 public:
  static Tensor forward(AutogradContext* ctx, const Tensor& x, const Tensor& y) {
    auto xc = x.contiguous(), yc = y.contiguous();
    auto out = torch::empty_like(xc);
    const int64_t h = x.size(-2), w = x.size(-1), planes = x.numel() / (h * w);
    AT_DISPATCH_FLOATING_TYPES(x.scalar_type(), "ssim_distance", [&] {
      forward_kernel(xc.data_ptr<scalar_t>(), yc.data_ptr<scalar_t>(), out.data_ptr<scalar_t>(), planes, h, w);
    });
    ctx->save_for_backward({xc, yc});
    return out;
  }

  static tensor_list backward(AutogradContext* ctx, tensor_list grad_outputs) {
    const auto saved = ctx->get_saved_variables();
    const auto &x = saved[0], &y = saved[1];
    const auto g = grad_outputs[0].contiguous();
    const bool need_x = ctx->needs_input_grad(0), need_y = ctx->needs_input_grad(1);
    Tensor gx = need_x ? torch::zeros_like(x) : Tensor(), gy = need_y ? torch::zeros_like(y) : Tensor();
    const int64_t h = x.size(-2), w = x.size(-1), planes = x.numel() / (h * w);
    AT_DISPATCH_FLOATING_TYPES(x.scalar_type(), "ssim_distance_backward", [&] {
      backward_kernel(x.data_ptr<scalar_t>(), y.data_ptr<scalar_t>(), g.data_ptr<scalar_t>(),
                      need_x ? gx.data_ptr<scalar_t>() : nullptr, need_y ? gy.data_ptr<scalar_t>() : nullptr,
                      planes, h, w);
    });
    return {gx, gy};
  }
};

// The photometric error alpha (1 - SSIM) / 2 + (1 - alpha) |x - y| of two
// [B,C,h,w] images in [-1, 1], both terms on [0, 1], averaged over channels:
// [B,1,h,w]. One pass over each image forward, one back; parallel over the
// batch (each image's gradient is written by one thread). Each operation is
// the one the ATen form performs on each element, in the same order (the map
// to [0, 1], the weights, the channel sum and its division; backward the
// mean's division, the SSIM scatter, then the L1 term's gradient added and
// the map's 0.5), so both give the same floats (tests/losses/ssim_test.cc).

// Intensities in [-1, 1] as (v + 1) * 0.5 in [0, 1], one image's planes.
template <typename T>
void to_unit(const T* v, T* out, int64_t n) {
  for (int64_t k = 0; k < n; ++k) out[k] = (v[k] + T(1)) * T(0.5);
}

template <typename T>
void photometric_forward(const T* x, const T* y, T* out, int64_t images, int64_t channels, int64_t h, int64_t w,
                         T alpha, T beta) {
  const int64_t hw = h * w, n = channels * hw;
  at::parallel_for(0, images, 1, [&](int64_t begin, int64_t end) {
    std::vector<T> xu(n), yu(n);
    for (int64_t p = begin; p < end; ++p) {
      to_unit(x + p * n, xu.data(), n);
      to_unit(y + p * n, yu.data(), n);
      T* op = out + p * hw;
      for (int64_t c = 0; c < channels; ++c) {
        const T *xp = xu.data() + c * hw, *yp = yu.data() + c * hw;
        for (int64_t i = 0; i < h; ++i) {
          for (int64_t j = 0; j < w; ++j) {
            const int64_t k = i * w + j;
            const T v = alpha * ssim_value(moments(xp, yp, h, w, i, j)) + beta * std::abs(xp[k] - yp[k]);
            op[k] = c == 0 ? v : op[k] + v;
          }
        }
      }
      for (int64_t k = 0; k < hw; ++k) op[k] /= T(channels);
    }
  });
}

template <typename T>
void photometric_backward(const T* x, const T* y, const T* g, T* gx, T* gy, int64_t images, int64_t channels,
                          int64_t h, int64_t w, T alpha, T beta) {
  const int64_t hw = h * w, n = channels * hw;
  at::parallel_for(0, images, 1, [&](int64_t begin, int64_t end) {
    std::vector<T> xu(n), yu(n), gm(hw);
    for (int64_t p = begin; p < end; ++p) {
      to_unit(x + p * n, xu.data(), n);
      to_unit(y + p * n, yu.data(), n);
      for (int64_t k = 0; k < hw; ++k) gm[k] = g[p * hw + k] / T(channels);  // the channel mean's gradient
      for (int64_t c = 0; c < channels; ++c) {
        const int64_t off = p * n + c * hw;
        const T *xp = xu.data() + c * hw, *yp = yu.data() + c * hw;
        T *gxp = gx ? gx + off : nullptr, *gyp = gy ? gy + off : nullptr;
        ssim_plane_backward(xp, yp, gm.data(), alpha, gxp, gyp, h, w);
        for (int64_t k = 0; k < hw; ++k) {
          const T d = xp[k] - yp[k];
          const T gl1 = gm[k] * beta * T((d > 0) - (d < 0));
          if (gxp) gxp[k] = (gxp[k] + gl1) * T(0.5);
          if (gyp) gyp[k] = (gyp[k] + -gl1) * T(0.5);
        }
      }
    }
  });
}

class PhotometricFunction : public torch::autograd::Function<PhotometricFunction> {
 public:
  static Tensor forward(AutogradContext* ctx, const Tensor& x, const Tensor& y, double alpha) {
    auto xc = x.contiguous(), yc = y.contiguous();
    const int64_t b = x.size(0), c = x.size(1), h = x.size(2), w = x.size(3);
    auto out = torch::empty({b, 1, h, w}, xc.options());
    AT_DISPATCH_FLOATING_TYPES(x.scalar_type(), "photometric_error", [&] {
      photometric_forward(xc.data_ptr<scalar_t>(), yc.data_ptr<scalar_t>(), out.data_ptr<scalar_t>(), b, c, h, w,
                          static_cast<scalar_t>(alpha), static_cast<scalar_t>(1 - alpha));
    });
    ctx->save_for_backward({xc, yc});
    ctx->saved_data["alpha"] = alpha;
    return out;
  }

  static tensor_list backward(AutogradContext* ctx, tensor_list grad_outputs) {
    const auto saved = ctx->get_saved_variables();
    const auto &x = saved[0], &y = saved[1];
    const double alpha = ctx->saved_data["alpha"].toDouble();
    const auto g = grad_outputs[0].contiguous();
    const bool need_x = ctx->needs_input_grad(0), need_y = ctx->needs_input_grad(1);
    Tensor gx = need_x ? torch::zeros_like(x) : Tensor(), gy = need_y ? torch::zeros_like(y) : Tensor();
    const int64_t b = x.size(0), c = x.size(1), h = x.size(2), w = x.size(3);
    AT_DISPATCH_FLOATING_TYPES(x.scalar_type(), "photometric_error_backward", [&] {
      photometric_backward(x.data_ptr<scalar_t>(), y.data_ptr<scalar_t>(), g.data_ptr<scalar_t>(),
                           need_x ? gx.data_ptr<scalar_t>() : nullptr, need_y ? gy.data_ptr<scalar_t>() : nullptr, b,
                           c, h, w, static_cast<scalar_t>(alpha), static_cast<scalar_t>(1 - alpha));
    });
    return {gx, gy, Tensor()};
  }
};

}  // namespace

Tensor photometric_error_fused(const Tensor& warped, const Tensor& target, double ssim_weight) {
  TORCH_CHECK(warped.dim() == 4 && warped.sizes() == target.sizes(),
              "photometric_error: warped and target must be [B,C,H,W] of one size, got ", warped.sizes(), " and ",
              target.sizes());
  TORCH_CHECK(warped.size(2) >= 2 && warped.size(3) >= 2, "photometric_error: images must be at least 2 x 2, got ",
              warped.sizes());
  TORCH_CHECK(warped.scalar_type() == target.scalar_type(), "photometric_error: warped and target must have one dtype");
  TORCH_CHECK(warped.is_cpu() && target.is_cpu(), "photometric_error_fused: CPU tensors only, got ", warped.device(),
              " and ", target.device(), " (photometric_error picks the ATen form elsewhere)");
  TORCH_CHECK(ssim_weight >= 0 && ssim_weight <= 1, "photometric_error: ssim_weight must be in [0, 1], got ",
              ssim_weight);
  return PhotometricFunction::apply(warped, target, ssim_weight);
}

Tensor ssim_distance(const Tensor& x, const Tensor& y) {
  TORCH_CHECK(x.dim() == 4 && x.sizes() == y.sizes(), "ssim_distance: x and y must be [B,C,H,W] of one size, got ",
              x.sizes(), " and ", y.sizes());
  TORCH_CHECK(x.size(2) >= 2 && x.size(3) >= 2, "ssim_distance: images must be at least 2 x 2, got ", x.sizes());
  TORCH_CHECK(x.scalar_type() == y.scalar_type(), "ssim_distance: x and y must have one dtype");
  if (!x.device().is_cpu()) return ssim_distance_reference(x, y);  // the GPU runs the ATen form
  return SsimFunction::apply(x, y);
}

}  // namespace sfm::losses
