#include "sfmlearner/deploy/infer.h"

#include <glob.h>
#include <unistd.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <deque>
#include <filesystem>

#include "sfmlearner/core/error.h"
#include "sfmlearner/core/text_io.h"
#include "sfmlearner/deploy/predictor.h"
#include "sfmlearner/io/image_io.h"
#include "sfmlearner/io/kitti.h"
#include "sfmlearner/io/npy.h"
#include "sfmlearner/io/visualize.h"
#include "sfmlearner/metrics/metrics.h"

namespace sfm {

namespace fs = std::filesystem;

namespace {

bool is_camera_index(const std::string& s) {
  return !s.empty() && s.size() <= 3 && std::all_of(s.begin(), s.end(), [](unsigned char c) { return std::isdigit(c); });
}

// Progress on a terminal: count, frames/s; nothing otherwise.
class Progress {
 public:
  Progress(const char* what, bool on) : what_(what), on_(on && ::isatty(2)), t0_(std::chrono::steady_clock::now()) {}
  void update(int64_t done, int64_t total) {
    if (!on_) return;
    const double fps = done / std::max(1e-9, seconds());
    if (total > 0) {
      const int width = 30, filled = static_cast<int>(width * done / std::max<int64_t>(total, 1));
      std::fprintf(stderr, "\r%s [%s%s] %lld/%lld  %.1f frames/s", what_, std::string(filled, '#').c_str(),
                   std::string(width - filled, '.').c_str(), static_cast<long long>(done),
                   static_cast<long long>(total), fps);
    } else {
      std::fprintf(stderr, "\r%s %lld frames  %.1f frames/s", what_, static_cast<long long>(done), fps);
    }
  }
  void finish() {
    if (on_) std::fprintf(stderr, "\n");
  }
  double seconds() const { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0_).count(); }

 private:
  const char* what_;
  bool on_;
  std::chrono::steady_clock::time_point t0_;
};

// What the progress bar counts to: the source's length, capped by --max-frames (-1: unknown).
int64_t frames_to_expect(const FrameSource& source, int64_t max_frames) {
  const int64_t n = source.size_hint();
  if (max_frames <= 0) return n;
  return n < 0 ? max_frames : std::min(n, max_frames);
}

std::string frame_name(int64_t i) {
  char b[32];
  std::snprintf(b, sizeof(b), "%06lld", static_cast<long long>(i));
  return b;
}

std::vector<Eigen::Matrix4d> ground_truth_poses(const std::string& gt) {
  if (fs::is_directory(gt)) {
    // A KITTI raw drive folder: camera 2 poses from its oxts and the date folder's calibration.
    const fs::path drive(gt);
    const auto calib = kitti::read_drive_calib(drive.parent_path().string());
    return kitti::imu_to_camera_poses(kitti::oxts_to_poses(kitti::read_oxts_folder((drive / "oxts").string())), calib, 2);
  }
  return kitti::read_poses(gt);
}

}  // namespace

FrameSource::FrameSource(const std::string& input) : input_(input) {
  if (input.empty()) throw OptionError("{input}: give an image, a folder, a glob, a video file or a camera index");
  if (input.find_first_of("*?[") != std::string::npos && !fs::exists(input)) {
    glob_t g{};
    const int rc = ::glob(input.c_str(), 0, nullptr, &g);
    if (rc == 0) {
      for (size_t i = 0; i < g.gl_pathc; ++i)
        if (is_image_file(g.gl_pathv[i])) files_.emplace_back(g.gl_pathv[i]);
    }
    ::globfree(&g);
    if (files_.empty()) fail(input, "the pattern matches no image files");
    std::sort(files_.begin(), files_.end());
  } else if (fs::is_directory(input)) {
    files_ = list_images(input);
    if (files_.empty()) fail(input, "the folder holds no image files (.png, .jpg, ...)");
  } else if (fs::is_regular_file(input) && is_image_file(input)) {
    files_.push_back(input);
  } else if (fs::is_regular_file(input)) {
    capture_ = std::make_unique<cv::VideoCapture>();
    if (!open_video_file(*capture_, input)) fail(input, "cannot open as an image or a video file");
    video_ = true;
    const double fps = capture_->get(cv::CAP_PROP_FPS);
    if (fps > 0 && fps < 1000) fps_ = fps;
    const double n = capture_->get(cv::CAP_PROP_FRAME_COUNT);
    if (n > 0) size_hint_ = static_cast<int64_t>(n);
  } else if (is_camera_index(input)) {
    capture_ = std::make_unique<cv::VideoCapture>(std::stoi(input));
    if (!capture_->isOpened()) fail(input, "cannot open camera " + input);
    video_ = true;
  } else {
    fail(input, "no such file, folder or camera");
  }
  if (!video_) size_hint_ = static_cast<int64_t>(files_.size());
}

bool FrameSource::next(cv::Mat& frame, std::string& name) {
  if (video_) {
    if (!capture_->read(frame) || frame.empty()) return false;
    if (frame.channels() == 1) cv::cvtColor(frame, frame, cv::COLOR_GRAY2BGR);
    if (frame.depth() != CV_8U) fail(input_, "expected 8-bit video frames");
    name = frame_name(index_++);
    return true;
  }
  if (next_file_ >= files_.size()) return false;
  const std::string& f = files_[next_file_++];
  frame = read_color_image(f);
  name = fs::path(f).stem().string();
  ++index_;
  return true;
}

InferDepthResult run_infer_depth(const InferDepthOptions& o) {
  if (o.model.empty()) throw OptionError("infer depth: give {model} (an exported depth.pt or a training checkpoint)");
  if (o.out_dir.empty()) throw OptionError("infer depth: give {out_dir}");
  ensure_writable_folder(o.out_dir);
  DepthPredictor predictor(o.model);
  FrameSource source(o.input);
  fs::create_directories(o.out_dir);
  const fs::path out(o.out_dir);
  InferDepthResult r;
  cv::VideoWriter video;
  const fs::path video_path = out / "depth.mp4", video_tmp = out / ("depth.tmp." + std::to_string(::getpid()) + ".mp4");
  Progress bar("infer depth", o.progress);
  const int64_t total = frames_to_expect(source, o.max_frames);
  cv::Mat frame;
  std::string name;
  while ((o.max_frames <= 0 || r.frames < o.max_frames) && source.next(frame, name)) {
    const auto disp = predictor.disparity(frame);  // [1,1,h,w] at the model's size
    cv::Mat small(static_cast<int>(predictor.height()), static_cast<int>(predictor.width()), CV_32F);
    std::memcpy(small.data, disp.contiguous().data_ptr<float>(), small.total() * sizeof(float));
    cv::Mat disp_full;
    cv::resize(small, disp_full, frame.size(), 0, 0, cv::INTER_LINEAR);
    cv::Mat depth = 1.0 / disp_full;
    const cv::Mat colour =
        colorize_disparity(torch::from_blob(disp_full.data, {disp_full.rows, disp_full.cols}, torch::kFloat));
    write_image(out / (name + "_disp.png"), colour);
    if (o.write_npy) {
      write_npy((out / (name + "_depth.npy")).string(), {depth.rows, depth.cols}, depth.ptr<float>());
    }
    if (o.write_png16) {
      cv::Mat d16;
      depth.convertTo(d16, CV_16U, 256.0);  // saturates at 65535 (256 m of relative depth)
      write_image(out / (name + "_depth.png"), d16);
    }
    if (source.is_video() && o.write_video) {
      cv::Mat panel;
      cv::hconcat(frame, colour, panel);
      if (!video.isOpened()) {
        video.open(video_tmp.string(), cv::VideoWriter::fourcc('m', 'p', '4', 'v'), source.fps(), panel.size());
        if (!video.isOpened()) fail(video_path.string(), "cannot open an MP4 writer (OpenCV built without a codec?)");
      }
      video.write(panel);
    }
    ++r.frames;
    bar.update(r.frames, total);
  }
  bar.finish();
  if (r.frames == 0) fail(o.input, "no frames read");
  if (video.isOpened()) {
    video.release();
    fs::rename(video_tmp, video_path);
    r.video = video_path.string();
  }
  r.frames_per_second = r.frames / std::max(1e-9, bar.seconds());
  return r;
}

InferPoseResult run_infer_pose(const InferPoseOptions& o) {
  if (o.model.empty()) throw OptionError("infer pose: give {model} (an exported pose.pt or a training checkpoint)");
  if (o.out_dir.empty()) throw OptionError("infer pose: give {out_dir}");
  ensure_writable_folder(o.out_dir);
  PoseEstimator net(o.model);
  net.set_compute_masks(o.masks);
  if (o.masks && !net.has_masks()) throw OptionError(o.model + ": {masks}: this model has no explainability masks");
  FrameSource source(o.input);
  const int L = static_cast<int>(net.seq_length());
  fs::create_directories(o.out_dir);
  const fs::path out(o.out_dir);
  if (o.masks) fs::create_directories(out / "masks");

  InferPoseResult r;
  std::vector<std::vector<Eigen::Matrix4d>> snippets;
  std::deque<cv::Mat> window;
  std::deque<std::string> names;
  Progress bar("infer pose", o.progress);
  const int64_t total = frames_to_expect(source, o.max_frames);
  cv::Mat frame;
  std::string name;
  while ((o.max_frames <= 0 || r.frames < o.max_frames) && source.next(frame, name)) {
    window.push_back(frame.clone());
    names.push_back(name);
    ++r.frames;
    bar.update(r.frames, total);
    if (static_cast<int>(window.size()) < L) continue;
    const auto src_from_tgt = net.predict(std::vector<cv::Mat>(window.begin(), window.end()));
    std::vector<Eigen::Matrix4d> s;
    for (const auto& T : src_from_tgt) s.push_back(src_from_tgt[0] * T.inverse());  // first_from_k
    snippets.push_back(s);
    if (o.masks) {
      const auto m = net.last_masks();  // [N,h,w]
      int k = 0;
      for (int i = 0; i < L; ++i) {
        if (i == L / 2) continue;
        write_image(out / "masks" / (names[L / 2] + "_" + names[i] + ".png"), mask_to_mat(m[k++]));
      }
    }
    window.pop_front();
    names.pop_front();
  }
  bar.finish();
  if (r.frames < L) {
    fail(o.input, "the model takes " + std::to_string(L) + "-frame snippets, but the input has " +
                      std::to_string(r.frames) + " frame(s)");
  }
  r.snippets = static_cast<int64_t>(snippets.size());
  r.frames_per_second = r.frames / std::max(1e-9, bar.seconds());
  const auto traj = eval::chain_snippets(snippets, static_cast<size_t>(r.frames), L);

  std::string kitti_lines;
  std::vector<double> times;
  for (size_t i = 0; i < traj.size(); ++i) {
    kitti_lines += kitti::format_pose_line(traj[i]);
    times.push_back(static_cast<double>(i) / (source.is_video() ? source.fps() : 10.0));
  }
  write_file_atomic((out / "trajectory_kitti.txt").string(), kitti_lines);
  write_file_atomic((out / "trajectory_tum.txt").string(), eval::tum_lines(traj, times));

  std::vector<Eigen::Matrix4d> gt;
  std::string title = "top view (x right, z forward), up to scale";
  if (!o.gt.empty()) {
    gt = ground_truth_poses(o.gt);
    if (gt.size() < traj.size()) {
      if (fs::is_directory(o.gt)) {
        fail((fs::path(o.gt) / "oxts" / "data").string(),
             std::to_string(gt.size()) + " oxts records for " + std::to_string(traj.size()) + " frames");
      }
      fail(o.gt, std::to_string(gt.size()) + " poses for " + std::to_string(traj.size()) + " frames");
    }
    gt.resize(traj.size());
    const auto e = eval::odometry_errors(gt, traj);
    r.has_gt = true;
    r.scale = e.scale;
    r.ate_rmse = e.ate_rmse;
    r.t_err_percent = e.t_err_percent;
    r.r_err_deg_per_100m = e.r_err_deg_per_100m;
    r.segments = e.segments;
    char b[160];
    std::snprintf(b, sizeof(b), "top view; prediction scaled x%.3f to the ground truth, ATE %.3f m (7-DoF)", e.scale,
                  e.ate_rmse);
    title = b;
  }
  draw_trajectory(gt, traj, r.scale, (out / "trajectory.png").string(), title);
  return r;
}

}  // namespace sfm
