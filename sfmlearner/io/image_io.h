// The one image reader of every tool (training snippets, data preparation,
// evaluation, inference): a bad file gets an error naming it and what is
// wrong, instead of OpenCV's silent empty image or its grey fill of a
// truncated JPEG.
#pragma once

#include <opencv2/core.hpp>
#include <opencv2/videoio.hpp>

#include <filesystem>
#include <string>
#include <vector>

namespace sfm {

// An 8-bit colour image (BGR, as cv::imread). Errors name the file when it is
// missing, a folder, empty, not an image, truncated (a JPEG without its end
// marker, a PNG without its IEND chunk), 16-bit, or not colour (grey images
// are refused: every network here takes three channels). An alpha channel is
// dropped.
cv::Mat read_color_image(const std::string& path);

// As read_color_image, and the image must be `expected` (width x height);
// `what` says where that size comes from, e.g. "the drive's other frames".
cv::Mat read_color_image(const std::string& path, cv::Size expected, const std::string& what);

// Writes an image (any format cv::imwrite knows by the extension) under a
// temporary name, then renames it, so a stopped run leaves no half-written
// picture (nor a temporary one); an error names the file.
void write_image(const std::filesystem::path& path, const cv::Mat& image);

// Opens a video file with the backends that read files (FFmpeg, then
// GStreamer). cv::VideoCapture's default tries every backend, camera ones
// too: for a file it cannot read, its gphoto2 backend probes USB cameras.
bool open_video_file(cv::VideoCapture& capture, const std::string& path);

// The image files every tool reads: .png, .jpg, .jpeg, .bmp, .ppm, .tif and
// .tiff, in any case (a camera's IMG_0001.JPG is one).
bool is_image_file(const std::filesystem::path& path);

// The image files directly in `dir` (not its subfolders), sorted by name.
std::vector<std::string> list_images(const std::filesystem::path& dir);

}  // namespace sfm
