// cmake --install, then a separate project that find_package(sfmlearner)s the
// installed tree, links sfmlearner::sfmlearner, and runs (the README example).
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include <fstream>

#include "sfmlearner/deploy/predictor.h"
#include "tests/synthetic_snippets.h"
#include "tests/test_util.h"

namespace sfm {
namespace {

namespace fs = std::filesystem;
using sfm::testing::run_cli;
using sfm::testing::run_shell;
using sfm::testing::TempDir;

TEST(Install, AConsumerProjectFindsLinksAndRuns) {
  TempDir dir;
  const fs::path prefix = dir / "prefix";
  auto r = run_shell("cmake --install " + std::string(SFM_BINARY_DIR) + " --prefix " + prefix.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  for (const char* f : {"lib/cmake/sfmlearner/sfmlearnerConfig.cmake", "include/sfmlearner/deploy/predictor.h",
                        "include/models/dispnet.h", "bin/sfmlearner", "share/sfmlearner/configs/demo.yaml"}) {
    EXPECT_TRUE(fs::exists(prefix / f)) << f;
  }

  // A model to run: a few training steps on synthetic snippets, exported with the installed executable.
  sfm::testing::write_synthetic_snippets(dir / "data", 8, 3, 64, 192);
  std::ofstream(dir / "config.yaml") << "data: {root: " << (dir / "data").string()
                                     << ", height: 64, width: 192, num_workers: 0}\n"
                                        "model: {width_mult: 0.25}\noptim: {batch_size: 2}\n"
                                        "train: {steps: 2, device: cpu, val_every: 0, checkpoint_every: 2, "
                                        "image_every: 0}\n";
  const std::string exe = (prefix / "bin" / "sfmlearner").string();
  r = run_shell(exe + " train --config " + (dir / "config.yaml").string() + " --out " + (dir / "run").string() +
                " --no-progress && " + exe + " export --checkpoint " + (dir / "run" / "ckpt_00000002.pt").string() +
                " --out " + (dir / "export").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;

  const fs::path build = dir / "consumer";
  r = run_shell("cmake -S " + std::string(SFM_SOURCE_DIR) + "/tests/consumer -B " + build.string() +
                " -DCMAKE_BUILD_TYPE=Release -DCMAKE_PREFIX_PATH=" + prefix.string() + " && cmake --build " +
                build.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;

  const cv::Mat wide = cv::imread((dir / "data" / "seq_00" / "0000000001.jpg").string());
  ASSERT_FALSE(wide.empty());
  const fs::path image = dir / "frame.png";
  cv::imwrite(image.string(), wide(cv::Rect(0, 0, 192, 64)));
  r = run_shell((build / "depth_of").string() + " " + (dir / "export" / "depth.pt").string() + " " + image.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  // The same depth as this process computes with the library it was built from.
  DepthPredictor p((dir / "export" / "depth.pt").string());
  const cv::Mat depth = p.predict(cv::imread(image.string()));
  char want[64];
  std::snprintf(want, sizeof(want), "depth 192x64 min");
  EXPECT_NE(r.output.find(want), std::string::npos) << r.output;
  std::snprintf(want, sizeof(want), "centre %.4f", depth.at<float>(32, 96));
  EXPECT_NE(r.output.find(want), std::string::npos) << r.output << " want " << want;
}

}  // namespace
}  // namespace sfm
