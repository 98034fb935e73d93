// The one exception type user-facing code throws: its message names the file
// (and line or key) and what was expected, so the command line can print it
// as one line and exit non-zero.
#pragma once

#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

namespace sfm {

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// A bad value in an options struct of the library (PrepareOptions,
// EvalDepthOptions, ...). Its message names the struct's fields, marked in
// braces where it is built: "{seq_length} must be odd" reads "seq_length must
// be odd" to a C++ caller (what()), and the command line, which knows the
// flag that sets each field, prints "--seq-length must be odd" (message()).
class OptionError : public Error {
 public:
  explicit OptionError(const std::string& marked);
  // The message with each {field} (lower case, digits, '_') given by name(field).
  std::string message(const std::function<std::string(const std::string&)>& name) const;
  // The marked fields, in order of appearance.
  std::vector<std::string> fields() const;

 private:
  std::string marked_;
};

// "path: message" or "path:line: message"
[[noreturn]] void fail(const std::string& path, const std::string& message);
[[noreturn]] void fail(const std::string& path, int line, const std::string& message);

}  // namespace sfm
