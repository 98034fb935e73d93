// `sfmlearner bench`: where the time goes, measured on this machine.
#pragma once

#include <string>
#include <vector>

namespace sfm {

struct BenchOptions {
  int64_t batch = 4;
  int64_t height = 128;
  int64_t width = 416;
  int64_t seq_length = 3;
  double width_mult = 1.0;
  bool explainability = true;
  int steps = 5;           // timed training steps (median), after one warm-up
  int inference_runs = 10;
  std::string data_root;   // prepared snippets: measure the loader too
  int loader_workers = 2;
  int loader_batches = 20;
  std::string config;      // a training config: its size, networks, loss and batch replace the fields above
  bool profile = false;    // one more step and one depth inference under the autograd profiler: time by operation
  int profile_top = 20;    // operations listed
};

struct ProfiledOp {
  std::string name;        // aten operation (forward or backward)
  double self_ms = 0;      // time inside it, its callees excluded
  int64_t calls = 0;
};

struct BenchResult {
  double train_step_s = 0;
  double depth_ms = 0;
  double depth_optimized_ms = 0;     // the same through models::optimized_dispnet (what DepthPredictor runs on the CPU)
  double pose_ms = 0;
  double loader_snippets_per_s = 0;  // 0 when no data
  double peak_rss_mb = 0;
  double dispnet_gflop = 0;          // one forward at height x width
  double dispnet_gflops = 0;         // achieved in the depth forward
  double conv_gflops = 0;            // 3x3 conv microbenchmark (256 -> 256, channels_last)
  int threads = 0;
  std::string setting;               // what was timed: size, width, loss
  double step_gflop = 0;             // convolutions of both networks in one step, forward and backward
  double step_gflops = 0;            // step_gflop / train_step_s
  std::vector<ProfiledOp> profile;   // by self time, largest first (with BenchOptions::profile)
  double profile_total_ms = 0;       // the profiled step's self times summed
  std::vector<ProfiledOp> depth_profile;  // one depth inference (batch 1) by operation, the same way
  double depth_profile_total_ms = 0;
  std::string json() const;
  std::string table() const;
};

BenchResult run_bench(const BenchOptions& options);

// Multiply-adds x 2 of DispNet's convolutions for one image.
double dispnet_flops(int64_t height, int64_t width, double width_mult);
// The same for PoseExpNet on one snippet (the mask decoder where explainability is on).
double posexpnet_flops(int64_t height, int64_t width, double width_mult, int64_t num_sources, bool explainability);

}  // namespace sfm
