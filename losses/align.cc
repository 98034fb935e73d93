#include "losses/align.h"

#include <stdexcept>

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

  auto level_inputs = [&](int64_t level) {
    const int64_t h = std::max<int64_t>(H >> level, 2), w = std::max<int64_t>(W >> level, 2);
    return std::make_tuple(area_resize(tgt, h, w), area_resize(src, h, w), 1.0 / area_resize(disp, h, w),
                           geometry::scale_intrinsics(Kb, static_cast<double>(w) / W, static_cast<double>(h) / H));
  };
  // The error of each source's motion, averaged over the pixels it sees: [M] for M motions.
  auto source_errors = [&](const Tensor& t_l, const Tensor& s_l, const Tensor& depth_l, const Tensor& K_l,
                           const Tensor& T) {
    const auto warp = geometry::inverse_warp(s_l, depth_l, T, K_l);
    const auto err = photometric_error(warp.warped, t_l, o.ssim_weight) * warp.valid;
    return err.sum({1, 2, 3}) / warp.valid.sum({1, 2, 3}).clamp_min(1.0);
  };
  // R * the guess with its translation scaled by `scale`; without o.translation
  // the rotation alone is changed.
  auto turned = [&](const Tensor& R, double scale) {
    auto T = o.translation
                 ? torch::matmul(geometry::to_homogeneous(torch::cat(
                                     {R.expand({guess.size(0), 3, 3}), torch::zeros({guess.size(0), 3, 1}, guess.options())}, 2)),
                                 guess)
                 : guess.clone();
    if (!o.translation) T.narrow(1, 0, 3).narrow(2, 0, 3) = torch::matmul(R, guess.narrow(1, 0, 3).narrow(2, 0, 3));
    T.narrow(1, 0, 3).select(2, 3).mul_(scale);
    return T;
  };
  if (o.search) {
    // A pose network's first guess can be short by a factor of several and
    // miss a turn, outside the basin the descent finds: first the best of a
    // grid of translation scales and yaws, at the coarsest level.
    torch::NoGradGuard no_grad;
    const std::vector<double> scales =
        o.translation ? std::vector<double>{0.5, 0.7, 1.0, 1.4, 2.0, 2.8, 4.0} : std::vector<double>{1.0};
    std::vector<double> yaws;  // a sharp turn moves a source two frames away by over 0.1 rad
    for (int k = -8; k <= 8; ++k) yaws.push_back(0.02 * k);
    const int64_t m = b * n, cands = static_cast<int64_t>(scales.size() * yaws.size());
    const auto [t_l, s_l, depth_l, K_l] = level_inputs(o.levels - 1);
    std::vector<Tensor> moves;
    for (double sc : scales) {
      for (double yaw : yaws) {
        const auto ry = geometry::euler_to_matrix(torch::tensor({0.0, yaw, 0.0}, guess.options()).view({1, 3}));
        moves.push_back(turned(ry, sc));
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
    const auto best = errors.argmin(0);  // [M]
    guess = all.permute({1, 0, 2, 3}).gather(1, best.view({m, 1, 1, 1}).expand({m, 1, 4, 4})).squeeze(1).clone();
  }

  // The correction (t, Euler angles); without o.translation only its angles are free.
  auto free = torch::zeros({b * n, o.translation ? 6 : 3}, guess.options()).requires_grad_(true);
  auto motion = [&] {
    if (o.translation) return torch::matmul(geometry::to_homogeneous(geometry::pose_vec_to_mat(free)), guess);
    const auto R = torch::matmul(geometry::euler_to_matrix(free), guess.narrow(1, 0, 3).narrow(2, 0, 3));
    return geometry::to_homogeneous(torch::cat({R, guess.narrow(1, 0, 3).narrow(2, 3, 1)}, 2));
  };
  torch::optim::Adam adam({free}, torch::optim::AdamOptions(o.lr));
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
