#include "sfmlearner/io/tensorboard.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>

#include "tests/test_util.h"

namespace sfm {
namespace {

TEST(Crc32c, KnownVectors) {
  // RFC 3720 B.4: 32 bytes of zeros -> 0x8A9136AA; "123456789" -> 0xE3069283.
  const std::string zeros(32, '\0');
  EXPECT_EQ(crc32c(zeros.data(), zeros.size()), 0x8A9136AAu);
  EXPECT_EQ(crc32c("123456789", 9), 0xE3069283u);
}

TEST(EventWriter, AnIndependentReaderDecodesScalarsAndImages) {
  if (!std::filesystem::exists("/usr/bin/python3")) GTEST_SKIP() << "/usr/bin/python3 not installed";
  sfm::testing::TempDir dir;
  std::string path;
  {
    EventWriter w(dir.path().string());
    path = w.path();
    w.add_scalar("loss/total", 1.5f, 10);
    w.add_scalar("loss/total", 0.25f, 20);
    w.add_scalar("lr", 2e-4f, 20);
    cv::Mat img(6, 9, CV_8UC3, cv::Scalar(10, 200, 30));
    w.add_image("image/target", img, 20);
    w.flush();
  }
  EXPECT_NE(std::filesystem::path(path).filename().string().find("events.out.tfevents."), std::string::npos);
  const auto r = sfm::testing::run_shell("/usr/bin/python3 " + std::string(SFM_SOURCE_DIR) +
                                         "/tests/tools/read_tfevents.py " + path);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("\"version\": \"brain.Event:2\""), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("\"loss/total\": [[10, 1.5], [20, 0.25]]"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("\"lr\": [[20, 0.000199999"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("\"image/target\": [[20, 9, 6, true]]"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("\"records\": 5"), std::string::npos) << r.output;
}

}  // namespace
}  // namespace sfm
