// NumPy .npy files (format 1.0/2.0, little-endian float32, C order): the
// format the public SfMLearner tools exchange predictions in.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace sfm {

struct NpyArray {
  std::vector<int64_t> shape;
  std::vector<float> data;
};

// Writes atomically (temporary file, then rename).
void write_npy(const std::string& path, const std::vector<int64_t>& shape, const float* data);
// Reads '<f4' (and converts '<f8'); errors name the file and what was expected.
NpyArray read_npy(const std::string& path);
// An error naming `path` and the first NaN or infinite value's index.
void require_finite(const NpyArray& array, const std::string& path);

}  // namespace sfm
