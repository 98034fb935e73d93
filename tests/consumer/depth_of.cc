// The README's worked example: depth of one image with an exported model.
#include <sfmlearner/deploy/predictor.h>

#include <opencv2/imgcodecs.hpp>

#include <cstdio>

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: depth_of depth.pt image.png\n");
    return 2;
  }
  sfm::DepthPredictor predictor(argv[1]);  // depth.pt from `sfmlearner export`, or a checkpoint
  const cv::Mat image = cv::imread(argv[2], cv::IMREAD_COLOR);
  if (image.empty()) {
    std::fprintf(stderr, "cannot read %s\n", argv[2]);
    return 1;
  }
  const cv::Mat depth = predictor.predict(image);  // CV_32F, the image's size, up to scale
  double lo = 0, hi = 0;
  cv::minMaxLoc(depth, &lo, &hi);
  std::printf("depth %dx%d min %.4f max %.4f centre %.4f\n", depth.cols, depth.rows, lo, hi,
              depth.at<float>(depth.rows / 2, depth.cols / 2));
  return 0;
}
