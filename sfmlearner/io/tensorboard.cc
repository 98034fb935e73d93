#include "sfmlearner/io/tensorboard.h"

#include <opencv2/imgcodecs.hpp>

#include <array>
#include <chrono>
#include <cstring>
#include <filesystem>

#include <unistd.h>

#include "sfmlearner/core/error.h"

namespace sfm {

namespace {

std::array<uint32_t, 256> make_crc_table() {
  std::array<uint32_t, 256> t{};
  for (uint32_t i = 0; i < 256; ++i) {
    uint32_t c = i;
    for (int k = 0; k < 8; ++k) c = (c & 1) ? (c >> 1) ^ 0x82F63B78u : c >> 1;  // Castagnoli, reflected
    t[i] = c;
  }
  return t;
}

// Protocol-buffer wire format, just the parts an Event needs.
void put_varint(std::string& out, uint64_t v) {
  while (v >= 0x80) {
    out.push_back(static_cast<char>((v & 0x7F) | 0x80));
    v >>= 7;
  }
  out.push_back(static_cast<char>(v));
}
void put_key(std::string& out, int field, int wire) { put_varint(out, (static_cast<uint64_t>(field) << 3) | wire); }
void put_bytes(std::string& out, int field, const std::string& bytes) {
  put_key(out, field, 2);
  put_varint(out, bytes.size());
  out += bytes;
}
void put_double(std::string& out, int field, double v) {
  put_key(out, field, 1);
  char b[8];
  std::memcpy(b, &v, 8);
  out.append(b, 8);
}
void put_float(std::string& out, int field, float v) {
  put_key(out, field, 5);
  char b[4];
  std::memcpy(b, &v, 4);
  out.append(b, 4);
}
void put_int(std::string& out, int field, int64_t v) {
  put_key(out, field, 0);
  put_varint(out, static_cast<uint64_t>(v));
}

double now_seconds() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

// Event { wall_time = 1; step = 2; file_version = 3 | summary = 5 }
std::string event_with_summary(int64_t step, const std::string& summary) {
  std::string e;
  put_double(e, 1, now_seconds());
  put_int(e, 2, step);
  put_bytes(e, 5, summary);
  return e;
}

}  // namespace

uint32_t crc32c(const void* data, size_t size) {
  static const auto table = make_crc_table();
  uint32_t c = 0xFFFFFFFFu;
  const auto* p = static_cast<const uint8_t*>(data);
  for (size_t i = 0; i < size; ++i) c = table[(c ^ p[i]) & 0xFF] ^ (c >> 8);
  return c ^ 0xFFFFFFFFu;
}

uint32_t masked_crc32c(const void* data, size_t size) {
  const uint32_t c = crc32c(data, size);
  return ((c >> 15) | (c << 17)) + 0xa282ead8u;
}

EventWriter::EventWriter(const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  char host[256] = "localhost";
  ::gethostname(host, sizeof(host) - 1);
  path_ = (std::filesystem::path(dir) / ("events.out.tfevents." + std::to_string(static_cast<int64_t>(now_seconds())) +
                                         "." + host + "." + std::to_string(::getpid())))
              .string();
  out_.open(path_, std::ios::binary | std::ios::trunc);
  if (!out_) fail(path_, "cannot create TensorBoard event file");
  std::string e;
  put_double(e, 1, now_seconds());
  put_bytes(e, 3, "brain.Event:2");
  write_record(e);
  flush();
}

void EventWriter::write_record(const std::string& event) {
  const uint64_t len = event.size();
  char header[12];
  std::memcpy(header, &len, 8);
  const uint32_t len_crc = masked_crc32c(header, 8);
  std::memcpy(header + 8, &len_crc, 4);
  const uint32_t data_crc = masked_crc32c(event.data(), event.size());
  out_.write(header, 12);
  out_.write(event.data(), static_cast<std::streamsize>(event.size()));
  out_.write(reinterpret_cast<const char*>(&data_crc), 4);
  if (!out_) fail(path_, "write failed (disk full?)");
}

void EventWriter::add_scalar(const std::string& tag, float value, int64_t step) {
  // Summary { repeated Value value = 1 }; Value { tag = 1; simple_value = 2 }
  std::string v;
  put_bytes(v, 1, tag);
  put_float(v, 2, value);
  std::string summary;
  put_bytes(summary, 1, v);
  write_record(event_with_summary(step, summary));
}

void EventWriter::add_image(const std::string& tag, const cv::Mat& image, int64_t step) {
  std::vector<uchar> png;
  cv::imencode(".png", image, png);
  // Image { height = 1; width = 2; colorspace = 3; encoded_image_string = 4 }
  std::string img;
  put_int(img, 1, image.rows);
  put_int(img, 2, image.cols);
  put_int(img, 3, image.channels());
  put_bytes(img, 4, std::string(png.begin(), png.end()));
  std::string v;
  put_bytes(v, 1, tag);
  put_bytes(v, 4, img);  // Value.image
  std::string summary;
  put_bytes(summary, 1, v);
  write_record(event_with_summary(step, summary));
}

void EventWriter::flush() { out_.flush(); }

}  // namespace sfm
