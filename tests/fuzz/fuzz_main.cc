// One libFuzzer target per reader: the build compiles this file once per name
// in fuzz_targets.h with SFM_FUZZ_TARGET set (fuzz_cam_to_cam, fuzz_oxts, ...).
#include <cstddef>
#include <cstdint>

#include "tests/fuzz/fuzz_targets.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  sfm::fuzz::run_one(SFM_FUZZ_TARGET, data, size);
  return 0;
}
