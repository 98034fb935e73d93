// Strict readers for the small text formats KITTI ships: "key: v1 v2 ..."
// calibration files and whitespace-separated number rows. Every failure names
// the file, the line (or key) and what was expected.
#pragma once

#include <functional>
#include <map>
#include <string>
#include <vector>

namespace sfm {

// Parses one finite number; `where` is used in the error ("file:line").
double parse_number(const std::string& token, const std::string& where);

// The whole file as text; an error names the file if it is missing, a folder or unreadable.
std::string read_text_file(const std::string& path);

// Splits on whitespace.
std::vector<std::string> split_ws(const std::string& line);

// Calls fn(line number, whitespace tokens, raw line) for every non-blank line of a file.
void for_each_line(const std::string& path,
                   const std::function<void(int, const std::vector<std::string>&, const std::string&)>& fn);

// "key: values" lines (KITTI calibration files). Values stay text until asked
// for, since some keys (calib_time) are not numbers.
class KeyValueFile {
 public:
  static KeyValueFile read(const std::string& path);

  bool has(const std::string& key) const { return entries_.count(key) != 0; }
  // The numbers of `key`; exactly `count` of them unless count < 0.
  std::vector<double> numbers(const std::string& key, int count = -1) const;
  const std::string& path() const { return path_; }

 private:
  struct Entry {
    std::string value;
    int line = 0;
  };
  std::string path_;
  std::map<std::string, Entry> entries_;
};

// Rows of numbers, one per non-empty line, each with exactly `columns` values.
std::vector<std::vector<double>> read_number_rows(const std::string& path, int columns);

// Writes `content` to `path` atomically: a temporary file in the same folder,
// flushed, then renamed over the target. Creates missing parent folders.
void write_file_atomic(const std::string& path, const std::string& content);

// Creates `dir` (and its parents) and checks a file can be written there, so
// a read-only or unwritable output folder is reported before the work
// starts, not when its results are due.
void ensure_writable_folder(const std::string& dir);

// The temporary name write_file_atomic (and every other all-or-nothing
// writer) uses for `path`: "<path>.tmp.<pid>".
std::string temporary_name(const std::string& path);

// Removes the temporary files an interrupted run left in `dir` (names
// "*.tmp.<pid>[.ext]" whose process is gone); returns how many.
int remove_stale_temporaries(const std::string& dir, bool recursive);

}  // namespace sfm
