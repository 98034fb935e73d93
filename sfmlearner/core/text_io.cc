#include "sfmlearner/core/text_io.h"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>

#include <signal.h>
#include <unistd.h>

#include "sfmlearner/core/error.h"
#include "sfmlearner/core/fault.h"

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
  const std::string tmp = temporary_name(path);
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) fail(path, std::string("cannot open for writing: ") + std::strerror(errno));
    kill_point("file-write", [&] {
      out.write(content.data(), static_cast<std::streamsize>(content.size() / 2));
      out.flush();
    });
    out.write(content.data(), static_cast<std::streamsize>(content.size()));
    out.flush();
    if (!out) {
      const int err = errno;
      out.close();
      fs::remove(tmp, ec);
      fail(path, std::string("write failed (disk full?): ") + std::strerror(err));
    }
  }
  fs::rename(tmp, target, ec);
  if (ec) {
    fs::remove(tmp, ec);
    fail(path, "cannot rename temporary file into place: " + ec.message());
  }
}

std::string temporary_name(const std::string& path) { return path + ".tmp." + std::to_string(::getpid()); }

int remove_stale_temporaries(const std::string& dir, bool recursive) {
  static const std::regex name(R"(.*\.tmp\.([0-9]+)(\.[A-Za-z0-9]+)?)");
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return 0;
  std::vector<fs::path> stale;
  auto consider = [&](const fs::directory_entry& e) {
    std::smatch m;
    const std::string f = e.path().filename().string();
    if (!e.is_regular_file(ec) || !std::regex_match(f, m, name)) return;
    const long pid = std::strtol(m[1].str().c_str(), nullptr, 10);
    // A live writer (another process, this one) keeps its file.
    if (pid == ::getpid() || (pid > 0 && pid <= 0x3fffffff && (::kill(static_cast<pid_t>(pid), 0) == 0 || errno == EPERM))) {
      return;
    }
    stale.push_back(e.path());
  };
  if (recursive) {
    for (const auto& e : fs::recursive_directory_iterator(dir, fs::directory_options::skip_permission_denied, ec)) consider(e);
  } else {
    for (const auto& e : fs::directory_iterator(dir, ec)) consider(e);
  }
  int removed = 0;
  for (const auto& p : stale) removed += fs::remove(p, ec) ? 1 : 0;
  return removed;
}

void ensure_writable_folder(const std::string& dir) {
  std::error_code ec;
  if (fs::exists(dir, ec) && !fs::is_directory(dir, ec)) fail(dir, "output folder is a file");
  fs::create_directories(dir, ec);
  if (ec) fail(dir, "cannot create the output folder: " + ec.message());
  const std::string probe = temporary_name((fs::path(dir) / ".sfm-write-test").string());
  FILE* f = std::fopen(probe.c_str(), "wb");
  if (!f) fail(dir, std::string("cannot write into the output folder: ") + std::strerror(errno));
  std::fclose(f);
  fs::remove(probe, ec);
}

}  // namespace sfm
