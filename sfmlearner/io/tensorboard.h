// A TensorBoard event-file writer (scalars and PNG images), written directly:
// TFRecord framing (length, masked CRC-32C, payload, masked CRC-32C) around
// hand-encoded tensorflow.Event protocol buffers. No TensorFlow needed.
#pragma once

#include <cstdint>
#include <fstream>
#include <string>

#include <opencv2/core.hpp>

namespace sfm {

uint32_t crc32c(const void* data, size_t size);
uint32_t masked_crc32c(const void* data, size_t size);

class EventWriter {
 public:
  // Creates <dir>/events.out.tfevents.<unix time>.<host>.<pid> and writes the version record.
  explicit EventWriter(const std::string& dir);
  void add_scalar(const std::string& tag, float value, int64_t step);
  // image: 8-bit, 1 or 3 channels (BGR as OpenCV holds it), stored as PNG.
  void add_image(const std::string& tag, const cv::Mat& image, int64_t step);
  void flush();
  const std::string& path() const { return path_; }

 private:
  void write_record(const std::string& event);
  std::string path_;
  std::ofstream out_;
};

}  // namespace sfm
