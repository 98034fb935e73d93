#include "sfmlearner/io/npy.h"

#include <cmath>
#include <cstring>
#include <regex>

#include "sfmlearner/core/error.h"
#include "sfmlearner/core/text_io.h"

namespace sfm {

void write_npy(const std::string& path, const std::vector<int64_t>& shape, const float* data) {
  std::string dims;
  int64_t n = 1;
  for (auto d : shape) {
    dims += std::to_string(d) + ", ";
    n *= d;
  }
  if (shape.size() > 1) dims.resize(dims.size() - 2);
  std::string header = "{'descr': '<f4', 'fortran_order': False, 'shape': (" + dims + "), }";
  const size_t total = 10 + header.size() + 1;
  header.append((64 - total % 64) % 64, ' ');
  header += '\n';
  std::string out("\x93NUMPY\x01\x00", 8);
  const uint16_t len = static_cast<uint16_t>(header.size());
  out.append(reinterpret_cast<const char*>(&len), 2);
  out += header;
  out.append(reinterpret_cast<const char*>(data), static_cast<size_t>(n) * sizeof(float));
  write_file_atomic(path, out);
}

NpyArray read_npy(const std::string& path) {
  const std::string raw = read_text_file(path);
  if (raw.size() < 10 || raw.compare(0, 6, "\x93NUMPY") != 0) fail(path, "not a NumPy .npy file (bad magic)");
  const int major = static_cast<unsigned char>(raw[6]);
  size_t header_len, offset;
  if (major == 1) {
    uint16_t l;
    std::memcpy(&l, raw.data() + 8, 2);
    header_len = l;
    offset = 10;
  } else if (major == 2 || major == 3) {
    uint32_t l;
    if (raw.size() < 12) fail(path, "truncated .npy header");
    std::memcpy(&l, raw.data() + 8, 4);
    header_len = l;
    offset = 12;
  } else {
    fail(path, "unsupported .npy version " + std::to_string(major));
  }
  if (offset + header_len > raw.size()) fail(path, "truncated .npy header");
  const std::string header = raw.substr(offset, header_len);
  std::smatch m;
  if (!std::regex_search(header, m, std::regex("'descr':\\s*'([<>|=]?[fi][48])'"))) {
    fail(path, "expected a float32 or float64 array, header " + header);
  }
  const std::string descr = m[1];
  if (descr[0] == '>') fail(path, "big-endian .npy data is not supported");
  if (std::regex_search(header, std::regex("'fortran_order':\\s*True"))) fail(path, "Fortran-ordered arrays are not supported");
  if (!std::regex_search(header, m, std::regex("'shape':\\s*\\(([^)]*)\\)"))) fail(path, "no shape in the .npy header");
  NpyArray a;
  const std::string dims = m[1];
  static const std::regex number("[0-9]+");
  std::sregex_iterator it(dims.begin(), dims.end(), number), end;
  int64_t n = 1;
  // Every element takes at least 4 bytes, so no dimension (nor their product)
  // can exceed the file's size: larger ones are refused before they overflow.
  const auto limit = static_cast<int64_t>(raw.size());
  for (; it != end; ++it) {
    const std::string d = it->str();
    if (d.size() > 12 || std::stoll(d) > limit) fail(path, "shape (" + dims + ") is larger than the file");
    a.shape.push_back(std::stoll(d));
    n *= a.shape.back();
    if (n > limit) fail(path, "shape (" + dims + ") is larger than the file");
  }
  const size_t item = descr.back() == '8' ? 8 : 4;
  const size_t data_off = offset + header_len;
  if (raw.size() - data_off < static_cast<size_t>(n) * item) {
    fail(path, "truncated data: expected " + std::to_string(n) + " values of " + std::to_string(item) + " bytes");
  }
  a.data.resize(static_cast<size_t>(n));
  const bool is_float = descr.find('f') != std::string::npos;
  for (int64_t i = 0; i < n; ++i) {
    const char* p = raw.data() + data_off + static_cast<size_t>(i) * item;
    if (item == 4 && is_float) {
      std::memcpy(&a.data[i], p, 4);
    } else if (item == 8 && is_float) {
      double d;
      std::memcpy(&d, p, 8);
      a.data[i] = static_cast<float>(d);
    } else if (item == 4) {
      int32_t v;
      std::memcpy(&v, p, 4);
      a.data[i] = static_cast<float>(v);
    } else {
      int64_t v;
      std::memcpy(&v, p, 8);
      a.data[i] = static_cast<float>(v);
    }
  }
  return a;
}

void require_finite(const NpyArray& array, const std::string& path) {
  for (size_t i = 0; i < array.data.size(); ++i) {
    if (!std::isfinite(array.data[i])) {
      fail(path, "value " + std::to_string(array.data[i]) + " at flat index " + std::to_string(i) + " is not finite");
    }
  }
}

}  // namespace sfm
