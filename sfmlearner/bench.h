// `sfmlearner bench`: where the time goes, measured on this machine.
#pragma once

#include <string>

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
};

struct BenchResult {
  double train_step_s = 0;
  double depth_ms = 0;
  double pose_ms = 0;
  double loader_snippets_per_s = 0;  // 0 when no data
  double peak_rss_mb = 0;
  double dispnet_gflop = 0;          // one forward at height x width
  double dispnet_gflops = 0;         // achieved in the depth forward
  double conv_gflops = 0;            // 3x3 conv microbenchmark (256 -> 256, channels_last)
  int threads = 0;
  std::string json() const;
  std::string table() const;
};

BenchResult run_bench(const BenchOptions& options);

// Multiply-adds x 2 of DispNet's convolutions for one image.
double dispnet_flops(int64_t height, int64_t width, double width_mult);

}  // namespace sfm
