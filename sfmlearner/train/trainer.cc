#include "sfmlearner/train/trainer.h"

#include "sfmlearner/train/distributed.h"

#include "geometry/transforms.h"

#include <ATen/core/Generator.h>
#include <ATen/CPUGeneratorImpl.h>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <regex>
#include <sstream>

#include <unistd.h>

#include "sfmlearner/core/checkpoint.h"
#include "sfmlearner/core/error.h"
#include "sfmlearner/core/fault.h"
#include "sfmlearner/core/text_io.h"
#include "sfmlearner/io/tensorboard.h"
#include "sfmlearner/io/visualize.h"
#include "sfmlearner/train/heldout.h"

namespace sfm {

namespace fs = std::filesystem;

torch::Device resolve_device(const std::string& name) {
  if (name == "auto") return torch::cuda::is_available() ? torch::Device(torch::kCUDA) : torch::Device(torch::kCPU);
  if (name.rfind("cuda", 0) == 0 && !torch::cuda::is_available()) {
    throw Error("train.device: '" + name + "' requested but this LibTorch build has no usable CUDA device");
  }
  return torch::Device(name);
}

Trainer::Trainer(Config config, torch::Device device)
    : config_(std::move(config)), device_(device), loss_options_(config_.loss_options()) {
  torch::manual_seed(config_.train.seed);
  disp_net_ = models::DispNet(config_.dispnet_options());
  pose_net_ = models::PoseExpNet(config_.posexpnet_options());
  disp_net_->to(device_);
  pose_net_->to(device_);
  const auto& o = config_.optim;
  if (o.optimizer == Optimizer::AdamW) {
    optimizer_ = std::make_unique<torch::optim::AdamW>(
        parameters(),
        torch::optim::AdamWOptions(o.lr).betas({o.beta1, o.beta2}).weight_decay(o.weight_decay));
  } else {
    optimizer_ = std::make_unique<torch::optim::Adam>(
        parameters(), torch::optim::AdamOptions(o.lr).betas({o.beta1, o.beta2}).weight_decay(o.weight_decay));
  }
  if (config_.train.init_checkpoint.empty() && config_.train.init_networks == InitNetworks::Depth) {
    spdlog::warn("train.init_networks: depth, but no train.init_checkpoint: DispNet starts untrained");
  }
  if (!config_.train.init_checkpoint.empty()) {
    if (config_.train.init_networks == InitNetworks::Depth) {
      auto root = open_checkpoint(config_.train.init_checkpoint);
      read_depth_weights(root, config_.train.init_checkpoint, disp_net_);
      disp_net_->to(device_);
    } else {
      load_checkpoint(config_.train.init_checkpoint, /*weights_only=*/true);
    }
  }
  if (config_.optim.ema_decay > 0) restart_average();
}

void Trainer::restart_average() {
  torch::NoGradGuard no_grad;
  average_.clear();
  for (const auto& p : parameters()) average_.push_back(p.detach().clone());
}

void Trainer::update_average() {
  double weight;  // of the weights this step leaves, in the average
  if (mean_started(step_ + 1)) {
    // optim.average_from: the step that completes now is the k-th the plain
    // mean holds, and the first starts it. The count follows from the step
    // alone, so a resumed run carries it on exactly.
    const int64_t k = step_ + 2 - config_.optim.average_from;
    if (k == 1) return restart_average();
    weight = 1.0 / static_cast<double>(k);
  } else {
    if (average_.empty()) return;
    // The decay warms up as TensorFlow's ExponentialMovingAverage with
    // num_updates does, min(decay, (1 + n) / (10 + n)), so the early average
    // is not held at the untrained weights.
    ++averaged_steps_;
    const double n = static_cast<double>(averaged_steps_);
    weight = 1 - std::min(config_.optim.ema_decay, (1 + n) / (10 + n));
  }
  torch::NoGradGuard no_grad;
  const auto params = parameters();
  for (size_t i = 0; i < params.size(); ++i) average_[i].lerp_(params[i].detach(), weight);
}

void Trainer::swap_average() {
  torch::NoGradGuard no_grad;
  const auto params = parameters();
  for (size_t i = 0; i < params.size(); ++i) {
    auto held = params[i].detach().clone();
    params[i].detach().copy_(average_[i]);
    average_[i].copy_(held);
  }
  average_in_ = !average_in_;
}

void Trainer::with_averaged_weights(const std::function<void()>& fn) {
  if (average_.empty() || average_in_) return fn();
  swap_average();
  try {
    fn();
  } catch (...) {
    swap_average();
    throw;
  }
  swap_average();
}

std::vector<torch::Tensor> Trainer::parameters() const {
  auto p = disp_net_->parameters();
  auto q = pose_net_->parameters();
  p.insert(p.end(), q.begin(), q.end());
  return p;
}

std::vector<torch::Tensor> Trainer::oracle_disparities(const Batch& batch) const {
  // The ablation "does PoseExpNet learn motion when the depth is right": the
  // true depth stands in for DispNet's, which is not run.
  if (!batch.gt_depth.defined()) {
    throw Error("train.oracle: depth needs the true depth of every snippet's target (<frame>_depth.png, written by "
                "prepare where the data has dense ground-truth depth, as the synthetic world does)");
  }
  // In network units (train.oracle_scale per metre), as the pose oracle's
  // translation; pixels without a depth (the sky) take DispNet's floor, the
  // farthest depth it can give. Coarser scales average the disparity.
  const auto d = batch.gt_depth * config_.train.oracle_scale;
  const auto full = torch::where(batch.gt_depth > 0, 1.0 / d.clamp_min(1e-6),
                                 torch::full_like(d, models::kMinDisp))
                        .clamp(models::kMinDisp, models::kDispScale + models::kMinDisp);
  std::vector<torch::Tensor> out{full};
  const int64_t h = full.size(2), w = full.size(3);
  for (int64_t s = 1; s < 4; ++s) {
    out.push_back(torch::nn::functional::interpolate(
        full, torch::nn::functional::InterpolateFuncOptions()
                  .size(std::vector<int64_t>{h >> s, w >> s})
                  .mode(torch::kArea)));
  }
  return out;
}

StepResult Trainer::compute_losses(const Batch& batch) {
  const int64_t b = batch.target.size(0), n = batch.sources.size(1);
  std::vector<torch::Tensor> disparities;
  const Oracle oracle = config_.train.oracle;
  if (oracle == Oracle::Depth || oracle == Oracle::Both) {
    disparities = oracle_disparities(batch);
  } else {
    // Frozen: DispNet's disparity is a constant of the step (no graph), so only PoseExpNet learns.
    std::optional<torch::NoGradGuard> frozen;
    if (depth_frozen()) frozen.emplace();
    disparities = disp_net_->forward(batch.target).disparities;
  }
  const auto stacked = batch.sources.reshape({b, 3 * n, batch.target.size(2), batch.target.size(3)});
  models::PoseExpOutput pe;
  if (oracle == Oracle::Pose || oracle == Oracle::Both) {
    // The ablation "does DispNet learn depth when the motion is right": the
    // true motion stands in for PoseExpNet's, which is not run.
    if (!batch.gt_pose.defined()) {
      throw Error("train.oracle: pose needs the true motion in every snippet (<frame>_pose.txt, written by prepare "
                  "where the data has ground-truth poses, as the synthetic world does)");
    }
    // In metres the depths would sit where DispNet's sigmoid saturates: the
    // translation is scaled to the network's units (train.oracle_scale).
    auto v = geometry::mat_to_pose_vec(batch.gt_pose.reshape({b * n, 3, 4}));
    v.narrow(1, 0, 3).mul_(config_.train.oracle_scale);
    pe.pose = v.reshape({b, n, 6});
  } else if (pose_frozen()) {
    // Frozen: PoseExpNet's motion is a constant of the step (no graph, no
    // batch-norm statistics updated), so only DispNet learns.
    torch::NoGradGuard no_grad;
    pose_net_->eval();
    pe = pose_net_->forward(batch.target, stacked);
  } else {
    pe = pose_net_->forward(batch.target, stacked);
  }
  // Automasking from loss.automask_from_step on: before it, every pixel
  // trains the pose, which the mask would hold back while depth is unformed.
  auto options = loss_options_;
  if (step_ < config_.loss.automask_from_step) options.automask = false;
  StepResult r;
  r.terms = losses::sfm_loss(batch.target, batch.sources, batch.K, disparities, pe.pose, pe.exp_logits, options,
                               config_.model.rotation);
  r.disparity = disparities[0].detach();
  r.pose = pe.pose.detach();
  if (!pe.exp_logits.empty()) r.explainability = models::explainability_mask(pe.exp_logits[0]).detach();
  return r;
}

void Trainer::check_finite(const losses::LossTerms& t) const {
  const auto scalars = t.scalars();
  const auto all = torch::stack(std::vector<torch::Tensor>(scalars.begin(), scalars.end()));
  if (torch::isfinite(all).all().item<bool>()) return;
  const auto& names = losses::LossTerms::kNames;
  const auto cpu = all.detach().to(torch::kCPU);
  // The parts before the total: the term that went first is the one named.
  for (const int i : {1, 2, 3, 0}) {
    const double v = cpu[i].item<double>();
    if (!std::isfinite(v)) {
      throw Error("step " + std::to_string(step_ + 1) + ": loss term '" + names[i] + "' is " +
                  (std::isnan(v) ? "NaN" : "infinite") + "; stopping (the last checkpoint is kept)");
    }
  }
}

void Trainer::check_gradients() const {
  std::vector<torch::Tensor> sums;
  for (const auto& p : parameters())
    if (p.grad().defined()) sums.push_back(p.grad().sum());
  if (sums.empty() || torch::isfinite(torch::stack(sums).sum()).item<bool>()) return;
  for (auto* net : {static_cast<const torch::nn::Module*>(disp_net_.get()),
                    static_cast<const torch::nn::Module*>(pose_net_.get())}) {
    for (const auto& kv : net->named_parameters()) {
      if (kv.value().grad().defined() && !torch::isfinite(kv.value().grad()).all().item<bool>()) {
        throw Error("step " + std::to_string(step_ + 1) + ": gradient of " + net->name() + "." + kv.key() +
                    " is not finite; stopping (the last checkpoint is kept)");
      }
    }
  }
}

StepResult Trainer::train_step(const Batch& batch) {
  disp_net_->train();
  pose_net_->train();
  auto result = compute_losses(batch);
  check_finite(result.terms);
  optimizer_->zero_grad();
  if (pose_frozen()) {
    // Adam skips a parameter without a gradient; a zero one would still move
    // it by its momentum.
    for (auto& p : pose_net_->parameters()) p.mutable_grad() = torch::Tensor();
  }
  if (depth_frozen() || config_.train.oracle == Oracle::Depth) {
    for (auto& p : disp_net_->parameters()) p.mutable_grad() = torch::Tensor();
  }
  if (config_.train.oracle != Oracle::Both) {  // with the truth on both sides nothing learns
    result.terms.total.backward();
    if (gradient_hook) {
      auto grads = std::vector<torch::Tensor>();
      for (const auto& p : parameters())  // every rank freezes at the same step: the same list
        if (p.grad().defined()) grads.push_back(p.grad());
      gradient_hook(grads);
    }
    check_gradients();
    optimizer_->step();
    update_average();
  }
  ++step_;
  result.step = step_;
  result.lr = lr();
  return result;
}

std::map<std::string, double> Trainer::evaluate(const std::vector<Batch>& batches) {
  torch::NoGradGuard no_grad;
  disp_net_->eval();
  pose_net_->eval();
  std::map<std::string, double> sums;
  for (const auto& b : batches) {
    const auto t = compute_losses(b.to(device_)).terms.scalars();
    for (size_t i = 0; i < t.size(); ++i) sums[losses::LossTerms::kNames[i]] += t[i].item<double>();
  }
  for (auto& kv : sums) kv.second /= std::max<size_t>(1, batches.size());
  return sums;
}

void Trainer::set_lr(double lr) {
  for (auto& g : optimizer_->param_groups()) g.options().set_lr(lr);
}

double Trainer::lr() const {
  return optimizer_->param_groups().front().options().get_lr();
}

void Trainer::save_checkpoint(const std::string& path) {
  with_averaged_weights([&] {
    CheckpointState state{optimizer_.get(), step_, &config_};
    // While the networks hold the average, average_ holds the training weights.
    if (!average_.empty()) state.training_weights = &average_;
    save_checkpoint_file(path, disp_net_, pose_net_, state);
  });
}

void Trainer::load_checkpoint(const std::string& path, bool weights_only) {
  auto root = open_checkpoint(path);
  read_network_weights(root, path, disp_net_, pose_net_);
  disp_net_->to(device_);
  pose_net_->to(device_);
  if (weights_only) return;  // the averaged weights, where the run kept an average: what it evaluated
  torch::Tensor step, rng;
  root.read("step", step);
  root.read("rng_cpu", rng);
  const int64_t saved_step = step.item<int64_t>();
  // The networks as saved (the average, where the run kept one) start the
  // average; a run that kept one resumes training from its own weights.
  if (!average_.empty() || mean_started(saved_step)) restart_average();
  torch::serialize::InputArchive training;
  if (root.try_read("training_weights", training)) {
    torch::NoGradGuard no_grad;
    const auto params = parameters();
    for (size_t i = 0; i < params.size(); ++i) {
      torch::Tensor w;
      if (!training.try_read(std::to_string(i), w) || !w.sizes().equals(params[i].sizes())) {
        fail(path, "its training_weights do not match the networks (entry " + std::to_string(i) + ")");
      }
      params[i].detach().copy_(w);
    }
  }
  torch::serialize::InputArchive optim;
  if (!root.try_read("optimizer", optim)) fail(path, "holds no optimiser state: it can start a run, not resume one");
  optimizer_->load(optim);
  step_ = saved_step;
  averaged_steps_ = step_;
  auto generator = at::detail::getDefaultCPUGenerator();
  generator.set_state(rng);
}

double scheduled_lr(const OptimConfig& o, int64_t steps, int64_t step) {
  double lr = o.lr;
  if (o.schedule == Schedule::Step) lr = o.lr * std::pow(o.gamma, static_cast<double>(step / o.step_size));
  if (o.schedule == Schedule::Cosine) lr = 0.5 * o.lr * (1 + std::cos(M_PI * static_cast<double>(step) / steps));
  if (step < o.warmup_steps) lr *= static_cast<double>(step + 1) / static_cast<double>(o.warmup_steps);
  return lr;
}

std::string latest_checkpoint(const std::string& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return "";
  const std::regex name("ckpt_([0-9]+)\\.pt");
  std::string best;
  int64_t best_step = -1;
  for (const auto& e : fs::directory_iterator(dir)) {
    std::smatch m;
    const std::string f = e.path().filename().string();
    if (std::regex_match(f, m, name) && std::stoll(m[1]) > best_step) {
      best_step = std::stoll(m[1]);
      best = e.path().string();
    }
  }
  return best;
}

namespace {

// "total,photometric,explainability,smoothness": the loss terms' CSV columns.
std::string term_columns() {
  std::string s;
  for (const char* name : losses::LossTerms::kNames) s += (s.empty() ? "" : ",") + std::string(name);
  return s;
}

std::string format_duration(double s) {
  if (!std::isfinite(s) || s < 0) return "--";
  const int64_t t = static_cast<int64_t>(s);
  char buf[32];
  if (t >= 3600) {
    std::snprintf(buf, sizeof(buf), "%lldh%02lldm", static_cast<long long>(t / 3600), static_cast<long long>(t % 3600 / 60));
  } else {
    std::snprintf(buf, sizeof(buf), "%lldm%02llds", static_cast<long long>(t / 60), static_cast<long long>(t % 60));
  }
  return buf;
}

}  // namespace

void truncate_log(const std::string& path, int64_t step) {
  std::ifstream in(path);
  if (!in) return;
  std::string line, kept;
  bool header = true;
  while (std::getline(in, line)) {
    if (header && line.rfind("step", 0) == 0) {
      kept += line + "\n";
      header = false;
      continue;
    }
    header = false;
    std::smatch m;
    static const std::regex lead("^\\{?\"?(step\"?:)?\\s*([0-9]+)");
    if (std::regex_search(line, m, lead) && std::stoll(m[2]) <= step) kept += line + "\n";
  }
  write_file_atomic(path, kept);
}

namespace {

class ScheduleHook : public Hook {
 public:
  void before_step(Trainer& t, int64_t next_step) override {
    t.set_lr(scheduled_lr(t.config().optim, t.config().train.steps, next_step - 1));
  }
};

// Loss terms to metrics.csv / metrics.jsonl / TensorBoard, and the progress display.
class LogHook : public Hook {
 public:
  LogHook(bool write_files, bool progress, TrainSummary& summary, const HeldOutHook* heldout)
      : write_files_(write_files), progress_(progress), tty_(::isatty(2)), summary_(summary), heldout_(heldout) {}

  void before_train(Trainer& t) override {
    const fs::path dir = t.config().train.out_dir;
    start_step_ = t.step();
    start_ = last_ = std::chrono::steady_clock::now();
    if (!write_files_) return;
    csv_path_ = dir / "metrics.csv";
    jsonl_path_ = dir / "metrics.jsonl";
    // Rows past the starting step are from an interrupted run (or, at step 0,
    // a run started over): dropped, so every step is logged once.
    truncate_log(csv_path_, t.step());
    truncate_log(jsonl_path_, t.step());
    const bool fresh = !fs::exists(csv_path_) || fs::file_size(csv_path_) == 0;
    csv_.open(csv_path_, std::ios::app);
    jsonl_.open(jsonl_path_, std::ios::app);
    if (!csv_ || !jsonl_) fail(csv_path_.string(), "cannot open log for writing (read-only folder?)");
    if (fresh) {
      csv_ << "step," << term_columns() << ",lr,steps_per_s,disp_mean,disp_saturated,trans_mean,"
              "heldout_abs_rel,heldout_a1,heldout_ate\n";
    }
    events_ = std::make_unique<EventWriter>(dir.string());
    if (heldout_ && heldout_->latest().step == t.step()) log_held_out(heldout_->latest());
  }

  void after_step(Trainer& t, const StepResult& r, const Batch& batch) override {
    const auto& c = t.config().train;
    // The disparity's distribution is logged too: a network whose disparity
    // saturates at its ceiling (within 1 %) has collapsed to a constant depth.
    const auto disp = r.disparity.detach();
    // So is the predicted translation's mean length: until it grows, the
    // photometric term cannot tell near from far.
    const auto trans = r.pose.narrow(2, 0, 3).norm(2, 2).mean().to(disp.dtype());
    std::vector<torch::Tensor> row;
    for (const auto& term : r.terms.scalars()) row.push_back(term.detach());
    row.push_back(disp.mean());
    row.push_back(disp.gt(models::kMinDisp + 0.99 * models::kDispScale).to(disp.dtype()).mean());
    row.push_back(trans);
    window_.push_back(torch::stack(row));
    const bool last = r.last;
    // The first step gets its own row: the curves start at the untrained networks.
    if (r.step % c.log_every == 0 || last || r.step == 1) flush_window(t, r);
    if (write_files_ && c.image_every > 0 && (r.step % c.image_every == 0 || r.step == 1)) log_images(t, r, batch);
    if (progress_ && tty_) draw_bar(t, r.step);
  }

  void after_train(Trainer&) override {
    if (progress_ && tty_) std::fprintf(stderr, "\n");
    if (events_) events_->flush();
  }

 private:
  void flush_window(Trainer& t, const StepResult& r) {
    const auto mean = torch::stack(window_).mean(0).to(torch::kCPU, torch::kDouble);
    const int64_t n = static_cast<int64_t>(window_.size());
    window_.clear();
    const auto now = std::chrono::steady_clock::now();
    const double dt = std::chrono::duration<double>(now - last_).count();
    last_ = now;
    rate_ = dt > 0 ? n / dt : 0;
    constexpr size_t kTerms = losses::LossTerms::kNames.size();
    std::array<double, kTerms> terms{};
    for (size_t i = 0; i < kTerms; ++i) terms[i] = mean[static_cast<int64_t>(i)].item<double>();
    const double total = terms[0], photo = terms[1];
    const double disp_mean = mean[kTerms].item<double>(), disp_sat = mean[kTerms + 1].item<double>(),
                 trans = mean[kTerms + 2].item<double>();
    const HeldOutPoint* h = heldout_ && heldout_->latest().step == r.step ? &heldout_->latest() : nullptr;
    if (!have_first_) {
      summary_.first_photometric = photo;
      summary_.first_total = total;
      have_first_ = true;
    }
    summary_.last_photometric = photo;
    summary_.last_total = total;
    if (write_files_) {
      // Held-out columns are filled at the steps the curve was evaluated.
      auto num = [](bool has, double v) {
        char b[32];
        std::snprintf(b, sizeof(b), "%.6g", v);
        return has ? std::string(b) : std::string();
      };
      const bool hd = h && h->has_depth, hp = h && h->has_pose;
      const std::string ho_csv = h ? num(hd, h->depth.abs_rel) + "," + num(hd, h->depth.a1) + "," + num(hp, h->ate.mean)
                                   : std::string(",,");
      std::string ho_json;
      if (hd) ho_json += ", \"heldout_abs_rel\": " + num(hd, h->depth.abs_rel) + ", \"heldout_a1\": " + num(hd, h->depth.a1);
      if (hp) ho_json += ", \"heldout_ate\": " + num(hp, h->ate.mean);
      std::string csv_terms, json_terms;
      char row[600];
      for (size_t i = 0; i < kTerms; ++i) {
        std::snprintf(row, sizeof(row), "%.7g", terms[i]);
        csv_terms += std::string(",") + row;
        json_terms += std::string(", \"") + losses::LossTerms::kNames[i] + "\": " + row;
      }
      std::snprintf(row, sizeof(row), "%lld%s,%.6g,%.4g,%.5g,%.4g,%.5g,%s\n", static_cast<long long>(r.step),
                    csv_terms.c_str(), r.lr, rate_, disp_mean, disp_sat, trans, ho_csv.c_str());
      csv_ << row << std::flush;
      std::snprintf(row, sizeof(row),
                    "{\"step\": %lld%s, \"lr\": %.6g, \"steps_per_s\": %.4g, \"disp_mean\": %.5g, "
                    "\"disp_saturated\": %.4g, \"trans_mean\": %.5g%s}\n",
                    static_cast<long long>(r.step), json_terms.c_str(), r.lr, rate_, disp_mean, disp_sat, trans,
                    ho_json.c_str());
      jsonl_ << row << std::flush;
      if (h) log_held_out(*h);
      events_->add_scalar("pose/translation_mean", static_cast<float>(trans), r.step);
      for (size_t i = 0; i < kTerms; ++i) {
        events_->add_scalar(std::string("loss/") + losses::LossTerms::kNames[i], static_cast<float>(terms[i]), r.step);
      }
      events_->add_scalar("lr", static_cast<float>(r.lr), r.step);
      events_->add_scalar("disparity/mean", static_cast<float>(disp_mean), r.step);
      events_->add_scalar("disparity/saturated_fraction", static_cast<float>(disp_sat), r.step);
      events_->flush();
    }
    if (progress_ && !tty_) {
      const double eta = rate_ > 0 ? (t.config().train.steps - r.step) / rate_ : NAN;
      std::string parts;
      for (size_t i = 1; i < kTerms; ++i) {
        parts += fmt::format("{}{} {:.4f}", i > 1 ? ", " : "", losses::LossTerms::kNames[i], terms[i]);
      }
      spdlog::info("step {}/{}  loss {:.4f} ({})  disparity mean {:.2f}  {:.2f} steps/s  ETA {}", r.step,
                   t.config().train.steps, total, parts, disp_mean, rate_, format_duration(eta));
    }
  }

  void log_held_out(const HeldOutPoint& h) {
    if (h.has_depth) {
      events_->add_scalar("heldout/abs_rel", static_cast<float>(h.depth.abs_rel), h.step);
      events_->add_scalar("heldout/a1", static_cast<float>(h.depth.a1), h.step);
    }
    if (h.has_pose) events_->add_scalar("heldout/ate", static_cast<float>(h.ate.mean), h.step);
    events_->flush();
  }

  void draw_bar(Trainer& t, int64_t step) {
    const int64_t total = t.config().train.steps;
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    const double rate = elapsed > 0 ? (step - start_step_) / elapsed : 0;
    const int width = 30;
    const int filled = static_cast<int>(width * static_cast<double>(step) / total);
    std::string bar(filled, '#');
    bar.resize(width, '.');
    std::fprintf(stderr, "\r[%s] %lld/%lld  %.2f steps/s  ETA %s  loss %.4f   ", bar.c_str(),
                 static_cast<long long>(step), static_cast<long long>(total), rate,
                 format_duration(rate > 0 ? (total - step) / rate : NAN).c_str(), summary_.last_photometric);
  }

  void log_images(Trainer&, const StepResult& r, const Batch& batch) {
    events_->add_image("image/target", image_to_mat(batch.target[0]), r.step);
    for (int64_t i = 0; i < r.terms.warped.size(1); ++i) {
      events_->add_image("image/warped_source_" + std::to_string(i), image_to_mat(r.terms.warped[0][i]), r.step);
    }
    events_->add_image("image/disparity", colorize_disparity(r.disparity[0]), r.step);
    if (r.explainability.defined()) {
      for (int64_t i = 0; i < r.explainability.size(1); ++i) {
        events_->add_image("image/explainability_" + std::to_string(i), mask_to_mat(r.explainability[0][i]), r.step);
      }
    }
  }

  bool write_files_, progress_, tty_;
  TrainSummary& summary_;
  const HeldOutHook* heldout_;
  fs::path csv_path_, jsonl_path_;
  std::ofstream csv_, jsonl_;
  std::unique_ptr<EventWriter> events_;
  std::vector<torch::Tensor> window_;
  std::chrono::steady_clock::time_point start_, last_;
  int64_t start_step_ = 0;
  double rate_ = 0;
  bool have_first_ = false;
};

// Validation loss every val_every steps; best.pt when it improves.
class ValidationHook : public Hook {
 public:
  ValidationHook(std::shared_ptr<SnippetDataset> val, TrainSummary& summary)
      : val_(std::move(val)), summary_(summary) {}

  void before_train(Trainer& t) override {
    const auto& c = t.config();
    LoaderOptions lo;
    lo.batch_size = std::min<int64_t>(c.optim.batch_size, static_cast<int64_t>(val_->size()));
    lo.shuffle = false;
    lo.num_workers = 0;
    lo.seed = c.train.seed;
    Loader loader(*val_, lo);
    int64_t n = loader.batches_per_epoch();
    if (c.train.val_batches > 0) n = std::min(n, c.train.val_batches);
    for (int64_t i = 0; i < n; ++i) batches_.push_back(loader.next());
    path_ = fs::path(c.train.out_dir) / "val.csv";
    truncate_log(path_, t.step());
    const fs::path best = fs::path(c.train.out_dir) / "best.pt";
    best_ = INFINITY;
    if (t.step() > 0 && fs::exists(best)) {
      // The best value so far is the smallest in val.csv.
      std::ifstream in(path_);
      std::string line;
      std::getline(in, line);
      while (std::getline(in, line)) {
        const auto comma = line.find(',');
        if (comma != std::string::npos) best_ = std::min(best_, std::stod(line.substr(comma + 1)));
      }
    }
  }

  void after_step(Trainer& t, const StepResult& r, const Batch&) override {
    const auto& c = t.config().train;
    if (c.val_every <= 0 || (r.step % c.val_every != 0 && !r.last)) return;
    std::map<std::string, double> m;
    t.with_averaged_weights([&] { m = t.evaluate(batches_); });
    spdlog::info("step {}: validation loss {:.5f} (photometric {:.5f}) over {} batches", r.step, m.at("total"),
                 m.at("photometric"), batches_.size());
    summary_.best_val = std::min(best_, m.at("total"));
    // Empty: a run killed before its first row reached the disk.
    const bool fresh = !fs::exists(path_) || fs::file_size(path_) == 0;
    std::ofstream out(path_, std::ios::app);
    if (fresh) out << "step," << term_columns() << "\n";
    std::string row = std::to_string(r.step);
    for (const char* name : losses::LossTerms::kNames) row += fmt::format(",{:.7g}", m.at(name));
    out << row << "\n";
    if (m.at("total") < best_) {
      best_ = m.at("total");
      t.save_checkpoint((fs::path(c.out_dir) / "best.pt").string());
    }
  }

 private:
  std::shared_ptr<SnippetDataset> val_;
  TrainSummary& summary_;
  std::vector<Batch> batches_;
  fs::path path_;
  double best_ = INFINITY;
};

// ckpt_<step>.pt every checkpoint_every steps and at the end; keeps the newest keep_last.
class CheckpointHook : public Hook {
 public:
  void after_step(Trainer& t, const StepResult& r, const Batch&) override {
    const auto& c = t.config().train;
    if (r.step % c.checkpoint_every == 0 || r.last) save(t);
  }

 private:
  void save(Trainer& t) {
    const auto& c = t.config().train;
    char name[64];
    std::snprintf(name, sizeof(name), "ckpt_%08lld.pt", static_cast<long long>(t.step()));
    t.save_checkpoint((fs::path(c.out_dir) / name).string());
    std::vector<fs::path> all;
    for (const auto& e : fs::directory_iterator(c.out_dir)) {
      if (std::regex_match(e.path().filename().string(), std::regex("ckpt_[0-9]+\\.pt"))) all.push_back(e.path());
    }
    std::sort(all.begin(), all.end());
    for (size_t i = 0; i + static_cast<size_t>(c.keep_last) < all.size(); ++i) fs::remove(all[i]);
  }
};

}  // namespace

TrainSummary run_training(const Config& config, const TrainRunOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  if (config.train.threads > 0) torch::set_num_threads(static_cast<int>(config.train.threads));
  const torch::Device device = resolve_device(config.train.device);
  const fs::path out = config.train.out_dir;
  if (config.data.root.empty()) throw Error("data.root is empty: set it in the config (the folder `prepare` wrote)");
  if (options.is_main_rank()) {
    ensure_writable_folder(out.string());
    if (const int n = remove_stale_temporaries(out.string(), /*recursive=*/false)) {
      spdlog::info("removed {} half-written file(s) an interrupted run left in {}", n, out.string());
    }
    write_file_atomic((out / "config.yaml").string(), to_yaml(config));
  }

  Augmentation aug{config.data.random_scale_crop, config.data.flip, config.data.color_jitter,
                   config.data.time_reverse, config.data.rotation_aug};
  SnippetDataset train_set(config.data.root, "train", config.data.seq_length, config.data.height, config.data.width,
                           aug);
  std::shared_ptr<SnippetDataset> val_set;
  // Validation is rank 0's alone: the other ranks would repeat its loss and log it again.
  if (config.train.val_every > 0 && options.is_main_rank() && fs::exists(fs::path(config.data.root) / "val.txt")) {
    val_set = std::make_shared<SnippetDataset>(config.data.root, "val", config.data.seq_length, config.data.height,
                                               config.data.width, Augmentation{});
  }

  Trainer trainer(config, device);
  if (options.resume || !options.resume_from.empty()) {
    const std::string ckpt = options.resume_from.empty() ? latest_checkpoint(out.string()) : options.resume_from;
    if (ckpt.empty()) throw OptionError(out.string() + ": {resume}: no checkpoint (ckpt_<step>.pt) to resume from");
    trainer.load_checkpoint(ckpt);
    if (options.is_main_rank()) spdlog::info("resumed from {} at step {}", ckpt, trainer.step());
  }

  // A data-parallel job: rank 0's weights everywhere, gradients averaged every
  // step; each rank reads its shard of every epoch (the loader), so ranks x
  // batch_size snippets make one global batch.
  std::unique_ptr<ProcessGroup> group;
  if (options.dist.distributed()) {
    // Each rank's clock would stop it at its own step, and the others would
    // wait for it in the next gradient exchange.
    if (config.train.max_seconds > 0) {
      throw Error("train.max_seconds: a time budget is not supported with data-parallel ranks (set train.steps)");
    }
    const DistEnv& env = options.dist;
    group = std::make_unique<ProcessGroup>(
        env, device, config.train.dist_backend,
        std::chrono::milliseconds(static_cast<int64_t>(config.train.dist_timeout_s * 1000)));
    std::vector<torch::Tensor> state;
    for (auto& p : trainer.parameters()) state.push_back(p.data());
    for (auto& b : trainer.disp_net()->buffers()) state.push_back(b);
    for (auto& b : trainer.pose_net()->buffers()) state.push_back(b);
    group->broadcast(state);
    trainer.gradient_hook = [g = group.get()](std::vector<torch::Tensor>& grads) { g->allreduce_mean(grads); };
    if (options.is_main_rank()) {
      spdlog::info("data-parallel: {} ranks over {} ({}:{})", options.dist.world_size, group->backend(), env.master_addr,
                   env.master_port);
    }
  }

  LoaderOptions lo;
  lo.batch_size = config.optim.batch_size;
  lo.seed = config.train.seed;
  lo.num_workers = config.data.num_workers;
  lo.prefetch = config.data.prefetch;
  lo.rank = options.dist.rank;
  lo.world_size = options.dist.world_size;
  lo.skip_bad_samples = config.data.on_bad_sample == BadSample::Skip;
  Loader loader(train_set, lo);
  loader.seek(trainer.step());

  TrainSummary summary;
  summary.start_step = trainer.step();
  std::vector<std::unique_ptr<Hook>> hooks;
  hooks.push_back(std::make_unique<ScheduleHook>());
  // The held-out evaluation runs before the log hook, which logs its numbers at the same step.
  HeldOutHook* heldout = nullptr;
  if (config.eval.every > 0 && options.is_main_rank()) {
    auto h = std::make_unique<HeldOutHook>(/*write_files=*/true);
    heldout = h.get();
    hooks.push_back(std::move(h));
  }
  hooks.push_back(
      std::make_unique<LogHook>(options.is_main_rank(), options.progress && options.is_main_rank(), summary, heldout));
  if (val_set) hooks.push_back(std::make_unique<ValidationHook>(val_set, summary));
  if (options.is_main_rank()) hooks.push_back(std::make_unique<CheckpointHook>());

  if (options.is_main_rank()) {
    spdlog::info("training {} steps from step {} on {}: {} train snippets, {} validation, batch {} x {} rank(s)",
                 config.train.steps, trainer.step(), device.str(), train_set.size(), val_set ? val_set->size() : 0,
                 config.optim.batch_size, options.dist.world_size);
  }
  for (auto& h : hooks) h->before_train(trainer);
  const auto started = std::chrono::steady_clock::now();
  bool out_of_time = false;
  while (trainer.step() < config.train.steps && !out_of_time) {
    for (auto& h : hooks) h->before_step(trainer, trainer.step() + 1);
    const Batch batch = loader.next().to(device);
    StepResult r = trainer.train_step(batch);
    kill_point("step");
    const double spent = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    out_of_time = config.train.max_seconds > 0 && spent >= config.train.max_seconds;
    r.last = r.step == config.train.steps || out_of_time;
    for (auto& h : hooks) h->after_step(trainer, r, batch);
  }
  if (out_of_time && options.is_main_rank()) {
    spdlog::info("train.max_seconds ({:.0f} s) spent at step {} of {}", config.train.max_seconds, trainer.step(),
                 config.train.steps);
  }
  for (auto& h : hooks) h->after_train(trainer);
  if (group) group->barrier();  // rank 0's last checkpoint is written before any rank reports success
  summary.end_step = trainer.step();
  summary.skipped_samples = loader.skipped();
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (summary.skipped_samples > 0) {
    spdlog::warn("skipped {} unreadable snippet(s) (data.on_bad_sample: skip)", summary.skipped_samples);
  }
  return summary;
}

}  // namespace sfm
