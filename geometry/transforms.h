// Rigid transforms and camera intrinsics as batched tensor functions.
//
// Conventions: batch first; a pose vector is (tx, ty, tz, r0, r1, r2) where the
// rotation part is Euler angles (rx, ry, rz) with R = Rx * Ry * Rz, or the
// vector part (qx, qy, qz) of a quaternion whose scalar part is fixed at 1
// before normalisation (the PyTorch port's quaternion mode).
#pragma once

#include <torch/torch.h>

namespace sfm::geometry {

enum class RotationMode { Euler, Quaternion };

// angles [B,3] (rx, ry, rz), radians, clipped to [-pi, pi] -> R [B,3,3] = Rx*Ry*Rz.
torch::Tensor euler_to_matrix(const torch::Tensor& angles);

// quat_xyz [B,3]: (qx, qy, qz) with qw = 1, normalised to a unit quaternion -> R [B,3,3].
torch::Tensor quaternion_to_matrix(const torch::Tensor& quat_xyz);

// pose [B,6] -> transform [B,3,4] = [R | t] (maps target points to source points).
torch::Tensor pose_vec_to_mat(const torch::Tensor& pose, RotationMode mode = RotationMode::Euler);

// The inverse of pose_vec_to_mat in Euler mode: [B,3,4] or [B,4,4] rigid
// transforms -> [B,6] (tx, ty, tz, rx, ry, rz) with ry in [-pi/2, pi/2].
torch::Tensor mat_to_pose_vec(const torch::Tensor& transform);

// [B,3,4] -> [B,4,4] with the row (0, 0, 0, 1) appended.
torch::Tensor to_homogeneous(const torch::Tensor& transform);

// Inverse of rigid transforms, [B,3,4] or [B,4,4] -> same shape.
torch::Tensor invert_rigid(const torch::Tensor& transform);

// Intrinsics of an image resized by (sx, sy): fx, cx scaled by sx and fy, cy by
// sy, as the reference code does. K [B,3,3] -> [B,3,3].
torch::Tensor scale_intrinsics(const torch::Tensor& K, double sx, double sy);

// Intrinsics at pyramid level s (image downscaled by 2^s): all four divided by 2^s.
torch::Tensor intrinsics_at_scale(const torch::Tensor& K, int64_t scale);

// Closed-form inverse of pinhole intrinsics [[fx, s, cx], [0, fy, cy], [0, 0, 1]].
// K [B,3,3] -> K^-1 [B,3,3]. Cheaper and exact compared with a LAPACK inverse.
torch::Tensor invert_intrinsics(const torch::Tensor& K);

}  // namespace sfm::geometry
