// TorchScript versions of the networks, for export.
//
// LibTorch has no public C++ tracer, so each network is written out as
// TorchScript source (torch::jit::Module::define) over its own weights: the
// same operations in the same order as the eager forward(), with the input
// size left free. The exported module therefore runs at any input size, as
// the eager network does (sizes that are not multiples of 64 (DispNet) or 128
// (PoseExpNet) go through the network's skip alignment, see models/blocks.h).
#pragma once

#include <torch/script.h>
#include <torch/torch.h>

#include "models/dispnet.h"
#include "models/posexpnet.h"

namespace sfm::models {

// forward(image [B,3,H,W] in [-1,1]) -> disparity [B,1,H,W] (the finest scale).
// The weights are copied (on the CPU); the module is in eval mode.
torch::jit::Module script_dispnet(DispNet& net);

// A scripted network (script_dispnet's, or an exported depth.pt) for the CPU:
// frozen (weights and batch norm folded into constants), its transposed
// convolutions of upconv_relu's form rewritten in their sub-pixel form
// (models/blocks.h) with the kernel rearranged once, then LibTorch's
// optimize_for_inference (oneDNN's prepacked convolutions, the activations
// kept in oneDNN's layout between them). The same function to float rounding,
// faster at a fixed set of weights; it no longer follows later changes to
// the weights. The module passed in is not changed.
torch::jit::Module optimized_for_cpu(const torch::jit::Module& module);

// optimized_for_cpu(script_dispnet(net)).
torch::jit::Module optimized_dispnet(DispNet& net);

// forward(target [B,3,H,W], sources [B,3N,H,W]) -> pose [B,N,6];
// with explainability also explainability(target, sources) -> mask [B,N,H,W]
// (the finest scale's probability that each pixel is explained).
torch::jit::Module script_posexpnet(PoseExpNet& net);

}  // namespace sfm::models
