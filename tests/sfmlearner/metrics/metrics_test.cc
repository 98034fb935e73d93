#include "sfmlearner/metrics/metrics.h"

#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <fstream>

#include "sfmlearner/core/error.h"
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
  // Predictions 3.7 x the scan (0 between its points): after median scaling
  // our depth is the scan's, so both must take the same colours.
  std::vector<float> scaled;
  std::vector<cv::Mat> gts;
  for (const auto& t : items) {
    gts.push_back(ground_truth(t, kitti::GtDepth::VeloX));
    const cv::Mat s = gts.back() * 3.7;
    scaled.insert(scaled.end(), s.ptr<float>(), s.ptr<float>() + s.total());
  }
  write_npy((dir / "scaled.npy").string(), {3, 375, 1242}, scaled.data());
  const std::string base = "eval-depth --kitti-dir " + kitti.string() + " --test-files " + list.string() +
                           " --predictions " + (dir / "scaled.npy").string() + " --pictures";
  const auto no_out = sfm::testing::run_cli(base);
  EXPECT_NE(no_out.exit_code, 0);
  EXPECT_NE(no_out.output.find("--pictures are written under --out"), std::string::npos) << no_out.output;
  const auto r = sfm::testing::run_cli(base + " --out " + (dir / "out").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;

  for (size_t i = 0; i < items.size(); ++i) {
    char name[64];
    std::snprintf(name, sizeof(name), "%04zu_%s.png", i, fs::path(items[i].image).stem().string().c_str());
    const cv::Mat panel = cv::imread((dir / "out/pictures" / name).string(), cv::IMREAD_COLOR);
    ASSERT_FALSE(panel.empty()) << name;
    ASSERT_EQ(panel.size(), cv::Size(1242, 3 * 375));
    const cv::Mat image = cv::imread(items[i].image, cv::IMREAD_COLOR);
    EXPECT_EQ(cv::norm(panel.rowRange(0, 375), image, cv::NORM_INF), 0.0) << "the top third is the test image";
    const cv::Mat ours = panel.rowRange(375, 750), scan = panel.rowRange(750, 1125);
    // Every scan point in our depth's row: magma of 255 * min(1, 3 m / depth).
    const cv::Mat& gt = gts[i];
    cv::Mat grey(gt.size(), CV_8UC1, cv::Scalar(0)), magma;
    for (int y = 0; y < gt.rows; ++y)
      for (int x = 0; x < gt.cols; ++x)
        if (gt.at<float>(y, x) > 0)
          grey.at<uint8_t>(y, x) = cv::saturate_cast<uint8_t>(255.0 * std::min(1.0, 3.0 / gt.at<float>(y, x)));
    cv::applyColorMap(grey, magma, cv::COLORMAP_MAGMA);
    int64_t points = 0, same = 0, lit = 0, dark_far = 0, far = 0;
    for (int y = 0; y < gt.rows; ++y)
      for (int x = 0; x < gt.cols; ++x) {
        if (gt.at<float>(y, x) > 0) {
          ++points;
          same += cv::norm(ours.at<cv::Vec3b>(y, x), magma.at<cv::Vec3b>(y, x), cv::NORM_INF) <= 2;
          lit += scan.at<cv::Vec3b>(y, x) != cv::Vec3b(0, 0, 0);
          continue;
        }
        // Two pixels from every scan point: no ground truth drawn there, and we predicted 0 there.
        const cv::Rect box = cv::Rect(x - 2, y - 2, 5, 5) & cv::Rect(0, 0, gt.cols, gt.rows);
        if (cv::countNonZero(gt(box) > 0) == 0) {
          ++far;
          dark_far += scan.at<cv::Vec3b>(y, x) == cv::Vec3b(0, 0, 0) && ours.at<cv::Vec3b>(y, x) == cv::Vec3b(0, 0, 0);
        }
      }
    EXPECT_GT(points, 10000);
    EXPECT_GT(same, points * 99 / 100) << name;
    EXPECT_EQ(lit, points) << name;
    EXPECT_GT(far, 100000);
    EXPECT_EQ(dark_far, far) << name;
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
