// The training configuration: plain structs with commented defaults, filled
// from YAML in one place (config.cc). Modules never see this file: the
// trainer maps it onto each module's own options.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "losses/loss.h"
#include "models/dispnet.h"
#include "models/posexpnet.h"
#include "sfmlearner/core/dist_backend.h"

namespace sfm {

// The enumerated options' values (their names: core/names.h).
enum class BadSample { Fail, Skip };
enum class Schedule { Constant, Step, Cosine };
// adam: optim.weight_decay is an L2 term added to the gradient (coupled, as
// the reference's Adam); adamw: the weights decay apart from the gradient's
// moments, by lr * weight_decay a step (Loshchilov & Hutter, ICLR 2019).
enum class Optimizer { Adam, AdamW };
enum class InitNetworks { Both, Depth };  // what train.init_checkpoint loads

struct DataConfig {
  std::string root;                // prepared folder holding train.txt / val.txt
  int64_t seq_length = 3;          // frames per snippet, target in the middle
  int64_t height = 128;            // training size
  int64_t width = 416;
  int64_t num_workers = 2;         // loader threads
  int64_t prefetch = 4;            // batches decoded ahead of the trainer
  bool random_scale_crop = true;   // reference augmentation: per-axis scale in [1, 1.15], crop back
  bool flip = false;               // horizontal flip with probability 0.5 (cx mirrored)
  bool color_jitter = false;       // brightness/contrast/saturation +-0.2, hue +-0.1
  bool time_reverse = false;       // play the snippet backwards with probability 0.5 (sources swap ends)
  double rotation_aug = 0;         // each source turned by a random rotation up to this many radians (0: off)
  BadSample on_bad_sample = BadSample::Fail;  // fail | skip (count and report unreadable snippets)
};

struct ModelConfig {
  double width_mult = 1.0;         // channel multiplier; 1.0 = the paper (was model.width)
  double pose_width_mult = 0;      // PoseExpNet's own multiplier (0: model.width_mult; was model.pose_width)
  double disp_init = 0;            // DispNet's initial disparity (0: the reference's zero bias, 5.01)
  double pose_init_speed = 0;      // PoseExpNet starts at this forward motion per frame, network units (0: at rest)
  bool batch_norm = false;         // both networks; the reference code uses none
  bool pose_batch_norm = false;    // PoseExpNet alone with batch norm (DispNet as model.batch_norm says)
  // frames (the paper) | differences (frames and source - target) | cost_volume (frames, and beside conv1 the
  // colour difference of the target from each source shifted by up to +-8 x +-2 pixels)
  models::PoseInput pose_input = models::PoseInput::Frames;
  int64_t cost_radius = models::kCostRadiusX;  // pose_input cost_volume: its horizontal reach, +-2 cost_radius pixels
  // free (the paper) | vehicle (a car's arc: translation along the axis turned half-way) | vehicle_constant_speed
  // (one speed per snippet) | vehicle_constant_turn (one speed and one turn rate per snippet)
  models::PoseMotion pose_motion = models::PoseMotion::Free;
  models::Align align = models::Align::Resize;  // resize (reference) | crop (PyTorch port)
  models::Activation decoder_activation = models::Activation::ReLU;  // DispNet's decoder: relu (the paper) | elu
  // DispNet's output in (0.01, 10.01): linear, 10 sigmoid + 0.01 (the paper) | log, spaced evenly in log disparity
  models::DispOutput disp_output = models::DispOutput::Linear;
  // DispNet's decoder convolutions pad with zeros (the paper) | replicate (the edge pixels)
  models::ConvPadding decoder_padding = models::ConvPadding::Zeros;
  bool explainability = true;      // predict explainability masks (lambda_e > 0 to use them)
  geometry::RotationMode rotation = geometry::RotationMode::Euler;  // euler | quaternion
};

// The loss module's own options (losses/loss.h: the fields, their defaults and
// meaning), and when automasking starts. How the pose's rotation is encoded is
// the pose network's (model.rotation), given to the loss beside the pose.
struct LossConfig : losses::LossOptions {
  int64_t automask_from_step = 0;  // automasking starts at this step (0: from the first)
};

struct OptimConfig {
  int64_t batch_size = 4;
  double lr = 2e-4;
  double beta1 = 0.9;
  double beta2 = 0.999;
  double weight_decay = 0.0;
  Optimizer optimizer = Optimizer::Adam;  // adam | adamw
  Schedule schedule = Schedule::Constant;  // constant | step | cosine
  int64_t step_size = 100000;         // schedule: step
  double gamma = 0.5;                 // schedule: step
  int64_t warmup_steps = 0;           // > 0: the rate rises linearly from lr / warmup_steps to the schedule's over these steps
  // > 0: an exponential moving average of the weights with this decay (Polyak
  // averaging) is what the held-out evaluation, validation, checkpoints'
  // networks and exported models use; training steps the raw weights. 0: off.
  double ema_decay = 0.0;
  // > 0: from this step on, the average is the plain mean of the weights after
  // every step since (stochastic weight averaging; Izmailov et al., UAI 2018),
  // replacing the moving average from then; before it, optim.ema_decay's (or
  // none). 0: off.
  int64_t average_from = 0;
};

// Ablations: the ground truth stands in for one network's output.
enum class Oracle {
  None,
  Pose,   // the true motion (snippets' _pose.txt) replaces PoseExpNet's, which is not run
  Depth,  // the true depth (snippets' _depth.png) replaces DispNet's, which is not run
  Both,   // both: the loss at the truth (nothing learns; the validation loss is the objective's value there)
};

struct TrainConfig {
  int64_t steps = 200000;
  double max_seconds = 0;          // > 0: stop after the step that passes this much training time (a time budget)
  uint64_t seed = 0;
  std::string device = "auto";     // auto | cpu | cuda | cuda:N
  std::string out_dir = "runs/default";
  std::string init_checkpoint;     // start the networks from this checkpoint (fine-tuning)
  InitNetworks init_networks = InitNetworks::Both;  // both | depth (DispNet alone: any snippet length's checkpoint)
  bool freeze_depth = false;       // DispNet does not learn (its disparity is a constant of each step)
  int64_t freeze_pose_from_step = 0;  // PoseExpNet stops learning at this step (0: never)
  int64_t depth_from_step = 0;     // DispNet starts learning at this step (0: from the first); PoseExpNet first
  Oracle oracle = Oracle::None;    // none | pose | depth | both
  double oracle_scale = 0.05;      // network units per metre of the true translation or depth (depths of 2-200 m at
                                   // disparities 10-0.1, DispNet's 10 sigmoid + 0.01 away from its saturation)
  int64_t log_every = 50;          // loss terms to CSV/JSONL/TensorBoard
  int64_t image_every = 1000;      // TensorBoard images (0: never)
  int64_t val_every = 5000;        // validation loss (0: never)
  int64_t val_batches = 0;         // 0: the whole validation list
  int64_t checkpoint_every = 5000;
  int64_t keep_last = 3;           // periodic checkpoints kept (best.pt is kept apart)
  int64_t threads = 0;             // intra-op CPU threads (0: LibTorch default)
  DistBackend dist_backend = DistBackend::Auto;  // data-parallel jobs: auto (gloo on CPU, nccl on CUDA) | gloo | nccl
  double dist_timeout_s = 300;     // a rank missing, dead or hung this long stops the others
};

// The learning curve: a held-out evaluation every `every` steps, with the
// same code as eval-depth / eval-pose, logged to metrics.csv, metrics.jsonl,
// heldout.csv and TensorBoard.
struct HeldOutConfig {
  int64_t every = 0;               // steps between evaluations (0: never); a multiple of train.log_every
  std::string kitti_dir;           // depth: the KITTI raw root the test list resolves against
  std::string test_files;          // depth: an Eigen-format test list (velodyne ground truth)
  std::string train_files;         // depth: frames whose mean ground-truth depth is the baseline ("": none)
  std::string odometry_dir;        // pose: a KITTI odometry root (sequences/, poses/); "": no pose curve
  std::string sequence = "09";     // pose: the sequence, data.seq_length-frame snippets
  // With optim.ema_decay: also score the weights training steps (the raw,
  // unaveraged ones) into heldout_training_weights.csv, so one run gives the
  // curve with and without the average.
  bool training_weights = false;
};

struct Config {
  DataConfig data;
  ModelConfig model;
  LossConfig loss;
  OptimConfig optim;
  TrainConfig train;
  HeldOutConfig eval;

  // Throws sfm::Error naming `origin` and the key path of the first bad value.
  void validate(const std::string& origin) const;

  models::DispNetOptions dispnet_options() const;
  models::PoseExpNetOptions posexpnet_options() const;
  losses::LossOptions loss_options() const;
  int64_t num_sources() const { return data.seq_length - 1; }
  bool uses_explainability() const { return model.explainability && loss.exp_weight > 0; }
};

// Reads `path`, applies "a.b=value" overrides (values parsed as YAML), and
// validates. Unknown keys, wrong types and out-of-range values are errors
// naming the file and the key path.
Config load_config(const std::string& path, const std::vector<std::string>& overrides = {});
// Parses YAML text; `origin` names it in errors.
Config parse_config(const std::string& yaml, const std::string& origin,
                    const std::vector<std::string>& overrides = {});
// A checkpoint's embedded config: what an older version wrote, so its
// deprecated keys are read without a warning (nothing for the user to fix).
Config parse_embedded_config(const std::string& yaml, const std::string& origin);

// The DispNet options that change what its weights compute but not their
// shapes (model.decoder_activation, model.disp_output, model.decoder_padding):
// the first that differs between a and b as {key, a's value, b's value}, or
// nothing.
struct ModelDifference {
  std::string key, a, b;
};
std::optional<ModelDifference> dispnet_function_difference(const models::DispNetOptions& a,
                                                           const models::DispNetOptions& b);
// Every key with its resolved value, as YAML.
std::string to_yaml(const Config& config);

}  // namespace sfm
