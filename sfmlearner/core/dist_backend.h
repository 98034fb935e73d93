// Which collective-communication library a data-parallel job uses (the
// config's train.dist_backend; its names: core/names.h). A header of its own
// so that train/distributed.h needs nothing else of the config.
#pragma once

namespace sfm {

enum class DistBackend { Auto, Gloo, Nccl };  // auto: gloo on the CPU, nccl on CUDA

}  // namespace sfm
