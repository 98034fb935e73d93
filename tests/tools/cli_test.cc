#include <gtest/gtest.h>

#include "tests/test_util.h"

namespace sfm {
namespace {

using sfm::testing::run_cli;

TEST(Cli, HelpListsSubcommandsAndOptions) {
  const auto top = run_cli("--help");
  EXPECT_EQ(top.exit_code, 0);
  EXPECT_NE(top.output.find("smoke"), std::string::npos) << top.output;
  const auto smoke = run_cli("smoke --help");
  EXPECT_EQ(smoke.exit_code, 0);
  for (const char* opt : {"--batch", "--height", "--width", "--frames", "--width-mult"}) {
    EXPECT_NE(smoke.output.find(opt), std::string::npos) << opt;
  }
}

TEST(Cli, SmokeRunsForwardAndBackward) {
  const auto r = run_cli("--threads 1 smoke --batch 1 --height 64 --width 96 --width-mult 0.125 --frames 5");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("pose [1,4,6]"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("disparity 3 [1,1,8,12]"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("smoke OK"), std::string::npos) << r.output;
}

TEST(Cli, BadArgumentsExitNonZeroWithAMessage) {
  const auto unknown = run_cli("smoke --no-such-flag");
  EXPECT_NE(unknown.exit_code, 0);
  EXPECT_NE(unknown.output.find("no-such-flag"), std::string::npos) << unknown.output;
  const auto frames = run_cli("smoke --frames 4");
  EXPECT_NE(frames.exit_code, 0);
  EXPECT_NE(run_cli("no-such-command").exit_code, 0);
  EXPECT_NE(run_cli("").exit_code, 0);  // a subcommand is required
}

}  // namespace
}  // namespace sfm
