#include "sfmlearner/core/error.h"

#include <cctype>

namespace sfm {
namespace {

// Calls on_text for the text between fields and on_field for each {field}.
template <class Text, class Field>
void walk(const std::string& s, Text on_text, Field on_field) {
  size_t i = 0;
  while (i < s.size()) {
    const size_t open = s.find('{', i);
    if (open == std::string::npos) break;
    size_t end = open + 1;
    while (end < s.size() && (std::islower(static_cast<unsigned char>(s[end])) ||
                              std::isdigit(static_cast<unsigned char>(s[end])) || s[end] == '_')) {
      ++end;
    }
    const bool field = end < s.size() && s[end] == '}' && end > open + 1;
    if (field) {
      on_text(s.substr(i, open - i));
      on_field(s.substr(open + 1, end - open - 1));
      i = end + 1;
    } else {
      on_text(s.substr(i, end - i));  // not a field: kept as written
      i = end;
    }
  }
  if (i < s.size()) on_text(s.substr(i));
}

std::string render(const std::string& marked, const std::function<std::string(const std::string&)>& name) {
  std::string out;
  walk(marked, [&](const std::string& t) { out += t; }, [&](const std::string& f) { out += name(f); });
  return out;
}

}  // namespace

OptionError::OptionError(const std::string& marked)
    : Error(render(marked, [](const std::string& f) { return f; })), marked_(marked) {}

std::string OptionError::message(const std::function<std::string(const std::string&)>& name) const {
  return render(marked_, name);
}

std::vector<std::string> OptionError::fields() const {
  std::vector<std::string> out;
  walk(marked_, [](const std::string&) {}, [&](const std::string& f) { out.push_back(f); });
  return out;
}

void fail(const std::string& path, const std::string& message) {
  throw Error(path + ": " + message);
}

void fail(const std::string& path, int line, const std::string& message) {
  throw Error(path + ":" + std::to_string(line) + ": " + message);
}

}  // namespace sfm
