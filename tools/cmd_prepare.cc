// sfmlearner prepare: raw frames -> training snippets (wide JPEG + _cam.txt) and train/val lists.
#include <spdlog/spdlog.h>

#include "sfmlearner/data/prepare.h"
#include "tools/commands.h"

namespace sfm::tools {

void add_prepare_command(CLI::App& app) {
  auto o = std::make_shared<PrepareOptions>();
  auto detect = std::make_shared<std::string>("none");
  auto* cmd = app.add_subcommand(
      "prepare", "Prepare training snippets from KITTI raw, KITTI odometry, Cityscapes or your own video");
  cmd->add_option("--dataset", o->dataset,
                  "kitti_raw_eigen (KITTI raw, Eigen split), kitti_odom, cityscapes, or video (a video file or image folder)")
      ->capture_default_str()
      ->check(CLI::IsMember({"kitti_raw_eigen", "kitti_odom", "cityscapes", "video"}));
  cmd->add_option("--input", o->input_dir,
                  "KITTI raw: the folder of date folders; odometry: the folder holding sequences/; Cityscapes: the "
                  "folder holding leftImg8bit_sequence/ and camera/; video: a video file or a folder of images")
      ->required();
  cmd->add_option("--output", o->output_dir, "Output folder for snippets, train.txt and val.txt")->required();
  cmd->add_option("--seq-length", o->seq_length, "Frames per snippet (3, 5 or 7), target in the middle")
      ->capture_default_str()
      ->check(CLI::IsMember({3, 5, 7}));
  cmd->add_option("--stride", o->stride, "Frames between a snippet's neighbours: t + k * stride (2 doubles the motion; Cityscapes steps twice this)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--height", o->height, "Frame height after resizing")->capture_default_str();
  cmd->add_option("--width", o->width, "Frame width after resizing")->capture_default_str();
  cmd->add_option("--test-scenes", o->test_scenes, "kitti_raw_eigen: drives to exclude (splits/eigen/test_scenes.txt)");
  cmd->add_option("--static-frames", o->static_frames, "Frames to drop, 'date drive frame' per line (splits/static_frames.txt)");
  cmd->add_option("--detect-static", *detect, "Detect static frames: none, flow (mean DIS optical flow) or oxts (speed)")
      ->capture_default_str()
      ->check(CLI::IsMember({"none", "flow", "oxts"}));
  cmd->add_option("--static-threshold", o->static_flow_px, "flow: mean flow in pixels at --height x --width below which a frame is static")
      ->capture_default_str();
  cmd->add_option("--static-speed", o->static_speed_mps, "oxts: speed in m/s below which a frame is static")->capture_default_str();
  cmd->add_option("--cameras", o->cameras, "kitti_raw_eigen: cameras to use (2 and 3 are the colour pair)")
      ->delimiter(',')
      ->capture_default_str();
  cmd->add_option("--sequences", o->sequences, "kitti_odom: sequences to use")->delimiter(',')->capture_default_str();
  cmd->add_option("--splits", o->splits, "cityscapes: splits to use")->delimiter(',')->capture_default_str();
  cmd->add_option("--fx", o->video.fx, "video: focal length in pixels at the video's resolution");
  cmd->add_option("--fy", o->video.fy, "video: vertical focal length (default: --fx)");
  cmd->add_option("--cx", o->video.cx, "video: principal point x (default: image centre)");
  cmd->add_option("--cy", o->video.cy, "video: principal point y (default: image centre)");
  cmd->add_option("--cam-file", o->video.cam_file, "video: intrinsics 'fx,0,cx,0,fy,cy,0,0,1' at the video's resolution");
  cmd->add_option("--hfov", o->video.hfov_deg, "video: horizontal field of view in degrees (when the focal length is unknown)");
  cmd->add_option("--every", o->video.every, "video: keep every N-th frame (frame-rate subsampling)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--val-fraction", o->val_fraction, "Fraction of snippets for validation")->capture_default_str()->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--seed", o->seed, "Seed of the train/val split")->capture_default_str();
  cmd->add_option("--threads", o->threads, "Worker threads")->capture_default_str()->check(CLI::Range(1, 256));
  cmd->callback([o, detect] {
    o->detect_static = *detect == "flow" ? StaticDetection::Flow
                       : *detect == "oxts" ? StaticDetection::Oxts
                                           : StaticDetection::None;
    const auto s = prepare(*o);
    std::printf("prepared %s -> %s\n", o->input_dir.c_str(), o->output_dir.c_str());
    std::printf("  drives %lld, camera sequences %lld, frames %lld, static frames dropped %lld\n",
                static_cast<long long>(s.drives), static_cast<long long>(s.sequences),
                static_cast<long long>(s.frames), static_cast<long long>(s.static_dropped));
    std::printf("  snippets: %lld written, %lld already present; train %lld, val %lld\n",
                static_cast<long long>(s.snippets_written), static_cast<long long>(s.snippets_existing),
                static_cast<long long>(s.train), static_cast<long long>(s.val));
    for (const auto& w : s.warnings) std::printf("  warning: %s\n", w.c_str());
  });
}

}  // namespace sfm::tools
