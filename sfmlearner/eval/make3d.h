// Make3D evaluation (the paper's Table 2), following Godard et al.'s protocol
// as PROTOCOLS.md section 7 gives it: the model is applied without Make3D
// training to a central crop, errors only where the laser depth is < 70 m,
// median scaling, four metrics (abs_rel, sq_rel, rmse, rmse_log).
#pragma once

#include <opencv2/core.hpp>

#include <string>
#include <vector>

#include "sfmlearner/metrics/metrics.h"

namespace sfm::eval {

// The test set layout: DIR/Test134/img-NAME.jpg and
// DIR/Gridlaserdata/depth_sph_corr-NAME.mat (variable Position3DGrid,
// 55 x 305 x 4 doubles, channel 4 = depth in metres).
struct Make3dItem {
  std::string name, image, depth_mat;
};
// Every image of DIR/Test134 with its .mat, sorted by name; a missing .mat
// is an error naming it.
std::vector<Make3dItem> make3d_items(const std::string& dir);

// Position3DGrid(:,:,4) of a laser file as CV_32F [rows, cols] in MATLAB's
// row/column order; errors name the file and what was expected.
cv::Mat read_make3d_depth(const std::string& mat_path);

// The central crop of Godard et al.'s evaluation code: the middle
// 1 / (1.33333 * 2) = 37.5 % of the rows (852 of the 2272-row images, 21 of
// the 55-row laser grids), every column.
cv::Rect make3d_crop(int rows, int cols);

struct EvalMake3dOptions {
  std::string make3d_dir;
  std::string model;        // an exported depth.pt or a training checkpoint (the file tells which)
  std::string predictions;  // or an [N,h,w] .npy of depths for the cropped images, in make3d_items order
  std::string out_dir;      // per_image.csv, summary.md, summary.json
  std::string name = "ours";
  double max_depth = 70;
  double min_depth = 1e-3;
};

struct EvalMake3dResult {
  DepthMetrics mean;
  int64_t images = 0;
  std::string table_markdown;
};

EvalMake3dResult run_eval_make3d(const EvalMake3dOptions& options);

}  // namespace sfm::eval
