// The text (and small binary) readers, one named entry each, for the libFuzzer
// targets (fuzz_main.cc, clang builds with SFM_FUZZ=ON) and for the regression
// test that replays every kept input in the normal build
// (fuzz_regression_test.cc).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace sfm::fuzz {

// "cam_to_cam", "rigid_calib", "odometry_calib", "oxts", "poses", "times",
// "tum", "cam_txt", "split_list", "test_files", "config", "npy", "velodyne".
const std::vector<std::string>& target_names();

// Feeds `data` to the reader `target` the way the tools do: written to a
// scratch file and read back through the same function (the config through
// parse_config). Returns true when it parsed, false when it was rejected with
// sfm::Error, the one way a reader may refuse input. Anything else (another
// exception type, a crash, a sanitizer report) escapes to the caller.
bool run_one(const std::string& target, const uint8_t* data, size_t size);

}  // namespace sfm::fuzz
