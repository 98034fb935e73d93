#include "sfmlearner/io/kitti.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <torch/torch.h>

#include <fstream>

#include "geometry/warp.h"
#include "sfmlearner/core/error.h"
#include "sfmlearner/core/text_io.h"
#include "tests/test_util.h"

namespace sfm::kitti {
namespace {

using sfm::testing::TempDir;

std::string frame_name(int i) {
  char buf[16];
  std::snprintf(buf, sizeof(buf), "%010d", i);
  return buf;
}

void write(const std::filesystem::path& p, const std::string& text) {
  std::ofstream(p) << text;
}

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const sfm::Error& e) {
    return e.what();
  }
  return "";
}

TEST(KittiCalib, ReadsTheRealCalibration) {
  SFM_REQUIRE_SHARED_DATA();
  const auto calib = read_drive_calib(sfm::testing::kitti_raw_date().string());
  const auto K = intrinsics(calib.cam, 2);
  EXPECT_NEAR(K(0, 0), 721.5377, 1e-9);
  EXPECT_NEAR(K(0, 2), 609.5593, 1e-9);
  EXPECT_NEAR(K(1, 2), 172.854, 1e-9);
  EXPECT_EQ(calib.cam.S_rect[2], Eigen::Vector2i(1242, 375));
  // Camera 2 sits about 6 cm left of camera 0 in the rectified frame.
  const Eigen::Matrix4d c2 = rect_cam_from_velo(calib, 2), c0 = rect_cam_from_velo(calib, 0);
  EXPECT_NEAR((c2 * c0.inverse())(0, 3), 0.06, 0.01);
}

TEST(KittiCalib, MalformedFilesNameFileLineAndKey) {
  TempDir dir;
  const auto bad = dir / "calib_cam_to_cam.txt";
  write(bad, "calib_time: 09-Jan-2012 13:57:47\nP_rect_00: 1 0 2 0 0 1 2 0 0 0 1 x\n");
  const auto msg = error_of([&] { read_cam_to_cam(bad.string()); });
  EXPECT_NE(msg.find(bad.string() + ":2"), std::string::npos) << msg;
  EXPECT_NE(msg.find("'x'"), std::string::npos) << msg;

  write(bad, "P_rect_00: 1 0 2 0 0 1 2 0 0 0 1 0\n");
  const auto missing = error_of([&] { read_cam_to_cam(bad.string()); });
  EXPECT_NE(missing.find("missing key 'S_rect_00'"), std::string::npos) << missing;

  write(bad, "R: 1 0 0 0 1 0 0 0\nT: 0 0 0\n");
  const auto count = error_of([&] { read_rigid_calib(bad.string()); });
  EXPECT_NE(count.find("expected 9 numbers, got 8"), std::string::npos) << count;

  write(bad, "R: 2 0 0 0 1 0 0 0 1\nT: 0 0 0\n");
  EXPECT_NE(error_of([&] { read_rigid_calib(bad.string()); }).find("not a rotation"), std::string::npos);

  write(bad, "R: nan 0 0 0 1 0 0 0 1\nT: 0 0 0\n");
  EXPECT_NE(error_of([&] { read_rigid_calib(bad.string()); }).find("finite"), std::string::npos);

  EXPECT_NE(error_of([&] { read_rigid_calib((dir / "absent.txt").string()); }).find("file not found"),
            std::string::npos);
  EXPECT_NE(error_of([&] { read_rigid_calib(dir.path().string()); }).find("found a folder"), std::string::npos);
  write(bad, "");
  EXPECT_NE(error_of([&] { read_rigid_calib(bad.string()); }).find("empty file"), std::string::npos);
}

TEST(KittiOxts, DevkitPosesOfTheRealDrive) {
  SFM_REQUIRE_SHARED_DATA();
  const auto records = read_oxts_folder((sfm::testing::kitti_drive() / "oxts").string());
  ASSERT_EQ(records.size(), 144u);
  const auto poses = oxts_to_poses(records);
  EXPECT_LT((poses[0] - Eigen::Matrix4d::Identity()).cwiseAbs().maxCoeff(), 1e-8);
  // "car moving about 1.2 m per frame": the IMU's step length agrees with its
  // own forward speed at 10 Hz (within the GPS timing jitter: steps alternate
  // between about 1.18 and 1.29 m at a steady 11.8 m/s).
  for (size_t i = 1; i < poses.size(); i += 13) {
    const double step = (poses[i].topRightCorner<3, 1>() - poses[i - 1].topRightCorner<3, 1>()).norm();
    EXPECT_GT(step, 0.8) << i;
    EXPECT_LT(step, 1.6) << i;
    EXPECT_NEAR(step, 0.1 * 0.5 * (records[i].forward_speed() + records[i - 1].forward_speed()), 0.15) << i;
  }
}

TEST(KittiOxts, PoseToOxtsRoundTrip) {
  const double lat0 = 49.01;
  Oxts origin;
  origin.values[0] = lat0;
  origin.values[1] = 8.43;
  origin.values[2] = 110;
  const double scale = std::cos(lat0 * M_PI / 180);
  const Eigen::Matrix4d T0 = oxts_absolute_pose(origin, scale);
  std::vector<Oxts> recs{origin};
  std::vector<Eigen::Matrix4d> truth{Eigen::Matrix4d::Identity()};
  for (int i = 1; i < 20; ++i) {
    Eigen::Matrix4d rel = Eigen::Matrix4d::Identity();
    rel.topLeftCorner<3, 3>() = (Eigen::AngleAxisd(0.05 * i, Eigen::Vector3d::UnitZ()) *
                                 Eigen::AngleAxisd(0.01 * i, Eigen::Vector3d::UnitY()) *
                                 Eigen::AngleAxisd(-0.02 * i, Eigen::Vector3d::UnitX()))
                                    .toRotationMatrix();
    rel.topRightCorner<3, 1>() = Eigen::Vector3d(1.1 * i, 0.3 * i, 0.05 * i);
    truth.push_back(rel);
    recs.push_back(pose_to_oxts(T0 * rel, lat0));
  }
  const auto poses = oxts_to_poses(recs);
  for (size_t i = 0; i < poses.size(); ++i) {
    EXPECT_LT((poses[i] - truth[i]).cwiseAbs().maxCoeff(), 1e-6) << i;
  }
}

TEST(KittiVelodyne, DepthMapOfARealScan) {
  SFM_REQUIRE_SHARED_DATA();
  const auto calib = read_drive_calib(sfm::testing::kitti_raw_date().string());
  const auto scan = read_velodyne((sfm::testing::kitti_drive() / "velodyne_points/data/0000000010.bin").string());
  EXPECT_GT(scan.rows(), 50000);
  const auto depth = velodyne_depth_map(scan, calib, 2, 375, 1242);
  const int hits = cv::countNonZero(depth);
  EXPECT_GT(hits, 10000);
  EXPECT_LT(hits, 40000);
  double lo, hi;
  cv::minMaxLoc(depth, &lo, &hi, nullptr, nullptr, depth > 0);
  EXPECT_GT(lo, 1.0);
  EXPECT_LT(hi, 130.0);
  // The lidar sees nothing in the top third of the image (above its beams).
  EXPECT_EQ(cv::countNonZero(depth.rowRange(0, 100)), 0);
}

TEST(KittiVelodyne, TruncatedScanIsAnError) {
  TempDir dir;
  write(dir / "scan.bin", std::string(4 * 4 * 3 + 5, '\0'));
  EXPECT_NE(error_of([&] { read_velodyne((dir / "scan.bin").string()); }).find("whole number"),
            std::string::npos);
}

// Real pixels: warping the neighbour frame into the target with lidar depth
// and the oxts relative pose must explain the target far better than no warp
// or a wrong pose.
TEST(KittiWarp, OxtsPoseAndLidarDepthExplainTheNeighbourFrame) {
  SFM_REQUIRE_SHARED_DATA();
  const auto drive = sfm::testing::kitti_drive();
  const auto calib = read_drive_calib(sfm::testing::kitti_raw_date().string());
  const auto cams = imu_to_camera_poses(oxts_to_poses(read_oxts_folder((drive / "oxts").string())), calib, 2);
  const int tgt = 10;
  const auto scan = read_velodyne((drive / "velodyne_points/data" / (frame_name(tgt) + ".bin")).string());
  const cv::Mat lidar = velodyne_depth_map(scan, calib, 2, 375, 1242, GtDepth::CameraZ);

  auto load = [&](int i) {
    cv::Mat img = cv::imread((drive / "image_02/data" / (frame_name(i) + ".png")).string(), cv::IMREAD_GRAYSCALE);
    EXPECT_FALSE(img.empty());
    cv::Mat f;
    img.convertTo(f, CV_32F, 1.0 / 255);
    return torch::from_blob(f.data, {1, 1, f.rows, f.cols}, torch::kFloat).clone().to(torch::kDouble);
  };
  const auto target = load(tgt);
  const auto depth_t = torch::from_blob(lidar.data, {1, 1, 375, 1242}, torch::kFloat).clone().to(torch::kDouble);
  const auto has_lidar = depth_t.gt(0);
  const auto dense = torch::where(has_lidar, depth_t, torch::full_like(depth_t, 10.0));
  Eigen::Matrix3d K = intrinsics(calib.cam, 2);
  auto Kt = torch::zeros({1, 3, 3}, torch::kDouble);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) Kt[0][r][c] = K(r, c);

  for (int src : {tgt - 1, tgt + 1}) {
    const auto source = load(src);
    const Eigen::Matrix4d src_from_tgt = cams[src].inverse() * cams[tgt];
    auto T = torch::zeros({1, 4, 4}, torch::kDouble);
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) T[0][r][c] = src_from_tgt(r, c);
    auto error_with = [&](const torch::Tensor& transform) {
      const auto w = geometry::inverse_warp(source, dense, transform, Kt);
      const auto m = has_lidar.logical_and(w.valid.gt(0));
      return ((w.warped - target).abs().masked_select(m)).mean().item<double>();
    };
    const double good = error_with(T);
    const double none = error_with(torch::eye(4, torch::kDouble).unsqueeze(0));
    const double wrong = error_with(geometry::invert_rigid(T));  // motion in the wrong direction
    std::printf("source %d: photometric error at lidar pixels: oxts pose %.4f, no warp %.4f, reversed %.4f\n",
                src, good, none, wrong);
    // Measured: 0.067 against 0.100-0.105 (no warp) and 0.122-0.123 (reversed).
    // The floor is set by the spinning lidar: at 12 m/s the car moves 1.2 m
    // during one sweep, so the scan is not one instant.
    EXPECT_LT(good, 0.75 * none);
    EXPECT_LT(good, 0.6 * wrong);
  }
}

}  // namespace
}  // namespace sfm::kitti
