#include "sfmlearner/core/error.h"

#include <gtest/gtest.h>

#include "sfmlearner/data/prepare.h"
#include "sfmlearner/eval/eval_tools.h"
#include "tests/test_util.h"

namespace sfm {
namespace {

TEST(OptionError, NamesFieldsForTheCallerAndLetsTheCommandLineNameItsFlags) {
  const OptionError e("prepare: {seq_length} must be odd, got 4 (see {out_dir}; {Not} a field, {} neither, {open");
  EXPECT_STREQ(e.what(), "prepare: seq_length must be odd, got 4 (see out_dir; {Not} a field, {} neither, {open");
  EXPECT_EQ(e.fields(), (std::vector<std::string>{"seq_length", "out_dir"}));
  EXPECT_EQ(e.message([](const std::string& f) { return "--" + f; }),
            "prepare: --seq_length must be odd, got 4 (see --out_dir; {Not} a field, {} neither, {open");
  // It is an Error: code that catches those catches it.
  EXPECT_THROW(throw OptionError("x"), Error);
}

// The C++ API's errors name the options' fields, never a command-line flag.
TEST(OptionError, LibraryCallsNameTheOptionsFields) {
  sfm::testing::TempDir dir;
  PrepareOptions p;
  p.input_dir = dir.path().string();
  p.output_dir = (dir / "out").string();
  p.seq_length = 4;
  try {
    prepare(p);
    FAIL() << "seq_length 4 was accepted";
  } catch (const OptionError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("seq_length must be odd and >= 3, got 4"), std::string::npos) << m;
    EXPECT_EQ(m.find("--"), std::string::npos) << m;
  }
  eval::EvalDepthOptions d;
  d.kitti_dir = d.test_files = dir.path().string();
  try {
    eval::run_eval_depth(d);
    FAIL() << "no model was accepted";
  } catch (const OptionError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("give exactly one of model (an exported model or a training checkpoint), predictions"),
              std::string::npos)
        << m;
    EXPECT_EQ(m.find("--"), std::string::npos) << m;
  }
}

}  // namespace
}  // namespace sfm
