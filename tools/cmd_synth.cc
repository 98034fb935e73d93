// sfmlearner synth: a synthetic driving world with exact ground truth in KITTI's own layouts.
#include "sfmlearner/synth/synth.h"
#include "tools/commands.h"

namespace sfm::tools {

void add_synth_command(CLI::App& app) {
  auto o = std::make_shared<synth::SynthOptions>();
  auto layout = std::make_shared<std::string>(name_of(o->layout, synth::kLayoutNames));
  auto* cmd = app.add_subcommand("synth", "Generate a synthetic driving sequence with exact depth and poses, "
                                          "in the KITTI raw or KITTI odometry layout");
  cmd->add_option("--out", o->out_dir, "Output root (KITTI raw: date folders; odometry: sequences/ and poses/)")->required();
  std::vector<std::string> layouts;
  for (const auto& n : synth::kLayoutNames) layouts.push_back(n.name);
  cmd->add_option("--layout", *layout, names_listed(synth::kLayoutNames))
      ->capture_default_str()
      ->check(CLI::IsMember(layouts));
  cmd->add_option("--trajectory", o->trajectory,
                  "straight, curved, stop_and_go, drive (seeded: speeds 0 to --speed with stops, "
                  "accelerations, bends and turns), or a KITTI odometry poses file (e.g. poses/09.txt)")
      ->capture_default_str();
  cmd->add_option("--frames", o->frames, "Number of frames")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--first-frame", o->first_frame, "Poses file: first pose used")->capture_default_str();
  cmd->add_option("--subsample", o->subsample, "Poses file: use every N-th pose")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--speed", o->speed, "Built-in trajectories: metres per frame (10 Hz); drive: the top speed")->capture_default_str();
  cmd->add_option("--width", o->width, "Image width (intrinsics scaled from the KITTI rig)")->capture_default_str();
  cmd->add_option("--height", o->height, "Image height")->capture_default_str();
  cmd->add_option("--seed", o->seed, "Scene seed (everything is deterministic in it)")->capture_default_str();
  cmd->add_option("--moving-cars", o->moving_cars, "Independently moving cars")->capture_default_str();
  cmd->add_option("--waiting-cars", o->waiting_cars,
                  "Static cars per 100 m standing in the other lane, in view ahead (queued traffic)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 20.0));
  cmd->add_flag("--lighting-change", o->lighting_change, "Slow global brightness changes");
  cmd->add_option("--cameras", o->cameras, "Colour cameras to render (2, 3)")->delimiter(',')->capture_default_str();
  cmd->add_option("--date", o->date, "kitti_raw: date folder")->capture_default_str();
  cmd->add_option("--drive", o->drive, "kitti_raw: drive number")->capture_default_str();
  cmd->add_option("--sequence", o->sequence, "kitti_odometry: sequence name")->capture_default_str();
  cmd->add_flag("--no-velodyne", [o](int64_t) { o->velodyne = false; }, "kitti_raw: skip the lidar scans");
  cmd->add_option("--supersample", o->supersample, "Rays per side at geometric edges (anti-aliasing)")
      ->capture_default_str()
      ->check(CLI::Range(1, 8));
  cmd->add_option("--threads", o->threads, "Worker threads")->capture_default_str()->check(CLI::Range(1, 256));
  cmd->callback([o, layout] {
    o->layout = *value_of(*layout, synth::kLayoutNames);
    const auto s = synth::generate(*o);
    std::printf("synthesised %lld frames into %s (%.3f s per frame with %d threads)\n",
                static_cast<long long>(s.frames), s.drive_dir.c_str(), s.seconds_per_frame, o->threads);
  });
}

}  // namespace sfm::tools
