#include "sfmlearner/prepare.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <fstream>

#include "sfmlearner/dataset.h"
#include "sfmlearner/error.h"
#include "sfmlearner/kitti.h"
#include "sfmlearner/text_io.h"
#include "tests/kitti_layout.h"
#include "tests/test_util.h"

namespace sfm {
namespace {

namespace fs = std::filesystem;
using sfm::testing::TempDir;

std::string error_of(const PrepareOptions& o) {
  try {
    prepare(o);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

// Content of every file under `dir`, for idempotence checks.
std::map<std::string, std::string> tree(const fs::path& dir) {
  std::map<std::string, std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file()) out[fs::relative(e.path(), dir).string()] = read_text_file(e.path().string());
  return out;
}

TEST(PrepareKittiRaw, RealDriveGives142SnippetsWithScaledIntrinsics) {
  SFM_REQUIRE_SHARED_DATA();
  TempDir out;
  PrepareOptions o;
  o.input_dir = (sfm::testing::shared_data() / "kitti_raw").string();
  o.output_dir = out.path().string();
  o.progress = false;
  const auto s = prepare(o);
  EXPECT_EQ(s.drives, 1);
  EXPECT_EQ(s.sequences, 1);  // only image_02 is present; image_03 is skipped with a warning
  EXPECT_EQ(s.snippets_written, 142);
  EXPECT_EQ(s.train + s.val, 142);
  EXPECT_GT(s.val, 5);
  EXPECT_LT(s.val, 30);
  ASSERT_EQ(s.warnings.size(), 1u);
  EXPECT_NE(s.warnings[0].find("no image_03"), std::string::npos);
  const fs::path seq = out.path() / "2011_09_26_drive_0013_sync_02";
  const cv::Mat wide = cv::imread((seq / "0000000001.jpg").string());
  EXPECT_EQ(wide.rows, 128);
  EXPECT_EQ(wide.cols, 1248);
  EXPECT_FALSE(fs::exists(seq / "0000000000.jpg"));  // no previous frame
  EXPECT_TRUE(fs::exists(seq / "0000000142.jpg"));
  EXPECT_FALSE(fs::exists(seq / "0000000143.jpg"));
  const auto K = read_cam_file((seq / "0000000050_cam.txt").string());
  EXPECT_NEAR(K[0][0].item<double>(), 721.5377 * 416 / 1242, 1e-5);
  EXPECT_NEAR(K[0][2].item<double>(), 609.5593 * 416 / 1242, 1e-5);
  EXPECT_NEAR(K[1][1].item<double>(), 721.5377 * 128 / 375, 1e-5);
  EXPECT_NEAR(K[1][2].item<double>(), 172.854 * 128 / 375, 1e-5);

  // Idempotent: a second run writes nothing and changes nothing.
  const auto before = tree(out.path());
  const auto again = prepare(o);
  EXPECT_EQ(again.snippets_written, 0);
  EXPECT_EQ(again.snippets_existing, 142);
  EXPECT_EQ(tree(out.path()), before);

  // The real Eigen test-scene list excludes this drive.
  TempDir out2;
  o.output_dir = out2.path().string();
  o.test_scenes = (sfm::testing::shared_data() / "splits/eigen/test_scenes.txt").string();
  EXPECT_EQ(prepare(o).drives, 0);
}

TEST(PrepareKittiRaw, StaticDetectionOnTheRealDriveFindsNone) {
  SFM_REQUIRE_SHARED_DATA();
  std::vector<std::string> frames;
  for (int i = 0; i < 144; i += 1) {
    char name[32];
    std::snprintf(name, sizeof(name), "%010d.png", i);
    frames.push_back((sfm::testing::kitti_drive() / "image_02/data" / name).string());
  }
  const auto is_static = detect_static_by_flow(frames, 128, 416, 1.0);
  EXPECT_EQ(std::count(is_static.begin(), is_static.end(), true), 0);
  TempDir out;
  PrepareOptions o;
  o.input_dir = (sfm::testing::shared_data() / "kitti_raw").string();
  o.output_dir = out.path().string();
  o.progress = false;
  o.detect_static = StaticDetection::Oxts;
  EXPECT_EQ(prepare(o).static_dropped, 0);
}

TEST(PrepareKittiRaw, RepeatedFramesAreDetectedAsStaticAndDropped) {
  TempDir raw, out;
  const auto date = raw.path() / "2011_09_26";
  sfm::testing::write_kitti_calib(date);
  sfm::testing::write_kitti_camera(date / "2011_09_26_drive_0001_sync", 2, 6, /*repeat_first=*/true);
  sfm::testing::write_kitti_camera(date / "2011_09_26_drive_0002_sync", 2, 6, /*repeat_first=*/false);
  PrepareOptions o;
  o.input_dir = raw.path().string();
  o.output_dir = out.path().string();
  o.height = 64;
  o.width = 208;
  o.progress = false;
  o.detect_static = StaticDetection::Flow;
  const auto s = prepare(o);
  EXPECT_EQ(s.drives, 2);
  EXPECT_EQ(s.static_dropped, 6);  // the whole static drive, none of the moving one
  EXPECT_EQ(s.snippets_written, 4);
  EXPECT_FALSE(fs::exists(out.path() / "2011_09_26_drive_0001_sync_02"));
  // The list in --static-frames drops frames before snippets are formed:
  // the snippet around frame 3 then spans frames 1, 3, 4.
  TempDir out2;
  std::ofstream(out2 / "static.txt") << "2011_09_26 2011_09_26_drive_0002_sync 0000000002\n";
  o.output_dir = (out2 / "prep").string();
  o.detect_static = StaticDetection::None;
  o.static_frames = (out2 / "static.txt").string();
  const auto t = prepare(o);
  EXPECT_EQ(t.static_dropped, 1);
  EXPECT_TRUE(fs::exists(out2 / "prep/2011_09_26_drive_0002_sync_02/0000000003.jpg"));
  EXPECT_FALSE(fs::exists(out2 / "prep/2011_09_26_drive_0002_sync_02/0000000002.jpg"));
}

TEST(PrepareKittiRaw, BadInputNamesTheFileAndLeavesNoHalfWrittenSnippet) {
  TempDir raw;
  const auto date = raw.path() / "2011_09_26";
  sfm::testing::write_kitti_calib(date);
  const auto drive = date / "2011_09_26_drive_0001_sync";
  sfm::testing::write_kitti_camera(drive, 2, 5);
  sfm::testing::write_kitti_camera(drive, 3, 4);
  PrepareOptions o;
  o.input_dir = raw.path().string();
  o.output_dir = (raw / "out").string();
  o.height = 32;
  o.width = 104;
  o.progress = false;
  EXPECT_NE(error_of(o).find("4 frames, but image_02 has 5"), std::string::npos) << error_of(o);

  o.cameras = {2};
  std::ofstream(drive / "image_02/data/0000000003.png") << "broken";
  const auto msg = error_of(o);
  EXPECT_NE(msg.find("0000000003.png: cannot read image"), std::string::npos) << msg;
  for (const auto& e : fs::recursive_directory_iterator(raw / "out")) {
    EXPECT_EQ(e.path().string().find(".tmp."), std::string::npos) << e.path();
  }
  EXPECT_FALSE(fs::exists(raw / "out/2011_09_26_drive_0001_sync_02/0000000002.jpg"));
  EXPECT_FALSE(fs::exists(raw / "out/2011_09_26_drive_0001_sync_02/0000000003.jpg"));

  fs::remove(date / "calib_cam_to_cam.txt");
  const auto calib = error_of(o);
  EXPECT_NE(calib.find("calib_cam_to_cam.txt"), std::string::npos) << calib;

  sfm::testing::write_kitti_calib(date);
  std::ofstream(date / "calib_velo_to_cam.txt") << "R: 1 0 0\n";
  EXPECT_NE(error_of(o).find("calib_velo_to_cam.txt:1: key 'R' expected 9 numbers, got 3"), std::string::npos)
      << error_of(o);
}

TEST(PrepareKittiOdom, SequencesUseP2OfCalib) {
  TempDir root, out;
  const auto seq = root.path() / "sequences" / "04";
  sfm::testing::write_kitti_camera(seq / "tmp", 2, 7);
  fs::create_directories(seq / "image_2");
  for (int i = 0; i < 7; ++i) {
    char a[32], b[32];
    std::snprintf(a, sizeof(a), "%010d.png", i);
    std::snprintf(b, sizeof(b), "%06d.png", i);
    fs::rename(seq / "tmp/image_02/data" / a, seq / "image_2" / b);
  }
  fs::remove_all(seq / "tmp");
  std::ofstream(seq / "calib.txt") << "P0: 707.0912 0 601.8873 0 0 707.0912 183.1104 0 0 0 1 0\n"
                                      "P1: 707.0912 0 601.8873 -379.8145 0 707.0912 183.1104 0 0 0 1 0\n"
                                      "P2: 707.0912 0 601.8873 46.88783 0 707.0912 183.1104 0.1178601 0 0 1 0.006203918\n"
                                      "P3: 707.0912 0 601.8873 -334.1082 0 707.0912 183.1104 1.930130 0 0 1 0.003318969\n";
  PrepareOptions o;
  o.dataset = "kitti_odom";
  o.input_dir = root.path().string();
  o.output_dir = out.path().string();
  o.sequences = {"04"};
  o.seq_length = 5;
  o.progress = false;
  const auto s = prepare(o);
  EXPECT_EQ(s.snippets_written, 3);
  const auto K = read_cam_file((out.path() / "04/000002_cam.txt").string());
  EXPECT_NEAR(K[0][0].item<double>(), 707.0912 * 416 / 1242, 1e-5);
  EXPECT_NEAR(K[1][2].item<double>(), 183.1104 * 128 / 375, 1e-5);
  EXPECT_EQ(cv::imread((out.path() / "04/000002.jpg").string()).cols, 416 * 5);
  o.sequences = {"05"};
  EXPECT_NE(error_of(o).find("sequences/05: odometry sequence folder not found"), std::string::npos);
}

}  // namespace
}  // namespace sfm
