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

// script_dispnet frozen for inference (weights as constants) and, on the CPU,
// passed through LibTorch's optimize_for_inference (oneDNN's prepacked
// convolutions): the same function, faster at a fixed set of weights. The
// module no longer follows later changes to `net`'s weights.
torch::jit::Module optimized_dispnet(DispNet& net);

// forward(target [B,3,H,W], sources [B,3N,H,W]) -> pose [B,N,6];
// with explainability also explainability(target, sources) -> mask [B,N,H,W]
// (the finest scale's probability that each pixel is explained).
torch::jit::Module script_posexpnet(PoseExpNet& net);

}  // namespace sfm::models
