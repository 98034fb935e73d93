// Small helpers shared by the tests: paths to ../shared, a scratch folder,
// and running the sfmlearner executable as a user would.
#pragma once

#include <gtest/gtest.h>

#include <array>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include <sys/wait.h>

namespace sfm::testing {

inline std::filesystem::path shared_dir() { return SFM_SHARED_DIR; }
inline std::filesystem::path shared_data() { return shared_dir() / "data"; }
inline std::filesystem::path kitti_raw_date() { return shared_data() / "kitti_raw" / "2011_09_26"; }
inline std::filesystem::path kitti_drive() { return kitti_raw_date() / "2011_09_26_drive_0013_sync"; }

#define SFM_REQUIRE_SHARED_DATA()                                                            \
  do {                                                                                       \
    if (!std::filesystem::exists(::sfm::testing::kitti_drive()))                             \
      GTEST_SKIP() << "real KITTI data not found at " << ::sfm::testing::kitti_drive();      \
  } while (0)

// A fresh folder under the system temp dir, removed when the object dies.
class TempDir {
 public:
  TempDir() {
    std::string templ = (std::filesystem::temp_directory_path() / "sfmtest-XXXXXX").string();
    path_ = ::mkdtemp(templ.data());
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }

 private:
  std::filesystem::path path_;
};

// A whole file's bytes ("" when it cannot be read).
inline std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

struct CommandResult {
  int exit_code = -1;
  std::string output;  // stdout and stderr together
};

// Runs a shell command, capturing stdout and stderr together.
inline CommandResult run_shell(const std::string& command) {
  const std::string cmd = command + " 2>&1";
  CommandResult r;
  FILE* pipe = ::popen(cmd.c_str(), "r");
  if (!pipe) return r;
  std::array<char, 4096> buf;
  size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), pipe)) > 0) r.output.append(buf.data(), n);
  const int status = ::pclose(pipe);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  return r;
}

#ifdef SFM_CLI
// Runs `sfmlearner ARGS` through the shell, as a user would.
inline CommandResult run_cli(const std::string& args) { return run_shell(std::string(SFM_CLI) + " " + args); }
#endif

}  // namespace sfm::testing
