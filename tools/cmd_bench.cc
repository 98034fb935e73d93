// sfmlearner bench: training step, inference, loader and memory figures.
#include "sfmlearner/train/bench.h"
#include "tools/commands.h"

namespace sfm::tools {

void add_bench_command(CLI::App& app) {
  auto o = std::make_shared<BenchOptions>();
  auto json = std::make_shared<bool>(false);
  auto* cmd = app.add_subcommand("bench", "Time a training step, depth and pose inference and the data loader "
                                          "(defaults: the paper's setting, batch 4, 3 frames, 128 x 416)");
  auto* config = cmd->add_option("--config", o->config,
                                  "A training config (configs/demo.yaml, say): time its size, networks, loss and "
                                  "batch instead of the paper's setting")
                      ->check(CLI::ExistingFile);
  std::vector<CLI::Option*> setting{
      cmd->add_option("--batch", o->batch, "Batch size")->capture_default_str(),
      cmd->add_option("--height", o->height, "Image height")->capture_default_str(),
      cmd->add_option("--width", o->width, "Image width")->capture_default_str(),
      cmd->add_option("--seq-length", o->seq_length, "Snippet length (3 or 5)")->capture_default_str(),
      cmd->add_option("--width-mult", o->width_mult, "Network width multiplier")->capture_default_str()};
  cmd->add_option("--steps", o->steps, "Timed training steps (median)")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--inference-runs", o->inference_runs, "Timed depth and pose inferences (median)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--data", o->data_root, "Prepared snippets: also measure the loader");
  cmd->add_option("--loader-workers", o->loader_workers, "Loader threads")->capture_default_str();
  setting.push_back(
      cmd->add_flag("--no-explainability", [o](int64_t) { o->explainability = false; }, "Without the mask decoder"));
  for (auto* opt : setting) config->excludes(opt);  // the config says all of these
  cmd->add_flag("--profile", o->profile,
                "Time one more training step and one depth inference by operation (LibTorch's autograd profiler, self time)");
  cmd->add_option("--profile-top", o->profile_top, "Operations listed by --profile")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_flag("--json", *json, "Print JSON instead of a table");
  cmd->callback([o, json] {
    const auto r = run_bench(*o);
    std::printf("%s", *json ? r.json().c_str() : r.table().c_str());
  });
}

}  // namespace sfm::tools
