// A shortened `sfmlearner demo` end to end through the command line.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <fstream>
#include <map>
#include <vector>

#include "sfmlearner/core/text_io.h"
#include "tests/test_util.h"

namespace sfm {
namespace {

namespace fs = std::filesystem;

// The shipped demo in a tiny world (one training drive of 30 frames, 20-frame
// test drive and sequence) at 64 x 208, writing into `out`.
std::string tiny_demo(const fs::path& out) {
  return "demo --out " + out.string() + " --config " + SFM_SOURCE_DIR +
         "/configs/demo.yaml --train-drives 1 --frames 30 --test-frames 20 --odometry-frames 20 --image-width 416 "
         "--image-height 128 --set data.height=64 --set data.width=208 --set train.image_every=0";
}

TEST(DemoCli, ShortDemoRunsEndToEndAndReusesItsData) {
  sfm::testing::TempDir dir;
  const std::string args = tiny_demo(dir / "demo") +
                           " --set train.steps=60 --set train.log_every=10 --set train.val_every=30 "
                           "--set train.checkpoint_every=30";
  const auto r = sfm::testing::run_cli(args);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  for (const char* s : {"train set mean (synthetic, measured)", "mean odometry (synthetic, measured)",
                        "SfMLearner paper, KITTI (published)", "results:"}) {
    EXPECT_NE(r.output.find(s), std::string::npos) << s << "\n" << r.output;
  }
  const auto j = nlohmann::json::parse(read_text_file((dir / "demo/results.json").string()));
  // Training lowers the loss.
  EXPECT_LT(j["training"]["last_total"].get<double>(), j["training"]["first_total"].get<double>());
  EXPECT_EQ(j["training"]["end_step"].get<int>(), 60);
  // Every number is a real evaluation: finite, in range, over the expected counts.
  EXPECT_EQ(j["depth"]["images"].get<int>(), 4);  // frames 2, 7, 12, 17 of the 20-frame test drive
  for (const char* k : {"ours", "train_set_mean"}) {
    const double abs_rel = j["depth"][k]["abs_rel"].get<double>(), a1 = j["depth"][k]["a1"].get<double>();
    EXPECT_GT(abs_rel, 0.0) << k;
    EXPECT_LT(abs_rel, 2.0) << k;
    EXPECT_GE(a1, 0.0) << k;
    EXPECT_LE(a1, 1.0) << k;
  }
  EXPECT_EQ(j["pose"]["snippets"].get<int>(), 16);
  EXPECT_GT(j["pose"]["mean_odometry_ate_mean"].get<double>(), 0.0);
  for (const char* f : {"pictures/trajectory.png", "pictures/depth_006.png", "pictures/learning_curve.png",
                        "results.md", "eval_depth/per_image.csv", "eval_pose/per_snippet.csv", "run/config.yaml",
                        "run/heldout.csv", "run_pose/heldout.csv", "models/depth.pt", "models/pose.pt"}) {
    EXPECT_TRUE(fs::exists(dir / "demo" / f)) << f;
  }
  {
    // A test frame over our depth over the world's, one colour scale: the
    // prediction is median-scaled to the ground truth (as eval-depth scores
    // it), so the two maps' median inverse depths agree, where an unscaled
    // map (depth ~0.4 units) would be all bright.
    const cv::Mat panel = cv::imread((dir / "demo/pictures/depth_006.png").string(), cv::IMREAD_COLOR);
    ASSERT_EQ(panel.cols, 416);
    ASSERT_EQ(panel.rows, 3 * 128);
    const cv::Mat image = cv::imread((dir / "demo/world_kitti_raw/2011_09_26/2011_09_26_drive_0090_sync/image_02/data/"
                                            "0000000006.png").string(), cv::IMREAD_COLOR);
    EXPECT_EQ(cv::norm(panel.rowRange(0, 128), image, cv::NORM_INF), 0.0);
    cv::Mat ramp(256, 1, CV_8UC1), magma;
    for (int i = 0; i < 256; ++i) ramp.at<uint8_t>(i) = static_cast<uint8_t>(i);
    cv::applyColorMap(ramp, magma, cv::COLORMAP_MAGMA);
    const auto level = [&](const cv::Vec3b& c) {  // the grey level magma paints as c
      int best = 0;
      double best_d = 1e9;
      for (int i = 0; i < 256; ++i) {
        const double d = cv::norm(cv::Vec3d(c) - cv::Vec3d(magma.at<cv::Vec3b>(i)));
        if (d < best_d) best = i, best_d = d;
      }
      return best;
    };
    std::vector<int> ours, truth;
    for (int y = 0; y < 128; ++y)
      for (int x = 0; x < 416; x += 4) {
        const cv::Vec3b g = panel.at<cv::Vec3b>(256 + y, x);
        if (g == cv::Vec3b(0, 0, 0)) continue;  // no ground truth
        truth.push_back(level(g));
        ours.push_back(level(panel.at<cv::Vec3b>(128 + y, x)));
      }
    ASSERT_GT(truth.size(), 1000u);
    std::sort(ours.begin(), ours.end());
    std::sort(truth.begin(), truth.end());
    EXPECT_NEAR(ours[ours.size() / 2], truth[truth.size() / 2], 6);
    EXPECT_LT(ours[ours.size() / 2], 250);
  }
  // The learning curve starts at the untrained networks and ends at the last
  // step, where it is the final evaluation's number (the same code).
  const auto& curve = j["learning_curve"];
  ASSERT_GE(curve.size(), 2u);
  EXPECT_EQ(curve.front()["step"].get<int>(), 0);
  EXPECT_EQ(curve.back()["step"].get<int>(), 60);
  EXPECT_NEAR(curve.back()["abs_rel"].get<double>(), j["depth"]["ours"]["abs_rel"].get<double>(), 1e-4);
  // Two models: the pose is the pose run's (demo_pose.yaml beside --config), depth the depth run's.
  EXPECT_EQ(j["pose"]["run"].get<std::string>(), "run_pose");
  EXPECT_EQ(j["training_pose"]["end_step"].get<int>(), 60);
  EXPECT_NE(j["training_pose"]["config"].get<std::string>().find("demo_pose.yaml"), std::string::npos);
  EXPECT_FALSE(fs::exists(dir / "demo/models/pose_run"));
  // The pose run's DispNet starts from the depth run's last (demo_pose.yaml: init_networks: depth),
  // on 5-frame snippets of its own beside the depth run's 7-frame ones.
  const auto pose_run_config = read_text_file((dir / "demo/run_pose/config.yaml").string());
  EXPECT_NE(pose_run_config.find("init_checkpoint: " + (dir / "demo/run/ckpt_00000060.pt").string()), std::string::npos)
      << pose_run_config;
  EXPECT_NE(pose_run_config.find("init_networks: depth"), std::string::npos) << pose_run_config;
  EXPECT_NE(r.output.find("the pose run starts its DispNet from"), std::string::npos) << r.output;
  EXPECT_NE(pose_run_config.find("root: " + (dir / "demo/prepared_pose").string() + "\n"), std::string::npos)
      << pose_run_config;
  EXPECT_NE(read_text_file((dir / "demo/run/config.yaml").string()).find("seq_length: 7\n"), std::string::npos);
  EXPECT_NEAR(curve.back()["ate"].get<double>(), j["pose"]["ate_mean"].get<double>(), 1e-4);
  const auto pose_curve = read_text_file((dir / "demo/run_pose/heldout.csv").string());
  const auto depth_run_curve = read_text_file((dir / "demo/run/heldout.csv").string());
  EXPECT_NE(pose_curve, depth_run_curve);  // two trainings, not one copied
  EXPECT_NE(r.output.find("Learning curve (held-out"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("(KITTI Eigen 0.403)"), std::string::npos) << r.output;
  // A second run reuses the world, the snippets and the finished training.
  const auto again = sfm::testing::run_cli(args);
  ASSERT_EQ(again.exit_code, 0) << again.output;
  EXPECT_NE(again.output.find("reusing the synthetic world"), std::string::npos) << again.output;
  EXPECT_NE(again.output.find("reusing the training snippets"), std::string::npos) << again.output;
  EXPECT_NE(again.output.find("resumed from"), std::string::npos) << again.output;
  EXPECT_NE(again.output.find("reusing the pose training run"), std::string::npos) << again.output;
  // A changed training config is a new run: nothing of the old one is resumed.
  const auto changed = sfm::testing::run_cli(args + " --set optim.lr=0.0004");
  ASSERT_EQ(changed.exit_code, 0) << changed.output;
  EXPECT_NE(changed.output.find("reusing the training snippets"), std::string::npos) << changed.output;
  EXPECT_NE(changed.output.find("the training run in"), std::string::npos) << changed.output;
  EXPECT_NE(changed.output.find("was made with other options"), std::string::npos) << changed.output;
  EXPECT_EQ(changed.output.find("resumed from"), std::string::npos) << changed.output;
  const auto k = nlohmann::json::parse(read_text_file((dir / "demo/results.json").string()));
  EXPECT_EQ(k["training"]["start_step"].get<int>(), 0);
}

// A depth model of another length than the pose model's 5 (3: the paper's
// two lengths) trains on snippets of its own, prepared once each; one of the
// same length shares the pose run's. Either way the pose run's DispNet starts
// from the depth run's.
TEST(DemoCli, EachRunTrainsOnSnippetsOfItsOwnLengthPreparedOnce) {
  for (const int length : {3, 5}) {
    SCOPED_TRACE("depth model of " + std::to_string(length) + " frames");
    sfm::testing::TempDir dir;
    const auto r = sfm::testing::run_cli(tiny_demo(dir / "demo") + " --set data.seq_length=" + std::to_string(length) +
                                         " --pose-set data.seq_length=5 --set train.steps=10 --set train.val_every=0 "
                                         "--set train.checkpoint_every=10");  // --set: both runs
    ASSERT_EQ(r.exit_code, 0) << r.output;
    const auto depth_config = read_text_file((dir / "demo/run/config.yaml").string());
    const auto pose_config = read_text_file((dir / "demo/run_pose/config.yaml").string());
    const std::string pose_snippets = length == 5 ? "prepared" : "prepared_pose";
    EXPECT_NE(depth_config.find("root: " + (dir / "demo/prepared").string() + "\n"), std::string::npos)
        << depth_config;
    EXPECT_NE(depth_config.find("seq_length: " + std::to_string(length) + "\n"), std::string::npos) << depth_config;
    EXPECT_NE(pose_config.find("root: " + (dir / "demo" / pose_snippets).string() + "\n"), std::string::npos)
        << pose_config;
    EXPECT_NE(pose_config.find("seq_length: 5\n"), std::string::npos) << pose_config;
    EXPECT_EQ(fs::exists(dir / "demo/prepared_pose"), length != 5);
    EXPECT_NE(pose_config.find("init_checkpoint: " + (dir / "demo/run/ckpt_00000010.pt").string()),
              std::string::npos)
        << pose_config;
    // Each snippet folder holds its own length: the frames side by side.
    const auto width_of_a_snippet = [&](const std::string& prepared) {
      for (const auto& e : fs::recursive_directory_iterator(dir / "demo" / prepared))
        if (e.path().extension() == ".jpg") return cv::imread(e.path().string(), cv::IMREAD_COLOR).cols;
      return 0;
    };
    EXPECT_EQ(width_of_a_snippet("prepared"), length * 208);
    EXPECT_EQ(width_of_a_snippet(pose_snippets), 5 * 208);
    const auto j = nlohmann::json::parse(read_text_file((dir / "demo/results.json").string()));
    EXPECT_EQ(j["training"]["end_step"].get<int>(), 10);
    EXPECT_EQ(j["training_pose"]["end_step"].get<int>(), 10);
    EXPECT_EQ(j["pose"]["snippets"].get<int>(), 16);  // 5-frame snippets of the 20-frame sequence
    EXPECT_EQ(j["depth"]["images"].get<int>(), 4);
  }
}

// `--waiting-cars` stands cars in the other lane of the training drives alone:
// the world is made again (its key names the option), the training drives'
// frames change and the held-out drive and the odometry sequence stay as they
// were, pixel for pixel, so the baselines the demo is judged by are the same.
TEST(DemoCli, WaitingCarsChangeTheTrainingDrivesAlone) {
  sfm::testing::TempDir dir;
  const std::string args = tiny_demo(dir / "demo") + " --set train.steps=2 --set train.val_every=0 "
                                                     "--set train.checkpoint_every=2 --pose-set train.steps=2";
  const auto plain = sfm::testing::run_cli(args);
  ASSERT_EQ(plain.exit_code, 0) << plain.output;
  const auto frames = [&](const fs::path& folder) {
    std::map<std::string, std::string> bytes;
    for (const auto& e : fs::recursive_directory_iterator(folder))
      if (e.path().extension() == ".png")
        bytes[fs::relative(e.path(), folder).string()] = read_text_file(e.path().string());
    return bytes;
  };
  const fs::path raw = dir / "demo/world_kitti_raw/2011_09_26";
  const auto train0 = frames(raw / "2011_09_26_drive_0001_sync/image_02"),
             test0 = frames(raw / "2011_09_26_drive_0090_sync/image_02"),
             odom0 = frames(dir / "demo/world_kitti_odometry");
  ASSERT_EQ(train0.size(), 30u);
  ASSERT_EQ(test0.size(), 20u);
  ASSERT_GE(odom0.size(), 20u);  // image_2 and any others
  const auto waiting = sfm::testing::run_cli(args + " --waiting-cars 20");
  ASSERT_EQ(waiting.exit_code, 0) << waiting.output;
  EXPECT_NE(waiting.output.find("the synthetic world in"), std::string::npos) << waiting.output;
  EXPECT_EQ(waiting.output.find("reusing the synthetic world"), std::string::npos) << waiting.output;
  EXPECT_EQ(waiting.output.find("reusing the training snippets"), std::string::npos) << waiting.output;
  const auto train1 = frames(raw / "2011_09_26_drive_0001_sync/image_02");
  ASSERT_EQ(train1.size(), train0.size());
  int changed = 0;
  for (const auto& [name, png] : train0) changed += train1.at(name) != png;
  EXPECT_GT(changed, 0);
  EXPECT_TRUE(frames(raw / "2011_09_26_drive_0090_sync/image_02") == test0);
  EXPECT_TRUE(frames(dir / "demo/world_kitti_odometry") == odom0);
  EXPECT_NE(read_text_file((raw.parent_path() / "synth_key.txt").string()).find("20.000 waiting cars per 100 m"),
            std::string::npos);
  // The same range as synth's.
  const auto over = sfm::testing::run_cli(args + " --waiting-cars 21");
  EXPECT_NE(over.exit_code, 0);
  EXPECT_NE(over.output.find("--waiting-cars"), std::string::npos) << over.output;
}

// `--ranks 2`: each run as two data-parallel ranks on this machine, the
// global batch split between them (2 + 2, one thread each), keyed apart from
// a one-process run; a batch the ranks cannot split is refused before any work.
TEST(DemoCli, RanksSplitEachRunsBatchAndThreads) {
  sfm::testing::TempDir dir;
  const std::string args = tiny_demo(dir / "demo") + " --set train.steps=6 --set train.val_every=0 "
                                                     "--set train.checkpoint_every=3";
  const auto two = sfm::testing::run_cli(args + " --ranks 2");
  ASSERT_EQ(two.exit_code, 0) << two.output;
  EXPECT_NE(two.output.find("data-parallel: 2 ranks"), std::string::npos) << two.output;
  EXPECT_NE(two.output.find("batch 2 x 2 rank(s)"), std::string::npos) << two.output;
  for (const char* run : {"run", "run_pose"}) {
    const auto cfg = read_text_file((dir / "demo" / run / "config.yaml").string());
    EXPECT_NE(cfg.find("batch_size: 2\n"), std::string::npos) << run << "\n" << cfg;
    EXPECT_NE(cfg.find("threads: 1\n"), std::string::npos) << run << "\n" << cfg;
    EXPECT_FALSE(fs::exists(dir / "demo" / run / "ranks_config.yaml")) << run;
    EXPECT_TRUE(fs::exists(dir / "demo" / run / "ckpt_00000006.pt")) << run;
  }
  const auto j = nlohmann::json::parse(read_text_file((dir / "demo/results.json").string()));
  EXPECT_EQ(j["training"]["ranks"].get<int>(), 2);
  EXPECT_EQ(j["training"]["end_step"].get<int>(), 6);
  EXPECT_EQ(j["training_pose"]["end_step"].get<int>(), 6);
  EXPECT_GT(j["depth"]["ours"]["abs_rel"].get<double>(), 0.0);
  // One process is another run: trained again, not resumed from the ranks' checkpoints.
  const auto one = sfm::testing::run_cli(args + " --ranks 1");
  ASSERT_EQ(one.exit_code, 0) << one.output;
  EXPECT_NE(one.output.find("reusing the training snippets"), std::string::npos) << one.output;
  EXPECT_EQ(one.output.find("resumed from"), std::string::npos) << one.output;
  EXPECT_EQ(one.output.find("data-parallel"), std::string::npos) << one.output;
  EXPECT_NE(read_text_file((dir / "demo/run/config.yaml").string()).find("batch_size: 4\n"), std::string::npos);
  // Under a time budget (as scripts/gpu_train.sh trains) each run is one process.
  const auto budget = sfm::testing::run_cli(tiny_demo(dir / "budget") + " --ranks 2 --set train.max_seconds=2 "
                                            "--set train.steps=100000 --set train.val_every=0");
  ASSERT_EQ(budget.exit_code, 0) << budget.output;
  EXPECT_NE(budget.output.find("demo.yaml trains in one process (train.max_seconds"), std::string::npos)
      << budget.output;
  EXPECT_EQ(budget.output.find("data-parallel"), std::string::npos) << budget.output;
  EXPECT_EQ(nlohmann::json::parse(read_text_file((dir / "budget/results.json").string()))["training"]["ranks"], 1);
  const auto three = sfm::testing::run_cli(tiny_demo(dir / "three") + " --ranks 3");
  EXPECT_NE(three.exit_code, 0);
  EXPECT_NE(three.output.find("demo.yaml: optim.batch_size 4 does not split between 3 ranks"), std::string::npos)
      << three.output;
  EXPECT_FALSE(fs::exists(dir / "three/world_kitti_raw"));
}

// The demo's other rank ends with the demo, however the demo ends (SIGKILL
// here): mid-run, where the broken connection ends it, and as soon as the
// rank's process exists, before the rendezvous, where a rank can otherwise
// wait out the rendezvous timeout (300 s) and the parent-death signal ends it.
TEST(DemoCli, ItsOtherRankEndsWithTheDemo) {
  for (const bool mid_run : {true, false}) {
    SCOPED_TRACE(mid_run ? "killed mid-run" : "killed as the rank starts");
    sfm::testing::TempDir dir;
    const std::string metrics = (dir / "demo/run/metrics.csv").string();
    // The rank's command line names run/ranks_config.yaml; the bracket keeps
    // grep's own command line from matching.
    const std::string rank_alive =
        "grep -als '" + (dir / "demo/run/ranks_confi").string() + "[g].yaml' /proc/[0-9]*/cmdline > /dev/null";
    const std::string wait_for =
        mid_run ? "for i in $(seq 6000); do [ \"$(wc -l 2>/dev/null < " + metrics +
                      " || echo 0)\" -ge 3 ] && break; sleep 0.1; done; " + rank_alive + " && echo rank_running; "
                : "for i in $(seq 60000); do " + rank_alive + " && break; sleep 0.01; done; " + rank_alive +
                      " && echo rank_running; ";
    const auto r = sfm::testing::run_shell(
        "{ " + std::string(SFM_CLI) + " " + tiny_demo(dir / "demo") +
        " --ranks 2 --set train.steps=100000 --set train.val_every=0 --set train.log_every=1 > /dev/null 2>&1 & "
        "p=$!; " + wait_for + "kill -9 $p; wait $p; "
        "for i in $(seq 100); do " + rank_alive + " || { echo rank_gone_after=$i; break; }; sleep 0.1; done; } 2>&1");
    EXPECT_NE(r.output.find("rank_running"), std::string::npos) << r.output;
    EXPECT_NE(r.output.find("rank_gone_after="), std::string::npos) << r.output;
  }
}

// Both models are scored at one size: a pose config of another size is
// refused before any work, naming the file.
TEST(DemoCli, PoseConfigMustShareTheDepthRunsSize) {
  sfm::testing::TempDir dir;
  const auto pose = (dir / "pose.yaml").string();
  std::ofstream(pose) << "data: {seq_length: 5, height: 128, width: 416}\n";
  const auto r = sfm::testing::run_cli("demo --out " + (dir / "demo").string() + " --config " + SFM_SOURCE_DIR +
                                       "/configs/demo.yaml --pose-config " + pose);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("pose.yaml"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("both models are scored at one size"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir / "demo/world_kitti_raw"));  // nothing synthesised
  // The pose run starts from the depth run's DispNet: another output form there is refused before any work.
  const auto form = sfm::testing::run_cli("demo --out " + (dir / "demo").string() + " --config " + SFM_SOURCE_DIR +
                                          "/configs/demo.yaml --set model.disp_output=log --pose-set "
                                          "model.disp_output=linear");
  EXPECT_NE(form.exit_code, 0);
  EXPECT_NE(form.output.find("demo_pose.yaml: model.disp_output must be the depth config's (log, not linear)"),
            std::string::npos)
      << form.output;
  EXPECT_FALSE(fs::exists(dir / "demo/world_kitti_raw"));
  const auto stray = sfm::testing::run_cli("demo --out " + (dir / "demo").string() + " --config " + SFM_SOURCE_DIR +
                                           "/configs/demo.yaml --pose-config none --pose-set train.steps=5");
  EXPECT_NE(stray.exit_code, 0);
  EXPECT_NE(stray.output.find("a pose run to override, but there is none"), std::string::npos) << stray.output;
  // A config with no demo_pose.yaml beside it is one model, as before the pose run existed.
  const auto own = (dir / "own.yaml").string();
  std::ofstream(own) << read_text_file(std::string(SFM_SOURCE_DIR) + "/configs/demo.yaml");
  const auto one = sfm::testing::run_cli("demo --out " + (dir / "one").string() + " --config " + own +
                                         " --pose-set train.steps=5");
  EXPECT_NE(one.exit_code, 0);
  EXPECT_NE(one.output.find("one model (its own PoseExpNet)"), std::string::npos) << one.output;
  // The pose model is scored on 5-frame snippets, whatever the depth model's length.
  const auto three = sfm::testing::run_cli("demo --out " + (dir / "three").string() + " --config " + SFM_SOURCE_DIR +
                                           "/configs/demo.yaml --set data.seq_length=3 --pose-set data.seq_length=3");
  EXPECT_NE(three.exit_code, 0);
  EXPECT_NE(three.output.find("demo_pose.yaml: the pose model is scored on 5-frame snippets"), std::string::npos)
      << three.output;
  EXPECT_FALSE(fs::exists(dir / "three/world_kitti_raw"));
}

}  // namespace
}  // namespace sfm
