#include "sfmlearner/text_io.h"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <unistd.h>

#include "sfmlearner/error.h"

namespace sfm {

namespace fs = std::filesystem;

double parse_number(const std::string& token, const std::string& where) {
  if (token.empty()) throw Error(where + ": expected a number, got nothing");
  errno = 0;
  char* end = nullptr;
  const double v = std::strtod(token.c_str(), &end);
  if (end != token.c_str() + token.size() || errno == ERANGE) {
    throw Error(where + ": expected a number, got '" + token + "'");
  }
  if (!std::isfinite(v)) throw Error(where + ": expected a finite number, got '" + token + "'");
  return v;
}

std::string read_text_file(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) fail(path, "file not found");
  if (fs::is_directory(path, ec)) fail(path, "expected a file, found a folder");
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(path, "cannot open for reading");
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) fail(path, "read error");
  return ss.str();
}

std::vector<std::string> split_ws(const std::string& line) {
  std::vector<std::string> out;
  std::istringstream ss(line);
  std::string tok;
  while (ss >> tok) out.push_back(tok);
  return out;
}

KeyValueFile KeyValueFile::read(const std::string& path) {
  KeyValueFile f;
  f.path_ = path;
  std::istringstream in(read_text_file(path));
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (split_ws(line).empty()) continue;
    const auto colon = line.find(':');
    if (colon == std::string::npos || colon == 0) {
      fail(path, n, "expected 'key: values', got '" + line.substr(0, 60) + "'");
    }
    auto key = line.substr(0, colon);
    key.erase(0, key.find_first_not_of(" \t"));
    key.erase(key.find_last_not_of(" \t\r") + 1);
    f.entries_[key] = {line.substr(colon + 1), n};
  }
  if (f.entries_.empty()) fail(path, "empty file: expected 'key: values' lines");
  return f;
}

std::vector<double> KeyValueFile::numbers(const std::string& key, int count) const {
  auto it = entries_.find(key);
  if (it == entries_.end()) fail(path_, "missing key '" + key + "'");
  const std::string where = path_ + ":" + std::to_string(it->second.line);
  std::vector<double> out;
  for (const auto& tok : split_ws(it->second.value)) out.push_back(parse_number(tok, where));
  if (count >= 0 && static_cast<int>(out.size()) != count) {
    throw Error(where + ": key '" + key + "' expected " + std::to_string(count) + " numbers, got " +
                std::to_string(out.size()));
  }
  return out;
}

void for_each_line(const std::string& path,
                   const std::function<void(int, const std::vector<std::string>&, const std::string&)>& fn) {
  std::istringstream in(read_text_file(path));
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    const auto toks = split_ws(line);
    if (!toks.empty()) fn(n, toks, line);
  }
}

std::vector<std::vector<double>> read_number_rows(const std::string& path, int columns) {
  std::vector<std::vector<double>> rows;
  for_each_line(path, [&](int n, const std::vector<std::string>& toks, const std::string&) {
    const std::string where = path + ":" + std::to_string(n);
    if (static_cast<int>(toks.size()) != columns) {
      throw Error(where + ": expected " + std::to_string(columns) + (columns == 1 ? " number" : " numbers") +
                  ", got " + std::to_string(toks.size()));
    }
    std::vector<double> row;
    row.reserve(toks.size());
    for (const auto& t : toks) row.push_back(parse_number(t, where));
    rows.push_back(std::move(row));
  });
  if (rows.empty()) fail(path, "empty file: expected rows of " + std::to_string(columns) + " numbers");
  return rows;
}

void write_file_atomic(const std::string& path, const std::string& content) {
  const fs::path target(path);
  std::error_code ec;
  if (target.has_parent_path()) {
    fs::create_directories(target.parent_path(), ec);
    if (ec) fail(target.parent_path().string(), "cannot create folder: " + ec.message());
  }
  const std::string tmp = path + ".tmp." + std::to_string(::getpid());
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) fail(path, "cannot open for writing (read-only folder or disk full?)");
    out.write(content.data(), static_cast<std::streamsize>(content.size()));
    out.flush();
    if (!out) {
      out.close();
      fs::remove(tmp, ec);
      fail(path, "write failed (disk full?)");
    }
  }
  fs::rename(tmp, target, ec);
  if (ec) {
    fs::remove(tmp, ec);
    fail(path, "cannot rename temporary file into place: " + ec.message());
  }
}

}  // namespace sfm
