#include "geometry/warp.h"

#include <gtest/gtest.h>

#include "tests/gradcheck.h"

namespace sfm::geometry {
namespace {

torch::Tensor make_K(int64_t b, double f, double cx, double cy, torch::Dtype dtype = torch::kFloat) {
  return torch::tensor({{f, 0.0, cx}, {0.0, f, cy}, {0.0, 0.0, 1.0}}, dtype).expand({b, 3, 3}).contiguous();
}

torch::Tensor translation(int64_t b, double tx, double ty, double tz, torch::Dtype dtype = torch::kFloat) {
  auto T = torch::zeros({b, 3, 4}, dtype);
  T.narrow(2, 0, 3).copy_(torch::eye(3, dtype));
  T.select(2, 3).copy_(torch::tensor({tx, ty, tz}, dtype));
  return T;
}

// A smooth, non-periodic test image [B,C,H,W].
torch::Tensor smooth_image(int64_t b, int64_t c, int64_t h, int64_t w, torch::Dtype dtype = torch::kFloat) {
  const auto g = pixel_grid(h, w, torch::TensorOptions().dtype(dtype));
  const auto u = g.select(1, 0), v = g.select(1, 1);
  std::vector<torch::Tensor> chans;
  for (int64_t k = 0; k < c; ++k) chans.push_back(torch::sin(0.31 * u + 0.17 * v + k) + 0.01 * u);
  return torch::stack(chans, 1).expand({b, c, h, w}).contiguous();
}

TEST(Warp, PixelGridHoldsColumnRowOne) {
  const auto g = pixel_grid(3, 4, torch::TensorOptions());
  ASSERT_EQ(g.sizes(), (std::vector<int64_t>{1, 3, 3, 4}));
  EXPECT_EQ(g[0][0][2][3].item<float>(), 3.0f);  // u = column
  EXPECT_EQ(g[0][1][2][3].item<float>(), 2.0f);  // v = row
  EXPECT_EQ(g[0][2][1][1].item<float>(), 1.0f);
}

TEST(Warp, IdentityPoseReturnsSourceExactly) {
  for (int64_t b : {1, 2, 5}) {
    const auto src = torch::rand({b, 3, 12, 20});
    const auto depth = torch::rand({b, 1, 12, 20}) * 50 + 1;
    const auto res = inverse_warp(src, depth, translation(b, 0, 0, 0), make_K(b, 15, 9.5, 5.5));
    EXPECT_LT((res.warped - src).abs().max().item<float>(), 1e-5) << "batch " << b;
    EXPECT_EQ(res.valid.min().item<float>(), 1.0f);
    ASSERT_EQ(res.valid.sizes(), (std::vector<int64_t>{b, 1, 12, 20}));
  }
}

TEST(Warp, XTranslationOverPlaneShiftsByFocalTimesTOverZ) {
  // Source = a horizontal ramp, so bilinear sampling is exact: warped - target = slope * shift.
  const int64_t h = 10, w = 40;
  const double f = 100, t = 0.2, Z = 10;  // shift f * t / Z = 2 px
  const auto ramp = pixel_grid(h, w, torch::TensorOptions().dtype(torch::kDouble)).narrow(1, 0, 1) * 0.5;
  const auto depth = torch::full({1, 1, h, w}, Z, torch::kDouble);
  const auto res = inverse_warp(ramp, depth, translation(1, t, 0, 0, torch::kDouble),
                                make_K(1, f, 19.5, 4.5, torch::kDouble));
  const auto inner = [&](const torch::Tensor& x) { return x.narrow(3, 0, w - 3); };
  const auto shift = (inner(res.warped) - inner(ramp)) / 0.5;
  EXPECT_NEAR(shift.min().item<double>(), f * t / Z, 1e-9);
  EXPECT_NEAR(shift.max().item<double>(), f * t / Z, 1e-9);
  // The last two columns map outside the source: invalid, and zero with zeros padding.
  EXPECT_EQ(res.valid.narrow(3, w - 2, 2).max().item<double>(), 0.0);
  EXPECT_EQ(res.warped.narrow(3, w - 2, 2).abs().max().item<double>(), 0.0);
  EXPECT_EQ(res.valid.narrow(3, 0, w - 2).min().item<double>(), 1.0);
  // Border padding repeats the edge instead.
  const auto border = inverse_warp(ramp, depth, translation(1, t, 0, 0, torch::kDouble),
                                   make_K(1, f, 19.5, 4.5, torch::kDouble), Padding::Border);
  EXPECT_NEAR(border.warped[0][0][0][w - 1].item<double>(), 0.5 * (w - 1), 1e-9);
}

TEST(Warp, IntegerShiftMovesColumnsOfAnyImage) {
  // f * t / Z = 3 px exactly: every valid target column equals source column + 3.
  const auto src = torch::rand({2, 3, 8, 16}, torch::kDouble);
  const auto depth = torch::full({2, 1, 8, 16}, 5.0, torch::kDouble);
  const auto res = inverse_warp(src, depth, translation(2, 0.3, 0, 0, torch::kDouble),
                                make_K(2, 50, 7.5, 3.5, torch::kDouble));
  EXPECT_LT((res.warped.narrow(3, 0, 13) - src.narrow(3, 3, 13)).abs().max().item<double>(), 1e-9);
}

TEST(Warp, ProjectOfUnprojectIsIdentityOverRandomDepths) {
  torch::manual_seed(5);
  for (int64_t b : {1, 2, 5}) {
    const auto K = make_K(b, 120, 31.5, 23.5, torch::kDouble);
    const auto depth = torch::rand({b, 1, 24, 32}, torch::kDouble) * 100 + 0.1;
    const auto points = pixel_to_camera(depth, invert_intrinsics(K));
    EXPECT_TRUE(torch::allclose(points.select(1, 2).unsqueeze(1), depth));
    const auto proj = camera_to_pixel(points, K.matmul(translation(b, 0, 0, 0, torch::kDouble)));
    const auto grid = pixel_grid(24, 32, torch::TensorOptions().dtype(torch::kDouble)).narrow(1, 0, 2);
    EXPECT_LT((proj.pixels - grid).abs().max().item<double>(), 1e-9) << "batch " << b;
    EXPECT_TRUE(torch::allclose(proj.depth, depth));
  }
}

TEST(Warp, BatchElementsAreIndependent) {
  torch::manual_seed(6);
  const int64_t b = 5;
  const auto src = torch::rand({b, 3, 10, 14});
  const auto depth = torch::rand({b, 1, 10, 14}) * 10 + 2;
  const auto pose = torch::randn({b, 6}) * 0.05;
  const auto K = make_K(b, 20, 6.5, 4.5);
  const auto all = inverse_warp_pose(src, depth, pose, K);
  for (int64_t i = 0; i < b; ++i) {
    const auto one = inverse_warp_pose(src.narrow(0, i, 1), depth.narrow(0, i, 1), pose.narrow(0, i, 1),
                                       K.narrow(0, i, 1));
    EXPECT_TRUE(torch::allclose(all.warped.narrow(0, i, 1), one.warped, 1e-5, 1e-6)) << i;
    EXPECT_TRUE(torch::equal(all.valid.narrow(0, i, 1), one.valid)) << i;
  }
}

TEST(Warp, GradientMatchesFiniteDifferencesForDepthAndPose) {
  torch::manual_seed(7);
  const auto src = smooth_image(2, 3, 9, 13, torch::kDouble);
  const auto weights = torch::rand({2, 3, 9, 13}, torch::kDouble);
  const auto K = make_K(2, 12, 6, 4, torch::kDouble);
  const auto depth0 = torch::rand({2, 1, 9, 13}, torch::kDouble) * 5 + 3;
  const auto pose0 = torch::tensor({{0.05, -0.02, 0.1, 0.01, 0.02, -0.015},
                                    {-0.03, 0.01, -0.05, -0.02, 0.01, 0.03}},
                                   torch::kDouble);
  for (auto mode : {RotationMode::Euler, RotationMode::Quaternion}) {
    auto f = [&](const std::vector<torch::Tensor>& in) {
      return (inverse_warp_pose(src, in[0], in[1], K, mode, Padding::Border).warped * weights).sum();
    };
    EXPECT_LT(testing::max_gradient_error(f, {depth0, pose0}, 40), 1e-5);
  }
}

TEST(Warp, ShapeChecksNameTheArgument) {
  try {
    inverse_warp(torch::zeros({1, 3, 4, 4}), torch::zeros({1, 2, 4, 4}), translation(1, 0, 0, 0),
                 make_K(1, 1, 1, 1));
    FAIL() << "expected an error";
  } catch (const c10::Error& e) {
    EXPECT_NE(std::string(e.what()).find("tgt_depth"), std::string::npos) << e.what();
  }
  EXPECT_THROW(inverse_warp(torch::zeros({1, 3, 4, 4}), torch::ones({1, 1, 4, 4}), translation(2, 0, 0, 0),
                            make_K(1, 1, 1, 1)),
               c10::Error);
}

}  // namespace
}  // namespace sfm::geometry
