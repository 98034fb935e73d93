#include "sfmlearner/eval/eval_tools.h"

#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include <cstdio>
#include <filesystem>
#include <deque>
#include <fstream>
#include <sstream>

#include <unistd.h>

#include <nlohmann/json.hpp>

#include "sfmlearner/core/error.h"
#include "sfmlearner/core/text_io.h"
#include "sfmlearner/deploy/predictor.h"
#include "sfmlearner/io/image_io.h"
#include "sfmlearner/io/kitti.h"
#include "sfmlearner/io/npy.h"
#include "sfmlearner/io/visualize.h"

namespace sfm::eval {

namespace fs = std::filesystem;

nlohmann::json depth_metrics_json(const DepthMetrics& m) {
  return {{"abs_rel", m.abs_rel}, {"sq_rel", m.sq_rel}, {"rmse", m.rmse}, {"rmse_log", m.rmse_log},
          {"a1", m.a1},           {"a2", m.a2},         {"a3", m.a3},     {"range", m.range}};
}

namespace {

void progress(const char* what, size_t i, size_t n) {
  if (::isatty(2)) std::fprintf(stderr, "\r%s: %zu/%zu", what, i, n);
  if (::isatty(2) && i == n) std::fprintf(stderr, "\n");
}

cv::Mat mirrored(const cv::Mat& image) {
  cv::Mat out;
  cv::flip(image, out, 1);
  return out;
}

}  // namespace

torch::Tensor post_process_disparity(const torch::Tensor& disp, const torch::Tensor& disp_of_mirrored) {
  const auto back = disp_of_mirrored.flip({-1});
  const int64_t w = disp.size(-1);
  // Godard et al.'s ramp: 1 over the left 5 % of the columns, falling to 0 by 10 %.
  const auto x = torch::linspace(0, 1, w, disp.options());
  const auto left = (1.0 - (20.0 * (x - 0.05)).clamp(0, 1)).view({1, 1, 1, w});
  const auto right = left.flip({-1});
  // Each border takes the prediction that saw it away from its own edge.
  return right * disp + left * back + (1.0 - left - right) * 0.5 * (disp + back);
}

EvalDepthResult run_eval_depth(const EvalDepthOptions& o) {
  if (!o.out_dir.empty()) ensure_writable_folder(o.out_dir);
  if (o.pictures && o.out_dir.empty()) throw OptionError("eval-depth: {pictures} are written under {out_dir}; give it");
  if (o.post_process && !o.predictions.empty())
    throw OptionError("eval-depth: {post_process} runs the network on each mirrored image; given {predictions} have none");
  if (static_cast<int>(!o.model.empty()) + static_cast<int>(!o.predictions.empty()) + static_cast<int>(o.network != nullptr) != 1) {
    throw OptionError("eval-depth: give exactly one of {model} (an exported model or a training checkpoint), "
                      "{predictions} or a network in memory");
  }
  EvalDepthResult r;
  // All lines (for --predictions indexing), then the present ones.
  int64_t missing = 0;
  const auto items = read_test_files(o.kitti_dir, o.test_files, o.skip_missing, &missing);
  r.missing = missing;
  std::vector<std::string> all_lines;
  for_each_line(o.test_files,
                [&](int, const std::vector<std::string>& toks, const std::string&) { all_lines.push_back(toks[0]); });

  NpyArray given;
  if (!o.predictions.empty()) {
    given = read_npy(o.predictions);
    require_finite(given, o.predictions);
    if (given.shape.size() != 3 || given.shape[0] != static_cast<int64_t>(all_lines.size())) {
      fail(o.predictions, "expected [N,H,W] depths with N = " + std::to_string(all_lines.size()) +
                              " (one per line of " + o.test_files + ")");
    }
  }
  std::shared_ptr<DepthPredictor> model = o.network;
  if (!o.model.empty()) model = std::make_shared<DepthPredictor>(o.model);

  // Optional baseline: the mean ground-truth depth map of a training list.
  cv::Mat mean_map;
  if (!o.train_files.empty()) {
    int64_t train_missing = 0;
    const auto train = read_test_files(o.kitti_dir, o.train_files, true, &train_missing);
    cv::Mat sum, count;
    for (size_t i = 0; i < train.size(); ++i) {
      cv::Mat gt = ground_truth(train[i], o.protocol.gt);
      if (sum.empty()) {
        sum = cv::Mat::zeros(gt.size(), CV_64F);
        count = cv::Mat::zeros(gt.size(), CV_64F);
      }
      if (gt.size() != sum.size()) cv::resize(gt, gt, sum.size(), 0, 0, cv::INTER_NEAREST);
      cv::Mat valid = (gt > o.protocol.min_depth) & (gt < o.protocol.max_depth);
      cv::Mat g64;
      gt.convertTo(g64, CV_64F);
      cv::add(sum, g64, sum, valid);
      cv::add(count, 1.0, count, valid);
      progress("baseline: train ground truth", i + 1, train.size());
    }
    const double global = cv::sum(sum)[0] / std::max(1.0, cv::sum(count)[0]);
    mean_map = cv::Mat(sum.size(), CV_32F);
    for (int y = 0; y < sum.rows; ++y)
      for (int x = 0; x < sum.cols; ++x) {
        const double c = count.at<double>(y, x);
        mean_map.at<float>(y, x) = static_cast<float>(c > 0 ? sum.at<double>(y, x) / c : global);
      }
    r.has_baseline = true;
  }

  std::vector<float> pred_store;
  int64_t ph = 0, pw = 0;
  std::string per_image = "image,abs_rel,sq_rel,rmse,rmse_log,a1,a2,a3,scale,pixels\n";
  DepthMetrics sum, base_sum;
  int64_t n = 0;
  for (size_t i = 0; i < items.size(); ++i) {
    const auto& t = items[i];
    const cv::Mat gt = ground_truth(t, o.protocol.gt);
    cv::Mat pred_small, image;  // the image is read once, for the network and the picture
    if (model) {
      image = read_color_image(t.image);
      auto disp = model->disparity(image);
      if (o.post_process) disp = post_process_disparity(disp, model->disparity(mirrored(image)));
      auto depth = (1.0 / disp)[0][0].contiguous();
      ph = depth.size(0), pw = depth.size(1);
      pred_small = cv::Mat(static_cast<int>(ph), static_cast<int>(pw), CV_32F, depth.data_ptr<float>()).clone();
      pred_store.insert(pred_store.end(), depth.data_ptr<float>(), depth.data_ptr<float>() + ph * pw);
    } else {
      const size_t idx = static_cast<size_t>(std::find(all_lines.begin(), all_lines.end(), t.line) - all_lines.begin());
      const int h = static_cast<int>(given.shape[1]), w = static_cast<int>(given.shape[2]);
      pred_small = cv::Mat(h, w, CV_32F, given.data.data() + idx * static_cast<size_t>(h * w)).clone();
    }
    cv::Mat pred;
    cv::resize(pred_small, pred, gt.size(), 0, 0, cv::INTER_LINEAR);
    DepthMetrics m;
    if (!depth_metrics(gt, pred, o.protocol, m)) {
      spdlog::warn("{}: no valid ground-truth pixel in the crop; skipped", t.line);
      continue;
    }
    add_metrics(sum, m);
    ++n;
    char row[512];
    std::snprintf(row, sizeof(row), "%s,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%lld\n", t.line.c_str(), m.abs_rel,
                  m.sq_rel, m.rmse, m.rmse_log, m.a1, m.a2, m.a3, m.scale, static_cast<long long>(m.pixels));
    per_image += row;
    if (o.pictures) {
      const fs::path dir = fs::path(o.out_dir) / "pictures";
      fs::create_directories(dir);
      char name[32];
      std::snprintf(name, sizeof(name), "%04d_", t.list_line);
      if (image.empty()) image = read_color_image(t.image);
      cv::Mat gt_at_image = gt;
      if (gt.size() != image.size()) cv::resize(gt, gt_at_image, image.size(), 0, 0, cv::INTER_NEAREST);
      write_image(dir / (name + fs::path(t.image).stem().string() + ".png"),
                  depth_comparison(image, pred_small * m.scale, gt_at_image));
    }
    if (!mean_map.empty()) {
      cv::Mat b;
      cv::resize(mean_map, b, gt.size(), 0, 0, cv::INTER_LINEAR);
      DepthMetrics bm;
      if (depth_metrics(gt, b, o.protocol, bm)) add_metrics(base_sum, bm);
    }
    progress("eval-depth", i + 1, items.size());
  }
  if (n == 0) fail(o.test_files, "no test image had valid ground truth");
  divide_metrics(sum, static_cast<double>(n));
  r.mean = sum;
  r.images = n;
  if (r.has_baseline) {
    divide_metrics(base_sum, static_cast<double>(n));
    r.baseline = base_sum;
  }
  char cap[64];
  std::snprintf(cap, sizeof(cap), " (cap %g m)", o.protocol.max_depth);
  r.table_markdown = metrics_header_markdown() + metrics_row_markdown(o.name + cap, r.mean);
  if (r.has_baseline) r.table_markdown += metrics_row_markdown(std::string("train set mean") + cap, r.baseline);
  auto two_digits = [](double v) {
    char b[32];
    std::snprintf(b, sizeof(b), "%.2f", v);
    return std::string(b);
  };
  r.table_markdown += "\nDepth range (slope of log predicted on log true depth; 1: the true range, 0: a constant): " +
                      o.name + " " + two_digits(r.mean.range) +
                      (r.has_baseline ? ", train set mean " + two_digits(r.baseline.range) : std::string()) + "\n";
  if (!o.out_dir.empty()) {
    fs::create_directories(o.out_dir);
    const fs::path out(o.out_dir);
    if (model && !pred_store.empty()) {
      write_npy((out / "predictions.npy").string(), {static_cast<int64_t>(items.size()), ph, pw}, pred_store.data());
    }
    write_file_atomic((out / "per_image.csv").string(), per_image);
    write_file_atomic((out / "summary.md").string(), r.table_markdown);
    std::string tex = metrics_row_latex(o.name + cap, r.mean);
    if (r.has_baseline) tex += metrics_row_latex(std::string("train set mean") + cap, r.baseline);
    write_file_atomic((out / "summary.tex").string(), tex);
    nlohmann::json j{{"table", "depth"},
                     {"name", o.name},
                     {"max_depth", o.protocol.max_depth},
                     {"images", r.images},
                     {"metrics", depth_metrics_json(r.mean)}};
    if (r.has_baseline) j["baseline"] = depth_metrics_json(r.baseline);
    write_file_atomic((out / "summary.json").string(), j.dump(2) + "\n");
  }
  return r;
}

namespace {

std::vector<std::string> sequence_images(const fs::path& dir) {
  if (!fs::is_directory(dir)) fail(dir.string(), "image folder not found");
  return list_images(dir);
}

}  // namespace

namespace {

// Refines eval-pose's snippets by direct photometric alignment, a batch of
// snippets at a time (the alignment problems are independent).
class SnippetAligner {
 public:
  SnippetAligner(const EvalPoseOptions& o, const PoseEstimator& pose, const std::string& calib_file,
                 const cv::Size& image_size)
      : options_(o.refine), height_(pose.height()), width_(pose.width()) {
    if (options_.motion == losses::AlignMotion::vehicle && options_.offsets.empty()) {
      // The snippet's frames are consecutive: source k is k - mid frames from the target.
      const int64_t len = pose.seq_length(), mid = len / 2;
      for (int64_t k = 0; k < len; ++k)
        if (k != mid) options_.offsets.push_back(static_cast<double>(k - mid));
    }
    depth_ = o.depth_network;
    if (!depth_) {
      const std::string path = o.depth_model.empty() ? o.model : o.depth_model;
      try {
        depth_ = std::make_shared<DepthPredictor>(path);
      } catch (const Error& e) {
        throw OptionError(std::string(e.what()) +
                          " ({refine_steps} needs a depth network: {depth_model}, a depth.pt or a checkpoint)");
      }
    }
    const auto P = kitti::read_odometry_calib(calib_file)[2];
    const double sx = static_cast<double>(width_) / image_size.width;
    const double sy = static_cast<double>(height_) / image_size.height;
    K_ = torch::tensor({P(0, 0) * sx, P(0, 1) * sx, P(0, 2) * sx, 0.0, P(1, 1) * sy, P(1, 2) * sy, 0.0, 0.0, 1.0},
                       torch::kFloat)
             .view({1, 3, 3});
  }

  void add(size_t first, const std::vector<cv::Mat>& frames, const std::vector<Eigen::Matrix4d>& src_from_tgt) {
    const size_t mid = frames.size() / 2;
    std::vector<torch::Tensor> imgs, T;
    for (size_t k = 0; k < frames.size(); ++k) {
      imgs.push_back(preprocess(frames[k], height_, width_));
      if (k == mid) continue;
      Eigen::Matrix4f m = src_from_tgt[k].cast<float>();
      T.push_back(torch::from_blob(m.data(), {4, 4}, torch::kFloat).t().clone());  // Eigen is column-major
    }
    auto disp = depth_->disparity(frames[mid]);
    if (disp.size(2) != height_ || disp.size(3) != width_) {
      disp = torch::nn::functional::interpolate(disp, torch::nn::functional::InterpolateFuncOptions()
                                                          .size(std::vector<int64_t>{height_, width_})
                                                          .mode(torch::kBilinear)
                                                          .align_corners(false));
    }
    firsts_.push_back(first);
    guesses_.push_back(src_from_tgt);
    targets_.push_back(imgs[mid]);
    imgs.erase(imgs.begin() + static_cast<std::ptrdiff_t>(mid));
    sources_.push_back(torch::cat(imgs).unsqueeze(0));
    depths_.push_back(1.0 / disp.clamp_min(1e-6));
    poses_.push_back(torch::stack(T).unsqueeze(0));
  }
  bool full() const { return firsts_.size() >= kBatch; }

  template <class Store>
  void flush(Store&& store) {
    if (firsts_.empty()) return;
    const auto b = static_cast<int64_t>(firsts_.size());
    const auto refined = losses::align_poses(torch::cat(targets_), torch::cat(sources_), torch::cat(depths_),
                                             K_.expand({b, 3, 3}), torch::cat(poses_), options_);
    for (int64_t i = 0; i < b; ++i) {
      auto snippet = guesses_[i];
      const size_t mid = snippet.size() / 2;
      for (size_t k = 0, j = 0; k < snippet.size(); ++k) {
        if (k == mid) continue;
        const auto t = refined[i][static_cast<int64_t>(j++)].contiguous();
        for (int r = 0; r < 4; ++r)
          for (int c = 0; c < 4; ++c) snippet[k](r, c) = t[r][c].item<float>();
      }
      store(firsts_[i], snippet);
    }
    firsts_.clear();
    guesses_.clear();
    targets_.clear();
    sources_.clear();
    depths_.clear();
    poses_.clear();
  }

 private:
  static constexpr size_t kBatch = 16;
  losses::AlignOptions options_;
  int64_t height_, width_;
  std::shared_ptr<DepthPredictor> depth_;
  torch::Tensor K_;
  std::vector<size_t> firsts_;
  std::vector<std::vector<Eigen::Matrix4d>> guesses_;
  std::vector<torch::Tensor> targets_, sources_, depths_, poses_;
};

}  // namespace

EvalPoseResult run_eval_pose(const EvalPoseOptions& o) {
  if (!o.out_dir.empty()) ensure_writable_folder(o.out_dir);
  if (!o.write_gt_snippets.empty()) ensure_writable_folder(o.write_gt_snippets);
  const int given = static_cast<int>(!o.model.empty()) + static_cast<int>(!o.predictions.empty()) +
                    static_cast<int>(o.network != nullptr);
  const bool gt_only = given == 0 && !o.write_gt_snippets.empty();
  if (!gt_only && given != 1) {
    throw OptionError("eval-pose: give exactly one of {model} (an exported model or a training checkpoint), "
                      "{predictions} or a network in memory (or only {write_gt_snippets})");
  }
  if (o.seq_length < 2) throw OptionError("eval-pose: {seq_length} must be >= 2");
  EvalPoseResult r;
  const fs::path root(o.odometry_dir);
  const std::string poses_file = (root / "poses" / (o.sequence + ".txt")).string();
  const auto gt_poses = kitti::read_poses(poses_file);
  // KITTI odometry: one timestamp per image and per pose.
  const std::string times_file = (root / "sequences" / o.sequence / "times.txt").string();
  std::vector<double> times;
  for (const auto& row : read_number_rows(times_file, 1)) times.push_back(row[0]);
  // Which of the two is short is told by the images, where they are present.
  const fs::path image_dir = root / "sequences" / o.sequence / "image_2";
  const size_t frames = fs::is_directory(image_dir) ? sequence_images(image_dir).size() : times.size();
  if (gt_poses.size() != frames) {
    fail(poses_file, std::to_string(gt_poses.size()) + " poses for the " + std::to_string(frames) + " images of " +
                         image_dir.string());
  }
  if (times.size() != frames) {
    fail(times_file, std::to_string(times.size()) + " timestamps for the " + std::to_string(frames) + " images of " +
                         image_dir.string());
  }
  const auto gt = snippets(gt_poses, o.seq_length);
  auto times_of = [&](size_t i) {
    std::vector<double> t;
    for (int k = 0; k < o.seq_length; ++k) t.push_back(i + k < times.size() ? times[i + k] : static_cast<double>(i + k));
    return t;
  };
  if (!o.write_gt_snippets.empty()) {
    fs::create_directories(o.write_gt_snippets);
    for (size_t i = 0; i < gt.size(); ++i) {
      char name[32];
      std::snprintf(name, sizeof(name), "%06zu.txt", i);
      write_file_atomic((fs::path(o.write_gt_snippets) / name).string(), tum_lines(gt[i], times_of(i)));
    }
  }
  if (gt_only) {
    r.snippets = static_cast<int64_t>(gt.size());
    return r;
  }

  std::vector<std::vector<Eigen::Matrix4d>> pred(gt.size());
  const bool predicted_here = !o.model.empty() || o.network;
  if (predicted_here) {
    std::shared_ptr<PoseEstimator> model = o.network;
    if (!model) model = std::make_shared<PoseEstimator>(o.model);
    PoseEstimator& net = *model;
    if (net.seq_length() != o.seq_length) {
      throw OptionError((o.model.empty() ? std::string("the pose network") : o.model) + ": the model takes " +
                        std::to_string(net.seq_length()) + "-frame snippets, but {seq_length} is " +
                        std::to_string(o.seq_length));
    }
    const auto images = sequence_images(image_dir);
    std::unique_ptr<SnippetAligner> aligner;
    if (o.refine.steps > 0 && !images.empty()) {
      aligner = std::make_unique<SnippetAligner>(o, net, (root / "sequences" / o.sequence / "calib.txt").string(),
                                                 read_color_image(images[0]).size());
    }
    auto store = [&](size_t first, const std::vector<Eigen::Matrix4d>& src_from_tgt) {
      std::vector<Eigen::Matrix4d> s;
      for (const auto& T : src_from_tgt) s.push_back(src_from_tgt[0] * T.inverse());  // first_from_k
      pred[first] = s;
    };
    std::deque<cv::Mat> window;
    for (size_t i = 0; i < images.size(); ++i) {
      cv::Mat img = read_color_image(images[i]);
      window.push_back(img);
      if (static_cast<int>(window.size()) < o.seq_length) continue;
      const size_t first = i + 1 - o.seq_length;
      const std::vector<cv::Mat> frames(window.begin(), window.end());
      const auto src_from_tgt = net.predict(frames);
      if (aligner) {
        aligner->add(first, frames, src_from_tgt);
        if (aligner->full()) aligner->flush(store);
      } else {
        store(first, src_from_tgt);
      }
      window.pop_front();
      progress("eval-pose", first + 1, gt.size());
    }
    if (aligner) aligner->flush(store);
  } else {
    for (size_t i = 0; i < gt.size(); ++i) {
      char name[32];
      std::snprintf(name, sizeof(name), "%06zu.txt", i);
      const fs::path f = fs::path(o.predictions) / name;
      if (!fs::exists(f)) fail(f.string(), "prediction snippet missing (expected one TUM file per snippet)");
      pred[i] = read_tum(f.string());
      if (static_cast<int>(pred[i].size()) != o.seq_length) {
        fail(f.string(), "expected " + std::to_string(o.seq_length) + " poses, got " + std::to_string(pred[i].size()));
      }
    }
  }

  const auto mean_pos = mean_snippet_positions(gt);
  std::vector<double> ate, base;
  int64_t moving = 0;
  for (size_t i = 0; i < gt.size(); ++i) {
    std::vector<Eigen::Vector3d> g, p;
    for (int k = 0; k < o.seq_length; ++k) {
      g.push_back(gt[i][k].topRightCorner<3, 1>());
      p.push_back(pred[i][k].topRightCorner<3, 1>());
    }
    double scale = 0;
    ate.push_back(snippet_ate(g, p, &scale));
    base.push_back(snippet_ate(g, mean_pos));
    // A standing snippet fits any scale; only a moving one says the motion is backwards.
    const bool moves = (g.back() - g.front()).norm() > 1e-3;
    moving += moves;
    if (scale < 0 && moves) ++r.negative_scale;
  }
  r.ate = ate_stats(ate);
  r.mean_odometry = ate_stats(base);
  r.snippets = static_cast<int64_t>(gt.size());

  // The full trajectory, chaining each frame-to-frame motion from the snippet
  // that holds the pair nearest its target.
  const auto traj = chain_snippets(pred, gt_poses.size(), o.seq_length);
  if (gt_poses.size() > 2) {
    r.odometry = odometry_errors(gt_poses, traj);
    r.has_odometry = true;
  }
  char b[512];
  std::snprintf(b, sizeof(b),
                "| method | ATE seq %s (%d-frame) | snippets |\n|---|---|---|\n| ours | %.4f +- %.4f | %lld |\n"
                "| mean odometry | %.4f +- %.4f | %lld |\n",
                o.sequence.c_str(), o.seq_length, r.ate.mean, r.ate.std, static_cast<long long>(r.ate.count),
                r.mean_odometry.mean, r.mean_odometry.std, static_cast<long long>(r.mean_odometry.count));
  r.table_markdown = b;
  if (r.negative_scale > 0) {
    // The ATE's least-squares scale accepts a negative factor, so a network
    // that learned the motion backwards can still score a small ATE.
    std::snprintf(b, sizeof(b),
                  "\nWarning: the fitted scale is negative in %lld of %lld moving snippets: the predicted motion "
                  "points backwards there (the ATE does not show it)\n",
                  static_cast<long long>(r.negative_scale), static_cast<long long>(moving));
    r.table_markdown += b;
    spdlog::warn("eval-pose: the fitted scale is negative in {} of {} moving snippets (motion predicted backwards)",
                 r.negative_scale, moving);
  }
  if (r.has_odometry) {
    std::snprintf(b, sizeof(b),
                  "\nFull trajectory (chained, scale-aligned): t_err %.2f %%, r_err %.2f deg/100 m over %lld "
                  "segments; ATE after 7-DoF alignment %.3f m\n",
                  r.odometry.t_err_percent, r.odometry.r_err_deg_per_100m, static_cast<long long>(r.odometry.segments),
                  r.odometry.ate_rmse);
    r.table_markdown += b;
  }
  if (!o.out_dir.empty()) {
    const fs::path out(o.out_dir);
    fs::create_directories(out / "pred_snippets");
    std::string csv = "snippet,ate,mean_odometry_ate\n", kitti_traj, tum_traj;
    for (size_t i = 0; i < gt.size(); ++i) {
      char name[32];
      std::snprintf(name, sizeof(name), "%06zu.txt", i);
      if (predicted_here) write_file_atomic((out / "pred_snippets" / name).string(), tum_lines(pred[i], times_of(i)));
      std::snprintf(b, sizeof(b), "%zu,%.6f,%.6f\n", i, ate[i], base[i]);
      csv += b;
    }
    for (const auto& T : traj) kitti_traj += kitti::format_pose_line(T);
    std::vector<double> all_times;
    for (size_t i = 0; i < traj.size(); ++i) all_times.push_back(i < times.size() ? times[i] : static_cast<double>(i));
    write_file_atomic((out / "per_snippet.csv").string(), csv);
    write_file_atomic((out / "trajectory_kitti.txt").string(), kitti_traj);
    write_file_atomic((out / "trajectory_tum.txt").string(), tum_lines(traj, all_times));
    write_file_atomic((out / "summary.md").string(), r.table_markdown);
    nlohmann::json j{{"table", "pose"},
                     {"name", o.name},
                     {"sequence", o.sequence},
                     {"seq_length", o.seq_length},
                     {"snippets", r.snippets},
                     {"ate_mean", r.ate.mean},
                     {"ate_std", r.ate.std},
                     {"mean_odometry_mean", r.mean_odometry.mean},
                     {"mean_odometry_std", r.mean_odometry.std},
                     {"negative_scale_snippets", r.negative_scale}};
    if (r.has_odometry) {
      j["t_err_percent"] = r.odometry.t_err_percent;
      j["r_err_deg_per_100m"] = r.odometry.r_err_deg_per_100m;
      j["trajectory_ate"] = r.odometry.ate_rmse;
    }
    write_file_atomic((out / "summary.json").string(), j.dump(2) + "\n");
  }
  return r;
}

}  // namespace sfm::eval
