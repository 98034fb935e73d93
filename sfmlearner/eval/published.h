// The paper's published numbers (Zhou et al., CVPR 2017), the one place they
// are written: `sfmlearner report` prints them beside measured rows, and the
// demo beside its own.
#pragma once

#include <array>

namespace sfm::published {

// A Table 1 row, cap 80 m: abs_rel, sq_rel, rmse, rmse_log, a1, a2, a3.
using DepthRow = std::array<double, 7>;
// Table 1 (Eigen split, KITTI-trained, cap 80 m).
inline constexpr DepthRow kTrainSetMeanKitti = {0.403, 5.530, 8.709, 0.403, 0.593, 0.776, 0.878};
inline constexpr DepthRow kSfmLearnerKitti = {0.208, 1.768, 6.856, 0.283, 0.678, 0.885, 0.957};
inline constexpr DepthRow kSfmLearnerNoExpKitti = {0.221, 2.226, 7.527, 0.294, 0.676, 0.885, 0.954};

// A Table 3 row: ATE mean and std on sequence 09, then on sequence 10.
using PoseRow = std::array<double, 4>;
inline constexpr PoseRow kMeanOdometry = {0.032, 0.026, 0.028, 0.023};
inline constexpr PoseRow kSfmLearnerPose = {0.021, 0.017, 0.020, 0.015};

}  // namespace sfm::published
