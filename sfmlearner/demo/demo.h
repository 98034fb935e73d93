// The main job: synthesise a KITTI-format world, prepare it, train, evaluate
// depth and pose against their baselines, and draw the results.
#pragma once

#include <string>
#include <vector>

namespace sfm {

struct DemoOptions {
  std::string out_dir = "demo_out";
  std::string config = "configs/demo.yaml";
  std::vector<std::string> overrides;  // --set for the training config (both runs)
  // The pose model's config, trained in its own run on 5-frame snippets (its
  // own where the depth config's are of another length; with
  // train.init_networks: depth its DispNet starts from the depth run's last):
  // "" = demo_pose.yaml beside `config`; "none" = one model (the depth run's PoseExpNet).
  std::string pose_config;
  std::vector<std::string> pose_overrides;  // --pose-set: the pose run's alone, after --set
  int train_drives = 5;
  int frames_per_drive = 150;
  int test_frames = 150;
  int odometry_frames = 200;
  double speed = 1.5;      // top speed of every synthetic drive, metres per frame (10 Hz; KITTI's ~54 km/h)
  // Static cars per 100 m standing in the other lane of the training drives
  // (synth --waiting-cars); the held-out drive and the odometry sequence have none.
  double waiting_cars = 0;
  int image_width = 624;   // synthetic images (intrinsics scaled from the KITTI rig)
  int image_height = 188;
  int threads = 2;
  // Each training run as this many data-parallel ranks on this host (the
  // sfmlearner executable started beside this process), the batch split
  // between them and the threads too; 1: one process.
  int ranks = 1;
};

struct DemoResult {
  double seconds = 0;
  std::string table;         // printed results
  std::string results_json;  // path
};

DemoResult run_demo(const DemoOptions& options);

}  // namespace sfm
