#include "sfmlearner/train/bench.h"

#include <torch/csrc/autograd/profiler_legacy.h>
#include <torch/torch.h>

#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <map>

#include <nlohmann/json.hpp>

#include "models/blocks.h"
#include "models/script.h"
#include "sfmlearner/core/config.h"
#include "sfmlearner/data/dataset.h"
#include "sfmlearner/train/trainer.h"

namespace sfm {

namespace {

double now() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

std::string num(double v) {
  char b[32];
  std::snprintf(b, sizeof(b), "%g", v);
  return b;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

// One call of fn under LibTorch's autograd profiler: self time (callees
// excluded) and calls per operation, summed over threads, largest first.
std::vector<ProfiledOp> profile_ops(const std::function<void()>& fn, double& total_ms) {
  namespace prof = torch::autograd::profiler;
  prof::thread_event_lists lists;
  {
    prof::TLSLegacyProfilerGuard guard(
        torch::profiler::impl::ProfilerConfig(torch::profiler::impl::ProfilerState::CPU),
        [&](const prof::thread_event_lists& l) { lists = l; });
    fn();
  }
  std::map<std::string, ProfiledOp> ops;
  total_ms = 0;
  for (const auto& events : lists) {
    struct Open {
      const prof::LegacyEvent* push;
      double children_us = 0;
    };
    std::vector<Open> stack;
    for (const auto& e : events) {
      if (e.kind() == prof::EventKind::PushRange) {
        stack.push_back({&e});
      } else if (e.kind() == prof::EventKind::PopRange && !stack.empty()) {
        const Open open = stack.back();
        stack.pop_back();
        const double inclusive = open.push->cpuElapsedUs(e);
        if (!stack.empty()) stack.back().children_us += inclusive;
        auto& op = ops[open.push->name()];
        op.name = open.push->name();
        op.self_ms += (inclusive - open.children_us) / 1000.0;
        ++op.calls;
        total_ms += (inclusive - open.children_us) / 1000.0;
      }
    }
  }
  std::vector<ProfiledOp> out;
  for (auto& kv : ops) out.push_back(kv.second);
  std::sort(out.begin(), out.end(), [](const ProfiledOp& a, const ProfiledOp& b) { return a.self_ms > b.self_ms; });
  return out;
}

}  // namespace

double posexpnet_flops(int64_t h, int64_t w, double wm, int64_t num_sources, bool explainability) {
  auto ch = [&](int64_t c) { return static_cast<double>(models::scaled_channels(c, wm)); };
  const int64_t enc[7] = {16, 32, 64, 128, 256, 256, 256}, ks[7] = {7, 5, 3, 3, 3, 3, 3};
  const int64_t up[5] = {256, 128, 64, 32, 16}, uks[5] = {3, 3, 3, 5, 7};
  double flops = 0, in = 3.0 * (num_sources + 1);
  std::vector<std::pair<int64_t, int64_t>> sizes;
  int64_t hh = h, ww = w;
  for (int i = 0; i < 7; ++i) {
    hh = (hh + 1) / 2, ww = (ww + 1) / 2;
    sizes.push_back({hh, ww});
    flops += 2.0 * in * ch(enc[i]) * ks[i] * ks[i] * hh * ww;  // stride-2 conv
    in = ch(enc[i]);
  }
  flops += 2.0 * in * 6 * num_sources * hh * ww;  // 1 x 1 pose prediction
  if (explainability) {
    in = ch(enc[4]);
    for (int j = 0; j < 5; ++j) {
      const auto [ih, iw] = sizes[4 - j];
      const double c = ch(up[j]);
      flops += 2.0 * in * c * uks[j] * uks[j] * ih * iw;  // transposed conv: k x k per input pixel
      if (j >= 1) flops += 2.0 * c * 2 * num_sources * 9 * (2 * ih) * (2 * iw);
      in = c;
    }
  }
  return flops;
}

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

BenchResult run_bench(const BenchOptions& given) {
  BenchOptions o = given;
  BenchResult r;
  r.threads = torch::get_num_threads();
  torch::manual_seed(0);
  Config cfg;
  if (!o.config.empty()) {
    cfg = load_config(o.config);
  } else {
    cfg.data.seq_length = o.seq_length;
    cfg.data.height = o.height;
    cfg.data.width = o.width;
    cfg.model.width_mult = o.width_mult;
    cfg.loss.exp_weight = o.explainability ? 0.2 : 0.0;
    cfg.optim.batch_size = o.batch;
  }
  cfg.train.device = "cpu";
  cfg.validate(o.config.empty() ? "bench" : o.config);
  // Everything below reads the setting from the config.
  o.seq_length = cfg.data.seq_length;
  o.height = cfg.data.height;
  o.width = cfg.data.width;
  o.width_mult = cfg.model.width_mult;
  o.batch = cfg.optim.batch_size;
  o.explainability = cfg.uses_explainability();
  r.setting = std::to_string(o.batch) + " x " + std::to_string(o.seq_length) + "-frame at " +
              std::to_string(o.height) + " x " + std::to_string(o.width) + ", width " + num(o.width_mult) +
              (cfg.model.pose_width_mult > 0 ? " (pose " + num(cfg.model.pose_width_mult) + ")" : "") +
              (o.explainability ? ", explainability" : "") + ", loss " +
              (cfg.loss.ssim_weight > 0 ? "SSIM + L1" : "L1") + (cfg.loss.automask ? " automask" : "") +
              (cfg.loss.min_reprojection ? " min-reprojection" : "") + (cfg.loss.full_res_warp ? " full-res" : "") +
              (o.config.empty() ? "" : " (" + o.config + ")");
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
    const double wp = cfg.model.pose_width_mult > 0 ? cfg.model.pose_width_mult : o.width_mult;
    const double forward = o.batch * (dispnet_flops(o.height, o.width, o.width_mult) +
                                      posexpnet_flops(o.height, o.width, wp, o.seq_length - 1, o.explainability));
    r.step_gflop = 3 * forward / 1e9;  // backward: the gradients of inputs and of weights, each about a forward
    r.step_gflops = r.step_gflop / r.train_step_s;
  }
  if (o.profile) {
    r.profile = profile_ops([&] { trainer.train_step(batch); }, r.profile_total_ms);
    if (static_cast<int>(r.profile.size()) > o.profile_top) r.profile.resize(o.profile_top);
  }

  {
    torch::InferenceMode guard;
    auto& disp = trainer.disp_net();
    auto& pose = trainer.pose_net();
    disp->eval();
    pose->eval();
    const auto x = batch.target.narrow(0, 0, 1);
    const auto s = batch.sources.narrow(0, 0, 1).reshape({1, 3 * n, o.height, o.width});
    auto fast = models::optimized_dispnet(disp);
    auto fast_forward = [&] { return fast.forward({x}); };
    for (int i = 0; i < 3; ++i) disp->forward(x), pose->forward(x, s), fast_forward();
    std::vector<double> d, p, f;
    for (int i = 0; i < o.inference_runs; ++i) {  // alternated, so that the machine's noise hits all three alike
      double t0 = now();
      disp->forward(x);
      d.push_back(now() - t0);
      t0 = now();
      fast_forward();
      f.push_back(now() - t0);
      t0 = now();
      pose->forward(x, s);
      p.push_back(now() - t0);
    }
    r.depth_optimized_ms = 1000 * median(f);
    if (o.profile) {
      r.depth_profile = profile_ops([&] { disp->forward(x); }, r.depth_profile_total_ms);
      if (static_cast<int>(r.depth_profile.size()) > o.profile_top) r.depth_profile.resize(o.profile_top);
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

namespace {

// One measure: its JSON key and, for the table, its row label and format
// (rows with an empty label are shown with the row above them).
struct Measure {
  const char* key;
  const char* label;
  const char* format;  // printf format of the value in the table
  double value;
};

std::vector<Measure> measures(const BenchResult& r) {
  return {
      {"train_step_s", "training step (median)", "%.3f s", r.train_step_s},
      {"step_gflop", "step's convolutions (both networks, forward + backward)", "%.2f GFLOP", r.step_gflop},
      {"step_gflops_achieved", "", "%.1f GFLOP/s achieved", r.step_gflops},
      {"depth_forward_ms", "depth inference, batch 1", "%.1f ms", r.depth_ms},
      {"depth_forward_optimized_ms", "", "%.1f ms frozen and optimised (as DepthPredictor runs it)", r.depth_optimized_ms},
      {"pose_forward_ms", "pose inference, one snippet", "%.1f ms", r.pose_ms},
      {"loader_snippets_per_s", "loader", "%.0f snippets/s", r.loader_snippets_per_s},
      {"peak_rss_mb", "peak resident memory", "%.0f MB", r.peak_rss_mb},
      {"dispnet_gflop", "DispNet forward", "%.2f GFLOP", r.dispnet_gflop},
      {"dispnet_gflops_achieved", "", "%.1f GFLOP/s achieved", r.dispnet_gflops},
      {"conv3x3_gflops", "3x3 conv microbenchmark (256 ch, channels_last)", "%.1f GFLOP/s", r.conv_gflops},
      {"threads", "threads", "%.0f", static_cast<double>(r.threads)},
  };
}

}  // namespace

std::string BenchResult::json() const {
  nlohmann::ordered_json j;
  j["setting"] = setting;
  for (const auto& m : measures(*this)) {
    if (std::string(m.key) == "threads") j[m.key] = threads;
    else j[m.key] = m.value;
  }
  auto put = [&](const char* key, const std::vector<ProfiledOp>& ops, double total_ms) {
    if (ops.empty()) return;
    j[std::string(key) + "_total_ms"] = total_ms;
    auto& list = j[key] = nlohmann::ordered_json::array();
    for (const auto& op : ops) list.push_back({{"op", op.name}, {"self_ms", op.self_ms}, {"calls", op.calls}});
  };
  put("profile", profile, profile_total_ms);
  put("depth_profile", depth_profile, depth_profile_total_ms);
  return j.dump() + "\n";
}

std::string BenchResult::table() const {
  std::string out = "setting: " + setting + "\n\n| measure | value |\n|---|---|\n";
  char b[1024];
  const auto rows = measures(*this);
  for (size_t i = 0; i < rows.size(); ++i) {
    const auto& m = rows[i];
    std::string value;
    if (std::string(m.key) == "loader_snippets_per_s" && m.value <= 0) {
      value = "(no --data)";
    } else {
      std::snprintf(b, sizeof(b), m.format, m.value);
      value = b;
    }
    if (*m.label == '\0') continue;  // shown with the row above
    if (i + 1 < rows.size() && *rows[i + 1].label == '\0') {
      std::snprintf(b, sizeof(b), rows[i + 1].format, rows[i + 1].value);
      value += std::string(", ") + b;
    }
    out += "| " + std::string(m.label) + " | " + value + " |\n";
  }
  auto put = [&](const char* what, const std::vector<ProfiledOp>& ops, double total_ms) {
    if (ops.empty()) return;
    std::snprintf(b, sizeof(b), "\none profiled %s: %.1f ms of operations (self time, summed over threads)\n\n", what,
                  total_ms);
    out += b;
    out += "| operation | self ms | share | calls |\n|---|---|---|---|\n";
    for (const auto& op : ops) {
      std::snprintf(b, sizeof(b), "| %s | %.2f | %.1f %% | %lld |\n", op.name.c_str(), op.self_ms,
                    100.0 * op.self_ms / std::max(1e-9, total_ms), static_cast<long long>(op.calls));
      out += b;
    }
  };
  put("step", profile, profile_total_ms);
  put("depth inference (batch 1)", depth_profile, depth_profile_total_ms);
  return out;
}

}  // namespace sfm
