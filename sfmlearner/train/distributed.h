// Data-parallel training on PyTorch's own distributed engine (c10d): a
// TCPStore rendezvous, ProcessGroupGloo on the CPU (ProcessGroupNCCL on CUDA
// builds that have it), the weights broadcast from rank 0 and the gradients
// all-reduced and averaged every step in flat buckets.
#pragma once

#include <torch/torch.h>

#include <chrono>
#include <memory>
#include <string>
#include <vector>

#include "sfmlearner/core/dist_backend.h"

namespace sfm {

// The job a process belongs to, from the environment torchrun sets: RANK,
// WORLD_SIZE, LOCAL_RANK, MASTER_ADDR, MASTER_PORT. Without WORLD_SIZE (or
// with WORLD_SIZE=1) the process runs alone. Malformed values are errors
// naming the variable.
struct DistEnv {
  int rank = 0, world_size = 1, local_rank = 0;
  std::string master_addr = "127.0.0.1";
  int master_port = 29500;
  bool distributed() const { return world_size > 1; }
};
DistEnv dist_env_from_environment();

class ProcessGroup {
 public:
  // backend: Auto (Gloo on the CPU, NCCL on CUDA when built in), Gloo or
  // NCCL. A rank that does not show up, dies or hangs makes the others
  // fail with an error after `timeout`.
  ProcessGroup(const DistEnv& env, const torch::Device& device, DistBackend backend,
               std::chrono::milliseconds timeout);
  ~ProcessGroup();
  int rank() const;
  int world_size() const;
  const std::string& backend() const;
  // Rank 0's values into every rank's tensors (in place).
  void broadcast(const std::vector<torch::Tensor>& tensors);
  // Sum over ranks divided by the world size, in place; one collective per
  // bucket of about bucket_mb megabytes, not one per tensor.
  void allreduce_mean(const std::vector<torch::Tensor>& tensors, double bucket_mb = 25);
  void barrier();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace sfm
