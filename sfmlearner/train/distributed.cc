#include "sfmlearner/train/distributed.h"

#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>
#ifdef USE_C10D_NCCL
#include <torch/csrc/distributed/c10d/ProcessGroupNCCL.hpp>
#endif

#include <cstdlib>

#include "sfmlearner/core/error.h"
#include "sfmlearner/core/names.h"
#include "sfmlearner/core/text_io.h"

namespace sfm {

namespace {

int env_int(const char* name, int fallback, int lo, int hi) {
  const char* v = std::getenv(name);
  if (!v || !*v) return fallback;
  double x = 0;
  try {
    x = parse_number(v, std::string("environment variable ") + name);
  } catch (const Error&) {
    throw Error(std::string("environment variable ") + name + "='" + v + "': expected an integer");
  }
  if (x != static_cast<int>(x) || x < lo || x > hi) {
    throw Error(std::string("environment variable ") + name + "='" + v + "': expected an integer in [" +
                std::to_string(lo) + ", " + std::to_string(hi) + "]");
  }
  return static_cast<int>(x);
}

}  // namespace

DistEnv dist_env_from_environment() {
  DistEnv e;
  e.world_size = env_int("WORLD_SIZE", 1, 1, 65536);
  e.rank = env_int("RANK", 0, 0, e.world_size - 1);
  e.local_rank = env_int("LOCAL_RANK", e.rank, 0, 65535);
  if (const char* a = std::getenv("MASTER_ADDR"); a && *a) e.master_addr = a;
  e.master_port = env_int("MASTER_PORT", 29500, 1, 65535);
  if (e.world_size > 1 && !std::getenv("RANK")) throw Error("WORLD_SIZE is set but RANK is not");
  return e;
}

struct ProcessGroup::Impl {
  c10::intrusive_ptr<c10d::Store> store;
  c10::intrusive_ptr<c10d::ProcessGroup> pg;
  std::string backend;
  std::chrono::milliseconds timeout;
};

ProcessGroup::ProcessGroup(const DistEnv& env, const torch::Device& device, DistBackend backend_in,
                           std::chrono::milliseconds timeout)
    : impl_(std::make_unique<Impl>()) {
  DistBackend resolved = backend_in;
  if (resolved == DistBackend::Auto) {
#ifdef USE_C10D_NCCL
    resolved = device.is_cuda() ? DistBackend::Nccl : DistBackend::Gloo;
#else
    (void)device;  // CPU-only LibTorch: Gloo whatever the device
    resolved = DistBackend::Gloo;
#endif
  }
  const std::string backend = name_of(resolved, kDistBackendNames);
  impl_->backend = backend;
  impl_->timeout = timeout;
  c10d::TCPStoreOptions so;
  so.port = static_cast<std::uint16_t>(env.master_port);
  so.isServer = env.rank == 0;
  so.numWorkers = static_cast<std::size_t>(env.world_size);
  so.waitWorkers = true;
  so.timeout = timeout;
  try {
    impl_->store = c10::make_intrusive<c10d::TCPStore>(env.master_addr, so);
    if (resolved == DistBackend::Gloo) {
      auto opts = c10d::ProcessGroupGloo::Options::create(timeout);
      // Loopback jobs bind to 127.0.0.1; multi-host jobs to the interface of this host's name.
      const bool loopback = env.master_addr == "127.0.0.1" || env.master_addr == "localhost";
      opts->devices.push_back(loopback ? c10d::ProcessGroupGloo::createDeviceForHostname("127.0.0.1")
                                       : c10d::ProcessGroupGloo::createDefaultDevice());
      impl_->pg = c10::make_intrusive<c10d::ProcessGroupGloo>(impl_->store, env.rank, env.world_size, opts);
    } else {
#ifdef USE_C10D_NCCL
      auto opts = c10d::ProcessGroupNCCL::Options::create();
      opts->timeout = timeout;
      impl_->pg = c10::make_intrusive<c10d::ProcessGroupNCCL>(impl_->store, env.rank, env.world_size, opts);
#else
      throw Error("this build of LibTorch has no NCCL (train.dist_backend: gloo works everywhere)");
#endif
    }
  } catch (const c10::Error& e) {
    throw Error("rank " + std::to_string(env.rank) + " of " + std::to_string(env.world_size) +
                ": cannot join the job at " + env.master_addr + ":" + std::to_string(env.master_port) + " within " +
                std::to_string(timeout.count() / 1000) + " s: " + e.what_without_backtrace());
  }
}

ProcessGroup::~ProcessGroup() = default;
int ProcessGroup::rank() const { return impl_->pg->getRank(); }
int ProcessGroup::world_size() const { return impl_->pg->getSize(); }
const std::string& ProcessGroup::backend() const { return impl_->backend; }

namespace {
template <typename F>
void collective(const char* what, int rank, std::chrono::milliseconds timeout, F&& f) {
  try {
    f();
  } catch (const std::exception& e) {
    throw Error(std::string(what) + " failed on rank " + std::to_string(rank) +
                " (another rank died, hung past the " + std::to_string(timeout.count() / 1000) +
                " s timeout, or left the job): " + e.what());
  }
}
}  // namespace

void ProcessGroup::broadcast(const std::vector<torch::Tensor>& tensors) {
  torch::NoGradGuard no_grad;
  collective("broadcast", rank(), impl_->timeout, [&] {
    for (const auto& t : tensors) {
      std::vector<at::Tensor> v{t.is_contiguous() ? t : t.contiguous()};
      impl_->pg->broadcast(v)->wait();
      if (!t.is_contiguous()) t.copy_(v[0]);
    }
  });
}

void ProcessGroup::allreduce_mean(const std::vector<torch::Tensor>& tensors, double bucket_mb) {
  torch::NoGradGuard no_grad;
  const int64_t bucket_bytes = static_cast<int64_t>(bucket_mb * 1024 * 1024);
  const double inv = 1.0 / world_size();
  collective("gradient all-reduce", rank(), impl_->timeout, [&] {
    size_t i = 0;
    while (i < tensors.size()) {
      // One flat bucket of consecutive tensors of one dtype and device.
      std::vector<torch::Tensor> group;
      int64_t bytes = 0;
      while (i < tensors.size() && (group.empty() || (bytes < bucket_bytes && tensors[i].dtype() == group[0].dtype()))) {
        if (tensors[i].defined()) {
          group.push_back(tensors[i]);
          bytes += tensors[i].numel() * static_cast<int64_t>(tensors[i].element_size());
        }
        ++i;
      }
      if (group.empty()) continue;
      std::vector<torch::Tensor> flat_parts;
      for (const auto& t : group) flat_parts.push_back(t.reshape({-1}));
      std::vector<at::Tensor> flat{torch::cat(flat_parts)};
      impl_->pg->allreduce(flat)->wait();
      flat[0].mul_(inv);
      int64_t off = 0;
      for (const auto& t : group) {
        t.copy_(flat[0].narrow(0, off, t.numel()).view(t.sizes()));
        off += t.numel();
      }
    }
  });
}

void ProcessGroup::barrier() {
  collective("barrier", rank(), impl_->timeout, [&] { impl_->pg->barrier()->wait(); });
}

}  // namespace sfm
