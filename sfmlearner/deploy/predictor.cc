#include "sfmlearner/deploy/predictor.h"

#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include <filesystem>
#include <functional>
#include <utility>

#include "geometry/transforms.h"
#include "sfmlearner/core/checkpoint.h"
#include "sfmlearner/core/config.h"
#include "sfmlearner/core/error.h"
#include "sfmlearner/deploy/export.h"
#include "models/script.h"

namespace sfm {

namespace F = torch::nn::functional;

torch::Tensor preprocess(const cv::Mat& bgr, int64_t height, int64_t width) {
  if (bgr.empty() || bgr.type() != CV_8UC3) throw Error("expected an 8-bit 3-channel image");
  cv::Mat small, rgb;
  if (bgr.rows == height && bgr.cols == width) {
    small = bgr;
  } else {
    cv::resize(bgr, small, cv::Size(static_cast<int>(width), static_cast<int>(height)), 0, 0, cv::INTER_AREA);
  }
  cv::cvtColor(small, rgb, cv::COLOR_BGR2RGB);
  auto t = torch::from_blob(rgb.data, {height, width, 3}, torch::kUInt8).permute({2, 0, 1}).to(torch::kFloat);
  return (t / 255.0 * 2 - 1).unsqueeze(0).contiguous();
}

Eigen::Matrix4d pose_vector_to_matrix(const float* v, geometry::RotationMode rotation) {
  auto p = torch::tensor({v[0], v[1], v[2], v[3], v[4], v[5]}, torch::kDouble).view({1, 6});
  const auto T = geometry::pose_vec_to_mat(p, rotation);
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = T[0][r][c].item<double>();
  return m;
}

namespace {
// The networks of a checkpoint, in eval mode, with the config they were trained with.
// A model file that is not an exported model is read as a checkpoint; when it
// is neither, the error says both were tried.
TrainedNetworks load_trained(const std::string& path, torch::Device device) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    fail(path, "model file not found (expected an exported depth.pt/pose.pt or a training checkpoint)");
  }
  if (std::filesystem::is_directory(path, ec)) fail(path, "expected a model file, found a folder");
  try {
    return load_trained_networks(path, device);
  } catch (const Error& e) {
    if (std::string(e.what()).find("not a readable sfmlearner checkpoint") == std::string::npos) throw;
    fail(path, "neither an exported model (depth.pt/pose.pt from `sfmlearner export`) nor a training checkpoint "
               "(truncated or corrupt?)");
  }
}

// On the CPU, the depth network (a checkpoint's, scripted, or an exported
// model) runs frozen and optimised (models::optimized_for_cpu): oneDNN
// convolutions with their weights reordered once instead of at every call,
// the transposed ones in their sub-pixel form. The same disparities to float
// rounding (Script.OptimizedDispNet..., ExportInfer.Predictors...); where a
// LibTorch build cannot optimise, the plain module runs.
std::function<torch::Tensor(const torch::Tensor&)> frozen_for_cpu(const std::function<torch::jit::Module()>& make,
                                                                  const std::string& path) {
  try {
    auto m = make();
    return [m](const torch::Tensor& x) mutable { return m.forward({x}).toTensor(); };
  } catch (const c10::Error& e) {
    spdlog::warn("{}: the depth network could not be optimised for the CPU and runs as it is, slower ({})", path,
                 e.what_without_backtrace());
    return nullptr;
  }
}
}  // namespace

struct DepthPredictor::Impl {
  std::function<torch::Tensor(const torch::Tensor&)> disparity;  // [B,3,h,w] -> [B,1,h,w]
  torch::Device device{torch::kCPU};
  int64_t height = 0, width = 0;
};

DepthPredictor::DepthPredictor(const std::string& path, torch::Device device) : impl_(std::make_unique<Impl>()) {
  impl_->device = device;
  if (is_exported_model(path)) {
    auto m = load_exported_model(path, device);
    if (m.kind != "depth") fail(path, "expected a depth model, got a " + m.kind + " model");
    impl_->height = m.height;
    impl_->width = m.width;
    if (device.is_cpu()) {
      impl_->disparity = frozen_for_cpu([&] { return models::optimized_for_cpu(m.module); }, path);
    }
    if (!impl_->disparity) {
      impl_->disparity = [module = m.module](const torch::Tensor& x) mutable { return module.forward({x}).toTensor(); };
    }
    return;
  }
  TrainedNetworks t = load_trained(path, device);
  impl_->height = t.config.data.height;
  impl_->width = t.config.data.width;
  if (device.is_cpu()) impl_->disparity = frozen_for_cpu([&] { return models::optimized_dispnet(t.disp); }, path);
  if (!impl_->disparity) {
    impl_->disparity = [net = t.disp](const torch::Tensor& x) mutable { return net->forward(x).disparities[0]; };
  }
}
DepthPredictor::DepthPredictor(models::DispNet net, int64_t height, int64_t width, torch::Device device)
    : impl_(std::make_unique<Impl>()) {
  impl_->device = device;
  impl_->height = height;
  impl_->width = width;
  impl_->disparity = [net](const torch::Tensor& x) mutable {
    const bool was_training = net->is_training();
    net->eval();
    auto d = net->forward(x).disparities[0];
    net->train(was_training);
    return d;
  };
}
DepthPredictor::~DepthPredictor() = default;
DepthPredictor::DepthPredictor(DepthPredictor&&) noexcept = default;
int64_t DepthPredictor::height() const { return impl_->height; }
int64_t DepthPredictor::width() const { return impl_->width; }

torch::Tensor DepthPredictor::disparity(const cv::Mat& bgr) {
  torch::InferenceMode guard;
  const auto x = preprocess(bgr, impl_->height, impl_->width).to(impl_->device);
  return impl_->disparity(x).to(torch::kCPU);
}

cv::Mat DepthPredictor::predict(const cv::Mat& bgr) {
  torch::InferenceMode guard;
  auto depth = (1.0 / disparity(bgr)).contiguous();
  cv::Mat small(static_cast<int>(impl_->height), static_cast<int>(impl_->width), CV_32F, depth.data_ptr<float>());
  cv::Mat out;
  cv::resize(small, out, bgr.size(), 0, 0, cv::INTER_LINEAR);
  return out;
}

struct PoseEstimator::Impl {
  // (target, sources) -> (pose [B,N,6], masks [B,N,h,w] or undefined)
  std::function<std::pair<torch::Tensor, torch::Tensor>(const torch::Tensor&, const torch::Tensor&, bool)> run;
  torch::Device device{torch::kCPU};
  int64_t height = 0, width = 0, seq_length = 0;
  bool has_masks = false, compute_masks = true;
  geometry::RotationMode rotation = geometry::RotationMode::Euler;
  torch::Tensor masks;
};

PoseEstimator::PoseEstimator(const std::string& path, torch::Device device) : impl_(std::make_unique<Impl>()) {
  impl_->device = device;
  if (is_exported_model(path)) {
    auto m = load_exported_model(path, device);
    if (m.kind != "pose") fail(path, "expected a pose model, got a " + m.kind + " model");
    impl_->height = m.height;
    impl_->width = m.width;
    impl_->seq_length = m.seq_length;
    impl_->has_masks = m.explainability;
    impl_->rotation = m.rotation;
    impl_->run = [module = m.module](const torch::Tensor& tgt, const torch::Tensor& src, bool masks) mutable {
      auto pose = module.forward({tgt, src}).toTensor();
      torch::Tensor mask;
      if (masks) mask = module.get_method("explainability")({tgt, src}).toTensor();
      return std::make_pair(pose, mask);
    };
    return;
  }
  TrainedNetworks t = load_trained(path, device);
  impl_->height = t.config.data.height;
  impl_->width = t.config.data.width;
  impl_->seq_length = t.config.data.seq_length;
  impl_->has_masks = t.config.uses_explainability();
  impl_->rotation = t.rotation;
  impl_->run = [net = t.pose](const torch::Tensor& tgt, const torch::Tensor& src, bool masks) mutable {
    auto out = net->forward(tgt, src);
    torch::Tensor mask;
    if (masks && !out.exp_logits.empty()) mask = models::explainability_mask(out.exp_logits[0]);
    return std::make_pair(out.pose, mask);
  };
}
PoseEstimator::PoseEstimator(models::PoseExpNet net, int64_t height, int64_t width, int64_t seq_length,
                             geometry::RotationMode rotation, torch::Device device)
    : impl_(std::make_unique<Impl>()) {
  impl_->device = device;
  impl_->height = height;
  impl_->width = width;
  impl_->seq_length = seq_length;
  impl_->rotation = rotation;
  impl_->has_masks = net->options.explainability;
  impl_->run = [net](const torch::Tensor& tgt, const torch::Tensor& src, bool masks) mutable {
    const bool was_training = net->is_training();
    net->eval();
    auto out = net->forward(tgt, src);
    net->train(was_training);
    torch::Tensor mask;
    if (masks && !out.exp_logits.empty()) mask = models::explainability_mask(out.exp_logits[0]);
    return std::make_pair(out.pose, mask);
  };
}
PoseEstimator::~PoseEstimator() = default;
PoseEstimator::PoseEstimator(PoseEstimator&&) noexcept = default;
int64_t PoseEstimator::seq_length() const { return impl_->seq_length; }
int64_t PoseEstimator::height() const { return impl_->height; }
int64_t PoseEstimator::width() const { return impl_->width; }
torch::Tensor PoseEstimator::last_masks() const { return impl_->masks; }
bool PoseEstimator::has_masks() const { return impl_->has_masks; }
void PoseEstimator::set_compute_masks(bool on) { impl_->compute_masks = on; }

std::vector<Eigen::Matrix4d> PoseEstimator::predict(const std::vector<cv::Mat>& frames) {
  const int64_t L = impl_->seq_length, mid = L / 2;
  if (static_cast<int64_t>(frames.size()) != L) {
    throw Error("PoseEstimator: expected " + std::to_string(L) + " frames, got " + std::to_string(frames.size()));
  }
  torch::InferenceMode guard;
  std::vector<torch::Tensor> srcs;
  torch::Tensor tgt;
  for (int64_t i = 0; i < L; ++i) {
    auto x = preprocess(frames[i], impl_->height, impl_->width);
    if (i == mid) tgt = x;
    else srcs.push_back(x);
  }
  const auto out = impl_->run(tgt.to(impl_->device), torch::cat(srcs, 1).to(impl_->device),
                              impl_->has_masks && impl_->compute_masks);
  const auto pose = out.first[0].to(torch::kCPU).contiguous();  // [N,6]
  impl_->masks = out.second.defined() ? out.second[0].to(torch::kCPU) : torch::Tensor();
  std::vector<Eigen::Matrix4d> result;
  int64_t k = 0;
  for (int64_t i = 0; i < L; ++i) {
    if (i == mid) {
      result.push_back(Eigen::Matrix4d::Identity());
    } else {
      result.push_back(pose_vector_to_matrix(pose[k++].data_ptr<float>(), impl_->rotation));
    }
  }
  return result;
}

}  // namespace sfm
