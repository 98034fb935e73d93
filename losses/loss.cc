#include "losses/loss.h"

#include <cmath>

namespace sfm::losses {

namespace F = torch::nn::functional;
using torch::Tensor;

namespace {

// An error no photometric error reaches (it is at most 2).
constexpr double kOutsideSource = 1e4;

Tensor area_resize(const Tensor& x, int64_t h, int64_t w) {
  if (x.size(-2) == h && x.size(-1) == w) return x;
  return F::interpolate(x, F::InterpolateFuncOptions().size(std::vector<int64_t>{h, w}).mode(torch::kArea));
}

Tensor bilinear_resize(const Tensor& x, int64_t h, int64_t w) {
  if (x.size(-2) == h && x.size(-1) == w) return x;
  return F::interpolate(x, F::InterpolateFuncOptions()
                               .size(std::vector<int64_t>{h, w})
                               .mode(torch::kBilinear)
                               .align_corners(false));
}

// Repeats a per-snippet tensor [B,...] for each of N sources -> [B*N,...].
Tensor repeat_per_source(const Tensor& x, int64_t n) {
  auto sizes = x.sizes().vec();
  auto expanded = x.unsqueeze(1).expand([&] {
    std::vector<int64_t> s{sizes[0], n};
    s.insert(s.end(), sizes.begin() + 1, sizes.end());
    return s;
  }());
  sizes[0] *= n;
  return expanded.reshape(sizes);
}

}  // namespace

Tensor second_order_smoothness(const Tensor& map) {
  TORCH_CHECK(map.dim() == 4, "map must be [B,C,h,w], got ", map.sizes());
  auto dx = [](const Tensor& t) { return t.narrow(3, 1, t.size(3) - 1) - t.narrow(3, 0, t.size(3) - 1); };
  auto dy = [](const Tensor& t) { return t.narrow(2, 1, t.size(2) - 1) - t.narrow(2, 0, t.size(2) - 1); };
  const auto gx = dx(map), gy = dy(map);
  return dx(gx).abs().mean() + dy(gx).abs().mean() + dx(gy).abs().mean() + dy(gy).abs().mean();
}

Tensor edge_aware_smoothness(const Tensor& disp, const Tensor& image) {
  TORCH_CHECK(disp.dim() == 4 && disp.size(1) == 1, "disp must be [B,1,h,w], got ", disp.sizes());
  TORCH_CHECK(image.dim() == 4 && image.size(2) == disp.size(2) && image.size(3) == disp.size(3),
              "image must be [B,C,h,w] at the disparity's size ", disp.sizes(), ", got ", image.sizes());
  const auto d = disp / (disp.mean({2, 3}, true) + 1e-7);
  auto dx = [](const Tensor& t) { return t.narrow(3, 1, t.size(3) - 1) - t.narrow(3, 0, t.size(3) - 1); };
  auto dy = [](const Tensor& t) { return t.narrow(2, 1, t.size(2) - 1) - t.narrow(2, 0, t.size(2) - 1); };
  const auto ix = dx(image).abs().mean(1, true), iy = dy(image).abs().mean(1, true);
  return (dx(d).abs() * torch::exp(-ix)).mean() + (dy(d).abs() * torch::exp(-iy)).mean();
}

Tensor ssim_distance_reference(const Tensor& x, const Tensor& y) {
  constexpr double c1 = 0.01 * 0.01, c2 = 0.03 * 0.03;
  auto pad = [](const Tensor& t) { return F::pad(t, F::PadFuncOptions({1, 1, 1, 1}).mode(torch::kReflect)); };
  auto pool = [](const Tensor& t) { return F::avg_pool2d(t, F::AvgPool2dFuncOptions(3).stride(1)); };
  const auto xp = pad(x), yp = pad(y);
  const auto mx = pool(xp), my = pool(yp);
  const auto sx = pool(xp * xp) - mx * mx, sy = pool(yp * yp) - my * my, sxy = pool(xp * yp) - mx * my;
  const auto num = (2 * mx * my + c1) * (2 * sxy + c2);
  const auto den = (mx * mx + my * my + c1) * (sx + sy + c2);
  return ((1 - num / den) / 2).clamp(0, 1);
}

Tensor photometric_error(const Tensor& warped, const Tensor& target, double ssim_weight) {
  if (ssim_weight > 0 && warped.is_cpu() && target.is_cpu()) return photometric_error_fused(warped, target, ssim_weight);
  return photometric_error_reference(warped, target, ssim_weight);
}

Tensor photometric_error_reference(const Tensor& warped, const Tensor& target, double ssim_weight) {
  if (ssim_weight <= 0) return (warped - target).abs().mean(1, true);  // the reference: L1 on [-1, 1]
  // SSIM's constants (0.01^2, 0.03^2) assume intensities in [0, 1], as in
  // monodepth2; on [-1, 1] mid-grey means sit near 0 and its luminance term
  // becomes unstable. Both terms are taken on [0, 1].
  const auto w = (warped + 1) * 0.5, t = (target + 1) * 0.5;
  return (ssim_weight * ssim_distance_reference(w, t) + (1 - ssim_weight) * (w - t).abs()).mean(1, true);
}

namespace {

// err [B,N,h,w] -> the sum over sources of each source's mean error: over all
// pixels, or (valid_pixel_mean) over the pixels that source sees.
Tensor per_source_mean(const Tensor& err, const Tensor& valid, const LossOptions& opt) {
  if (!(opt.validity_mask && opt.valid_pixel_mean)) return err.mean({0, 2, 3}).sum();
  return (err.sum({0, 2, 3}) / valid.sum({0, 2, 3}).clamp_min(1.0)).sum();
}

}  // namespace

Tensor explainability_regulariser(const Tensor& logits) {
  TORCH_CHECK(logits.dim() == 4 && logits.size(1) % 2 == 0, "logits must be [B,2N,h,w], got ",
              logits.sizes());
  const int64_t b = logits.size(0), n = logits.size(1) / 2, h = logits.size(2), w = logits.size(3);
  const auto log_p = torch::log_softmax(logits.reshape({b, n, 2, h, w}), 2).select(2, 1);  // [B,N,h,w]
  return -log_p.mean({0, 2, 3}).sum();
}

LossTerms sfm_loss(const Tensor& target, const Tensor& sources, const Tensor& K,
                   const std::vector<Tensor>& disparities, const Tensor& pose,
                   const std::vector<Tensor>& exp_logits, const LossOptions& opt,
                   geometry::RotationMode rotation) {
  TORCH_CHECK(target.dim() == 4 && target.size(1) == 3, "target must be [B,3,H,W], got ", target.sizes());
  TORCH_CHECK(sources.dim() == 5 && sources.size(0) == target.size(0) && sources.size(2) == 3 &&
                  sources.size(3) == target.size(2) && sources.size(4) == target.size(3),
              "sources must be [B,N,3,H,W] matching target ", target.sizes(), ", got ", sources.sizes());
  const int64_t b = target.size(0), n = sources.size(1), H = target.size(2), W = target.size(3);
  TORCH_CHECK(pose.dim() == 3 && pose.size(0) == b && pose.size(1) == n && pose.size(2) == 6,
              "pose must be [B,N,6] = [", b, ",", n, ",6], got ", pose.sizes());
  TORCH_CHECK(opt.num_scales >= 1 && static_cast<int64_t>(disparities.size()) >= opt.num_scales,
              "need ", opt.num_scales, " disparity scales, got ", disparities.size());
  const bool use_mask = !exp_logits.empty();
  TORCH_CHECK(!use_mask || static_cast<int64_t>(exp_logits.size()) >= opt.num_scales,
              "need ", opt.num_scales, " explainability scales, got ", exp_logits.size());

  const auto zero = torch::zeros({}, target.options());
  LossTerms terms{zero, zero, zero, zero, {}, {}};
  // All sources are warped in one batched call per scale: [B*N, ...].
  const auto pose_flat = pose.reshape({b * n, 6});
  const auto src_from_tgt = geometry::pose_vec_to_mat(pose_flat, rotation);
  const auto sources_flat = sources.reshape({b * n, 3, H, W});
  double depth_smooth_weight = opt.smooth_weight;

  for (int64_t s = 0; s < opt.num_scales; ++s) {
    const auto& disp = disparities[s];
    TORCH_CHECK(disp.dim() == 4 && disp.size(0) == b && disp.size(1) == 1,
                "disparity at scale ", s, " must be [B,1,h,w], got ", disp.sizes());
    const int64_t h = disp.size(2), w = disp.size(3);
    const auto tgt_s = area_resize(target, h, w);

    // The image pair the photometric term compares at this scale.
    Tensor warp_disp = opt.disp_norm > 0 ? disp * (opt.disp_norm / disp.mean({1, 2, 3}, true)) : disp;
    Tensor tgt_cmp = tgt_s, src_cmp;
    Tensor K_s;
    if (opt.full_res_warp) {
      warp_disp = bilinear_resize(warp_disp, H, W);
      tgt_cmp = target;
      src_cmp = sources_flat;
      K_s = K;
    } else {
      src_cmp = area_resize(sources_flat, h, w);
      K_s = geometry::intrinsics_at_scale(K, s);
    }
    const int64_t hc = tgt_cmp.size(2), wc = tgt_cmp.size(3);
    const auto depth = repeat_per_source(1.0 / warp_disp, n);
    const auto warp = geometry::inverse_warp(src_cmp, depth, src_from_tgt, repeat_per_source(K_s, n),
                                             opt.padding);
    const auto tgt_rep = repeat_per_source(tgt_cmp, n);
    auto err = photometric_error(warp.warped, tgt_rep, opt.ssim_weight).reshape({b, n, hc, wc});
    auto valid = warp.valid.reshape({b, n, hc, wc});
    if (opt.shared_validity) valid = valid.amin(1, /*keepdim=*/true).expand({b, n, hc, wc});
    // Summed over sources, a pixel outside a source costs nothing there. For
    // the minimum over sources that zero would always win, so instead a pixel
    // outside a source is never that source's minimum (monodepth2 leaves the
    // choice to the sources that see it); a pixel no source sees costs nothing
    // (with automasking, the unwarped error, which carries no gradient).
    if (opt.validity_mask && !opt.min_reprojection) err = err * valid;
    if (use_mask) {
      auto logits = exp_logits[s];
      auto mask = torch::softmax(logits.reshape({b, n, 2, logits.size(2), logits.size(3)}), 2).select(2, 1);
      if (mask.size(2) != hc || mask.size(3) != wc) mask = bilinear_resize(mask, hc, wc);
      err = err * mask;
      terms.explainability = terms.explainability + opt.exp_weight * explainability_regulariser(logits);
    }

    Tensor photo;
    if (opt.automask || opt.min_reprojection) {
      Tensor identity;
      if (opt.automask) {
        identity = photometric_error(src_cmp, tgt_rep, opt.ssim_weight).reshape({b, n, hc, wc});
        // Tiny noise breaks ties between a static source and the warp (monodepth2).
        identity = identity + 1e-5 * torch::randn_like(identity);
      }
      if (opt.min_reprojection) {
        if (opt.validity_mask) err = err + (1.0 - valid) * kOutsideSource;
        auto candidates = opt.automask ? torch::cat({identity, err}, 1) : err;
        auto best = std::get<0>(candidates.min(1));
        if (opt.validity_mask) best = best * best.lt(0.5 * kOutsideSource).to(best.dtype());
        // Times N keeps the term on the scale of the reference's sum over sources.
        photo = best.mean() * static_cast<double>(n);
      } else {
        photo = per_source_mean(err * err.lt(identity).to(err.dtype()), valid, opt);
      }
    } else {
      photo = per_source_mean(err, valid, opt);
    }
    terms.photometric = terms.photometric + photo;

    const auto smooth_map = opt.smooth_on_depth ? 1.0 / disp : disp;
    Tensor smooth = opt.smoothness == Smoothness::SecondOrder ? second_order_smoothness(smooth_map)
                                                              : edge_aware_smoothness(smooth_map, tgt_s);
    const double weight = opt.smooth_on_depth ? depth_smooth_weight : opt.smooth_weight / std::pow(2.0, s);
    terms.smoothness = terms.smoothness + weight * smooth;
    depth_smooth_weight /= 2.3;

    if (s == 0) {
      terms.warped = warp.warped.detach().reshape({b, n, 3, hc, wc});
      terms.valid = warp.valid.detach().reshape({b, n, 1, hc, wc});
    }
  }
  terms.total = terms.photometric + terms.explainability + terms.smoothness;
  return terms;
}

}  // namespace sfm::losses
