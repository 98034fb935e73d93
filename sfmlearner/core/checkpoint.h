// The training checkpoint file, and the networks of one for inference.
//
// One file holds both networks, the optimiser's state, the step, the config
// (as YAML) and the CPU RNG's state. Training writes and resumes it
// (Trainer); export, evaluation and prediction read the networks alone with
// load_trained_networks, which needs no trainer: no optimiser is built, the
// global RNG is left as it was, and a `train.init_checkpoint` in the embedded
// config is not followed (the checkpoint's own weights are all it needs).
#pragma once

#include <torch/torch.h>

#include <string>
#include <vector>

#include "geometry/transforms.h"
#include "models/dispnet.h"
#include "models/posexpnet.h"
#include "sfmlearner/core/config.h"

namespace sfm {

inline constexpr const char* kCheckpointFormat = "sfmlearner-checkpoint-1";

// What a checkpoint holds besides the networks' weights.
struct CheckpointState {
  const torch::optim::Optimizer* optimizer = nullptr;  // saved when set
  int64_t step = 0;
  const Config* config = nullptr;  // required
  // optim.ema_decay or optim.average_from: the networks are saved with their
  // averaged weights (what evaluation and export use) and these, the weights
  // training steps, beside them, for a resumed run. Saved when set.
  const std::vector<torch::Tensor>* training_weights = nullptr;
};

// Writes `path` through a temporary file that replaces it only once complete
// (a full disk or an interruption leaves the previous file untouched).
void save_checkpoint_file(const std::string& path, const models::DispNet& disp, const models::PoseExpNet& pose,
                          const CheckpointState& state);

// Opens a checkpoint, failing with the file's name when it is missing,
// unreadable or not ours.
torch::serialize::InputArchive open_checkpoint(const std::string& path);

// Reads both networks' weights from an opened checkpoint into networks built
// for its config, checking every shape (InputArchive would replace a tensor of
// another shape silently).
void read_network_weights(torch::serialize::InputArchive& root, const std::string& path, models::DispNet& disp,
                          models::PoseExpNet& pose);
// DispNet's weights alone (PoseExpNet's, which depend on the snippet length, are not read).
void read_depth_weights(torch::serialize::InputArchive& root, const std::string& path, models::DispNet& disp);

// The config stored in a checkpoint.
Config checkpoint_config(const std::string& path);
// The training step a checkpoint was written at.
int64_t checkpoint_step(const std::string& path);

// Both networks of a checkpoint, in eval mode on `device`.
struct TrainedNetworks {
  Config config;
  models::DispNet disp{nullptr};
  models::PoseExpNet pose{nullptr};
  int64_t step = 0;
  geometry::RotationMode rotation = geometry::RotationMode::Euler;  // how the pose vector's rotation is decoded
};
TrainedNetworks load_trained_networks(const std::string& path, torch::Device device = torch::kCPU);

}  // namespace sfm
