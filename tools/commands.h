// Each subcommand lives in its own file and registers itself on the app.
#pragma once

#include <CLI/CLI.hpp>

namespace sfm::tools {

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
