// sfmlearner: one executable, one subcommand per file in tools/.
#include <spdlog/spdlog.h>
#include <torch/torch.h>

#include <cstdio>
#include <exception>

#include "sfmlearner/error.h"
#include "tools/commands.h"

namespace {

// LibTorch's messages carry a C++ backtrace after the first line; a user
// needs the first line only.
std::string first_line(const std::string& s) { return s.substr(0, s.find('\n')); }

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "sfmlearner: unsupervised learning of depth and ego-motion from video (Zhou et al., CVPR 2017)"};
  app.require_subcommand(1);
  app.set_help_all_flag("--help-all", "Print help for every subcommand");
  int threads = 0;
  app.add_option("--threads", threads, "Intra-op CPU threads (0: LibTorch's default)")
      ->check(CLI::NonNegativeNumber);
  app.parse_complete_callback([&] {
    if (threads > 0) torch::set_num_threads(threads);
  });

  sfm::tools::add_prepare_command(app);
  sfm::tools::add_train_command(app);
  sfm::tools::add_synth_command(app);
  sfm::tools::add_eval_depth_command(app);
  sfm::tools::add_eval_pose_command(app);
  sfm::tools::add_smoke_command(app);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const sfm::Error& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  } catch (const c10::Error& e) {
    std::fprintf(stderr, "error: %s\n", first_line(e.what_without_backtrace()).c_str());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", first_line(e.what()).c_str());
    return 1;
  }
  return 0;
}
