// sfmlearner smoke: builds both networks, runs one forward/backward pass of
// the full loss on random input and prints the shapes. A quick check that the
// installation works end to end.
#include <spdlog/spdlog.h>
#include <torch/torch.h>

#include "losses/loss.h"
#include "models/dispnet.h"
#include "models/posexpnet.h"
#include "tools/commands.h"

namespace sfm::tools {

namespace {

struct SmokeArgs {
  int64_t batch = 2;
  int64_t height = 128;
  int64_t width = 416;
  int64_t frames = 3;
  double width_mult = 0.25;
};

std::string shape(const torch::Tensor& t) {
  std::string s = "[";
  for (int64_t i = 0; i < t.dim(); ++i) s += (i ? "," : "") + std::to_string(t.size(i));
  return s + "]";
}

void run_smoke(const SmokeArgs& a) {
  torch::manual_seed(0);
  const int64_t n = a.frames - 1;
  models::DispNet disp_net(models::DispNetOptions{a.width_mult});
  models::PoseExpNetOptions pose_opts;
  pose_opts.num_sources = n;
  pose_opts.width = a.width_mult;
  models::PoseExpNet pose_net(pose_opts);
  std::printf("DispNet    width %.2f: %lld parameters\n", a.width_mult,
              static_cast<long long>(models::count_parameters(*disp_net)));
  std::printf("PoseExpNet width %.2f: %lld parameters\n", a.width_mult,
              static_cast<long long>(models::count_parameters(*pose_net)));

  const auto target = torch::rand({a.batch, 3, a.height, a.width}) * 2 - 1;
  const auto sources = torch::rand({a.batch, n, 3, a.height, a.width}) * 2 - 1;
  const auto K = torch::tensor({{0.58 * a.width, 0.0, 0.5 * a.width},
                                {0.0, 1.92 * a.height, 0.5 * a.height},
                                {0.0, 0.0, 1.0}})
                     .expand({a.batch, 3, 3})
                     .contiguous();
  const auto disp = disp_net->forward(target);
  const auto pe = pose_net->forward(target, sources.reshape({a.batch, 3 * n, a.height, a.width}));
  for (size_t s = 0; s < disp.disparities.size(); ++s) {
    std::printf("disparity %zu %s   explainability logits %zu %s\n", s, shape(disp.disparities[s]).c_str(),
                s, shape(pe.exp_logits[s]).c_str());
  }
  std::printf("pose %s\n", shape(pe.pose).c_str());
  const auto terms = losses::sfm_loss(target, sources, K, disp.disparities, pe.pose, pe.exp_logits, {});
  terms.total.backward();
  double grad_norm = 0;
  for (const auto& p : disp_net->parameters()) grad_norm += p.grad().pow(2).sum().item<double>();
  for (const auto& p : pose_net->parameters()) grad_norm += p.grad().pow(2).sum().item<double>();
  std::printf("loss total %.5f = photometric %.5f + explainability %.5f + smoothness %.5f\n",
              terms.total.item<double>(), terms.photometric.item<double>(),
              terms.explainability.item<double>(), terms.smoothness.item<double>());
  std::printf("gradient norm %.5g\n", std::sqrt(grad_norm));
  TORCH_CHECK(std::isfinite(grad_norm) && grad_norm > 0, "smoke: gradient is zero or not finite");
  std::printf("smoke OK\n");
}

}  // namespace

void add_smoke_command(CLI::App& app) {
  auto args = std::make_shared<SmokeArgs>();
  auto* cmd = app.add_subcommand("smoke", "Build both networks and run one forward/backward pass on random input");
  cmd->add_option("--batch", args->batch, "Batch size")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--height", args->height, "Image height")->capture_default_str()->check(CLI::Range(32, 4096));
  cmd->add_option("--width", args->width, "Image width")->capture_default_str()->check(CLI::Range(32, 4096));
  cmd->add_option("--frames", args->frames, "Snippet length (3 or 5)")->capture_default_str()->check(CLI::IsMember({3, 5}));
  cmd->add_option("--width-mult", args->width_mult, "Channel width multiplier (1.0 = the paper)")
      ->capture_default_str()
      ->check(CLI::Range(0.01, 4.0));
  cmd->callback([args] { run_smoke(*args); });
}

}  // namespace sfm::tools
