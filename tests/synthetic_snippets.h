// Writes a small prepared dataset (the reference format) for tests that must
// not depend on ../shared: a textured panorama seen by a camera sliding
// sideways, so consecutive frames are shifted copies.
#pragma once

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <filesystem>
#include <fstream>
#include <random>
#include <string>

namespace sfm::testing {

inline void write_synthetic_snippets(const std::filesystem::path& root, int snippets, int seq_length, int height,
                                     int width, double val_fraction = 0.2, unsigned seed = 1) {
  namespace fs = std::filesystem;
  const fs::path dir = root / "seq_00";
  fs::create_directories(dir);
  std::mt19937 rng(seed);
  // A smooth random panorama (blurred noise), colour.
  cv::Mat noise(height, width * 3 + snippets * 4 + seq_length * 4, CV_8UC3);
  cv::randu(noise, cv::Scalar::all(0), cv::Scalar::all(255));
  cv::Mat pano;
  cv::GaussianBlur(noise, pano, cv::Size(0, 0), 1.5);
  std::ofstream train(root / "train.txt"), val(root / "val.txt");
  std::uniform_real_distribution<double> uni(0, 1);
  for (int s = 0; s < snippets; ++s) {
    cv::Mat wide(height, width * seq_length, CV_8UC3);
    for (int f = 0; f < seq_length; ++f) {
      pano(cv::Rect(s * 4 + f * 4, 0, width, height)).copyTo(wide(cv::Rect(f * width, 0, width, height)));
    }
    char id[32];
    std::snprintf(id, sizeof(id), "%010d", s);
    cv::imwrite((dir / (std::string(id) + ".jpg")).string(), wide);
    std::ofstream(dir / (std::string(id) + "_cam.txt"))
        << width * 0.6 << ",0.," << width / 2.0 << ",0.," << width * 0.6 << "," << height / 2.0 << ",0.,0.,1.\n";
    (uni(rng) < val_fraction ? val : train) << "seq_00 " << id << "\n";
  }
}

}  // namespace sfm::testing
