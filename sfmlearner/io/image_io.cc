#include "sfmlearner/io/image_io.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cctype>
#include <cstring>

#include <unistd.h>

#include "sfmlearner/core/error.h"
#include "sfmlearner/core/text_io.h"

namespace sfm {

namespace {

bool starts_with(const std::string& s, const char* magic, size_t n) {
  return s.size() >= n && std::memcmp(s.data(), magic, n) == 0;
}

// The end marker must be near the end: some cameras pad after it, a cut-off
// file has none (libjpeg would decode it, filling the rest with grey).
bool has_marker_near_end(const std::string& s, const char* marker, size_t n, size_t window) {
  const size_t from = s.size() > window ? s.size() - window : 0;
  return std::search(s.begin() + static_cast<std::ptrdiff_t>(from), s.end(), marker, marker + n) != s.end();
}

}  // namespace

cv::Mat read_color_image(const std::string& path) {
  const std::string bytes = read_text_file(path);  // missing, folder, unreadable
  if (bytes.empty()) fail(path, "empty file: expected an image");
  if (starts_with(bytes, "\xFF\xD8", 2) && !has_marker_near_end(bytes, "\xFF\xD9", 2, 4096)) {
    fail(path, "truncated JPEG (no end-of-image marker)");
  }
  if (starts_with(bytes, "\x89PNG", 4) && !has_marker_near_end(bytes, "IEND", 4, 64)) {
    fail(path, "truncated PNG (no IEND chunk)");
  }
  cv::Mat img;
  try {
    const cv::Mat buf(1, static_cast<int>(bytes.size()), CV_8U, const_cast<char*>(bytes.data()));
    img = cv::imdecode(buf, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    fail(path, "cannot decode the image: " + e.msg);
  }
  if (img.empty()) fail(path, "not a readable image (corrupt, or a format OpenCV cannot decode)");
  if (img.depth() != CV_8U) {
    fail(path, "expected an 8-bit image, got " + std::string(img.depth() == CV_16U ? "16-bit" : "another depth") +
                   " samples");
  }
  if (img.channels() == 4) {
    cv::Mat bgr;
    cv::cvtColor(img, bgr, cv::COLOR_BGRA2BGR);
    return bgr;
  }
  if (img.channels() != 3) {
    fail(path, "expected a colour image (3 channels), got " + std::to_string(img.channels()) + " channel" +
                   (img.channels() == 1 ? " (grey)" : "s"));
  }
  return img;
}

cv::Mat read_color_image(const std::string& path, cv::Size expected, const std::string& what) {
  cv::Mat img = read_color_image(path);
  if (img.size() != expected) {
    fail(path, "image is " + std::to_string(img.cols) + " x " + std::to_string(img.rows) + ", expected " +
                   std::to_string(expected.width) + " x " + std::to_string(expected.height) + " (" + what + ")");
  }
  return img;
}

bool open_video_file(cv::VideoCapture& capture, const std::string& path) {
  for (const int api : {cv::CAP_FFMPEG, cv::CAP_GSTREAMER}) {
    try {
      if (capture.open(path, api)) return true;
    } catch (const cv::Exception&) {
      // a backend that refuses the file; the next may take it
    }
  }
  return false;
}

bool is_image_file(const std::filesystem::path& path) {
  std::string e = path.extension().string();
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return std::tolower(c); });
  return e == ".png" || e == ".jpg" || e == ".jpeg" || e == ".bmp" || e == ".ppm" || e == ".tif" || e == ".tiff";
}

std::vector<std::string> list_images(const std::filesystem::path& dir) {
  std::vector<std::string> out;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    if (e.is_regular_file() && is_image_file(e.path())) out.push_back(e.path().string());
  }
  std::sort(out.begin(), out.end());
  return out;
}

void write_image(const std::filesystem::path& path, const cv::Mat& image) {
  const std::filesystem::path tmp =
      path.parent_path() / (path.stem().string() + ".tmp." + std::to_string(::getpid()) + path.extension().string());
  bool written = false;
  try {
    written = cv::imwrite(tmp.string(), image);
  } catch (const cv::Exception& e) {
    std::error_code ignored;
    std::filesystem::remove(tmp, ignored);
    fail(path.string(), std::string("cannot write the image: ") + e.what());
  }
  std::error_code ec;
  if (written) std::filesystem::rename(tmp, path, ec);
  if (!written || ec) {
    std::error_code ignored;
    std::filesystem::remove(tmp, ignored);
    fail(path.string(), "cannot write the image" + (ec ? ": " + ec.message() : std::string()));
  }
}

}  // namespace sfm
