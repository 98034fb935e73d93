#include "geometry/transforms.h"

#include <Eigen/Geometry>
#include <gtest/gtest.h>

namespace sfm::geometry {
namespace {

Eigen::Matrix3d to_eigen(const torch::Tensor& R) {
  auto r = R.to(torch::kDouble).contiguous();
  Eigen::Matrix3d m;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) m(i, j) = r[i][j].item<double>();
  return m;
}

TEST(Transforms, EulerMatchesEigenAngleAxisOverRandomAngles) {
  torch::manual_seed(1);
  const auto angles = (torch::rand({200, 3}, torch::kDouble) * 2 - 1) * M_PI;
  const auto R = euler_to_matrix(angles);
  for (int i = 0; i < 200; ++i) {
    const double rx = angles[i][0].item<double>(), ry = angles[i][1].item<double>(),
                 rz = angles[i][2].item<double>();
    const Eigen::Matrix3d expected = (Eigen::AngleAxisd(rx, Eigen::Vector3d::UnitX()) *
                                      Eigen::AngleAxisd(ry, Eigen::Vector3d::UnitY()) *
                                      Eigen::AngleAxisd(rz, Eigen::Vector3d::UnitZ()))
                                         .toRotationMatrix();
    EXPECT_LT((to_eigen(R[i]) - expected).cwiseAbs().maxCoeff(), 1e-12) << "sample " << i;
  }
}

TEST(Transforms, EulerAnglesAreClippedToPi) {
  const auto big = torch::tensor({{4.0, -5.0, 7.0}}, torch::kDouble);
  const auto clipped = torch::tensor({{M_PI, -M_PI, M_PI}}, torch::kDouble);
  EXPECT_TRUE(torch::allclose(euler_to_matrix(big), euler_to_matrix(clipped)));
}

TEST(Transforms, QuaternionMatchesEigenOverRandomVectors) {
  torch::manual_seed(2);
  const auto q = torch::randn({200, 3}, torch::kDouble);
  const auto R = quaternion_to_matrix(q);
  for (int i = 0; i < 200; ++i) {
    Eigen::Quaterniond e(1.0, q[i][0].item<double>(), q[i][1].item<double>(), q[i][2].item<double>());
    e.normalize();
    EXPECT_LT((to_eigen(R[i]) - e.toRotationMatrix()).cwiseAbs().maxCoeff(), 1e-12) << "sample " << i;
  }
}

TEST(Transforms, PoseVecToMatPutsTranslationInLastColumn) {
  const auto pose = torch::tensor({{1.0, 2.0, 3.0, 0.1, -0.2, 0.3}}, torch::kDouble);
  for (auto mode : {RotationMode::Euler, RotationMode::Quaternion}) {
    const auto T = pose_vec_to_mat(pose, mode);
    ASSERT_EQ(T.sizes(), (std::vector<int64_t>{1, 3, 4}));
    EXPECT_TRUE(torch::allclose(T.select(2, 3), torch::tensor({{1.0, 2.0, 3.0}}, torch::kDouble)));
    const auto R = T.narrow(2, 0, 3);
    EXPECT_TRUE(torch::allclose(R.matmul(R.transpose(1, 2)), torch::eye(3, torch::kDouble).unsqueeze(0)));
    EXPECT_NEAR(torch::det(R).item<double>(), 1.0, 1e-12);
  }
}

TEST(Transforms, InvertRigidRoundTrip) {
  torch::manual_seed(3);
  const auto T = pose_vec_to_mat(torch::randn({5, 6}, torch::kDouble));
  const auto I = to_homogeneous(T).matmul(to_homogeneous(invert_rigid(T)));
  EXPECT_TRUE(torch::allclose(I, torch::eye(4, torch::kDouble).expand({5, 4, 4}), 1e-12, 1e-12));
  EXPECT_TRUE(torch::allclose(invert_rigid(to_homogeneous(T)), to_homogeneous(invert_rigid(T))));
}

TEST(Transforms, IntrinsicsScalingAndClosedFormInverse) {
  const auto K = torch::tensor({{{721.5, 0.0, 609.6}, {0.0, 721.5, 172.9}, {0.0, 0.0, 1.0}}}, torch::kDouble);
  const auto Ks = scale_intrinsics(K, 416.0 / 1242.0, 128.0 / 375.0);
  EXPECT_NEAR(Ks[0][0][0].item<double>(), 721.5 * 416.0 / 1242.0, 1e-12);
  EXPECT_NEAR(Ks[0][0][2].item<double>(), 609.6 * 416.0 / 1242.0, 1e-12);
  EXPECT_NEAR(Ks[0][1][1].item<double>(), 721.5 * 128.0 / 375.0, 1e-12);
  EXPECT_NEAR(Ks[0][1][2].item<double>(), 172.9 * 128.0 / 375.0, 1e-12);
  EXPECT_EQ(Ks[0][2][2].item<double>(), 1.0);
  const auto K2 = intrinsics_at_scale(K, 2);
  EXPECT_NEAR(K2[0][0][0].item<double>(), 721.5 / 4, 1e-12);
  EXPECT_NEAR(K2[0][1][2].item<double>(), 172.9 / 4, 1e-12);

  torch::manual_seed(4);
  auto Kr = torch::zeros({6, 3, 3}, torch::kDouble);
  Kr.select(1, 0).select(1, 0).uniform_(50, 900);
  Kr.select(1, 0).select(1, 1).uniform_(-2, 2);  // skew
  Kr.select(1, 0).select(1, 2).uniform_(10, 600);
  Kr.select(1, 1).select(1, 1).uniform_(50, 900);
  Kr.select(1, 1).select(1, 2).uniform_(10, 300);
  Kr.select(1, 2).select(1, 2).fill_(1);
  EXPECT_TRUE(torch::allclose(invert_intrinsics(Kr), torch::inverse(Kr), 1e-10, 1e-12));
}

TEST(Transforms, ShapeErrorsNameTheArgument) {
  try {
    pose_vec_to_mat(torch::zeros({2, 5}));
    FAIL() << "expected an error";
  } catch (const c10::Error& e) {
    EXPECT_NE(std::string(e.what()).find("pose must be [B,6]"), std::string::npos) << e.what();
  }
  EXPECT_THROW(invert_intrinsics(torch::zeros({3, 3})), c10::Error);
  EXPECT_THROW(euler_to_matrix(torch::zeros({2, 4})), c10::Error);
}

}  // namespace
}  // namespace sfm::geometry

namespace sfm::geometry {
namespace {

// The oracle pose (train.oracle: pose) feeds ground-truth transforms to the
// loss as pose vectors: the conversion must invert pose_vec_to_mat exactly.
TEST(Transforms, MatToPoseVecInvertsPoseVecToMat) {
  torch::manual_seed(3);
  auto v = torch::rand({64, 6}, torch::kDouble) * 2 - 1;
  v.narrow(1, 3, 3).mul_(1.5);  // rx, rz in (-1.5, 1.5); ry inside (-pi/2, pi/2)
  const auto T = pose_vec_to_mat(v);
  const auto back = mat_to_pose_vec(T);
  EXPECT_LT((back - v).abs().max().item<double>(), 1e-12);
  EXPECT_LT((mat_to_pose_vec(to_homogeneous(T)) - v).abs().max().item<double>(), 1e-12);
  EXPECT_LT((pose_vec_to_mat(back) - T).abs().max().item<double>(), 1e-12);
}

}  // namespace
}  // namespace sfm::geometry
