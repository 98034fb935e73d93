// One training run as several data-parallel ranks on this host, started from
// inside a program (the demo): this process is rank 0, the others are the
// sfmlearner executable's `train`, as `sfmlearner launch` starts them.
#pragma once

#include <string>
#include <vector>

#include "sfmlearner/core/config.h"
#include "sfmlearner/train/trainer.h"

namespace sfm {

// This process's executable (/proc/self/exe), the one `launch` and the demo
// start ranks of.
std::string self_executable();

// Starts `args` (args[0] the executable) as one rank of a data-parallel job:
// this process's environment with torchrun's RANK, WORLD_SIZE, LOCAL_RANK,
// MASTER_ADDR and MASTER_PORT set. Returns its pid; throws if it cannot start.
// die_with_parent: SFM_DIE_WITH_PARENT=<this pid> is set too, and the rank
// (die_with_this_parent(), at the start of `train`) ends when this process
// does, however it ends, instead of waiting out the rendezvous timeout.
int spawn_rank(const std::vector<std::string>& args, int rank, int world_size, int local_rank,
               const std::string& master_addr, int master_port, bool die_with_parent = false);

// In a process started with SFM_DIE_WITH_PARENT=<pid>: SIGKILL when that
// parent ends (and at once if it already has). Without the variable, nothing.
void die_with_this_parent();

// Trains `config` (its own optim.batch_size per rank, its own train.threads)
// as `ranks` ranks: rank 0 in this process (so its summary is returned and
// its logs and checkpoints are the run's), ranks 1.. as `worker train
// --config <out_dir>/ranks_config.yaml [--resume | --resume-from F]`, with
// torchrun's environment and a free loopback port. `worker` is the
// sfmlearner executable. A rank that fails stops the others, and the error
// names it. LibTorch's thread count is this process's own again afterwards.
TrainSummary run_training_local_ranks(const Config& config, const TrainRunOptions& options, int ranks,
                                      const std::string& worker);

}  // namespace sfm
