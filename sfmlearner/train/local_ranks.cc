#include "sfmlearner/train/local_ranks.h"

#include <netinet/in.h>
#include <signal.h>
#include <spawn.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <spdlog/spdlog.h>

#include <cstdlib>
#include <filesystem>
#include <vector>

#include "sfmlearner/core/error.h"
#include "sfmlearner/core/text_io.h"

extern char** environ;

namespace sfm {

namespace fs = std::filesystem;

std::string self_executable() {
  char buf[4096];
  const ssize_t n = ::readlink("/proc/self/exe", buf, sizeof(buf) - 1);
  if (n <= 0) throw Error("cannot find this executable (/proc/self/exe)");
  buf[n] = 0;
  return buf;
}

namespace {

// A loopback port nobody listens on now (the kernel's pick for port 0).
int free_port() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) throw Error("data-parallel ranks: cannot open a socket to find a free port");
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  socklen_t len = sizeof(a);
  const bool ok = ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)) == 0 &&
                  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) == 0;
  ::close(fd);
  if (!ok) throw Error("data-parallel ranks: cannot find a free loopback port");
  return ntohs(a.sin_port);
}

std::string exit_text(int status) {
  return WIFEXITED(status) ? "exit status " + std::to_string(WEXITSTATUS(status))
                           : "signal " + std::to_string(WTERMSIG(status));
}

}  // namespace

int spawn_rank(const std::vector<std::string>& args_in, int rank, int world_size, int local_rank,
               const std::string& master_addr, int master_port, bool die_with_parent) {
  std::vector<std::string> env;
  for (char** e = environ; *e; ++e) {
    const std::string kv = *e, key = kv.substr(0, kv.find('='));
    if (key != "RANK" && key != "WORLD_SIZE" && key != "LOCAL_RANK" && key != "MASTER_ADDR" && key != "MASTER_PORT" &&
        key != "SFM_DIE_WITH_PARENT")
      env.push_back(kv);
  }
  if (die_with_parent) env.push_back("SFM_DIE_WITH_PARENT=" + std::to_string(::getpid()));
  env.push_back("RANK=" + std::to_string(rank));
  env.push_back("WORLD_SIZE=" + std::to_string(world_size));
  env.push_back("LOCAL_RANK=" + std::to_string(local_rank));
  env.push_back("MASTER_ADDR=" + master_addr);
  env.push_back("MASTER_PORT=" + std::to_string(master_port));
  std::vector<std::string> args = args_in;
  std::vector<char*> argv, envp;
  for (auto& s : args) argv.push_back(s.data());
  argv.push_back(nullptr);
  for (auto& s : env) envp.push_back(s.data());
  envp.push_back(nullptr);
  pid_t pid = 0;
  if (::posix_spawn(&pid, args[0].c_str(), nullptr, nullptr, argv.data(), envp.data()) != 0) {
    throw Error("cannot start rank " + std::to_string(rank) + " (" + args[0] + ")");
  }
  return pid;
}

void die_with_this_parent() {
  const char* v = std::getenv("SFM_DIE_WITH_PARENT");
  if (!v || !*v) return;
  ::prctl(PR_SET_PDEATHSIG, SIGKILL);
  if (std::to_string(::getppid()) != v) ::raise(SIGKILL);  // the parent ended before the line above
}

TrainSummary run_training_local_ranks(const Config& config, const TrainRunOptions& options, int ranks,
                                      const std::string& worker) {
  if (ranks <= 1) return run_training(config, options);
  const fs::path out = config.train.out_dir;
  ensure_writable_folder(out.string());
  const std::string config_file = (out / "ranks_config.yaml").string();
  write_file_atomic(config_file, to_yaml(config));
  const int port = free_port();

  std::vector<pid_t> pids;
  const auto stop_all = [&] {
    for (pid_t p : pids) ::kill(p, SIGTERM);
    for (pid_t p : pids) ::waitpid(p, nullptr, 0);
    pids.clear();
  };
  for (int rank = 1; rank < ranks; ++rank) {
    std::vector<std::string> args{worker, "train", "--config", config_file, "--no-progress"};
    if (!options.resume_from.empty()) {
      args.insert(args.end(), {"--resume-from", options.resume_from});
    } else if (options.resume) {
      args.push_back("--resume");
    }
    pid_t pid = 0;
    try {
      pid = spawn_rank(args, rank, ranks, rank, "127.0.0.1", port, /*die_with_parent=*/true);
    } catch (const Error&) {
      stop_all();
      throw;
    }
    pids.push_back(pid);
  }

  TrainRunOptions mine = options;
  mine.dist.rank = mine.dist.local_rank = 0;
  mine.dist.world_size = ranks;
  mine.dist.master_addr = "127.0.0.1";
  mine.dist.master_port = port;
  const int threads = torch::get_num_threads();
  TrainSummary s;
  try {
    s = run_training(config, mine);
  } catch (...) {
    torch::set_num_threads(threads);
    stop_all();
    throw;
  }
  torch::set_num_threads(threads);
  for (size_t i = 0; i < pids.size(); ++i) {
    int status = 0;
    ::waitpid(pids[i], &status, 0);
    if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
      pids.erase(pids.begin(), pids.begin() + static_cast<std::ptrdiff_t>(i) + 1);
      stop_all();
      throw Error(out.string() + ": training rank " + std::to_string(i + 1) + " of " + std::to_string(ranks) +
                  " failed (" + exit_text(status) + ")");
    }
  }
  fs::remove(config_file);
  return s;
}

}  // namespace sfm
