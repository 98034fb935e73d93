// sfmlearner infer depth / infer pose: run a model over images or video.
#pragma once

#include <opencv2/core.hpp>
#include <opencv2/videoio.hpp>

#include <memory>
#include <string>
#include <vector>

namespace sfm {

// Frames from an image file, a folder of images (sorted by name), a glob
// pattern ("dir/*.png"), a video file, or a camera index ("0"). Errors name
// the path and what was expected.
class FrameSource {
 public:
  explicit FrameSource(const std::string& input);
  // The next frame (8-bit BGR) and its name (the file stem, or a 6-digit
  // frame index for video); false at the end.
  bool next(cv::Mat& frame, std::string& name);
  bool is_video() const { return video_; }
  double fps() const { return fps_; }
  // Frames still to come when known (-1 for cameras and unknown video length).
  int64_t size_hint() const { return size_hint_; }

 private:
  std::string input_;
  std::vector<std::string> files_;
  size_t next_file_ = 0;
  std::unique_ptr<cv::VideoCapture> capture_;
  bool video_ = false;
  double fps_ = 10;
  int64_t index_ = 0, size_hint_ = -1;
};

struct InferDepthOptions {
  std::string model;   // an exported depth.pt or a training checkpoint (the file tells which)
  std::string input;   // image, folder, glob, video file or camera index
  std::string out_dir;
  int64_t max_frames = 0;  // 0: all (a camera runs until max_frames or forever)
  bool write_npy = true, write_png16 = true, write_video = true;
  bool progress = true;
};

struct InferDepthResult {
  int64_t frames = 0;
  double frames_per_second = 0;
  std::string video;  // the side-by-side MP4 (video input only)
};

// Per frame: <name>_disp.png (magma, normalised by the 95th percentile),
// <name>_depth.npy ([H,W] float32 at the input's size, up to scale) and
// <name>_depth.png (16-bit, depth x 256 as KITTI stores depth); for video
// input also depth.mp4 (input and disparity side by side).
InferDepthResult run_infer_depth(const InferDepthOptions& options);

struct InferPoseOptions {
  std::string model;   // an exported pose.pt or a training checkpoint (the file tells which)
  std::string input;   // folder, glob or video
  std::string out_dir;
  std::string gt;      // optional: a KITTI poses file, or a KITTI raw drive folder (its oxts/)
  bool masks = false;  // write the explainability masks of each snippet
  int64_t max_frames = 0;
  bool progress = true;
};

struct InferPoseResult {
  int64_t frames = 0, snippets = 0;
  double frames_per_second = 0;
  bool has_gt = false;
  double scale = 1;        // least-squares scale of the prediction to the ground truth
  double ate_rmse = 0;     // after 7-DoF alignment
  double t_err_percent = 0, r_err_deg_per_100m = 0;
  int64_t segments = 0;    // KITTI 100..800 m segments (0 on short sequences)
};

// Runs snippets (the model's length, stride 1) along the sequence, chains the
// motions into a trajectory and writes trajectory_kitti.txt (3x4 per line),
// trajectory_tum.txt and trajectory.png (top view, ground truth overlaid and
// scale-aligned when given); with masks, masks/<target>_<source>.png.
InferPoseResult run_infer_pose(const InferPoseOptions& options);

}  // namespace sfm
