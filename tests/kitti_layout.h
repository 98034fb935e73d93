// Builds small KITTI-layout folders for tests: textured frames of a camera
// sliding sideways and calibration files with the 2011_09_26 rig's values.
#pragma once

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <filesystem>
#include <fstream>
#include <string>

namespace sfm::testing {

inline void write_kitti_calib(const std::filesystem::path& date_dir) {
  std::filesystem::create_directories(date_dir);
  std::ofstream c(date_dir / "calib_cam_to_cam.txt");
  c << "calib_time: 09-Jan-2012 13:57:47\ncorner_dist: 9.950000e-02\n";
  const char* P[4] = {"7.215377e+02 0.000000e+00 6.095593e+02 0.000000e+00 0.000000e+00 7.215377e+02 1.728540e+02 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00 0.000000e+00",
                      "7.215377e+02 0.000000e+00 6.095593e+02 -3.875744e+02 0.000000e+00 7.215377e+02 1.728540e+02 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00 0.000000e+00",
                      "7.215377e+02 0.000000e+00 6.095593e+02 4.485728e+01 0.000000e+00 7.215377e+02 1.728540e+02 2.163791e-01 0.000000e+00 0.000000e+00 1.000000e+00 2.745884e-03",
                      "7.215377e+02 0.000000e+00 6.095593e+02 -3.395242e+02 0.000000e+00 7.215377e+02 1.728540e+02 2.199936e+00 0.000000e+00 0.000000e+00 1.000000e+00 2.729905e-03"};
  for (int i = 0; i < 4; ++i) {
    c << "S_rect_0" << i << ": 1.242000e+03 3.750000e+02\n";
    c << "R_rect_0" << i << ": 1 0 0 0 1 0 0 0 1\n";
    c << "P_rect_0" << i << ": " << P[i] << "\n";
  }
  std::ofstream(date_dir / "calib_velo_to_cam.txt")
      << "calib_time: 15-Mar-2012 11:37:16\nR: 7.533745e-03 -9.999714e-01 -6.166020e-04 1.480249e-02 7.280733e-04 "
         "-9.998902e-01 9.998621e-01 7.523790e-03 1.480755e-02\nT: -4.069766e-03 -7.631618e-02 -2.717806e-01\n";
  std::ofstream(date_dir / "calib_imu_to_velo.txt")
      << "calib_time: 25-May-2012 16:47:16\nR: 9.999976e-01 7.553071e-04 -2.035826e-03 -7.854027e-04 9.998898e-01 "
         "-1.482298e-02 2.024406e-03 1.482454e-02 9.998881e-01\nT: -8.086759e-01 3.195559e-01 -7.997231e-01\n";
}

// `frames` frames of 375 x 1242; with repeat_first the first frame is repeated (a static camera).
inline void write_kitti_camera(const std::filesystem::path& drive_dir, int cam, int frames, bool repeat_first = false,
                               int width = 1242, int height = 375) {
  char sub[32];
  std::snprintf(sub, sizeof(sub), "image_%02d/data", cam);
  const auto dir = drive_dir / sub;
  std::filesystem::create_directories(dir);
  cv::Mat noise(height, width + frames * 12, CV_8UC3);
  cv::randu(noise, cv::Scalar::all(0), cv::Scalar::all(255));
  cv::Mat pano;
  cv::GaussianBlur(noise, pano, cv::Size(0, 0), 3);
  for (int i = 0; i < frames; ++i) {
    char name[32];
    std::snprintf(name, sizeof(name), "%010d.png", i);
    const int x = repeat_first ? 0 : i * 12;
    cv::imwrite((dir / name).string(), pano(cv::Rect(x, 0, width, height)));
  }
}

}  // namespace sfm::testing
