// Interruptions: `kill -9` of train, prepare and synth at exact moments (the
// SFM_KILL_AT kill points: halfway through a checkpoint or a file) and at
// random ones. The newest complete checkpoint always loads, a resumed run ends
// bitwise identical to an uninterrupted one, and a re-run of prepare or synth
// produces the same files (by content hash) with nothing half-written left.
#include <gtest/gtest.h>

#include <chrono>
#include <fstream>
#include <iterator>
#include <map>
#include <random>
#include <regex>
#include <sstream>

#include "sfmlearner/core/checkpoint.h"
#include "sfmlearner/train/trainer.h"
#include "tests/synthetic_snippets.h"
#include "tests/test_util.h"

namespace sfm {
namespace {

namespace fs = std::filesystem;
using sfm::testing::run_cli;
using sfm::testing::run_shell;
using sfm::testing::TempDir;

constexpr int kSigkillExit = 128 + 9;

using sfm::testing::slurp;

// Every file under `root` (relative path -> FNV-1a hash of its bytes).
std::map<std::string, uint64_t> content_hashes(const fs::path& root) {
  std::map<std::string, uint64_t> out;
  for (const auto& e : fs::recursive_directory_iterator(root)) {
    if (!e.is_regular_file()) continue;
    uint64_t h = 1469598103934665603ULL;
    for (unsigned char c : slurp(e.path())) h = (h ^ c) * 1099511628211ULL;
    out[fs::relative(e.path(), root).string()] = h;
  }
  return out;
}

std::vector<std::string> temporaries(const fs::path& root) {
  std::vector<std::string> out;
  static const std::regex tmp(R"(.*\.tmp\.[0-9]+(\.[A-Za-z0-9]+)?)");
  for (const auto& e : fs::recursive_directory_iterator(root))
    if (std::regex_match(e.path().filename().string(), tmp)) out.push_back(e.path().string());
  return out;
}

// `sfmlearner ARGS` killed with SIGKILL after `seconds`, unless it ends first.
sfm::testing::CommandResult run_killed_after(const std::string& args, double seconds) {
  return run_shell("{ " + std::string(SFM_CLI) + " " + args + " & pid=$!; sleep " + std::to_string(seconds) +
                   "; kill -9 $pid 2>/dev/null; wait $pid; }");
}

// ---------------------------------------------------------------- training

class TrainInterrupt : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir;
    sfm::testing::write_synthetic_snippets(*dir_ / "data", 10, 3, 32, 64, /*val_fraction=*/0.2);
    std::ofstream(*dir_ / "config.yaml")
        << "data: {root: " << (*dir_ / "data").string() << ", height: 32, width: 64, num_workers: 1}\n"
        << "model: {width_mult: 0.25}\n"
        << "loss: {automask: true}\n"  // draws noise from the generator: resume must restore it
        << "optim: {batch_size: 2}\n"
        << "train: {steps: 8, device: cpu, log_every: 1, val_every: 3, checkpoint_every: 2, keep_last: 2, "
           "image_every: 4}\n";
    const auto t0 = std::chrono::steady_clock::now();
    const auto r = run_cli(train_args("straight"));
    straight_seconds_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    ASSERT_EQ(r.exit_code, 0) << r.output;
  }
  static void TearDownTestSuite() { delete dir_; }

  static std::string train_args(const std::string& out) {
    return "--threads 1 train --config " + (*dir_ / "config.yaml").string() + " --out " + (*dir_ / out).string() +
           " --no-progress";
  }

  // Continues an interrupted run the way a job script would: --resume when
  // there is a checkpoint, a fresh start when there is none.
  static sfm::testing::CommandResult continue_run(const std::string& out) {
    const bool has = !latest_checkpoint((*dir_ / out).string()).empty();
    return run_cli(train_args(out) + (has ? " --resume" : ""));
  }

  // The state a run ends with: every parameter and buffer of both networks
  // and the optimizer's moments, bit for bit; and the logged losses (the
  // columns without timings).
  static void expect_same_as_straight(const std::string& out) {
    const auto a = (*dir_ / "straight" / "ckpt_00000008.pt").string();
    const auto b = (*dir_ / out / "ckpt_00000008.pt").string();
    ASSERT_TRUE(fs::exists(b)) << b;
    Trainer ta(checkpoint_config(a), torch::kCPU), tb(checkpoint_config(b), torch::kCPU);
    ta.load_checkpoint(a);
    tb.load_checkpoint(b);
    EXPECT_EQ(ta.step(), tb.step());
    auto pa = ta.parameters(), pb = tb.parameters();
    ASSERT_EQ(pa.size(), pb.size());
    for (size_t i = 0; i < pa.size(); ++i) EXPECT_TRUE(torch::equal(pa[i], pb[i])) << "parameter " << i;
    auto ba = ta.disp_net()->buffers(), bb = tb.disp_net()->buffers();
    for (size_t i = 0; i < ba.size(); ++i) EXPECT_TRUE(torch::equal(ba[i], bb[i])) << "buffer " << i;
    EXPECT_EQ(loss_columns(*dir_ / "straight" / "metrics.csv"), loss_columns(*dir_ / out / "metrics.csv"));
    EXPECT_EQ(slurp(*dir_ / "straight" / "val.csv"), slurp(*dir_ / out / "val.csv"));
    EXPECT_EQ(temporaries(*dir_ / out), std::vector<std::string>{});
  }

  static std::string loss_columns(const fs::path& csv) {
    std::istringstream in(slurp(csv));
    std::string line, out;
    while (std::getline(in, line)) {
      int commas = 0;
      size_t cut = 0;
      for (; cut < line.size() && commas < 5; ++cut) commas += line[cut] == ',';
      out += line.substr(0, cut) + "\n";
    }
    return out;
  }

  static TempDir* dir_;
  static double straight_seconds_;
};
TempDir* TrainInterrupt::dir_ = nullptr;
double TrainInterrupt::straight_seconds_ = 0;

TEST_F(TrainInterrupt, KilledHalfwayThroughACheckpointResumesFromTheLastCompleteOne) {
  // Checkpoint writes: ckpt_2, best.pt at the step-3 validation, ckpt_4, ...
  // The third (step 4) is half written when the process dies.
  const auto killed = run_shell("SFM_KILL_AT=checkpoint-write:3 " + std::string(SFM_CLI) + " " + train_args("mid_write"));
  ASSERT_EQ(killed.exit_code, kSigkillExit) << killed.output;
  const fs::path out = *dir_ / "mid_write";
  EXPECT_FALSE(fs::exists(out / "ckpt_00000004.pt"));
  EXPECT_EQ(temporaries(out).size(), 1u);  // the half-written one
  // The newest complete checkpoint loads.
  const std::string newest = latest_checkpoint(out.string());
  EXPECT_EQ(fs::path(newest).filename(), "ckpt_00000002.pt");
  EXPECT_EQ(checkpoint_step(newest), 2);
  const auto r = continue_run("mid_write");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("removed 1 half-written file(s)"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("resumed from"), std::string::npos) << r.output;
  expect_same_as_straight("mid_write");
}

TEST_F(TrainInterrupt, KilledBeforeTheRenameAndAfterAStepResumesIdentically) {
  // ckpt_4 written in full but not yet in place, then (resumed from step 2) a
  // kill right after step 5, whose logs never happen, then the rest.
  auto r = run_shell("SFM_KILL_AT=checkpoint-rename:3 " + std::string(SFM_CLI) + " " + train_args("two_kills"));
  ASSERT_EQ(r.exit_code, kSigkillExit) << r.output;
  EXPECT_EQ(checkpoint_step(latest_checkpoint((*dir_ / "two_kills").string())), 2);
  r = run_shell("SFM_KILL_AT=step:3 " + std::string(SFM_CLI) + " " + train_args("two_kills") + " --resume");
  ASSERT_EQ(r.exit_code, kSigkillExit) << r.output;
  r = continue_run("two_kills");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  expect_same_as_straight("two_kills");
}

TEST_F(TrainInterrupt, KilledAtRandomMomentsResumesIdentically) {
  // Kills at random moments (within the time an uninterrupted run took) until
  // the run gets through; a fixed seed, so a failure can be replayed. The
  // first may come before any checkpoint.
  std::mt19937 rng(20261215);
  std::uniform_real_distribution<double> when(0.15 * straight_seconds_, 0.7 * straight_seconds_);
  int kills = 0;
  for (int attempt = 0; attempt < 6; ++attempt) {
    const bool has = !latest_checkpoint((*dir_ / "random").string()).empty();
    const double t = when(rng);
    const auto r = run_killed_after(train_args("random") + (has ? " --resume" : ""), t);
    if (r.exit_code == 0) break;
    ASSERT_EQ(r.exit_code, kSigkillExit) << r.output;
    ++kills;
    const std::string newest = latest_checkpoint((*dir_ / "random").string());
    if (!newest.empty()) {
      EXPECT_GT(checkpoint_step(newest), 0) << newest;  // loads
    }
  }
  std::printf("random kills: %d (uninterrupted run: %.2f s)\n", kills, straight_seconds_);
  const auto r = continue_run("random");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_GE(kills, 1);
  expect_same_as_straight("random");
}

// ---------------------------------------------------------- prepare, synth

const char* kSynth = "synth --frames 12 --width 96 --height 40 --supersample 1 --threads 2 --out ";

TEST(SynthInterrupt, AReRunAfterAKillWritesTheSameFiles) {
  TempDir dir;
  const auto t0 = std::chrono::steady_clock::now();
  auto r = run_cli(kSynth + (dir / "straight").string());
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto want = content_hashes(dir / "straight");
  // A kill halfway through the 15th file, and one at a random moment.
  r = run_shell("SFM_KILL_AT=file-write:15 " + std::string(SFM_CLI) + " " + kSynth + (dir / "a").string());
  ASSERT_EQ(r.exit_code, kSigkillExit) << r.output;
  EXPECT_FALSE(temporaries(dir / "a").empty());
  r = run_killed_after(kSynth + (dir / "b").string(), 0.5 * seconds);
  for (const char* name : {"a", "b"}) {
    r = run_cli(kSynth + (dir / name).string());
    ASSERT_EQ(r.exit_code, 0) << r.output;
    EXPECT_EQ(temporaries(dir / name), std::vector<std::string>{}) << name;
    EXPECT_EQ(content_hashes(dir / name), want) << name;
  }
}

TEST(PrepareInterrupt, AReRunAfterAKillWritesTheSameSnippets) {
  TempDir dir;
  auto r = run_cli(kSynth + (dir / "raw").string() + " --cameras 2 3");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string args = "prepare --dataset kitti_raw_eigen --input " + (dir / "raw").string() +
                           " --height 32 --width 64 --threads 2 --output ";
  const auto t0 = std::chrono::steady_clock::now();
  r = run_cli(args + (dir / "straight").string());
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto want = content_hashes(dir / "straight");
  ASSERT_GT(want.size(), 20u);
  r = run_shell("SFM_KILL_AT=file-write:9 " + std::string(SFM_CLI) + " " + args + (dir / "a").string());
  ASSERT_EQ(r.exit_code, kSigkillExit) << r.output;
  EXPECT_FALSE(temporaries(dir / "a").empty());
  EXPECT_FALSE(fs::exists(dir / "a" / "train.txt"));  // the lists come last
  r = run_killed_after(args + (dir / "b").string(), 0.5 * seconds);
  for (const char* name : {"a", "b"}) {
    r = run_cli(args + (dir / name).string());
    ASSERT_EQ(r.exit_code, 0) << r.output;
    EXPECT_EQ(temporaries(dir / name), std::vector<std::string>{}) << name;
    EXPECT_EQ(content_hashes(dir / name), want) << name;
  }
}

}  // namespace
}  // namespace sfm

namespace sfm {
namespace {

// ------------------------------------------------- disk full, read-only

// A tmpfs of `bytes` (read-only when asked) mounted at `path` for the
// object's life. Needs root with CAP_SYS_ADMIN; mounted() says whether it is.
class SmallDisk {
 public:
  SmallDisk(const fs::path& path, size_t bytes, bool read_only) : path_(path) {
    fs::create_directories(path);
    const auto r = run_shell("mount -t tmpfs -o size=" + std::to_string(bytes) + (read_only ? ",ro" : "") +
                             " sfmtest " + path.string());
    mounted_ = r.exit_code == 0;
    why_ = r.output;
  }
  ~SmallDisk() {
    if (mounted_) run_shell("umount " + path_.string());
  }
  bool mounted() const { return mounted_; }
  const std::string& why() const { return why_; }

 private:
  fs::path path_;
  bool mounted_ = false;
  std::string why_;
};

#define SFM_REQUIRE_MOUNT(disk) \
  if (!(disk).mounted()) GTEST_SKIP() << "cannot mount a small tmpfs here (needs root): " << (disk).why()

TEST_F(TrainInterrupt, DiskFullStopsTrainingWithAClearErrorAndKeepsTheLastCheckpoint) {
  // Room for the logs, ckpt_2 and best.pt, not for ckpt_4 as well.
  const auto ckpt_bytes = fs::file_size(*dir_ / "straight" / "ckpt_00000008.pt");
  SmallDisk disk(*dir_ / "small", static_cast<size_t>(2.5 * static_cast<double>(ckpt_bytes)) + (256 << 10), false);
  SFM_REQUIRE_MOUNT(disk);
  const fs::path out = *dir_ / "small" / "run";
  const auto r = run_cli(train_args("small/run"));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("error: " + (out / "ckpt_00000004.pt").string() + ": cannot write checkpoint"),
            std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("disk full"), std::string::npos) << r.output;
  EXPECT_EQ(checkpoint_step(latest_checkpoint(out.string())), 2);
  EXPECT_EQ(temporaries(out), std::vector<std::string>{});
}

TEST_F(TrainInterrupt, AFileSizeLimitGetsTheSameClearError) {
  // Without mounting: writes past RLIMIT_FSIZE fail with EFBIG as a full disk
  // fails with ENOSPC (SIGXFSZ ignored, as the shell's trap passes on).
  const auto limit_kib = fs::file_size(*dir_ / "straight" / "ckpt_00000008.pt") / 2048;
  const auto r = run_shell("{ trap '' XFSZ; ulimit -f " + std::to_string(limit_kib) + "; " + std::string(SFM_CLI) +
                           " " + train_args("fsize") + "; }");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("ckpt_00000002.pt: cannot write checkpoint"), std::string::npos) << r.output;
  EXPECT_EQ(temporaries(*dir_ / "fsize"), std::vector<std::string>{});
}

TEST(ReadOnlyOutput, EveryWriterSaysSoBeforeDoingTheWork) {
  TempDir dir;
  SmallDisk disk(dir / "ro", 1 << 20, /*read_only=*/true);
  SFM_REQUIRE_MOUNT(disk);
  sfm::testing::write_synthetic_snippets(dir / "data", 4, 3, 32, 64, 0.0);
  std::ofstream(dir / "config.yaml") << "data: {root: " << (dir / "data").string()
                                      << ", height: 32, width: 64}\nmodel: {width_mult: 0.25}\noptim: {batch_size: 2}\n"
                                         "train: {steps: 1000000, device: cpu}\n";
  const std::string ro = (dir / "ro" / "out").string();
  // A checkpoint and an odometry sequence to evaluate.
  std::ofstream(dir / "one.yaml") << "data: {root: " << (dir / "data").string()
                                   << ", height: 32, width: 64}\nmodel: {width_mult: 0.25}\noptim: {batch_size: 2}\n"
                                      "train: {steps: 1, device: cpu, val_every: 0}\n";
  ASSERT_EQ(run_cli("train --no-progress --config " + (dir / "one.yaml").string() + " --out " + (dir / "run").string())
                .exit_code,
            0);
  ASSERT_EQ(run_cli("synth --layout kitti_odometry --frames 4 --width 64 --height 32 --supersample 1 --out " +
                    (dir / "odo").string())
                .exit_code,
            0);
  const std::string ckpt = (dir / "run" / "ckpt_00000001.pt").string();
  for (const std::string& args : {
           "train --config " + (dir / "config.yaml").string() + " --no-progress --out " + ro,
           std::string("synth --frames 3 --width 64 --height 32 --supersample 1 --out ") + ro,
           "prepare --dataset video --input " + (dir / "data" / "seq_00").string() + " --hfov 60 --output " + ro,
           "export --checkpoint " + ckpt + " --out " + ro,
           "infer depth --checkpoint " + ckpt + " --input " + (dir / "data" / "seq_00").string() + " --out " + ro,
           "eval-pose --odometry-dir " + (dir / "odo").string() + " --sequence 00 --seq-length 3 --checkpoint " + ckpt +
               " --out " + ro,
       }) {
    const auto r = run_cli(args);
    EXPECT_EQ(r.exit_code, 1) << args << "\n" << r.output;
    EXPECT_NE(r.output.find("error: " + ro), std::string::npos) << args << "\n" << r.output;
    EXPECT_NE(r.output.find("Read-only file system"), std::string::npos) << args << "\n" << r.output;
  }
}

}  // namespace
}  // namespace sfm
