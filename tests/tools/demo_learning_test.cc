// The method learns: `sfmlearner demo` on its own world and recipe, shortened
// to 1500 steps, scores depth on the held-out drive better than the mean-depth
// map of the training drives. The same held-out evaluation as the full demo;
// nothing here is tuned to the test's frames. The depth model alone (its pose
// network's): the pose model's run is DemoCli's.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "sfmlearner/core/text_io.h"
#include "tests/test_util.h"

namespace sfm {
namespace {

TEST(DemoLearning, DepthBeatsTheMeanDepthBaselineWithin1500Steps) {
  sfm::testing::TempDir dir;
  const auto r = sfm::testing::run_cli("demo --out " + (dir / "demo").string() + " --config " + SFM_SOURCE_DIR +
                                       "/configs/demo.yaml --pose-config none --set train.steps=1500 "
                                       "--set train.image_every=0");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto j = nlohmann::json::parse(read_text_file((dir / "demo/results.json").string()));
  const double ours = j["depth"]["ours"]["abs_rel"].get<double>();
  const double baseline = j["depth"]["train_set_mean"]["abs_rel"].get<double>();
  const auto& curve = j["learning_curve"];
  std::printf("held-out depth abs_rel: %.4f at step 0, %.4f at step 1500; mean-depth baseline %.4f\n",
              curve.front()["abs_rel"].get<double>(), ours, baseline);
  // The world's baseline is KITTI-hard (0.30-0.45; KITTI's is 0.403) ...
  EXPECT_GT(baseline, 0.30);
  EXPECT_LT(baseline, 0.45);
  // ... and the networks beat it, from an untrained start well above it.
  EXPECT_GT(curve.front()["abs_rel"].get<double>(), baseline);
  EXPECT_LT(ours, 0.95 * baseline);
  EXPECT_EQ(curve.back()["step"].get<int>(), 1500);
}

}  // namespace
}  // namespace sfm
