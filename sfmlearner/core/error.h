// The one exception type user-facing code throws: its message names the file
// (and line or key) and what was expected, so the command line can print it
// as one line and exit non-zero.
#pragma once

#include <stdexcept>
#include <string>

namespace sfm {

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// "path: message" or "path:line: message"
[[noreturn]] void fail(const std::string& path, const std::string& message);
[[noreturn]] void fail(const std::string& path, int line, const std::string& message);

}  // namespace sfm
