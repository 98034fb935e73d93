#include "sfmlearner/metrics/metrics.h"

#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <fstream>
#include <sstream>

#include "sfmlearner/core/error.h"
#include "sfmlearner/core/text_io.h"
#include "sfmlearner/eval/eval_tools.h"
#include "sfmlearner/io/npy.h"
#include "tests/test_util.h"

namespace sfm::eval {
namespace {

namespace fs = std::filesystem;
using sfm::testing::TempDir;

fs::path drive13_list(const TempDir& dir) {
  std::ifstream in(sfm::testing::shared_data() / "splits/eigen/test_files.txt");
  std::ofstream out(dir / "test13.txt");
  std::string line;
  int n = 0;
  while (std::getline(in, line))
    if (line.find("drive_0013_sync") != std::string::npos) out << line << "\n", ++n;
  EXPECT_EQ(n, 25);
  return dir / "test13.txt";
}

// Godard et al.'s blend: the mirrored image's prediction alone at the left
// 5 % of the columns, ours alone at the right 5 %, the mean from 10 % to 90 %.
TEST(PostProcess, BlendsTheMirroredPredictionAsGodardEtAl) {
  torch::manual_seed(0);
  const int64_t w = 41;
  const auto d = torch::rand({1, 1, 3, w}) + 0.5, m = torch::rand({1, 1, 3, w}) + 0.5;
  const auto back = m.flip({-1});
  const auto pp = post_process_disparity(d, m);
  ASSERT_EQ(pp.sizes(), d.sizes());
  EXPECT_TRUE(torch::allclose(pp.select(3, 0), back.select(3, 0)));   // x = 0: the mirrored prediction
  EXPECT_TRUE(torch::allclose(pp.select(3, 1), back.select(3, 1)));   // x = 0.025 < 0.05
  EXPECT_TRUE(torch::allclose(pp.select(3, w - 1), d.select(3, w - 1)));
  for (int64_t x = 5; x <= w - 6; ++x)  // x / (w - 1) in [0.1, 0.9]
    EXPECT_TRUE(torch::allclose(pp.select(3, x), 0.5 * (d.select(3, x) + back.select(3, x)))) << x;
  // Mirror symmetry: the mirrored image's post-processed disparity is ours mirrored.
  EXPECT_TRUE(torch::allclose(post_process_disparity(m, d), pp.flip({-1}), 1e-6, 1e-6));
  // A network that is already mirror-equivariant is left as it is.
  EXPECT_TRUE(torch::allclose(post_process_disparity(d, d.flip({-1})), d, 1e-6, 1e-6));
}

TEST(EigenCrop, BoxFor375x1242) {
  const auto c = eigen_crop(375, 1242);
  EXPECT_EQ(c.y, 153);
  EXPECT_EQ(c.y + c.height, 371);
  EXPECT_EQ(c.x, 44);
  EXPECT_EQ(c.x + c.width, 1197);
}

TEST(DepthRange, SlopeOfLogPredictedOnLogTrueDepth) {
  // A scene of depths 2..60 m; predictions g^k * c have range k whatever c is.
  cv::Mat gt(375, 1242, CV_32F);
  for (int y = 0; y < gt.rows; ++y)
    for (int x = 0; x < gt.cols; ++x) gt.at<float>(y, x) = 2.0f + 58.0f * static_cast<float>((x * 7 + y * 13) % 101) / 100;
  DepthMetrics m;
  cv::Mat pred;
  cv::pow(gt, 0.5, pred);
  ASSERT_TRUE(depth_metrics(gt, pred * 3.0, DepthEvalOptions{}, m));
  EXPECT_NEAR(m.range, 0.5, 1e-4);
  ASSERT_TRUE(depth_metrics(gt, gt * 0.01, DepthEvalOptions{}, m));
  EXPECT_NEAR(m.range, 1.0, 1e-4);
  EXPECT_NEAR(m.abs_rel, 0.0, 1e-5);
  ASSERT_TRUE(depth_metrics(gt, cv::Mat(gt.size(), CV_32F, cv::Scalar(7.0)), DepthEvalOptions{}, m));
  EXPECT_NEAR(m.range, 0.0, 1e-9);
  // Averaged over images like the other metrics.
  DepthMetrics a, b, sum;
  a.range = 0.2, b.range = 0.6;
  add_metrics(sum, a);
  add_metrics(sum, b);
  divide_metrics(sum, 2);
  EXPECT_NEAR(sum.range, 0.4, 1e-12);
}

// The protocol written out again, independently, for the noise test.
double reference_abs_rel(const cv::Mat& gt, const cv::Mat& pred, double cap) {
  std::vector<double> g, p;
  for (int y = 153; y < 371; ++y)
    for (int x = 44; x < 1197; ++x)
      if (gt.at<float>(y, x) > 1e-3 && gt.at<float>(y, x) < cap) g.push_back(gt.at<float>(y, x)), p.push_back(pred.at<float>(y, x));
  auto med = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
  };
  const double s = med(g) / med(p);
  double sum = 0;
  for (size_t i = 0; i < g.size(); ++i) sum += std::abs(g[i] - std::clamp(p[i] * s, 1e-3, cap)) / g[i];
  return sum / g.size();
}

TEST(EvalDepth, RealDriveGroundTruthScaledPredictionsAndNoise) {
  SFM_REQUIRE_SHARED_DATA();
  TempDir dir;
  const auto list = drive13_list(dir);
  const auto items = read_test_files((sfm::testing::shared_data() / "kitti_raw").string(), list.string(), false, nullptr);
  ASSERT_EQ(items.size(), 25u);
  std::vector<float> scaled, noisy;
  double expected = 0;
  int64_t pixels80 = 0, pixels50 = 0, between = 0;
  for (size_t i = 0; i < items.size(); ++i) {
    const cv::Mat gt = ground_truth(items[i], kitti::GtDepth::VeloX);
    ASSERT_EQ(gt.size(), cv::Size(1242, 375));
    cv::Mat s = gt * 3.7, n = gt.clone();
    for (int y = 0; y < n.rows; ++y)
      for (int x = 0; x < n.cols; ++x) n.at<float>(y, x) *= ((x + 3 * y) % 3 == 0) ? 1.2f : 0.9f;
    expected += reference_abs_rel(gt, n, 80) / items.size();
    scaled.insert(scaled.end(), s.ptr<float>(), s.ptr<float>() + s.total());
    noisy.insert(noisy.end(), n.ptr<float>(), n.ptr<float>() + n.total());
    DepthMetrics m80, m50;
    DepthEvalOptions o80, o50;
    o50.max_depth = 50;
    ASSERT_TRUE(depth_metrics(gt, s, o80, m80));
    ASSERT_TRUE(depth_metrics(gt, s, o50, m50));
    pixels80 += m80.pixels;
    pixels50 += m50.pixels;
    const cv::Mat crop = gt(eigen_crop(375, 1242));
    between += cv::countNonZero((crop >= 50) & (crop < 80));
  }
  // Cap 50 removes exactly the points in [50, 80).
  EXPECT_EQ(pixels80 - pixels50, between);
  EXPECT_GT(between, 100);
  write_npy((dir / "scaled.npy").string(), {25, 375, 1242}, scaled.data());
  write_npy((dir / "noisy.npy").string(), {25, 375, 1242}, noisy.data());
  // Through the command line, as a user scores someone's predictions.
  const std::string base = "eval-depth --kitti-dir " + (sfm::testing::shared_data() / "kitti_raw").string() +
                           " --test-files " + list.string();
  const auto r = sfm::testing::run_cli(base + " --predictions " + (dir / "scaled.npy").string() + " --out " +
                                       (dir / "out").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("| ours (cap 80 m) | 0.000 | 0.000 | 0.000 | 0.000 | 1.000 | 1.000 | 1.000 |"),
            std::string::npos)
      << r.output;
  EXPECT_TRUE(fs::exists(dir / "out/per_image.csv"));
  EXPECT_TRUE(fs::exists(dir / "out/summary.tex"));
  EvalDepthOptions o;
  o.kitti_dir = (sfm::testing::shared_data() / "kitti_raw").string();
  o.test_files = list.string();
  o.predictions = (dir / "noisy.npy").string();
  const auto res = run_eval_depth(o);
  EXPECT_NEAR(res.mean.abs_rel, expected, 1e-6);
  EXPECT_GT(res.mean.abs_rel, 0.05);
}

// magma of 255 * min(1, 3 m / depth), eval-depth --pictures' colour for a depth.
cv::Vec3b picture_colour(double depth) {
  cv::Mat grey(1, 1, CV_8UC1, cv::Scalar(cv::saturate_cast<uint8_t>(255.0 * std::min(1.0, 3.0 / depth)))), colour;
  cv::applyColorMap(grey, colour, cv::COLORMAP_MAGMA);
  return colour.at<cv::Vec3b>(0, 0);
}

TEST(EvalDepth, PicturesShowTheImageOurDepthAndTheScanInOneColourScale) {
  SFM_REQUIRE_SHARED_DATA();
  TempDir dir;
  const auto kitti = sfm::testing::shared_data() / "kitti_raw";
  const fs::path list = dir / "three.txt";
  {
    std::ifstream in(drive13_list(dir));
    std::ofstream out(list);
    std::string line;
    for (int i = 0; i < 3 && std::getline(in, line); ++i) out << line << "\n";
  }
  const auto items = read_test_files(kitti.string(), list.string(), false, nullptr);
  ASSERT_EQ(items.size(), 3u);
  // A constant 1000 m everywhere: median scaling brings it to the scan's
  // median, so our row must be one colour, that depth's, whatever the scan's.
  std::vector<float> constant(3 * 375 * 1242, 1000.0f);
  write_npy((dir / "constant.npy").string(), {3, 375, 1242}, constant.data());
  const std::string base = "eval-depth --kitti-dir " + kitti.string() + " --test-files " + list.string() +
                           " --predictions " + (dir / "constant.npy").string() + " --pictures";
  const auto no_out = sfm::testing::run_cli(base);
  EXPECT_NE(no_out.exit_code, 0);
  EXPECT_NE(no_out.output.find("--pictures are written under --out"), std::string::npos) << no_out.output;
  const auto r = sfm::testing::run_cli(base + " --out " + (dir / "out").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::istringstream csv(read_text_file((dir / "out/per_image.csv").string()));
  std::string row;
  std::getline(csv, row);  // header

  for (size_t i = 0; i < items.size(); ++i) {
    ASSERT_TRUE(std::getline(csv, row));
    const double scale = std::stod(row.substr(row.rfind(',', row.rfind(',') - 1) + 1));
    char name[64];
    std::snprintf(name, sizeof(name), "%04zu_%s.png", i + 1, fs::path(items[i].image).stem().string().c_str());
    const cv::Mat panel = cv::imread((dir / "out/pictures" / name).string(), cv::IMREAD_COLOR);
    ASSERT_FALSE(panel.empty()) << name;
    ASSERT_EQ(panel.size(), cv::Size(1242, 3 * 375));
    const cv::Mat image = cv::imread(items[i].image, cv::IMREAD_COLOR);
    EXPECT_EQ(cv::norm(panel.rowRange(0, 375), image, cv::NORM_INF), 0.0) << "the top third is the test image";
    const cv::Mat ours = panel.rowRange(375, 750), scan = panel.rowRange(750, 1125);
    const cv::Vec3b our_colour = picture_colour(1000.0 * scale);
    EXPECT_LT(1000.0 * scale, 40.0);  // scaled: unscaled, 1000 m would be magma's darkest
    EXPECT_LE(cv::norm(ours, cv::Mat(ours.size(), CV_8UC3, cv::Scalar(our_colour)), cv::NORM_INF), 3.0) << name;
    // The scan row: each point a 3 x 3 dot in its depth's colour, the nearest
    // depth where dots overlap, black where no point is within one pixel.
    const cv::Mat gt = ground_truth(items[i], kitti::GtDepth::VeloX);
    cv::Mat grey(gt.size(), CV_8UC1, cv::Scalar(0)), dot(gt.size(), CV_8UC1, cv::Scalar(0));
    for (int y = 0; y < gt.rows; ++y)
      for (int x = 0; x < gt.cols; ++x) {
        const float d = gt.at<float>(y, x);
        if (d <= 0) continue;
        const uint8_t g = cv::saturate_cast<uint8_t>(255.0 * std::min(1.0, 3.0 / d));  // nearer: brighter
        for (int v = std::max(0, y - 1); v <= std::min(gt.rows - 1, y + 1); ++v)
          for (int u = std::max(0, x - 1); u <= std::min(gt.cols - 1, x + 1); ++u) {
            grey.at<uint8_t>(v, u) = std::max(grey.at<uint8_t>(v, u), g);
            dot.at<uint8_t>(v, u) = 255;
          }
      }
    cv::Mat expected, diff, lit;
    cv::applyColorMap(grey, expected, cv::COLORMAP_MAGMA);
    cv::absdiff(scan, expected, diff);
    std::vector<cv::Mat> d3, s3;
    cv::split(diff, d3);
    cv::split(scan, s3);
    const cv::Mat worst = cv::max(d3[0], cv::Mat(cv::max(d3[1], d3[2])));
    const cv::Mat wrong = (worst > 3) & dot;
    lit = (s3[0] | s3[1] | s3[2]) > 0;
    const int64_t dotted = cv::countNonZero(dot), right = dotted - cv::countNonZero(wrong);
    const int64_t black = cv::countNonZero(dot == 0), dark = black - cv::countNonZero(lit & (dot == 0));
    EXPECT_GT(dotted, 30000);
    EXPECT_GT(right, dotted * 99 / 100) << name;
    EXPECT_GT(black, 100000);
    EXPECT_EQ(dark, black) << name;
  }
}

TEST(EvalDepth, MissingFilesAreListedOrSkipped) {
  SFM_REQUIRE_SHARED_DATA();
  TempDir dir;
  const auto list = drive13_list(dir);
  std::ofstream(list, std::ios::app) << "2011_09_26/2011_09_26_drive_0099_sync/image_02/data/0000000001.png\n";
  try {
    read_test_files((sfm::testing::shared_data() / "kitti_raw").string(), list.string(), false, nullptr);
    FAIL();
  } catch (const Error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("1 of 26 test images"), std::string::npos) << msg;
    EXPECT_NE(msg.find("drive_0099_sync"), std::string::npos) << msg;
  }
  int64_t missing = 0;
  EXPECT_EQ(read_test_files((sfm::testing::shared_data() / "kitti_raw").string(), list.string(), true, &missing).size(),
            25u);
  EXPECT_EQ(missing, 1);
  std::ofstream(dir / "bad.txt") << "not/a/path.png\n";
  EXPECT_THROW(read_test_files("/", (dir / "bad.txt").string(), false, nullptr), Error);
}

TEST(Ate, ZeroForAnyScaleAndAHandComputedPerturbation) {
  std::vector<Eigen::Vector3d> g{{0, 0, 0}, {1, 0, 0}, {2, 0, 0}, {3, 0, 0}, {4, 0, 0}};
  std::vector<Eigen::Vector3d> p;
  for (const auto& x : g) p.push_back(x * 0.37 + Eigen::Vector3d(5, 5, 5));  // shifted and scaled
  EXPECT_NEAR(snippet_ate(g, p), 0.0, 1e-12);
  auto q = g;
  q[4] = Eigen::Vector3d(4, 1, 0);
  // s = 30/31; sum of squared residuals = 14/961 + 916/961 = 930/961.
  EXPECT_NEAR(snippet_ate(g, q), std::sqrt(930.0 / 961.0) / 5, 1e-12);
}

TEST(EvalPose, Sequence09GroundTruthAgainstItselfAndTheMeanOdometryBaseline) {
  const auto odom = sfm::testing::shared_data() / "kitti_odometry";
  if (!fs::exists(odom / "poses/09.txt")) GTEST_SKIP() << "no KITTI odometry poses in ../shared/data";
  TempDir dir;
  for (const char* seq : {"09", "10"}) {
    EvalPoseOptions o;
    o.odometry_dir = odom.string();
    o.sequence = seq;
    o.write_gt_snippets = (dir / ("gt" + std::string(seq))).string();
    const auto g = run_eval_pose(o);  // only writes the ground-truth snippets
    EXPECT_EQ(g.snippets, std::string(seq) == "09" ? 1591 - 4 : 1201 - 4);
    o.predictions = o.write_gt_snippets;
    o.write_gt_snippets.clear();
    o.out_dir = (dir / ("out" + std::string(seq))).string();
    const auto r = run_eval_pose(o);
    EXPECT_LT(r.ate.mean, 2e-6) << seq;  // TUM files hold 6 decimals
    EXPECT_LT(r.odometry.t_err_percent, 0.01) << seq;
    std::printf("sequence %s: mean-odometry baseline ATE %.4f +- %.4f over %lld snippets (paper: %s)\n", seq,
                r.mean_odometry.mean, r.mean_odometry.std, static_cast<long long>(r.mean_odometry.count),
                std::string(seq) == "09" ? "0.032 +- 0.026" : "0.028 +- 0.023");
    EXPECT_GT(r.mean_odometry.mean, 0.01);
    EXPECT_LT(r.mean_odometry.mean, 0.06);
  }
  // Through the command line.
  const auto cli = sfm::testing::run_cli("eval-pose --odometry-dir " + odom.string() + " --sequence 09 --predictions " +
                                         (dir / "gt09").string());
  ASSERT_EQ(cli.exit_code, 0) << cli.output;
  EXPECT_NE(cli.output.find("| ours | 0.0000 +- 0.0000 | 1587 |"), std::string::npos) << cli.output;
  EXPECT_NE(cli.output.find("mean odometry"), std::string::npos);
}

TEST(OdometryErrors, ZeroForAScaledCopyAndPositiveForDrift) {
  std::vector<Eigen::Matrix4d> gt, scaled, drift;
  for (int i = 0; i < 400; ++i) {
    Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
    T.topLeftCorner<3, 3>() = Eigen::AngleAxisd(0.002 * i, Eigen::Vector3d::UnitY()).toRotationMatrix();
    T.topRightCorner<3, 1>() = Eigen::Vector3d(0.01 * i * i / 100.0, 0, 1.5 * i);
    gt.push_back(T);
    Eigen::Matrix4d S = T;
    S.topRightCorner<3, 1>() *= 0.25;
    scaled.push_back(S);
    Eigen::Matrix4d D = T;
    D.topLeftCorner<3, 3>() = Eigen::AngleAxisd(0.0025 * i, Eigen::Vector3d::UnitY()).toRotationMatrix();
    drift.push_back(D);
  }
  const auto e = odometry_errors(gt, scaled);
  EXPECT_NEAR(e.scale, 4.0, 1e-9);
  EXPECT_LT(e.t_err_percent, 1e-6);
  EXPECT_LT(e.ate_rmse, 1e-6);
  EXPECT_GT(e.segments, 50);
  const auto d = odometry_errors(gt, drift);
  EXPECT_GT(d.r_err_deg_per_100m, 0.5);
}

}  // namespace
}  // namespace sfm::eval
