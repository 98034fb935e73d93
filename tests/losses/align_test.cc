#include "losses/align.h"

#include <gtest/gtest.h>

#include <cmath>

#include "geometry/transforms.h"
#include "geometry/warp.h"

namespace sfm::losses {
namespace {

namespace F = torch::nn::functional;
using torch::Tensor;

// A smooth random texture [B,3,H,W] in [-1, 1]: noise blurred so that its
// gradients reach a few pixels, as the alignment's descent needs.
Tensor texture(int64_t b, int64_t h, int64_t w) {
  auto x = torch::rand({b, 3, h / 4 + 1, w / 4 + 1}) * 2 - 1;
  x = F::interpolate(
      x, F::InterpolateFuncOptions().size(std::vector<int64_t>{h, w}).mode(torch::kBicubic).align_corners(true));
  return x.clamp(-1, 1);
}

// Two snippets of one source each, whose targets are exactly their sources
// seen through a known motion (the target synthesised from the source with
// the target's depth: a wall above the horizon, the ground below it), so the
// true motion explains every pixel the source sees. One moves forward turning
// one way, the other backward turning the other way.
struct Scene {
  Tensor target, sources, depth, K, truth;  // truth [B,1,4,4] src_from_tgt
};

Scene make_scene(int64_t h, int64_t w) {
  Scene s;
  s.K = torch::tensor({{0.6 * w, 0.0, 0.5 * w}, {0.0, 0.6 * w, 0.5 * h}, {0.0, 0.0, 1.0}})
            .view({1, 3, 3})
            .expand({2, 3, 3});
  auto v = torch::arange(h, torch::kFloat).view({1, 1, h, 1}).expand({2, 1, h, w});
  s.depth = torch::where(v > 0.5 * h + 1, 1.5 * 0.6 * w / (v - 0.5 * h), torch::full_like(v, 20.0)).clamp_max(20.0);
  const auto pose = torch::tensor({{0.05, 0.0, -1.0, 0.0, 0.03, 0.0}, {-0.05, 0.0, 1.0, 0.0, -0.03, 0.0}});
  s.truth = geometry::to_homogeneous(geometry::pose_vec_to_mat(pose)).view({2, 1, 4, 4});
  torch::manual_seed(3);
  const auto src = texture(2, h, w);
  s.target = geometry::inverse_warp(src, s.depth, s.truth.view({2, 4, 4}), s.K).warped;
  s.sources = src.unsqueeze(1);
  return s;
}

double rotation_error(const Tensor& a, const Tensor& b) {
  const auto R =
      torch::matmul(a.narrow(-2, 0, 3).narrow(-1, 0, 3), b.narrow(-2, 0, 3).narrow(-1, 0, 3).transpose(-1, -2));
  const auto tr = R.diagonal(0, -2, -1).sum(-1);
  return torch::acos(((tr - 1) / 2).clamp(-1, 1)).max().item<double>();
}
double translation_error(const Tensor& a, const Tensor& b) {
  return (a.narrow(-2, 0, 3).select(-1, 3) - b.narrow(-2, 0, 3).select(-1, 3)).norm(2, -1).max().item<double>();
}

// A guess turned 0.05 rad the wrong way with 0.6 of the translation: neither
// is a point of the start-up grid (yaws 0.02 apart, scales 1.4 and 2.0 give
// 0.84 and 1.2), so the descent must close what the grid leaves.
Tensor bad_guess(const Tensor& truth) {
  auto guess = truth.clone();
  guess.narrow(-2, 0, 3).select(-1, 3).mul_(0.6);
  const auto ry = geometry::euler_to_matrix(torch::tensor({{0.0, -0.05, 0.0}}));
  for (int64_t i = 0; i < guess.size(0); ++i) {
    guess[i][0].narrow(0, 0, 3) = torch::matmul(ry[0], guess[i][0].narrow(0, 0, 3));
  }
  return guess;
}

TEST(AlignPoses, RecoversTheMotionThatExplainsTheFrames) {
  const auto s = make_scene(48, 144);
  const auto guess = bad_guess(s.truth);
  AlignOptions o;
  o.steps = 40;
  o.lr = 2e-3;
  const auto refined = align_poses(s.target, s.sources, s.depth, s.K, guess, o);
  ASSERT_EQ(refined.sizes(), guess.sizes());
  const double rot_before = rotation_error(guess, s.truth), rot_after = rotation_error(refined, s.truth);
  const double t_before = translation_error(guess, s.truth), t_after = translation_error(refined, s.truth);
  EXPECT_LT(rot_after, 0.1 * rot_before) << rot_before << " -> " << rot_after;
  EXPECT_LT(t_after, 0.1 * t_before) << t_before << " -> " << t_after;
  // Off, it returns the guess untouched.
  o.steps = 0;
  EXPECT_TRUE(torch::equal(align_poses(s.target, s.sources, s.depth, s.K, guess, o), guess));
}

TEST(AlignPoses, RotationOnlyKeepsTheTranslationAndFixesTheTurn) {
  const auto s = make_scene(48, 144);
  auto guess = s.truth.clone();
  const auto ry = geometry::euler_to_matrix(torch::tensor({{0.0, 0.05, 0.0}}));  // off the grid by 0.01
  for (int64_t i = 0; i < 2; ++i) guess[i][0].narrow(0, 0, 3) = torch::matmul(ry[0], guess[i][0].narrow(0, 0, 3));
  AlignOptions o;
  o.steps = 40;
  o.lr = 2e-3;
  o.motion = AlignMotion::rotation;
  const auto refined = align_poses(s.target, s.sources, s.depth, s.K, guess, o);
  EXPECT_TRUE(torch::allclose(refined.narrow(-2, 0, 3).select(-1, 3), guess.narrow(-2, 0, 3).select(-1, 3)));
  EXPECT_LT(rotation_error(refined, s.truth), 0.1 * rotation_error(guess, s.truth));
}

// A car's motion under the vehicle model: the source camera turned by `yaw`
// and `dist` along the optical axis turned by yaw / 2 (src_from_tgt [4,4]).
Tensor arc_motion(double yaw, double dist) {
  const auto R = geometry::euler_to_matrix(torch::tensor({{0.0, yaw, 0.0}}));
  const auto c = torch::tensor({{std::sin(yaw / 2) * dist}, {0.0}, {std::cos(yaw / 2) * dist}}).view({1, 3, 1});
  return geometry::invert_rigid(geometry::to_homogeneous(torch::cat({R, c}, 2)))[0];
}

TEST(AlignPoses, TheVehicleModelRecoversATurnFromAStraightGuess) {
  // Forward turning right and backward turning left; the guess drives
  // straight ahead at 0.6 of the distance, as a pose network that sees no
  // turn does.
  auto s = make_scene(48, 144);
  s.truth = torch::stack({arc_motion(0.06, 1.0), arc_motion(-0.06, -1.0)}).view({2, 1, 4, 4});
  s.target = geometry::inverse_warp(s.sources.squeeze(1), s.depth, s.truth.view({2, 4, 4}), s.K).warped;
  const auto guess = torch::stack({arc_motion(0.0, 0.6), arc_motion(0.0, -0.6)}).view({2, 1, 4, 4});
  AlignOptions o;
  o.steps = 40;
  o.lr = 2e-3;
  o.motion = AlignMotion::vehicle;
  const auto refined = align_poses(s.target, s.sources, s.depth, s.K, guess, o);
  const double rot_before = rotation_error(guess, s.truth), rot_after = rotation_error(refined, s.truth);
  const double t_before = translation_error(guess, s.truth), t_after = translation_error(refined, s.truth);
  EXPECT_LT(rot_after, 0.1 * rot_before) << rot_before << " -> " << rot_after;
  EXPECT_LT(t_after, 0.1 * t_before) << t_before << " -> " << t_after;
  // What it returns is a motion of the model: the camera centre lies on the
  // chord, at half the yaw.
  const auto pv = geometry::mat_to_pose_vec(geometry::invert_rigid(refined.view({2, 4, 4})));  // (centre, angles)
  const auto chord = geometry::euler_to_matrix(pv.narrow(1, 3, 3) * 0.5).select(2, 2);
  const auto centre = pv.narrow(1, 0, 3);
  EXPECT_LT(torch::linalg_cross(centre, chord, 1).abs().max().item<double>(), 1e-5);  // parallel to the chord
  // With the sources' frame offsets the snippet moves at one speed (here one
  // source a snippet, so that speed is its distance): the same answer.
  o.offsets = {1.0};
  const auto together = align_poses(s.target, s.sources, s.depth, s.K, guess, o);
  EXPECT_LT(rotation_error(together, s.truth), 0.1 * rot_before);
  EXPECT_LT(translation_error(together, s.truth), 0.1 * t_before);
  o.offsets = {-1.0, 1.0};  // two offsets for one source
  EXPECT_THROW(align_poses(s.target, s.sources, s.depth, s.K, guess, o), std::invalid_argument);
  o.offsets = {0.0};  // the target's own frame
  EXPECT_THROW(align_poses(s.target, s.sources, s.depth, s.K, guess, o), std::invalid_argument);
}

TEST(AlignPoses, TheDepthsUnitsDoNotMatter) {
  // Depth and translation scaled together describe the same frames: the
  // alignment (which divides both by the depth's median) gives the same
  // motion, scaled.
  const auto s = make_scene(48, 144);
  const auto guess = bad_guess(s.truth);
  AlignOptions o;
  o.steps = 20;
  const auto a = align_poses(s.target, s.sources, s.depth, s.K, guess, o);
  auto guess10 = guess.clone();
  guess10.narrow(-2, 0, 3).select(-1, 3).mul_(10);
  const auto b = align_poses(s.target, s.sources, s.depth * 10, s.K, guess10, o);
  EXPECT_LT(rotation_error(a, b), 1e-4);
  const auto ta = a.narrow(-2, 0, 3).select(-1, 3), tb = b.narrow(-2, 0, 3).select(-1, 3);
  EXPECT_LT((ta * 10 - tb).abs().max().item<double>(), 1e-3 * tb.abs().max().item<double>());
}

TEST(AlignPoses, RejectsMisshapenInput) {
  const auto s = make_scene(16, 48);
  AlignOptions o;
  o.steps = 1;
  EXPECT_THROW(align_poses(s.target, s.sources, s.depth, s.K, s.truth.view({2, 4, 4}), o), std::invalid_argument);
  o.levels = 0;
  EXPECT_THROW(align_poses(s.target, s.sources, s.depth, s.K, s.truth, o), std::invalid_argument);
}

}  // namespace
}  // namespace sfm::losses
