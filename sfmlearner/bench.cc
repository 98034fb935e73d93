#include "sfmlearner/bench.h"

#include <torch/torch.h>

#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdio>

#include "models/blocks.h"
#include "sfmlearner/config.h"
#include "sfmlearner/dataset.h"
#include "sfmlearner/trainer.h"

namespace sfm {

namespace {

double now() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

}  // namespace

double dispnet_flops(int64_t h, int64_t w, double wm) {
  auto ch = [&](int64_t c) { return static_cast<double>(models::scaled_channels(c, wm)); };
  const int64_t enc[7] = {32, 64, 128, 256, 512, 512, 512}, ks[7] = {7, 5, 3, 3, 3, 3, 3};
  const int64_t dec[7] = {512, 512, 256, 128, 64, 32, 16};
  double flops = 0, in = 3;
  std::vector<std::pair<int64_t, int64_t>> sizes{{h, w}};
  int64_t hh = h, ww = w;
  for (int i = 0; i < 7; ++i) {
    hh = (hh + 1) / 2, ww = (ww + 1) / 2;
    sizes.push_back({hh, ww});
    flops += 2.0 * in * ch(enc[i]) * ks[i] * ks[i] * hh * ww;        // stride-2 conv
    flops += 2.0 * ch(enc[i]) * ch(enc[i]) * ks[i] * ks[i] * hh * ww;  // stride-1 conv
    in = ch(enc[i]);
  }
  for (int j = 0; j < 7; ++j) {
    const int level = 7 - j;
    const auto [sh, sw] = sizes[level - 1];
    const double c = ch(dec[j]);
    flops += 2.0 * in * c * 9 * ((sh + 1) / 2) * ((sw + 1) / 2);  // transposed conv: k x k per input pixel
    const double skip = level >= 2 ? ch(enc[level - 2]) : 0, disp = level <= 3 ? 1 : 0;
    flops += 2.0 * (c + skip + disp) * c * 9 * sh * sw;
    if (level <= 4) flops += 2.0 * c * 1 * 9 * sh * sw;
    in = c;
  }
  return flops;
}

BenchResult run_bench(const BenchOptions& o) {
  BenchResult r;
  r.threads = torch::get_num_threads();
  torch::manual_seed(0);
  Config cfg;
  cfg.data.seq_length = o.seq_length;
  cfg.data.height = o.height;
  cfg.data.width = o.width;
  cfg.model.width = o.width_mult;
  cfg.loss.exp_weight = o.explainability ? 0.2 : 0.0;
  cfg.optim.batch_size = o.batch;
  cfg.train.device = "cpu";
  cfg.validate("bench");
  Trainer trainer(cfg, torch::kCPU);
  const int64_t n = o.seq_length - 1;
  Batch batch;
  batch.target = torch::rand({o.batch, 3, o.height, o.width}) * 2 - 1;
  batch.sources = torch::rand({o.batch, n, 3, o.height, o.width}) * 2 - 1;
  batch.K = torch::tensor({{0.58 * o.width, 0.0, 0.5 * o.width}, {0.0, 1.92 * o.height, 0.5 * o.height}, {0.0, 0.0, 1.0}})
                .to(torch::kFloat)
                .expand({o.batch, 3, 3})
                .contiguous();
  trainer.train_step(batch);  // warm-up
  std::vector<double> ts;
  for (int i = 0; i < o.steps; ++i) {
    const double t0 = now();
    trainer.train_step(batch);
    ts.push_back(now() - t0);
  }
  r.train_step_s = median(ts);

  {
    torch::InferenceMode guard;
    auto& disp = trainer.disp_net();
    auto& pose = trainer.pose_net();
    disp->eval();
    pose->eval();
    const auto x = batch.target.narrow(0, 0, 1);
    const auto s = batch.sources.narrow(0, 0, 1).reshape({1, 3 * n, o.height, o.width});
    for (int i = 0; i < 3; ++i) disp->forward(x), pose->forward(x, s);
    std::vector<double> d, p;
    for (int i = 0; i < o.inference_runs; ++i) {
      double t0 = now();
      disp->forward(x);
      d.push_back(now() - t0);
      t0 = now();
      pose->forward(x, s);
      p.push_back(now() - t0);
    }
    r.depth_ms = 1000 * median(d);
    r.pose_ms = 1000 * median(p);
    r.dispnet_gflop = dispnet_flops(o.height, o.width, o.width_mult) / 1e9;
    r.dispnet_gflops = r.dispnet_gflop / (r.depth_ms / 1000);

    // The machine's convolution rate: 3x3, 256 -> 256 channels at 32 x 104, batch 4, channels_last.
    auto conv = torch::nn::Conv2d(torch::nn::Conv2dOptions(256, 256, 3).padding(1));
    auto in = torch::rand({4, 256, 32, 104}).contiguous(torch::MemoryFormat::ChannelsLast);
    conv->weight.set_data(conv->weight.contiguous(torch::MemoryFormat::ChannelsLast));
    for (int i = 0; i < 2; ++i) conv->forward(in);
    std::vector<double> c;
    for (int i = 0; i < 5; ++i) {
      const double t0 = now();
      conv->forward(in);
      c.push_back(now() - t0);
    }
    r.conv_gflops = 2.0 * 256 * 256 * 9 * 32 * 104 * 4 / median(c) / 1e9;
  }

  if (!o.data_root.empty()) {
    SnippetDataset ds(o.data_root, "train", o.seq_length, o.height, o.width, Augmentation{true, false, false});
    LoaderOptions lo;
    lo.batch_size = o.batch;
    lo.num_workers = o.loader_workers;
    lo.prefetch = std::max(2, o.loader_workers * 2);
    Loader loader(ds, lo);
    loader.next();
    const double t0 = now();
    for (int i = 0; i < o.loader_batches; ++i) loader.next();
    r.loader_snippets_per_s = o.loader_batches * o.batch / (now() - t0);
  }
  struct rusage ru;
  getrusage(RUSAGE_SELF, &ru);
  r.peak_rss_mb = ru.ru_maxrss / 1024.0;
  return r;
}

std::string BenchResult::json() const {
  char b[768];
  std::snprintf(b, sizeof(b),
                "{\"train_step_s\": %.4f, \"depth_forward_ms\": %.2f, \"pose_forward_ms\": %.2f, "
                "\"loader_snippets_per_s\": %.1f, \"peak_rss_mb\": %.1f, \"dispnet_gflop\": %.3f, "
                "\"dispnet_gflops_achieved\": %.1f, \"conv3x3_gflops\": %.1f, \"threads\": %d}\n",
                train_step_s, depth_ms, pose_ms, loader_snippets_per_s, peak_rss_mb, dispnet_gflop, dispnet_gflops,
                conv_gflops, threads);
  return b;
}

std::string BenchResult::table() const {
  char b[1024];
  std::snprintf(b, sizeof(b),
                "| measure | value |\n|---|---|\n| training step (median) | %.3f s |\n"
                "| depth inference, batch 1 | %.1f ms |\n| pose inference, one snippet | %.1f ms |\n"
                "| loader | %s |\n| peak resident memory | %.0f MB |\n"
                "| DispNet forward | %.2f GFLOP, %.1f GFLOP/s achieved |\n"
                "| 3x3 conv microbenchmark (256 ch, channels_last) | %.1f GFLOP/s |\n| threads | %d |\n",
                train_step_s, depth_ms, pose_ms,
                loader_snippets_per_s > 0 ? (std::to_string(static_cast<int>(loader_snippets_per_s)) + " snippets/s").c_str()
                                          : "(no --data)",
                peak_rss_mb, dispnet_gflop, dispnet_gflops, conv_gflops, threads);
  return b;
}

}  // namespace sfm
