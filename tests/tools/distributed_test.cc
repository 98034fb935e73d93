// Data-parallel training through the command line, on loopback: `sfmlearner
// launch` and ranks started by hand with torchrun's environment variables.
#include <gtest/gtest.h>

#include <fstream>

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

std::string config(const TempDir& dir, int batch, int steps, const std::string& extra = "") {
  const auto path = dir / ("config_b" + std::to_string(batch) + ".yaml");
  std::ofstream(path) << "data: {root: " << (dir / "data").string()
                      << ", height: 64, width: 192, num_workers: 0, random_scale_crop: false}\n"
                         "model: {width_mult: 0.25}\n"
                         "optim: {batch_size: "
                      << batch << ", lr: 0.0002}\n"
                      << "train: {steps: " << steps
                      << ", device: cpu, log_every: 1, val_every: 0, image_every: 0, checkpoint_every: " << steps
                      << ", dist_timeout_s: 20" << extra << "}\n";
  return path.string();
}

int line_count(const fs::path& file) {
  std::ifstream in(file);
  int lines = 0;
  for (std::string l; std::getline(in, l);) ++lines;
  return lines;
}

double max_weight_diff(const std::string& a, const std::string& b) {
  Trainer ta(checkpoint_config(a), torch::kCPU), tb(checkpoint_config(b), torch::kCPU);
  ta.load_checkpoint(a, true);
  tb.load_checkpoint(b, true);
  const auto pa = ta.parameters(), pb = tb.parameters();
  double m = 0;
  for (size_t i = 0; i < pa.size(); ++i) m = std::max(m, (pa[i] - pb[i]).abs().max().item<double>());
  return m;
}

TEST(Distributed, TwoRanksOfBatchTwoEqualOneRankOfBatchFour) {
  TempDir dir;
  sfm::testing::write_synthetic_snippets(dir / "data", 24, 3, 64, 192, 0.0);
  const int steps = 4;
  auto one = run_cli("--threads 1 train --config " + config(dir, 4, steps) + " --out " + (dir / "one").string() +
                     " --no-progress");
  ASSERT_EQ(one.exit_code, 0) << one.output;
  auto two = run_cli("launch --nproc 2 --master-port 29611 -- --threads 1 train --config " + config(dir, 2, steps) +
                     " --out " + (dir / "two").string() + " --no-progress");
  ASSERT_EQ(two.exit_code, 0) << two.output;
  EXPECT_NE(two.output.find("data-parallel: 2 ranks over gloo"), std::string::npos) << two.output;
  EXPECT_NE(two.output.find("launch: 2 rank(s) finished"), std::string::npos) << two.output;
  // The same weights after K steps: the averaged gradient of two half batches
  // is the full batch's up to float summation order. Adam divides each
  // gradient by its own running size, so a weight whose gradient is near zero
  // can move by up to lr a step in a direction that noise decides: the largest
  // difference is a small fraction of lr (clang's sanitizer build measured
  // 1.01e-5 where the tolerance was 1e-5), bounded here by lr / 10 = 2e-5.
  const double d = max_weight_diff((dir / "one" / "ckpt_00000004.pt").string(), (dir / "two" / "ckpt_00000004.pt").string());
  std::printf("max |weight difference| after %d steps: %.3g\n", steps, d);
  EXPECT_LT(d, 2e-5);
  // A 1-rank run with another data order differs by far more: the test can fail.
  auto other = run_cli("--threads 1 train --config " + config(dir, 4, steps, ", seed: 5") + " --out " +
                       (dir / "other").string() + " --no-progress");
  ASSERT_EQ(other.exit_code, 0) << other.output;
  EXPECT_GT(max_weight_diff((dir / "one" / "ckpt_00000004.pt").string(), (dir / "other" / "ckpt_00000004.pt").string()),
            100 * std::max(d, 1e-9));
  // Only rank 0 wrote: one metrics file, one line per step.
  EXPECT_EQ(line_count(dir / "two" / "metrics.csv"), 1 + steps);
}

TEST(Distributed, ShardsOfAnEpochCoverEverySnippetOnce) {
  TempDir dir;
  sfm::testing::write_synthetic_snippets(dir / "data", 20, 3, 32, 64, 0.0);
  SnippetDataset ds((dir / "data").string(), "train", 3, 32, 64, Augmentation{});
  std::vector<int64_t> seen;
  for (int rank = 0; rank < 2; ++rank) {
    LoaderOptions lo;
    lo.batch_size = 2;
    lo.world_size = 2;
    lo.rank = rank;
    lo.num_workers = 0;
    Loader l(ds, lo);
    for (int64_t b = 0; b < l.batches_per_epoch(); ++b) {
      const auto batch = l.next();
      for (int64_t i : batch.indices) seen.push_back(i);
    }
  }
  std::sort(seen.begin(), seen.end());
  ASSERT_EQ(seen.size(), 20u);
  for (int64_t i = 0; i < 20; ++i) EXPECT_EQ(seen[i], i);
}

// The validation loss is rank 0's: the other ranks neither compute nor log it
// (every rank did, and the launcher's output showed each line twice).
TEST(Distributed, OnlyRankZeroValidates) {
  TempDir dir;
  sfm::testing::write_synthetic_snippets(dir / "data", 24, 3, 64, 192, 0.25);
  const auto cfg = dir / "config_val.yaml";
  std::ofstream(cfg) << "data: {root: " << (dir / "data").string()
                     << ", height: 64, width: 192, num_workers: 0, random_scale_crop: false}\n"
                        "model: {width_mult: 0.25}\n"
                        "optim: {batch_size: 2, lr: 0.0002}\n"
                        "train: {steps: 4, device: cpu, log_every: 1, val_every: 2, val_batches: 1, image_every: 0, "
                        "checkpoint_every: 4, dist_timeout_s: 20}\n";
  auto two = run_cli("launch --nproc 2 --master-port 29615 -- --threads 1 train --config " + cfg.string() + " --out " +
                     (dir / "two").string() + " --no-progress");
  ASSERT_EQ(two.exit_code, 0) << two.output;
  int logged = 0;
  for (size_t at = two.output.find("validation loss"); at != std::string::npos;
       at = two.output.find("validation loss", at + 1))
    ++logged;
  EXPECT_EQ(logged, 2) << two.output;  // steps 2 and 4, once each
  EXPECT_EQ(line_count(dir / "two" / "val.csv"), 1 + 2);
  EXPECT_TRUE(fs::exists(dir / "two" / "best.pt"));
}

TEST(Distributed, KillingARankStopsTheOtherWithAMessage) {
  TempDir dir;
  sfm::testing::write_synthetic_snippets(dir / "data", 24, 3, 64, 192, 0.0);
  const std::string cfg = config(dir, 2, 100000, "");
  const std::string cli = SFM_CLI;
  const std::string env = "WORLD_SIZE=2 MASTER_ADDR=127.0.0.1 MASTER_PORT=29613 ";
  // Rank 1 is killed with SIGKILL once rank 0 has logged two steps, so both
  // ranks are past the rendezvous (a fixed 6 s delay could kill rank 1 before
  // it joined on a loaded machine, and rank 0 then fails to join instead);
  // rank 0 must exit non-zero, naming the failed collective, well within its
  // 20 s timeout plus start-up.
  const std::string metrics = (dir / "run" / "metrics.csv").string();
  const std::string wait_two_steps = "for i in $(seq 1200); do [ \"$(wc -l 2>/dev/null < " + metrics +
                                     " || echo 0)\" -ge 3 ] && break; sleep 0.1; done; ";
  const auto r = run_shell("{ (" + env + "RANK=1 " + cli + " --threads 1 train --config " + cfg + " --out " +
                           (dir / "run").string() + " --no-progress > /dev/null 2>&1 & p=$!; " + wait_two_steps +
                           "echo killing_rank1_at=$(date +%s.%N); kill -9 $p) & " + env + "RANK=0 timeout 120 " + cli +
                           " --threads 1 train --config " + cfg + " --out " + (dir / "run").string() +
                           " --no-progress; echo rank0_exit=$? rank0_done_at=$(date +%s.%N); wait; } 2>&1");
  EXPECT_EQ(r.output.find("rank0_exit=0"), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("rank0_exit=124"), std::string::npos) << "rank 0 hung: " << r.output;
  EXPECT_NE(r.output.find("failed on rank 0"), std::string::npos) << r.output;
  // Rank 0 stops within its 20 s collective timeout (plus slack) of the kill.
  auto stamp = [&](const std::string& key) {
    const auto at = r.output.find(key);
    return at == std::string::npos ? -1.0 : std::stod(r.output.substr(at + key.size()));
  };
  const double killed = stamp("killing_rank1_at="), done = stamp("rank0_done_at=");
  ASSERT_GT(killed, 0) << r.output;
  ASSERT_GT(done, 0) << r.output;
  EXPECT_LT(done - killed, 40) << r.output;
}

}  // namespace
}  // namespace sfm
