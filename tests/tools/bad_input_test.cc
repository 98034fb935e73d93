// Bad input through the command line, for every reader: each case spoils one
// file of a small valid world (missing, empty, truncated, wrong fields,
// non-numbers, NaN/inf, wrong size or channels, a folder in its place), runs
// the command a user would, and expects exit code 1 with a one-line
// "error: ..." naming the file (or the config key) and what was expected:
// never a crash, an abort or an uncaught exception.
//
// Every case tried, with the message it got, is listed in docs/BAD_INPUT.md;
// each test checks that the table there has a row for each of its cases. To
// regenerate the table: SFM_BAD_INPUT_TABLE=DIR ctest -R BadInput, then
// scripts/bad_input_table.sh DIR > docs/BAD_INPUT.md.
#include <gtest/gtest.h>
#include <matio.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include <fstream>
#include <functional>
#include <iterator>
#include <sstream>

#include "sfmlearner/io/npy.h"
#include "tests/synthetic_snippets.h"
#include "tests/test_util.h"

namespace sfm {
namespace {

namespace fs = std::filesystem;
using sfm::testing::run_cli;
using sfm::testing::TempDir;

using sfm::testing::slurp;

void spit(const fs::path& p, const std::string& s) { std::ofstream(p, std::ios::binary | std::ios::trunc) << s; }

void replace_all(std::string& s, const std::string& from, const std::string& to) {
  for (size_t at = s.find(from); !from.empty() && at != std::string::npos; at = s.find(from, at + to.size()))
    s.replace(at, from.size(), to);
}

// The n-th whitespace-separated token of line `line` (0-based) replaced.
std::string replace_token(const std::string& text, int line, int token, const std::string& with) {
  std::istringstream in(text);
  std::string l, out;
  for (int i = 0; std::getline(in, l); ++i) {
    if (i == line) {
      std::istringstream ls(l);
      std::vector<std::string> toks{std::istream_iterator<std::string>(ls), {}};
      if (token < static_cast<int>(toks.size())) toks[token] = with;
      l.clear();
      for (const auto& t : toks) l += (l.empty() ? "" : " ") + t;
    }
    out += l + "\n";
  }
  return out;
}

std::string drop_token(const std::string& text, int line) {
  std::istringstream in(text);
  std::string l, out;
  for (int i = 0; std::getline(in, l); ++i) {
    if (i == line) l = l.substr(0, l.find_last_of(" \t"));
    out += l + "\n";
  }
  return out;
}

// How one file is spoilt. The original comes back when the case is done.
struct Spoil {
  std::string name;
  std::function<void(const fs::path&)> apply;
};

Spoil missing() {
  return {"missing", [](const fs::path& p) { fs::remove_all(p); }};
}
Spoil empty() {
  return {"empty", [](const fs::path& p) { spit(p, ""); }};
}
Spoil folder() {
  return {"a folder", [](const fs::path& p) {
            fs::remove_all(p);
            fs::create_directories(p);
          }};
}
Spoil truncated(double keep = 0.5) {
  return {"truncated", [keep](const fs::path& p) {
            const auto s = slurp(p);
            spit(p, s.substr(0, static_cast<size_t>(static_cast<double>(s.size()) * keep)));
          }};
}
Spoil content(const std::string& name, const std::string& text) {
  return {name, [text](const fs::path& p) { spit(p, text); }};
}
Spoil edit(const std::string& name, std::function<std::string(const std::string&)> fn) {
  return {name, [fn](const fs::path& p) { spit(p, fn(slurp(p))); }};
}
Spoil token(const std::string& name, int line, int tok, const std::string& with) {
  return edit(name, [=](const std::string& s) { return replace_token(s, line, tok, with); });
}
Spoil image(const std::string& name, const cv::Mat& img, const std::string& ext) {
  return {name, [img, ext](const fs::path& p) {
            std::vector<uchar> buf;
            cv::imencode(ext, img, buf);
            spit(p, std::string(buf.begin(), buf.end()));
          }};
}
Spoil garbage() { return content("not this format", "this is not the file you are looking for\n\x01\x02\x03"); }

// Saves a file (or folder) and puts it back.
class Restore {
 public:
  explicit Restore(fs::path p) : path_(std::move(p)), backup_(path_.string() + ".orig") {
    fs::remove_all(backup_);
    if (fs::exists(path_)) fs::copy(path_, backup_, fs::copy_options::recursive);
  }
  ~Restore() {
    std::error_code ec;
    fs::remove_all(path_, ec);
    if (fs::exists(backup_)) fs::rename(backup_, path_, ec);
  }

 private:
  fs::path path_, backup_;
};

// The small valid world every case spoils one file of, built once per test
// process: a synthetic KITTI raw drive (images, calibration, oxts, lidar), an
// odometry sequence, training snippets, a one-step checkpoint and its
// exported models, Make3D files, predictions and a video.
class World {
 public:
  static World& get() {
    static World w;
    return w;
  }
  fs::path root() const { return dir_.path(); }
  fs::path operator/(const std::string& rel) const { return dir_ / rel; }
  std::string p(const std::string& rel) const { return (dir_ / rel).string(); }

  const fs::path raw_date() const { return dir_ / "raw/2011_09_26"; }
  const fs::path drive() const { return raw_date() / "2011_09_26_drive_0001_sync"; }

 private:
  World() {
    auto ok = [](const std::string& args) {
      const auto r = run_cli(args);
      if (r.exit_code != 0) throw std::runtime_error("fixture: sfmlearner " + args + " failed:\n" + r.output);
    };
    ok("synth --out " + p("raw") + " --frames 6 --width 160 --height 48 --supersample 1 --cameras 2");
    ok("synth --out " + p("odo") + " --layout kitti_odometry --sequence 09 --frames 6 --width 160 --height 48 "
       "--supersample 1 --cameras 2");
    spit(dir_ / "test_files.txt",
         "2011_09_26/2011_09_26_drive_0001_sync/image_02/data/0000000002.png\n"
         "2011_09_26/2011_09_26_drive_0001_sync/image_02/data/0000000003.png\n");
    sfm::testing::write_synthetic_snippets(dir_ / "data", 4, 3, 64, 96, /*val_fraction=*/0.0);
    spit(dir_ / "config.yaml", "data: {root: " + p("data") + ", height: 64, width: 96, num_workers: 0}\n"
                               "model: {width_mult: 0.25}\n"
                               "optim: {batch_size: 4}\n"
                               "train: {steps: 1, device: cpu, log_every: 1, val_every: 0, checkpoint_every: 1, "
                               "image_every: 0}\n");
    ok("train --config " + p("config.yaml") + " --out " + p("run") + " --no-progress");
    ok("export --checkpoint " + p("run/ckpt_00000001.pt") + " --out " + p("models"));
    const std::vector<float> depth(2 * 48 * 160, 10.0f);
    write_npy(p("pred.npy"), {2, 48, 160}, depth.data());
    // Make3D: one test image and its laser grid.
    fs::create_directories(dir_ / "make3d/Test134");
    fs::create_directories(dir_ / "make3d/Gridlaserdata");
    cv::imwrite(p("make3d/Test134/img-a.jpg"), cv::imread(p("raw/2011_09_26/2011_09_26_drive_0001_sync/image_02/data/"
                                                              "0000000000.png")));
    write_grid(dir_ / "make3d/Gridlaserdata/depth_sph_corr-a.mat", 55, 305, 4);
    // A six-frame video of the drive.
    cv::VideoWriter v(p("drive.mp4"), cv::VideoWriter::fourcc('m', 'p', '4', 'v'), 10, cv::Size(160, 48));
    for (int i = 0; i < 6; ++i) {
      char name[64];
      std::snprintf(name, sizeof(name), "image_02/data/%010d.png", i);
      v.write(cv::imread((drive() / name).string()));
    }
    v.release();
  }

  static void write_grid(const fs::path& path, int rows, int cols, int channels) {
    std::vector<double> data(static_cast<size_t>(rows) * cols * channels, 5.0);
    mat_t* mat = Mat_CreateVer(path.c_str(), nullptr, MAT_FT_MAT5);
    size_t dims[3] = {static_cast<size_t>(rows), static_cast<size_t>(cols), static_cast<size_t>(channels)};
    matvar_t* var = Mat_VarCreate("Position3DGrid", MAT_C_DOUBLE, MAT_T_DOUBLE, 3, dims, data.data(), 0);
    Mat_VarWrite(mat, var, MAT_COMPRESSION_NONE);
    Mat_VarFree(var);
    Mat_Close(mat);
  }

  TempDir dir_;
};

struct Case {
  std::string reader;   // what is read, as the table names it
  std::string file;     // the spoilt file, relative to the world
  Spoil spoil;
  std::string command;  // sfmlearner arguments; {W} is the world's folder
  std::string expect;   // a fragment of the message
  std::string names{};  // what the message must name (default: the spoilt file)
};

std::string expand(std::string s) {
  replace_all(s, "{W}", World::get().root().string());
  return s;
}

// Runs every case; each must exit 1 with "error: ..." naming the file and
// saying what was expected. Returns the table rows.
void run_cases(const std::string& group, const std::vector<Case>& cases) {
  auto& w = World::get();
  const std::string docs = slurp(fs::path(SFM_SOURCE_DIR) / "docs" / "BAD_INPUT.md");
  std::string table;
  for (const auto& c : cases) {
    const fs::path file = w / c.file;
    std::string message;
    {
      Restore keep(file);
      c.spoil.apply(file);
      const auto r = run_cli(expand(c.command));
      SCOPED_TRACE(c.reader + " / " + c.spoil.name + ": sfmlearner " + expand(c.command) + "\n" + r.output);
      EXPECT_EQ(r.exit_code, 1);
      for (const char* crash : {"Segmentation", "terminate called", "Aborted", "Sanitizer", "core dumped"}) {
        EXPECT_EQ(r.output.find(crash), std::string::npos) << crash;
      }
      // The error is the last line, one line.
      std::string out = r.output;
      while (!out.empty() && out.back() == '\n') out.pop_back();
      message = out.substr(out.rfind('\n') == std::string::npos ? 0 : out.rfind('\n') + 1);
      EXPECT_EQ(message.rfind("error: ", 0), 0u) << message;
      const std::string named = c.names.empty() ? file.string() : expand(c.names);
      EXPECT_NE(message.find(named), std::string::npos) << "the message does not name " << named;
      EXPECT_NE(message.find(c.expect), std::string::npos) << "expected '" << c.expect << "' in: " << message;
    }
    replace_all(message, w.root().string(), "<dir>");
    replace_all(message, "|", "\\|");
    const std::string row_key = "| " + c.reader + " | " + c.spoil.name + " |";
    EXPECT_NE(docs.find(row_key), std::string::npos) << "docs/BAD_INPUT.md has no row '" << row_key << "'";
    std::string cmd = c.command;
    replace_all(cmd, "{W}", "<dir>");
    table += row_key + " `" + cmd.substr(0, cmd.find(' ')) + "` | " + message + " |\n";
  }
  if (const char* dir = std::getenv("SFM_BAD_INPUT_TABLE")) {
    fs::create_directories(dir);
    spit(fs::path(dir) / (group + ".md"), table);
  }
}

const std::string kDrive = "raw/2011_09_26/2011_09_26_drive_0001_sync";
const std::string kTrain = "train --config {W}/config.yaml --out {W}/case_run --no-progress";
const std::string kPrepare = "prepare --dataset kitti_raw_eigen --input {W}/raw --output {W}/case_prep --height 32 "
                             "--width 96";
const std::string kEvalDepth =
    "eval-depth --kitti-dir {W}/raw --test-files {W}/test_files.txt --checkpoint {W}/run/ckpt_00000001.pt";
const std::string kEvalPose =
    "eval-pose --odometry-dir {W}/odo --sequence 09 --seq-length 3 --checkpoint {W}/run/ckpt_00000001.pt";
const std::string kInferPoseGt =
    "infer pose --model {W}/models/pose.pt --input {W}/" + kDrive + "/image_02/data --out {W}/case_out --gt {W}/" +
    kDrive + " --no-progress";

cv::Mat grey(int h, int w) { return cv::Mat(h, w, CV_8UC1, cv::Scalar(90)); }
cv::Mat colour(int h, int w) { return cv::Mat(h, w, CV_8UC3, cv::Scalar(20, 90, 200)); }

TEST(BadInput, Images) {
  const std::string snippet = "data/seq_00/0000000001.jpg";
  const std::string frame = kDrive + "/image_02/data/0000000003.png";
  const std::string infer = "infer depth --model {W}/models/depth.pt --input {W}/" + frame + " --out {W}/case_out "
                            "--no-progress";
  run_cases("images", {
      {"training snippet (.jpg)", snippet, missing(), kTrain, "file not found"},
      {"training snippet (.jpg)", snippet, empty(), kTrain, "empty file"},
      {"training snippet (.jpg)", snippet, truncated(), kTrain, "truncated JPEG"},
      {"training snippet (.jpg)", snippet, garbage(), kTrain, "not a readable image"},
      {"training snippet (.jpg)", snippet, image("grey", grey(64, 288), ".jpg"), kTrain, "expected a colour image"},
      {"training snippet (.jpg)", snippet, image("wrong width", colour(64, 200), ".jpg"), kTrain,
       "is not 3 frames side by side"},
      {"training snippet (.jpg)", snippet, folder(), kTrain, "expected a file, found a folder"},
      {"raw frame (.png), prepare", frame, truncated(), kPrepare, "truncated PNG"},
      {"raw frame (.png), prepare", frame, image("wrong size", colour(48, 150), ".png"), kPrepare, "expected 160 x 48"},
      {"raw frame (.png), prepare", frame, garbage(), kPrepare, "not a readable image"},
      {"image, infer depth", frame, missing(), infer, "no such file"},
      {"image, infer depth", frame, empty(), infer, "empty file"},
      {"image, infer depth", frame, truncated(), infer, "truncated PNG"},
      {"image, infer depth", frame, image("16-bit", cv::Mat(48, 160, CV_16UC3, cv::Scalar(900, 9, 9)), ".png"), infer,
       "expected an 8-bit image"},
      {"image, infer depth", frame, image("grey", grey(48, 160), ".png"), infer, "expected a colour image"},
      {"test image, eval-depth", frame, garbage(), kEvalDepth, "not a readable image"},
  });
}

TEST(BadInput, Calibration) {
  const std::string c2c = "raw/2011_09_26/calib_cam_to_cam.txt";
  const std::string v2c = "raw/2011_09_26/calib_velo_to_cam.txt";
  const std::string i2v = "raw/2011_09_26/calib_imu_to_velo.txt";
  auto p_rect_02 = [](std::function<std::string(std::string)> fn) {
    return [fn](const std::string& s) {
      std::istringstream in(s);
      std::string l, out;
      while (std::getline(in, l)) out += (l.rfind("P_rect_02:", 0) == 0 ? fn(l) : l) + "\n";
      return out;
    };
  };
  run_cases("calibration", {
      {"calib_cam_to_cam.txt", c2c, missing(), kPrepare, "calibration file missing"},
      {"calib_cam_to_cam.txt", c2c, empty(), kPrepare, "empty file"},
      {"calib_cam_to_cam.txt", c2c, folder(), kPrepare, "expected a file, found a folder"},
      {"calib_cam_to_cam.txt", c2c, truncated(0.45), kPrepare, "expected 12 numbers"},
      {"calib_cam_to_cam.txt", c2c,
       edit("11 numbers for P_rect_02", p_rect_02([](std::string l) { return l.substr(0, l.find_last_of(' ')); })),
       kPrepare, "expected 12 numbers, got 11"},
      {"calib_cam_to_cam.txt", c2c, edit("a non-number", p_rect_02([](std::string l) { return l + "x"; })), kPrepare,
       "expected a number"},
      {"calib_cam_to_cam.txt", c2c,
       edit("NaN", p_rect_02([](std::string l) { return "P_rect_02: nan" + l.substr(l.find(' ', 12)); })), kPrepare,
       "expected a finite number"},
      {"calib_cam_to_cam.txt", c2c,
       edit("inf", p_rect_02([](std::string l) { return "P_rect_02: inf" + l.substr(l.find(' ', 12)); })), kPrepare,
       "expected a finite number"},
      {"calib_cam_to_cam.txt", c2c, edit("a line without 'key:'", [](std::string s) { return "P_rect_02 1 2 3\n" + s; }),
       kPrepare, "expected 'key: values'"},
      {"calib_velo_to_cam.txt", v2c, missing(), kEvalDepth, "file not found"},
      {"calib_velo_to_cam.txt", v2c, token("8 numbers for R", 1, 9, ""), kEvalDepth, "expected 9 numbers, got 8"},
      {"calib_velo_to_cam.txt", v2c, token("a non-number", 2, 2, "1.0.0"), kEvalDepth, "expected a number"},
      {"calib_velo_to_cam.txt", v2c, token("NaN", 2, 1, "NaN"), kEvalDepth, "expected a finite number"},
      {"calib_imu_to_velo.txt", i2v, missing(), kInferPoseGt, "file not found"},
      {"calib_imu_to_velo.txt", i2v, token("2 numbers for T", 2, 3, ""), kInferPoseGt, "expected 3 numbers, got 2"},
      {"calib_imu_to_velo.txt", i2v, token("inf", 1, 1, "-inf"), kInferPoseGt, "expected a finite number"},
  });
}

TEST(BadInput, OxtsAndLidar) {
  const std::string oxts = kDrive + "/oxts/data/0000000002.txt";
  const std::string velo = kDrive + "/velodyne_points/data/0000000002.bin";
  std::string nan_point(16, '\0');
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::memcpy(nan_point.data(), &nan, 4);
  run_cases("oxts_lidar", {
      {"oxts record", oxts, missing(), kInferPoseGt, "5 oxts records for 6 frames", "{W}/" + kDrive + "/oxts/data"},
      {"oxts record", oxts, empty(), kInferPoseGt, "empty file"},
      {"oxts record", oxts, edit("29 numbers", [](std::string s) { return drop_token(s, 0); }), kInferPoseGt,
       "expected 30 numbers, got 29"},
      {"oxts record", oxts, token("a non-number", 0, 4, "north"), kInferPoseGt, "expected a number"},
      {"oxts record", oxts, token("NaN", 0, 0, "nan"), kInferPoseGt, "expected a finite number"},
      {"oxts record", oxts, folder(), kInferPoseGt, "expected a file, found a folder"},
      {"velodyne scan (.bin)", velo, missing(), kEvalDepth, "are missing"},
      {"velodyne scan (.bin)", velo, truncated(0.4999), kEvalDepth, "not a whole number of (x, y, z, r) float32 rows"},
      {"velodyne scan (.bin)", velo, edit("a NaN point", [nan_point](std::string s) { return nan_point + s; }),
       kEvalDepth, "NaN or infinite"},
      {"velodyne scan (.bin)", velo, empty(), kEvalDepth, "empty file"},
      {"velodyne scan (.bin)", velo, folder(), kEvalDepth, "expected a file, found a folder"},
  });
}

TEST(BadInput, PosesAndTimes) {
  const std::string poses = "odo/poses/09.txt";
  const std::string times = "odo/sequences/09/times.txt";
  const std::string infer_gt = "infer pose --model {W}/models/pose.pt --input {W}/odo/sequences/09/image_2 --out "
                               "{W}/case_out --gt {W}/odo/poses/09.txt --no-progress";
  run_cases("poses_times", {
      {"poses (poses/NN.txt)", poses, missing(), kEvalPose, "file not found"},
      {"poses (poses/NN.txt)", poses, empty(), kEvalPose, "empty file"},
      {"poses (poses/NN.txt)", poses, edit("11 numbers", [](std::string s) { return drop_token(s, 2); }), kEvalPose,
       "expected 12 numbers, got 11"},
      {"poses (poses/NN.txt)", poses, token("a non-number", 1, 3, "1,5"), kEvalPose, "expected a number"},
      {"poses (poses/NN.txt)", poses, token("NaN", 1, 3, "nan"), kEvalPose, "expected a finite number"},
      {"poses (poses/NN.txt)", poses, token("inf", 0, 0, "inf"), kEvalPose, "expected a finite number"},
      {"poses (poses/NN.txt)", poses, truncated(0.5), kEvalPose, "poses for the 6 images"},
      {"poses (poses/NN.txt)", poses, folder(), kEvalPose, "expected a file, found a folder"},
      {"poses, infer pose --gt", poses, edit("11 numbers", [](std::string s) { return drop_token(s, 0); }), infer_gt,
       "expected 12 numbers, got 11"},
      {"times.txt", times, missing(), kEvalPose, "file not found"},
      {"times.txt", times, token("a non-number", 2, 0, "0.2s"), kEvalPose, "expected a number"},
      {"times.txt", times, edit("two numbers on a line", [](std::string s) { return "0 1\n" + s; }), kEvalPose,
       "expected 1 number, got 2"},
      {"times.txt", times, edit("one line short", [](std::string s) { return s.substr(s.find('\n') + 1); }), kEvalPose,
       "5 timestamps for the 6 images"},
  });
}

TEST(BadInput, CamFilesAndSplitLists) {
  const std::string cam = "data/seq_00/0000000002_cam.txt";
  run_cases("cam_split", {
      {"_cam.txt", cam, missing(), kTrain, "file not found"},
      {"_cam.txt", cam, empty(), kTrain, "expected 9 numbers"},
      {"_cam.txt", cam, content("8 numbers", "57.6,0.,48,0.,57.6,32,0.,0.\n"), kTrain, "expected 9 numbers"},
      {"_cam.txt", cam, content("a non-number", "57.6,0.,48,0.,57.6,32,0.,0.,one\n"), kTrain, "expected a number"},
      {"_cam.txt", cam, content("NaN", "nan,0.,48,0.,57.6,32,0.,0.,1.\n"), kTrain, "expected a finite number"},
      {"_cam.txt", cam, content("zero focal length", "0,0.,48,0.,57.6,32,0.,0.,1.\n"), kTrain,
       "expected positive focal lengths"},
      {"train.txt", "data/train.txt", missing(), kTrain, "file not found"},
      {"train.txt", "data/train.txt", empty(), kTrain, "empty split list"},
      {"train.txt", "data/train.txt", content("three fields", "seq_00 0000000001 extra\n"), kTrain,
       "expected '<folder> <frame>'"},
      {"train.txt", "data/train.txt",
       edit("an absent snippet", [](std::string s) { replace_all(s, "0000000000", "0000000099"); return s; }), kTrain,
       "file not found",
       "{W}/data/seq_00/0000000099.jpg"},
      {"eval-depth test list", "test_files.txt", missing(), kEvalDepth, "file not found"},
      {"eval-depth test list", "test_files.txt", content("not date/drive/image_0X/data/frame", "0000000002.png\n"),
       kEvalDepth, "expected 'date/drive/image_0X/data/frame.png'"},
      {"eval-depth test list", "test_files.txt",
       content("every image absent", "2011_09_26/2011_09_26_drive_0009_sync/image_02/data/0000000002.png\n"),
       kEvalDepth, "missing"},
      {"eval-depth test list", "test_files.txt", folder(), kEvalDepth, "expected a file, found a folder"},
      {"prepare --test-scenes", "test_scenes.txt", missing(), kPrepare + " --test-scenes {W}/test_scenes.txt",
       "file not found"},
  });
}

TEST(BadInput, Configs) {
  const std::string cfg = "config.yaml";
  run_cases("configs", {
      {"YAML config", cfg, missing(), kTrain, "file not found"},
      {"YAML config", cfg, empty(), kTrain, "data.root"},
      {"YAML config", cfg, folder(), kTrain, "expected a file, found a folder"},
      {"YAML config", cfg, content("not YAML", "data: {root: [unclosed\n"), kTrain, "YAML"},
      {"YAML config", cfg,
       edit("an unknown key", [](std::string s) { replace_all(s, "batch_size: 4", "batch_size: 4, lr_decay: 0.5"); return s; }),
       kTrain, "optim.lr_decay"},
      {"YAML config", cfg, edit("a misspelt section", [](std::string s) { return s + "trian: {steps: 2}\n"; }), kTrain,
       "trian"},
      {"YAML config", cfg, edit("a wrong type", [](std::string s) { return s + "loss: {smooth_weight: lots}\n"; }),
       kTrain, "loss.smooth_weight"},
      {"YAML config", cfg, edit("out of range", [](std::string s) { return s + "loss: {ssim_weight: 1.5}\n"; }),
       kTrain, "loss.ssim_weight"},
      {"YAML config", cfg, edit("NaN", [](std::string s) { return s + "loss: {smooth_weight: .nan}\n"; }), kTrain,
       "loss.smooth_weight"},
      {"YAML config", cfg, edit("a duplicate section", [](std::string s) { return s + "model: {width_mult: 0.5}\n"; }),
       kTrain, "key 'model' appears twice"},
      {"--set", cfg, {"unknown key", [](const fs::path&) {}}, kTrain + " --set optim.learning_rate=1", "optim.learning_rate",
       "optim.learning_rate"},
      {"--set", cfg, {"no '='", [](const fs::path&) {}}, kTrain + " --set optim.lr", "key.path=value", "optim.lr"},
  });
}

TEST(BadInput, CheckpointsAndModels) {
  const std::string ckpt = "run/ckpt_00000001.pt";
  const std::string depth = "models/depth.pt";
  const std::string resume = kTrain + " --resume-from {W}/" + ckpt;
  const std::string exp = "export --checkpoint {W}/" + ckpt + " --out {W}/case_models";
  const std::string infer = "infer depth --model {W}/" + depth + " --input {W}/" + kDrive +
                            "/image_02/data/0000000001.png --out {W}/case_out --no-progress";
  auto copy_of = [](const std::string& rel, const std::string& name) {
    return Spoil{name, [rel](const fs::path& p) {
                   fs::remove_all(p);
                   fs::copy_file(World::get() / rel, p);
                 }};
  };
  run_cases("checkpoints_models", {
      {"checkpoint, train --resume-from", ckpt, missing(), resume, "checkpoint not found"},
      {"checkpoint, train --resume-from", ckpt, empty(), resume, "not a readable sfmlearner checkpoint"},
      {"checkpoint, train --resume-from", ckpt, truncated(), resume, "not a readable sfmlearner checkpoint"},
      {"checkpoint, train --resume-from", ckpt, garbage(), resume, "not a readable sfmlearner checkpoint"},
      {"checkpoint, train --resume-from", ckpt, folder(), resume, "not a file"},
      {"checkpoint, train --resume-from", ckpt, copy_of(depth, "an exported model"), resume,
       "not an sfmlearner checkpoint"},
      {"checkpoint, train --resume-from", ckpt, {"another network width", [](const fs::path&) {}},
       resume + " --set model.width_mult=0.5", "do not match the config"},
      {"checkpoint, export", ckpt, truncated(0.9), exp, "not a readable sfmlearner checkpoint"},
      {"checkpoint, eval-depth", ckpt, garbage(), kEvalDepth, "neither an exported model"},
      {"TorchScript model, infer depth", depth, missing(), infer, "model file not found"},
      {"TorchScript model, infer depth", depth, empty(), infer, "neither an exported model"},
      {"TorchScript model, infer depth", depth, truncated(), infer, "neither an exported model"},
      {"TorchScript model, infer depth", depth, garbage(), infer, "neither an exported model"},
      {"TorchScript model, infer depth", depth, folder(), infer, "found a folder"},
      {"TorchScript model, infer depth", depth, copy_of("models/pose.pt", "the pose model"), infer,
       "a pose model"},
      {"TorchScript model, export --inspect", depth, truncated(0.7), "export --inspect {W}/" + depth,
       "not a TorchScript archive"},
  });
}

TEST(BadInput, ArraysMatFilesAndVideo) {
  const std::string npy = "pred.npy";
  const std::string eval_npy =
      "eval-depth --kitti-dir {W}/raw --test-files {W}/test_files.txt --predictions {W}/pred.npy";
  const std::string mat = "make3d/Gridlaserdata/depth_sph_corr-a.mat";
  const std::string make3d = "eval-make3d --make3d-dir {W}/make3d --model {W}/models/depth.pt";
  const std::string video = "drive.mp4";
  const std::string infer_video = "infer depth --model {W}/models/depth.pt --input {W}/drive.mp4 --out {W}/case_out "
                                  "--no-progress";
  auto npy_header = [](const std::string& from, const std::string& to) {
    return [from, to](std::string s) {
      const auto at = s.find(from);
      if (at != std::string::npos) s.replace(at, from.size(), to);
      return s;
    };
  };
  run_cases("arrays_mat_video", {
      {".npy predictions", npy, missing(), eval_npy, "file not found"},
      {".npy predictions", npy, empty(), eval_npy, "not a NumPy .npy file"},
      {".npy predictions", npy, truncated(), eval_npy, "bytes"},
      {".npy predictions", npy, garbage(), eval_npy, "not a NumPy .npy file"},
      {".npy predictions", npy, edit("complex data", npy_header("<f4", "<c8")), eval_npy, "expected a float32 or float64 array"},
      {".npy predictions", npy, edit("Fortran order", npy_header("'fortran_order': False", "'fortran_order': True ")),
       eval_npy, "Fortran-ordered arrays are not supported"},
      {".npy predictions", npy, edit("wrong count", npy_header("(2, 48", "(3, 48")), eval_npy, "bytes"},
      {".npy predictions", npy, edit("NaN depths", [](std::string s) { return s.substr(0, s.size() - 4) + std::string("\x00\x00\xc0\x7f", 4); }),
       eval_npy, "not finite"},
      {".npy predictions", npy, folder(), eval_npy, "expected a file, found a folder"},
      {"Make3D laser grid (.mat)", mat, missing(), make3d, "laser depth file(s) missing"},
      {"Make3D laser grid (.mat)", mat, empty(), make3d, "empty file"},
      {"Make3D laser grid (.mat)", mat, truncated(), make3d, "truncated"},
      {"Make3D laser grid (.mat)", mat, folder(), make3d, "found a folder"},
      {"Make3D laser grid (.mat)", mat, garbage(), make3d, "not a MATLAB .mat file"},
      {"video", video, empty(), infer_video, "cannot"},
      {"video", video, garbage(), infer_video, "cannot"},
      {"video", video, truncated(0.3), infer_video, ""},
  });
}

}  // namespace
}  // namespace sfm
