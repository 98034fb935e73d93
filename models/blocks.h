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

// The nonlinearity after a block's convolution: ReLU (the paper's, every
// layer) or ELU (alpha 1; monodepth2's decoders), whose gradient is never
// zero, so a narrow decoder's units cannot die.
enum class Activation { ReLU, ELU };

// What a convolution's "same" padding fills the border with: zeros (the
// paper's, TensorFlow's SAME) or the edge pixels repeated (replicate; monodepth2
// pads its decoder by reflection, which a 1-pixel map deep in a small
// network's decoder cannot take).
enum class ConvPadding { Zeros, Replicate };

// Channel count after the width multiplier (never below 1).
int64_t scaled_channels(int64_t channels, double width);

// conv (k x k, "same" padding) [-> batch norm] -> ReLU (or ELU)
torch::nn::Sequential conv_relu(int64_t in, int64_t out, int64_t kernel, int64_t stride,
                                bool batch_norm, Activation activation = Activation::ReLU,
                                ConvPadding padding = ConvPadding::Zeros);

// The Conv2dOptions padding mode of a ConvPadding.
torch::nn::detail::conv_padding_mode_t conv_padding_mode(ConvPadding padding);

// transposed conv (k x k, stride 2, exactly doubling the size) [-> batch norm] -> ReLU (or ELU)
torch::nn::Sequential upconv_relu(int64_t in, int64_t out, int64_t kernel, bool batch_norm,
                                  Activation activation = Activation::ReLU);

// The transposed convolution of upconv_relu (k odd, stride 2, padding
// (k - 1) / 2, output padding 1) as one ordinary convolution and a pixel
// shuffle: output pixel (2i + a, 2j + b) takes, for each phase (a, b), only
// the taps of the k x k kernel that land on it, so the weight [Cin,Cout,k,k]
// becomes a [4 Cout, Cin, d, d] kernel (d = 2 for k = 3, 3 for 5, 4 for 7)
// over the input padded to keep its size. The same sums as
// torch::conv_transpose2d up to float rounding, through oneDNN's convolution
// instead of LibTorch 1.13's CPU slow_conv_transpose2d. weight and bias are
// the ConvTranspose2d's own, so checkpoints and exports do not change.
torch::Tensor conv_transpose_subpixel(const torch::Tensor& x, const torch::Tensor& weight,
                                      const torch::Tensor& bias);

// conv_transpose_subpixel's pieces: y = pixel_shuffle(conv2d(constant_pad_nd(x,
// {pad_before, pad_after, pad_before, pad_after}), kernel, bias), 2).
struct SubpixelForm {
  torch::Tensor kernel;  // [4 Cout, Cin, d, d]
  torch::Tensor bias;    // [4 Cout], or undefined
  int64_t pad_before = 0, pad_after = 0;
};
SubpixelForm subpixel_form(const torch::Tensor& weight, const torch::Tensor& bias);

// An upconv_relu block on x. On the CPU, where the map is at least
// kSubpixelMinArea pixels, its transposed convolution runs as
// conv_transpose_subpixel (faster there; on the smallest maps the kernel's
// rearrangement costs more than it saves); elsewhere as the module.
inline constexpr int64_t kSubpixelMinArea = 128;
torch::Tensor upconv_forward(torch::nn::Sequential& block, const torch::Tensor& x);

// Brings x [B,C,h,w] to the spatial size of ref [B,*,H,W]; a no-op when equal.
torch::Tensor align_to(const torch::Tensor& x, const torch::Tensor& ref, Align align);

// conv2d(cat(head, tail), weight, bias) with "same" padding, where only
// head's channels need a gradient: tail (a parameter-free input such as
// PoseExpNet's cost volume) is a constant of the step. Autograd's own
// convolution would compute the input's gradient for every channel of the
// concatenation (at the demo's size 310 channels for the 4 of conv1's
// features); this computes it for head's alone. The forward and the weight's
// and bias's gradients are the same ATen calls as the module's, so they are
// bit for bit the same; head's gradient is the same sums up to float rounding.
torch::Tensor conv2d_head_grad(const torch::Tensor& head, const torch::Tensor& tail, const torch::Tensor& weight,
                               const torch::Tensor& bias, int64_t stride, int64_t padding);

// Xavier/Glorot-uniform weights and zero biases for every conv and transposed
// conv of a module, as the reference code initialises them.
void init_weights(torch::nn::Module& module);

int64_t count_parameters(const torch::nn::Module& module);

}  // namespace sfm::models
