// Replays every kept fuzz input through the readers in the normal build: the
// seed corpus (valid files, which must parse) and the inputs that once
// crashed a reader or escaped it with the wrong exception (which must now be
// refused with sfm::Error or parse).
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "tests/fuzz/fuzz_targets.h"
#include "tests/test_util.h"

namespace fs = std::filesystem;

namespace {

std::vector<fs::path> files_in(const fs::path& dir) {
  std::vector<fs::path> out;
  if (!fs::is_directory(dir)) return out;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_regular_file()) out.push_back(e.path());
  std::sort(out.begin(), out.end());
  return out;
}

using sfm::testing::slurp;

const fs::path kFuzzDir = fs::path(SFM_SOURCE_DIR) / "tests" / "fuzz";

}  // namespace

TEST(FuzzRegression, EverySeedParses) {
  for (const auto& t : sfm::fuzz::target_names()) {
    const auto seeds = files_in(kFuzzDir / "corpus" / t);
    EXPECT_FALSE(seeds.empty()) << "no seed input for target " << t;
    for (const auto& f : seeds) {
      const auto s = slurp(f);
      EXPECT_TRUE(sfm::fuzz::run_one(t, reinterpret_cast<const uint8_t*>(s.data()), s.size())) << f;
    }
  }
}

TEST(FuzzRegression, KeptCrashInputsAreRefusedCleanly) {
  int n = 0;
  for (const auto& t : sfm::fuzz::target_names()) {
    for (const auto& f : files_in(kFuzzDir / "regressions" / t)) {
      const auto s = slurp(f);
      // run_one lets anything but sfm::Error escape; a crash fails the test binary.
      EXPECT_NO_THROW(sfm::fuzz::run_one(t, reinterpret_cast<const uint8_t*>(s.data()), s.size())) << f;
      ++n;
    }
  }
  RecordProperty("inputs", n);
}
