#include "losses/align.h"

#include <stdexcept>
#include <tuple>
#include <utility>
#include <vector>

#include "geometry/transforms.h"
#include "geometry/warp.h"
#include "losses/loss.h"

namespace sfm::losses {

namespace F = torch::nn::functional;
using torch::Tensor;

namespace {
Tensor area_resize(const Tensor& x, int64_t h, int64_t w) {
  if (x.size(-2) == h && x.size(-1) == w) return x;
  return F::interpolate(x, F::InterpolateFuncOptions().size(std::vector<int64_t>{h, w}).mode(torch::kArea));
}
// The direction of travel of the vehicle model: the optical axis (z) turned by
// half of the source's orientation in the target's frame (Euler angles [M,3]) -> [M,3].
Tensor chord_direction(const Tensor& alpha) {
  return geometry::euler_to_matrix(alpha * 0.5).select(2, 2);
}

// The vehicle model's src_from_tgt [M,4,4]: the source camera turned by the
// Euler angles alpha [M,3] and displaced by dist [M,1] along its chord.
Tensor vehicle_motion(const Tensor& alpha, const Tensor& dist) {
  const auto centre = (chord_direction(alpha) * dist).unsqueeze(2);
  return geometry::invert_rigid(geometry::to_homogeneous(torch::cat({geometry::euler_to_matrix(alpha), centre}, 2)));
}
}  // namespace

Tensor align_poses(const Tensor& target, const Tensor& sources, const Tensor& depth, const Tensor& K,
                   const Tensor& src_from_tgt, const AlignOptions& o) {
  if (target.dim() != 4 || sources.dim() != 5 || depth.dim() != 4 || src_from_tgt.dim() != 4 ||
      src_from_tgt.size(2) != 4 || src_from_tgt.size(3) != 4) {
    throw std::invalid_argument(
        "align_poses: expected target [B,3,H,W], sources [B,N,3,H,W], depth [B,1,H,W], src_from_tgt [B,N,4,4]");
  }
  if (o.steps <= 0) return src_from_tgt;
  if (o.levels < 1) throw std::invalid_argument("align_poses: levels must be >= 1");
  torch::AutoGradMode grad(true);
  const int64_t b = sources.size(0), n = sources.size(1), c = sources.size(2);
  const int64_t H = target.size(2), W = target.size(3);
  const auto tgt = target.detach().unsqueeze(1).expand({b, n, c, H, W}).reshape({b * n, c, H, W});
  const auto src = sources.detach().reshape({b * n, c, H, W});
  const auto Kb = K.detach().to(torch::kFloat).unsqueeze(1).expand({b, n, 3, 3}).reshape({b * n, 3, 3});
  // Scale-free: the depth is divided by its median and the guess's translation
  // with it, so one step size fits any depth network's units.
  const auto median = std::get<0>(depth.detach().to(torch::kFloat).reshape({b, -1}).median(1)).clamp_min(1e-6);
  // The depth is averaged as disparity, so a far background does not swamp a near edge.
  const auto disp = (median.view({b, 1, 1, 1}) / depth.detach().clamp_min(1e-6))
                        .unsqueeze(1)
                        .expand({b, n, 1, H, W})
                        .reshape({b * n, 1, H, W});
  const auto scale = median.view({b, 1}).expand({b, n}).reshape({b * n, 1});
  auto guess = src_from_tgt.detach().to(torch::kFloat).reshape({b * n, 4, 4}).clone();
  guess.narrow(1, 0, 3).select(2, 3).div_(scale);

  // The vehicle model with the sources' frame offsets: the snippet's sources move together.
  const bool together = o.motion == AlignMotion::vehicle && !o.offsets.empty();
  auto level_inputs = [&](int64_t level) {
    const int64_t h = std::max<int64_t>(H >> level, 2), w = std::max<int64_t>(W >> level, 2);
    return std::make_tuple(area_resize(tgt, h, w), area_resize(src, h, w), 1.0 / area_resize(disp, h, w),
                           geometry::scale_intrinsics(Kb, static_cast<double>(w) / W, static_cast<double>(h) / H));
  };
  // The error of each source's motion, averaged over the pixels it sees: [M] for M motions.
  auto source_errors = [&](const Tensor& t_l, const Tensor& s_l, const Tensor& depth_l, const Tensor& K_l,
                           const Tensor& T) {
    const auto warp = geometry::inverse_warp(s_l, depth_l, T, K_l);
    auto valid = warp.valid;
    if (together) {  // every source of a snippet judged on the pixels all of them see
      valid = valid.view({-1, n, 1, valid.size(2), valid.size(3)})
                  .amin(1, true)
                  .expand({-1, n, 1, -1, -1})
                  .reshape(valid.sizes());
    }
    const auto err = photometric_error(warp.warped, t_l, o.ssim_weight) * valid;
    return err.sum({1, 2, 3}) / valid.sum({1, 2, 3}).clamp_min(1.0);
  };
  const bool vehicle = o.motion == AlignMotion::vehicle;
  // The vehicle model's parameters of the guess: the source's orientation in
  // the target's frame (Euler angles) and the distance along its chord (the
  // guess's camera centre projected on it).
  Tensor alpha0, dist0;
  if (vehicle) {
    const auto pv = geometry::mat_to_pose_vec(geometry::invert_rigid(guess));  // (centre, angles)
    alpha0 = pv.narrow(1, 3, 3).contiguous();
    dist0 = (pv.narrow(1, 0, 3) * chord_direction(alpha0)).sum(1, true);
  }
  Tensor k_m, speed0;  // each motion's frame offset [M,1]; each snippet's speed [b,1]
  if (together) {
    if (static_cast<int64_t>(o.offsets.size()) != n) {
      throw std::invalid_argument("align_poses: " + std::to_string(o.offsets.size()) + " offsets for " +
                                  std::to_string(n) + " sources");
    }
    for (double k : o.offsets) {
      if (k == 0) throw std::invalid_argument("align_poses: a source's frame offset is 0 (the target's own)");
    }
    const auto k = torch::tensor(o.offsets, guess.options());
    k_m = k.repeat({b}).view({b * n, 1});
    // The guess's distances fitted by one speed (least squares), the start.
    speed0 = (dist0.view({b, n}) * k).sum(1, true) / (k * k).sum();
    dist0 = speed0.repeat_interleave(n, 0) * k_m;
  }
  // A candidate of the search: the guess turned by `yaw` about the camera's y
  // axis, its translation scaled by `scale`.
  auto candidate = [&](double yaw, double scale) {
    if (vehicle) {
      auto alpha = alpha0.clone();
      alpha.select(1, 1).add_(yaw);
      return vehicle_motion(alpha, dist0 * scale);
    }
    const auto R = geometry::euler_to_matrix(torch::tensor({0.0, yaw, 0.0}, guess.options()).view({1, 3}));
    Tensor T;
    if (o.motion == AlignMotion::full) {
      const auto m = guess.size(0);
      T = torch::matmul(
          geometry::to_homogeneous(torch::cat({R.expand({m, 3, 3}), torch::zeros({m, 3, 1}, guess.options())}, 2)),
          guess);
    } else {
      T = guess.clone();
      T.narrow(1, 0, 3).narrow(2, 0, 3) = torch::matmul(R, guess.narrow(1, 0, 3).narrow(2, 0, 3));
    }
    T.narrow(1, 0, 3).select(2, 3).mul_(scale);
    return T;
  };
  if (o.search) {
    // A pose network's first guess can be short by a factor of several and
    // miss a turn, outside the basin the descent finds: first the best of a
    // grid of translation scales and yaws, at the coarsest level.
    torch::NoGradGuard no_grad;
    const std::vector<double> scales = o.motion == AlignMotion::rotation
                                           ? std::vector<double>{1.0}
                                           : std::vector<double>{0.5, 0.7, 1.0, 1.4, 2.0, 2.8, 4.0};
    std::vector<double> yaws;  // a sharp turn moves a source two frames away by over 0.1 rad
    for (int k = -8; k <= 8; ++k) yaws.push_back(0.02 * k);
    const int64_t m = b * n, cands = static_cast<int64_t>(scales.size() * yaws.size());
    const auto [t_l, s_l, depth_l, K_l] = level_inputs(o.levels - 1);
    std::vector<Tensor> moves;
    std::vector<std::pair<double, double>> params;
    for (double sc : scales) {
      for (double yaw : yaws) {
        moves.push_back(candidate(yaw, sc));
        params.emplace_back(yaw, sc);
      }
    }
    const auto all = torch::stack(moves);  // [C, M, 4, 4]
    // One scale (its row of yaws) at a time, so memory holds one row's warps.
    const int64_t row = static_cast<int64_t>(yaws.size());
    auto rep = [&](const Tensor& x) {
      auto sizes = x.sizes().vec();
      sizes.insert(sizes.begin(), row);
      auto e = x.unsqueeze(0).expand(sizes);
      sizes.erase(sizes.begin());
      sizes[0] *= row;
      return e.reshape(sizes);
    };
    const auto t_r = rep(t_l), s_r = rep(s_l), depth_r = rep(depth_l), K_r = rep(K_l);
    std::vector<Tensor> rows;
    for (int64_t first = 0; first < cands; first += row) {
      rows.push_back(source_errors(t_r, s_r, depth_r, K_r, all.narrow(0, first, row).reshape({row * m, 4, 4})));
    }
    const auto errors = torch::cat(rows).view({cands, m});
    Tensor best = errors.argmin(0);  // [M]
    if (together) {
      // One scale for the snippet's sources (the best sum of their best yaws'
      // errors), so one source's distance cannot jump to another minimum.
      const int64_t ns = static_cast<int64_t>(scales.size());
      const auto e = errors.view({ns, row, b, n});
      const auto [per_scale, yaw_of] = e.min(1);  // [S, b, n]
      const auto s_best = per_scale.sum(2).argmin(0);  // [b]
      const auto yaw_best = yaw_of.gather(0, s_best.view({1, b, 1}).expand({1, b, n})).squeeze(0);  // [b, n]
      best = (s_best.view({b, 1}) * row + yaw_best).reshape({m});
    }
    guess = all.permute({1, 0, 2, 3}).gather(1, best.view({m, 1, 1, 1}).expand({m, 1, 4, 4})).squeeze(1).clone();
    if (vehicle) {
      std::vector<double> yaw(params.size()), sc(params.size());
      for (size_t i = 0; i < params.size(); ++i) std::tie(yaw[i], sc[i]) = params[i];
      const auto pick = [&](const std::vector<double>& v) {
        return torch::tensor(v, guess.options()).index_select(0, best);
      };
      alpha0.select(1, 1).add_(pick(yaw));
      dist0.mul_(pick(sc).view({m, 1}));
      if (together) speed0 = dist0.view({b, n}).select(1, 0).view({b, 1}) / o.offsets[0];
    }
  }

  // The correction: (t, Euler angles) of a rigid motion applied after the
  // guess; the angles alone (the rotation model); or the vehicle model's
  // angles and distance.
  const int64_t dof = o.motion == AlignMotion::full ? 6 : o.motion == AlignMotion::rotation || together ? 3 : 4;
  auto free = torch::zeros({b * n, dof}, guess.options()).requires_grad_(true);
  // Together, each snippet's change of speed.
  auto drive = torch::zeros({b, together ? 1 : 0}, guess.options()).requires_grad_(true);
  auto motion = [&] {
    if (o.motion == AlignMotion::full) {
      return torch::matmul(geometry::to_homogeneous(geometry::pose_vec_to_mat(free)), guess);
    }
    if (together) {
      return vehicle_motion(alpha0 + free.narrow(1, 0, 3), (speed0 + drive).repeat_interleave(n, 0) * k_m);
    }
    if (vehicle) return vehicle_motion(alpha0 + free.narrow(1, 0, 3), dist0 + free.narrow(1, 3, 1));
    const auto R = torch::matmul(geometry::euler_to_matrix(free), guess.narrow(1, 0, 3).narrow(2, 0, 3));
    return geometry::to_homogeneous(torch::cat({R, guess.narrow(1, 0, 3).narrow(2, 3, 1)}, 2));
  };
  torch::optim::Adam adam({free, drive}, torch::optim::AdamOptions(o.lr));
  for (int64_t level = o.levels - 1; level >= 0; --level) {
    const auto [t_l, s_l, depth_l, K_l] = level_inputs(level);
    for (int64_t step = 0; step < o.steps; ++step) {
      adam.zero_grad();
      const auto T = motion();
      source_errors(t_l, s_l, depth_l, K_l, T).sum().backward();
      adam.step();
    }
  }
  torch::NoGradGuard no_grad;
  auto refined = motion().clone();
  refined.narrow(1, 0, 3).select(2, 3).mul_(scale);
  return refined.reshape({b, n, 4, 4}).to(src_from_tgt.dtype());
}

}  // namespace sfm::losses
