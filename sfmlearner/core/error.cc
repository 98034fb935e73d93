#include "sfmlearner/core/error.h"

namespace sfm {

void fail(const std::string& path, const std::string& message) {
  throw Error(path + ": " + message);
}

void fail(const std::string& path, int line, const std::string& message) {
  throw Error(path + ":" + std::to_string(line) + ": " + message);
}

}  // namespace sfm
