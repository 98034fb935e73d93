#include "geometry/warp.h"

namespace sfm::geometry {
namespace {

namespace F = torch::nn::functional;

// Depths this close to the camera plane are clamped before division, as the
// PyTorch port does, so the gradient stays finite.
constexpr double kMinDepth = 1e-3;

void check_image(const torch::Tensor& t, const char* name, int64_t channels = -1) {
  TORCH_CHECK(t.dim() == 4, name, " must be [B,C,H,W], got ", t.sizes());
  if (channels > 0) {
    TORCH_CHECK(t.size(1) == channels, name, " must have ", channels, " channels, got ", t.sizes());
  }
}

}  // namespace

torch::Tensor pixel_grid(int64_t height, int64_t width, const torch::TensorOptions& options) {
  const auto ys = torch::arange(height, options).view({height, 1}).expand({height, width});
  const auto xs = torch::arange(width, options).view({1, width}).expand({height, width});
  return torch::stack({xs, ys, torch::ones({height, width}, options)}, 0).unsqueeze(0);
}

torch::Tensor pixel_to_camera(const torch::Tensor& depth, const torch::Tensor& K_inv) {
  check_image(depth, "depth", 1);
  TORCH_CHECK(K_inv.dim() == 3 && K_inv.size(1) == 3 && K_inv.size(2) == 3 &&
                  K_inv.size(0) == depth.size(0),
              "K_inv must be [B,3,3] with B = ", depth.size(0), ", got ", K_inv.sizes());
  const int64_t b = depth.size(0), h = depth.size(2), w = depth.size(3);
  const auto pix = pixel_grid(h, w, depth.options()).reshape({1, 3, h * w});
  const auto rays = K_inv.matmul(pix);  // [B,3,HW]
  return (rays * depth.reshape({b, 1, h * w})).reshape({b, 3, h, w});
}

Projection camera_to_pixel(const torch::Tensor& points, const torch::Tensor& projection) {
  check_image(points, "points", 3);
  TORCH_CHECK(projection.dim() == 3 && projection.size(1) == 3 && projection.size(2) == 4 &&
                  projection.size(0) == points.size(0),
              "projection must be [B,3,4] with B = ", points.size(0), ", got ", projection.sizes());
  const int64_t b = points.size(0), h = points.size(2), w = points.size(3);
  const auto R = projection.narrow(2, 0, 3);
  const auto t = projection.narrow(2, 3, 1);
  const auto p = R.matmul(points.reshape({b, 3, h * w})) + t;  // [B,3,HW]
  const auto z = p.narrow(1, 2, 1);
  const auto uv = p.narrow(1, 0, 2) / z.clamp_min(kMinDepth);
  return {uv.reshape({b, 2, h, w}), z.reshape({b, 1, h, w})};
}

torch::Tensor pixels_to_grid(const torch::Tensor& pixels, int64_t height, int64_t width) {
  check_image(pixels, "pixels", 2);
  TORCH_CHECK(height > 1 && width > 1, "image must be at least 2 x 2, got ", height, " x ", width);
  const auto u = pixels.select(1, 0) * (2.0 / static_cast<double>(width - 1)) - 1.0;
  const auto v = pixels.select(1, 1) * (2.0 / static_cast<double>(height - 1)) - 1.0;
  return torch::stack({u, v}, 3);
}

WarpResult inverse_warp(const torch::Tensor& src_image, const torch::Tensor& tgt_depth,
                        const torch::Tensor& src_from_tgt, const torch::Tensor& K, Padding padding) {
  check_image(src_image, "src_image");
  check_image(tgt_depth, "tgt_depth", 1);
  const int64_t b = src_image.size(0);
  TORCH_CHECK(tgt_depth.size(0) == b, "tgt_depth batch ", tgt_depth.size(0),
              " differs from src_image batch ", b);
  TORCH_CHECK(src_from_tgt.dim() == 3 && src_from_tgt.size(0) == b &&
                  (src_from_tgt.size(1) == 3 || src_from_tgt.size(1) == 4) &&
                  src_from_tgt.size(2) == 4,
              "src_from_tgt must be [B,3,4] or [B,4,4] with B = ", b, ", got ", src_from_tgt.sizes());
  TORCH_CHECK(K.dim() == 3 && K.size(0) == b && K.size(1) == 3 && K.size(2) == 3,
              "K must be [B,3,3] with B = ", b, ", got ", K.sizes());

  const auto points = pixel_to_camera(tgt_depth, invert_intrinsics(K));
  const auto projection = K.matmul(src_from_tgt.narrow(1, 0, 3));
  const auto proj = camera_to_pixel(points, projection);
  const int64_t hs = src_image.size(2), ws = src_image.size(3);
  const auto grid = pixels_to_grid(proj.pixels, hs, ws);

  auto options = F::GridSampleFuncOptions().mode(torch::kBilinear).align_corners(true);
  if (padding == Padding::Zeros) {
    options.padding_mode(torch::kZeros);
  } else {
    options.padding_mode(torch::kBorder);
  }
  torch::Tensor warped = F::grid_sample(src_image, grid, options);

  torch::NoGradGuard no_grad;
  // Inside the source in pixel units, with a tolerance far below a pixel so
  // float rounding at the last row/column does not mark it invalid.
  const auto u = proj.pixels.narrow(1, 0, 1), v = proj.pixels.narrow(1, 1, 1);
  const double tol = 1e-3;
  const auto inside = u.ge(-tol)
                          .logical_and(u.le(static_cast<double>(ws - 1) + tol))
                          .logical_and(v.ge(-tol))
                          .logical_and(v.le(static_cast<double>(hs - 1) + tol));
  torch::Tensor valid = inside.logical_and(proj.depth.gt(kMinDepth)).to(src_image.dtype());
  return WarpResult{warped, valid};
}

WarpResult inverse_warp_pose(const torch::Tensor& src_image, const torch::Tensor& tgt_depth,
                             const torch::Tensor& pose, const torch::Tensor& K,
                             RotationMode rotation, Padding padding) {
  return inverse_warp(src_image, tgt_depth, pose_vec_to_mat(pose, rotation), K, padding);
}

}  // namespace sfm::geometry
