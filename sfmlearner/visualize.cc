#include "sfmlearner/visualize.h"

#include <opencv2/imgproc.hpp>

namespace sfm {

namespace {
torch::Tensor to_hw(const torch::Tensor& t) {
  auto x = t.detach().to(torch::kCPU, torch::kFloat);
  if (x.dim() == 3) x = x.squeeze(0);
  TORCH_CHECK(x.dim() == 2, "expected [H,W] or [1,H,W], got ", t.sizes());
  return x.contiguous();
}
}  // namespace

cv::Mat image_to_mat(const torch::Tensor& image) {
  TORCH_CHECK(image.dim() == 3 && image.size(0) == 3, "image must be [3,H,W], got ", image.sizes());
  auto x = ((image.detach().to(torch::kCPU, torch::kFloat) + 1) * 127.5).clamp(0, 255).to(torch::kUInt8);
  x = x.permute({1, 2, 0}).contiguous();
  cv::Mat rgb(static_cast<int>(x.size(0)), static_cast<int>(x.size(1)), CV_8UC3, x.data_ptr<uint8_t>());
  cv::Mat bgr;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  return bgr;
}

cv::Mat colorize_disparity(const torch::Tensor& disparity) {
  auto d = to_hw(disparity);
  const auto flat = std::get<0>(d.flatten().sort());
  const int64_t k = std::min<int64_t>(flat.numel() - 1, static_cast<int64_t>(0.95 * static_cast<double>(flat.numel())));
  const float p95 = std::max(flat[k].item<float>(), 1e-6f);
  auto u8 = (d / p95 * 255).clamp(0, 255).to(torch::kUInt8).contiguous();
  cv::Mat gray(static_cast<int>(d.size(0)), static_cast<int>(d.size(1)), CV_8UC1, u8.data_ptr<uint8_t>());
  cv::Mat color;
  cv::applyColorMap(gray, color, cv::COLORMAP_MAGMA);
  return color;
}

cv::Mat mask_to_mat(const torch::Tensor& mask) {
  auto m = (to_hw(mask) * 255).clamp(0, 255).to(torch::kUInt8).contiguous();
  return cv::Mat(static_cast<int>(m.size(0)), static_cast<int>(m.size(1)), CV_8UC1, m.data_ptr<uint8_t>()).clone();
}

}  // namespace sfm
