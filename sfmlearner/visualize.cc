#include "sfmlearner/visualize.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "sfmlearner/error.h"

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

void draw_trajectory(const std::vector<Eigen::Matrix4d>& gt, const std::vector<Eigen::Matrix4d>& pred_in,
                     double scale, const std::string& path, const std::string& title) {
  std::vector<cv::Point2d> g, p;
  for (size_t i = 0; i < gt.size(); ++i) {
    const Eigen::Vector3d a = (gt[0].inverse() * gt[i]).topRightCorner<3, 1>();
    g.emplace_back(a.x(), a.z());
  }
  for (size_t i = 0; i < pred_in.size(); ++i) {
    const Eigen::Vector3d b = (pred_in[0].inverse() * pred_in[i]).topRightCorner<3, 1>() * scale;
    p.emplace_back(b.x(), b.z());
  }
  double x0 = 1e18, x1 = -1e18, z0 = 1e18, z1 = -1e18;
  for (const auto* v : {&g, &p})
    for (const auto& q : *v) x0 = std::min(x0, q.x), x1 = std::max(x1, q.x), z0 = std::min(z0, q.y), z1 = std::max(z1, q.y);
  const int size = 600, margin = 40;
  const double span = std::max({x1 - x0, z1 - z0, 1.0});
  cv::Mat img(size, size, CV_8UC3, cv::Scalar(255, 255, 255));
  auto px = [&](const cv::Point2d& q) {
    return cv::Point(static_cast<int>(margin + (q.x - x0) / span * (size - 2 * margin)),
                     static_cast<int>(size - margin - (q.y - z0) / span * (size - 2 * margin)));
  };
  for (size_t i = 1; i < g.size(); ++i) cv::line(img, px(g[i - 1]), px(g[i]), cv::Scalar(0, 160, 0), 2, cv::LINE_AA);
  for (size_t i = 1; i < p.size(); ++i) cv::line(img, px(p[i - 1]), px(p[i]), cv::Scalar(0, 0, 220), 2, cv::LINE_AA);
  if (!g.empty()) cv::putText(img, "ground truth", cv::Point(20, 25), cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(0, 160, 0), 2);
  char label[96];
  std::snprintf(label, sizeof(label), "predicted (scale x%.2f)", scale);
  cv::putText(img, label, cv::Point(20, 50), cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(0, 0, 220), 2);
  cv::putText(img, title.empty() ? std::string("top view (x right, z forward)") : title, cv::Point(20, size - 12), cv::FONT_HERSHEY_SIMPLEX, 0.5,
              cv::Scalar(80, 80, 80), 1);
  if (!cv::imwrite(path, img)) fail(path, "cannot write the trajectory plot");
}


}  // namespace sfm
