#include "sfmlearner/metrics/metrics.h"

#include <opencv2/imgcodecs.hpp>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>

#include "sfmlearner/core/error.h"
#include "sfmlearner/core/text_io.h"
#include "sfmlearner/io/image_io.h"

namespace sfm::eval {

namespace fs = std::filesystem;

cv::Rect eigen_crop(int h, int w) {
  const int r0 = static_cast<int>(0.40810811 * h), r1 = static_cast<int>(0.99189189 * h);
  const int c0 = static_cast<int>(0.03594771 * w), c1 = static_cast<int>(0.96405229 * w);
  return cv::Rect(c0, r0, c1 - c0, r1 - r0);
}

namespace {
// NumPy's median: the mean of the two middle values for an even count.
double median(std::vector<double> v) {
  const size_t n = v.size();
  std::nth_element(v.begin(), v.begin() + n / 2, v.end());
  const double hi = v[n / 2];
  if (n % 2) return hi;
  return 0.5 * (hi + *std::max_element(v.begin(), v.begin() + n / 2));
}
}  // namespace

void add_metrics(DepthMetrics& sum, const DepthMetrics& m) {
  sum.abs_rel += m.abs_rel, sum.sq_rel += m.sq_rel, sum.rmse += m.rmse, sum.rmse_log += m.rmse_log;
  sum.a1 += m.a1, sum.a2 += m.a2, sum.a3 += m.a3, sum.pixels += m.pixels, sum.range += m.range;
}

void divide_metrics(DepthMetrics& m, double n) {
  m.abs_rel /= n, m.sq_rel /= n, m.rmse /= n, m.rmse_log /= n, m.a1 /= n, m.a2 /= n, m.a3 /= n, m.range /= n;
}

namespace {
// The depth range: least-squares slope of log p on log g (scale-free), p floored at `floor`.
double log_log_slope(const std::vector<double>& g, const std::vector<double>& p, double floor) {
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  for (size_t i = 0; i < g.size(); ++i) {
    const double x = std::log(g[i]), y = std::log(std::max(p[i], floor));
    sx += x, sy += y, sxx += x * x, sxy += x * y;
  }
  const double n = static_cast<double>(g.size()), var = n * sxx - sx * sx;
  return var > 0 ? (n * sxy - sx * sy) / var : 0.0;
}
}  // namespace

bool depth_metrics(const cv::Mat& gt, const cv::Mat& pred_in, const DepthEvalOptions& o, DepthMetrics& m) {
  if (gt.size() != pred_in.size()) throw Error("depth_metrics: prediction and ground truth differ in size");
  const cv::Rect crop = o.eigen_crop ? eigen_crop(gt.rows, gt.cols) : cv::Rect(0, 0, gt.cols, gt.rows);
  std::vector<double> g, p;
  for (int y = crop.y; y < crop.y + crop.height; ++y) {
    const float* gr = gt.ptr<float>(y);
    const float* pr = pred_in.ptr<float>(y);
    for (int x = crop.x; x < crop.x + crop.width; ++x) {
      if (gr[x] > o.min_depth && gr[x] < o.max_depth) {
        g.push_back(gr[x]);
        p.push_back(pr[x]);
      }
    }
  }
  if (g.empty()) return false;
  m.range = log_log_slope(g, p, o.min_depth);
  auto clamp = [&](std::vector<double>& v) {
    for (auto& x : v) x = std::clamp(x, o.min_depth, o.max_depth);
  };
  if (o.clamp_before_scale) clamp(p);
  m.scale = o.median_scaling ? median(g) / median(p) : 1.0;
  for (auto& x : p) x *= m.scale;
  if (!o.clamp_before_scale) clamp(p);
  double abs_rel = 0, sq_rel = 0, se = 0, sle = 0, a1 = 0, a2 = 0, a3 = 0;
  for (size_t i = 0; i < g.size(); ++i) {
    const double d = g[i] - p[i];
    abs_rel += std::abs(d) / g[i];
    sq_rel += d * d / g[i];
    se += d * d;
    const double l = std::log(g[i]) - std::log(p[i]);
    sle += l * l;
    const double r = std::max(g[i] / p[i], p[i] / g[i]);
    a1 += r < 1.25;
    a2 += r < 1.25 * 1.25;
    a3 += r < 1.25 * 1.25 * 1.25;
  }
  const double n = static_cast<double>(g.size());
  m.abs_rel = abs_rel / n;
  m.sq_rel = sq_rel / n;
  m.rmse = std::sqrt(se / n);
  m.rmse_log = std::sqrt(sle / n);
  m.a1 = a1 / n;
  m.a2 = a2 / n;
  m.a3 = a3 / n;
  m.pixels = static_cast<int64_t>(g.size());
  return true;
}

std::vector<TestImage> parse_test_files(const std::string& kitti_dir, const std::string& list) {
  std::vector<TestImage> out;
  for_each_line(list, [&](int n, const std::vector<std::string>& toks, const std::string&) {
    const fs::path rel(toks[0]);
    // date/drive/image_0X/data/frame.png, X a camera 0..3
    auto it = rel.begin();
    std::vector<std::string> parts(it, rel.end());
    if (parts.size() != 5 || parts[2].size() != 8 || parts[2].rfind("image_0", 0) != 0 || parts[2][7] < '0' ||
        parts[2][7] > '3' || parts[3] != "data") {
      fail(list, n, "expected 'date/drive/image_0X/data/frame.png' (X: camera 0-3), got '" + toks[0] + "'");
    }
    TestImage t;
    t.line = toks[0];
    t.list_line = n;
    t.image = (fs::path(kitti_dir) / rel).string();
    if (!fs::exists(t.image) && fs::exists(fs::path(t.image).replace_extension(".jpg"))) {
      t.image = fs::path(t.image).replace_extension(".jpg").string();
    }
    t.date_dir = (fs::path(kitti_dir) / parts[0]).string();
    t.cam = parts[2][7] - '0';
    t.velodyne = (fs::path(kitti_dir) / parts[0] / parts[1] / "velodyne_points/data" /
                  (fs::path(parts[4]).stem().string() + ".bin"))
                     .string();
    out.push_back(t);
  });
  return out;
}

std::vector<TestImage> read_test_files(const std::string& kitti_dir, const std::string& list, bool skip_missing,
                                       int64_t* missing) {
  std::vector<TestImage> out;
  std::vector<std::string> absent;
  for (auto& t : parse_test_files(kitti_dir, list)) {
    if (!fs::exists(t.image) || !fs::exists(t.velodyne)) {
      absent.push_back((fs::exists(t.image) ? t.velodyne : t.image) + " (line " + std::to_string(t.list_line) + ")");
      continue;
    }
    out.push_back(std::move(t));
  }
  if (missing) *missing = static_cast<int64_t>(absent.size());
  if (!absent.empty() && !skip_missing) {
    std::string msg = std::to_string(absent.size()) + " of " + std::to_string(absent.size() + out.size()) +
                      " test images or their velodyne scans are missing:";
    for (size_t i = 0; i < absent.size() && i < 3; ++i) msg += (i ? ", " : " ") + absent[i];
    if (absent.size() > 3) msg += ", ...";
    msg += " ({skip_missing} evaluates the others)";
    throw OptionError(list + ": " + msg);
  }
  if (out.empty()) fail(list, "no test image of this list is present under " + kitti_dir);
  return out;
}

cv::Mat ground_truth(const TestImage& t, kitti::GtDepth mode) {
  const auto calib = kitti::read_drive_calib(t.date_dir);
  const cv::Mat img = read_color_image(t.image);
  return kitti::velodyne_depth_map(kitti::read_velodyne(t.velodyne), calib, t.cam, img.rows, img.cols, mode);
}

std::string metrics_header_markdown() {
  return "| method | abs_rel | sq_rel | rmse | rmse_log | a1 | a2 | a3 |\n|---|---|---|---|---|---|---|---|\n";
}

std::string metrics_row_markdown(const std::string& name, const DepthMetrics& m) {
  char b[256];
  std::snprintf(b, sizeof(b), "| %s | %.3f | %.3f | %.3f | %.3f | %.3f | %.3f | %.3f |\n", name.c_str(), m.abs_rel,
                m.sq_rel, m.rmse, m.rmse_log, m.a1, m.a2, m.a3);
  return b;
}

std::string metrics_row_latex(const std::string& name, const DepthMetrics& m) {
  char b[256];
  std::snprintf(b, sizeof(b), "%s & %.3f & %.3f & %.3f & %.3f & %.3f & %.3f & %.3f \\\\\n", name.c_str(), m.abs_rel,
                m.sq_rel, m.rmse, m.rmse_log, m.a1, m.a2, m.a3);
  return b;
}

double snippet_ate(const std::vector<Eigen::Vector3d>& gt, const std::vector<Eigen::Vector3d>& pred_in, double* scale) {
  if (gt.size() != pred_in.size() || gt.empty()) throw Error("snippet_ate: snippets differ in length");
  const Eigen::Vector3d offset = gt[0] - pred_in[0];
  std::vector<Eigen::Vector3d> pred;
  double num = 0, den = 0;
  for (size_t i = 0; i < gt.size(); ++i) {
    pred.push_back(pred_in[i] + offset);
    num += gt[i].dot(pred.back());
    den += pred.back().squaredNorm();
  }
  const double s = den > 0 ? num / den : 0;
  if (scale) *scale = s;
  double err = 0;
  for (size_t i = 0; i < gt.size(); ++i) err += (pred[i] * s - gt[i]).squaredNorm();
  return std::sqrt(err) / static_cast<double>(gt.size());
}

std::vector<std::vector<Eigen::Matrix4d>> snippets(const std::vector<Eigen::Matrix4d>& poses, int length) {
  std::vector<std::vector<Eigen::Matrix4d>> out;
  for (size_t i = 0; i + length <= poses.size(); ++i) {
    std::vector<Eigen::Matrix4d> s;
    const Eigen::Matrix4d inv = poses[i].inverse();
    for (int k = 0; k < length; ++k) s.push_back(inv * poses[i + k]);
    out.push_back(s);
  }
  return out;
}

std::vector<Eigen::Vector3d> mean_snippet_positions(const std::vector<std::vector<Eigen::Matrix4d>>& gt) {
  std::vector<Eigen::Vector3d> mean(gt.at(0).size(), Eigen::Vector3d::Zero());
  for (const auto& s : gt)
    for (size_t k = 0; k < s.size(); ++k) mean[k] += s[k].topRightCorner<3, 1>();
  for (auto& m : mean) m /= static_cast<double>(gt.size());
  return mean;
}

AteStats ate_stats(const std::vector<double>& v) {
  AteStats s;
  s.count = static_cast<int64_t>(v.size());
  if (v.empty()) return s;
  for (double x : v) s.mean += x;
  s.mean /= static_cast<double>(v.size());
  for (double x : v) s.std += (x - s.mean) * (x - s.mean);
  s.std = std::sqrt(s.std / static_cast<double>(v.size()));  // NumPy's std (population)
  return s;
}

std::string tum_lines(const std::vector<Eigen::Matrix4d>& poses, const std::vector<double>& times) {
  std::string out;
  char b[256];
  for (size_t i = 0; i < poses.size(); ++i) {
    const Eigen::Quaterniond q(Eigen::Matrix3d(poses[i].topLeftCorner<3, 3>()));
    std::snprintf(b, sizeof(b), "%f %f %f %f %f %f %f %f\n", i < times.size() ? times[i] : static_cast<double>(i),
                  poses[i](0, 3), poses[i](1, 3), poses[i](2, 3), q.x(), q.y(), q.z(), q.w());
    out += b;
  }
  return out;
}

std::vector<Eigen::Matrix4d> read_tum(const std::string& path) {
  std::vector<Eigen::Matrix4d> out;
  for (const auto& r : read_number_rows(path, 8)) {
    Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
    T.topLeftCorner<3, 3>() = Eigen::Quaterniond(r[7], r[4], r[5], r[6]).normalized().toRotationMatrix();
    T.topRightCorner<3, 1>() = Eigen::Vector3d(r[1], r[2], r[3]);
    out.push_back(T);
  }
  return out;
}

std::vector<Eigen::Matrix4d> chain_snippets(const std::vector<std::vector<Eigen::Matrix4d>>& snippets, size_t frames,
                                            int seq_length) {
  std::vector<Eigen::Matrix4d> traj{Eigen::Matrix4d::Identity()};
  if (snippets.empty()) return traj;
  const int mid = seq_length / 2;
  for (size_t i = 0; i + 1 < frames; ++i) {
    const size_t j =
        std::min(snippets.size() - 1, static_cast<size_t>(std::max<int64_t>(0, static_cast<int64_t>(i) - mid)));
    const size_t a = i - j;
    traj.push_back(traj.back() * snippets[j][a].inverse() * snippets[j][a + 1]);
  }
  return traj;
}

OdometryErrors odometry_errors(const std::vector<Eigen::Matrix4d>& gt, const std::vector<Eigen::Matrix4d>& pred_in) {
  if (gt.size() != pred_in.size() || gt.size() < 2) throw Error("odometry_errors: trajectories differ in length");
  OdometryErrors e;
  // Scale alignment of the positions (least squares, relative to the first frame).
  double num = 0, den = 0;
  for (size_t i = 0; i < gt.size(); ++i) {
    const Eigen::Vector3d g = (gt[0].inverse() * gt[i]).topRightCorner<3, 1>();
    const Eigen::Vector3d p = (pred_in[0].inverse() * pred_in[i]).topRightCorner<3, 1>();
    num += g.dot(p);
    den += p.squaredNorm();
  }
  e.scale = den > 0 ? num / den : 1;
  std::vector<Eigen::Matrix4d> pred;
  for (const auto& P : pred_in) {
    Eigen::Matrix4d Q = pred_in[0].inverse() * P;
    Q.topRightCorner<3, 1>() *= e.scale;
    pred.push_back(gt[0] * Q);
  }
  std::vector<double> dist{0};
  for (size_t i = 1; i < gt.size(); ++i) {
    dist.push_back(dist.back() + (gt[i].topRightCorner<3, 1>() - gt[i - 1].topRightCorner<3, 1>()).norm());
  }
  double t_sum = 0, r_sum = 0;
  for (size_t first = 0; first < gt.size(); first += 10) {
    for (double len = 100; len <= 800; len += 100) {
      size_t last = first;
      while (last < gt.size() && dist[last] < dist[first] + len) ++last;
      if (last >= gt.size()) continue;
      const Eigen::Matrix4d dg = gt[first].inverse() * gt[last];
      const Eigen::Matrix4d dp = pred[first].inverse() * pred[last];
      const Eigen::Matrix4d err = dp.inverse() * dg;
      const double a = (err(0, 0) + err(1, 1) + err(2, 2) - 1) / 2;
      r_sum += std::acos(std::clamp(a, -1.0, 1.0)) / len;
      t_sum += err.topRightCorner<3, 1>().norm() / len;
      ++e.segments;
    }
  }
  if (e.segments > 0) {
    e.t_err_percent = 100 * t_sum / e.segments;
    e.r_err_deg_per_100m = 100 * (r_sum / e.segments) * 180 / M_PI;
  }
  Eigen::Matrix3Xd G(3, gt.size()), P(3, gt.size());
  for (size_t i = 0; i < gt.size(); ++i) {
    G.col(i) = gt[i].topRightCorner<3, 1>();
    P.col(i) = pred_in[i].topRightCorner<3, 1>();
  }
  const Eigen::Matrix4d S = Eigen::umeyama(P, G, true);
  double se = 0;
  for (size_t i = 0; i < gt.size(); ++i) {
    const Eigen::Vector3d q = S.topLeftCorner<3, 3>() * P.col(i) + S.topRightCorner<3, 1>();
    se += (q - G.col(i)).squaredNorm();
  }
  e.ate_rmse = std::sqrt(se / static_cast<double>(gt.size()));
  return e;
}

}  // namespace sfm::eval
