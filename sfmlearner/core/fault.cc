#include "sfmlearner/core/fault.h"

#include <csignal>
#include <cstdlib>
#include <cstring>

#include <atomic>
#include <string>

namespace sfm {

namespace {

struct KillAt {
  std::string point;
  long pass = 0;
  std::atomic<long> seen{0};
  KillAt() {
    const char* env = std::getenv("SFM_KILL_AT");
    if (!env || !*env) return;
    const std::string s(env);
    const auto colon = s.rfind(':');
    point = s.substr(0, colon);
    pass = colon == std::string::npos ? 1 : std::strtol(s.c_str() + colon + 1, nullptr, 10);
  }
};

}  // namespace

void kill_point(const char* point, const std::function<void()>& before) {
  static KillAt at;
  if (at.point.empty() || at.point != point) return;
  if (at.seen.fetch_add(1) + 1 != at.pass) return;
  if (before) before();
  std::raise(SIGKILL);
}

}  // namespace sfm
