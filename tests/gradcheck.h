// A float64 finite-difference gradient check (LibTorch has no C++ gradcheck).
#pragma once

#include <torch/torch.h>

#include <functional>
#include <vector>

namespace sfm::testing {

// Compares autograd's gradient of the scalar f(inputs) with central
// differences at up to `probes` entries of each input (all entries when the
// input is smaller). Returns the largest |analytic - numeric|.
inline double max_gradient_error(const std::function<torch::Tensor(const std::vector<torch::Tensor>&)>& f,
                                 std::vector<torch::Tensor> inputs, int64_t probes, double eps = 1e-6) {
  for (auto& x : inputs) x = x.detach().to(torch::kDouble).requires_grad_(true);
  auto y = f(inputs);
  const auto grads = torch::autograd::grad({y}, inputs);
  double worst = 0;
  torch::NoGradGuard no_grad;
  for (size_t i = 0; i < inputs.size(); ++i) {
    auto flat = inputs[i].view({-1});
    const int64_t n = flat.numel();
    const int64_t step = std::max<int64_t>(1, n / probes);
    for (int64_t j = 0; j < n; j += step) {
      const double orig = flat[j].item<double>();
      flat[j] = orig + eps;
      const double up = f(inputs).item<double>();
      flat[j] = orig - eps;
      const double down = f(inputs).item<double>();
      flat[j] = orig;
      const double numeric = (up - down) / (2 * eps);
      const double analytic = grads[i].view({-1})[j].item<double>();
      worst = std::max(worst, std::abs(numeric - analytic));
    }
  }
  return worst;
}

}  // namespace sfm::testing
