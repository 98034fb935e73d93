// sfmlearner: one executable; tools/cmd_<name>.cc holds a subcommand or a family of them (cmd_eval.cc: eval-depth, eval-pose, eval-make3d and report).
#include <spdlog/spdlog.h>
#include <torch/torch.h>

#include <dlfcn.h>
#include <malloc.h>

#include <cstdlib>
#include <thread>

#include <algorithm>
#include <cstdio>
#include <exception>
#include <map>
#include <vector>

#include "sfmlearner/core/error.h"
#include "tools/commands.h"

namespace {

// LibTorch's messages carry a C++ backtrace after the first line; a user
// needs the first line only.
std::string first_line(const std::string& s) { return s.substr(0, s.find('\n')); }

// The library's option errors name its structs' fields; here each becomes
// the flag of the running subcommand that sets it (seq_length: --seq-length,
// out_dir: --out), or stays the field's name where the subcommand has no such
// flag (the demo calling synth, say).
std::string with_flags(const CLI::App& app, const sfm::OptionError& e) {
  std::vector<const CLI::App*> chain{&app};
  while (!chain.back()->get_subcommands().empty()) chain.push_back(chain.back()->get_subcommands().front());
  return e.message([&](const std::string& field) {
    static const std::map<std::string, std::string> kFlagOf = {
        {"out_dir", "--out"}, {"output_dir", "--output"}, {"input_dir", "--input"}, {"hfov_deg", "--hfov"}};
    const auto it = kFlagOf.find(field);
    std::string flag = it != kFlagOf.end() ? it->second : "--" + field;
    if (it == kFlagOf.end()) std::replace(flag.begin(), flag.end(), '_', '-');
    for (auto a = chain.rbegin(); a != chain.rend(); ++a) {
      if ((*a)->get_option_no_throw(flag) == nullptr) continue;
      // --model and --checkpoint both set the one field `model`.
      if (flag == "--model" && (*a)->get_option_no_throw("--checkpoint")) return std::string("--model or --checkpoint");
      return flag;
    }
    return field;
  });
}

}  // namespace

int main(int argc, char** argv) {
  // LibTorch allocates and frees large activation buffers every step. glibc
  // serves those with mmap/munmap, so each step paid for fresh zeroed pages
  // (two thirds of the CPU time went to the kernel). Keep freed memory in
  // the heap instead.
  mallopt(M_MMAP_THRESHOLD, 1 << 30);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  mallopt(M_ARENA_MAX, 4);
  // Threads: LibTorch parallelises each op itself, so OpenBLAS's own pool
  // only oversubscribes the cores (measured: a third of the CPU spent
  // spinning). And OpenMP here starts with one thread, whatever the core
  // count, so LibTorch is given every core unless --threads says otherwise.
  if (!std::getenv("OPENBLAS_NUM_THREADS")) {
    using SetThreads = void (*)(int);
    if (auto set = reinterpret_cast<SetThreads>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads"))) set(1);
  }
  if (!std::getenv("OMP_NUM_THREADS")) torch::set_num_threads(std::max(1u, std::thread::hardware_concurrency()));
  CLI::App app{
      "sfmlearner: unsupervised learning of depth and ego-motion from video (Zhou et al., CVPR 2017)"};
  app.require_subcommand(1);
  app.set_help_all_flag("--help-all", "Print help for every subcommand");
  int threads = 0;
  app.add_option("--threads", threads, "Intra-op CPU threads (0: all cores, or OMP_NUM_THREADS when set)")
      ->check(CLI::NonNegativeNumber);
  app.parse_complete_callback([&] {
    if (threads > 0) torch::set_num_threads(threads);
  });

  sfm::tools::add_demo_command(app);
  sfm::tools::add_bench_command(app);
  sfm::tools::add_prepare_command(app);
  sfm::tools::add_train_command(app);
  sfm::tools::add_synth_command(app);
  sfm::tools::add_eval_depth_command(app);
  sfm::tools::add_eval_pose_command(app);
  sfm::tools::add_eval_make3d_command(app);
  sfm::tools::add_report_command(app);
  sfm::tools::add_export_command(app);
  sfm::tools::add_infer_command(app);
  sfm::tools::add_launch_command(app);
  sfm::tools::add_smoke_command(app);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const sfm::OptionError& e) {
    std::fprintf(stderr, "error: %s\n", with_flags(app, e).c_str());
    return 1;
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
