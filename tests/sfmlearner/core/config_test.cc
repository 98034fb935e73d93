#include "sfmlearner/core/config.h"

#include <gtest/gtest.h>
#include <spdlog/sinks/ringbuffer_sink.h>
#include <spdlog/spdlog.h>

#include <fstream>

#include "sfmlearner/core/error.h"
#include "tests/test_util.h"

namespace sfm {
namespace {

std::string configs() { return std::string(SFM_SOURCE_DIR) + "/configs/"; }

std::string error_of(const std::string& yaml, const std::vector<std::string>& overrides = {}) {
  try {
    parse_config(yaml, "test.yaml", overrides);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(Config, PublishedDepthSettingHasThePapersValues) {
  const auto c = load_config(configs() + "kitti_depth.yaml");
  EXPECT_EQ(c.data.seq_length, 3);
  EXPECT_EQ(c.data.height, 128);
  EXPECT_EQ(c.data.width, 416);
  EXPECT_DOUBLE_EQ(c.loss.smooth_weight, 0.5);
  EXPECT_DOUBLE_EQ(c.loss.exp_weight, 0.2);
  EXPECT_DOUBLE_EQ(c.optim.lr, 2e-4);
  EXPECT_DOUBLE_EQ(c.optim.beta1, 0.9);
  EXPECT_DOUBLE_EQ(c.optim.beta2, 0.999);
  EXPECT_EQ(c.optim.batch_size, 4);
  EXPECT_EQ(c.model.width_mult, 1.0);
  EXPECT_TRUE(c.uses_explainability());
  EXPECT_EQ(load_config(configs() + "kitti_pose.yaml").data.seq_length, 5);
  EXPECT_EQ(load_config(configs() + "cityscapes_kitti_finetune.yaml").train.init_checkpoint, "runs/cityscapes/best.pt");
}

TEST(Config, EveryShippedConfigLoads) {
  for (const auto& e : std::filesystem::directory_iterator(configs())) {
    if (e.path().extension() == ".yaml") {
      EXPECT_NO_THROW(load_config(e.path().string())) << e.path();
    }
  }
}

TEST(Config, UnknownKeysWrongTypesAndRangesNameTheKeyPath) {
  EXPECT_EQ(error_of("loss:\n  smoth_weight: 0.1\n"), "test.yaml: key 'loss.smoth_weight': unknown key");
  EXPECT_NE(error_of("optimizer:\n  lr: 1\n").find("key 'optimizer': unknown section"), std::string::npos);
  EXPECT_EQ(error_of("optim:\n  lr: fast\n"), "test.yaml: key 'optim.lr': expected a number, got 'fast'");
  EXPECT_EQ(error_of("data:\n  flip: maybe\n"), "test.yaml: key 'data.flip': expected true or false, got 'maybe'");
  EXPECT_EQ(error_of("data:\n  height: 12.5\n"), "test.yaml: key 'data.height': expected an integer, got '12.5'");
  EXPECT_NE(error_of("data:\n  seq_length: 4\n").find("key 'data.seq_length': expected an odd number >= 3, got 4"),
            std::string::npos);
  EXPECT_NE(error_of("data:\n  width: 100\n").find("key 'data.width'"), std::string::npos);
  EXPECT_NE(error_of("optim:\n  schedule: warp\n").find("optim.schedule"), std::string::npos);
  EXPECT_NE(error_of("train:\n  device: tpu\n").find("train.device"), std::string::npos);
  EXPECT_NE(error_of("train:\n  seed: -1\n").find("train.seed"), std::string::npos);
  // The learning curve: a held-out evaluation needs something to evaluate, at logged steps.
  EXPECT_NE(error_of("eval:\n  every: 100\n").find("key 'eval.every': expected eval.test_files (depth) or "
                                                   "eval.odometry_dir (pose)"),
            std::string::npos);
  EXPECT_NE(error_of("train:\n  log_every: 50\neval:\n  every: 120\n  odometry_dir: /o\n")
                .find("key 'eval.every': expected a multiple of train.log_every (50), got 120"),
            std::string::npos);
  EXPECT_NE(error_of("eval:\n  test_files: t.txt\n").find("key 'eval.kitti_dir'"), std::string::npos);
  EXPECT_NE(error_of("eval:\n  evry: 5\n").find("key 'eval.evry': unknown key"), std::string::npos);
  EXPECT_NE(error_of("model:\n  pose_width_mult: -1\n").find("key 'model.pose_width_mult'"), std::string::npos);
  EXPECT_NE(error_of("data: [1, 2]\n").find("key 'data': expected a mapping"), std::string::npos);
  EXPECT_NE(error_of("data:\n  root: [a]\n").find("key 'data.root': expected a string"), std::string::npos);
  EXPECT_NE(error_of("data:\n  root: a\n  : b\n  x: [\n").find("test.yaml:"), std::string::npos);
}

TEST(Config, OverridesApplyAndAreCheckedLikeTheFile) {
  const auto c = parse_config("optim:\n  lr: 0.001\n", "t.yaml", {"optim.lr=1e-4", "data.flip=true", "train.out_dir=x"});
  EXPECT_DOUBLE_EQ(c.optim.lr, 1e-4);
  EXPECT_TRUE(c.data.flip);
  EXPECT_EQ(c.train.out_dir, "x");
  EXPECT_EQ(error_of("", {"optim.lrr=1"}), "test.yaml: key 'optim.lrr': unknown key");
  EXPECT_NE(error_of("", {"lr"}).find("override 'lr': expected key.path=value"), std::string::npos);
  EXPECT_NE(error_of("", {"optim.lr=abc"}).find("expected a number, got 'abc'"), std::string::npos);
}

TEST(Config, PoseBatchNormGivesPoseExpNetAloneBatchNorm) {
  const auto plain = parse_config("", "t.yaml");
  EXPECT_FALSE(plain.dispnet_options().batch_norm);
  EXPECT_FALSE(plain.posexpnet_options().batch_norm);
  const auto pose_only = parse_config("model:\n  pose_batch_norm: true\n", "t.yaml");
  EXPECT_FALSE(pose_only.dispnet_options().batch_norm);
  EXPECT_TRUE(pose_only.posexpnet_options().batch_norm);
  const auto both = parse_config("", "t.yaml", {"model.batch_norm=true"});
  EXPECT_TRUE(both.dispnet_options().batch_norm);
  EXPECT_TRUE(both.posexpnet_options().batch_norm);
  const auto reverse = parse_config("data:\n  time_reverse: true\n", "t.yaml");
  EXPECT_TRUE(reverse.data.time_reverse);
  EXPECT_DOUBLE_EQ(parse_config("data: {rotation_aug: 0.05}\n", "t.yaml").data.rotation_aug, 0.05);
  const auto e = error_of("data: {rotation_aug: 0.5}\n");
  EXPECT_NE(e.find("data.rotation_aug"), std::string::npos) << e;
  EXPECT_NE(e.find("expected 0..0.3 radians"), std::string::npos) << e;
}

TEST(Config, AutomaskFromStepNeedsAutomasking) {
  EXPECT_EQ(parse_config("loss: {automask: true, automask_from_step: 750}\n", "t.yaml").loss.automask_from_step, 750);
  EXPECT_NE(error_of("loss: {automask_from_step: 750}\n").find("expected loss.automask: true"), std::string::npos)
      << error_of("loss: {automask_from_step: 750}\n");
  EXPECT_NE(error_of("loss: {automask: true, automask_from_step: -1}\n").find("expected >= 0"), std::string::npos);
  EXPECT_NE(error_of("train: {freeze_pose_from_step: -5}\n").find("train.freeze_pose_from_step"), std::string::npos);
  EXPECT_NE(error_of("train: {depth_from_step: -1}\n").find("train.depth_from_step"), std::string::npos);
}

TEST(Config, SharedValidityNeedsTheValidityMask) {
  EXPECT_TRUE(parse_config("loss: {validity_mask: true, shared_validity: true}\n", "t.yaml").loss.shared_validity);
  const auto e = error_of("loss: {shared_validity: true}\n");
  EXPECT_NE(e.find("loss.shared_validity"), std::string::npos) << e;
  EXPECT_NE(e.find("expected loss.validity_mask: true"), std::string::npos) << e;
  EXPECT_NE(e.find("got true"), std::string::npos) << e;  // a bool reads as the YAML the user wrote, not "1"
  const auto m = error_of("loss: {validity_mask: true, min_reprojection: true, shared_validity: true}\n");
  EXPECT_NE(m.find("expected loss.min_reprojection: false"), std::string::npos) << m;
}

// Without the validity mask there is no set of seen pixels to average over:
// refused rather than silently ignored.
TEST(Config, ValidPixelMeanNeedsTheValidityMask) {
  EXPECT_TRUE(parse_config("loss: {validity_mask: true, valid_pixel_mean: true}\n", "t.yaml").loss.valid_pixel_mean);
  const auto e = error_of("loss: {validity_mask: false, valid_pixel_mean: true}\n");
  EXPECT_NE(e.find("loss.valid_pixel_mean"), std::string::npos) << e;
  EXPECT_NE(e.find("expected loss.validity_mask: true"), std::string::npos) << e;
}

TEST(Config, DisparityStartAndNormalisationAreChecked) {
  const auto c = parse_config("model: {disp_init: 1.0}\nloss: {disp_norm: 1.0}\n", "t.yaml");
  EXPECT_DOUBLE_EQ(c.dispnet_options().initial_disparity, 1.0);
  EXPECT_DOUBLE_EQ(c.loss_options().disp_norm, 1.0);
  EXPECT_NE(error_of("model: {disp_init: 12}\n").find("model.disp_init"), std::string::npos);
  EXPECT_NE(error_of("model: {disp_init: 0.005}\n").find("a disparity in (0.01, 10.01)"), std::string::npos);
  EXPECT_NE(error_of("loss: {disp_norm: -1}\n").find("loss.disp_norm"), std::string::npos);
}

TEST(Config, PoseInitialSpeedReachesPoseExpNetAndIsChecked) {
  EXPECT_DOUBLE_EQ(parse_config("model: {pose_init_speed: 0.03}\n", "t.yaml").posexpnet_options().initial_speed, 0.03);
  EXPECT_DOUBLE_EQ(parse_config("model: {}\n", "t.yaml").posexpnet_options().initial_speed, 0.0);
  const auto e = error_of("model: {pose_init_speed: -0.1}\n");
  EXPECT_NE(e.find("model.pose_init_speed"), std::string::npos) << e;
  EXPECT_NE(e.find("a forward motion per frame"), std::string::npos) << e;
}

TEST(Config, UniformAverageStepIsChecked) {
  EXPECT_EQ(parse_config("optim: {average_from: 2500}\ntrain: {steps: 3500}\n", "t.yaml").optim.average_from, 2500);
  EXPECT_EQ(parse_config("optim: {}\n", "t.yaml").optim.average_from, 0);
  for (const char* bad : {"optim: {average_from: -1}\n", "optim: {average_from: 11}\ntrain: {steps: 10}\n"}) {
    const auto e = error_of(bad);
    EXPECT_NE(e.find("optim.average_from"), std::string::npos) << e;
    EXPECT_NE(e.find("a step in [1, train.steps"), std::string::npos) << e;
  }
  // It is an average, so the training weights' own curve may be asked for.
  EXPECT_TRUE(parse_config("optim: {average_from: 5}\ntrain: {steps: 10}\neval: {training_weights: true}\n", "t.yaml")
                  .eval.training_weights);
  EXPECT_NE(to_yaml(parse_config("optim: {average_from: 7}\ntrain: {steps: 10}\n", "t.yaml")).find("average_from: 7"),
            std::string::npos);
}

TEST(Config, WeightAveragingDecayIsChecked) {
  EXPECT_DOUBLE_EQ(parse_config("optim: {ema_decay: 0.99}\n", "t.yaml").optim.ema_decay, 0.99);
  EXPECT_DOUBLE_EQ(parse_config("optim: {}\n", "t.yaml").optim.ema_decay, 0.0);
  for (const char* bad : {"optim: {ema_decay: 1.0}\n", "optim: {ema_decay: -0.5}\n"}) {
    const auto e = error_of(bad);
    EXPECT_NE(e.find("optim.ema_decay"), std::string::npos) << e;
    EXPECT_NE(e.find("a decay in (0, 1)"), std::string::npos) << e;
  }
  // Written back under its name (a run's config.yaml, a checkpoint's config).
  EXPECT_NE(to_yaml(parse_config("optim: {ema_decay: 0.9}\n", "t.yaml")).find("ema_decay: 0.9"), std::string::npos);
}

TEST(Config, WarmUpStepsAreChecked) {
  EXPECT_EQ(parse_config("optim: {warmup_steps: 250}\n", "t.yaml").optim.warmup_steps, 250);
  EXPECT_EQ(parse_config("optim: {}\n", "t.yaml").optim.warmup_steps, 0);
  const auto e = error_of("optim: {warmup_steps: -1}\n");
  EXPECT_NE(e.find("optim.warmup_steps"), std::string::npos) << e;
  EXPECT_NE(e.find("expected >= 0"), std::string::npos) << e;
  EXPECT_NE(to_yaml(parse_config("optim: {warmup_steps: 30}\n", "t.yaml")).find("warmup_steps: 30"), std::string::npos);
}

// model.width was the channel multiplier's old name (data.width is pixels):
// still read, with a warning, and written under the new name.
TEST(Config, TheMultipliersOldNamesAreReadAndWrittenAsWidthMult) {
  const auto c = parse_config("model: {width: 0.5, pose_width: 0.75}\n", "old.yaml");
  EXPECT_EQ(c.model.width_mult, 0.5);
  EXPECT_EQ(c.model.pose_width_mult, 0.75);
  const auto yaml = to_yaml(c);
  EXPECT_NE(yaml.find("width_mult: 0.5"), std::string::npos) << yaml;
  EXPECT_EQ(yaml.find("  width: 0.5"), std::string::npos) << yaml;
  EXPECT_EQ(parse_config("", "t.yaml", {"model.width=0.125"}).model.width_mult, 0.125);
  // A --set of either name replaces the file's key under the other.
  EXPECT_EQ(parse_config("model: {width_mult: 0.25}\n", "t.yaml", {"model.width=0.5"}).model.width_mult, 0.5);
  EXPECT_EQ(parse_config("model: {width: 0.25}\n", "t.yaml", {"model.width_mult=0.5"}).model.width_mult, 0.5);
  EXPECT_EQ(parse_config("model: {pose_width_mult: 1}\n", "t.yaml", {"model.pose_width=0.5"}).model.pose_width_mult,
            0.5);
  EXPECT_NE(error_of("model: {width: 0.5, width_mult: 0.25}\n")
                .find("key 'model.width': is the old name of model.width_mult: give one of them"),
            std::string::npos);
}

// The warning for an old key name goes to the user's files, not to a
// checkpoint's embedded config (an older version wrote it; nothing to fix).
TEST(Config, OldKeyNamesWarnInAUsersFileOnly) {
  auto sink = std::make_shared<spdlog::sinks::ringbuffer_sink_mt>(16);
  auto previous = spdlog::default_logger();
  spdlog::set_default_logger(std::make_shared<spdlog::logger>("capture", sink));
  const auto from_file = parse_config("model: {width: 0.5}\n", "old.yaml");
  const auto warned = sink->last_formatted();
  const auto embedded = parse_embedded_config("model: {width: 0.5}\n", "ckpt.pt (embedded config)");
  const auto after = sink->last_formatted();
  spdlog::set_default_logger(previous);
  EXPECT_EQ(from_file.model.width_mult, 0.5);
  EXPECT_EQ(embedded.model.width_mult, 0.5);
  ASSERT_EQ(warned.size(), 1u);
  EXPECT_NE(warned[0].find("old.yaml: key 'model.width' is deprecated: call it model.width_mult"), std::string::npos)
      << warned[0];
  EXPECT_EQ(after.size(), 1u);  // nothing more
}

// Enumerated options read, write and complain from one name table.
TEST(Config, EnumeratedOptionsUseTheirNameTables) {
  const auto c = parse_config("model: {align: crop, rotation: quaternion}\nloss: {smoothness: edge_aware, padding: border}\n",
                              "t.yaml");
  EXPECT_EQ(c.model.align, models::Align::Crop);
  EXPECT_EQ(c.model.rotation, geometry::RotationMode::Quaternion);
  EXPECT_EQ(c.loss_options().smoothness, losses::Smoothness::EdgeAwareFirstOrder);
  EXPECT_EQ(c.loss_options().padding, geometry::Padding::Border);
  const auto back = parse_config(to_yaml(c), "resolved.yaml");
  EXPECT_EQ(back.model.align, models::Align::Crop);
  EXPECT_EQ(back.model.rotation, geometry::RotationMode::Quaternion);
  EXPECT_EQ(to_yaml(back), to_yaml(c));
  EXPECT_NE(error_of("loss: {smoothness: first_order}\n")
                .find("key 'loss.smoothness': expected second_order or edge_aware, got first_order"),
            std::string::npos);
  EXPECT_NE(error_of("model: {align: pad}\n").find("key 'model.align': expected resize or crop, got pad"),
            std::string::npos);
  EXPECT_NE(error_of("", {"loss.padding=reflect"}).find("key 'loss.padding': expected zeros or border, got reflect"),
            std::string::npos);
  EXPECT_NE(error_of("model: {rotation: axis_angle}\n").find("expected euler or quaternion, got axis_angle"),
            std::string::npos);
  EXPECT_EQ(parse_config("model: {pose_input: differences}\n", "t.yaml").posexpnet_options().input,
            models::PoseInput::Differences);
  EXPECT_EQ(c.posexpnet_options().input, models::PoseInput::Frames);  // the paper's by default
  EXPECT_EQ(parse_config("model: {pose_input: cost_volume}\n", "t.yaml").posexpnet_options().input,
            models::PoseInput::CostVolume);
  EXPECT_EQ(c.posexpnet_options().cost_radius, models::kCostRadiusX);
  EXPECT_EQ(parse_config("model: {pose_input: cost_volume, cost_radius: 8}\n", "t.yaml").posexpnet_options().cost_radius,
            8);
  EXPECT_NE(error_of("model: {cost_radius: 0}\n").find("key 'model.cost_radius'"), std::string::npos);
  EXPECT_NE(error_of("model: {cost_radius: 17}\n").find("expected 1..16"), std::string::npos);
  EXPECT_NE(error_of("model: {pose_input: flow}\n")
                .find("key 'model.pose_input': expected frames, differences or cost_volume, got flow"),
            std::string::npos);
  EXPECT_EQ(c.posexpnet_options().motion, models::PoseMotion::Free);  // the paper's by default
  EXPECT_EQ(parse_config("model: {pose_motion: vehicle_constant_speed}\n", "t.yaml").posexpnet_options().motion,
            models::PoseMotion::VehicleConstantSpeed);
  EXPECT_EQ(parse_config("model: {pose_motion: vehicle_constant_turn}\n", "t.yaml").posexpnet_options().motion,
            models::PoseMotion::VehicleConstantTurn);
  EXPECT_NE(error_of("model: {pose_motion: vehicle, rotation: quaternion}\n")
                .find("key 'model.pose_motion'"),
            std::string::npos);
  EXPECT_NE(error_of("model: {pose_motion: car}\n")
                .find("key 'model.pose_motion': expected free, vehicle, vehicle_constant_speed or vehicle_constant_turn, got car"),
            std::string::npos);
  const auto d = parse_config("optim: {schedule: cosine}\ndata: {on_bad_sample: skip}\n"
                              "train: {dist_backend: gloo, oracle: depth}\n", "t.yaml");
  EXPECT_EQ(d.optim.schedule, Schedule::Cosine);
  EXPECT_EQ(d.data.on_bad_sample, BadSample::Skip);
  EXPECT_EQ(d.train.dist_backend, DistBackend::Gloo);
  EXPECT_EQ(d.train.oracle, Oracle::Depth);
  EXPECT_EQ(to_yaml(parse_config(to_yaml(d), "resolved.yaml")), to_yaml(d));
  EXPECT_NE(error_of("optim: {schedule: linear}\n").find("key 'optim.schedule': expected constant, step or cosine"),
            std::string::npos);
  EXPECT_NE(error_of("train: {oracle: flow}\n").find("key 'train.oracle': expected none, pose, depth or both, got flow"),
            std::string::npos);
  EXPECT_NE(error_of("train: {dist_backend: mpi}\n").find("expected auto, gloo or nccl, got mpi"), std::string::npos);
  EXPECT_NE(error_of("data: {on_bad_sample: ignore}\n").find("expected fail or skip, got ignore"), std::string::npos);
}

TEST(Config, ResolvedYamlRoundTrips) {
  auto c = load_config(configs() + "kitti_depth.yaml", {"optim.lr=3.3e-5", "loss.ssim_weight=0.85"});
  const auto yaml = to_yaml(c);
  const auto back = parse_config(yaml, "resolved.yaml");
  EXPECT_EQ(to_yaml(back), yaml);
  EXPECT_DOUBLE_EQ(back.optim.lr, 3.3e-5);
  EXPECT_NE(yaml.find("lr: 3.3e-05"), std::string::npos) << yaml;
}

}  // namespace
}  // namespace sfm
