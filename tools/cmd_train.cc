// sfmlearner train: trains DispNet and PoseExpNet from a YAML config.
#include <spdlog/spdlog.h>

#include "sfmlearner/core/config.h"
#include "sfmlearner/core/error.h"
#include "sfmlearner/train/local_ranks.h"
#include "sfmlearner/train/trainer.h"
#include "tools/commands.h"

namespace sfm::tools {

namespace {
struct TrainArgs {
  std::string config;
  std::vector<std::string> overrides;
  bool resume = false;
  std::string resume_from;
  std::string out;
  bool no_progress = false;
};
}  // namespace

void add_train_command(CLI::App& app) {
  auto a = std::make_shared<TrainArgs>();
  auto* cmd = app.add_subcommand("train", "Train the depth and pose/explainability networks from a YAML config");
  cmd->add_option("--config", a->config, "YAML config (see configs/)")->required();
  cmd->add_option("--set", a->overrides, "Override a config key, e.g. --set optim.lr=1e-4 (repeatable)");
  cmd->add_option("--out", a->out, "Output folder (same as --set train.out_dir=DIR)");
  cmd->add_flag("--resume", a->resume, "Continue from the newest checkpoint in the output folder");
  cmd->add_option("--resume-from", a->resume_from, "Continue from this checkpoint file");
  cmd->add_flag("--no-progress", a->no_progress, "No progress bar or progress lines");
  cmd->callback([a] {
    die_with_this_parent();  // a rank the demo started ends with the demo
    auto overrides = a->overrides;
    if (!a->out.empty()) overrides.push_back("train.out_dir=" + a->out);
    const Config config = load_config(a->config, overrides);
    if (config.data.root.empty()) {
      fail(a->config, "key 'data.root' is not set: the prepared data folder (or --set data.root=DIR)");
    }
    TrainRunOptions opts;
    opts.resume = a->resume;
    opts.resume_from = a->resume_from;
    opts.progress = !a->no_progress;
    // One rank of a data-parallel job when RANK / WORLD_SIZE are set (torchrun, `sfmlearner launch`).
    opts.dist = dist_env_from_environment();
    const auto s = run_training(config, opts);
    if (!opts.is_main_rank()) return;
    std::printf("trained steps %lld..%lld in %.1f s; photometric loss %.5f -> %.5f; outputs in %s\n",
                static_cast<long long>(s.start_step), static_cast<long long>(s.end_step), s.seconds,
                s.first_photometric, s.last_photometric, config.train.out_dir.c_str());
  });
}

}  // namespace sfm::tools
