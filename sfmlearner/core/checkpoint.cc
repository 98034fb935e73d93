#include "sfmlearner/core/checkpoint.h"

#include <ATen/CPUGeneratorImpl.h>
#include <ATen/core/Generator.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <vector>

#include <unistd.h>

#include "sfmlearner/core/error.h"
#include "sfmlearner/core/fault.h"
#include "sfmlearner/core/text_io.h"

namespace sfm {

namespace fs = std::filesystem;

void save_checkpoint_file(const std::string& path, const models::DispNet& disp_net, const models::PoseExpNet& pose_net,
                          const CheckpointState& state) {
  torch::serialize::OutputArchive root, disp, pose, optim;
  disp_net->save(disp);
  pose_net->save(pose);
  root.write("disp_net", disp);
  root.write("pose_net", pose);
  if (state.optimizer) {
    state.optimizer->save(optim);
    root.write("optimizer", optim);
  }
  if (state.training_weights) {
    torch::serialize::OutputArchive weights;
    for (size_t i = 0; i < state.training_weights->size(); ++i) {
      weights.write(std::to_string(i), (*state.training_weights)[i]);
    }
    root.write("training_weights", weights);
  }
  root.write("step", torch::tensor(state.step));
  root.write("config", c10::IValue(to_yaml(*state.config)));
  root.write("rng_cpu", at::detail::getDefaultCPUGenerator().get_state());
  root.write("format", c10::IValue(std::string(kCheckpointFormat)));
  const fs::path target(path);
  std::error_code ec;
  if (target.has_parent_path()) fs::create_directories(target.parent_path(), ec);
  // Through our own FILE*: LibTorch's file writer throws from its destructor
  // when a write fails (a full disk), which aborts the process. Here a short
  // write is remembered, LibTorch is told all went well, and the error is
  // reported once the archive is done, with the temporary file removed.
  const std::string tmp = temporary_name(path);
  FILE* f = std::fopen(tmp.c_str(), "wb");
  if (!f) fail(path, std::string("cannot write checkpoint (read-only folder?): ") + std::strerror(errno));
  int err = 0;
  try {
    root.save_to([&](const void* data, size_t n) -> size_t {
      if (err == 0 && std::fwrite(data, 1, n, f) != n) err = errno != 0 ? errno : EIO;
      return n;
    });
  } catch (const c10::Error& e) {
    std::fclose(f);
    fs::remove(tmp, ec);
    fail(path, "cannot serialise checkpoint: " + std::string(e.what_without_backtrace()).substr(0, 200));
  }
  if (err == 0 && std::fflush(f) != 0) err = errno;
  if (err == 0 && ::fsync(::fileno(f)) != 0) err = errno;  // on disk before it replaces the older one
  if (std::fclose(f) != 0 && err == 0) err = errno;
  if (err != 0) {
    fs::remove(tmp, ec);
    fail(path, std::string("cannot write checkpoint (disk full?): ") + std::strerror(err));
  }
  kill_point("checkpoint-write", [&] { fs::resize_file(tmp, fs::file_size(tmp, ec) / 2, ec); });
  kill_point("checkpoint-rename");
  fs::rename(tmp, target, ec);
  if (ec) {
    fs::remove(tmp, ec);
    fail(path, "cannot move checkpoint into place: " + ec.message());
  }
}

torch::serialize::InputArchive open_checkpoint(const std::string& path) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) fail(path, "checkpoint not found (or not a file)");
  torch::serialize::InputArchive root;
  try {
    root.load_from(path);
  } catch (const c10::Error& e) {
    fail(path, "not a readable sfmlearner checkpoint (truncated or corrupt?)");
  }
  c10::IValue format;
  if (!root.try_read("format", format) || !format.isString()) {
    fail(path, "not an sfmlearner checkpoint (no 'format' entry)");
  }
  return root;
}

namespace {

// Reads the archive entry `key` into `net`, checking every parameter's shape
// (InputArchive would replace a tensor of another shape silently); `mismatch`
// says which options decide the shapes.
template <class Net>
void read_module(torch::serialize::InputArchive& root, const std::string& path, const char* key, Net& net,
                 const std::string& mismatch) {
  std::vector<std::vector<int64_t>> before, after;
  for (const auto& p : net->parameters()) before.push_back(p.sizes().vec());
  try {
    torch::serialize::InputArchive entry;
    root.read(key, entry);
    net->load(entry);
  } catch (const c10::Error& e) {
    fail(path, mismatch + ": " + std::string(e.what_without_backtrace()).substr(0, 160));
  }
  for (const auto& p : net->parameters()) after.push_back(p.sizes().vec());
  if (after != before) fail(path, mismatch);
}

// The options that change DispNet's function but not its parameters' shapes
// (the same weights under another nonlinearity or output form compute
// something else), checked against the config the checkpoint embeds.
void check_dispnet_function(torch::serialize::InputArchive& root, const std::string& path,
                            const models::DispNet& net) {
  c10::IValue cfg;
  if (!root.try_read("config", cfg) || !cfg.isString()) return;
  const Config saved = parse_embedded_config(cfg.toStringRef(), path + " (embedded config)");
  if (const auto d = dispnet_function_difference(saved.dispnet_options(), net->options)) {
    fail(path, "its DispNet was trained with " + d->key + ": " + d->a + ", the config says " + d->b);
  }
}

}  // namespace

void read_network_weights(torch::serialize::InputArchive& root, const std::string& path, models::DispNet& disp_net,
                          models::PoseExpNet& pose_net) {
  const std::string mismatch =
      "the networks in this checkpoint do not match the config (model.width_mult, model.pose_width_mult, data.seq_length, "
      "model.batch_norm, model.pose_batch_norm, model.pose_input, model.cost_radius, model.explainability)";
  check_dispnet_function(root, path, disp_net);
  read_module(root, path, "disp_net", disp_net, mismatch);
  read_module(root, path, "pose_net", pose_net, mismatch);
}

void read_depth_weights(torch::serialize::InputArchive& root, const std::string& path, models::DispNet& disp_net) {
  check_dispnet_function(root, path, disp_net);
  read_module(root, path, "disp_net", disp_net,
              "the depth network in this checkpoint does not match the config (model.width_mult, model.batch_norm)");
}

Config checkpoint_config(const std::string& path) {
  auto root = open_checkpoint(path);
  c10::IValue cfg;
  root.read("config", cfg);
  return parse_embedded_config(cfg.toStringRef(), path + " (embedded config)");
}

int64_t checkpoint_step(const std::string& path) {
  auto root = open_checkpoint(path);
  torch::Tensor step;
  root.read("step", step);
  return step.item<int64_t>();
}

TrainedNetworks load_trained_networks(const std::string& path, torch::Device device) {
  auto root = open_checkpoint(path);
  TrainedNetworks t;
  c10::IValue cfg;
  torch::Tensor step;
  root.read("config", cfg);
  root.read("step", step);
  t.config = parse_embedded_config(cfg.toStringRef(), path + " (embedded config)");
  t.step = step.item<int64_t>();
  t.rotation = t.config.model.rotation;
  {
    // Building the networks draws their initial weights from the global RNG,
    // which the caller's own sequence should not notice: restored after.
    auto generator = at::detail::getDefaultCPUGenerator();
    const auto rng = generator.get_state();
    t.disp = models::DispNet(t.config.dispnet_options());
    t.pose = models::PoseExpNet(t.config.posexpnet_options());
    generator.set_state(rng);
  }
  read_network_weights(root, path, t.disp, t.pose);
  t.disp->to(device);
  t.pose->to(device);
  t.disp->eval();
  t.pose->eval();
  return t;
}

}  // namespace sfm
