// The fused SSIM and photometric kernels (losses/ssim.cc) against the
// straightforward ATen forms: the same values and the same gradients for both
// images.
#include <gtest/gtest.h>

#include "losses/loss.h"

namespace sfm::losses {
namespace {

using torch::Tensor;

struct Grads {
  Tensor value, gx, gy;
};

Grads run(Tensor (*ssim)(const Tensor&, const Tensor&), const Tensor& x0, const Tensor& y0, const Tensor& weight) {
  auto x = x0.clone().requires_grad_(true), y = y0.clone().requires_grad_(true);
  const auto v = ssim(x, y);
  (v * weight).sum().backward();
  return {v.detach(), x.grad(), y.grad()};
}

double max_diff(const Tensor& a, const Tensor& b) { return (a - b).abs().max().item<double>(); }

TEST(FusedSsim, EqualsTheStraightforwardFormInValueAndGradients) {
  torch::manual_seed(3);
  for (const auto& size : std::vector<std::vector<int64_t>>{{2, 3, 7, 9}, {1, 1, 2, 2}, {3, 2, 5, 3}}) {
    const auto x = torch::rand(size, torch::kFloat64), weight = torch::rand(size, torch::kFloat64);
    // y: x plus a little noise (small distances) and some pixels far away (large ones).
    auto y = (x + 0.05 * torch::randn(size, torch::kFloat64)).clamp(0, 1);
    y.view(-1).narrow(0, 0, y.numel() / 3).uniform_(0, 1);
    const auto fused = run(ssim_distance, x, y, weight), ref = run(ssim_distance_reference, x, y, weight);
    EXPECT_LT(max_diff(fused.value, ref.value), 1e-12) << size;
    EXPECT_LT(max_diff(fused.gx, ref.gx), 1e-10) << size;
    EXPECT_LT(max_diff(fused.gy, ref.gy), 1e-10) << size;
    EXPECT_GT(ref.gx.abs().max().item<double>(), 1e-3);  // the gradients compared are not all zero
  }
  // In float, as training runs it.
  const auto x = torch::rand({4, 3, 16, 52}), y = torch::rand({4, 3, 16, 52}), w = torch::rand({4, 3, 16, 52});
  const auto fused = run(ssim_distance, x, y, w), ref = run(ssim_distance_reference, x, y, w);
  EXPECT_LT(max_diff(fused.value, ref.value), 1e-5);
  EXPECT_LT(max_diff(fused.gx, ref.gx), 1e-5 * ref.gx.abs().max().item<double>() + 1e-6);
}

TEST(FusedSsim, IdenticalImagesAreAtDistanceZeroAndOnlyTheNeededGradientIsFormed) {
  const auto x = torch::rand({1, 3, 6, 8}, torch::kFloat64);
  EXPECT_LT(ssim_distance(x, x).abs().max().item<double>(), 1e-12);
  auto warped = x.clone().requires_grad_(true);
  const auto target = torch::rand({1, 3, 6, 8}, torch::kFloat64);  // data: no gradient wanted
  ssim_distance(warped, target).sum().backward();
  EXPECT_TRUE(warped.grad().defined());
  EXPECT_FALSE(target.grad().defined());
  EXPECT_THROW(ssim_distance(x, x.narrow(3, 0, 4)), c10::Error);
}

// The fused photometric error (SSIM and L1 on [0, 1], averaged over
// channels) against photometric_error_reference's ATen ops.
Grads run_photometric(Tensor (*photo)(const Tensor&, const Tensor&, double), const Tensor& x0, const Tensor& y0,
                      const Tensor& weight, double alpha) {
  auto x = x0.clone().requires_grad_(true), y = y0.clone().requires_grad_(true);
  const auto v = photo(x, y, alpha);
  (v * weight).sum().backward();
  return {v.detach(), x.grad(), y.grad()};
}

TEST(FusedPhotometric, EqualsTheStraightforwardFormInValueAndGradients) {
  torch::manual_seed(5);
  for (const double alpha : {0.85, 0.3, 1.0}) {
    for (const auto& size : std::vector<std::vector<int64_t>>{{2, 3, 7, 9}, {1, 1, 2, 2}, {3, 2, 5, 3}}) {
      const auto x = torch::rand(size, torch::kFloat64) * 2 - 1;
      std::vector<int64_t> one = size;
      one[1] = 1;
      const auto weight = torch::rand(one, torch::kFloat64);
      auto y = (x + 0.1 * torch::randn(size, torch::kFloat64)).clamp(-1, 1);
      y.view(-1).narrow(0, 0, y.numel() / 3).uniform_(-1, 1);
      const auto fused = run_photometric(photometric_error_fused, x, y, weight, alpha),
                 ref = run_photometric(photometric_error_reference, x, y, weight, alpha);
      ASSERT_EQ(fused.value.sizes(), ref.value.sizes());
      EXPECT_LT(max_diff(fused.value, ref.value), 1e-12) << size << " alpha " << alpha;
      EXPECT_LT(max_diff(fused.gx, ref.gx), 1e-10) << size << " alpha " << alpha;
      EXPECT_LT(max_diff(fused.gy, ref.gy), 1e-10) << size << " alpha " << alpha;
      EXPECT_GT(ref.gx.abs().max().item<double>(), 1e-3);
    }
  }
  // In float at the demo's scale-1 size, through photometric_error (the loss's entry point).
  const auto x = torch::rand({24, 3, 32, 104}) * 2 - 1, y = torch::rand({24, 3, 32, 104}) * 2 - 1,
             w = torch::rand({24, 1, 32, 104});
  const auto fused = run_photometric(photometric_error, x, y, w, 0.85),
             ref = run_photometric(photometric_error_reference, x, y, w, 0.85);
  EXPECT_LT(max_diff(fused.value, ref.value), 1e-5);
  EXPECT_LT(max_diff(fused.gx, ref.gx), 1e-5 * ref.gx.abs().max().item<double>() + 1e-7);
  // photometric_error on the CPU is the fused kernel.
  EXPECT_TRUE(torch::equal(photometric_error(x, y, 0.85), photometric_error_fused(x, y, 0.85)));
}

// The form training used before the photometric kernel: ATen's map to [0, 1],
// weights and channel mean around the fused SSIM.
Tensor photometric_with_aten_ops(const Tensor& warped, const Tensor& target, double alpha) {
  const auto w = (warped + 1) * 0.5, t = (target + 1) * 0.5;
  return (alpha * ssim_distance(w, t) + (1 - alpha) * (w - t).abs()).mean(1, true);
}

// The kernel does each element's operations in ATen's order, so a training run
// is the same to the bit as before it (its speed: BENCHMARKS.md).
TEST(FusedPhotometric, IsBitForBitTheAtenFormInFloat) {
  torch::manual_seed(7);
  for (int s = 0; s < 4; ++s) {
    const int64_t h = 64 >> s, w = 208 >> s;
    const auto x = torch::rand({6, 3, h, w}) * 2 - 1;
    auto y = (x + 0.05 * torch::randn({6, 3, h, w})).clamp(-1, 1);
    y.narrow(0, 0, 2).uniform_(-1, 1);
    // A sparse gradient, as the minimum over sources leaves.
    const auto g = torch::rand({6, 1, h, w}) * (torch::rand({6, 1, h, w}) < 0.2).to(torch::kFloat);
    auto run_g = [&](Tensor (*photo)(const Tensor&, const Tensor&, double)) {
      auto xg = x.clone().requires_grad_(true), yg = y.clone().requires_grad_(true);
      const auto v = photo(xg, yg, 0.85);
      v.backward(g);
      return Grads{v.detach(), xg.grad(), yg.grad()};
    };
    const auto fused = run_g(photometric_error_fused), aten = run_g(photometric_with_aten_ops);
    EXPECT_TRUE(torch::equal(fused.value, aten.value)) << "scale " << s << ": " << max_diff(fused.value, aten.value);
    EXPECT_TRUE(torch::equal(fused.gx, aten.gx)) << "scale " << s << ": " << max_diff(fused.gx, aten.gx);
    EXPECT_TRUE(torch::equal(fused.gy, aten.gy)) << "scale " << s << ": " << max_diff(fused.gy, aten.gy);
    EXPECT_GT(aten.gx.abs().max().item<double>(), 1e-4);
  }
}

TEST(FusedPhotometric, RefusesMismatchedImages) {
  const auto x = torch::rand({1, 3, 6, 8});
  EXPECT_THROW(photometric_error_fused(x, x.narrow(3, 0, 4), 0.85), c10::Error);
  EXPECT_THROW(photometric_error_fused(x, x.to(torch::kFloat64), 0.85), c10::Error);
  EXPECT_THROW(photometric_error_fused(x, x, 1.5), c10::Error);
  const auto elsewhere = torch::empty({1, 3, 6, 8}, torch::TensorOptions().device(torch::kMeta));
  EXPECT_THROW(photometric_error_fused(x, elsewhere, 0.85), c10::Error);  // not read from the CPU
}

}  // namespace
}  // namespace sfm::losses
