// Building blocks shared by DispNet and PoseExpNet.
#pragma once

#include <torch/torch.h>

namespace sfm::models {

// How a decoder map is brought to its skip connection's size when the input
// is not a multiple of the network's total stride.
enum class Align {
  Resize,  // nearest-neighbour resize (the reference TensorFlow code)
  Crop,    // crop the bottom/right excess (the PyTorch port)
};

// Channel count after the width multiplier (never below 1).
int64_t scaled_channels(int64_t channels, double width);

// conv (k x k, "same" padding) [-> batch norm] -> ReLU
torch::nn::Sequential conv_relu(int64_t in, int64_t out, int64_t kernel, int64_t stride,
                                bool batch_norm);

// transposed conv (k x k, stride 2, exactly doubling the size) [-> batch norm] -> ReLU
torch::nn::Sequential upconv_relu(int64_t in, int64_t out, int64_t kernel, bool batch_norm);

// Brings x [B,C,h,w] to the spatial size of ref [B,*,H,W]; a no-op when equal.
torch::Tensor align_to(const torch::Tensor& x, const torch::Tensor& ref, Align align);

// Xavier/Glorot-uniform weights and zero biases for every conv and transposed
// conv of a module, as the reference code initialises them.
void init_weights(torch::nn::Module& module);

int64_t count_parameters(const torch::nn::Module& module);

}  // namespace sfm::models
