// sfmlearner launch: start N local ranks of a data-parallel job (as torchrun
// does): each is this executable with RANK, WORLD_SIZE, LOCAL_RANK,
// MASTER_ADDR and MASTER_PORT set.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <string>
#include <thread>
#include <vector>

#include "sfmlearner/core/error.h"
#include "sfmlearner/train/local_ranks.h"
#include "tools/commands.h"

namespace sfm::tools {


void add_launch_command(CLI::App& app) {
  struct Args {
    int nproc = 2, port = 29500, node_rank = 0, nnodes = 1;
    std::string addr = "127.0.0.1";
    std::vector<std::string> command;
  };
  auto a = std::make_shared<Args>();
  auto* cmd = app.add_subcommand(
      "launch",
      "Run a command (e.g. train) as N local ranks of a data-parallel job: sfmlearner launch --nproc 2 -- train "
      "--config C. Several hosts: run it on each with --nnodes, --node-rank and the first host's --master-addr");
  cmd->add_option("--nproc", a->nproc, "Ranks on this host")->capture_default_str()->check(CLI::Range(1, 256));
  cmd->add_option("--nnodes", a->nnodes, "Hosts in the job")->capture_default_str()->check(CLI::Range(1, 4096));
  cmd->add_option("--node-rank", a->node_rank, "This host's index (0 runs the rendezvous)")->capture_default_str();
  cmd->add_option("--master-addr", a->addr, "Address of host 0")->capture_default_str();
  cmd->add_option("--master-port", a->port, "Rendezvous port on host 0")->capture_default_str()->check(CLI::Range(1, 65535));
  cmd->add_option("command", a->command, "The sfmlearner subcommand and its options, after --")->required();
  cmd->callback([a] {
    if (a->node_rank < 0 || a->node_rank >= a->nnodes) throw Error("launch: --node-rank must be in [0, --nnodes)");
    const std::string exe = self_executable();
    const int world = a->nproc * a->nnodes;
    std::vector<pid_t> pids;
    for (int local = 0; local < a->nproc; ++local) {
      const int rank = a->node_rank * a->nproc + local;
      std::vector<std::string> args{exe};
      args.insert(args.end(), a->command.begin(), a->command.end());
      pid_t pid = 0;
      try {
        pid = spawn_rank(args, rank, world, local, a->addr, a->port);
      } catch (const Error& e) {
        for (pid_t p : pids) ::kill(p, SIGTERM);
        throw Error(std::string("launch: ") + e.what());
      }
      pids.push_back(pid);
    }
    // Wait for all; the first failure stops the others.
    int failed_rank = -1, failed_status = 0;
    size_t done = 0;
    std::vector<bool> finished(pids.size(), false);
    while (done < pids.size()) {
      int status = 0;
      const pid_t p = ::waitpid(-1, &status, 0);
      if (p < 0) break;
      for (size_t i = 0; i < pids.size(); ++i) {
        if (pids[i] != p || finished[i]) continue;
        finished[i] = true;
        ++done;
        const bool ok = WIFEXITED(status) && WEXITSTATUS(status) == 0;
        if (!ok && failed_rank < 0) {
          failed_rank = a->node_rank * a->nproc + static_cast<int>(i);
          failed_status = status;
          for (size_t k = 0; k < pids.size(); ++k)
            if (!finished[k]) ::kill(pids[k], SIGTERM);
        }
      }
    }
    if (failed_rank >= 0) {
      const std::string how = WIFEXITED(failed_status) ? "exit status " + std::to_string(WEXITSTATUS(failed_status))
                                                       : "signal " + std::to_string(WTERMSIG(failed_status));
      throw Error("launch: rank " + std::to_string(failed_rank) + " failed (" + how + "); the other ranks were stopped");
    }
    std::printf("launch: %d rank(s) finished\n", a->nproc);
  });
}

}  // namespace sfm::tools
