// The fused SSIM kernel (losses/ssim.cc) against the straightforward ATen
// form: the same values and the same gradients for both images.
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

}  // namespace
}  // namespace sfm::losses
