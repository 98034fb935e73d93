#include "sfmlearner/data/prepare.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>
#include <opencv2/videoio.hpp>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <atomic>
#include <deque>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <set>
#include <sstream>
#include <thread>

#include <unistd.h>

#include "sfmlearner/core/error.h"
#include "sfmlearner/core/parallel.h"
#include "sfmlearner/core/text_io.h"
#include "sfmlearner/data/dataset.h"
#include "sfmlearner/io/image_io.h"
#include "sfmlearner/io/kitti.h"

#include <nlohmann/json.hpp>
#include <map>

namespace sfm {

namespace fs = std::filesystem;

namespace {

// One camera sequence: its frames in time order and its full-size intrinsics.
struct Sequence {
  std::string name;                 // output folder, e.g. 2011_09_26_drive_0013_sync_02
  std::vector<std::string> frames;  // image paths
  std::vector<std::string> ids;     // frame ids (file stems)
  Eigen::Matrix3d K;
  int full_width = 0, full_height = 0;
  int stride = 1;          // snippet frames t + k * stride (PrepareOptions::stride; Cityscapes twice it)
  int resize_height = 0;   // resize to this height, then keep the top `height` rows (0: no crop)
  // world_from_cam per kept frame where the data has ground truth (the
  // synthetic world's ground_truth/poses_0X.txt); empty otherwise.
  std::vector<Eigen::Matrix4d> poses;
  // The dense ground-truth depth PNG per kept frame where the data has one
  // (the synthetic world's ground_truth/depth_0X/); empty otherwise.
  std::vector<std::string> depths;
};

// Frames of its sequence one snippet spans.
int64_t span(const PrepareOptions& o) { return (o.seq_length - 1) * o.stride + 1; }

// A stable string hash (std::hash differs between standard libraries).
uint64_t fnv1a(const std::string& s) {
  uint64_t h = 0xcbf29ce484222325ULL;
  for (unsigned char c : s) h = (h ^ c) * 0x100000001b3ULL;
  return h;
}

std::set<std::string> read_lines(const std::string& path) {
  std::set<std::string> out;
  std::istringstream in(read_text_file(path));
  std::string line;
  while (std::getline(in, line)) {
    const auto toks = split_ws(line);
    if (toks.empty()) continue;
    std::string joined;
    for (const auto& t : toks) joined += (joined.empty() ? "" : " ") + t;
    out.insert(joined);
  }
  return out;
}

cv::Size image_size(const std::string& path) {
  return read_color_image(path).size();
}

std::vector<Sequence> kitti_raw_sequences(const PrepareOptions& o, PrepareSummary& summary) {
  std::set<std::string> test_scenes;
  if (!o.test_scenes.empty()) test_scenes = read_lines(o.test_scenes);
  std::set<std::string> static_frames;
  if (!o.static_frames.empty()) static_frames = read_lines(o.static_frames);

  std::vector<Sequence> out;
  std::vector<fs::path> dates;
  for (const auto& e : fs::directory_iterator(o.input_dir)) {
    if (e.is_directory() && fs::exists(e.path() / "calib_cam_to_cam.txt")) dates.push_back(e.path());
    else if (e.is_directory() && e.path().filename().string().size() == 10) {
      // A date folder without calibration is an error only if it holds drives.
      for (const auto& d : fs::directory_iterator(e.path())) {
        if (d.is_directory() && d.path().filename().string().find("_drive_") != std::string::npos) {
          fail((e.path() / "calib_cam_to_cam.txt").string(), "calibration file missing for the drives of this date");
        }
      }
    }
  }
  if (dates.empty()) fail(o.input_dir, "no KITTI raw date folders (YYYY_MM_DD with calib_cam_to_cam.txt)");
  std::sort(dates.begin(), dates.end());
  for (const auto& date : dates) {
    const auto calib = kitti::read_drive_calib(date.string());
    std::vector<fs::path> drives;
    for (const auto& e : fs::directory_iterator(date))
      if (e.is_directory() && e.path().filename().string().find("_drive_") != std::string::npos) drives.push_back(e.path());
    std::sort(drives.begin(), drives.end());
    for (const auto& drive : drives) {
      const std::string drive_name = drive.filename().string();           // 2011_09_26_drive_0013_sync
      const std::string scene = drive_name.substr(0, drive_name.rfind("_sync"));  // 2011_09_26_drive_0013
      if (test_scenes.count(scene)) continue;
      ++summary.drives;
      int64_t frame_count = -1;
      std::string counted_cam;
      for (int cam : o.cameras) {
        char cam_dir[16];
        std::snprintf(cam_dir, sizeof(cam_dir), "image_%02d", cam);
        const fs::path data = drive / cam_dir / "data";
        if (!fs::is_directory(data)) {
          summary.warnings.push_back(drive_name + ": no " + cam_dir + " folder, camera skipped");
          spdlog::warn("{}", summary.warnings.back());
          continue;
        }
        Sequence s;
        s.name = drive_name + "_" + std::string(cam_dir).substr(6);
        const auto all = list_images(data);
        if (frame_count >= 0 && static_cast<int64_t>(all.size()) != frame_count) {
          fail(data.string(), std::to_string(all.size()) + " frames, but " + counted_cam + " has " +
                                  std::to_string(frame_count) + " (cameras must have the same frames)");
        }
        frame_count = static_cast<int64_t>(all.size());
        counted_cam = cam_dir;
        summary.frames += frame_count;
        // Ground-truth camera poses where the drive has them (synthetic drives
        // do): carried into the snippets for train.oracle: pose.
        std::vector<Eigen::Matrix4d> gt_poses;
        const fs::path gt_file = drive / "ground_truth" / ("poses_" + std::string(cam_dir).substr(6) + ".txt");
        if (fs::exists(gt_file)) {
          gt_poses = kitti::read_poses(gt_file.string());
          if (gt_poses.size() != all.size()) {
            fail(gt_file.string(), std::to_string(gt_poses.size()) + " poses for the " + std::to_string(all.size()) +
                                       " frames of " + data.string());
          }
        }
        // Dense true depth where the drive has it: carried into the snippets
        // for train.oracle: depth.
        const fs::path depth_dir = drive / "ground_truth" / ("depth_" + std::string(cam_dir).substr(6));
        const bool has_depth = fs::is_directory(depth_dir);
        std::vector<bool> is_static(all.size(), false);
        if (o.detect_static == StaticDetection::Flow) {
          is_static = detect_static_by_flow(all, static_cast<int>(o.height), static_cast<int>(o.width), o.static_flow_px);
        } else if (o.detect_static == StaticDetection::Oxts) {
          const auto recs = kitti::read_oxts_folder((drive / "oxts").string());
          if (recs.size() != all.size()) {
            fail((drive / "oxts").string(), std::to_string(recs.size()) + " oxts records for " +
                                                std::to_string(all.size()) + " frames");
          }
          for (size_t i = 0; i < recs.size(); ++i) {
            const double v = std::hypot(recs[i].values[6], recs[i].values[7]);  // vn, ve
            is_static[i] = v < o.static_speed_mps;
          }
        }
        for (size_t i = 0; i < all.size(); ++i) {
          const std::string id = fs::path(all[i]).stem().string();
          if (is_static[i] || static_frames.count(date.filename().string() + " " + drive_name + " " + id)) {
            ++summary.static_dropped;
            continue;
          }
          s.frames.push_back(all[i]);
          s.ids.push_back(id);
          if (!gt_poses.empty()) s.poses.push_back(gt_poses[i]);
          if (has_depth) {
            const fs::path depth = depth_dir / (id + ".png");
            if (!fs::exists(depth)) fail(depth.string(), "ground-truth depth missing for frame " + all[i]);
            s.depths.push_back(depth.string());
          }
        }
        s.stride = static_cast<int>(o.stride);
        if (static_cast<int64_t>(s.frames.size()) < span(o)) {
          summary.warnings.push_back(data.string() + ": only " + std::to_string(s.frames.size()) +
                                     " usable frames, fewer than the " + std::to_string(span(o)) +
                                     " a snippet spans (seq_length " + std::to_string(o.seq_length) + ", stride " +
                                     std::to_string(o.stride) + "); drive skipped");
          spdlog::warn("{}", summary.warnings.back());
          continue;
        }
        s.K = kitti::intrinsics(calib.cam, cam);
        const auto size = image_size(s.frames.front());
        s.full_width = size.width;
        s.full_height = size.height;
        out.push_back(std::move(s));
      }
    }
  }
  return out;
}

std::vector<Sequence> kitti_odom_sequences(const PrepareOptions& o, PrepareSummary& summary) {
  std::vector<Sequence> out;
  for (const auto& seq : o.sequences) {
    const fs::path dir = fs::path(o.input_dir) / "sequences" / seq;
    if (!fs::is_directory(dir)) fail(dir.string(), "odometry sequence folder not found");
    const auto P = kitti::read_odometry_calib((dir / "calib.txt").string());
    const fs::path images = dir / "image_2";
    if (!fs::is_directory(images)) fail(images.string(), "image_2 folder not found");
    Sequence s;
    s.name = seq;
    s.frames = list_images(images);
    for (const auto& f : s.frames) s.ids.push_back(fs::path(f).stem().string());
    s.stride = static_cast<int>(o.stride);
    ++summary.drives;
    summary.frames += static_cast<int64_t>(s.frames.size());
    if (static_cast<int64_t>(s.frames.size()) < span(o)) {
      summary.warnings.push_back(images.string() + ": only " + std::to_string(s.frames.size()) +
                                 " frames, fewer than the " + std::to_string(span(o)) + " a snippet spans; skipped");
      spdlog::warn("{}", summary.warnings.back());
      continue;
    }
    s.K = P[2].leftCols<3>();
    const auto size = image_size(s.frames.front());
    s.full_width = size.width;
    s.full_height = size.height;
    out.push_back(std::move(s));
  }
  return out;
}

// Writes one snippet (wide JPEG + _cam.txt), each through a temporary file:
// the JPEG is renamed into place last, so its presence marks a complete snippet.
// frames: already at the output size; K: intrinsics at that size.
// pose: "" or the _pose.txt text (one src_from_tgt 3x4 row-major line per source).
// depth: empty or the target's true depth at the output size (16-bit, 1/256 m).
void write_snippet_files(const PrepareOptions& o, const fs::path& dir, const std::string& id,
                         const std::vector<cv::Mat>& frames, const Eigen::Matrix3d& K, const std::string& pose = "",
                         const cv::Mat& depth = cv::Mat()) {
  const int w = static_cast<int>(o.width), h = static_cast<int>(o.height);
  cv::Mat wide(h, w * static_cast<int>(frames.size()), CV_8UC3);
  for (size_t k = 0; k < frames.size(); ++k) frames[k].copyTo(wide(cv::Rect(static_cast<int>(k) * w, 0, w, h)));
  char cam[256];
  std::snprintf(cam, sizeof(cam), "%f,0.,%f,0.,%f,%f,0.,0.,1.\n", K(0, 0), K(0, 2), K(1, 1), K(1, 2));
  write_file_atomic((dir / (id + "_cam.txt")).string(), cam);
  if (!pose.empty()) write_file_atomic((dir / (id + "_pose.txt")).string(), pose);
  if (!depth.empty()) {
    std::vector<uchar> png;
    cv::imencode(".png", depth, png);
    write_file_atomic((dir / (id + "_depth.png")).string(), std::string(png.begin(), png.end()));
  }
  std::vector<uchar> jpg;
  cv::imencode(".jpg", wide, jpg, {cv::IMWRITE_JPEG_QUALITY, o.jpeg_quality});
  write_file_atomic((dir / (id + ".jpg")).string(), std::string(jpg.begin(), jpg.end()));
}

// Resizes a full frame to the output size (with the optional bottom crop).
cv::Mat to_output_size(const PrepareOptions& o, const cv::Mat& img, int resize_height) {
  const int w = static_cast<int>(o.width), h = static_cast<int>(o.height);
  cv::Mat small;
  cv::resize(img, small, cv::Size(w, resize_height > 0 ? resize_height : h), 0, 0, cv::INTER_AREA);
  return resize_height > 0 ? small(cv::Rect(0, 0, w, h)).clone() : small;
}

// Intrinsics after to_output_size: scaled; the bottom crop keeps cx, cy.
Eigen::Matrix3d output_intrinsics(const PrepareOptions& o, const Eigen::Matrix3d& K, int full_w, int full_h,
                                  int resize_height) {
  const double sx = static_cast<double>(o.width) / full_w;
  const double sy = static_cast<double>(resize_height > 0 ? resize_height : o.height) / full_h;
  Eigen::Matrix3d out = K;
  out(0, 0) *= sx;
  out(0, 2) *= sx;
  out(1, 1) *= sy;
  out(1, 2) *= sy;
  return out;
}

void write_snippet(const PrepareOptions& o, const Sequence& s, size_t target) {
  const int64_t half = o.seq_length / 2;
  std::vector<cv::Mat> frames;
  for (int64_t k = -half; k <= half; ++k) {
    const std::string& path = s.frames[target + k * s.stride];
    cv::Mat img = read_color_image(path);
    if (img.cols != s.full_width || img.rows != s.full_height) {
      fail(path, "image is " + std::to_string(img.cols) + " x " + std::to_string(img.rows) + ", expected " +
                     std::to_string(s.full_width) + " x " + std::to_string(s.full_height) + " like the sequence's first");
    }
    frames.push_back(to_output_size(o, img, s.resize_height));
  }
  std::string pose;
  if (!s.poses.empty()) {
    const Eigen::Matrix4d& world_from_tgt = s.poses[target];
    for (int64_t k = -half; k <= half; ++k) {
      if (k == 0) continue;
      const Eigen::Matrix4d src_from_tgt = s.poses[target + k * s.stride].inverse() * world_from_tgt;
      char line[400];
      std::snprintf(line, sizeof(line), "%.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g\n",
                    src_from_tgt(0, 0), src_from_tgt(0, 1), src_from_tgt(0, 2), src_from_tgt(0, 3), src_from_tgt(1, 0),
                    src_from_tgt(1, 1), src_from_tgt(1, 2), src_from_tgt(1, 3), src_from_tgt(2, 0), src_from_tgt(2, 1),
                    src_from_tgt(2, 2), src_from_tgt(2, 3));
      pose += line;
    }
  }
  cv::Mat depth;
  if (!s.depths.empty()) {
    // Nearest neighbour: an average would invent depths between a kerb and the
    // wall behind it, and mix the sky's unknown zeros into its neighbours.
    const std::string& path = s.depths[target];
    const cv::Mat full = cv::imread(path, cv::IMREAD_UNCHANGED);
    if (full.empty() || full.type() != CV_16UC1 || full.cols != s.full_width || full.rows != s.full_height) {
      fail(path, "expected a 16-bit one-channel depth PNG of " + std::to_string(s.full_width) + " x " +
                     std::to_string(s.full_height) + " like the frames");
    }
    const int w = static_cast<int>(o.width), h = static_cast<int>(o.height);
    cv::resize(full, depth, cv::Size(w, s.resize_height > 0 ? s.resize_height : h), 0, 0, cv::INTER_NEAREST_EXACT);
    if (s.resize_height > 0) depth = depth(cv::Rect(0, 0, w, h)).clone();
  }
  write_snippet_files(o, fs::path(o.output_dir) / s.name, s.ids[target], frames,
                      output_intrinsics(o, s.K, s.full_width, s.full_height, s.resize_height), pose, depth);
}

// Cityscapes: leftImg8bit_sequence/<split>/<city>/<city>_<seq>_<frame>_leftImg8bit.png
// with intrinsics from camera/<split>/<city>/<city>_<seq>_*_camera.json.
std::vector<Sequence> cityscapes_sequences(const PrepareOptions& o, PrepareSummary& summary) {
  std::vector<Sequence> out;
  const fs::path images = fs::path(o.input_dir) / "leftImg8bit_sequence";
  if (!fs::is_directory(images)) fail(images.string(), "Cityscapes leftImg8bit_sequence folder not found");
  for (const auto& split : o.splits) {
    const fs::path split_dir = images / split;
    if (!fs::is_directory(split_dir)) fail(split_dir.string(), "split folder not found");
    std::vector<fs::path> cities;
    for (const auto& e : fs::directory_iterator(split_dir))
      if (e.is_directory()) cities.push_back(e.path());
    std::sort(cities.begin(), cities.end());
    for (const auto& city : cities) {
      std::map<std::string, std::vector<std::string>> by_seq;  // city_seq -> frame paths
      for (const auto& f : list_images(city)) {
        const std::string name = fs::path(f).filename().string();
        // <city>_<seq>_<frame>_leftImg8bit.png
        const auto a = name.find('_'), b = name.find('_', a + 1), c = name.find('_', b + 1);
        if (a == std::string::npos || b == std::string::npos || c == std::string::npos) {
          fail(f, "expected a Cityscapes name <city>_<seq>_<frame>_leftImg8bit.png");
        }
        by_seq[name.substr(0, b)].push_back(f);
      }
      for (auto& [seq_name, frames] : by_seq) {
        Sequence s;
        s.name = seq_name;
        s.stride = static_cast<int>(2 * o.stride);
        s.resize_height = static_cast<int>(std::lround(o.height * 4.0 / 3.0));  // 171 for 128: bottom quarter cropped
        std::vector<int> numbers;
        for (const auto& f : frames) {
          const std::string n = fs::path(f).filename().string();
          const auto b = n.find('_', n.find('_') + 1);
          numbers.push_back(std::stoi(n.substr(b + 1, 6)));
        }
        // Consecutive frame numbers only: a gap would make the stride wrong.
        for (size_t i = 0; i < frames.size(); ++i) {
          if (i > 0 && numbers[i] != numbers[i - 1] + 1) {
            summary.warnings.push_back(frames[i] + ": frame numbers not consecutive; sequence cut here");
            break;
          }
          s.frames.push_back(frames[i]);
          char id[16];
          std::snprintf(id, sizeof(id), "%06d", numbers[i]);
          s.ids.push_back(id);
        }
        const fs::path cam_dir = fs::path(o.input_dir) / "camera" / split / city.filename();
        std::string cam_file;
        if (fs::is_directory(cam_dir)) {
          for (const auto& e : fs::directory_iterator(cam_dir)) {
            const auto n = e.path().filename().string();
            if (n.rfind(seq_name + "_", 0) == 0 && n.size() > 12 && n.substr(n.size() - 12) == "_camera.json") {
              cam_file = e.path().string();
              break;
            }
          }
        }
        if (cam_file.empty()) fail((cam_dir / (seq_name + "_*_camera.json")).string(), "camera intrinsics file not found");
        try {
          const auto j = nlohmann::json::parse(read_text_file(cam_file));
          const auto& in = j.at("intrinsic");
          s.K << in.at("fx").get<double>(), 0, in.at("u0").get<double>(), 0, in.at("fy").get<double>(),
              in.at("v0").get<double>(), 0, 0, 1;
        } catch (const nlohmann::json::exception& e) {
          fail(cam_file, std::string("expected {\"intrinsic\": {\"fx\", \"fy\", \"u0\", \"v0\"}}: ") + e.what());
        }
        ++summary.drives;
        summary.frames += static_cast<int64_t>(s.frames.size());
        if (static_cast<int64_t>(s.frames.size()) < (o.seq_length - 1) * s.stride + 1) continue;
        const auto size = image_size(s.frames.front());
        s.full_width = size.width;
        s.full_height = size.height;
        out.push_back(std::move(s));
      }
    }
  }
  return out;
}


// Seeded split, decided per snippet from its name, so it does not depend on
// thread count or on which drives are present.
void write_split_lists(const PrepareOptions& o, const std::vector<std::pair<std::string, std::string>>& snippets,
                       PrepareSummary& summary) {
  std::string train, val;
  for (const auto& [folder, id] : snippets) {
    const std::string line = folder + " " + id + "\n";
    const uint64_t h = mix_seed(o.seed, fnv1a(folder), fnv1a(id));
    const double u = static_cast<double>(h >> 11) / static_cast<double>(1ULL << 53);
    if (u < o.val_fraction) {
      val += line;
      ++summary.val;
    } else {
      train += line;
      ++summary.train;
    }
  }
  write_file_atomic((fs::path(o.output_dir) / "train.txt").string(), train);
  write_file_atomic((fs::path(o.output_dir) / "val.txt").string(), val);
}

double mean_flow(cv::DISOpticalFlow& dis, const cv::Mat& a, const cv::Mat& b) {
  cv::Mat ga, gb, flow;
  cv::cvtColor(a, ga, cv::COLOR_BGR2GRAY);
  cv::cvtColor(b, gb, cv::COLOR_BGR2GRAY);
  dis.calc(ga, gb, flow);
  std::vector<cv::Mat> uv;
  cv::split(flow, uv);
  cv::Mat mag;
  cv::magnitude(uv[0], uv[1], mag);
  return cv::mean(mag)[0];
}

// A user's video file or image folder, streamed: frames are decoded in order,
// subsampled, resized, optionally checked for motion against the last kept
// frame, and every window of seq_length kept frames becomes a snippet.
PrepareSummary prepare_video(const PrepareOptions& o) {
  PrepareSummary summary;
  const fs::path input(o.input_dir);
  const bool folder = fs::is_directory(input);
  std::vector<std::string> files;
  cv::VideoCapture cap;
  if (folder) {
    files = list_images(input);
    if (files.empty()) fail(input.string(), "no images (.png, .jpg, .jpeg, .bmp, .ppm, .tif, .tiff) in this folder");
  } else {
    if (!fs::is_regular_file(input)) fail(input.string(), "video file or image folder not found");
    if (!open_video_file(cap, input.string())) {
      fail(input.string(), "cannot open as a video (unknown format or corrupt)");
    }
  }
  const std::string name = input.stem().string().empty() ? "video" : input.stem().string();
  const fs::path dir = fs::path(o.output_dir) / name;
  std::error_code ec;
  fs::create_directories(dir, ec);

  size_t next_file = 0;
  int64_t frame_number = -1;
  auto read_frame = [&](cv::Mat& img) {
    ++frame_number;
    if (folder) {
      if (next_file >= files.size()) return false;
      img = read_color_image(files[next_file]);
      ++next_file;
      return true;
    }
    return cap.read(img) && !img.empty();
  };

  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  bool have_K = false;
  int full_w = 0, full_h = 0;
  auto dis = cv::DISOpticalFlow::create(cv::DISOpticalFlow::PRESET_MEDIUM);
  std::deque<std::pair<std::string, cv::Mat>> window;
  std::vector<std::pair<std::string, std::string>> snippets;
  cv::Mat img, last_kept;
  const int64_t half = o.seq_length / 2;
  while (read_frame(img)) {
    if (frame_number % std::max<int64_t>(1, o.video.every) != 0) continue;
    if (!have_K) {
      full_w = img.cols;
      full_h = img.rows;
      const auto& v = o.video;
      if (!v.cam_file.empty()) {
        const auto Kt = read_cam_file(v.cam_file);
        for (int r = 0; r < 3; ++r)
          for (int c = 0; c < 3; ++c) K(r, c) = Kt[r][c].item<double>();
      } else if (v.fx > 0) {
        K << v.fx, 0, v.cx >= 0 ? v.cx : (full_w - 1) / 2.0, 0, v.fy > 0 ? v.fy : v.fx,
            v.cy >= 0 ? v.cy : (full_h - 1) / 2.0, 0, 0, 1;
      } else if (v.hfov_deg > 0) {
        const double f = full_w / 2.0 / std::tan(v.hfov_deg * M_PI / 360.0);
        K << f, 0, (full_w - 1) / 2.0, 0, f, (full_h - 1) / 2.0, 0, 0, 1;
      } else {
        throw OptionError("{dataset} video needs intrinsics: {fx} (with {fy}, {cx}, {cy}), {cam_file} or {hfov_deg}");
      }
      have_K = true;
    }
    if (img.cols != full_w || img.rows != full_h) {
      fail(folder ? files[next_file - 1] : input.string(), "frame " + std::to_string(frame_number) +
                                                               " has another size than the first");
    }
    ++summary.frames;
    cv::Mat small = to_output_size(o, img, 0);
    if (o.detect_static == StaticDetection::Flow && !last_kept.empty() &&
        mean_flow(*dis, last_kept, small) < o.static_flow_px) {
      ++summary.static_dropped;
      continue;
    }
    last_kept = small;
    char id[24];
    std::snprintf(id, sizeof(id), "%06lld", static_cast<long long>(frame_number));
    window.emplace_back(id, small);
    if (static_cast<int64_t>(window.size()) < span(o)) continue;
    const std::string target = window[static_cast<size_t>(half * o.stride)].first;
    if (fs::exists(dir / (target + ".jpg")) && fs::exists(dir / (target + "_cam.txt"))) {
      ++summary.snippets_existing;
    } else {
      std::vector<cv::Mat> frames;
      for (int64_t k = 0; k < o.seq_length; ++k) frames.push_back(window[static_cast<size_t>(k * o.stride)].second);
      write_snippet_files(o, dir, target, frames, output_intrinsics(o, K, full_w, full_h, 0));
      ++summary.snippets_written;
    }
    snippets.emplace_back(name, target);
    window.pop_front();
    if (o.progress && ::isatty(2)) std::fprintf(stderr, "\rprepare: %zu snippets", snippets.size());
  }
  if (o.progress && ::isatty(2)) std::fprintf(stderr, "\n");
  if (summary.frames < span(o)) {
    throw OptionError(input.string() + ": only " + std::to_string(summary.frames) + " frames (after {every}), fewer than the " +
                      std::to_string(span(o)) + " a snippet of {seq_length} frames at {stride} spans");
  }
  summary.drives = summary.sequences = 1;
  write_split_lists(o, snippets, summary);
  return summary;
}

}  // namespace

std::vector<bool> detect_static_by_flow(const std::vector<std::string>& frames, int height, int width,
                                        double threshold_px) {
  std::vector<bool> out(frames.size(), false);
  if (frames.size() < 2) return out;
  auto dis = cv::DISOpticalFlow::create(cv::DISOpticalFlow::PRESET_MEDIUM);
  auto load = [&](const std::string& p) {
    cv::Mat img;
    cv::cvtColor(read_color_image(p), img, cv::COLOR_BGR2GRAY);
    cv::Mat small;
    cv::resize(img, small, cv::Size(width, height), 0, 0, cv::INTER_AREA);
    return small;
  };
  std::vector<double> mean_flow(frames.size(), 0);
  cv::Mat prev = load(frames[0]);
  for (size_t i = 1; i < frames.size(); ++i) {
    cv::Mat cur = load(frames[i]);
    cv::Mat flow;
    dis->calc(prev, cur, flow);
    std::vector<cv::Mat> uv;
    cv::split(flow, uv);
    cv::Mat mag;
    cv::magnitude(uv[0], uv[1], mag);
    mean_flow[i] = cv::mean(mag)[0];
    prev = cur;
  }
  mean_flow[0] = mean_flow[1];
  for (size_t i = 0; i < frames.size(); ++i) out[i] = mean_flow[i] < threshold_px;
  return out;
}

PrepareSummary prepare(const PrepareOptions& o) {
  PrepareSummary summary;
  if (o.seq_length < 3 || o.seq_length % 2 == 0) throw OptionError("{seq_length} must be odd and >= 3, got " + std::to_string(o.seq_length));
  if (o.height < 16 || o.width < 16) throw OptionError("{height} and {width} must be >= 16");
  if (o.stride < 1) throw OptionError("{stride} must be >= 1 (frames between a snippet's neighbours), got " + std::to_string(o.stride));
  ensure_writable_folder(o.output_dir);
  std::error_code ec;
  if (o.dataset != "video" && !fs::is_directory(o.input_dir, ec)) fail(o.input_dir, "input folder not found");
  // Snippets already complete are kept (a re-run resumes); what an
  // interrupted run left half-written goes.
  if (const int n = remove_stale_temporaries(o.output_dir, /*recursive=*/true)) {
    spdlog::info("removed {} half-written file(s) an interrupted run left in {}", n, o.output_dir);
  }
  std::vector<Sequence> seqs;
  if (o.dataset == "kitti_raw_eigen") {
    seqs = kitti_raw_sequences(o, summary);
  } else if (o.dataset == "kitti_odom") {
    seqs = kitti_odom_sequences(o, summary);
  } else if (o.dataset == "cityscapes") {
    seqs = cityscapes_sequences(o, summary);
  } else if (o.dataset == "video") {
    return prepare_video(o);
  } else {
    throw OptionError("{dataset}: unknown dataset '" + o.dataset + "' (expected kitti_raw_eigen, kitti_odom, cityscapes or video)");
  }
  summary.sequences = static_cast<int64_t>(seqs.size());
  fs::create_directories(o.output_dir, ec);
  if (ec) fail(o.output_dir, "cannot create output folder: " + ec.message());

  // Every snippet: target index t in [half, n - half).
  struct Job {
    size_t seq, target;
  };
  std::vector<Job> jobs;
  const int64_t half = o.seq_length / 2;
  for (size_t i = 0; i < seqs.size(); ++i) {
    const size_t reach = static_cast<size_t>(half * seqs[i].stride);
    for (size_t t = reach; t + reach < seqs[i].frames.size(); ++t) jobs.push_back({i, t});
  }

  std::atomic<size_t> done{0};
  std::atomic<int64_t> written{0}, existing{0};
  parallel_for(jobs.size(), o.threads, [&](size_t j) {
    const auto& job = jobs[j];
    const auto& s = seqs[job.seq];
    const fs::path dir = fs::path(o.output_dir) / s.name;
    if (fs::exists(dir / (s.ids[job.target] + ".jpg")) && fs::exists(dir / (s.ids[job.target] + "_cam.txt"))) {
      existing.fetch_add(1);
    } else {
      write_snippet(o, s, job.target);
      written.fetch_add(1);
    }
    const size_t d = done.fetch_add(1) + 1;
    if (o.progress && ::isatty(2) && (d % 16 == 0 || d == jobs.size())) {
      std::fprintf(stderr, "\rprepare: %zu/%zu snippets", d, jobs.size());
    }
  });
  if (o.progress && ::isatty(2) && !jobs.empty()) std::fprintf(stderr, "\n");
  summary.snippets_written = written;
  summary.snippets_existing = existing;

  std::vector<std::pair<std::string, std::string>> snippets;
  for (const auto& job : jobs) snippets.emplace_back(seqs[job.seq].name, seqs[job.seq].ids[job.target]);
  write_split_lists(o, snippets, summary);
  return summary;
}

}  // namespace sfm
