#include "sfmlearner/data/prepare.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include <fstream>

#include "sfmlearner/core/error.h"
#include "sfmlearner/core/text_io.h"
#include "sfmlearner/data/dataset.h"
#include "sfmlearner/io/image_io.h"
#include "sfmlearner/io/kitti.h"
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

// --stride 2, through the command line: a snippet is frames t - 2, t, t + 2,
// its true relative poses span two frames, and a drive too short for that
// span is skipped with a warning that says so.
TEST(PrepareKittiRaw, StrideTwoTakesEverySecondFrameIntoEachSnippet) {
  TempDir raw, out;
  const auto date = raw.path() / "2011_09_26";
  sfm::testing::write_kitti_calib(date);
  const auto drive = date / "2011_09_26_drive_0001_sync";
  sfm::testing::write_kitti_camera(drive, 2, 7, false, 416, 128);
  fs::create_directories(drive / "ground_truth");
  {
    std::ofstream poses(drive / "ground_truth/poses_02.txt");  // forward at 1 m per frame
    for (int i = 0; i < 7; ++i) poses << "1 0 0 0 0 1 0 0 0 0 1 " << i << "\n";
  }
  sfm::testing::write_kitti_camera(date / "2011_09_26_drive_0002_sync", 2, 4, false, 416, 128);
  const auto r = sfm::testing::run_cli("prepare --input " + raw.path().string() + " --output " + out.path().string() +
                                       " --cameras 2 --stride 2 --height 64 --width 208 --val-fraction 0");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  // Targets 2, 3, 4 of the 7-frame drive (stride 1 would give 1..5); the
  // 4-frame drive cannot hold a 5-frame span.
  EXPECT_NE(r.output.find("snippets: 3 written"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("fewer than the 5 a snippet spans"), std::string::npos) << r.output;
  const fs::path seq = out.path() / "2011_09_26_drive_0001_sync_02";
  EXPECT_TRUE(fs::exists(seq / "0000000002.jpg"));
  EXPECT_TRUE(fs::exists(seq / "0000000004.jpg"));
  EXPECT_FALSE(fs::exists(seq / "0000000001.jpg"));
  EXPECT_FALSE(fs::exists(seq / "0000000005.jpg"));
  // The snippet of frame 3 begins with frame 1, not frame 2.
  const cv::Mat wide = cv::imread((seq / "0000000003.jpg").string());
  ASSERT_EQ(wide.size(), cv::Size(3 * 208, 64));
  auto diff_to = [&](int frame) {
    char name[32];
    std::snprintf(name, sizeof(name), "%010d.png", frame);
    cv::Mat small, d;
    cv::resize(cv::imread((drive / "image_02/data" / name).string()), small, cv::Size(208, 64), 0, 0, cv::INTER_AREA);
    cv::absdiff(wide(cv::Rect(0, 0, 208, 64)), small, d);
    return cv::mean(d)[0];
  };
  EXPECT_LT(diff_to(1), 3.0);  // JPEG only
  EXPECT_GT(diff_to(2), 2 * diff_to(1));
  // src_from_tgt: the source two frames back sees the target 2 m ahead.
  const auto rows = read_number_rows((seq / "0000000003_pose.txt").string(), 12);
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_DOUBLE_EQ(rows[0][11], 2.0);
  EXPECT_DOUBLE_EQ(rows[1][11], -2.0);
  SnippetDataset ds(out.path().string(), "train", 3, 64, 208, Augmentation{});
  EXPECT_EQ(ds.size(), 3u);

  const auto zero = sfm::testing::run_cli("prepare --input " + raw.path().string() + " --output " +
                                          (out / "zero").string() + " --stride 0");
  EXPECT_NE(zero.exit_code, 0);
  EXPECT_NE(zero.output.find("--stride"), std::string::npos) << zero.output;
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
  EXPECT_NE(msg.find("0000000003.png: not a readable image"), std::string::npos) << msg;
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

namespace sfm {
namespace {

namespace fs = std::filesystem;
using sfm::testing::TempDir;

// Frames of a camera sliding sideways over a blurred-noise panorama; with
// `still` frames at the end repeating the last one.
std::vector<cv::Mat> sliding_frames(int n, int still, int w, int h) {
  cv::Mat noise(h, w + n * 10, CV_8UC3);
  cv::randu(noise, cv::Scalar::all(0), cv::Scalar::all(255));
  cv::Mat pano;
  cv::GaussianBlur(noise, pano, cv::Size(0, 0), 2.5);
  std::vector<cv::Mat> out;
  for (int i = 0; i < n + still; ++i) out.push_back(pano(cv::Rect(std::min(i, n - 1) * 10, 0, w, h)).clone());
  return out;
}

TEST(PrepareCityscapes, EverySecondFrameResizedTo171AndCroppedTo128) {
  TempDir root, out;
  const auto img_dir = root.path() / "leftImg8bit_sequence/train/aachen";
  const auto cam_dir = root.path() / "camera/train/aachen";
  fs::create_directories(img_dir);
  fs::create_directories(cam_dir);
  const auto frames = sliding_frames(7, 0, 512, 256);  // a quarter of 2048 x 1024
  for (int i = 0; i < 7; ++i) {
    char name[64];
    std::snprintf(name, sizeof(name), "aachen_000000_%06d_leftImg8bit.png", 13 + i);
    cv::imwrite((img_dir / name).string(), frames[i]);
  }
  std::ofstream(cam_dir / "aachen_000000_000019_camera.json")
      << R"({"extrinsic": {"baseline": 0.2}, "intrinsic": {"fx": 562.5, "fy": 563.0, "u0": 255.0, "v0": 128.5}})";
  PrepareOptions o;
  o.dataset = "cityscapes";
  o.input_dir = root.path().string();
  o.output_dir = out.path().string();
  o.progress = false;
  const auto s = prepare(o);
  EXPECT_EQ(s.snippets_written, 3);  // targets 15, 16, 17 with sources at +-2
  const auto K = read_cam_file((out.path() / "aachen_000000/000016_cam.txt").string());
  EXPECT_NEAR(K[0][0].item<double>(), 562.5 * 416 / 512, 1e-4);
  EXPECT_NEAR(K[0][2].item<double>(), 255.0 * 416 / 512, 1e-4);
  EXPECT_NEAR(K[1][1].item<double>(), 563.0 * 171 / 256, 1e-4);
  EXPECT_NEAR(K[1][2].item<double>(), 128.5 * 171 / 256, 1e-4);  // the bottom crop keeps cy
  const cv::Mat wide = cv::imread((out.path() / "aachen_000000/000016.jpg").string());
  EXPECT_EQ(wide.size(), cv::Size(1248, 128));
  // The first frame of snippet 16 is frame 14 (every second frame): compare with it directly.
  cv::Mat expect;
  cv::resize(frames[1], expect, cv::Size(416, 171), 0, 0, cv::INTER_AREA);
  cv::Mat diff;
  cv::absdiff(wide(cv::Rect(0, 0, 416, 128)), expect(cv::Rect(0, 0, 416, 128)), diff);
  EXPECT_LT(cv::mean(diff)[0], 3.0);  // JPEG only

  fs::remove(cam_dir / "aachen_000000_000019_camera.json");
  try {
    prepare(o);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("camera intrinsics file not found"), std::string::npos) << e.what();
  }
}

TEST(PrepareVideo, VideoFileWithFieldOfViewSubsamplingAndStaticFrames) {
  TempDir dir;
  const auto video = (dir / "drive.avi").string();
  {
    cv::VideoWriter w(video, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 10, cv::Size(320, 160));
    ASSERT_TRUE(w.isOpened());
    for (const auto& f : sliding_frames(12, 6, 320, 160)) w.write(f);
  }
  // Through the command line, as a user would.
  const auto r = sfm::testing::run_cli("prepare --dataset video --input " + video + " --output " +
                                       (dir / "out").string() + " --hfov 90 --every 2 --detect-static flow " +
                                       "--height 64 --width 128 --val-fraction 0");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  // 18 frames, every second kept: 0, 2, ..., 16. Frames 12..17 repeat frame 11, so
  // 14 and 16 do not move against the last kept frame (12): 7 frames, 5 snippets.
  EXPECT_NE(r.output.find("static frames dropped 2"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("snippets: 5 written"), std::string::npos) << r.output;
  const auto K = read_cam_file((dir / "out/drive/000002_cam.txt").string());
  EXPECT_NEAR(K[0][0].item<double>(), 160.0 * 128 / 320, 1e-4);  // fx = (W/2) / tan(45 deg) = 160 at 320 px
  EXPECT_NEAR(K[0][2].item<double>(), 159.5 * 128 / 320, 1e-4);
  EXPECT_TRUE(fs::exists(dir / "out/drive/000008.jpg"));
  EXPECT_FALSE(fs::exists(dir / "out/drive/000001.jpg"));  // odd frames are skipped
  SnippetDataset ds((dir / "out").string(), "train", 3, 64, 128, Augmentation{});
  EXPECT_EQ(ds.size(), 5u);

  const auto none = sfm::testing::run_cli("prepare --dataset video --input " + video + " --output " +
                                          (dir / "out2").string());
  EXPECT_EQ(none.exit_code, 1);
  EXPECT_NE(none.output.find("needs intrinsics"), std::string::npos) << none.output;
  std::ofstream(dir / "junk.mp4") << "not a video";
  const auto junk = sfm::testing::run_cli("prepare --dataset video --hfov 60 --input " + (dir / "junk.mp4").string() +
                                          " --output " + (dir / "out3").string());
  EXPECT_EQ(junk.exit_code, 1);
  EXPECT_NE(junk.output.find("junk.mp4"), std::string::npos) << junk.output;
}

// `frames` written as dir/frames/f<i>.png, and the options that prepare that
// folder as a video into dir/out (fx 150, no progress output).
PrepareOptions image_folder_video(const fs::path& dir, const std::vector<cv::Mat>& frames) {
  fs::create_directories(dir / "frames");
  for (size_t i = 0; i < frames.size(); ++i) {
    cv::imwrite((dir / ("frames/f" + std::to_string(i) + ".png")).string(), frames[i]);
  }
  PrepareOptions o;
  o.dataset = "video";
  o.input_dir = (dir / "frames").string();
  o.output_dir = (dir / "out").string();
  o.progress = false;
  o.video.fx = 150;
  return o;
}

TEST(PrepareVideo, ImageFolderWithExplicitIntrinsics) {
  TempDir dir;
  PrepareOptions o = image_folder_video(dir.path(), sliding_frames(5, 0, 200, 100));
  o.height = 32;
  o.width = 64;
  o.seq_length = 5;
  o.video.cx = 99;
  o.video.cy = 49;
  const auto s = prepare(o);
  EXPECT_EQ(s.snippets_written, 1);
  const auto K = read_cam_file((dir / "out/frames/000002_cam.txt").string());
  EXPECT_NEAR(K[1][1].item<double>(), 150.0 * 32 / 100, 1e-4);  // fy defaults to fx
  EXPECT_NEAR(K[0][2].item<double>(), 99.0 * 64 / 200, 1e-4);
}

// A video's snippets at --stride 2: frames t - 2, t, t + 2 of those --every keeps.
TEST(PrepareVideo, StrideSpacesTheSnippetsFrames) {
  TempDir dir;
  const auto frames = sliding_frames(6, 0, 200, 100);
  PrepareOptions o = image_folder_video(dir.path(), frames);
  o.height = 64;
  o.width = 128;
  o.stride = 2;
  const auto s = prepare(o);
  EXPECT_EQ(s.snippets_written, 2);  // targets 2 and 3
  EXPECT_TRUE(fs::exists(dir / "out/frames/000003.jpg"));
  const cv::Mat wide = cv::imread((dir / "out/frames/000003.jpg").string());
  ASSERT_EQ(wide.size(), cv::Size(3 * 128, 64));
  auto diff = [&](int k, int frame) {
    cv::Mat small, d;
    cv::resize(frames[frame], small, cv::Size(128, 64), 0, 0, cv::INTER_AREA);
    cv::absdiff(wide(cv::Rect(128 * k, 0, 128, 64)), small, d);
    return cv::mean(d)[0];
  };
  for (int k = 0; k < 3; ++k) {  // frames 1, 3, 5, each nearer its frame than the frame before it
    EXPECT_LT(diff(k, 1 + 2 * k), 6.0) << "frame " << k;  // JPEG only
    EXPECT_LT(2 * diff(k, 1 + 2 * k), diff(k, 2 * k)) << "frame " << k;
  }
  o.output_dir = (dir / "out2").string();
  o.stride = 3;  // a 7-frame span in 6 frames
  try {
    prepare(o);
    FAIL();
  } catch (const OptionError& e) {
    EXPECT_NE(std::string(e.what()).find("fewer than the 7 a snippet"), std::string::npos) << e.what();
  }
}

// A camera's folder: upper-case .JPG and .JPEG names, as `infer` reads them.
TEST(PrepareVideo, ImageFolderOfUpperCaseJpegNames) {
  TempDir dir;
  fs::create_directories(dir / "DCIM");
  const auto frames = sliding_frames(4, 0, 200, 100);
  for (int i = 0; i < 4; ++i) {
    cv::imwrite((dir / ("DCIM/IMG_000" + std::to_string(i) + (i % 2 ? ".JPEG" : ".JPG"))).string(), frames[i]);
  }
  std::ofstream(dir / "DCIM" / "notes.txt") << "not an image";
  const auto r = sfm::testing::run_cli("prepare --dataset video --input " + (dir / "DCIM").string() + " --output " +
                                       (dir / "out").string() + " --hfov 60 --height 32 --width 64 --val-fraction 0");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("snippets: 2 written"), std::string::npos) << r.output;  // 4 frames, 3-frame snippets
  EXPECT_EQ(list_images(dir / "DCIM").size(), 4u);
  EXPECT_EQ(fs::path(list_images(dir / "DCIM").front()).filename(), "IMG_0000.JPG");
}

}  // namespace
}  // namespace sfm
