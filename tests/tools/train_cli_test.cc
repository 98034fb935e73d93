// `sfmlearner train` through the command line, as a user runs it.
#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include "sfmlearner/trainer.h"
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
                                         "model: {width: 0.25}\n"
                                         "loss: {exp_weight: 0}\n"
                                         "optim: {batch_size: 4, lr: 0.001}\n"
                                         "train: {steps: 250, device: cpu, log_every: 25, val_every: 125, "
                                         "checkpoint_every: 125, image_every: 125}\n");
  const auto r = run_cli("--threads 2 train --config " + cfg + " --out " + (dir / "run").string() + " --no-progress");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto col = photometric_column(dir / "run" / "metrics.csv");
  ASSERT_EQ(col.size(), 10u);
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
                                         "model: {width: 0.125}\n"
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
}

TEST(TrainCli, BadConfigsGiveOneLineErrorsWithTheKeyPath) {
  TempDir dir;
  const auto cfg = write_config(dir, "optim:\n  lr: 1e-4\n  learning_rate: 2\n");
  const auto r = run_cli("train --config " + cfg);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.output, "error: " + cfg + ": key 'optim.learning_rate': unknown key\n");
  const auto s = run_cli("train --config " + cfg + " --set optim.lr=fast");
  EXPECT_NE(s.output.find("key 'optim.lr': expected a number, got 'fast'"), std::string::npos) << s.output;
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
                                         "model: {width: 0.25}\noptim: {batch_size: 2}\n"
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
