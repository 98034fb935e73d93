// sfmlearner infer depth / infer pose: run a model on images, video or a camera.
#include <cstdio>

#include "sfmlearner/core/error.h"
#include "sfmlearner/deploy/infer.h"
#include "tools/commands.h"

namespace sfm::tools {

void add_infer_command(CLI::App& app) {
  auto* infer = app.add_subcommand("infer", "Run a trained model: depth from images or video, or a trajectory");
  infer->require_subcommand(1);

  struct DepthArgs {
    InferDepthOptions o;
    bool no_npy = false, no_png16 = false, no_video = false, no_progress = false;
  };
  auto d = std::make_shared<DepthArgs>();
  auto* depth = infer->add_subcommand("depth", "Depth of every frame: magma disparity PNG, depth .npy and 16-bit PNG, "
                                               "and for video an MP4 of input and depth side by side");
  add_model_options(depth, d->o.model, "depth.pt");
  depth->add_option("--input", d->o.input, "An image, a folder of images, a glob ('dir/*.png'), a video file or a camera index")
      ->required();
  depth->add_option("--out", d->o.out_dir, "Output folder")->required();
  depth->add_option("--max-frames", d->o.max_frames, "Stop after this many frames (0: all)")->capture_default_str();
  depth->add_flag("--no-npy", d->no_npy, "Do not write <frame>_depth.npy");
  depth->add_flag("--no-png16", d->no_png16, "Do not write <frame>_depth.png (16-bit, depth x 256)");
  depth->add_flag("--no-video", d->no_video, "Do not write depth.mp4 for video input");
  depth->add_flag("--no-progress", d->no_progress, "No progress bar");
  depth->callback([d] {
    d->o.write_npy = !d->no_npy;
    d->o.write_png16 = !d->no_png16;
    d->o.write_video = !d->no_video;
    d->o.progress = !d->no_progress;
    const auto r = run_infer_depth(d->o);
    std::printf("%lld frames at %.1f frames/s -> %s%s%s\n", static_cast<long long>(r.frames), r.frames_per_second,
                d->o.out_dir.c_str(), r.video.empty() ? "" : ", video ", r.video.c_str());
  });

  struct PoseArgs {
    InferPoseOptions o;
    bool no_progress = false;
  };
  auto p = std::make_shared<PoseArgs>();
  auto* pose = infer->add_subcommand("pose", "A trajectory from a frame sequence: snippets along it, motions chained, "
                                             "KITTI and TUM files and a top-view plot");
  add_model_options(pose, p->o.model, "pose.pt");
  pose->add_option("--input", p->o.input, "A folder of frames, a glob or a video file")->required();
  pose->add_option("--out", p->o.out_dir, "Output folder")->required();
  pose->add_option("--gt", p->o.gt,
                   "Ground truth to overlay and score: a KITTI poses file (poses/NN.txt) or a KITTI raw drive folder "
                   "(camera 2 poses from its oxts/ and the date folder's calibration)");
  pose->add_flag("--masks", p->o.masks, "Write each snippet's explainability masks to masks/");
  pose->add_option("--max-frames", p->o.max_frames, "Stop after this many frames (0: all)")->capture_default_str();
  pose->add_flag("--no-progress", p->no_progress, "No progress bar");
  pose->callback([p] {
    p->o.progress = !p->no_progress;
    const auto r = run_infer_pose(p->o);
    std::printf("%lld frames, %lld snippets at %.1f frames/s -> %s\n", static_cast<long long>(r.frames),
                static_cast<long long>(r.snippets), r.frames_per_second, p->o.out_dir.c_str());
    if (r.has_gt) {
      std::printf("against the ground truth: scale x%.4f, ATE %.4f m after 7-DoF alignment", r.scale, r.ate_rmse);
      if (r.segments > 0) {
        std::printf(", t_err %.2f %%, r_err %.2f deg/100 m over %lld segments", r.t_err_percent, r.r_err_deg_per_100m,
                    static_cast<long long>(r.segments));
      }
      std::printf("\n");
    }
  });
}

}  // namespace sfm::tools
