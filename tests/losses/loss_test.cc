#include "losses/loss.h"
#include "geometry/transforms.h"
#include "geometry/warp.h"

#include <gtest/gtest.h>

#include <cmath>

namespace sfm::losses {
namespace {

using torch::Tensor;

Tensor make_K(int64_t b, double f, double cx, double cy) {
  return torch::tensor({{f, 0.0, cx}, {0.0, f, cy}, {0.0, 0.0, 1.0}}, torch::kDouble).expand({b, 3, 3}).contiguous();
}

// Disparity pyramid, constant value d.
std::vector<Tensor> constant_disp(int64_t b, int64_t h, int64_t w, double d) {
  std::vector<Tensor> out;
  for (int64_t s = 0; s < 4; ++s) out.push_back(torch::full({b, 1, h >> s, w >> s}, d, torch::kDouble));
  return out;
}

// Horizontal ramp image [B,3,H,W] in [-1, 1]: bilinear sampling is exact on it,
// and area downsampling keeps it a ramp.
Tensor ramp(int64_t b, int64_t h, int64_t w) {
  auto u = torch::arange(w, torch::kDouble).view({1, 1, 1, w}).expand({b, 3, h, w});
  return (u / (w - 1) * 2 - 1).contiguous();
}

TEST(Smoothness, ConstantAndLinearMapsHaveNone) {
  const auto c = torch::full({2, 1, 8, 8}, 3.0);
  EXPECT_EQ(second_order_smoothness(c).item<float>(), 0.0f);
  EXPECT_NEAR(edge_aware_smoothness(c, torch::rand({2, 3, 8, 8})).item<float>(), 0.0f, 1e-7);
  // A linear map has zero second derivatives but non-zero first ones.
  const auto lin = torch::arange(8, torch::kFloat).view({1, 1, 1, 8}).expand({1, 1, 8, 8}).contiguous() + 1;
  EXPECT_NEAR(second_order_smoothness(lin).item<float>(), 0.0f, 1e-6);
  EXPECT_GT(edge_aware_smoothness(lin, torch::zeros({1, 3, 8, 8})).item<float>(), 0.1f);
}

TEST(Smoothness, QuadraticMapHasSecondDerivativeTwo) {
  const auto x = torch::arange(10, torch::kDouble);
  const auto quad = (x * x).view({1, 1, 1, 10}).expand({1, 1, 6, 10}).contiguous();
  EXPECT_NEAR(second_order_smoothness(quad).item<double>(), 2.0, 1e-12);  // only d_xx = 2
}

TEST(Smoothness, EdgeAwareIsDampedByImageEdges) {
  const auto disp = torch::rand({1, 1, 8, 8}) + 1;
  const auto flat = edge_aware_smoothness(disp, torch::zeros({1, 3, 8, 8}));
  const auto edgy = edge_aware_smoothness(disp, torch::rand({1, 3, 8, 8}) * 10);
  EXPECT_LT(edgy.item<float>(), flat.item<float>());
}

TEST(Explainability, RegulariserValues) {
  // Confident "explainable" logits: cross-entropy against label 1 vanishes.
  auto logits = torch::zeros({2, 4, 5, 5});
  logits.narrow(1, 1, 1).fill_(50);
  logits.narrow(1, 3, 1).fill_(50);
  EXPECT_NEAR(explainability_regulariser(logits).item<float>(), 0.0, 1e-6);
  // Equal logits: -log(1/2) per source, summed over the two sources.
  EXPECT_NEAR(explainability_regulariser(torch::zeros({2, 4, 5, 5})).item<float>(), 2 * std::log(2.0), 1e-6);
}

TEST(Photometric, SsimOfIdenticalImagesIsZeroAndOfDifferentOnesPositive) {
  const auto x = torch::rand({1, 3, 10, 10});
  EXPECT_NEAR(ssim_distance(x, x).max().item<float>(), 0.0, 1e-5);
  EXPECT_GT(ssim_distance(x, torch::rand({1, 3, 10, 10})).mean().item<float>(), 0.1);
  EXPECT_NEAR(photometric_error(x, x + 0.5, 0.0).mean().item<float>(), 0.5, 1e-6);
}

struct Scene {
  Tensor target, sources, K, pose;
  std::vector<Tensor> disp;
};

// A fronto-parallel plane at depth 10; source i is the target seen from a
// camera shifted by t_i along x, so the true pose warps it back exactly.
Scene plane_scene(int64_t b = 2) {
  const int64_t h = 32, w = 64;
  const double f = 40, Z = 10;
  Scene s;
  s.K = make_K(b, f, 31.5, 15.5);
  s.target = ramp(b, h, w);
  // I_s(u) = I_t(u - f t / Z): a ramp shifted by 1 and -1 px (t = +-0.25).
  const double slope = 2.0 / (w - 1);
  s.sources = torch::stack({s.target - slope * 1.0, s.target + slope * 1.0}, 1);
  s.pose = torch::zeros({b, 2, 6}, torch::kDouble);
  s.pose.select(1, 0).select(1, 0).fill_(0.25);
  s.pose.select(1, 1).select(1, 0).fill_(-0.25);
  s.disp = constant_disp(b, h, w, 1.0 / Z);
  return s;
}

TEST(SfmLoss, PerfectWarpGivesZeroPhotometricLossAtValidPixels) {
  auto s = plane_scene();
  LossOptions o;
  o.validity_mask = true;
  o.padding = geometry::Padding::Zeros;
  const auto t = sfm_loss(s.target, s.sources, s.K, s.disp, s.pose, {}, o);
  EXPECT_NEAR(t.photometric.item<double>(), 0.0, 1e-9);
  EXPECT_NEAR(t.smoothness.item<double>(), 0.0, 1e-12);  // constant disparity
  EXPECT_EQ(t.explainability.item<double>(), 0.0);       // no mask
  // The wrong pose is clearly worse.
  const auto wrong = sfm_loss(s.target, s.sources, s.K, s.disp, -s.pose, {}, o);
  EXPECT_GT(wrong.photometric.item<double>(), 0.05);
  EXPECT_EQ(t.warped.sizes().vec(), (std::vector<int64_t>{2, 2, 3, 32, 64}));
}

TEST(SfmLoss, DecodesThePoseAsItsRotationModeSays) {
  // The same motion (the plane scene's shift and a yaw of 0.05 rad) encoded
  // as Euler angles and as a quaternion's vector part (tan(theta / 2) with
  // qw = 1) costs the same, each decoded by its own mode; the quaternion
  // vector read as Euler angles is another motion and costs more.
  auto s = plane_scene(1);
  LossOptions o;
  o.validity_mask = true;
  auto euler = s.pose.clone(), quat = s.pose.clone();
  euler.select(2, 4).fill_(0.05);
  quat.select(2, 4).fill_(std::tan(0.025));
  ASSERT_TRUE(torch::allclose(geometry::pose_vec_to_mat(euler.reshape({2, 6}), geometry::RotationMode::Euler),
                              geometry::pose_vec_to_mat(quat.reshape({2, 6}), geometry::RotationMode::Quaternion),
                              1e-9, 1e-12));
  const double by_euler = sfm_loss(s.target, s.sources, s.K, s.disp, euler, {}, o).photometric.item<double>();
  const double by_quat = sfm_loss(s.target, s.sources, s.K, s.disp, quat, {}, o, geometry::RotationMode::Quaternion)
                             .photometric.item<double>();
  EXPECT_NEAR(by_quat, by_euler, 1e-9);
  EXPECT_GT(by_euler, 1e-3);  // the yaw is not the scene's motion: a cost to compare
  const double misread = sfm_loss(s.target, s.sources, s.K, s.disp, quat, {}, o).photometric.item<double>();
  EXPECT_LT(misread, by_euler);  // tan(0.025) read as an angle: a smaller yaw, nearer the scene's zero
}

TEST(SfmLoss, DispNormMakesTheWarpBlindToTheDisparitysScale) {
  // The plane's true disparity is 0.1: with disp_norm 0.1 the warp sees it
  // whatever scale the network predicts it at; without, 7 x is a wrong depth.
  auto s = plane_scene();
  std::vector<Tensor> scaled;
  for (const auto& d : s.disp) scaled.push_back(7.0 * d);
  LossOptions o;
  o.validity_mask = true;
  o.smooth_weight = 0;
  const double wrong = sfm_loss(s.target, s.sources, s.K, scaled, s.pose, {}, o).photometric.item<double>();
  EXPECT_GT(wrong, 0.05);
  o.disp_norm = 0.1;
  EXPECT_NEAR(sfm_loss(s.target, s.sources, s.K, scaled, s.pose, {}, o).photometric.item<double>(), 0.0, 1e-9);
  o.full_res_warp = true;
  EXPECT_NEAR(sfm_loss(s.target, s.sources, s.K, scaled, s.pose, {}, o).photometric.item<double>(), 0.0, 1e-9);
}

TEST(SfmLoss, ReferenceLossHasOutOfImageErrorOnlyAtTheBorder) {
  // Zero padding without the validity mask (the reference): only the one
  // column that leaves the image contributes.
  auto s = plane_scene(1);
  LossOptions o;
  o.num_scales = 1;
  const auto t = sfm_loss(s.target, s.sources, s.K, s.disp, s.pose, {}, o);
  EXPECT_GT(t.photometric.item<double>(), 0.0);
  EXPECT_LT(t.photometric.item<double>(), 2.0 / 64 * 1.1);  // one column of |I| <= 1 per source
}

TEST(SfmLoss, AllOnesMaskGivesZeroRegulariserAndWeighsTheError) {
  auto s = plane_scene(1);
  std::vector<Tensor> logits;
  for (int64_t k = 0; k < 4; ++k) {
    auto l = torch::zeros({1, 4, 32 >> k, 64 >> k}, torch::kDouble);
    l.narrow(1, 1, 1).fill_(60);
    l.narrow(1, 3, 1).fill_(60);
    logits.push_back(l);
  }
  LossOptions o;
  const auto masked = sfm_loss(s.target, s.sources, s.K, s.disp, -s.pose, logits, o);
  const auto plain = sfm_loss(s.target, s.sources, s.K, s.disp, -s.pose, {}, o);
  EXPECT_NEAR(masked.explainability.item<double>(), 0.0, 1e-12);
  EXPECT_NEAR(masked.photometric.item<double>(), plain.photometric.item<double>(), 1e-12);
  // A mask of 1/2 halves the photometric term and costs lambda_e * 4 scales * 2 sources * log 2.
  std::vector<Tensor> half;
  for (auto& l : logits) half.push_back(torch::zeros_like(l));
  const auto h = sfm_loss(s.target, s.sources, s.K, s.disp, -s.pose, half, o);
  EXPECT_NEAR(h.photometric.item<double>(), 0.5 * plain.photometric.item<double>(), 1e-9);
  EXPECT_NEAR(h.explainability.item<double>(), 0.2 * 4 * 2 * std::log(2.0), 1e-9);
  EXPECT_NEAR(h.total.item<double>(), h.photometric.item<double>() + h.explainability.item<double>() +
                                          h.smoothness.item<double>(), 1e-12);
}

TEST(SfmLoss, SmoothnessWeightsPerScale) {
  // Disparity x^2 at every scale: second-order smoothness 2 per scale.
  auto s = plane_scene(1);
  std::vector<Tensor> disp;
  for (int64_t k = 0; k < 4; ++k) {
    const auto x = torch::arange(64 >> k, torch::kDouble);
    disp.push_back((x * x + 1).view({1, 1, 1, 64 >> k}).expand({1, 1, 32 >> k, 64 >> k}).contiguous());
  }
  LossOptions o;
  const double ref = sfm_loss(s.target, s.sources, s.K, disp, s.pose, {}, o).smoothness.item<double>();
  EXPECT_NEAR(ref, 0.5 * 2 * (1 + 0.5 + 0.25 + 0.125), 1e-9);
  // Smoothness on depth (the port's /2.3 schedule): depth = x^2 + 1 when disparity = 1 / (x^2 + 1).
  for (auto& d : disp) d = 1.0 / d;
  o.smooth_on_depth = true;
  const double port = sfm_loss(s.target, s.sources, s.K, disp, s.pose, {}, o).smoothness.item<double>();
  EXPECT_NEAR(port, 0.5 * 2 * (1 + 1 / 2.3 + 1 / (2.3 * 2.3) + 1 / (2.3 * 2.3 * 2.3)), 1e-6);
}

TEST(SfmLoss, MinimumReprojectionPicksTheBestSource) {
  auto s = plane_scene(1);
  auto pose = s.pose.clone();
  pose.select(1, 1).select(1, 0).fill_(0.25);  // the second source's pose is wrong
  LossOptions o;
  o.validity_mask = true;
  o.num_scales = 1;
  const double mean_loss = sfm_loss(s.target, s.sources, s.K, s.disp, pose, {}, o).photometric.item<double>();
  o.min_reprojection = true;
  const double min_loss = sfm_loss(s.target, s.sources, s.K, s.disp, pose, {}, o).photometric.item<double>();
  EXPECT_GT(mean_loss, 0.02);
  EXPECT_NEAR(min_loss, 0.0, 1e-9);
}

TEST(SfmLoss, MinimumReprojectionTakesTheSourcesThatSeeThePixel) {
  // Source 0 is exact but its 10 px shift leaves the image for the last 10
  // columns; source 1 is seen everywhere with error 0.1. Where source 0 does
  // not see the pixel the minimum is source 1's 0.1, not the zero of the mask.
  auto s = plane_scene(1);
  const double slope = 2.0 / 63;
  const auto seen_everywhere = s.target + 0.1;
  const auto shifted = s.target - 10 * slope;
  auto pose = torch::zeros({1, 2, 6}, torch::kDouble);
  pose.select(1, 0).select(1, 0).fill_(2.5);  // f t / Z = 40 * 2.5 / 10 = 10 px
  LossOptions o;
  o.num_scales = 1;
  o.validity_mask = true;
  o.min_reprojection = true;
  const auto both = torch::stack({shifted, seen_everywhere}, 1);
  EXPECT_NEAR(sfm_loss(s.target, both, s.K, s.disp, pose, {}, o).photometric.item<double>(), 2 * 0.1 * 10 / 64,
              1e-6);
  // Where no source sees the pixel it costs nothing (not the mask's stand-in).
  auto pose_both = pose.clone();
  pose_both.select(1, 1).select(1, 0).fill_(2.5);
  const auto neither = torch::stack({shifted, shifted}, 1);
  EXPECT_NEAR(sfm_loss(s.target, neither, s.K, s.disp, pose_both, {}, o).photometric.item<double>(), 0.0, 1e-9);
}

// plane_scene's motion with the two sources' x translations set to t0 and t1
// (f t / Z = 4 t pixels).
torch::Tensor sideways(const Scene& s, double t0, double t1) {
  auto pose = s.pose.clone();
  pose.select(1, 0).select(1, 0).fill_(t0);
  pose.select(1, 1).select(1, 0).fill_(t1);
  return pose;
}

// One scale of plain L1 with the validity mask, no smoothness.
LossOptions validity_masked_l1() {
  LossOptions o;
  o.num_scales = 1;
  o.smooth_weight = 0;
  o.validity_mask = true;
  return o;
}

TEST(SfmLoss, ValidPixelMeanAveragesEachSourceOverThePixelsItSees) {
  // A sideways motion that sends a quarter of the target out of the sources:
  // averaged over all pixels the out-of-view quarter costs 0 and lowers the
  // loss; averaged over the pixels each source sees it does not.
  auto s = plane_scene(1);
  const auto pose = sideways(s, 4.0, -4.0);  // 16 px of 64 each way
  LossOptions o = validity_masked_l1();
  const auto all = sfm_loss(s.target, s.sources, s.K, s.disp, pose, {}, o);
  const auto valid = all.valid.select(2, 0);                                   // [B,N,h,w]
  const auto err = (all.warped - s.target.unsqueeze(1)).abs().mean(2) * valid;  // L1, 0 outside
  const double seen = valid.mean().item<double>();
  EXPECT_GT(seen, 0.70);
  EXPECT_LT(seen, 0.80);
  EXPECT_NEAR(all.photometric.item<double>(), err.mean({0, 2, 3}).sum().item<double>(), 1e-9);
  o.valid_pixel_mean = true;
  const auto mean_seen = sfm_loss(s.target, s.sources, s.K, s.disp, pose, {}, o);
  EXPECT_NEAR(mean_seen.photometric.item<double>(),
              (err.sum({0, 2, 3}) / valid.sum({0, 2, 3})).sum().item<double>(), 1e-9);
  EXPECT_GT(mean_seen.photometric.item<double>(), 1.25 * all.photometric.item<double>());
  // Where every pixel is seen the two agree: the true, 1 px motion loses one column only.
  o.automask = true;
  const double true_motion = sfm_loss(s.target, s.sources, s.K, s.disp, s.pose, {}, o).photometric.item<double>();
  EXPECT_NEAR(true_motion, 0.0, 1e-9);
}

TEST(SfmLoss, SharedValidityCountsOnlyPixelsEverySourceSees) {
  // Source 0 moves 16 px sideways (a quarter of the target leaves it), source 1
  // moves 4 px the other way (a sixteenth leaves it, on the other side). With
  // one shared mask each source's error counts only where both see the pixel.
  auto s = plane_scene(1);
  const auto pose = sideways(s, 4.0, -1.0);
  LossOptions o = validity_masked_l1();
  const auto own = sfm_loss(s.target, s.sources, s.K, s.disp, pose, {}, o);
  const auto valid = own.valid.select(2, 0);  // [B,N,h,w], each source's own
  const auto both = std::get<0>(valid.min(1, true));
  const double v0 = valid.select(1, 0).mean().item<double>(), v1 = valid.select(1, 1).mean().item<double>();
  const double shared = both.mean().item<double>();
  ASSERT_LT(shared, std::min(v0, v1) - 0.03);  // the two lose different columns
  const auto err = (own.warped - s.target.unsqueeze(1)).abs().mean(2);  // L1 per source
  EXPECT_NEAR(own.photometric.item<double>(), (err * valid).mean({0, 2, 3}).sum().item<double>(), 1e-9);
  o.shared_validity = true;
  const auto one = sfm_loss(s.target, s.sources, s.K, s.disp, pose, {}, o);
  EXPECT_NEAR(one.photometric.item<double>(), (err * both).mean({0, 2, 3}).sum().item<double>(), 1e-9);
  EXPECT_LT(one.photometric.item<double>(), own.photometric.item<double>() - 1e-4);
}

TEST(SfmLoss, AutomaskIgnoresPixelsTheUnwarpedSourceExplains) {
  // Static camera, static scene: sources equal the target. A wrong pose makes
  // the warp worse than the identity everywhere, so automasking removes it all.
  auto s = plane_scene(1);
  const auto same = torch::stack({s.target, s.target}, 1);
  LossOptions o;
  o.num_scales = 1;
  o.validity_mask = true;
  const double plain = sfm_loss(s.target, same, s.K, s.disp, s.pose, {}, o).photometric.item<double>();
  o.automask = true;
  const double masked = sfm_loss(s.target, same, s.K, s.disp, s.pose, {}, o).photometric.item<double>();
  EXPECT_GT(plain, 0.02);
  EXPECT_LT(masked, 1e-4);
  o.min_reprojection = true;
  EXPECT_LT(sfm_loss(s.target, same, s.K, s.disp, s.pose, {}, o).photometric.item<double>(), 1e-4);
}

TEST(SfmLoss, SsimAndFullResolutionVariantsAreZeroForAPerfectWarp) {
  auto s = plane_scene(1);
  LossOptions o;
  o.validity_mask = true;
  o.padding = geometry::Padding::Border;
  o.ssim_weight = 0.85;
  o.full_res_warp = true;
  o.smoothness = Smoothness::EdgeAwareFirstOrder;
  const auto t = sfm_loss(s.target, s.sources, s.K, s.disp, s.pose, {}, o);
  // SSIM's 3x3 windows reach the one column that leaves the image, so it is
  // not exactly zero there: compare with a wrong pose instead.
  const auto wrong = sfm_loss(s.target, s.sources, s.K, s.disp, -s.pose, {}, o);
  EXPECT_LT(t.photometric.item<double>(), 0.05 * wrong.photometric.item<double>());
  EXPECT_NEAR(t.smoothness.item<double>(), 0.0, 1e-9);
}

TEST(SfmLoss, GradientsFlowToDepthAndPose) {
  torch::manual_seed(8);
  auto s = plane_scene(2);
  s.target = s.target + 0.3 * torch::sin(torch::arange(32 * 64, torch::kDouble).view({1, 1, 32, 64}) * 0.37);
  s.sources = s.sources + 0.3 * torch::sin(torch::arange(32 * 64, torch::kDouble).view({1, 1, 1, 32, 64}) * 0.41);
  std::vector<Tensor> disp;
  for (auto& d : s.disp) disp.push_back((d + 0.01 * torch::rand_like(d)).requires_grad_(true));
  auto pose = (s.pose + 0.01).requires_grad_(true);
  const auto t = sfm_loss(s.target, s.sources, s.K, disp, pose, {}, LossOptions{});
  t.total.backward();
  for (int k = 0; k < 4; ++k) EXPECT_GT(disp[k].grad().abs().sum().item<double>(), 0.0) << "scale " << k;
  EXPECT_GT(pose.grad().abs().sum().item<double>(), 0.0);
  EXPECT_TRUE(torch::isfinite(pose.grad()).all().item<bool>());
}

// The paper's objective written the plain way (one source at a time, each
// scale resized on its own, the reference's mask and regulariser), against
// which the batched sfm_loss (all sources warped in one call per scale) must
// agree in value and in every gradient.
Tensor straightforward_loss(const Tensor& target, const Tensor& sources, const Tensor& K,
                            const std::vector<Tensor>& disp, const Tensor& pose, const std::vector<Tensor>& logits,
                            double smooth_weight, double exp_weight) {
  namespace F = torch::nn::functional;
  const int64_t n = sources.size(1);
  Tensor total = torch::zeros({}, target.options());
  for (int64_t s = 0; s < 4; ++s) {
    const int64_t h = disp[s].size(2), w = disp[s].size(3);
    auto area = [&](const Tensor& x) {
      return F::interpolate(x, F::InterpolateFuncOptions().size(std::vector<int64_t>{h, w}).mode(torch::kArea));
    };
    const Tensor tgt = area(target);
    const Tensor Ks = geometry::intrinsics_at_scale(K, s);
    for (int64_t i = 0; i < n; ++i) {
      const Tensor src = area(sources.select(1, i));
      const Tensor T = geometry::pose_vec_to_mat(pose.select(1, i));
      const auto warp = geometry::inverse_warp(src, 1.0 / disp[s], T, Ks);
      Tensor err = (warp.warped - tgt).abs().mean(1, true);
      const Tensor l = logits[s].narrow(1, 2 * i, 2);
      err = err * torch::softmax(l, 1).narrow(1, 1, 1);
      total = total + err.mean();
      total = total - exp_weight * torch::log_softmax(l, 1).narrow(1, 1, 1).mean();
    }
    total = total + smooth_weight / std::pow(2.0, s) * second_order_smoothness(disp[s]);
  }
  return total;
}

TEST(SfmLoss, BatchedLossAndGradientsEqualTheStraightforwardOnes) {
  torch::manual_seed(11);
  const int64_t b = 2, n = 4, H = 32, W = 64;
  const auto target = torch::rand({b, 3, H, W}, torch::kDouble) * 2 - 1;
  const auto sources = torch::rand({b, n, 3, H, W}, torch::kDouble) * 2 - 1;
  const auto K = make_K(b, 40, 32, 16);
  std::vector<Tensor> d1, d2, l1, l2;
  for (int64_t s = 0; s < 4; ++s) {
    const auto d = 0.2 + torch::rand({b, 1, H >> s, W >> s}, torch::kDouble);
    const auto l = torch::randn({b, 2 * n, H >> s, W >> s}, torch::kDouble);
    d1.push_back(d.clone().requires_grad_(true));
    d2.push_back(d.clone().requires_grad_(true));
    l1.push_back(l.clone().requires_grad_(true));
    l2.push_back(l.clone().requires_grad_(true));
  }
  const auto p = 0.05 * torch::randn({b, n, 6}, torch::kDouble);
  auto p1 = p.clone().requires_grad_(true), p2 = p.clone().requires_grad_(true);
  LossOptions o;
  o.smooth_weight = 0.5;
  o.exp_weight = 0.2;
  const auto fast = sfm_loss(target, sources, K, d1, p1, l1, o).total;
  const auto plain = straightforward_loss(target, sources, K, d2, p2, l2, 0.5, 0.2);
  EXPECT_NEAR(fast.item<double>(), plain.item<double>(), 1e-10);
  fast.backward();
  plain.backward();
  auto close = [](const Tensor& a, const Tensor& b) { return (a - b).abs().max().item<double>(); };
  EXPECT_LT(close(p1.grad(), p2.grad()), 1e-10);
  for (int64_t s = 0; s < 4; ++s) {
    EXPECT_LT(close(d1[s].grad(), d2[s].grad()), 1e-10) << "disparity, scale " << s;
    EXPECT_LT(close(l1[s].grad(), l2[s].grad()), 1e-10) << "mask logits, scale " << s;
  }
}

TEST(SfmLoss, ShapeErrors) {
  auto s = plane_scene(1);
  EXPECT_THROW(sfm_loss(s.target, s.sources, s.K, s.disp, s.pose.narrow(1, 0, 1), {}, LossOptions{}), c10::Error);
  std::vector<Tensor> two(s.disp.begin(), s.disp.begin() + 2);
  EXPECT_THROW(sfm_loss(s.target, s.sources, s.K, two, s.pose, {}, LossOptions{}), c10::Error);
}

}  // namespace
}  // namespace sfm::losses
