// Make3D (Table 2): reading the laser .mat files, the crop, and eval-make3d
// and report through the command line.
#include <gtest/gtest.h>
#include <matio.h>

#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <fstream>
#include <nlohmann/json.hpp>

#include "sfmlearner/core/error.h"
#include "sfmlearner/core/text_io.h"
#include "sfmlearner/eval/make3d.h"
#include "sfmlearner/io/npy.h"
#include "tests/test_util.h"

namespace sfm::eval {
namespace {

namespace fs = std::filesystem;
using sfm::testing::run_cli;
using sfm::testing::TempDir;

// Writes Position3DGrid (rows x cols x channels, MATLAB column-major) whose
// channel 4 is depth(r, c); the other channels hold distinct junk.
void write_grid(const fs::path& path, int rows, int cols, int channels, const std::function<double(int, int)>& depth) {
  std::vector<double> data(static_cast<size_t>(rows) * cols * channels);
  for (int k = 0; k < channels; ++k)
    for (int c = 0; c < cols; ++c)
      for (int r = 0; r < rows; ++r)
        data[static_cast<size_t>(k) * rows * cols + static_cast<size_t>(c) * rows + r] = k == 3 ? depth(r, c) : -7.0 - k;
  mat_t* mat = Mat_CreateVer(path.c_str(), nullptr, MAT_FT_MAT5);
  ASSERT_NE(mat, nullptr);
  size_t dims[3] = {static_cast<size_t>(rows), static_cast<size_t>(cols), static_cast<size_t>(channels)};
  matvar_t* var = Mat_VarCreate("Position3DGrid", MAT_C_DOUBLE, MAT_T_DOUBLE, 3, dims, data.data(), 0);
  ASSERT_NE(var, nullptr);
  ASSERT_EQ(Mat_VarWrite(mat, var, MAT_COMPRESSION_NONE), 0);
  Mat_VarFree(var);
  Mat_Close(mat);
}

double laser(int r, int c) { return 2.0 + 0.5 * r + 0.1 * c; }  // 2 .. 59.4 m over 55 x 305

TEST(Make3d, ReadsChannelFourInMatlabOrder) {
  TempDir dir;
  write_grid(dir / "a.mat", 55, 305, 4, laser);
  const cv::Mat d = read_make3d_depth((dir / "a.mat").string());
  ASSERT_EQ(d.rows, 55);
  ASSERT_EQ(d.cols, 305);
  EXPECT_FLOAT_EQ(d.at<float>(0, 0), 2.0f);
  EXPECT_FLOAT_EQ(d.at<float>(54, 0), 2.0f + 27.0f);
  EXPECT_FLOAT_EQ(d.at<float>(3, 300), static_cast<float>(laser(3, 300)));
}

TEST(Make3d, MalformedFilesAreNamedWithWhatWasExpected) {
  TempDir dir;
  write_grid(dir / "three.mat", 55, 305, 3, laser);
  try {
    read_make3d_depth((dir / "three.mat").string());
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("three.mat"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("rows x cols x 4, got 55 x 305 x 3"), std::string::npos) << e.what();
  }
  std::ofstream(dir / "junk.mat") << "not a mat file";
  EXPECT_THROW(read_make3d_depth((dir / "junk.mat").string()), Error);
  EXPECT_THROW(read_make3d_depth((dir / "absent.mat").string()), Error);
}

TEST(Make3d, CentralCropKeepsThreeEighthsOfTheRows) {
  EXPECT_EQ(make3d_crop(2272, 1704), cv::Rect(0, 710, 1704, 852));
  EXPECT_EQ(make3d_crop(55, 305), cv::Rect(0, 17, 305, 21));
}

class Make3dCli : public ::testing::Test {
 protected:
  void SetUp() override {
    fs::create_directories(dir_ / "m3d" / "Test134");
    fs::create_directories(dir_ / "m3d" / "Gridlaserdata");
    for (const char* name : {"b-one", "a-two"}) {
      cv::imwrite((dir_ / "m3d" / "Test134" / (std::string("img-") + name + ".jpg")).string(),
                  cv::Mat(227, 170, CV_8UC3, cv::Scalar(90, 120, 150)));
      // Rows 30.. of the crop are beyond 70 m: they must not count.
      write_grid(dir_ / "m3d" / "Gridlaserdata" / (std::string("depth_sph_corr-") + name + ".mat"), 55, 305, 4,
                 [](int r, int c) { return r >= 30 ? 80.0 : laser(r, c); });
    }
  }
  TempDir dir_;
};

TEST_F(Make3dCli, PerfectUpToScaleScoresZeroAndAConstantScoresItsSpread) {
  // Predictions for the two cropped images (sorted by name: a-two, b-one),
  // at the crop's grid size: 3 x the truth (median scaling undoes it), and a
  // constant with garbage where the laser is beyond 70 m.
  const cv::Rect crop = make3d_crop(55, 305);
  std::vector<float> preds;
  std::vector<double> g;
  for (int img = 0; img < 2; ++img)
    for (int r = crop.y; r < crop.y + crop.height; ++r)
      for (int c = 0; c < 305; ++c) {
        const double t = r >= 30 ? 80.0 : laser(r, c);
        preds.push_back(img == 0 ? static_cast<float>(3 * t) : (r >= 30 ? 1e4f : 5.0f));
        if (img == 1 && t < 70) g.push_back(t);
      }
  write_npy((dir_ / "preds.npy").string(), {2, crop.height, 305}, preds.data());
  const auto r = run_cli("eval-make3d --make3d-dir " + (dir_ / "m3d").string() + " --predictions " +
                         (dir_ / "preds.npy").string() + " --out " + (dir_ / "out").string() + " --name mine");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  // The constant, median-scaled, is median(g) everywhere: abs_rel = mean |g - m| / g.
  std::vector<double> sorted = g;
  std::sort(sorted.begin(), sorted.end());
  const double m = sorted.size() % 2 ? sorted[sorted.size() / 2]
                                     : 0.5 * (sorted[sorted.size() / 2 - 1] + sorted[sorted.size() / 2]);
  double abs_rel = 0;
  for (double v : g) abs_rel += std::abs(v - m) / v;
  abs_rel /= static_cast<double>(g.size());
  const auto j = nlohmann::json::parse(read_text_file((dir_ / "out" / "summary.json").string()));
  EXPECT_EQ(j["images"], 2);
  EXPECT_EQ(j["table"], "make3d");
  EXPECT_NEAR(j["metrics"]["abs_rel"].get<double>(), abs_rel / 2, 1e-5);  // the mean of 0 and abs_rel
  EXPECT_EQ(j["metrics"].size(), 4u) << j["metrics"].dump();  // Table 2's four error metrics, no accuracies
  const std::string csv = read_text_file((dir_ / "out" / "per_image.csv").string());
  EXPECT_NE(csv.find("a-two,0.000000"), std::string::npos) << csv;

  // report puts the row into Table 2 next to the published ones.
  const auto rep = run_cli("report " + (dir_ / "out" / "summary.json").string());
  ASSERT_EQ(rep.exit_code, 0) << rep.output;
  EXPECT_NE(rep.output.find("| SfMLearner | published | 0.383 | 5.321 | 10.470 | 0.478 |"), std::string::npos)
      << rep.output;
  EXPECT_NE(rep.output.find("| mine | measured | "), std::string::npos) << rep.output;
}

TEST_F(Make3dCli, AMissingLaserFileIsNamed) {
  fs::remove(dir_ / "m3d" / "Gridlaserdata" / "depth_sph_corr-b-one.mat");
  const auto r = run_cli("eval-make3d --make3d-dir " + (dir_ / "m3d").string() + " --predictions x.npy");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("depth_sph_corr-b-one.mat"), std::string::npos) << r.output;
}

TEST(Report, RowsGoToTheirTablesAndColumns) {
  TempDir dir;
  std::ofstream(dir / "d80.json") << R"({"table":"depth","name":"run A","max_depth":80,"images":3,
    "metrics":{"abs_rel":0.5,"sq_rel":1,"rmse":2,"rmse_log":0.3,"a1":0.4,"a2":0.6,"a3":0.8},
    "baseline":{"abs_rel":0.9,"sq_rel":1,"rmse":2,"rmse_log":0.3,"a1":0.1,"a2":0.2,"a3":0.3}})";
  std::ofstream(dir / "d50.json") << R"({"table":"depth","name":"run B","max_depth":50,"images":3,
    "metrics":{"abs_rel":0.25,"sq_rel":1,"rmse":2,"rmse_log":0.3,"a1":0.4,"a2":0.6,"a3":0.8}})";
  std::ofstream(dir / "p10.json") << R"({"table":"pose","name":"run C","sequence":"10","seq_length":5,"snippets":9,
    "ate_mean":0.0123,"ate_std":0.004,"mean_odometry_mean":0.03,"mean_odometry_std":0.02})";
  const auto r = run_cli("report " + (dir / "d80.json").string() + " " + (dir / "d50.json").string() + " " +
                         (dir / "p10.json").string() + " --out " + (dir / "r.md").string() + " --latex " +
                         (dir / "r.tex").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string md = read_text_file((dir / "r.md").string());
  const auto cap50 = md.find("### cap 50 m"), table2 = md.find("## Table 2");
  ASSERT_NE(cap50, std::string::npos);
  const auto a = md.find("| run A | - | measured | 0.500"), b = md.find("| run B | - | measured | 0.250");
  EXPECT_LT(a, cap50);
  EXPECT_GT(b, cap50);
  EXPECT_LT(b, table2);
  EXPECT_NE(md.find("| train set mean (run A's data) | - | measured | 0.900"), std::string::npos) << md;
  EXPECT_NE(md.find("| SfMLearner | K | published | 0.208 | 1.768 | 6.856"), std::string::npos) << md;
  // Sequence 10 goes to the second column.
  EXPECT_NE(md.find("| run C | measured |  | 0.012 +- 0.004 |"), std::string::npos) << md;
  EXPECT_NE(read_text_file((dir / "r.tex").string()).find("$0.012 \\pm 0.004$"), std::string::npos);

  std::ofstream(dir / "bad.json") << R"({"table":"nonsense"})";
  const auto bad = run_cli("report " + (dir / "bad.json").string());
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_NE(bad.output.find("bad.json: unknown table \"nonsense\""), std::string::npos) << bad.output;
}

}  // namespace
}  // namespace sfm::eval
