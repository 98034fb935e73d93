// Data preparation: frames of KITTI raw, KITTI odometry, Cityscapes and
// users' videos (a video file or a folder of images) into training snippets
// in the reference code's format (see dataset.h), with train.txt / val.txt.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace sfm {

enum class StaticDetection { None, Flow, Oxts };

// --dataset video: intrinsics at the video's own resolution, one of
// (fx [, fy, cx, cy]), a cam file, or a horizontal field of view.
struct VideoIntrinsics {
  double fx = 0, fy = 0, cx = -1, cy = -1;  // fy = fx and the image centre by default
  std::string cam_file;                      // "fx,0,cx,0,fy,cy,0,0,1" at the video's resolution
  double hfov_deg = 0;                       // fx = (W / 2) / tan(hfov / 2)
  int64_t every = 1;                         // keep every N-th frame
};

struct PrepareOptions {
  std::string dataset = "kitti_raw_eigen";  // kitti_raw_eigen | kitti_odom | cityscapes | video
  std::string input_dir;
  std::string output_dir;
  int64_t seq_length = 3;
  // Frames between a snippet's neighbours: a snippet is frames t + k * stride
  // of its sequence (after static frames are dropped; video: of the frames
  // --every keeps), so 2 doubles the motion between target and sources.
  // Cityscapes, whose reference preparation already takes every second
  // frame, steps 2 * stride.
  int64_t stride = 1;
  int64_t height = 128;
  int64_t width = 416;
  std::string test_scenes;    // kitti_raw_eigen: drives to exclude (test_scenes.txt); "" = none
  std::string static_frames;  // "date drive frame" lines to drop; "" = none
  StaticDetection detect_static = StaticDetection::None;
  double static_flow_px = 1.0;     // mean flow below this at height x width: static
  double static_speed_mps = 0.5;   // oxts speed below this: static (10 Hz)
  std::vector<int> cameras{2, 3};  // kitti_raw: image_02 and image_03
  std::vector<std::string> sequences{"00", "01", "02", "03", "04", "05", "06", "07", "08"};  // kitti_odom
  std::vector<std::string> splits{"train"};  // cityscapes
  VideoIntrinsics video;                      // video
  double val_fraction = 0.1;
  uint64_t seed = 0;
  int threads = 2;
  bool progress = true;
  int jpeg_quality = 95;
};

struct PrepareSummary {
  int64_t drives = 0;
  int64_t sequences = 0;        // camera sequences (drive x camera)
  int64_t frames = 0;
  int64_t static_dropped = 0;
  int64_t snippets_written = 0;
  int64_t snippets_existing = 0;  // already there from an earlier run (skipped)
  int64_t train = 0;
  int64_t val = 0;
  std::vector<std::string> warnings;
};

PrepareSummary prepare(const PrepareOptions& options);

// Frames whose mean optical flow (DIS) to the previous frame, at the given
// size, is below threshold_px. The first frame takes its flow to the second.
// frames: image paths in time order.
std::vector<bool> detect_static_by_flow(const std::vector<std::string>& frames, int height, int width,
                                        double threshold_px);

}  // namespace sfm
