#include "sfmlearner/io/kitti.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <algorithm>

#include "sfmlearner/core/error.h"
#include "sfmlearner/core/text_io.h"

namespace sfm::kitti {

namespace fs = std::filesystem;

namespace {

constexpr double kEarthRadius = 6378137.0;  // the devkit's Mercator radius

Mat34 to_mat34(const std::vector<double>& v) {
  Mat34 m;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = v[4 * r + c];
  return m;
}

Eigen::Matrix3d rot_x(double a) { return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitX()).toRotationMatrix(); }
Eigen::Matrix3d rot_y(double a) { return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitY()).toRotationMatrix(); }
Eigen::Matrix3d rot_z(double a) { return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ()).toRotationMatrix(); }

}  // namespace

CamToCam read_cam_to_cam(const std::string& path) {
  const auto f = KeyValueFile::read(path);
  CamToCam c;
  for (int i = 0; i < 4; ++i) {
    const std::string id = "0" + std::to_string(i);
    c.P_rect[i] = to_mat34(f.numbers("P_rect_" + id, 12));
    const auto s = f.numbers("S_rect_" + id, 2);
    // An image size: whole pixels, and within int before the cast.
    for (double v : s) {
      if (!(v >= 1 && v <= 1e6) || v != std::floor(v)) {
        fail(path, "S_rect_" + id + ": expected the image size in whole pixels (width height), got " +
                       std::to_string(v));
      }
    }
    c.S_rect[i] = Eigen::Vector2i(static_cast<int>(s[0]), static_cast<int>(s[1]));
    if (c.P_rect[i](0, 0) <= 0 || c.P_rect[i](1, 1) <= 0) {
      fail(path, "P_rect_" + id + ": expected positive focal lengths");
    }
  }
  const auto r = f.numbers("R_rect_00", 9);
  c.R_rect_00 = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(r.data());
  return c;
}

Eigen::Matrix4d read_rigid_calib(const std::string& path) {
  const auto f = KeyValueFile::read(path);
  const auto r = f.numbers("R", 9);
  const auto t = f.numbers("T", 3);
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(r.data());
  m.topRightCorner<3, 1>() = Eigen::Vector3d(t[0], t[1], t[2]);
  const double orth = (m.topLeftCorner<3, 3>() * m.topLeftCorner<3, 3>().transpose() -
                       Eigen::Matrix3d::Identity()).norm();
  if (orth > 1e-3) fail(path, "R is not a rotation matrix (|R R^T - I| = " + std::to_string(orth) + ")");
  return m;
}

DriveCalib read_drive_calib(const std::string& date_dir) {
  const fs::path d(date_dir);
  DriveCalib c;
  c.cam = read_cam_to_cam((d / "calib_cam_to_cam.txt").string());
  c.cam_from_velo = read_rigid_calib((d / "calib_velo_to_cam.txt").string());
  c.velo_from_imu = read_rigid_calib((d / "calib_imu_to_velo.txt").string());
  return c;
}

Eigen::Matrix3d intrinsics(const CamToCam& calib, int cam) {
  return calib.P_rect.at(cam).leftCols<3>();
}

Eigen::Matrix4d rect_cam_from_velo(const DriveCalib& calib, int cam) {
  const Mat34& P = calib.cam.P_rect.at(cam);
  Eigen::Matrix4d offset = Eigen::Matrix4d::Identity();
  offset.topRightCorner<3, 1>() = P.leftCols<3>().inverse() * P.col(3);
  Eigen::Matrix4d rect = Eigen::Matrix4d::Identity();
  rect.topLeftCorner<3, 3>() = calib.cam.R_rect_00;
  return offset * rect * calib.cam_from_velo;
}

Oxts read_oxts(const std::string& path) {
  const auto rows = read_number_rows(path, 30);
  if (rows.size() != 1) fail(path, "expected one line of 30 numbers, got " + std::to_string(rows.size()) + " lines");
  Oxts o;
  std::copy(rows[0].begin(), rows[0].end(), o.values.begin());
  return o;
}

std::vector<Oxts> read_oxts_folder(const std::string& oxts_dir) {
  const fs::path data = fs::path(oxts_dir) / "data";
  std::error_code ec;
  if (!fs::is_directory(data, ec)) fail(data.string(), "oxts data folder not found");
  std::vector<std::string> files;
  for (const auto& e : fs::directory_iterator(data)) {
    if (e.path().extension() == ".txt") files.push_back(e.path().string());
  }
  if (files.empty()) fail(data.string(), "no oxts .txt records");
  std::sort(files.begin(), files.end());
  std::vector<Oxts> out;
  out.reserve(files.size());
  for (const auto& f : files) out.push_back(read_oxts(f));
  return out;
}

Eigen::Matrix4d oxts_absolute_pose(const Oxts& o, double scale) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  const double tx = scale * o.lon() * M_PI * kEarthRadius / 180.0;
  const double ty = scale * kEarthRadius * std::log(std::tan((90.0 + o.lat()) * M_PI / 360.0));
  T.topRightCorner<3, 1>() = Eigen::Vector3d(tx, ty, o.alt());
  T.topLeftCorner<3, 3>() = rot_z(o.yaw()) * rot_y(o.pitch()) * rot_x(o.roll());
  return T;
}

std::vector<Eigen::Matrix4d> oxts_to_poses(const std::vector<Oxts>& records) {
  std::vector<Eigen::Matrix4d> poses;
  if (records.empty()) return poses;
  const double scale = std::cos(records[0].lat() * M_PI / 180.0);
  const Eigen::Matrix4d first_inv = oxts_absolute_pose(records[0], scale).inverse();
  for (const auto& r : records) poses.push_back(first_inv * oxts_absolute_pose(r, scale));
  return poses;
}

Oxts pose_to_oxts(const Eigen::Matrix4d& T, double lat0) {
  const double scale = std::cos(lat0 * M_PI / 180.0);
  Oxts o;
  const double lon = T(0, 3) * 180.0 / (scale * M_PI * kEarthRadius);
  const double lat = std::atan(std::exp(T(1, 3) / (scale * kEarthRadius))) * 360.0 / M_PI - 90.0;
  // R = Rz(yaw) Ry(pitch) Rx(roll)
  const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
  const double pitch = std::asin(std::clamp(-R(2, 0), -1.0, 1.0));
  const double roll = std::atan2(R(2, 1), R(2, 2));
  const double yaw = std::atan2(R(1, 0), R(0, 0));
  o.values[0] = lat;
  o.values[1] = lon;
  o.values[2] = T(2, 3);
  o.values[3] = roll;
  o.values[4] = pitch;
  o.values[5] = yaw;
  return o;
}

std::vector<Eigen::Matrix4d> imu_to_camera_poses(const std::vector<Eigen::Matrix4d>& world_from_imu,
                                                 const DriveCalib& calib, int cam) {
  const Eigen::Matrix4d cam_from_imu = rect_cam_from_velo(calib, cam) * calib.velo_from_imu;
  const Eigen::Matrix4d imu_from_cam = cam_from_imu.inverse();
  std::vector<Eigen::Matrix4d> out;
  out.reserve(world_from_imu.size());
  for (const auto& T : world_from_imu) out.push_back(T * imu_from_cam);
  return out;
}

Eigen::Matrix<float, Eigen::Dynamic, 4, Eigen::RowMajor> read_velodyne(const std::string& path) {
  std::error_code ec;
  if (fs::is_directory(path, ec)) fail(path, "expected a file, found a folder");
  if (!fs::is_regular_file(path, ec)) fail(path, "velodyne scan not found");
  const auto size = fs::file_size(path, ec);
  if (ec) fail(path, "cannot stat: " + ec.message());
  if (size == 0) fail(path, "empty file: expected (x, y, z, r) float32 rows");
  if (size % (4 * sizeof(float)) != 0) {
    fail(path, "size " + std::to_string(size) + " bytes is not a whole number of (x, y, z, r) float32 rows");
  }
  Eigen::Matrix<float, Eigen::Dynamic, 4, Eigen::RowMajor> pts(size / (4 * sizeof(float)), 4);
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(path, "cannot open for reading");
  in.read(reinterpret_cast<char*>(pts.data()), static_cast<std::streamsize>(size));
  if (!in) fail(path, "truncated read");
  if (!pts.allFinite()) fail(path, "contains NaN or infinite values");
  return pts;
}

cv::Mat velodyne_depth_map(const Eigen::Matrix<float, Eigen::Dynamic, 4, Eigen::RowMajor>& scan,
                           const DriveCalib& calib, int cam, int height, int width, GtDepth mode) {
  Eigen::Matrix4d rect = Eigen::Matrix4d::Identity();
  rect.topLeftCorner<3, 3>() = calib.cam.R_rect_00;
  const Mat34 P = calib.cam.P_rect.at(cam) * rect * calib.cam_from_velo;
  cv::Mat depth(height, width, CV_32F, cv::Scalar(0));
  for (Eigen::Index i = 0; i < scan.rows(); ++i) {
    const double x = scan(i, 0);
    if (x < 0) continue;
    const Eigen::Vector3d p = P * Eigen::Vector4d(x, scan(i, 1), scan(i, 2), 1.0);
    // NumPy's round (half to even) under the default rounding mode, then the
    // reference's "- 1" to match the KITTI MATLAB code.
    const double u = std::nearbyint(p(0) / p(2)) - 1;
    const double v = std::nearbyint(p(1) / p(2)) - 1;
    if (!(u >= 0 && v >= 0 && u < width && v < height)) continue;
    const float d = static_cast<float>(mode == GtDepth::VeloX ? x : p(2));
    float& cell = depth.at<float>(static_cast<int>(v), static_cast<int>(u));
    if (cell == 0 || d < cell) cell = d;
  }
  cv::max(depth, 0.0, depth);
  return depth;
}

std::vector<Eigen::Matrix4d> read_poses(const std::string& path) {
  std::vector<Eigen::Matrix4d> out;
  for (const auto& row : read_number_rows(path, 12)) {
    Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
    T.topRows<3>() = to_mat34(row);
    out.push_back(T);
  }
  return out;
}

std::string format_pose_line(const Eigen::Matrix4d& T) {
  std::string s;
  char buf[32];
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) {
      std::snprintf(buf, sizeof(buf), "%.9e", T(r, c));
      if (!s.empty()) s += ' ';
      s += buf;
    }
  return s + "\n";
}

std::array<Mat34, 4> read_odometry_calib(const std::string& path) {
  const auto f = KeyValueFile::read(path);
  std::array<Mat34, 4> P;
  for (int i = 0; i < 4; ++i) P[i] = to_mat34(f.numbers("P" + std::to_string(i), 12));
  return P;
}

}  // namespace sfm::kitti
