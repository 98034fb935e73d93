#include "sfmlearner/eval/make3d.h"

#include <matio.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>

#include "sfmlearner/core/error.h"
#include "sfmlearner/core/text_io.h"
#include "sfmlearner/deploy/predictor.h"
#include "sfmlearner/eval/eval_tools.h"
#include "sfmlearner/io/image_io.h"
#include "sfmlearner/io/npy.h"

namespace sfm::eval {

namespace fs = std::filesystem;

std::vector<Make3dItem> make3d_items(const std::string& dir) {
  const fs::path root(dir), images = root / "Test134", lasers = root / "Gridlaserdata";
  if (!fs::is_directory(images)) fail(images.string(), "Make3D test images folder not found (expected Test134/img-*.jpg)");
  std::vector<Make3dItem> items;
  std::vector<std::string> missing;
  for (const auto& e : fs::directory_iterator(images)) {
    const std::string file = e.path().filename().string();
    if (!e.is_regular_file() || file.rfind("img-", 0) != 0 || e.path().extension() != ".jpg") continue;
    Make3dItem it;
    it.name = e.path().stem().string().substr(4);
    it.image = e.path().string();
    it.depth_mat = (lasers / ("depth_sph_corr-" + it.name + ".mat")).string();
    if (!fs::exists(it.depth_mat)) missing.push_back(it.depth_mat);
    items.push_back(it);
  }
  if (items.empty()) fail(images.string(), "no img-*.jpg files");
  if (!missing.empty()) {
    std::string list;
    for (size_t i = 0; i < missing.size() && i < 3; ++i) list += (i ? ", " : " ") + missing[i];
    if (missing.size() > 3) list += ", ...";
    fail(lasers.string(), std::to_string(missing.size()) + " laser depth file(s) missing:" + list);
  }
  std::sort(items.begin(), items.end(), [](const Make3dItem& a, const Make3dItem& b) { return a.name < b.name; });
  return items;
}

cv::Mat read_make3d_depth(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) fail(path, "file not found");
  if (fs::is_directory(path, ec)) fail(path, "expected a file, found a folder");
  const auto file_bytes = fs::file_size(path, ec);
  if (file_bytes == 0) fail(path, "empty file: expected a MATLAB .mat file");
  std::unique_ptr<mat_t, int (*)(mat_t*)> mat(Mat_Open(path.c_str(), MAT_ACC_RDONLY), Mat_Close);
  if (!mat) fail(path, "not a MATLAB .mat file (libmatio cannot open it)");
  std::unique_ptr<matvar_t, void (*)(matvar_t*)> var(Mat_VarRead(mat.get(), "Position3DGrid"), Mat_VarFree);
  if (!var) fail(path, "no variable Position3DGrid (expected the Make3D laser grid, rows x cols x 4)");
  if (var->rank != 3 || var->dims[2] != 4) {
    std::string dims;
    for (int i = 0; i < var->rank; ++i) dims += (i ? " x " : "") + std::to_string(var->dims[i]);
    fail(path, "Position3DGrid must be rows x cols x 4, got " + dims);
  }
  if (var->isComplex || (var->class_type != MAT_C_DOUBLE && var->class_type != MAT_C_SINGLE) || !var->data) {
    fail(path, "Position3DGrid must hold real doubles or singles");
  }
  // libmatio fills what a cut-off file lacks with whatever it had: an
  // uncompressed grid must fit in the file (after the 128-byte header).
  if (var->compression == MAT_COMPRESSION_NONE && file_bytes < 128 + var->nbytes) {
    fail(path, "truncated: Position3DGrid needs " + std::to_string(var->nbytes) + " bytes, the file has " +
                   std::to_string(file_bytes));
  }
  const int rows = static_cast<int>(var->dims[0]), cols = static_cast<int>(var->dims[1]);
  cv::Mat depth(rows, cols, CV_32F);
  const size_t plane = static_cast<size_t>(rows) * cols;
  for (int c = 0; c < cols; ++c)
    for (int r = 0; r < rows; ++r) {
      const size_t i = 3 * plane + static_cast<size_t>(c) * rows + r;  // column-major, channel 4
      const double v = var->class_type == MAT_C_DOUBLE ? static_cast<const double*>(var->data)[i]
                                                       : static_cast<const float*>(var->data)[i];
      depth.at<float>(r, c) = static_cast<float>(v);
    }
  return depth;
}

cv::Rect make3d_crop(int rows, int cols) {
  const double keep = 1.0 / (1.33333 * 2);
  const int h = static_cast<int>(std::lround(rows * keep));
  return cv::Rect(0, (rows - h) / 2, cols, h);
}

EvalMake3dResult run_eval_make3d(const EvalMake3dOptions& o) {
  if (!o.out_dir.empty()) ensure_writable_folder(o.out_dir);
  if (o.model.empty() == o.predictions.empty()) {
    throw OptionError("eval-make3d: give exactly one of {model} (an exported model or a training checkpoint) or "
                      "{predictions}");
  }
  const auto items = make3d_items(o.make3d_dir);
  std::unique_ptr<DepthPredictor> model;
  NpyArray preds;
  if (!o.model.empty()) {
    model = std::make_unique<DepthPredictor>(o.model);
  } else {
    preds = read_npy(o.predictions);
    require_finite(preds, o.predictions);
    if (preds.shape.size() != 3 || preds.shape[0] != static_cast<int64_t>(items.size())) {
      fail(o.predictions, "expected [" + std::to_string(items.size()) + ",H,W] depths (one per Test134 image, sorted by name)");
    }
  }
  DepthEvalOptions protocol;
  protocol.min_depth = o.min_depth;
  protocol.max_depth = o.max_depth;
  protocol.eigen_crop = false;
  EvalMake3dResult r;
  std::string csv = "image,abs_rel,sq_rel,rmse,rmse_log,pixels,scale\n";
  DepthMetrics sum;
  for (size_t i = 0; i < items.size(); ++i) {
    const cv::Mat gt_full = read_make3d_depth(items[i].depth_mat);
    const cv::Mat gt = gt_full(make3d_crop(gt_full.rows, gt_full.cols)).clone();
    cv::Mat pred;
    if (model) {
      const cv::Mat img = read_color_image(items[i].image);
      pred = model->predict(img(make3d_crop(img.rows, img.cols)).clone());
    } else {
      const int h = static_cast<int>(preds.shape[1]), w = static_cast<int>(preds.shape[2]);
      pred = cv::Mat(h, w, CV_32F, preds.data.data() + i * static_cast<size_t>(h) * w).clone();
    }
    cv::Mat pred_gt;
    cv::resize(pred, pred_gt, gt.size(), 0, 0, cv::INTER_LINEAR);
    DepthMetrics m;
    if (!depth_metrics(gt, pred_gt, protocol, m)) continue;  // no laser depth below the cap
    char line[256];
    std::snprintf(line, sizeof(line), "%s,%.6f,%.6f,%.6f,%.6f,%lld,%.6f\n", items[i].name.c_str(), m.abs_rel, m.sq_rel,
                  m.rmse, m.rmse_log, static_cast<long long>(m.pixels), m.scale);
    csv += line;
    add_metrics(sum, m);
    ++r.images;
  }
  if (r.images == 0) fail(o.make3d_dir, "no image has laser depth below " + std::to_string(o.max_depth) + " m");
  divide_metrics(sum, static_cast<double>(r.images));
  r.mean = sum;
  char b[512];
  std::snprintf(b, sizeof(b),
                "| method | abs_rel | sq_rel | rmse | rmse_log |\n|---|---|---|---|---|\n| %s | %.3f | %.3f | %.3f | %.3f |\n",
                o.name.c_str(), r.mean.abs_rel, r.mean.sq_rel, r.mean.rmse, r.mean.rmse_log);
  r.table_markdown = b;
  if (!o.out_dir.empty()) {
    fs::create_directories(o.out_dir);
    const fs::path out(o.out_dir);
    write_file_atomic((out / "per_image.csv").string(), csv);
    write_file_atomic((out / "summary.md").string(), r.table_markdown);
    // Table 2 reports the four error metrics alone.
    auto metrics = depth_metrics_json(r.mean);
    for (const char* k : {"a1", "a2", "a3", "range"}) metrics.erase(k);
    nlohmann::json j{{"table", "make3d"}, {"name", o.name}, {"images", r.images}, {"max_depth", o.max_depth},
                     {"metrics", metrics}};
    write_file_atomic((out / "summary.json").string(), j.dump(2) + "\n");
  }
  return r;
}

}  // namespace sfm::eval
