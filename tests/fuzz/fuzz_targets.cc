#include "tests/fuzz/fuzz_targets.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <stdexcept>

#include "sfmlearner/core/config.h"
#include "sfmlearner/core/error.h"
#include "sfmlearner/core/text_io.h"
#include "sfmlearner/data/dataset.h"
#include "sfmlearner/io/kitti.h"
#include "sfmlearner/io/npy.h"
#include "sfmlearner/metrics/metrics.h"

namespace sfm::fuzz {

namespace fs = std::filesystem;

const std::vector<std::string>& target_names() {
  static const std::vector<std::string> names{"cam_to_cam", "rigid_calib", "odometry_calib", "oxts",
                                              "poses",      "times",       "tum",            "cam_txt",
                                              "split_list", "test_files",  "config",         "npy",
                                              "velodyne"};
  return names;
}

namespace {

// One scratch file per process, rewritten for every input.
const std::string& scratch_file() {
  static const std::string path = [] {
    const char* tmp = std::getenv("TMPDIR");
    const fs::path dir = fs::path(tmp ? tmp : "/tmp") / ("sfm-fuzz-" + std::to_string(::getpid()));
    fs::create_directories(dir);
    return (dir / "input").string();
  }();
  return path;
}

const std::string& write_scratch(const uint8_t* data, size_t size) {
  const auto& path = scratch_file();
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  if (!out) throw std::runtime_error("fuzz: cannot write the scratch file " + path);
  return path;
}

void parse(const std::string& target, const uint8_t* data, size_t size) {
  if (target == "config") {
    parse_config(std::string(reinterpret_cast<const char*>(data), size), "fuzz.yaml");
    return;
  }
  const std::string& f = write_scratch(data, size);
  if (target == "cam_to_cam") kitti::read_cam_to_cam(f);
  else if (target == "rigid_calib") kitti::read_rigid_calib(f);
  else if (target == "odometry_calib") kitti::read_odometry_calib(f);
  else if (target == "oxts") kitti::oxts_to_poses({kitti::read_oxts(f)});
  else if (target == "poses") kitti::read_poses(f);
  else if (target == "times") read_number_rows(f, 1);
  else if (target == "tum") eval::read_tum(f);
  else if (target == "cam_txt") read_cam_file(f);
  else if (target == "split_list") read_split_list(f);
  else if (target == "test_files") eval::parse_test_files("/kitti", f);
  else if (target == "npy") read_npy(f);
  else if (target == "velodyne") kitti::read_velodyne(f);
  else throw std::invalid_argument("fuzz: unknown target '" + target + "'");
}

}  // namespace

bool run_one(const std::string& target, const uint8_t* data, size_t size) {
  try {
    parse(target, data, size);
    return true;
  } catch (const Error&) {
    return false;
  }
}

}  // namespace sfm::fuzz
