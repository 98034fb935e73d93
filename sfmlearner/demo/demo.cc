#include "sfmlearner/demo/demo.h"

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include <chrono>
#include <algorithm>
#include <filesystem>
#include <optional>
#include <sstream>

#include "sfmlearner/core/config.h"
#include "sfmlearner/core/error.h"
#include "sfmlearner/core/names.h"
#include "sfmlearner/core/text_io.h"
#include "sfmlearner/data/prepare.h"
#include "sfmlearner/deploy/export.h"
#include "sfmlearner/deploy/predictor.h"
#include "sfmlearner/eval/eval_tools.h"
#include "sfmlearner/eval/published.h"
#include "sfmlearner/io/image_io.h"
#include "sfmlearner/io/kitti.h"
#include "sfmlearner/io/visualize.h"
#include "sfmlearner/metrics/metrics.h"
#include "sfmlearner/synth/synth.h"
#include "sfmlearner/train/heldout.h"
#include "sfmlearner/train/local_ranks.h"
#include "sfmlearner/train/trainer.h"

namespace sfm {

namespace fs = std::filesystem;

namespace {

constexpr int kTestDrive = 90;
constexpr int kMovingCars = 3;

std::string drive_name(int d) {
  char b[64];
  std::snprintf(b, sizeof(b), "2011_09_26_drive_%04d_sync", d);
  return b;
}

std::string frame_line(int drive, int frame) {
  char b[128];
  std::snprintf(b, sizeof(b), "2011_09_26/%s/image_02/data/%010d.png", drive_name(drive).c_str(), frame);
  return b;
}

// Each cached stage (world, snippets, training run) is keyed by what produced
// it: a stage whose key changed is redone from scratch, never reused.
bool stage_is_current(const fs::path& folder, const std::string& key_file, const std::string& key,
                      const char* what) {
  const fs::path marker = folder / key_file;
  if (fs::exists(marker) && read_text_file(marker.string()) == key) {
    spdlog::info("demo: reusing the {} in {} (made with the same options)", what, folder.string());
    return true;
  }
  if (fs::exists(folder)) {
    spdlog::info("demo: the {} in {} was made with other options (or not finished): making it again", what,
                 folder.string());
    fs::remove_all(folder);
  }
  return false;
}

std::string world_key(const DemoOptions& o) {
  char b[512];
  std::snprintf(b, sizeof(b),
                "world v3: %d training drives x %d frames, test drive %d frames, odometry %d frames, %dx%d, "
                "trajectory drive, top speed %.3f m/frame, %d moving cars, %.3f waiting cars per 100 m in the "
                "training drives\n",
                o.train_drives, o.frames_per_drive, o.test_frames, o.odometry_frames, o.image_width, o.image_height,
                o.speed, kMovingCars, o.waiting_cars);
  return b;
}

// The world: training drives, a held-out test drive and an odometry sequence,
// each a seeded KITTI-like drive (speeds 0 to the top speed, stops, bends, turns).
void synthesise(const DemoOptions& o, const fs::path& world, const fs::path& odom) {
  const std::string key = world_key(o);
  const bool world_ok = stage_is_current(world, "synth_key.txt", key, "synthetic world");
  const bool odom_ok = stage_is_current(odom, "synth_key.txt", key, "synthetic odometry sequence");
  auto base = [&] {
    synth::SynthOptions s;
    s.width = o.image_width;
    s.height = o.image_height;
    s.cameras = {2};
    s.threads = o.threads;
    s.moving_cars = kMovingCars;
    s.speed = o.speed;
    s.trajectory = "drive";
    return s;
  };
  if (!world_ok) {
    for (int d = 1; d <= o.train_drives; ++d) {
      auto s = base();
      s.out_dir = world.string();
      s.drive = d;
      s.seed = static_cast<uint64_t>(d);
      s.frames = o.frames_per_drive;
      s.waiting_cars = o.waiting_cars;
      spdlog::info("demo: synthesising training drive {} ({} frames)", d, s.frames);
      synth::generate(s);
    }
    auto t = base();
    t.out_dir = world.string();
    t.drive = kTestDrive;
    t.seed = 1000;  // scenes and a drive not seen in training
    t.frames = o.test_frames;
    spdlog::info("demo: synthesising the held-out test drive ({} frames)", t.frames);
    synth::generate(t);
    write_file_atomic((world / "synth_key.txt").string(), key);
  }
  if (!odom_ok) {
    auto q = base();
    q.out_dir = odom.string();
    q.layout = synth::Layout::KittiOdometry;
    q.sequence = "00";
    q.seed = 2000;
    q.frames = o.odometry_frames;
    spdlog::info("demo: synthesising the odometry sequence ({} frames)", q.frames);
    synth::generate(q);
    write_file_atomic((odom / "synth_key.txt").string(), key);
  }
}

// How many ranks train `c`: --ranks on the CPU, one process on a GPU (the
// ranks would share its one device) or under a time budget (each rank's
// clock would stop it at its own step). With several ranks each takes its
// share of the batch (the same global batch) and of the threads.
int split_between_ranks(const DemoOptions& o, const std::string& file, Config& c) {
  if (o.ranks < 1) throw Error("demo: ranks must be at least 1, not " + std::to_string(o.ranks));
  if (o.ranks == 1) return 1;
  if (resolve_device(c.train.device).type() != torch::kCPU) {
    spdlog::info("demo: {} trains in one process on {} (--ranks {} splits training on the CPU)", file,
                 c.train.device, o.ranks);
    return 1;
  }
  if (c.train.max_seconds > 0) {
    spdlog::info("demo: {} trains in one process (train.max_seconds is one process's time budget)", file);
    return 1;
  }
  if (c.optim.batch_size % o.ranks != 0) {
    fail(file, "optim.batch_size " + std::to_string(c.optim.batch_size) + " does not split between " +
                   std::to_string(o.ranks) + " ranks: expected a multiple of " + std::to_string(o.ranks));
  }
  c.optim.batch_size /= o.ranks;
  c.train.threads = std::max(1, o.threads / o.ranks);
  return o.ranks;
}

}  // namespace

DemoResult run_demo(const DemoOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  const fs::path root = fs::absolute(o.out_dir);
  const fs::path world = root / "world_kitti_raw", odom = root / "world_kitti_odometry";
  const fs::path prepared = root / "prepared", prepared_pose = root / "prepared_pose", run = root / "run",
                 run_pose = root / "run_pose", pictures = root / "pictures";
  fs::create_directories(pictures);

  // The training config first, so a bad config fails before any work.
  // The held-out drive (every fifth frame) and the odometry sequence are the
  // learning curve's evaluation; the mean-depth baseline comes from the
  // training drives' scans (every fifth frame).
  std::string test_list, train_list;
  for (int f = 2; f + 2 < o.test_frames; f += 5) test_list += frame_line(kTestDrive, f) + "\n";
  for (int d = 1; d <= o.train_drives; ++d)
    for (int f = 0; f < o.frames_per_drive; f += 5) train_list += frame_line(d, f) + "\n";
  fs::create_directories(root);
  write_file_atomic((root / "test_files.txt").string(), test_list);
  write_file_atomic((root / "train_files.txt").string(), train_list);
  auto overrides = std::vector<std::string>{
      "data.root=" + prepared.string(),
      "train.out_dir=" + run.string(),
      "eval.kitti_dir=" + world.string(),
      "eval.test_files=" + (root / "test_files.txt").string(),
      "eval.train_files=" + (root / "train_files.txt").string(),
      "eval.odometry_dir=" + odom.string(),
      "eval.sequence=00",
      "eval.every=250",
  };
  overrides.insert(overrides.end(), o.overrides.begin(), o.overrides.end());  // the user's --set wins
  Config config = load_config(o.config, overrides);
  const int ranks = split_between_ranks(o, o.config, config);
  int pose_ranks = ranks;
  // Two models, as the paper trains them: the pose model in its own run,
  // with its own recipe (docs/EXPERIMENTS.md: without automasking and with its
  // motion on a car's arc the pose learns the turns; with automasking, depth
  // does), on 5-frame snippets; a
  // depth model of another length trains on its own snippets. By default the
  // pose config is demo_pose.yaml beside --config; without one, one model.
  bool two_models = o.pose_config != "none";
  const std::string pose_config_path =
      !o.pose_config.empty() ? o.pose_config : (fs::path(o.config).parent_path() / "demo_pose.yaml").string();
  if (two_models && o.pose_config.empty() && !fs::exists(pose_config_path)) {
    spdlog::info("demo: no {} beside {}: one model (its own PoseExpNet); --pose-config FILE names a pose run",
                 pose_config_path, o.config);
    two_models = false;
  }
  std::optional<Config> pose_config;
  bool own_pose_snippets = false;
  if (two_models) {
    auto po = overrides;
    po.insert(po.end(), o.pose_overrides.begin(), o.pose_overrides.end());
    po.push_back("train.out_dir=" + run_pose.string());
    own_pose_snippets = load_config(pose_config_path, po).data.seq_length != config.data.seq_length;
    if (own_pose_snippets) po.push_back("data.root=" + prepared_pose.string());
    pose_config = load_config(pose_config_path, po);
    pose_ranks = split_between_ranks(o, pose_config_path, *pose_config);
    const auto& a = config.data;
    const auto& b = pose_config->data;
    if (b.height != a.height || b.width != a.width) {
      fail(pose_config_path, "data.height and width must be the depth config's (" + std::to_string(a.height) +
                              " x " + std::to_string(a.width) + "): both models are scored at one size "
                              "(--pose-config none: one model)");
    }
    if (b.seq_length != 5) {
      fail(pose_config_path, "the pose model is scored on 5-frame snippets: data.seq_length must be 5 "
                             "(--pose-config none: one model)");
    }
    // The pose run starts from the depth run's DispNet: the same weights must compute the same function.
    if (pose_config->train.init_networks == InitNetworks::Depth) {
      if (const auto d = dispnet_function_difference(config.dispnet_options(), pose_config->dispnet_options())) {
        fail(pose_config_path, d->key + " must be the depth config's (" + d->a + ", not " + d->b +
                                   "): the pose run starts from the depth run's DispNet");
      }
    }
  } else if (!o.pose_overrides.empty()) {
    fail("--pose-set", "a pose run to override, but there is none (--pose-config none, or no demo_pose.yaml "
                       "beside --config)");
  }

  const std::string worker = std::max(ranks, pose_ranks) > 1 ? self_executable() : "";
  synthesise(o, world, odom);

  const fs::path scenes = root / "test_scenes.txt";
  const std::string test_drive = drive_name(kTestDrive);
  write_file_atomic(scenes.string(), test_drive.substr(0, test_drive.rfind("_sync")) + "\n");  // the scene name
  // Snippets of seq_length frames in `folder`; returns the stage's key.
  auto prepare_snippets = [&](const fs::path& folder, int64_t seq_length) {
    PrepareOptions p;
    p.input_dir = world.string();
    p.output_dir = folder.string();
    p.seq_length = seq_length;
    p.height = config.data.height;
    p.width = config.data.width;
    p.threads = o.threads;
    p.test_scenes = scenes.string();
    // Static frames go, as the paper's KITTI preparation does (a stop-and-go
    // drive stands still in some snippets): by the oxts speed.
    p.detect_static = StaticDetection::Oxts;
    char prep_key[256];
    std::snprintf(prep_key, sizeof(prep_key),
                  "snippets v4 (with true poses and depth): %lld frames at %lldx%lld, static frames by oxts < %.2f m/s\n",
                  static_cast<long long>(p.seq_length), static_cast<long long>(p.width),
                  static_cast<long long>(p.height), p.static_speed_mps);
    const std::string key = world_key(o) + prep_key;
    const bool prepared_ok = stage_is_current(folder, "prepare_key.txt", key, "training snippets");
    const auto ps = prepare(p);
    if (!prepared_ok) write_file_atomic((folder / "prepare_key.txt").string(), key);
    spdlog::info("demo: {} {}-frame training snippets ({} new), {} validation, {} static frames dropped", ps.train,
                 seq_length, ps.snippets_written, ps.val, ps.static_dropped);
    return key;
  };
  const std::string prepare_key = prepare_snippets(prepared, config.data.seq_length);
  const std::string pose_prepare_key =
      own_pose_snippets ? prepare_snippets(prepared_pose, pose_config->data.seq_length) : prepare_key;

  // The run resumes only a run of the same resolved config on the same snippets.
  const std::string run_key = prepare_key + to_yaml(config);
  TrainRunOptions tr;
  tr.resume = stage_is_current(run, "run_key.txt", run_key, "training run") && !latest_checkpoint(run.string()).empty();
  fs::create_directories(run);
  write_file_atomic((run / "run_key.txt").string(), run_key);
  const auto ts = run_training_local_ranks(config, tr, ranks, worker);
  const std::string ckpt = latest_checkpoint(run.string());
  TrainSummary pose_ts = ts;
  std::string pose_ckpt = ckpt;
  if (two_models) {
    // train.init_networks: depth with no checkpoint named: the pose run's
    // DispNet starts from the depth run's final one (docs/EXPERIMENTS.md:
    // a formed depth lets the pose learn further), so the pose run is keyed
    // by the depth run too.
    std::string depth_origin;
    if (pose_config->train.init_networks == InitNetworks::Depth && pose_config->train.init_checkpoint.empty()) {
      pose_config->train.init_checkpoint = ckpt;
      depth_origin = "DispNet from the depth run: " + run_key;
      spdlog::info("demo: the pose run starts its DispNet from {}", ckpt);
    }
    const std::string pose_key = pose_prepare_key + depth_origin + to_yaml(*pose_config);
    TrainRunOptions ptr;
    ptr.resume = stage_is_current(run_pose, "run_key.txt", pose_key, "pose training run") &&
                 !latest_checkpoint(run_pose.string()).empty();
    fs::create_directories(run_pose);
    write_file_atomic((run_pose / "run_key.txt").string(), pose_key);
    pose_ts = run_training_local_ranks(*pose_config, ptr, pose_ranks, worker);
    pose_ckpt = latest_checkpoint(run_pose.string());
  }

  // The learning curve the trainer logged (with two models: the depth run's
  // depth and the pose run's pose), and the final scores with the eval commands' code.
  auto curve = read_learning_curve(run / "heldout.csv");
  if (two_models) {
    for (auto& c : curve) c.ate = -1;
    for (const auto& q : read_learning_curve(run_pose / "heldout.csv")) {
      auto it = std::find_if(curve.begin(), curve.end(), [&](const LearningCurvePoint& c) { return c.step == q.step; });
      if (it == curve.end()) it = curve.insert(curve.end(), LearningCurvePoint{q.step, -1, -1});
      it->ate = q.ate;
    }
    std::sort(curve.begin(), curve.end(), [](const auto& x, const auto& y) { return x.step < y.step; });
  }
  eval::EvalDepthOptions ed;
  ed.kitti_dir = world.string();
  ed.test_files = (root / "test_files.txt").string();
  ed.train_files = (root / "train_files.txt").string();
  ed.model = ckpt;
  ed.out_dir = (root / "eval_depth").string();
  const auto depth = eval::run_eval_depth(ed);

  eval::EvalPoseResult pose;
  const bool pose_model = two_models || config.data.seq_length == 5;
  if (pose_model) {
    eval::EvalPoseOptions ep;
    ep.odometry_dir = odom.string();
    ep.sequence = "00";
    ep.model = pose_ckpt;
    ep.out_dir = (root / "eval_pose").string();
    ep.seq_length = 5;
    pose = eval::run_eval_pose(ep);
    draw_trajectory(kitti::read_poses((odom / "poses/00.txt").string()),
                    kitti::read_poses((root / "eval_pose/trajectory_kitti.txt").string()), pose.odometry.scale,
                    (pictures / "trajectory.png").string());
  }

  // TorchScript models for C++ and Python users; the pictures come from the exported depth model.
  const auto exported = export_checkpoint(ckpt, (root / "models").string());
  if (two_models) {  // the pose model's files replace the depth run's PoseExpNet
    const fs::path tmp = root / "models" / "pose_run";
    const auto p2 = export_checkpoint(pose_ckpt, tmp.string());
    fs::rename(p2.pose_model, exported.pose_model);
    fs::rename(p2.pose_weights, exported.pose_weights);
    fs::remove_all(tmp);
  }
  spdlog::info("demo: exported {} and {}", exported.depth_model, exported.pose_model);

  // Pictures: input, predicted disparity, ground-truth depth for four test frames.
  DepthPredictor predictor(exported.depth_model);
  for (int f : {6, o.test_frames / 3, o.test_frames / 2, o.test_frames - 6}) {
    const fs::path img_path = world / frame_line(kTestDrive, f);
    const cv::Mat img = cv::imread(img_path.string(), cv::IMREAD_COLOR);
    if (img.empty()) continue;
    const cv::Mat pred = predictor.predict(img);
    char gt_name[32];
    std::snprintf(gt_name, sizeof(gt_name), "%010d.png", f);
    cv::Mat gt16 = cv::imread((world / "2011_09_26" / drive_name(kTestDrive) / "ground_truth/depth_02" / gt_name).string(),
                              cv::IMREAD_UNCHANGED);
    cv::Mat gt;
    gt16.convertTo(gt, CV_32F, 1 / 256.0);
    // Median-scaled to the ground truth as eval-depth scores it (here over the
    // whole frame), so both maps share one colour scale (inverse depth, 3 m
    // and nearer brightest).
    eval::DepthEvalOptions whole_frame;
    whole_frame.eigen_crop = false;
    eval::DepthMetrics m;
    if (!eval::depth_metrics(gt, pred, whole_frame, m)) continue;
    char name[64];
    std::snprintf(name, sizeof(name), "depth_%03d.png", f);
    write_image(pictures / name, depth_comparison(img, pred * m.scale, gt));
  }

  if (!curve.empty()) {
    draw_learning_curve(curve, depth.baseline.abs_rel, pose_model ? pose.mean_odometry.mean : 0,
                        (pictures / "learning_curve.png").string(),
                        "held-out learning curve (" + o.config + ", " + std::to_string(curve.back().step) + " steps)");
  }

  // The table: ours, baselines, and the paper's published KITTI rows for context.
  char b[2048];
  std::string table = "\nDepth, held-out synthetic drive (Eigen protocol, cap 80 m, median scaling, " +
                      std::to_string(depth.images) + " images)\n" + eval::metrics_header_markdown();
  table += eval::metrics_row_markdown("ours (synthetic, measured)", depth.mean);
  table += eval::metrics_row_markdown("train set mean (synthetic, measured)", depth.baseline);
  const auto published_row = [](const std::string& name, const published::DepthRow& v) {
    std::string row = "| " + name + " |";
    for (const double x : v) {
      char c[16];
      std::snprintf(c, sizeof(c), " %.3f |", x);
      row += c;
    }
    return row + "\n";
  };
  table += published_row("SfMLearner paper, KITTI (published)", published::kSfmLearnerKitti);
  table += published_row("train set mean, KITTI (published)", published::kTrainSetMeanKitti);
  const double paper_abs_rel = published::kSfmLearnerKitti[0], mean_abs_rel = published::kTrainSetMeanKitti[0];
  const double paper_ate = published::kSfmLearnerPose[0], mean_ate = published::kMeanOdometry[0];
  if (pose_model) {
    std::snprintf(b, sizeof(b),
                  "\nPose, synthetic odometry sequence (5-frame snippets, ATE after scale alignment, %lld snippets)\n"
                  "| method | ATE |\n|---|---|\n| ours (synthetic, measured) | %.4f +- %.4f |\n"
                  "| mean odometry (synthetic, measured) | %.4f +- %.4f |\n"
                  "| SfMLearner paper, KITTI seq 09 (published) | %.3f +- %.3f |\n"
                  "| mean odometry, KITTI seq 09 (published) | %.3f +- %.3f |\n",
                  static_cast<long long>(pose.ate.count), pose.ate.mean, pose.ate.std, pose.mean_odometry.mean,
                  pose.mean_odometry.std, paper_ate, published::kSfmLearnerPose[1], mean_ate,
                  published::kMeanOdometry[1]);
    table += b;
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const bool depth_floor = depth.mean.abs_rel <= 0.6 * depth.baseline.abs_rel && depth.mean.a1 > depth.baseline.a1;
  const bool pose_floor = pose_model && pose.ate.mean <= 0.7 * pose.mean_odometry.mean;
  // How hard the world's baselines are next to KITTI's, and how far the
  // recipe gets relative to them (the paper: 0.45 x for depth, 0.66 x for pose).
  std::snprintf(b, sizeof(b),
                "\nRatios to the baselines: depth abs_rel %.2f x mean depth (paper on KITTI: %.3f / %.3f = %.2f x; "
                "the floor 0.6 x)",
                depth.mean.abs_rel / std::max(depth.baseline.abs_rel, 1e-9), paper_abs_rel, mean_abs_rel,
                paper_abs_rel / mean_abs_rel);
  table += b;
  if (pose_model) {
    std::snprintf(b, sizeof(b), ", pose ATE %.2f x mean odometry (paper on KITTI 09: %.3f / %.3f = %.2f x; the floor 0.7 x)",
                  pose.ate.mean / std::max(pose.mean_odometry.mean, 1e-9), paper_ate, mean_ate, paper_ate / mean_ate);
    table += b;
  }
  std::snprintf(b, sizeof(b),
                "\nThe world's baselines next to KITTI's: mean depth abs_rel %.3f (KITTI Eigen %.3f)%s",
                depth.baseline.abs_rel, mean_abs_rel, pose_model ? "" : "\n");
  table += b;
  if (pose_model) {
    std::snprintf(b, sizeof(b), ", mean odometry ATE %.4f (KITTI 09 %.3f)\n", pose.mean_odometry.mean, mean_ate);
    table += b;
  }
  // Is the world as learnable as a street? This run's ratio at 1000 steps on
  // this held-out drive (a street not seen in training), next to what the
  // shipped depth recipe (configs/demo.yaml of 3d4edc3) reached on one
  // drive's own street, synthetic and real (scripts/same_street.sh: frames
  // 0..99 trained, 100..140 scored; docs/EXPERIMENTS.md E252, E253).
  for (const auto& c : curve) {
    if (c.step != 1000 || c.abs_rel < 0) continue;
    std::snprintf(b, sizeof(b),
                  "At 1000 steps: depth abs_rel %.2f x this world's mean-depth baseline on its held-out drive (the "
                  "same depth recipe at 1000 steps on one drive's own street: 0.67 x on a synthetic drive, 0.50 x on "
                  "the real KITTI drive 0013)\n",
                  c.abs_rel / std::max(depth.baseline.abs_rel, 1e-9));
    table += b;
  }
  if (pose_model && pose.negative_scale > 0) {
    std::snprintf(b, sizeof(b), "Warning: %lld of %lld pose snippets fit with a negative scale (motion backwards)\n",
                  static_cast<long long>(pose.negative_scale), static_cast<long long>(pose.ate.count));
    table += b;
  }
  if (!curve.empty()) {
    table += "\nLearning curve (held-out, pictures/learning_curve.png):\n| step | depth abs_rel | pose ATE |\n|---|---|---|\n";
    auto cell = [](double v) {
      char c[32];
      std::snprintf(c, sizeof(c), "%.4f", v);
      return v >= 0 ? std::string(c) : std::string("-");
    };
    for (const auto& c : curve) table += "| " + std::to_string(c.step) + " | " + cell(c.abs_rel) + " | " + cell(c.ate) + " |\n";
  }
  std::string pose_line;
  if (two_models) {
    char l[256];
    std::snprintf(l, sizeof(l), "; pose model (%s): steps %lld..%lld, total loss %.4f -> %.4f", pose_config_path.c_str(),
                  static_cast<long long>(pose_ts.start_step), static_cast<long long>(pose_ts.end_step),
                  pose_ts.first_total, pose_ts.last_total);
    pose_line = l;
  }
  std::snprintf(b, sizeof(b),
                "\nTraining: steps %lld..%lld, total loss %.4f -> %.4f, photometric %.4f -> %.4f%s\n"
                "Floors: depth abs_rel <= 0.6 x baseline and a1 above it: %s; pose ATE <= 0.7 x mean odometry: %s\n"
                "Models (TorchScript): %s, %s\n"
                "Demo time %.1f s. Everything is in %s\n",
                static_cast<long long>(ts.start_step), static_cast<long long>(ts.end_step), ts.first_total,
                ts.last_total, ts.first_photometric, ts.last_photometric, pose_line.c_str(), depth_floor ? "met" : "NOT met",
                pose_model ? (pose_floor ? "met" : "NOT met") : "n/a (3-frame model)", exported.depth_model.c_str(),
                exported.pose_model.c_str(), seconds, root.c_str());
  table += b;

  nlohmann::json j;
  j["depth"] = {{"ours", eval::depth_metrics_json(depth.mean)},
                {"train_set_mean", eval::depth_metrics_json(depth.baseline)},
                {"images", depth.images}};
  if (pose_model) {
    j["pose"] = {{"ate_mean", pose.ate.mean},
                 {"ate_std", pose.ate.std},
                 {"mean_odometry_ate_mean", pose.mean_odometry.mean},
                 {"mean_odometry_ate_std", pose.mean_odometry.std},
                 {"snippets", pose.ate.count},
                 {"t_err_percent", pose.odometry.t_err_percent},
                 {"r_err_deg_per_100m", pose.odometry.r_err_deg_per_100m},
                 {"run", two_models ? "run_pose" : "run"}};
  }
  j["training"] = {{"start_step", ts.start_step},
                   {"end_step", ts.end_step},
                   {"first_total", ts.first_total},
                   {"last_total", ts.last_total},
                   {"first_photometric", ts.first_photometric},
                   {"last_photometric", ts.last_photometric},
                   {"ranks", ranks}};
  if (two_models) {
    j["training_pose"] = {{"config", pose_config_path},
                          {"start_step", pose_ts.start_step},
                          {"end_step", pose_ts.end_step},
                          {"first_total", pose_ts.first_total},
                          {"last_total", pose_ts.last_total}};
  }
  j["floors"] = {{"depth", depth_floor}, {"pose", pose_floor}};
  j["learning_curve"] = nlohmann::json::array();
  for (const auto& c : curve) {
    nlohmann::json point{{"step", c.step}};
    if (c.abs_rel >= 0) point["abs_rel"] = c.abs_rel;
    if (c.ate >= 0) point["ate"] = c.ate;
    j["learning_curve"].push_back(point);
  }
  j["seconds"] = seconds;
  j["models"] = {{"depth", exported.depth_model}, {"pose", exported.pose_model}};
  j["published_kitti"] = {{"paper_abs_rel", published::kSfmLearnerKitti[0]},
                          {"paper_a1", published::kSfmLearnerKitti[4]},
                          {"paper_ate_09", published::kSfmLearnerPose[0]},
                          {"paper_ate_10", published::kSfmLearnerPose[2]}};
  DemoResult r;
  r.seconds = seconds;
  r.table = table;
  r.results_json = (root / "results.json").string();
  write_file_atomic(r.results_json, j.dump(2) + "\n");
  write_file_atomic((root / "results.md").string(), table);
  return r;
}

}  // namespace sfm
