// PoseExpNet: 6-DoF target->source motion and multi-scale explainability
// masks from a snippet (Zhou et al. 2017, Fig. 4b).
#pragma once

#include <torch/torch.h>

#include <vector>

#include "models/blocks.h"

namespace sfm::models {

// PoseExpNet's pose output is kPoseScale times its last layer's mean.
inline constexpr double kPoseScale = 0.01;

// What PoseExpNet sees: the snippet's frames (the paper's); the frames and
// each source's difference from the target (source i - target, 3N more
// channels at conv1); or the frames and a photometric cost volume beside
// conv1's features: at half resolution (2 x 2 means of the frames, conv1's
// size), for each source and each shift (dx, dy) of it by up to
// kCostRadiusX / kCostRadiusY half-resolution pixels, the colour difference
// |target(p) - source(p + (dx, dy))| (mean over RGB; K = (2 kCostRadiusX + 1)
// (2 kCostRadiusY + 1), N K more channels at conv2). It is a parameter-free
// form of FlowNetC's correlation layer (Dosovitskiy et al., ICCV 2015): the
// global shift of a few pixels between frames that a turn makes is the shift
// of least cost at every pixel, where stacked frames leave it to conv1 to find.
// Its means over the image, each source's K costs standardised over the
// shifts, also reach the pose output directly through one linear layer
// (cost_pred, zero at the start, its output scaled as pose_pred's): the asymmetry of that curve is the global
// shift, readable from the first step.
enum class PoseInput { Frames, Differences, CostVolume };

inline constexpr int64_t kCostRadiusX = 4;  // +-8 pixels of the frames (the default; PoseExpNetOptions::cost_radius)
inline constexpr int64_t kCostRadiusY = 1;

// target [B,3,H,W], sources [B,3N,H,W] -> [B,NK,ceil(H/2),ceil(W/2)]: channel i K + ky (2 radius_x + 1) + kx
// is source i shifted by (kx - radius_x, ky - radius_y) half-resolution pixels, its borders replicated.
torch::Tensor photometric_cost_volume(const torch::Tensor& target, const torch::Tensor& sources,
                                      int64_t radius_x = kCostRadiusX, int64_t radius_y = kCostRadiusY);

// How PoseExpNet's six numbers per source become a motion. Free: the paper's
// (tx, ty, tz, rx, ry, rz). Vehicle: a forward-looking camera on a car, which
// travels along the chord of a constant-curvature arc (the non-holonomic model
// of Scaramuzza et al., ICCV 2009): the rotation as predicted, the translation
// tz along the optical axis turned by half of it, so a turn moves the camera
// sideways as it must and tx, ty go unused. VehicleConstantSpeed: the same,
// the snippet's tz also fitted by one speed (tz_i = k_i v, k_i the source's
// frame offset), as the mean-odometry baseline assumes within a snippet.
// VehicleConstantTurn: the same, the rotation also fitted by one turn rate
// (each of rx, ry, rz_i = k_i w), the snippet on one arc: the +-1 and +-2
// sources pool their evidence of the turn instead of each guessing its own.
enum class PoseMotion { Free, Vehicle, VehicleConstantSpeed, VehicleConstantTurn };

struct PoseExpNetOptions {
  int64_t num_sources = 2;     // N: 2 for 3-frame snippets, 4 for 5-frame
  bool explainability = true;  // build the mask decoder
  double width = 1.0;          // channel multiplier; 1.0 is the paper's network
  bool batch_norm = false;
  Align align = Align::Resize;  // mask decoder alignment for sizes not divisible by 32
  PoseInput input = PoseInput::Frames;
  int64_t cost_radius = kCostRadiusX;  // the cost volume's horizontal reach, half-resolution pixels (>= 1)
  // > 0: the network starts at a constant forward motion of this many
  // network units per frame (a constant-velocity prior in the last layer's
  // t_z biases): source i, k_i frames from the target (-N/2 .. -1, 1 .. N/2),
  // starts at t_z = -k_i * initial_speed, the camera having moved forward by
  // k_i * initial_speed. 0: the reference's zero biases.
  double initial_speed = 0;
  PoseMotion motion = PoseMotion::Free;
};

// The motion model applied to raw pose vectors [B,N,6] (N sources in time
// order around the target): PoseExpNet's forward ends with it.
torch::Tensor apply_pose_motion(const torch::Tensor& pose, PoseMotion motion);

// The frame offset of source i from the target in an N-source snippet whose
// sources are in time order around the middle target: -N/2 .. -1, 1 .. N/2.
int64_t source_offset(int64_t i, int64_t num_sources);

struct PoseExpOutput {
  torch::Tensor pose;  // [B,N,6] (tx, ty, tz, rx, ry, rz), target -> source i
  // Explainability logits [B,2N,H/2^s,W/2^s], s = 0..3, full resolution first;
  // channels (2i, 2i+1) belong to source i. Empty when explainability is off.
  std::vector<torch::Tensor> exp_logits;
};

// Softmax over each channel pair; the second channel is E_s ("explainable").
// logits [B,2N,h,w] -> [B,N,h,w] in (0, 1)
torch::Tensor explainability_mask(const torch::Tensor& logits);

struct PoseExpNetImpl : torch::nn::Module {
  explicit PoseExpNetImpl(PoseExpNetOptions options = {});

  // target [B,3,H,W], sources [B,3N,H,W] (frames concatenated on channels) -> PoseExpOutput
  PoseExpOutput forward(const torch::Tensor& target, const torch::Tensor& sources);

  PoseExpNetOptions options;
  std::vector<torch::nn::Sequential> encoder;  // conv1 .. conv7
  torch::nn::Conv2d pose_pred{nullptr};
  torch::nn::Conv2d cost_pred{nullptr};        // pose_input CostVolume: the global cost curves' path (1 x 1)
  std::vector<torch::nn::Sequential> upconvs;  // upcnv5 .. upcnv1
  std::vector<torch::nn::Conv2d> mask_preds;   // mask4 .. mask1
};
TORCH_MODULE(PoseExpNet);

}  // namespace sfm::models
