#include "sfmlearner/synth/kitti_writers.h"

#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>

#include "sfmlearner/core/text_io.h"

namespace sfm::synth {

namespace fs = std::filesystem;
using Eigen::Matrix3d;
using Eigen::Matrix4d;
using Eigen::Vector3d;

namespace {

std::string fmt_row(const double* v, int n, const char* f = "%.6e") {
  std::string s;
  char buf[40];
  for (int i = 0; i < n; ++i) {
    std::snprintf(buf, sizeof(buf), f, v[i]);
    s += (i ? " " : "") + std::string(buf);
  }
  return s;
}

std::string mat_row(const Eigen::MatrixXd& m) {
  std::vector<double> v;
  for (int r = 0; r < m.rows(); ++r)
    for (int c = 0; c < m.cols(); ++c) v.push_back(m(r, c));
  return fmt_row(v.data(), static_cast<int>(v.size()), "%.12e");
}

void write_png(const fs::path& p, const cv::Mat& m) {
  std::vector<uchar> buf;
  cv::imencode(".png", m, buf);
  write_file_atomic(p.string(), std::string(buf.begin(), buf.end()));
}

std::string timestamp(int64_t i) {
  // 10 Hz from 2011-09-26 12:00:00.
  const int64_t ns = i * 100000000LL;
  const int64_t sec = ns / 1000000000LL;
  char buf[64];
  std::snprintf(buf, sizeof(buf), "2011-09-26 12:%02lld:%02lld.%09lld", static_cast<long long>(sec / 60 % 60),
                static_cast<long long>(sec % 60), static_cast<long long>(ns % 1000000000LL));
  return buf;
}

// The 30 oxts fields for the IMU pose of frame i (velocities and rates by finite differences).
std::string oxts_line(const std::vector<Matrix4d>& imu_rel, size_t i, const Matrix4d& origin, double lat0) {
  const Matrix4d abs = origin * imu_rel[i];
  kitti::Oxts o = kitti::pose_to_oxts(abs, lat0);
  const size_t j = i + 1 < imu_rel.size() ? i + 1 : i, k = i + 1 < imu_rel.size() ? i : (i > 0 ? i - 1 : i);
  const Matrix4d a = origin * imu_rel[k], b = origin * imu_rel[j];
  const Vector3d vel_world = (b.topRightCorner<3, 1>() - a.topRightCorner<3, 1>()) / 0.1;
  const Vector3d vel_body = abs.topLeftCorner<3, 3>().transpose() * vel_world;
  const Eigen::AngleAxisd rot(Matrix3d(a.topLeftCorner<3, 3>().transpose() * b.topLeftCorner<3, 3>()));
  const Vector3d w = rot.axis() * rot.angle() / 0.1;
  double v[30] = {0};
  for (int n = 0; n < 6; ++n) v[n] = o.values[n];
  v[6] = vel_world.y();  // vn: north = Mercator y
  v[7] = vel_world.x();  // ve: east = Mercator x
  v[8] = vel_body.x();   // vf
  v[9] = vel_body.y();   // vl
  v[10] = vel_body.z();  // vu
  v[13] = 9.81;          // az (gravity)
  v[16] = 9.81;          // au
  v[17] = w.x(), v[18] = w.y(), v[19] = w.z();
  v[20] = w.x(), v[21] = w.y(), v[22] = w.z();
  v[23] = 0.05, v[24] = 0.02;  // pos/vel accuracy
  std::string s;
  char buf[40];
  for (int n = 0; n < 30; ++n) {
    if (n >= 25) std::snprintf(buf, sizeof(buf), "%d", n == 26 ? 10 : 4);
    else std::snprintf(buf, sizeof(buf), n < 3 ? "%.14g" : "%.17g", v[n]);
    s += (n ? " " : "") + std::string(buf);
  }
  return s + "\n";
}

std::string frame_name(const char* format, size_t i) {
  char name[32];
  std::snprintf(name, sizeof(name), format, i);
  return name;
}

// <date>/calib_*.txt and <date>/<date>_drive_NNNN_sync/: image_0N/data/%010d.png
// and timestamps.txt, oxts/, velodyne_points/, ground_truth/ (poses_0N.txt,
// depth_0N/) as io/kitti.h reads them.
class RawWriter : public KittiWriter {
 public:
  explicit RawWriter(const SynthOptions& o) : o_(o), root_(o.out_dir) {
    char drive_name[64];
    std::snprintf(drive_name, sizeof(drive_name), "%s_drive_%04d_sync", o.date.c_str(), o.drive);
    drive_ = root_ / o.date / drive_name;
    folder_ = drive_.string();
  }

  void write_drive(const kitti::DriveCalib& rig, const std::vector<Matrix4d>& poses) override {
    // Calibration files in KITTI's own format.
    std::ostringstream c;
    c << "calib_time: 09-Jan-2012 13:57:47\ncorner_dist: 9.950000e-02\n";
    for (int i = 0; i < 4; ++i) {
      const double S[2] = {static_cast<double>(o_.width), static_cast<double>(o_.height)};
      c << "S_rect_0" << i << ": " << fmt_row(S, 2) << "\n";
      Matrix3d R = i == 0 ? rig.cam.R_rect_00 : Matrix3d::Identity();
      c << "R_rect_0" << i << ": " << mat_row(R) << "\n";
      c << "P_rect_0" << i << ": " << mat_row(rig.cam.P_rect[i]) << "\n";
    }
    write_file_atomic((root_ / o_.date / "calib_cam_to_cam.txt").string(), c.str());
    auto rigid_file = [&](const Matrix4d& m) {
      return "calib_time: 15-Mar-2012 11:37:16\nR: " + mat_row(m.topLeftCorner<3, 3>()) + "\nT: " +
             mat_row(m.topRightCorner<3, 1>().transpose()) + "\n";
    };
    write_file_atomic((root_ / o_.date / "calib_velo_to_cam.txt").string(),
                      rigid_file(rig.cam_from_velo) + "delta_f: 0 0\ndelta_c: 0 0\n");
    write_file_atomic((root_ / o_.date / "calib_imu_to_velo.txt").string(), rigid_file(rig.velo_from_imu));

    std::string poses_cam0, stamps;
    for (size_t i = 0; i < poses.size(); ++i) {
      poses_cam0 += kitti::format_pose_line(poses[i]);
      stamps += timestamp(static_cast<int64_t>(i)) + "\n";
    }
    for (int cam : o_.cameras) {
      const std::string sub = "image_0" + std::to_string(cam);
      write_file_atomic((drive_ / sub / "timestamps.txt").string(), stamps);
      std::string cam_poses;
      const Matrix4d cam0_from_cam = cam_from_cam0(rig, cam).inverse();
      for (const auto& P : poses) cam_poses += kitti::format_pose_line(P * cam0_from_cam);
      write_file_atomic((drive_ / "ground_truth" / ("poses_0" + std::to_string(cam) + ".txt")).string(), cam_poses);
    }
    write_file_atomic((drive_ / "ground_truth" / "poses_00.txt").string(), poses_cam0);
    write_file_atomic((drive_ / "oxts" / "timestamps.txt").string(), stamps);
    write_file_atomic((drive_ / "oxts" / "dataformat.txt").string(),
                      "lat lon alt roll pitch yaw vn ve vf vl vu ax ay az af al au wx wy wz wf wl wu pos_accuracy "
                      "vel_accuracy navstat numsats posmode velmode orimode\n");
    if (o_.velodyne) write_file_atomic((drive_ / "velodyne_points" / "timestamps.txt").string(), stamps);

    // The IMU's pose at every frame, relative to the first (world_from_imu =
    // world_from_cam0 * cam0_from_imu), placed at a fixed spot on the globe.
    const Matrix4d cam0_from_imu = kitti::rect_cam_from_velo(rig, 0) * rig.velo_from_imu;
    const Matrix4d imu0 = poses[0] * cam0_from_imu;
    std::vector<Matrix4d> imu_rel;
    for (const auto& P : poses) imu_rel.push_back(imu0.inverse() * P * cam0_from_imu);
    const double lat0 = 49.011;
    kitti::Oxts origin_rec;
    origin_rec.values[0] = lat0;
    origin_rec.values[1] = 8.4234;
    origin_rec.values[2] = 112.5;
    origin_rec.values[5] = 0.3;  // heading
    const Matrix4d origin = kitti::oxts_absolute_pose(origin_rec, std::cos(lat0 * M_PI / 180));
    for (size_t i = 0; i < poses.size(); ++i) {
      write_file_atomic((drive_ / "oxts" / "data" / frame_name("%010zu.txt", i)).string(),
                        oxts_line(imu_rel, i, origin, lat0));
    }
  }

  void write_frame(size_t i, int cam, const cv::Mat& image, const cv::Mat& depth16) override {
    const std::string name = frame_name("%010zu.png", i);
    write_png(drive_ / ("image_0" + std::to_string(cam)) / "data" / name, image);
    write_png(drive_ / "ground_truth" / ("depth_0" + std::to_string(cam)) / name, depth16);
  }

  bool has_scans() const override { return o_.velodyne; }
  void write_scan(size_t i, const std::vector<float>& pts) override {
    write_file_atomic((drive_ / "velodyne_points" / "data" / frame_name("%010zu.bin", i)).string(),
                      std::string(reinterpret_cast<const char*>(pts.data()), pts.size() * sizeof(float)));
  }

 private:
  const SynthOptions& o_;
  fs::path root_, drive_;
};

// sequences/NN/: image_N/%06d.png, depth_N/ (the ground truth beside them),
// calib.txt (P0..P3, Tr), times.txt; poses/NN.txt (camera 0).
class OdometryWriter : public KittiWriter {
 public:
  explicit OdometryWriter(const SynthOptions& o) : o_(o), root_(o.out_dir), seq_(root_ / "sequences" / o.sequence) {
    folder_ = seq_.string();
  }

  void write_drive(const kitti::DriveCalib& rig, const std::vector<Matrix4d>& poses) override {
    std::ostringstream c;
    for (int i = 0; i < 4; ++i) c << "P" << i << ": " << mat_row(rig.cam.P_rect[i]) << "\n";
    c << "Tr: " << mat_row(kitti::rect_cam_from_velo(rig, 0).topRows<3>()) << "\n";
    write_file_atomic((seq_ / "calib.txt").string(), c.str());
    std::string poses_cam0, times;
    for (size_t i = 0; i < poses.size(); ++i) {
      poses_cam0 += kitti::format_pose_line(poses[i]);
      char tb[32];
      std::snprintf(tb, sizeof(tb), "%e\n", 0.1 * static_cast<double>(i));
      times += tb;
    }
    write_file_atomic((seq_ / "times.txt").string(), times);
    write_file_atomic((root_ / "poses" / (o_.sequence + ".txt")).string(), poses_cam0);
  }

  void write_frame(size_t i, int cam, const cv::Mat& image, const cv::Mat& depth16) override {
    const std::string name = frame_name("%06zu.png", i);
    write_png(seq_ / ("image_" + std::to_string(cam)) / name, image);
    write_png(seq_ / ("depth_" + std::to_string(cam)) / name, depth16);
  }

 private:
  const SynthOptions& o_;
  fs::path root_, seq_;
};

}  // namespace

std::unique_ptr<KittiWriter> make_kitti_writer(const SynthOptions& o) {
  switch (o.layout) {
    case Layout::KittiRaw:
      return std::make_unique<RawWriter>(o);
    case Layout::KittiOdometry:
      return std::make_unique<OdometryWriter>(o);
  }
  return nullptr;
}

}  // namespace sfm::synth
