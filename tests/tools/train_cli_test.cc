// `sfmlearner train` through the command line, as a user runs it.
#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <iostream>
#include <sstream>

#include "sfmlearner/core/checkpoint.h"
#include "sfmlearner/core/text_io.h"
#include "sfmlearner/data/dataset.h"
#include "sfmlearner/io/npy.h"
#include "sfmlearner/io/visualize.h"
#include "sfmlearner/train/heldout.h"
#include "sfmlearner/train/trainer.h"
#include "tests/synthetic_snippets.h"
#include "tests/test_util.h"

namespace sfm {
namespace {

using sfm::testing::run_cli;
using sfm::testing::TempDir;

std::vector<std::pair<int64_t, double>> photometric_column(const std::filesystem::path& csv) {
  std::ifstream in(csv);
  std::string line;
  std::getline(in, line);
  std::vector<std::pair<int64_t, double>> out;
  while (std::getline(in, line)) {
    std::stringstream ss(line);
    std::string step, total, photo;
    std::getline(ss, step, ',');
    std::getline(ss, total, ',');
    std::getline(ss, photo, ',');
    out.emplace_back(std::stoll(step), std::stod(photo));
  }
  return out;
}

std::string write_config(const TempDir& dir, const std::string& body) {
  const auto path = dir / "config.yaml";
  std::ofstream(path) << body;
  return path.string();
}

TEST(TrainCli, PhotometricLossFallsWithinAFewHundredSteps) {
  TempDir dir;
  sfm::testing::write_synthetic_snippets(dir / "data", 40, 3, 64, 208);
  const auto cfg = write_config(dir, "data: {root: " + (dir / "data").string() +
                                         ", height: 64, width: 208, num_workers: 1}\n"
                                         "model: {width_mult: 0.25}\n"
                                         "loss: {exp_weight: 0}\n"
                                         "optim: {batch_size: 4, lr: 0.001}\n"
                                         "train: {steps: 250, device: cpu, log_every: 25, val_every: 125, "
                                         "checkpoint_every: 125, image_every: 125}\n");
  const auto r = run_cli("train --config " + cfg + " --out " + (dir / "run").string() + " --no-progress");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto col = photometric_column(dir / "run" / "metrics.csv");
  ASSERT_EQ(col.size(), 11u);  // step 1 (the untrained networks), then every 25 steps
  std::printf("photometric loss: first window %.4f, last window %.4f\n", col.front().second, col.back().second);
  EXPECT_LT(col.back().second, 0.6 * col.front().second);
  for (const char* f : {"config.yaml", "metrics.jsonl", "val.csv", "best.pt", "ckpt_00000250.pt"}) {
    EXPECT_TRUE(std::filesystem::exists(dir / "run" / f)) << f;
  }
  // TensorBoard files are readable by an independent reader.
  if (std::filesystem::exists("/usr/bin/python3")) {
    std::string events;
    for (const auto& e : std::filesystem::directory_iterator(dir / "run"))
      if (e.path().filename().string().rfind("events.out.tfevents", 0) == 0) events = e.path().string();
    const auto tb = sfm::testing::run_shell("/usr/bin/python3 " + std::string(SFM_SOURCE_DIR) +
                                            "/tests/tools/read_tfevents.py " + events);
    ASSERT_EQ(tb.exit_code, 0) << tb.output;
    for (const char* tag : {"loss/total", "loss/photometric", "loss/explainability", "loss/smoothness", "\"lr\"",
                            "image/target", "image/warped_source_0", "image/warped_source_1", "image/disparity"}) {
      EXPECT_NE(tb.output.find(tag), std::string::npos) << tag;
    }
  }
}

TEST(TrainCli, ResumeThroughTheCommandLineIsBitExact) {
  TempDir dir;
  sfm::testing::write_synthetic_snippets(dir / "data", 10, 3, 32, 64);
  const auto cfg = write_config(dir, "data: {root: " + (dir / "data").string() + ", height: 32, width: 64}\n"
                                         "model: {width_mult: 0.125}\n"
                                         "optim: {batch_size: 2}\n"
                                         "train: {steps: 8, device: cpu, log_every: 2, checkpoint_every: 4}\n");
  ASSERT_EQ(run_cli("train --config " + cfg + " --out " + (dir / "a").string()).exit_code, 0);
  ASSERT_EQ(run_cli("train --config " + cfg + " --out " + (dir / "b").string() + " --set train.steps=4").exit_code, 0);
  const auto r = run_cli("train --config " + cfg + " --out " + (dir / "b").string() + " --resume");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("resumed from"), std::string::npos) << r.output;
  auto params = [](const std::filesystem::path& p) {
    Trainer t(checkpoint_config(p.string()), torch::kCPU);
    t.load_checkpoint(p.string());
    return t.parameters();
  };
  const auto a = params(dir / "a" / "ckpt_00000008.pt"), b = params(dir / "b" / "ckpt_00000008.pt");
  for (size_t i = 0; i < a.size(); ++i) EXPECT_TRUE(torch::equal(a[i], b[i])) << i;

  // With optim.ema_decay, or optim.average_from's mean from step 3 (in force
  // when the first run stops at 4), the checkpoint's networks are the average,
  // and the resumed run's average and training weights are the straight run's.
  for (const std::string kind : {"ema", "mean"}) {
    const std::string avg = kind == "ema" ? " --set optim.ema_decay=0.5" : " --set optim.average_from=3";
    const auto c_dir = dir / ("c_" + kind), d_dir = dir / ("d_" + kind);
    ASSERT_EQ(run_cli("train --config " + cfg + " --out " + c_dir.string() + avg).exit_code, 0);
    ASSERT_EQ(run_cli("train --config " + cfg + " --out " + d_dir.string() + avg + " --set train.steps=4").exit_code,
              0);
    const auto resumed = run_cli("train --config " + cfg + " --out " + d_dir.string() + avg + " --resume");
    ASSERT_EQ(resumed.exit_code, 0) << resumed.output;
    auto averaged = [](const std::filesystem::path& p) {
      const auto nets = load_trained_networks(p.string());
      auto out = nets.disp->parameters();
      const auto q = nets.pose->parameters();
      out.insert(out.end(), q.begin(), q.end());
      return out;
    };
    const auto c = params(c_dir / "ckpt_00000008.pt"), d = params(d_dir / "ckpt_00000008.pt");
    const auto ca = averaged(c_dir / "ckpt_00000008.pt"), da = averaged(d_dir / "ckpt_00000008.pt");
    bool averaging = false;
    for (size_t i = 0; i < c.size(); ++i) {
      EXPECT_TRUE(torch::equal(c[i], d[i])) << kind << " " << i;
      EXPECT_TRUE(torch::equal(ca[i], da[i])) << kind << " " << i;
      averaging = averaging || !torch::equal(ca[i], c[i]);
    }
    EXPECT_TRUE(averaging) << kind << ": the exported networks are the training weights";
  }
  EXPECT_EQ(checkpoint_config((dir / "c_ema" / "ckpt_00000008.pt").string()).optim.ema_decay, 0.5);
  EXPECT_EQ(checkpoint_config((dir / "c_mean" / "ckpt_00000008.pt").string()).optim.average_from, 3);

  // optim.optimizer: adamw resumes exactly too: its moments are in the checkpoint.
  const std::string adamw = " --set optim.optimizer=adamw --set optim.weight_decay=0.01";
  ASSERT_EQ(run_cli("train --config " + cfg + " --out " + (dir / "e").string() + adamw).exit_code, 0);
  ASSERT_EQ(run_cli("train --config " + cfg + " --out " + (dir / "f").string() + adamw + " --set train.steps=4").exit_code,
            0);
  const auto w = run_cli("train --config " + cfg + " --out " + (dir / "f").string() + adamw + " --resume");
  ASSERT_EQ(w.exit_code, 0) << w.output;
  const auto e = params(dir / "e" / "ckpt_00000008.pt"), f = params(dir / "f" / "ckpt_00000008.pt");
  bool differs_from_adam = false;
  for (size_t i = 0; i < e.size(); ++i) {
    EXPECT_TRUE(torch::equal(e[i], f[i])) << "adamw " << i;
    differs_from_adam = differs_from_adam || !torch::equal(e[i], a[i]);
  }
  EXPECT_TRUE(differs_from_adam) << "optim.optimizer=adamw trained as Adam";
  EXPECT_EQ(checkpoint_config((dir / "e" / "ckpt_00000008.pt").string()).optim.optimizer, Optimizer::AdamW);
}

// train.max_seconds: a time budget ends the run at the step that spends it,
// with that step's checkpoint and its log row, as a run that reached train.steps.
TEST(TrainCli, ATimeBudgetEndsTheRunWithACheckpointOfItsLastStep) {
  TempDir dir;
  sfm::testing::write_synthetic_snippets(dir / "data", 10, 3, 32, 64);
  const auto cfg = write_config(dir, "data: {root: " + (dir / "data").string() + ", height: 32, width: 64}\n"
                                         "model: {width_mult: 0.125}\n"
                                         "optim: {batch_size: 2}\n"
                                         "train: {steps: 100000, max_seconds: 0.001, device: cpu, log_every: 50, "
                                         "checkpoint_every: 1000, val_every: 0}\n");
  const auto r = run_cli("train --config " + cfg + " --out " + (dir / "a").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("train.max_seconds (0 s) spent at step 1 of 100000"), std::string::npos) << r.output;
  EXPECT_TRUE(std::filesystem::exists(dir / "a" / "ckpt_00000001.pt"));
  const auto bad = run_cli("train --config " + cfg + " --set train.max_seconds=-1");
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_NE(bad.output.find("train.max_seconds"), std::string::npos) << bad.output;
}

std::vector<std::vector<std::string>> csv_rows(const std::filesystem::path& csv) {
  std::ifstream in(csv);
  std::string line;
  std::vector<std::vector<std::string>> rows;
  while (std::getline(in, line)) {
    std::vector<std::string> cells;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) cells.push_back(cell);
    if (!line.empty() && line.back() == ',') cells.push_back("");
    rows.push_back(cells);
  }
  return rows;
}

// The learning curve: eval.* names a held-out test list and odometry
// sequence; the trainer scores its networks on them with eval-depth's and
// eval-pose's code at step 0 and every eval.every steps.
TEST(TrainCli, HeldOutEvaluationLogsTheLearningCurve) {
  TempDir dir;
  sfm::testing::write_synthetic_snippets(dir / "data", 12, 5, 64, 208);
  ASSERT_EQ(run_cli("synth --out " + (dir / "raw").string() +
                    " --frames 12 --width 416 --height 128 --cameras 2 --drive 7 --trajectory drive --seed 3")
                .exit_code,
            0);
  ASSERT_EQ(run_cli("synth --out " + (dir / "odom").string() +
                    " --layout kitti_odometry --sequence 00 --frames 12 --width 416 --height 128 --cameras 2 "
                    "--trajectory drive --seed 4")
                .exit_code,
            0);
  auto frames = [&](std::initializer_list<int> fs) {
    std::string s;
    char b[128];
    for (int f : fs) {
      std::snprintf(b, sizeof(b), "2011_09_26/2011_09_26_drive_0007_sync/image_02/data/%010d.png\n", f);
      s += b;
    }
    return s;
  };
  std::ofstream(dir / "test.txt") << frames({3, 6, 9});
  std::ofstream(dir / "train.txt") << frames({0, 4, 8, 11});
  const auto cfg = write_config(
      dir, "data: {root: " + (dir / "data").string() + ", seq_length: 5, height: 64, width: 208, num_workers: 0}\n"
           "model: {width_mult: 0.25}\nloss: {exp_weight: 0}\noptim: {batch_size: 2, lr: 2.0e-4, warmup_steps: 4}\n"
           "train: {steps: 6, device: cpu, log_every: 2, checkpoint_every: 3, val_every: 0, image_every: 0}\n"
           "eval: {every: 2, kitti_dir: " + (dir / "raw").string() + ", test_files: " + (dir / "test.txt").string() +
           ", train_files: " + (dir / "train.txt").string() + ", odometry_dir: " + (dir / "odom").string() +
           ", sequence: '00'}\n");
  const auto run = dir / "run";
  const auto r = run_cli("train --config " + cfg + " --out " + run.string() + " --no-progress");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("step 0: held-out depth abs_rel"), std::string::npos) << r.output;

  const auto rows = csv_rows(run / "heldout.csv");
  ASSERT_EQ(rows.size(), 5u);  // header, steps 0, 2, 4, 6
  EXPECT_EQ(rows[0][0], "step");
  EXPECT_EQ(rows[0][1], "abs_rel");
  EXPECT_EQ(rows[0][8], "ate");
  EXPECT_EQ(rows[0][11], "depth_range");
  for (size_t i = 1; i < rows.size(); ++i) {
    ASSERT_EQ(rows[i].size(), 12u) << i;
    EXPECT_EQ(std::stoll(rows[i][0]), 2 * static_cast<int64_t>(i - 1));
    const double abs_rel = std::stod(rows[i][1]), a1 = std::stod(rows[i][5]), ate = std::stod(rows[i][8]);
    EXPECT_GT(abs_rel, 0.0);
    EXPECT_LT(abs_rel, 3.0);
    EXPECT_GE(a1, 0.0);
    EXPECT_LE(a1, 1.0);
    EXPECT_GT(ate, 0.0);
  }
  // The curve as the library reads it back, and drawn beside the run: two
  // panels (depth and pose), so 1050 x 400.
  const auto curve = read_learning_curve(run / "heldout.csv");
  ASSERT_EQ(curve.size(), 4u);
  for (size_t i = 0; i < curve.size(); ++i) {
    EXPECT_EQ(curve[i].step, 2 * static_cast<int64_t>(i));
    EXPECT_NEAR(curve[i].abs_rel, std::stod(rows[i + 1][1]), 1e-9);
    EXPECT_NEAR(curve[i].ate, std::stod(rows[i + 1][8]), 1e-9);
  }
  const cv::Mat picture = cv::imread((run / "learning_curve.png").string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(picture.empty());
  EXPECT_EQ(picture.size(), cv::Size(1050, 400));
  // metrics.csv carries the same numbers at the evaluated steps, and none at step 1.
  const auto metrics = csv_rows(run / "metrics.csv");
  ASSERT_EQ(metrics.size(), 5u);  // header, steps 1, 2, 4, 6
  EXPECT_EQ(metrics[0][9], "trans_mean");
  EXPECT_EQ(metrics[0][10], "heldout_abs_rel");
  EXPECT_EQ(metrics[0][12], "heldout_ate");
  EXPECT_EQ(metrics[1][0], "1");
  EXPECT_TRUE(metrics[1][10].empty());
  EXPECT_GT(std::stod(metrics[1][9]), 0.0);  // the predicted translation's mean length, from the first step
  // optim.warmup_steps: 4 raises the rate linearly to optim.lr by step 4.
  EXPECT_EQ(metrics[0][5], "lr");
  EXPECT_NEAR(std::stod(metrics[1][5]), 0.5e-4, 1e-9);  // step 1
  EXPECT_NEAR(std::stod(metrics[2][5]), 1.0e-4, 1e-9);  // step 2
  EXPECT_NEAR(std::stod(metrics[3][5]), 2.0e-4, 1e-9);  // step 4
  EXPECT_NEAR(std::stod(metrics[4][5]), 2.0e-4, 1e-9);  // step 6
  for (size_t i = 2; i < metrics.size(); ++i) {
    EXPECT_EQ(metrics[i][0], rows[i][0]);
    EXPECT_NEAR(std::stod(metrics[i][10]), std::stod(rows[i][1]), 1e-5);
    EXPECT_NEAR(std::stod(metrics[i][12]), std::stod(rows[i][8]), 1e-5);
  }
  // The same code as the eval commands: eval-depth and eval-pose on the last
  // checkpoint give the last row's numbers.
  const auto ed = run_cli("eval-depth --kitti-dir " + (dir / "raw").string() + " --test-files " +
                          (dir / "test.txt").string() + " --checkpoint " + (run / "ckpt_00000006.pt").string() +
                          " --out " + (dir / "ed").string());
  ASSERT_EQ(ed.exit_code, 0) << ed.output;
  const auto ed_json = read_text_file((dir / "ed" / "summary.json").string());
  const double ed_abs_rel = std::stod(ed_json.substr(ed_json.find("\"abs_rel\":") + 10));
  EXPECT_NEAR(ed_abs_rel, std::stod(rows[4][1]), 1e-5);
  EXPECT_NEAR(std::stod(ed_json.substr(ed_json.find("\"range\":") + 8)), std::stod(rows[4][11]), 1e-5);
  // --post-process, through the command line: with frame 6 replaced by frame 3
  // mirrored, the post-processed depth of frame 6 is frame 3's mirrored, which
  // the network alone does not give.
  namespace fs = std::filesystem;
  fs::copy(dir / "raw", dir / "raw_mirror", fs::copy_options::recursive);
  const auto image_dir = dir / "raw_mirror/2011_09_26/2011_09_26_drive_0007_sync/image_02/data";
  cv::Mat frame3 = cv::imread((image_dir / "0000000003.png").string(), cv::IMREAD_COLOR), mirror;
  ASSERT_FALSE(frame3.empty());
  cv::flip(frame3, mirror, 1);
  ASSERT_TRUE(cv::imwrite((image_dir / "0000000006.png").string(), mirror));
  auto mirrored_pair = [&](const std::string& flag) {
    const auto out = dir / ("pp" + flag);
    const auto e = run_cli("eval-depth --kitti-dir " + (dir / "raw_mirror").string() + " --test-files " +
                           (dir / "test.txt").string() + " --checkpoint " + (run / "ckpt_00000006.pt").string() +
                           " --out " + out.string() + " " + flag);
    EXPECT_EQ(e.exit_code, 0) << e.output;
    const auto p = read_npy((out / "predictions.npy").string());
    const int64_t h = p.shape[1], w = p.shape[2];
    double worst = 0, scale = 0;
    for (int64_t y = 0; y < h; ++y)
      for (int64_t x = 0; x < w; ++x) {
        const float a = p.data[static_cast<size_t>(y * w + x)], b = p.data[static_cast<size_t>(h * w + y * w + w - 1 - x)];
        worst = std::max(worst, static_cast<double>(std::abs(a - b)));
        scale = std::max(scale, static_cast<double>(std::abs(a)));
      }
    return worst / scale;
  };
  EXPECT_LT(mirrored_pair("--post-process"), 1e-4);
  EXPECT_GT(mirrored_pair(""), 1e-3);
  // Given depths have no mirrored prediction to blend: refused, not ignored.
  const auto given = run_cli("eval-depth --kitti-dir " + (dir / "raw_mirror").string() + " --test-files " +
                             (dir / "test.txt").string() + " --predictions " + (dir / "pp" / "predictions.npy").string() +
                             " --post-process");
  EXPECT_EQ(given.exit_code, 1) << given.output;
  EXPECT_NE(given.output.find("--post-process runs the network on each mirrored image; given --predictions have none"),
            std::string::npos)
      << given.output;
  const auto ep = run_cli("eval-pose --odometry-dir " + (dir / "odom").string() + " --sequence 00 --checkpoint " +
                          (run / "ckpt_00000006.pt").string() + " --out " + (dir / "ep").string());
  ASSERT_EQ(ep.exit_code, 0) << ep.output;
  const auto ep_json = read_text_file((dir / "ep" / "summary.json").string());
  EXPECT_NEAR(std::stod(ep_json.substr(ep_json.find("\"ate_mean\":") + 11)), std::stod(rows[4][8]), 1e-5);
  // Refined by direct photometric alignment with the checkpoint's own DispNet:
  // the snippets change, the table and files are written as before.
  const auto refined = run_cli("eval-pose --odometry-dir " + (dir / "odom").string() + " --sequence 00 --checkpoint " +
                               (run / "ckpt_00000006.pt").string() + " --refine-steps 3 --refine-levels 2 --out " +
                               (dir / "ep_refined").string());
  ASSERT_EQ(refined.exit_code, 0) << refined.output;
  EXPECT_NE(refined.output.find("| ours |"), std::string::npos) << refined.output;
  EXPECT_NE(read_text_file((dir / "ep_refined" / "pred_snippets" / "000000.txt").string()),
            read_text_file((dir / "ep" / "pred_snippets" / "000000.txt").string()));
  // An exported pose model has no DispNet: the error says what to give.
  ASSERT_EQ(run_cli("export --checkpoint " + (run / "ckpt_00000006.pt").string() + " --out " + (dir / "x").string())
                .exit_code,
            0);
  const auto no_depth = run_cli("eval-pose --odometry-dir " + (dir / "odom").string() + " --sequence 00 --model " +
                                (dir / "x" / "pose.pt").string() + " --refine-steps 3");
  EXPECT_EQ(no_depth.exit_code, 1);
  EXPECT_NE(no_depth.output.find("--refine-steps needs a depth network: --depth-model"), std::string::npos)
      << no_depth.output;
  const auto with_depth = run_cli("eval-pose --odometry-dir " + (dir / "odom").string() + " --sequence 00 --model " +
                                  (dir / "x" / "pose.pt").string() + " --depth-model " +
                                  (dir / "x" / "depth.pt").string() + " --refine-steps 3 --refine-levels 2");
  EXPECT_EQ(with_depth.exit_code, 0) << with_depth.output;
  const auto baselines = read_text_file((run / "heldout_baselines.json").string());
  EXPECT_NE(baselines.find("\"mean_depth\""), std::string::npos) << baselines;
  EXPECT_NE(baselines.find("\"mean_odometry\""), std::string::npos) << baselines;

  // A resumed run continues the curve without repeating a step. Here the
  // picture cannot be written (a folder holds its name): a warning, and the
  // run goes on to its last checkpoint.
  fs::remove(run / "learning_curve.png");
  fs::create_directories(run / "learning_curve.png" / "in_the_way");
  const auto more = run_cli("train --config " + cfg + " --out " + run.string() + " --resume --set train.steps=8");
  ASSERT_EQ(more.exit_code, 0) << more.output;
  EXPECT_NE(more.output.find("the learning curve was not drawn"), std::string::npos) << more.output;
  EXPECT_TRUE(fs::exists(run / "ckpt_00000008.pt"));
  const auto after = csv_rows(run / "heldout.csv");
  ASSERT_EQ(after.size(), 6u);  // steps 0, 2, 4, 6, 8
  EXPECT_EQ(after[5][0], "8");
  EXPECT_EQ(after[4][0], "6");
  for (const auto& e : fs::directory_iterator(run))
    EXPECT_EQ(e.path().filename().string().find(".tmp."), std::string::npos) << e.path();
}

// The distances of a 5-frame TUM snippet's frames from its middle frame (the target).
std::vector<double> distances_from_target(const std::filesystem::path& snippet) {
  std::istringstream in(read_text_file(snippet.string()));
  std::vector<std::array<double, 3>> p;
  for (std::string line; std::getline(in, line);) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream row(line);
    double t, x, y, z;
    row >> t >> x >> y >> z;
    p.push_back({x, y, z});
  }
  std::vector<double> d;
  for (const auto& q : p) d.push_back(std::hypot(q[0] - p[2][0], q[1] - p[2][1], q[2] - p[2][2]));
  return d;
}

// model.pose_motion: vehicle_constant_speed trains PoseExpNet whose snippets
// move at one speed (the source k frames away at k times one frame's
// distance), through the checkpoint and the exported model alike; and
// eval-pose --refine-motion vehicle fits that model to a free network's guess.
TEST(TrainCli, VehiclePoseMotionMovesTheSnippetAtOneSpeed) {
  TempDir dir;
  sfm::testing::write_synthetic_snippets(dir / "data", 8, 5, 64, 208);
  ASSERT_EQ(run_cli("synth --out " + (dir / "odom").string() +
                    " --layout kitti_odometry --sequence 00 --frames 10 --width 416 --height 128 --cameras 2 "
                    "--trajectory drive --seed 4")
                .exit_code,
            0);
  const auto cfg = write_config(
      dir, "data: {root: " + (dir / "data").string() + ", seq_length: 5, height: 64, width: 208, num_workers: 0}\n"
           "model: {width_mult: 0.25, pose_motion: vehicle_constant_speed, pose_init_speed: 0.05}\n"
           "loss: {exp_weight: 0}\noptim: {batch_size: 2}\n"
           "train: {steps: 3, device: cpu, log_every: 1, checkpoint_every: 3, val_every: 0, image_every: 0}\n");
  const auto run = dir / "run";
  const auto r = run_cli("train --config " + cfg + " --out " + run.string() + " --no-progress");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string odom = " --odometry-dir " + (dir / "odom").string() + " --sequence 00";
  // How far a snippet's distances are from one speed, relative to one frame's
  // distance once the TUM files' six decimals (up to 2e-6 on a distance) are
  // allowed for.
  auto off_one_speed = [](const std::filesystem::path& snippets) {
    double worst = 0;
    for (const char* name : {"000000.txt", "000003.txt"}) {
      const auto d = distances_from_target(snippets / name);
      EXPECT_EQ(d.size(), 5u) << name;
      if (d.size() != 5) return 1.0;
      EXPECT_GT(d[3], 1e-4) << name << ": too short a motion to tell";
      auto off = [&](double a, double b) { return std::max(0.0, std::abs(a - b) - 4e-6) / d[3]; };
      worst = std::max({worst, off(d[1], d[3]), off(d[0], 2 * d[3]), off(d[4], 2 * d[3])});
    }
    return worst;
  };
  auto check_one_speed = [&](const std::filesystem::path& snippets) { EXPECT_LT(off_one_speed(snippets), 1e-3); };
  const auto ep = run_cli("eval-pose" + odom + " --checkpoint " + (run / "ckpt_00000003.pt").string() + " --out " +
                          (dir / "ep").string());
  ASSERT_EQ(ep.exit_code, 0) << ep.output;
  check_one_speed(dir / "ep" / "pred_snippets");
  ASSERT_EQ(run_cli("export --checkpoint " + (run / "ckpt_00000003.pt").string() + " --out " + (dir / "x").string())
                .exit_code,
            0);
  const auto ex = run_cli("eval-pose" + odom + " --model " + (dir / "x" / "pose.pt").string() + " --out " +
                          (dir / "ex").string());
  ASSERT_EQ(ex.exit_code, 0) << ex.output;
  auto ate_of = [](const std::string& json) { return std::stod(json.substr(json.find("\"ate_mean\":") + 11)); };
  EXPECT_NEAR(ate_of(read_text_file((dir / "ex" / "summary.json").string())),
              ate_of(read_text_file((dir / "ep" / "summary.json").string())), 1e-6);

  // A free network (at rest, so nothing but the motion model could make
  // one speed) does not move at one speed; refined with the vehicle model,
  // its snippets do.
  const auto free_run = dir / "free";
  ASSERT_EQ(run_cli("train --config " + cfg + " --out " + free_run.string() +
                    " --no-progress --set model.pose_motion=free --set model.pose_init_speed=0")
                .exit_code,
            0);
  ASSERT_EQ(run_cli("eval-pose" + odom + " --checkpoint " + (free_run / "ckpt_00000003.pt").string() + " --out " +
                    (dir / "ef").string())
                .exit_code,
            0);
  EXPECT_GT(off_one_speed(dir / "ef" / "pred_snippets"), 1e-2);
  const auto ref = run_cli("eval-pose" + odom + " --checkpoint " + (free_run / "ckpt_00000003.pt").string() +
                           " --refine-steps 3 --refine-levels 2 --refine-motion vehicle --out " +
                           (dir / "ref").string());
  ASSERT_EQ(ref.exit_code, 0) << ref.output;
  check_one_speed(dir / "ref" / "pred_snippets");
  const auto bad = run_cli("eval-pose" + odom + " --checkpoint " + (free_run / "ckpt_00000003.pt").string() +
                           " --refine-steps 3 --refine-motion car");
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_NE(bad.output.find("--refine-motion"), std::string::npos) << bad.output;
}

// eval.training_weights: a run that averages its weights also scores the
// weights it trains, and that curve is the curve of the same run without the
// average (training steps the same raw weights either way).
TEST(TrainCli, HeldOutCurveOfTheTrainingWeightsIsTheSameRunWithoutAveraging) {
  TempDir dir;
  sfm::testing::write_synthetic_snippets(dir / "data", 8, 3, 32, 104);
  ASSERT_EQ(run_cli("synth --out " + (dir / "raw").string() +
                    " --frames 8 --width 208 --height 64 --cameras 2 --drive 7 --trajectory drive --seed 3")
                .exit_code,
            0);
  std::ofstream(dir / "test.txt") << "2011_09_26/2011_09_26_drive_0007_sync/image_02/data/0000000002.png\n"
                                     "2011_09_26/2011_09_26_drive_0007_sync/image_02/data/0000000005.png\n";
  const auto cfg = write_config(
      dir, "data: {root: " + (dir / "data").string() + ", height: 32, width: 104, num_workers: 0}\n"
           "model: {width_mult: 0.25}\noptim: {batch_size: 2, lr: 1e-3}\n"
           "train: {steps: 6, device: cpu, log_every: 2, checkpoint_every: 6, val_every: 0, image_every: 0}\n"
           "eval: {every: 2, kitti_dir: " + (dir / "raw").string() + ", test_files: " + (dir / "test.txt").string() +
           "}\n");
  const auto plain = run_cli("train --config " + cfg + " --out " + (dir / "plain").string() + " --no-progress");
  ASSERT_EQ(plain.exit_code, 0) << plain.output;
  const auto averaged = run_cli("train --config " + cfg + " --out " + (dir / "avg").string() +
                                " --no-progress --set optim.ema_decay=0.5 --set eval.training_weights=true");
  ASSERT_EQ(averaged.exit_code, 0) << averaged.output;
  EXPECT_NE(averaged.output.find("step 6: held-out, the training weights: depth abs_rel"), std::string::npos)
      << averaged.output;
  EXPECT_FALSE(std::filesystem::exists(dir / "plain" / "heldout_training_weights.csv"));

  const auto reference = csv_rows(dir / "plain" / "heldout.csv");
  const auto average = csv_rows(dir / "avg" / "heldout.csv");
  const auto training = csv_rows(dir / "avg" / "heldout_training_weights.csv");
  ASSERT_EQ(reference.size(), 5u);  // header, steps 0, 2, 4, 6
  ASSERT_EQ(training.size(), reference.size());
  ASSERT_EQ(average.size(), reference.size());
  EXPECT_EQ(training[0], reference[0]);
  bool differs = false;
  for (size_t i = 1; i < reference.size(); ++i) {
    EXPECT_EQ(training[i][0], reference[i][0]);
    for (size_t col : {1, 5, 11}) {  // abs_rel, a1, depth_range
      EXPECT_NEAR(std::stod(training[i][col]), std::stod(reference[i][col]), 1e-5) << "row " << i << " col " << col;
    }
    differs = differs || std::abs(std::stod(average[i][1]) - std::stod(reference[i][1])) > 1e-4;
  }
  EXPECT_TRUE(differs) << "the averaged curve is the training weights' curve: the average was not scored";
  // The picture draws the training weights' curve beside the average's, in its own colour.
  auto second_curve_pixels = [](const std::filesystem::path& png) {
    const cv::Mat img = cv::imread(png.string(), cv::IMREAD_COLOR);
    EXPECT_FALSE(img.empty()) << png;
    cv::Mat mask;
    cv::inRange(img, sfm::kSecondCurve, sfm::kSecondCurve, mask);
    return cv::countNonZero(mask);
  };
  EXPECT_GT(second_curve_pixels(dir / "avg" / "learning_curve.png"), 100);
  EXPECT_EQ(second_curve_pixels(dir / "plain" / "learning_curve.png"), 0);

  // Without an average there are no other weights to score.
  const auto refused = run_cli("train --config " + cfg + " --out " + (dir / "bad").string() +
                               " --set eval.training_weights=true");
  EXPECT_EQ(refused.exit_code, 1);
  EXPECT_NE(refused.output.find("key 'eval.training_weights': expected optim.ema_decay > 0"), std::string::npos)
      << refused.output;
}

TEST(TrainCli, BadConfigsGiveOneLineErrorsWithTheKeyPath) {
  TempDir dir;
  const auto cfg = write_config(dir, "optim:\n  lr: 1e-4\n  learning_rate: 2\n");
  const auto r = run_cli("train --config " + cfg);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.output, "error: " + cfg + ": key 'optim.learning_rate': unknown key\n");
  const auto s = run_cli("train --config " + cfg + " --set optim.lr=fast");
  EXPECT_NE(s.output.find("key 'optim.lr': expected a number, got 'fast'"), std::string::npos) << s.output;
  const auto sgd = run_cli("train --config " + cfg + " --set optim.optimizer=sgd");
  EXPECT_EQ(sgd.exit_code, 1);
  EXPECT_NE(sgd.output.find("key 'optim.optimizer': expected adam or adamw, got sgd"), std::string::npos) << sgd.output;
  const auto gelu = run_cli("train --config " + cfg + " --set model.decoder_activation=gelu");
  EXPECT_EQ(gelu.exit_code, 1);
  EXPECT_NE(gelu.output.find("key 'model.decoder_activation': expected relu or elu, got gelu"), std::string::npos)
      << gelu.output;
  const auto tanh = run_cli("train --config " + cfg + " --set model.disp_output=tanh");
  EXPECT_NE(tanh.output.find("key 'model.disp_output': expected linear or log, got tanh"), std::string::npos)
      << tanh.output;
  const auto reflect = run_cli("train --config " + cfg + " --set model.decoder_padding=reflect");
  EXPECT_EQ(reflect.exit_code, 1);
  EXPECT_NE(reflect.output.find("key 'model.decoder_padding': expected zeros or replicate, got reflect"),
            std::string::npos)
      << reflect.output;
  const auto missing = run_cli("train --config " + (dir / "absent.yaml").string());
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_NE(missing.output.find("absent.yaml: file not found"), std::string::npos) << missing.output;
  const auto no_data = run_cli("train --config " + write_config(dir, "data: {root: " + (dir / "nope").string() + "}\n"));
  EXPECT_EQ(no_data.exit_code, 1);
  EXPECT_NE(no_data.output.find("prepared data folder not found"), std::string::npos) << no_data.output;
  const auto no_ckpt = run_cli("train --config " + write_config(dir, "data: {root: " + dir.path().string() + "}\n") +
                               " --resume --out " + (dir / "fresh").string());
  EXPECT_EQ(no_ckpt.exit_code, 1);
}

TEST(TrainCli, OneCorruptImageFailsFastByDefaultAndIsSkippedAndCountedOnRequest) {
  TempDir dir;
  sfm::testing::write_synthetic_snippets(dir / "data", 8, 3, 32, 64, /*val_fraction=*/0.0);
  const auto bad = dir / "data" / "seq_00" / "0000000003.jpg";
  std::ofstream(bad, std::ios::trunc) << "\xff\xd8 cut off";
  const auto cfg = write_config(dir, "data: {root: " + (dir / "data").string() +
                                         ", height: 32, width: 64, num_workers: 1}\n"
                                         "model: {width_mult: 0.25}\noptim: {batch_size: 2}\n"
                                         "train: {steps: 8, device: cpu, val_every: 0, checkpoint_every: 8}\n");
  // Fail fast: the first batch holding it stops the run, naming the file.
  auto r = run_cli("train --no-progress --config " + cfg + " --out " + (dir / "strict").string());
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("error: " + bad.string() + ": truncated JPEG"), std::string::npos) << r.output;
  EXPECT_FALSE(std::filesystem::exists(dir / "strict" / "ckpt_00000008.pt"));
  // skip: 8 steps of batch 2 over 8 snippets = 2 epochs (and the loader
  // reads ahead), so the one bad snippet is met more than once: warned about
  // once, by name, and counted once.
  r = run_cli("train --no-progress --config " + cfg + " --out " + (dir / "skip").string() +
              " --set data.on_bad_sample=skip");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("skipping an unreadable snippet (data.on_bad_sample: skip): " + bad.string()),
            std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("skipped 1 unreadable snippet(s) (data.on_bad_sample: skip)"), std::string::npos) << r.output;
  EXPECT_TRUE(std::filesystem::exists(dir / "skip" / "ckpt_00000008.pt"));
}

}  // namespace
}  // namespace sfm

namespace sfm {
namespace {

// train.oracle: pose. prepare carries the synthetic world's true poses into
// each snippet (<frame>_pose.txt: src_from_tgt per source), and training
// then warps with the true motion in metres instead of PoseExpNet's.
TEST(TrainCli, PoseOracleTrainsWithTheTrueMotionFromThePreparedSnippets) {
  TempDir dir;
  ASSERT_EQ(run_cli("synth --out " + (dir / "raw").string() +
                    " --frames 10 --width 416 --height 128 --cameras 2 --drive 1 --trajectory straight --speed 1.0 "
                    "--no-velodyne")
                .exit_code,
            0);
  const auto prep = run_cli("prepare --dataset kitti_raw_eigen --input " + (dir / "raw").string() + " --output " +
                            (dir / "data").string() + " --seq-length 3 --height 64 --width 208 --cameras 2");
  ASSERT_EQ(prep.exit_code, 0) << prep.output;
  // Straight ahead at 1 m per frame: the previous frame sees the target's
  // points 1 m farther (+z), the next 1 m nearer.
  const auto snippet = dir / "data" / "2011_09_26_drive_0001_sync_02";
  const auto rows = read_number_rows((snippet / "0000000004_pose.txt").string(), 12);
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_NEAR(rows[0][11], 1.0, 1e-6);
  EXPECT_NEAR(rows[1][11], -1.0, 1e-6);
  EXPECT_NEAR(rows[0][0], 1.0, 1e-9);
  EXPECT_NEAR(rows[0][3], 0.0, 1e-9);

  const std::string base = "data: {root: " + (dir / "data").string() +
                           ", height: 64, width: 208, num_workers: 0}\nmodel: {width_mult: 0.25}\nloss: {exp_weight: 0}\n"
                           "optim: {batch_size: 2}\ntrain: {steps: 2, device: cpu, log_every: 1, val_every: 0, "
                           "image_every: 0, checkpoint_every: 2";
  auto trans_mean_at_step_1 = [&](const std::string& out) {
    const auto rows = csv_rows(dir / out / "metrics.csv");
    EXPECT_EQ(rows.at(0).at(9), "trans_mean");
    return std::stod(rows.at(1).at(9));
  };
  const auto oracle = run_cli("train --config " + write_config(dir, base + ", oracle: pose}\n") + " --out " +
                              (dir / "oracle").string() + " --no-progress");
  ASSERT_EQ(oracle.exit_code, 0) << oracle.output;
  EXPECT_NEAR(trans_mean_at_step_1("oracle"), 0.05, 1e-5);  // every source is 1 m away, 0.05 units per metre
  const auto metric = run_cli("train --config " + write_config(dir, base + ", oracle: pose, oracle_scale: 1}\n") +
                              " --out " + (dir / "metric").string() + " --no-progress");
  ASSERT_EQ(metric.exit_code, 0) << metric.output;
  EXPECT_NEAR(trans_mean_at_step_1("metric"), 1.0, 1e-4);
  const auto learned = run_cli("train --config " + write_config(dir, base + "}\n") + " --out " +
                               (dir / "learned").string() + " --no-progress");
  ASSERT_EQ(learned.exit_code, 0) << learned.output;
  EXPECT_LT(trans_mean_at_step_1("learned"), 0.1);  // the untrained pose network: near zero
  // model.pose_init_speed: the untrained pose network starts at that forward motion per frame.
  std::string moving_config = base + "}\n";
  const std::string narrow = "width_mult: 0.25}";
  moving_config.replace(moving_config.find(narrow), narrow.size(), "width_mult: 0.25, pose_init_speed: 0.03}");
  const auto moving = run_cli("train --config " + write_config(dir, moving_config) + " --out " +
                              (dir / "moving").string() + " --no-progress");
  ASSERT_EQ(moving.exit_code, 0) << moving.output;
  EXPECT_NEAR(trans_mean_at_step_1("moving"), 0.03, 0.005);
  EXPECT_LT(trans_mean_at_step_1("learned"), 0.005);

  // Snippets without true poses: a one-line error that says where they come from.
  sfm::testing::write_synthetic_snippets(dir / "plain", 6, 3, 64, 208);
  const auto cfg = write_config(dir, "data: {root: " + (dir / "plain").string() +
                                         ", height: 64, width: 208, num_workers: 0}\nmodel: {width_mult: 0.25}\n"
                                         "train: {steps: 2, device: cpu, oracle: pose}\n");
  const auto bad = run_cli("train --config " + cfg + " --out " + (dir / "bad").string() + " --no-progress");
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_NE(bad.output.find("error: train.oracle: pose needs the true motion in every snippet"), std::string::npos)
      << bad.output;
}

// train.oracle: depth. prepare carries the synthetic world's dense true depth
// of each target into its snippet (<frame>_depth.png, nearest-neighbour at the
// snippet's size), and training then warps with it (in network units,
// oracle_scale per metre) instead of DispNet's while PoseExpNet learns.
TEST(TrainCli, DepthOracleTrainsThePoseNetworkOnTheTrueDepthFromThePreparedSnippets) {
  TempDir dir;
  ASSERT_EQ(run_cli("synth --out " + (dir / "raw").string() +
                    " --frames 10 --width 416 --height 128 --cameras 2 --drive 1 --trajectory straight --speed 1.0 "
                    "--no-velodyne")
                .exit_code,
            0);
  const auto prep = run_cli("prepare --dataset kitti_raw_eigen --input " + (dir / "raw").string() + " --output " +
                            (dir / "data").string() + " --seq-length 3 --height 64 --width 208 --cameras 2");
  ASSERT_EQ(prep.exit_code, 0) << prep.output;
  // The snippet's depth is the world's at the snippet's size: every pixel one
  // of the full-size map's (nearest neighbour), the sky 0 in both.
  const auto drive = dir / "raw" / "2011_09_26" / "2011_09_26_drive_0001_sync";
  const cv::Mat full = cv::imread((drive / "ground_truth" / "depth_02" / "0000000004.png").string(), cv::IMREAD_UNCHANGED);
  const auto snippets = dir / "data" / "2011_09_26_drive_0001_sync_02";
  const cv::Mat small = cv::imread((snippets / "0000000004_depth.png").string(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(full.type(), CV_16UC1);
  ASSERT_EQ(small.type(), CV_16UC1);
  ASSERT_EQ(small.cols, 208);
  ASSERT_EQ(small.rows, 64);
  ASSERT_EQ(full.cols, 416);
  int sky = 0;
  for (int y = 0; y < 64; ++y)
    for (int x = 0; x < 208; ++x) {
      const uint16_t v = small.at<uint16_t>(y, x);
      sky += v == 0;
      bool found = false;  // one of the 2 x 2 full-size pixels it stands for
      for (int dy = 0; dy < 2; ++dy)
        for (int dx = 0; dx < 2; ++dx) found = found || full.at<uint16_t>(2 * y + dy, 2 * x + dx) == v;
      EXPECT_TRUE(found) << x << "," << y << ": " << v;
    }
  EXPECT_LT(sky, 64 * 208 / 2);

  // Every training snippet in one batch, so the logged disparity at step 1 is
  // the mean of the true disparity over all of them, whatever their order.
  std::vector<cv::Mat> depths;
  for (const auto& [folder, frame] : read_split_list((dir / "data" / "train.txt").string())) {
    depths.push_back(cv::imread((dir / "data" / folder / (frame + "_depth.png")).string(), cv::IMREAD_UNCHANGED));
  }
  ASSERT_GE(depths.size(), 4u);
  double expected = 0;
  for (const auto& d : depths)
    for (int y = 0; y < d.rows; ++y)
      for (int x = 0; x < d.cols; ++x) {
        const double metres = d.at<uint16_t>(y, x) / 256.0;
        expected += metres > 0 ? std::clamp(1 / (0.05 * metres), 0.01, 10.01) : 0.01;
      }
  expected /= static_cast<double>(depths.size() * 64 * 208);
  const std::string config = "data: {root: " + (dir / "data").string() +
                             ", height: 64, width: 208, num_workers: 0, random_scale_crop: false}\n"
                             "model: {width_mult: 0.25}\nloss: {exp_weight: 0}\n"
                             "optim: {batch_size: " + std::to_string(depths.size()) +
                             "}\ntrain: {steps: 2, device: cpu, log_every: 1, val_every: 0, image_every: 0, "
                             "checkpoint_every: 2, oracle: depth}\n";
  const auto r = run_cli("train --config " + write_config(dir, config) + " --out " + (dir / "oracle").string() +
                         " --no-progress");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto rows = csv_rows(dir / "oracle" / "metrics.csv");
  const auto column = [&](const std::string& name) {
    const auto& header = rows.at(0);
    const auto it = std::find(header.begin(), header.end(), name);
    EXPECT_NE(it, header.end()) << name;
    return static_cast<size_t>(it - header.begin());
  };
  EXPECT_NEAR(std::stod(rows.at(1).at(column("disp_mean"))), expected, 1e-3 * expected);
  EXPECT_LT(std::stod(rows.at(1).at(column("trans_mean"))), 0.1);  // PoseExpNet's own, untrained
  // PoseExpNet learned (its weights moved), DispNet did not (it is not run).
  Trainer before(load_config((dir / "oracle" / "config.yaml").string()), torch::kCPU);
  const auto after = load_trained_networks((dir / "oracle" / "ckpt_00000002.pt").string());
  EXPECT_TRUE(torch::equal(after.disp->parameters()[0], before.disp_net()->parameters()[0]));
  EXPECT_FALSE(torch::equal(after.pose->parameters()[0], before.pose_net()->parameters()[0]));

  // train.oracle: both. The true depth and the true motion (1 m a frame at
  // 0.05 units per metre): the loss at the truth, below the untrained pose's,
  // and neither network moves.
  std::string both_config = config;
  both_config.replace(both_config.find("oracle: depth"), 13, "oracle: both");
  const auto b = run_cli("train --config " + write_config(dir, both_config) + " --out " + (dir / "both").string() +
                         " --no-progress");
  ASSERT_EQ(b.exit_code, 0) << b.output;
  const auto both_rows = csv_rows(dir / "both" / "metrics.csv");
  EXPECT_NEAR(std::stod(both_rows.at(1).at(column("disp_mean"))), expected, 1e-3 * expected);
  EXPECT_NEAR(std::stod(both_rows.at(1).at(column("trans_mean"))), 0.05, 1e-3);
  EXPECT_LT(std::stod(both_rows.at(1).at(column("photometric"))),
            0.9 * std::stod(rows.at(1).at(column("photometric"))));
  const auto unmoved = load_trained_networks((dir / "both" / "ckpt_00000002.pt").string());
  EXPECT_TRUE(torch::equal(unmoved.disp->parameters()[0], before.disp_net()->parameters()[0]));
  EXPECT_TRUE(torch::equal(unmoved.pose->parameters()[0], before.pose_net()->parameters()[0]));

  // data.rotation_aug: the sources turned and their true motion with them, so
  // the truth still rebuilds the target (but for the reflected borders a turn
  // brings in and a second interpolation: measured 0.53 to 0.71), while the
  // untrained pose network cannot explain the turn (0.66 to 1.32).
  const auto turned = [&](std::string c, const std::string& out) {
    c.replace(c.find("random_scale_crop: false"), 24, "random_scale_crop: false, rotation_aug: 0.1");
    const auto t = run_cli("train --config " + write_config(dir, c) + " --out " + (dir / out).string() +
                           " --no-progress");
    EXPECT_EQ(t.exit_code, 0) << t.output;
    return std::stod(csv_rows(dir / out / "metrics.csv").at(1).at(column("photometric")));
  };
  const double truth = std::stod(both_rows.at(1).at(column("photometric")));
  const double untrained = std::stod(rows.at(1).at(column("photometric")));
  const double truth_turned = turned(both_config, "both_turned");
  const double untrained_turned = turned(config, "oracle_turned");
  EXPECT_LT(truth_turned, 1.5 * truth) << truth_turned << " " << truth;
  EXPECT_GT(untrained_turned, 1.5 * untrained) << untrained_turned << " " << untrained;
  EXPECT_LT(truth_turned, 0.65 * untrained_turned);
  std::cerr << "photometric at step 1: truth " << truth << ", turned " << truth_turned << "; untrained pose "
            << untrained << ", turned " << untrained_turned << "\n";

  // Snippets without true depth: a one-line error that says where it comes from.
  sfm::testing::write_synthetic_snippets(dir / "plain", 6, 3, 64, 208);
  const auto cfg = write_config(dir, "data: {root: " + (dir / "plain").string() +
                                         ", height: 64, width: 208, num_workers: 0}\nmodel: {width_mult: 0.25}\n"
                                         "train: {steps: 2, device: cpu, oracle: depth}\n");
  const auto bad = run_cli("train --config " + cfg + " --out " + (dir / "bad").string() + " --no-progress");
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_NE(bad.output.find("error: train.oracle: depth needs the true depth of every snippet's target"),
            std::string::npos)
      << bad.output;
}

// train.init_networks: depth starts DispNet from a checkpoint of another
// snippet length (a 3-frame depth model's, for a 5-frame pose run), and
// train.freeze_depth keeps it as it was while PoseExpNet learns (and
// train.depth_from_step: K for the first K steps).
TEST(TrainCli, APoseRunStartsFromAnotherLengthsDispNetAndCanFreezeIt) {
  TempDir dir;
  sfm::testing::write_synthetic_snippets(dir / "three", 6, 3, 64, 208);
  sfm::testing::write_synthetic_snippets(dir / "five", 6, 5, 64, 208);
  const std::string common = ", height: 64, width: 208, num_workers: 0}\nmodel: {width_mult: 0.25}\n"
                             "loss: {exp_weight: 0}\noptim: {batch_size: 2}\n"
                             "train: {steps: 2, device: cpu, log_every: 1, val_every: 0, image_every: 0, "
                             "checkpoint_every: 2";
  const auto depth_run = run_cli("train --config " +
                                 write_config(dir, "data: {root: " + (dir / "three").string() + ", seq_length: 3" +
                                                       common + "}\n") +
                                 " --out " + (dir / "depth").string() + " --no-progress");
  ASSERT_EQ(depth_run.exit_code, 0) << depth_run.output;
  const auto depth = load_trained_networks((dir / "depth" / "ckpt_00000002.pt").string());
  const std::string pose_base = "data: {root: " + (dir / "five").string() + ", seq_length: 5" + common +
                                ", init_checkpoint: " + (dir / "depth" / "ckpt_00000002.pt").string();
  // Both networks from a 3-frame checkpoint: PoseExpNet's shapes differ, a clear error.
  const auto both = run_cli("train --config " + write_config(dir, pose_base + "}\n") + " --out " +
                            (dir / "both").string() + " --no-progress");
  EXPECT_EQ(both.exit_code, 1);
  EXPECT_NE(both.output.find("do not match the config"), std::string::npos) << both.output;
  // The same shapes under another nonlinearity or output form compute something else: refused, named.
  for (const std::string key : {"decoder_activation=elu", "disp_output=log", "decoder_padding=replicate"}) {
    const auto other = run_cli("train --config " + write_config(dir, pose_base + ", init_networks: depth}\n") +
                               " --set model." + key + " --out " + (dir / "other").string() + " --no-progress");
    EXPECT_EQ(other.exit_code, 1) << key;
    const std::string name = key.substr(0, key.find('='));
    const std::string theirs = name == "decoder_activation" ? "relu" : name == "disp_output" ? "linear" : "zeros";
    EXPECT_NE(other.output.find("ckpt_00000002.pt: its DispNet was trained with model." + key.substr(0, key.find('=')) +
                                ": " + theirs + ", the config says " + key.substr(key.find('=') + 1)),
              std::string::npos)
        << other.output;
  }
  // {setting, DispNet kept as loaded after the run's two steps}
  const std::vector<std::pair<std::string, bool>> settings = {
      {"freeze_depth: false", false}, {"freeze_depth: true", true},
      {"depth_from_step: 2", true},   // held still for steps 0 and 1
      {"depth_from_step: 1", false}};  // learns at step 1
  for (size_t i = 0; i < settings.size(); ++i) {
    const auto& [setting, kept] = settings[i];
    const auto out = dir / ("pose_" + std::to_string(i));
    const auto r = run_cli("train --config " +
                           write_config(dir, pose_base + ", init_networks: depth, " + setting + "}\n") +
                           " --out " + out.string() + " --no-progress");
    ASSERT_EQ(r.exit_code, 0) << r.output;
    const auto pose = load_trained_networks((out / "ckpt_00000002.pt").string());
    const auto a = depth.disp->parameters(), b = pose.disp->parameters();
    ASSERT_EQ(a.size(), b.size());
    bool same = true;
    for (size_t k = 0; k < a.size(); ++k) same = same && torch::equal(a[k], b[k]);
    EXPECT_EQ(same, kept) << setting;  // trained on from the 3-frame DispNet, or kept as it was
    if (!kept) {
      EXPECT_LT((a[0] - b[0]).abs().max().item<float>(), 0.01f);  // started from it
    }
    EXPECT_EQ(pose.pose->parameters()[0].size(1), 15);  // a 5-frame PoseExpNet: 5 x RGB in
  }
}

}  // namespace
}  // namespace sfm
