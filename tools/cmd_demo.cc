// sfmlearner demo: the main job on built-in (synthetic) data.
#include "sfmlearner/demo/demo.h"
#include "tools/commands.h"

namespace sfm::tools {

void add_demo_command(CLI::App& app) {
  auto o = std::make_shared<DemoOptions>();
  o->ranks = 2;  // two one-thread ranks train the demo's narrow networks faster than one two-thread process
  auto* cmd = app.add_subcommand(
      "demo", "Synthesise a KITTI-format world, train on it, evaluate depth and pose against their baselines, "
              "and draw the results (the README's first command)");
  cmd->add_option("--out", o->out_dir, "Output folder (re-runs reuse its data and checkpoints)")->capture_default_str();
  cmd->add_option("--config", o->config, "Training config")->capture_default_str();
  cmd->add_option("--set", o->overrides, "Override a training config key of both runs, e.g. --set train.steps=300");
  cmd->add_option("--pose-config", o->pose_config,
                  "The pose model's training config: a second run on 5-frame snippets (its own where the depth "
                  "model's are of another length), whose PoseExpNet is the demo's pose model; with "
                  "train.init_networks: depth its DispNet starts from the depth run's (default: demo_pose.yaml "
                  "beside --config; 'none': the depth run's own)");
  cmd->add_option("--pose-set", o->pose_overrides, "Override a key of the pose run alone (after --set)");
  cmd->add_option("--train-drives", o->train_drives, "Synthetic training drives")->capture_default_str()->check(CLI::Range(1, 50));
  cmd->add_option("--frames", o->frames_per_drive, "Frames per training drive")->capture_default_str()->check(CLI::Range(10, 100000));
  cmd->add_option("--test-frames", o->test_frames, "Frames of the held-out test drive")->capture_default_str()->check(CLI::Range(12, 100000));
  cmd->add_option("--odometry-frames", o->odometry_frames, "Frames of the odometry sequence")->capture_default_str()->check(CLI::Range(10, 100000));
  cmd->add_option("--image-width", o->image_width, "Synthetic image width")->capture_default_str();
  cmd->add_option("--image-height", o->image_height, "Synthetic image height")->capture_default_str();
  cmd->add_option("--speed", o->speed, "Top speed of every synthetic drive (speeds vary from 0 to it, as KITTI's do), metres per frame (10 Hz)")
      ->capture_default_str()
      ->check(CLI::Range(0.05, 3.0));
  cmd->add_option("--waiting-cars", o->waiting_cars,
                  "Static cars per 100 m standing in the other lane of the training drives (the held-out drive "
                  "and the odometry sequence have none)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 20.0));
  cmd->add_option("--ranks", o->ranks,
                  "Train each model as this many data-parallel ranks on this machine, the batch and the threads "
                  "split between them (two ranks of one thread: the loop 1.22 x faster than one process of two, "
                  "BENCHMARKS.md; 1: one process; a GPU run or one under train.max_seconds trains in one process)")
      ->capture_default_str()
      ->check(CLI::Range(1, 16));
  cmd->callback([o] {
    const auto r = run_demo(*o);
    std::printf("%s", r.table.c_str());
    std::printf("results: %s\n", r.results_json.c_str());
  });
}

}  // namespace sfm::tools
