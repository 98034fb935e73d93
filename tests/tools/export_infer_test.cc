// `sfmlearner export` and `sfmlearner infer` through the command line, and
// parity of the exported TorchScript models with the eager networks in C++
// and in Python (Debian's python3-torch, no sfmlearner code on that side).
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>
#include <torch/script.h>

#include <fstream>
#include <sstream>

#include "sfmlearner/core/checkpoint.h"
#include "sfmlearner/core/error.h"
#include "sfmlearner/core/text_io.h"
#include "sfmlearner/deploy/export.h"
#include "sfmlearner/deploy/predictor.h"
#include "sfmlearner/io/kitti.h"
#include "sfmlearner/io/npy.h"
#include "sfmlearner/train/trainer.h"
#include "tests/synthetic_snippets.h"
#include "tests/test_util.h"

namespace sfm {
namespace {

namespace fs = std::filesystem;
using sfm::testing::run_cli;
using sfm::testing::run_shell;
using sfm::testing::TempDir;

const char* kPython = "/usr/bin/python3";

bool python_torch_available() {
  return fs::exists(kPython) && run_shell(std::string(kPython) + " -c 'import torch, numpy'").exit_code == 0;
}

// One small trained run (5-frame snippets, explainability on) and its export, shared by the tests.
class ExportInfer : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir;
    sfm::testing::write_synthetic_snippets(*dir_ / "data", 12, 5, 64, 192);
    const auto cfg = *dir_ / "config.yaml";
    std::ofstream(cfg) << "data: {root: " << (*dir_ / "data").string()
                       << ", seq_length: 5, height: 64, width: 192, num_workers: 0}\n"
                          // The richest PoseExpNet to export: the mask decoder, the cost volume's two paths
                          // at a reach other than the default, and a motion model.
                          "model: {width_mult: 0.25, explainability: true, pose_input: cost_volume, cost_radius: 6, "
                          "pose_motion: vehicle_constant_turn}\n"
                          "optim: {batch_size: 2, lr: 0.001}\n"
                          "train: {steps: 6, device: cpu, log_every: 3, val_every: 0, checkpoint_every: 6, "
                          "image_every: 0}\n";
    const auto r = run_cli("train --config " + cfg.string() + " --out " + (*dir_ / "run").string() +
                           " --no-progress");
    ASSERT_EQ(r.exit_code, 0) << r.output;
    checkpoint_ = new std::string((*dir_ / "run" / "ckpt_00000006.pt").string());
    const auto e = run_cli("export --checkpoint " + *checkpoint_ + " --out " + (*dir_ / "export").string());
    ASSERT_EQ(e.exit_code, 0) << e.output;
  }
  static void TearDownTestSuite() {
    delete dir_;
    delete checkpoint_;
  }
  static fs::path out(const std::string& name) { return *dir_ / "export" / name; }
  static TempDir* dir_;
  static std::string* checkpoint_;
};
TempDir* ExportInfer::dir_ = nullptr;
std::string* ExportInfer::checkpoint_ = nullptr;

TEST_F(ExportInfer, WritesBothModelsAndWeightsAndInspectDescribesThem) {
  for (const char* f : {"depth.pt", "pose.pt", "depth_state_dict.pt", "pose_state_dict.pt"}) {
    EXPECT_TRUE(fs::exists(out(f))) << f;
  }
  for (const auto& e : fs::directory_iterator(*dir_ / "export")) {
    EXPECT_EQ(e.path().filename().string().find(".tmp."), std::string::npos) << e.path();
  }
  const auto d = run_cli("export --inspect " + out("depth.pt").string());
  ASSERT_EQ(d.exit_code, 0) << d.output;
  EXPECT_NE(d.output.find("depth model"), std::string::npos) << d.output;
  EXPECT_NE(d.output.find("64 x 192, 5-frame snippets, 6 steps"), std::string::npos) << d.output;
  EXPECT_NE(d.output.find("x / 255 * 2 - 1"), std::string::npos) << d.output;
  const auto p = run_cli("export --inspect " + out("pose.pt").string());
  ASSERT_EQ(p.exit_code, 0) << p.output;
  EXPECT_NE(p.output.find("source_from_target"), std::string::npos) << p.output;
  EXPECT_NE(p.output.find("explainability(target, sources)"), std::string::npos) << p.output;
  // A checkpoint is not an exported model: --inspect says so.
  const auto c = run_cli("export --inspect " + *checkpoint_);
  EXPECT_NE(c.exit_code, 0);
  EXPECT_NE(c.output.find("without sfmlearner.json"), std::string::npos) << c.output;
}

TEST_F(ExportInfer, EagerJitAndPythonAgree) {
  Trainer t(checkpoint_config(*checkpoint_), torch::kCPU);
  t.load_checkpoint(*checkpoint_, true);
  t.disp_net()->eval();
  t.pose_net()->eval();
  torch::manual_seed(3);
  const auto image = torch::rand({1, 3, 64, 192}) * 2 - 1;
  const auto sources = torch::rand({1, 12, 64, 192}) * 2 - 1;
  torch::NoGradGuard no_grad;
  const auto eager_disp = t.disp_net()->forward(image).disparities[0];
  const auto eager_pose = t.pose_net()->forward(image, sources);
  const auto eager_mask = models::explainability_mask(eager_pose.exp_logits[0]);

  auto depth = torch::jit::load(out("depth.pt").string());
  auto pose = torch::jit::load(out("pose.pt").string());
  EXPECT_LT((depth.forward({image}).toTensor() - eager_disp).abs().max().item<double>(), 1e-5);
  EXPECT_LT((pose.forward({image, sources}).toTensor() - eager_pose.pose).abs().max().item<double>(), 1e-5);
  EXPECT_LT((pose.get_method("explainability")({image, sources}).toTensor() - eager_mask).abs().max().item<double>(),
            1e-5);
  EXPECT_EQ(depth.attr("height").toInt(), 64);
  EXPECT_EQ(pose.attr("seq_length").toInt(), 5);

  if (!python_torch_available()) GTEST_SKIP() << "python3-torch (Debian) not installed: Python half skipped";
  const auto in_img = *dir_ / "image.npy", in_src = *dir_ / "sources.npy";
  write_npy(in_img.string(), {1, 3, 64, 192}, image.contiguous().data_ptr<float>());
  write_npy(in_src.string(), {1, 12, 64, 192}, sources.contiguous().data_ptr<float>());
  const std::string script = std::string(SFM_SOURCE_DIR) + "/tests/tools/jit_parity.py";
  const auto py_d = run_shell(std::string(kPython) + " " + script + " " + out("depth.pt").string() + " " +
                              (*dir_ / "py_disp.npy").string() + " " + in_img.string() + " --state-dict " +
                              out("depth_state_dict.pt").string());
  ASSERT_EQ(py_d.exit_code, 0) << py_d.output;
  EXPECT_NE(py_d.output.find("meta model=depth height=64 width=192 seq_length=5"), std::string::npos) << py_d.output;
  EXPECT_NE(py_d.output.find("state_dict type=dict"), std::string::npos) << py_d.output;
  EXPECT_NE(py_d.output.find("state_dict tensors=" + std::to_string(t.disp_net()->named_parameters().size() +
                                                                     t.disp_net()->named_buffers().size())),
            std::string::npos)
      << py_d.output;
  const auto py_disp = read_npy((*dir_ / "py_disp.npy").string());
  ASSERT_EQ(py_disp.shape, (std::vector<int64_t>{1, 1, 64, 192}));
  const auto pd = torch::from_blob(const_cast<float*>(py_disp.data.data()), {1, 1, 64, 192});
  EXPECT_LT((pd - eager_disp).abs().max().item<double>(), 1e-5);

  const auto py_p = run_shell(std::string(kPython) + " " + script + " " + out("pose.pt").string() + " " +
                              (*dir_ / "py_pose.npy").string() + " " + in_img.string() + " " + in_src.string());
  ASSERT_EQ(py_p.exit_code, 0) << py_p.output;
  const auto py_pose = read_npy((*dir_ / "py_pose.npy").string());
  ASSERT_EQ(py_pose.shape, (std::vector<int64_t>{1, 4, 6}));
  const auto pp = torch::from_blob(const_cast<float*>(py_pose.data.data()), {1, 4, 6});
  EXPECT_LT((pp - eager_pose.pose).abs().max().item<double>(), 1e-5);
  const auto py_mask = read_npy((*dir_ / "py_pose_mask.npy").string());
  const auto pm = torch::from_blob(const_cast<float*>(py_mask.data.data()), eager_mask.sizes());
  EXPECT_LT((pm - eager_mask).abs().max().item<double>(), 1e-5);
}

TEST_F(ExportInfer, PredictorsGiveTheSameAnswerFromTheModelOrTheCheckpoint) {
  const cv::Mat wide = cv::imread((*dir_ / "data" / "seq_00" / "0000000002.jpg").string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(wide.empty());
  const cv::Mat img = wide(cv::Rect(0, 0, 192, 64)).clone();
  DepthPredictor a(out("depth.pt").string()), b(*checkpoint_);
  const cv::Mat da = a.predict(img), db = b.predict(img);
  ASSERT_EQ(da.size(), img.size());
  EXPECT_LT(cv::norm(da, db, cv::NORM_INF), 1e-4);
  // A pose model where a depth model is expected: a clear error.
  EXPECT_THROW(DepthPredictor{out("pose.pt").string()}, sfm::Error);
}

TEST_F(ExportInfer, InferDepthOnARealFrameAndOnAVideo) {
  SFM_REQUIRE_SHARED_DATA();
  const fs::path frames = sfm::testing::kitti_drive() / "image_02" / "data";
  const auto r = run_cli("infer depth --model " + out("depth.pt").string() + " --input " +
                         (frames / "0000000000.png").string() + " --out " + (*dir_ / "one").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const cv::Mat src = cv::imread((frames / "0000000000.png").string());
  const cv::Mat disp = cv::imread((*dir_ / "one" / "0000000000_disp.png").string(), cv::IMREAD_UNCHANGED);
  const cv::Mat d16 = cv::imread((*dir_ / "one" / "0000000000_depth.png").string(), cv::IMREAD_UNCHANGED);
  ASSERT_FALSE(disp.empty());
  ASSERT_FALSE(d16.empty());
  EXPECT_EQ(disp.size(), src.size());
  EXPECT_EQ(disp.type(), CV_8UC3);
  EXPECT_EQ(d16.type(), CV_16UC1);
  const auto npy = read_npy((*dir_ / "one" / "0000000000_depth.npy").string());
  ASSERT_EQ(npy.shape, (std::vector<int64_t>{src.rows, src.cols}));
  // The 16-bit PNG holds the .npy depth times 256.
  const int y = src.rows / 2, x = src.cols / 3;
  EXPECT_NEAR(d16.at<uint16_t>(y, x) / 256.0, npy.data[y * src.cols + x], 1.0 / 256);

  // A short video made from the real frames: one picture per frame and the side-by-side MP4.
  const fs::path video = *dir_ / "drive.mp4";
  {
    cv::VideoWriter w(video.string(), cv::VideoWriter::fourcc('m', 'p', '4', 'v'), 10, src.size());
    ASSERT_TRUE(w.isOpened());
    for (int i = 0; i < 6; ++i) {
      char name[32];
      std::snprintf(name, sizeof(name), "%010d.png", i);
      w.write(cv::imread((frames / name).string()));
    }
  }
  const auto v = run_cli("infer depth --checkpoint " + *checkpoint_ + " --input " + video.string() + " --out " +
                         (*dir_ / "video").string() + " --no-npy");
  ASSERT_EQ(v.exit_code, 0) << v.output;
  EXPECT_NE(v.output.find("6 frames"), std::string::npos) << v.output;
  EXPECT_TRUE(fs::exists(*dir_ / "video" / "000005_disp.png"));
  EXPECT_FALSE(fs::exists(*dir_ / "video" / "000000_depth.npy"));
  cv::Mat f;
  cv::VideoCapture in(video.string());
  ASSERT_TRUE(in.read(f));
  const cv::Size frame = f.size();  // the codec may round odd sizes
  cv::VideoCapture back((*dir_ / "video" / "depth.mp4").string());
  ASSERT_TRUE(back.isOpened());
  int n = 0;
  while (back.read(f)) {
    EXPECT_NEAR(f.cols, 2 * frame.width, 2);
    EXPECT_NEAR(f.rows, frame.height, 2);
    ++n;
  }
  EXPECT_EQ(n, 6);
}

TEST_F(ExportInfer, InferPoseOnTheRealDriveAgainstItsOxts) {
  SFM_REQUIRE_SHARED_DATA();
  const fs::path frames = sfm::testing::kitti_drive() / "image_02" / "data";
  const auto r = run_cli("infer pose --model " + out("pose.pt").string() + " --input '" + (frames / "*.png").string() +
                         "' --max-frames 20 --masks --gt " + sfm::testing::kitti_drive().string() + " --out " +
                         (*dir_ / "pose").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("20 frames, 16 snippets"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("against the ground truth: scale x"), std::string::npos) << r.output;
  const auto traj = kitti::read_poses((*dir_ / "pose" / "trajectory_kitti.txt").string());
  EXPECT_EQ(traj.size(), 20u);
  EXPECT_LT((traj[0] - Eigen::Matrix4d::Identity()).cwiseAbs().maxCoeff(), 1e-9);
  const std::string tum = read_text_file((*dir_ / "pose" / "trajectory_tum.txt").string());
  EXPECT_EQ(std::count(tum.begin(), tum.end(), '\n'), 20);
  const cv::Mat plot = cv::imread((*dir_ / "pose" / "trajectory.png").string());
  // Equal axes fitted to the paths: the longer extent spans 720 pixels, with
  // 60 + 30 rows of legend and caption and 30 columns of margin each side.
  ASSERT_FALSE(plot.empty());
  EXPECT_NEAR(std::max(plot.rows - 90, plot.cols - 60), 720, 1);
  EXPECT_GE(plot.cols, 420);
  // Masks: one per source of each snippet (4 x 16), named target_source.
  EXPECT_TRUE(fs::exists(*dir_ / "pose" / "masks" / "0000000002_0000000000.png"));
  int masks = 0;
  for (const auto& e : fs::directory_iterator(*dir_ / "pose" / "masks")) masks += e.is_regular_file();
  EXPECT_EQ(masks, 64);
}

TEST_F(ExportInfer, BadInputGetsAClearError) {
  auto r = run_cli("infer depth --model " + out("depth.pt").string() + " --input /nonexistent/frames --out " +
                   (*dir_ / "bad").string());
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("/nonexistent/frames: no such file, folder or camera"), std::string::npos) << r.output;
  const auto junk = *dir_ / "junk.png";
  std::ofstream(junk) << "not a png";
  r = run_cli("infer depth --model " + out("depth.pt").string() + " --input " + junk.string() + " --out " +
              (*dir_ / "bad").string());
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("junk.png: not a readable image"), std::string::npos) << r.output;
  r = run_cli("infer pose --model " + out("depth.pt").string() + " --input " + (*dir_ / "data" / "seq_00").string() +
              " --out " + (*dir_ / "bad").string());
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("expected a pose model, got a depth model"), std::string::npos) << r.output;
  r = run_cli("export --checkpoint " + junk.string() + " --out " + (*dir_ / "bad").string());
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("junk.png"), std::string::npos) << r.output;
}

// A fine-tuned run whose parent checkpoint has since moved, with the
// quaternion rotation: export reads the checkpoint alone, the exported pose
// model says how its rotation is decoded, and the exported model and the
// checkpoint give the same trajectory. Loading leaves the caller's RNG alone.
TEST(ExportFineTuned, QuaternionModelWhoseParentMovedExportsAndDecodesAsTrained) {
  TempDir dir;
  sfm::testing::write_synthetic_snippets(dir / "data", 6, 3, 64, 192);
  const auto config = [&](const std::string& name, const std::string& init) {
    const auto path = dir / (name + ".yaml");
    std::ofstream(path) << "data: {root: " << (dir / "data").string()
                        << ", seq_length: 3, height: 64, width: 192, num_workers: 0}\n"
                           "model: {width_mult: 0.25, rotation: quaternion}\n"
                           "optim: {batch_size: 2, lr: 0.001}\n"
                           "train: {steps: 2, device: cpu, log_every: 1, val_every: 0, checkpoint_every: 2, "
                           "image_every: 0"
                        << (init.empty() ? "" : ", init_checkpoint: " + init) << "}\n";
    return path.string();
  };
  const auto parent = run_cli("train --config " + config("parent", "") + " --out " +
                              (dir / "parent").string() + " --no-progress");
  ASSERT_EQ(parent.exit_code, 0) << parent.output;
  fs::create_directories(dir / "moved");
  fs::rename(dir / "parent" / "ckpt_00000002.pt", dir / "moved" / "parent.pt");
  const auto child = run_cli("train --config " + config("child", (dir / "moved" / "parent.pt").string()) +
                             " --out " + (dir / "child").string() + " --no-progress");
  ASSERT_EQ(child.exit_code, 0) << child.output;
  fs::remove_all(dir / "moved");  // the run it started from is gone

  const std::string ckpt = (dir / "child" / "ckpt_00000002.pt").string();
  const auto e = run_cli("export --checkpoint " + ckpt + " --out " + (dir / "export").string());
  ASSERT_EQ(e.exit_code, 0) << e.output;
  const auto inspect = run_cli("export --inspect " + (dir / "export" / "pose.pt").string());
  ASSERT_EQ(inspect.exit_code, 0) << inspect.output;
  EXPECT_NE(inspect.output.find("rotation      quaternion"), std::string::npos) << inspect.output;
  EXPECT_NE(inspect.output.find("(tx, ty, tz, qx, qy, qz)"), std::string::npos) << inspect.output;

  torch::manual_seed(5);
  const double expected_draw = torch::rand({1}).item<double>();
  torch::manual_seed(5);
  PoseEstimator from_checkpoint(ckpt);
  EXPECT_EQ(torch::rand({1}).item<double>(), expected_draw) << "loading a checkpoint moved the global RNG";
  PoseEstimator from_export((dir / "export" / "pose.pt").string());

  cv::Mat a(64, 192, CV_8UC3), b(64, 192, CV_8UC3), c(64, 192, CV_8UC3);
  cv::randu(a, 0, 255);
  cv::randu(b, 0, 255);
  cv::randu(c, 0, 255);
  const auto ours = from_checkpoint.predict({a, b, c});
  const auto theirs = from_export.predict({a, b, c});
  ASSERT_EQ(ours.size(), 3u);
  // The raw vector decoded as Euler angles: what the export used to give.
  auto module = torch::jit::load((dir / "export" / "pose.pt").string());
  const auto raw = module.forward({preprocess(b, 64, 192), torch::cat({preprocess(a, 64, 192), preprocess(c, 64, 192)}, 1)})
                       .toTensor()[0][0].contiguous();
  const Eigen::Matrix4d euler = pose_vector_to_matrix(raw.data_ptr<float>(), geometry::RotationMode::Euler);
  EXPECT_LT((ours[0] - theirs[0]).cwiseAbs().maxCoeff(), 1e-5);
  EXPECT_LT((ours[2] - theirs[2]).cwiseAbs().maxCoeff(), 1e-5);
  EXPECT_GT((euler - ours[0]).cwiseAbs().maxCoeff(), 1e-5) << "the test cannot tell the two decodings apart";
}

}  // namespace
}  // namespace sfm
