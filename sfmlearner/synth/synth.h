// A synthetic driving world with exact ground truth, written in the KITTI raw
// and KITTI odometry layouts so every tool runs on it unchanged.
//
// World frame: camera 0 (rectified) at frame 0, KITTI camera axes (x right,
// y down, z forward); the ground lies 1.65 m below the camera path. Scenes
// are oriented boxes (buildings, walls, parked cars, poles, trees) placed
// along the path, a textured road with lane markings, and a sky at infinity.
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include <cstdint>
#include <string>
#include <vector>

#include "sfmlearner/core/name_table.h"
#include "sfmlearner/io/kitti.h"

namespace sfm::synth {

// The folder layouts the world is written in (synth/kitti_writers.h: one
// writer each, the mirror of io/kitti.h's readers).
enum class Layout {
  KittiRaw,       // <date>/<date>_drive_NNNN_sync: images, oxts, velodyne, calib_*.txt, ground_truth/
  KittiOdometry,  // sequences/NN (images, calib.txt, times.txt) and poses/NN.txt
};
inline constexpr NameTable<Layout, 2> kLayoutNames{
    {{Layout::KittiRaw, "kitti_raw"}, {Layout::KittiOdometry, "kitti_odometry"}}};

struct SynthOptions {
  std::string out_dir;
  Layout layout = Layout::KittiRaw;
  std::string trajectory = "straight";  // straight | curved | stop_and_go | drive | a poses file (KITTI odometry)
  int64_t frames = 100;
  int64_t first_frame = 0;            // poses file: first line used
  int64_t subsample = 1;              // poses file: every N-th pose
  double speed = 1.2;                 // m per frame (10 Hz) for the built-in trajectories; drive: the top speed
  int width = 1242;
  int height = 375;
  uint64_t seed = 0;
  int moving_cars = 0;                // independently moving cars (exercise the explainability mask)
  double waiting_cars = 0;            // static cars per 100 m standing in the other lane (e.g. queued at a light)
  bool lighting_change = false;       // slow global brightness change over the sequence
  std::vector<int> cameras{2, 3};     // colour cameras to render
  std::string date = "2011_09_26";
  int drive = 1;                      // kitti_raw: 2011_09_26_drive_0001_sync
  std::string sequence = "00";        // kitti_odometry
  bool velodyne = true;
  int supersample = 3;                // edge pixels: supersample x supersample rays
  int threads = 2;
  bool progress = true;
};

// The real 2011_09_26 rig (P_rect_02/03, R_rect_00, velo_to_cam, imu_to_velo),
// with the projections scaled to width x height.
kitti::DriveCalib kitti_rig(int width, int height);

// Rectified camera `cam`'s frame from camera 0's: [I | K^-1 P_rect_0cam(:, 3)].
Eigen::Matrix4d cam_from_cam0(const kitti::DriveCalib& rig, int cam);

struct SynthSummary {
  int64_t frames = 0;
  std::string drive_dir;  // the folder holding image_02 etc. (kitti_raw) or sequences/NN (odometry)
  double seconds_per_frame = 0;
};

SynthSummary generate(const SynthOptions& options);

// world_from_cam0 for every frame of a trajectory (exposed for tests).
std::vector<Eigen::Matrix4d> make_trajectory(const SynthOptions& options);

}  // namespace sfm::synth
