// Readers for KITTI raw and odometry files (calibration, oxts, velodyne,
// poses) and the Eigen-split ground-truth depth projection. Used by data
// preparation, the synthetic world's round trips, evaluation and tests.
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include <array>
#include <string>
#include <vector>

namespace sfm::kitti {

using Mat34 = Eigen::Matrix<double, 3, 4>;

// calib_cam_to_cam.txt: rectified projections P_rect_00..03, R_rect_00 and the
// rectified image sizes S_rect_0X (width, height).
struct CamToCam {
  std::array<Mat34, 4> P_rect;
  Eigen::Matrix3d R_rect_00;
  std::array<Eigen::Vector2i, 4> S_rect;  // (width, height)
};
CamToCam read_cam_to_cam(const std::string& path);

// A rigid calibration file with "R:" (9 numbers, row-major) and "T:" (3):
// calib_velo_to_cam.txt gives cam_from_velo, calib_imu_to_velo.txt velo_from_imu.
Eigen::Matrix4d read_rigid_calib(const std::string& path);

// The three calibration files of a KITTI raw date folder.
struct DriveCalib {
  CamToCam cam;
  Eigen::Matrix4d cam_from_velo;  // unrectified camera 0
  Eigen::Matrix4d velo_from_imu;
};
DriveCalib read_drive_calib(const std::string& date_dir);

// Intrinsics of rectified camera `cam` (the left 3x3 of P_rect_0X).
Eigen::Matrix3d intrinsics(const CamToCam& calib, int cam);

// Rigid transform from velodyne to the rectified camera `cam` frame:
// [I | K^-1 P(:,3)] * R_rect_00 * cam_from_velo.
Eigen::Matrix4d rect_cam_from_velo(const DriveCalib& calib, int cam);

// One oxts record: 30 numbers (lat, lon, alt, roll, pitch, yaw, vn, ve, vf, vl, vu, ...).
struct Oxts {
  std::array<double, 30> values{};
  double lat() const { return values[0]; }
  double lon() const { return values[1]; }
  double alt() const { return values[2]; }
  double roll() const { return values[3]; }
  double pitch() const { return values[4]; }
  double yaw() const { return values[5]; }
  double forward_speed() const { return values[8]; }  // vf, m/s
};
Oxts read_oxts(const std::string& path);
// The record files of oxts/data, sorted; an error if the folder is missing or empty.
std::vector<Oxts> read_oxts_folder(const std::string& oxts_dir);

// IMU poses world_from_imu of every record relative to the first, as the
// KITTI devkit's convertOxtsToPose: Mercator position at the first record's
// latitude scale, R = Rz(yaw) * Ry(pitch) * Rx(roll).
std::vector<Eigen::Matrix4d> oxts_to_poses(const std::vector<Oxts>& records);
// The inverse mapping for one pose: an oxts record whose pose (with the given
// origin scale and first-record transform) is world_from_imu. Used by the
// synthetic world to write oxts files; lat0 fixes the Mercator scale.
Oxts pose_to_oxts(const Eigen::Matrix4d& world_from_imu_abs, double lat0);
// Mercator translation and rotation of a record as an absolute pose (no origin).
Eigen::Matrix4d oxts_absolute_pose(const Oxts& record, double mercator_scale);

// Camera `cam` poses world_from_cam from IMU poses: world_from_imu * imu_from_cam.
std::vector<Eigen::Matrix4d> imu_to_camera_poses(const std::vector<Eigen::Matrix4d>& world_from_imu,
                                                 const DriveCalib& calib, int cam);

// velodyne_points/data/*.bin: float32 (x, y, z, reflectance) rows.
Eigen::Matrix<float, Eigen::Dynamic, 4, Eigen::RowMajor> read_velodyne(const std::string& path);

enum class GtDepth {
  VeloX,    // the velodyne forward coordinate (reference code, vel_depth = True)
  CameraZ,  // z in the rectified camera (the PyTorch port)
};

// Eigen-split ground truth: points with x >= 0 projected with
// P_rect_0X * R_rect_00 * cam_from_velo, pixel = round(u/w) - 1 (ties to
// even, as NumPy), nearest point wins, 0 = no point. -> CV_32F height x width.
cv::Mat velodyne_depth_map(const Eigen::Matrix<float, Eigen::Dynamic, 4, Eigen::RowMajor>& scan,
                           const DriveCalib& calib, int cam, int height, int width,
                           GtDepth mode = GtDepth::VeloX);

// poses/NN.txt: one row-major 3x4 camera-to-world matrix per line -> 4x4.
std::vector<Eigen::Matrix4d> read_poses(const std::string& path);
std::string format_pose_line(const Eigen::Matrix4d& pose);

// Odometry calib.txt: P0..P3 (3x4).
std::array<Mat34, 4> read_odometry_calib(const std::string& path);

}  // namespace sfm::kitti
