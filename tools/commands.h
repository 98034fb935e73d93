// Each subcommand lives in its own file and registers itself on the app.
#pragma once

#include <CLI/CLI.hpp>

#include <string>

namespace sfm::tools {

// A model to run, in every subcommand that runs one (eval-depth, eval-pose,
// eval-make3d, infer depth, infer pose): --model for a file of `sfmlearner
// export`, --checkpoint for a training checkpoint. Both set the options'
// one field `model` (the loader tells the two apart from the file) and
// exclude each other and whatever `alternative` names (--predictions).
inline void add_model_options(CLI::App* cmd, std::string& model, const std::string& exported,
                              CLI::Option* alternative = nullptr) {
  auto* m = cmd->add_option("--model", model, exported + " exported by `sfmlearner export`");
  auto* c = cmd->add_option("--checkpoint", model, "Or a training checkpoint (ckpt_<step>.pt or best.pt)");
  c->excludes(m);
  if (alternative) alternative->excludes(m)->excludes(c);
}

void add_smoke_command(CLI::App& app);
void add_demo_command(CLI::App& app);
void add_bench_command(CLI::App& app);
void add_prepare_command(CLI::App& app);
void add_train_command(CLI::App& app);
void add_synth_command(CLI::App& app);
void add_eval_depth_command(CLI::App& app);
void add_eval_pose_command(CLI::App& app);
void add_eval_make3d_command(CLI::App& app);
void add_report_command(CLI::App& app);
void add_export_command(CLI::App& app);
void add_infer_command(CLI::App& app);
void add_launch_command(CLI::App& app);

}  // namespace sfm::tools
