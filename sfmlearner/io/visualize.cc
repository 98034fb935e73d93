#include "sfmlearner/io/visualize.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cstdio>

#include "sfmlearner/core/error.h"
#include "sfmlearner/io/image_io.h"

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

namespace {
// Inverse depth min_depth / d in [0, 1] -> magma; non-positive depth -> black.
cv::Mat inverse_depth_colour(const cv::Mat& depth, double min_depth) {
  cv::Mat gray(depth.size(), CV_8UC1, cv::Scalar(0));
  for (int y = 0; y < depth.rows; ++y)
    for (int x = 0; x < depth.cols; ++x) {
      const float d = depth.at<float>(y, x);
      if (d > 0) gray.at<uint8_t>(y, x) = cv::saturate_cast<uint8_t>(255.0 * std::min(1.0, min_depth / d));
    }
  cv::Mat colour;
  cv::applyColorMap(gray, colour, cv::COLORMAP_MAGMA);
  colour.setTo(cv::Scalar(0, 0, 0), depth <= 0);
  return colour;
}
}  // namespace

cv::Mat depth_comparison(const cv::Mat& image, const cv::Mat& pred_depth, const cv::Mat& gt_depth, double min_depth) {
  TORCH_CHECK(image.type() == CV_8UC3 && pred_depth.type() == CV_32F && gt_depth.type() == CV_32F,
              "depth_comparison: expected an 8-bit BGR image and float depths");
  TORCH_CHECK(gt_depth.size() == image.size(), "depth_comparison: the ground truth must have the image's size");
  cv::Mat pred;
  cv::resize(pred_depth, pred, image.size(), 0, 0, cv::INTER_LINEAR);
  // Sparse ground truth: each point grown to a 3 x 3 dot (the nearest depth
  // wins where dots meet), so a scan reads as a picture.
  cv::Mat inv_gt(gt_depth.size(), CV_32F, cv::Scalar(0));
  cv::divide(1.0, gt_depth, inv_gt);
  inv_gt.setTo(0, gt_depth <= 0);
  cv::Mat grown;
  cv::dilate(inv_gt, grown, cv::Mat::ones(3, 3, CV_8U));
  cv::Mat gt(gt_depth.size(), CV_32F, cv::Scalar(0));
  cv::divide(1.0, grown, gt);
  gt.setTo(0, grown <= 0);
  cv::Mat panel;
  cv::vconcat(std::vector<cv::Mat>{image, inverse_depth_colour(pred, min_depth), inverse_depth_colour(gt, min_depth)},
              panel);
  return panel;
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
  // Equal axes fitted to the paths: the longer extent spans 720 pixels and the
  // canvas takes the paths' aspect ratio (a straight drive is not a thin strip
  // in a square), with room for the legend above and the caption below.
  const int margin = 30, top = 60, bottom = 30, min_width = 420;
  const double span = std::max({x1 - x0, z1 - z0, 1.0}), ppm = 720.0 / span;
  const int plot_w = std::max(static_cast<int>((x1 - x0) * ppm), min_width - 2 * margin);
  const int plot_h = std::max(static_cast<int>((z1 - z0) * ppm), 120);
  const double ox = margin + (plot_w - (x1 - x0) * ppm) / 2;  // centre the narrower extent
  cv::Mat img(top + plot_h + bottom, plot_w + 2 * margin, CV_8UC3, cv::Scalar(255, 255, 255));
  auto px = [&](const cv::Point2d& q) {
    return cv::Point(static_cast<int>(ox + (q.x - x0) * ppm), static_cast<int>(top + plot_h - (q.y - z0) * ppm));
  };
  for (size_t i = 1; i < g.size(); ++i) cv::line(img, px(g[i - 1]), px(g[i]), cv::Scalar(0, 160, 0), 2, cv::LINE_AA);
  for (size_t i = 1; i < p.size(); ++i) cv::line(img, px(p[i - 1]), px(p[i]), cv::Scalar(0, 0, 220), 2, cv::LINE_AA);
  if (!g.empty()) cv::putText(img, "ground truth", cv::Point(20, 22), cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(0, 160, 0), 2);
  char label[96];
  std::snprintf(label, sizeof(label), "predicted (scale x%.2f)", scale);
  cv::putText(img, label, cv::Point(20, 47), cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(0, 0, 220), 2);
  std::snprintf(label, sizeof(label), "%s, %.0f m across", title.empty() ? "top view (x right, z forward)" : title.c_str(),
                span);
  cv::putText(img, label, cv::Point(20, img.rows - 10), cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(80, 80, 80), 1);
  write_image(path, img);
}


namespace {

// One panel of a learning curve: y against step, a dashed horizontal line for the baseline.
// `steps2` / `ys2` (may be empty): a second curve of the same quantity, drawn thin in kSecondCurve.
void curve_panel(cv::Mat& img, cv::Rect box, const std::vector<double>& steps, const std::vector<double>& ys,
                 double baseline, const std::string& title, const std::string& baseline_name,
                 const std::vector<double>& steps2, const std::vector<double>& ys2, const std::string& name2) {
  const cv::Scalar ink(60, 60, 60), ours(200, 60, 20), base(0, 0, 200);
  double y0 = 0, y1 = baseline > 0 ? baseline : 0;
  for (double y : ys) y1 = std::max(y1, y);
  for (double y : ys2) y1 = std::max(y1, y);
  y1 = y1 > 0 ? y1 * 1.15 : 1;
  double s1 = steps.empty() ? 1 : std::max(1.0, steps.back());
  if (!steps2.empty()) s1 = std::max(s1, steps2.back());
  auto px = [&](double s, double y) {
    return cv::Point(box.x + static_cast<int>(s / s1 * box.width),
                     box.y + box.height - static_cast<int>((y - y0) / (y1 - y0) * box.height));
  };
  cv::rectangle(img, box, ink, 1);
  char b[64];
  for (int k = 0; k <= 4; ++k) {
    const double y = y0 + (y1 - y0) * k / 4;
    std::snprintf(b, sizeof(b), "%.3f", y);
    cv::putText(img, b, cv::Point(box.x - 52, px(0, y).y + 4), cv::FONT_HERSHEY_SIMPLEX, 0.4, ink, 1, cv::LINE_AA);
    std::snprintf(b, sizeof(b), "%.0f", s1 * k / 4);
    cv::putText(img, b, cv::Point(px(s1 * k / 4, y0).x - 12, box.y + box.height + 16), cv::FONT_HERSHEY_SIMPLEX, 0.4,
                ink, 1, cv::LINE_AA);
  }
  cv::putText(img, "step", cv::Point(box.x + box.width / 2 - 15, box.y + box.height + 34), cv::FONT_HERSHEY_SIMPLEX,
              0.45, ink, 1, cv::LINE_AA);
  cv::putText(img, title, cv::Point(box.x, box.y - 28), cv::FONT_HERSHEY_SIMPLEX, 0.55, ours, 1, cv::LINE_AA);
  if (baseline > 0) {
    for (int x = 0; x < box.width; x += 12) {
      cv::line(img, cv::Point(box.x + x, px(0, baseline).y), cv::Point(box.x + std::min(x + 6, box.width), px(0, baseline).y),
               base, 1, cv::LINE_AA);
    }
    std::snprintf(b, sizeof(b), "%s %.4f", baseline_name.c_str(), baseline);
    cv::putText(img, b, cv::Point(box.x, box.y - 10), cv::FONT_HERSHEY_SIMPLEX, 0.45, base, 1, cv::LINE_AA);
  }
  for (size_t i = 1; i < ys.size(); ++i) cv::line(img, px(steps[i - 1], ys[i - 1]), px(steps[i], ys[i]), ours, 2, cv::LINE_AA);
  for (size_t i = 0; i < ys.size(); ++i) cv::circle(img, px(steps[i], ys[i]), 3, ours, cv::FILLED, cv::LINE_AA);
  if (!ys2.empty()) {  // on top: a thin line over the thick one where the two agree
    cv::putText(img, name2, cv::Point(box.x + 200, box.y - 10), cv::FONT_HERSHEY_SIMPLEX, 0.45, kSecondCurve, 1,
                cv::LINE_AA);
    for (size_t i = 1; i < ys2.size(); ++i) {
      cv::line(img, px(steps2[i - 1], ys2[i - 1]), px(steps2[i], ys2[i]), kSecondCurve, 1, cv::LINE_8);
    }
  }
}

}  // namespace

void draw_learning_curve(const std::vector<LearningCurvePoint>& points, double depth_baseline, double pose_baseline,
                         const std::string& path, const std::string& title, int pose_frames,
                         const std::vector<LearningCurvePoint>& training_weights) {
  std::vector<double> ds, dy, ps, py, ds2, dy2, ps2, py2;
  for (const auto& p : points) {
    if (p.abs_rel >= 0) ds.push_back(static_cast<double>(p.step)), dy.push_back(p.abs_rel);
    if (p.ate >= 0) ps.push_back(static_cast<double>(p.step)), py.push_back(p.ate);
  }
  for (const auto& p : training_weights) {
    if (p.abs_rel >= 0) ds2.push_back(static_cast<double>(p.step)), dy2.push_back(p.abs_rel);
    if (p.ate >= 0) ps2.push_back(static_cast<double>(p.step)), py2.push_back(p.ate);
  }
  const std::string name2 = "training weights";
  const bool two = !dy.empty() && !py.empty();
  const int pw = 420, ph = 260, left = 70, top = 80;
  cv::Mat img(top + ph + 60, left + (two ? 2 : 1) * (pw + left) , CV_8UC3, cv::Scalar(255, 255, 255));
  cv::putText(img, title.empty() ? std::string("held-out learning curve") : title, cv::Point(10, 22),
              cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(30, 30, 30), 1, cv::LINE_AA);
  int x = left;
  if (!dy.empty()) {
    curve_panel(img, cv::Rect(x, top, pw, ph), ds, dy, depth_baseline, "depth abs_rel (ours)", "mean depth", ds2, dy2,
                name2);
    x += pw + left;
  }
  if (!py.empty()) {
    curve_panel(img, cv::Rect(x, top, pw, ph), ps, py, pose_baseline,
                "pose " + std::to_string(pose_frames) + "-frame ATE (ours)", "mean odometry", ps2, py2, name2);
  }
  write_image(path, img);
}

}  // namespace sfm
