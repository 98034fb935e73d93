#include "geometry/transforms.h"

#include <cmath>

namespace sfm::geometry {
namespace {

void check_batched(const torch::Tensor& t, const char* name, int64_t rows, int64_t cols) {
  TORCH_CHECK(t.dim() == 3 && t.size(1) == rows && t.size(2) == cols, name, " must be [B,", rows,
              ",", cols, "], got ", t.sizes());
}

// Builds [B,3,3] from nine [B] tensors in row-major order.
torch::Tensor stack3x3(std::initializer_list<torch::Tensor> entries) {
  auto m = torch::stack(std::vector<torch::Tensor>(entries), 1);
  return m.reshape({-1, 3, 3});
}

}  // namespace

torch::Tensor euler_to_matrix(const torch::Tensor& angles) {
  TORCH_CHECK(angles.dim() == 2 && angles.size(1) == 3, "angles must be [B,3], got ", angles.sizes());
  const auto a = angles.clamp(-M_PI, M_PI);
  const auto x = a.select(1, 0), y = a.select(1, 1), z = a.select(1, 2);
  const auto one = torch::ones_like(x), zero = torch::zeros_like(x);
  const auto cx = x.cos(), sx = x.sin(), cy = y.cos(), sy = y.sin(), cz = z.cos(), sz = z.sin();
  const auto rx = stack3x3({one, zero, zero, zero, cx, -sx, zero, sx, cx});
  const auto ry = stack3x3({cy, zero, sy, zero, one, zero, -sy, zero, cy});
  const auto rz = stack3x3({cz, -sz, zero, sz, cz, zero, zero, zero, one});
  return rx.matmul(ry).matmul(rz);
}

torch::Tensor quaternion_to_matrix(const torch::Tensor& quat_xyz) {
  TORCH_CHECK(quat_xyz.dim() == 2 && quat_xyz.size(1) == 3, "quat_xyz must be [B,3], got ",
              quat_xyz.sizes());
  auto q = torch::cat({torch::ones_like(quat_xyz.narrow(1, 0, 1)), quat_xyz}, 1);
  q = q / q.norm(2, 1, true);
  const auto w = q.select(1, 0), x = q.select(1, 1), y = q.select(1, 2), z = q.select(1, 3);
  const auto ww = w * w, xx = x * x, yy = y * y, zz = z * z;
  const auto wx = w * x, wy = w * y, wz = w * z, xy = x * y, xz = x * z, yz = y * z;
  return stack3x3({ww + xx - yy - zz, 2 * (xy - wz), 2 * (wy + xz),   //
                   2 * (wz + xy), ww - xx + yy - zz, 2 * (yz - wx),   //
                   2 * (xz - wy), 2 * (wx + yz), ww - xx - yy + zz});
}

torch::Tensor pose_vec_to_mat(const torch::Tensor& pose, RotationMode mode) {
  TORCH_CHECK(pose.dim() == 2 && pose.size(1) == 6, "pose must be [B,6], got ", pose.sizes());
  const auto t = pose.narrow(1, 0, 3).unsqueeze(2);
  const auto r = pose.narrow(1, 3, 3);
  const auto R = mode == RotationMode::Euler ? euler_to_matrix(r) : quaternion_to_matrix(r);
  return torch::cat({R, t}, 2);
}

torch::Tensor mat_to_pose_vec(const torch::Tensor& transform) {
  TORCH_CHECK(transform.dim() == 3 && (transform.size(1) == 3 || transform.size(1) == 4) && transform.size(2) == 4,
              "transform must be [B,3,4] or [B,4,4], got ", transform.sizes());
  // R = Rx(a) Ry(b) Rz(c): R02 = sin b, R12 = -sin a cos b, R22 = cos a cos b,
  // R01 = -cos b sin c, R00 = cos b cos c.
  auto at = [&](int64_t r, int64_t c) { return transform.select(1, r).select(1, c); };
  const auto b = torch::asin(at(0, 2).clamp(-1, 1));
  const auto a = torch::atan2(-at(1, 2), at(2, 2));
  const auto c = torch::atan2(-at(0, 1), at(0, 0));
  return torch::stack({at(0, 3), at(1, 3), at(2, 3), a, b, c}, 1);
}

torch::Tensor to_homogeneous(const torch::Tensor& transform) {
  check_batched(transform, "transform", 3, 4);
  auto bottom = torch::zeros({transform.size(0), 1, 4}, transform.options());
  bottom.select(2, 3).fill_(1);
  return torch::cat({transform, bottom}, 1);
}

torch::Tensor invert_rigid(const torch::Tensor& transform) {
  TORCH_CHECK(transform.dim() == 3 && (transform.size(1) == 3 || transform.size(1) == 4) &&
                  transform.size(2) == 4,
              "transform must be [B,3,4] or [B,4,4], got ", transform.sizes());
  const auto R = transform.narrow(1, 0, 3).narrow(2, 0, 3);
  const auto t = transform.narrow(1, 0, 3).narrow(2, 3, 1);
  const auto Rt = R.transpose(1, 2);
  auto inv = torch::cat({Rt, -Rt.matmul(t)}, 2);
  return transform.size(1) == 4 ? to_homogeneous(inv) : inv;
}

torch::Tensor scale_intrinsics(const torch::Tensor& K, double sx, double sy) {
  check_batched(K, "K", 3, 3);
  auto scale = torch::tensor({sx, sy, 1.0}, K.options()).view({1, 3, 1});
  return K * scale;
}

torch::Tensor intrinsics_at_scale(const torch::Tensor& K, int64_t scale) {
  TORCH_CHECK(scale >= 0, "scale must be >= 0, got ", scale);
  const double f = 1.0 / static_cast<double>(int64_t{1} << scale);
  return scale_intrinsics(K, f, f);
}

torch::Tensor invert_intrinsics(const torch::Tensor& K) {
  check_batched(K, "K", 3, 3);
  const auto fx = K.select(1, 0).select(1, 0), s = K.select(1, 0).select(1, 1);
  const auto cx = K.select(1, 0).select(1, 2), fy = K.select(1, 1).select(1, 1);
  const auto cy = K.select(1, 1).select(1, 2);
  const auto zero = torch::zeros_like(fx), one = torch::ones_like(fx);
  const auto ifx = 1 / fx, ify = 1 / fy;
  return stack3x3({ifx, -s * ifx * ify, (s * cy - cx * fy) * ifx * ify,  //
                   zero, ify, -cy * ify,                                 //
                   zero, zero, one});
}

}  // namespace sfm::geometry
