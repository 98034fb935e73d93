#include "sfmlearner/core/config.h"

#include <spdlog/spdlog.h>
#include <yaml-cpp/yaml.h>

#include <charconv>
#include <functional>
#include <map>
#include <regex>
#include <set>
#include <sstream>

#include "sfmlearner/core/error.h"
#include "sfmlearner/core/names.h"
#include "sfmlearner/core/text_io.h"

namespace sfm {

namespace {

// Keys that were renamed: (section, old name, new name). The old name is still
// read, with a warning; a --set of either name replaces both.
struct RenamedKey {
  const char* section;
  const char* old_name;
  const char* new_name;
};
constexpr RenamedKey kRenamedKeys[] = {{"model", "width", "width_mult"}, {"model", "pose_width", "pose_width_mult"}};

// The one table of keys: both the reader and the writer walk it, so the saved
// config always lists exactly the keys the reader accepts.
template <class Visitor>
void visit(Config& c, Visitor& v) {
  v.section("data", [&] {
    v.field("root", c.data.root);
    v.field("seq_length", c.data.seq_length);
    v.field("height", c.data.height);
    v.field("width", c.data.width);
    v.field("num_workers", c.data.num_workers);
    v.field("prefetch", c.data.prefetch);
    v.field("random_scale_crop", c.data.random_scale_crop);
    v.field("flip", c.data.flip);
    v.field("color_jitter", c.data.color_jitter);
    v.field("time_reverse", c.data.time_reverse);
    v.field("rotation_aug", c.data.rotation_aug);
    v.choice("on_bad_sample", c.data.on_bad_sample, kBadSampleNames);
  });
  v.section("model", [&] {
    v.field("width_mult", c.model.width_mult);
    v.field("pose_width_mult", c.model.pose_width_mult);
    // data.width is pixels; the channel multipliers had the same name before (kRenamedKeys).
    v.renamed("width", "width_mult", c.model.width_mult);
    v.renamed("pose_width", "pose_width_mult", c.model.pose_width_mult);
    v.field("batch_norm", c.model.batch_norm);
    v.field("pose_batch_norm", c.model.pose_batch_norm);
    v.choice("pose_input", c.model.pose_input, kPoseInputNames);
    v.field("cost_radius", c.model.cost_radius);
    v.choice("pose_motion", c.model.pose_motion, kPoseMotionNames);
    v.field("disp_init", c.model.disp_init);
    v.field("pose_init_speed", c.model.pose_init_speed);
    v.choice("align", c.model.align, kAlignNames);
    v.choice("decoder_activation", c.model.decoder_activation, kActivationNames);
    v.choice("disp_output", c.model.disp_output, kDispOutputNames);
    v.choice("decoder_padding", c.model.decoder_padding, kConvPaddingNames);
    v.field("explainability", c.model.explainability);
    v.choice("rotation", c.model.rotation, kRotationNames);
  });
  v.section("loss", [&] {
    v.field("num_scales", c.loss.num_scales);
    v.field("smooth_weight", c.loss.smooth_weight);
    v.field("exp_weight", c.loss.exp_weight);
    v.field("ssim_weight", c.loss.ssim_weight);
    v.field("min_reprojection", c.loss.min_reprojection);
    v.field("automask", c.loss.automask);
    v.field("automask_from_step", c.loss.automask_from_step);
    v.choice("smoothness", c.loss.smoothness, kSmoothnessNames);
    v.field("smooth_on_depth", c.loss.smooth_on_depth);
    v.field("full_res_warp", c.loss.full_res_warp);
    v.field("validity_mask", c.loss.validity_mask);
    v.field("valid_pixel_mean", c.loss.valid_pixel_mean);
    v.field("shared_validity", c.loss.shared_validity);
    v.field("disp_norm", c.loss.disp_norm);
    v.choice("padding", c.loss.padding, kPaddingNames);
  });
  v.section("optim", [&] {
    v.field("batch_size", c.optim.batch_size);
    v.field("lr", c.optim.lr);
    v.field("beta1", c.optim.beta1);
    v.field("beta2", c.optim.beta2);
    v.field("weight_decay", c.optim.weight_decay);
    v.choice("optimizer", c.optim.optimizer, kOptimizerNames);
    v.choice("schedule", c.optim.schedule, kScheduleNames);
    v.field("step_size", c.optim.step_size);
    v.field("gamma", c.optim.gamma);
    v.field("warmup_steps", c.optim.warmup_steps);
    v.field("ema_decay", c.optim.ema_decay);
    v.field("average_from", c.optim.average_from);
  });
  v.section("train", [&] {
    v.field("steps", c.train.steps);
    v.field("max_seconds", c.train.max_seconds);
    v.field("seed", c.train.seed);
    v.field("device", c.train.device);
    v.field("out_dir", c.train.out_dir);
    v.field("init_checkpoint", c.train.init_checkpoint);
    v.choice("init_networks", c.train.init_networks, kInitNetworksNames);
    v.field("freeze_depth", c.train.freeze_depth);
    v.field("freeze_pose_from_step", c.train.freeze_pose_from_step);
    v.field("depth_from_step", c.train.depth_from_step);
    v.choice("oracle", c.train.oracle, kOracleNames);
    v.field("oracle_scale", c.train.oracle_scale);
    v.field("log_every", c.train.log_every);
    v.field("image_every", c.train.image_every);
    v.field("val_every", c.train.val_every);
    v.field("val_batches", c.train.val_batches);
    v.field("checkpoint_every", c.train.checkpoint_every);
    v.field("keep_last", c.train.keep_last);
    v.field("threads", c.train.threads);
    v.choice("dist_backend", c.train.dist_backend, kDistBackendNames);
    v.field("dist_timeout_s", c.train.dist_timeout_s);
  });
  v.section("eval", [&] {
    v.field("every", c.eval.every);
    v.field("kitti_dir", c.eval.kitti_dir);
    v.field("test_files", c.eval.test_files);
    v.field("train_files", c.eval.train_files);
    v.field("odometry_dir", c.eval.odometry_dir);
    v.field("sequence", c.eval.sequence);
    v.field("training_weights", c.eval.training_weights);
  });
}

template <class T>
const char* type_name() {
  if constexpr (std::is_same_v<T, bool>) return "true or false";
  else if constexpr (std::is_integral_v<T>) return "an integer";
  else if constexpr (std::is_floating_point_v<T>) return "a number";
  else return "a string";
}

class Reader {
 public:
  Reader(YAML::Node root, std::string origin) : node_(std::move(root)), origin_(std::move(origin)) {
    if (!node_.IsMap()) throw Error(origin_ + ": expected a mapping of sections (data, model, loss, optim, train, eval)");
  }

  void section(const std::string& name, const std::function<void()>& body) {
    seen_top_.insert(name);
    YAML::Node parent = node_;
    YAML::Node sec = parent[name];
    if (sec && !sec.IsNull() && !sec.IsMap()) fail_key(name, "expected a mapping");
    prefix_ = name;
    // Node::reset rebinds; operator= would overwrite the node's content.
    if (sec && sec.IsMap()) {
      node_.reset(sec);
      seen_.clear();
      body();
      for (const auto& kv : sec) {
        const auto key = kv.first.as<std::string>();
        if (!seen_.count(key)) fail_key(name + "." + key, "unknown key");
      }
    }
    node_.reset(parent);
    prefix_.clear();
  }

  template <class T>
  void field(const std::string& name, T& value) {
    seen_.insert(name);
    const YAML::Node n = node_[name];
    if (!n) return;
    const std::string key = prefix_ + "." + name;
    if (!n.IsScalar()) fail_key(key, std::string("expected ") + type_name<T>());
    try {
      if constexpr (std::is_same_v<T, std::string>) {
        value = n.as<std::string>();
      } else if constexpr (std::is_unsigned_v<T>) {
        const auto s = n.as<std::string>();
        if (!s.empty() && s[0] == '-') throw YAML::BadConversion(n.Mark());
        value = n.as<T>();
      } else {
        value = n.as<T>();
      }
    } catch (const YAML::BadConversion&) {
      fail_key(key, std::string("expected ") + type_name<T>() + ", got '" + n.as<std::string>() + "'");
    }
  }

  // An enumerated option: one of the table's names.
  template <class E, size_t N>
  void choice(const std::string& name, E& value, const NameTable<E, N>& table) {
    std::string text = name_of(value, table);
    field(name, text);
    const auto v = value_of(text, table);
    if (!v) fail_key(prefix_ + "." + name, "expected " + names_listed(table) + ", got " + text);
    value = *v;
  }

  // A key's old name: read with a warning; both names at once are an error.
  template <class T>
  void renamed(const std::string& old_name, const std::string& new_name, T& value) {
    if (!node_[old_name]) {
      seen_.insert(old_name);
      return;
    }
    if (node_[new_name]) {
      fail_key(prefix_ + "." + old_name, "is the old name of " + prefix_ + "." + new_name + ": give one of them");
    }
    field(old_name, value);
    if (warn_deprecated_) {
      spdlog::warn("{}: key '{}.{}' is deprecated: call it {}.{}", origin_, prefix_, old_name, prefix_, new_name);
    }
  }

  void finish() {
    for (const auto& kv : node_) {
      const auto key = kv.first.as<std::string>();
      if (!seen_top_.count(key)) fail_key(key, "unknown section (expected data, model, loss, optim, train, eval)");
    }
  }

  bool warn_deprecated_ = true;  // false for a checkpoint's embedded config

 private:
  [[noreturn]] void fail_key(const std::string& key, const std::string& what) {
    throw Error(origin_ + ": key '" + key + "': " + what);
  }
  YAML::Node node_;
  std::string origin_;
  std::string prefix_;
  std::set<std::string> seen_, seen_top_;
};

class Writer {
 public:
  void section(const std::string& name, const std::function<void()>& body) {
    out_ << YAML::Key << name << YAML::Value << YAML::BeginMap;
    body();
    out_ << YAML::EndMap;
  }
  template <class T>
  void field(const std::string& name, T& value) {
    if constexpr (std::is_floating_point_v<T>) {
      char buf[32];  // shortest text that reads back to the same double
      const auto r = std::to_chars(buf, buf + sizeof(buf), static_cast<double>(value));
      out_ << YAML::Key << name << YAML::Value << std::string(buf, r.ptr);
    } else {
      out_ << YAML::Key << name << YAML::Value << value;
    }
  }
  template <class E, size_t N>
  void choice(const std::string& name, E& value, const NameTable<E, N>& table) {
    out_ << YAML::Key << name << YAML::Value << name_of(value, table);
  }
  template <class T>
  void renamed(const std::string&, const std::string&, T&) {}  // written under the new name only
  YAML::Emitter& out() { return out_; }

 private:
  YAML::Emitter out_;
};

void apply_override(YAML::Node& root, const std::string& origin, const std::string& assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0) {
    throw Error(origin + ": override '" + assignment + "': expected key.path=value");
  }
  const std::string path = assignment.substr(0, eq);
  YAML::Node value;
  try {
    value = YAML::Load(assignment.substr(eq + 1));
  } catch (const YAML::Exception& e) {
    throw Error(origin + ": override of " + path + ": cannot parse value: " + e.msg);
  }
  std::vector<std::string> parts;
  std::stringstream ss(path);
  std::string part;
  while (std::getline(ss, part, '.')) parts.push_back(part);
  if (parts.size() != 2 || parts[0].empty() || parts[1].empty()) {
    throw Error(origin + ": override of " + path + ": expected section.key (for example optim.lr)");
  }
  if (!root[parts[0]] || root[parts[0]].IsNull()) root[parts[0]] = YAML::Node(YAML::NodeType::Map);
  for (const auto& r : kRenamedKeys) {
    // Either name: the override replaces the key under both names (it is set
    // under the new one), so a file's old name and a --set's new one, or the
    // other way round, do not count as giving the key twice.
    if (parts[0] != r.section || (parts[1] != r.old_name && parts[1] != r.new_name)) continue;
    root[parts[0]].remove(r.old_name);
    parts[1] = r.new_name;
  }
  root[parts[0]][parts[1]] = value;
}

template <class T>
void require(bool ok, const std::string& origin, const std::string& key, const T& value, const std::string& what) {
  if (!ok) {
    std::ostringstream s;
    s << std::boolalpha << origin << ": key '" << key << "': " << what << ", got " << value;
    throw Error(s.str());
  }
}

}  // namespace

void Config::validate(const std::string& o) const {
  require(data.seq_length >= 3 && data.seq_length % 2 == 1, o, "data.seq_length", data.seq_length, "expected an odd number >= 3");
  require(loss.num_scales >= 1 && loss.num_scales <= 4, o, "loss.num_scales", loss.num_scales, "expected 1..4");
  const int64_t stride = int64_t{1} << (loss.num_scales - 1);
  require(data.height >= 32 && data.height % stride == 0, o, "data.height", data.height,
          "expected >= 32 and divisible by 2^(num_scales-1) = " + std::to_string(stride));
  require(data.width >= 32 && data.width % stride == 0, o, "data.width", data.width,
          "expected >= 32 and divisible by 2^(num_scales-1) = " + std::to_string(stride));
  require(data.num_workers >= 0 && data.num_workers <= 64, o, "data.num_workers", data.num_workers, "expected 0..64");
  require(data.prefetch >= 1, o, "data.prefetch", data.prefetch, "expected >= 1");
  require(data.rotation_aug >= 0 && data.rotation_aug <= 0.3, o, "data.rotation_aug", data.rotation_aug,
          "expected 0..0.3 radians");
  require(model.width_mult > 0 && model.width_mult <= 4, o, "model.width_mult", model.width_mult,
          "expected a multiplier in (0, 4]");
  require(model.pose_width_mult >= 0 && model.pose_width_mult <= 4, o, "model.pose_width_mult", model.pose_width_mult,
          "expected 0 (model.width_mult) or a multiplier in (0, 4]");
  require(model.disp_init == 0 || (model.disp_init > 0.01 && model.disp_init < 10.01), o, "model.disp_init",
          model.disp_init, "expected 0 (the reference's zero bias) or a disparity in (0.01, 10.01)");
  require(model.cost_radius >= 1 && model.cost_radius <= 16, o, "model.cost_radius", model.cost_radius,
          "expected 1..16 (half-resolution pixels)");
  require(model.pose_init_speed >= 0 && model.pose_init_speed <= 1, o, "model.pose_init_speed", model.pose_init_speed,
          "expected 0 (the reference's zero biases) or a forward motion per frame in (0, 1] network units");
  require(loss.smooth_weight >= 0, o, "loss.smooth_weight", loss.smooth_weight, "expected >= 0");
  require(loss.exp_weight >= 0, o, "loss.exp_weight", loss.exp_weight, "expected >= 0");
  require(loss.ssim_weight >= 0 && loss.ssim_weight <= 1, o, "loss.ssim_weight", loss.ssim_weight, "expected 0..1");
  require(loss.disp_norm >= 0 && loss.disp_norm <= 10, o, "loss.disp_norm", loss.disp_norm,
          "expected 0 (off) or the mean disparity to warp with, in (0, 10]");
  require(loss.automask_from_step >= 0, o, "loss.automask_from_step", loss.automask_from_step, "expected >= 0");
  require(loss.automask_from_step == 0 || loss.automask, o, "loss.automask_from_step", loss.automask_from_step,
          "expected loss.automask: true (it says when automasking starts)");
  require(!loss.valid_pixel_mean || loss.validity_mask, o, "loss.valid_pixel_mean", loss.valid_pixel_mean,
          "expected loss.validity_mask: true (it averages over the pixels the validity mask keeps)");
  require(!loss.shared_validity || loss.validity_mask, o, "loss.shared_validity", loss.shared_validity,
          "expected loss.validity_mask: true (it shares the sources' validity masks)");
  // With the minimum over sources a pixel some source sees is that source's
  // to explain; a shared mask would drop it from every source instead.
  require(!loss.shared_validity || !loss.min_reprojection, o, "loss.shared_validity", loss.shared_validity,
          "expected loss.min_reprojection: false (it is for the sum over sources)");
  require(optim.batch_size >= 1, o, "optim.batch_size", optim.batch_size, "expected >= 1");
  require(optim.lr > 0 && optim.lr < 1, o, "optim.lr", optim.lr, "expected a learning rate in (0, 1)");
  require(optim.beta1 >= 0 && optim.beta1 < 1, o, "optim.beta1", optim.beta1, "expected [0, 1)");
  require(optim.beta2 >= 0 && optim.beta2 < 1, o, "optim.beta2", optim.beta2, "expected [0, 1)");
  require(optim.weight_decay >= 0, o, "optim.weight_decay", optim.weight_decay, "expected >= 0");
  require(optim.step_size >= 1, o, "optim.step_size", optim.step_size, "expected >= 1");
  require(optim.warmup_steps >= 0, o, "optim.warmup_steps", optim.warmup_steps, "expected >= 0");
  require(optim.gamma > 0 && optim.gamma <= 1, o, "optim.gamma", optim.gamma, "expected (0, 1]");
  require(optim.ema_decay >= 0 && optim.ema_decay < 1, o, "optim.ema_decay", optim.ema_decay,
          "expected 0 (no weight averaging) or a decay in (0, 1), such as 0.99");
  require(train.steps >= 1, o, "train.steps", train.steps, "expected >= 1");
  require(optim.average_from >= 0 && optim.average_from <= train.steps, o, "optim.average_from",
          optim.average_from,
          "expected 0 (off) or a step in [1, train.steps (" + std::to_string(train.steps) + ")]");
  require(train.max_seconds >= 0, o, "train.max_seconds", train.max_seconds, "expected >= 0 (0: no time budget)");
  require(std::regex_match(train.device, std::regex("auto|cpu|cuda(:[0-9]+)?")), o, "train.device", train.device,
          "expected auto, cpu, cuda or cuda:N");
  require(!train.out_dir.empty(), o, "train.out_dir", "''", "expected a folder");
  require(train.log_every >= 1, o, "train.log_every", train.log_every, "expected >= 1");
  require(train.image_every >= 0, o, "train.image_every", train.image_every, "expected >= 0");
  require(train.val_every >= 0, o, "train.val_every", train.val_every, "expected >= 0");
  require(train.val_batches >= 0, o, "train.val_batches", train.val_batches, "expected >= 0");
  require(train.checkpoint_every >= 1, o, "train.checkpoint_every", train.checkpoint_every, "expected >= 1");
  require(train.keep_last >= 1, o, "train.keep_last", train.keep_last, "expected >= 1");
  require(train.threads >= 0, o, "train.threads", train.threads, "expected >= 0");
  require(train.dist_timeout_s > 0, o, "train.dist_timeout_s", train.dist_timeout_s, "expected > 0");
  require(train.depth_from_step >= 0, o, "train.depth_from_step", train.depth_from_step,
          "expected >= 0 (0: from the first step)");
  require(train.freeze_pose_from_step >= 0, o, "train.freeze_pose_from_step", train.freeze_pose_from_step,
          "expected >= 0 (0: never)");
  require((train.oracle != Oracle::Pose && train.oracle != Oracle::Both) ||
              model.rotation == geometry::RotationMode::Euler,
          o, "train.oracle", train.oracle == Oracle::Both ? "both" : "pose",
          "expected model.rotation: euler (the true motion is given as Euler angles)");
  require(model.pose_motion == models::PoseMotion::Free || model.rotation == geometry::RotationMode::Euler, o,
          "model.pose_motion", name_of(model.pose_motion, kPoseMotionNames),
          "expected model.rotation: euler (the arc is turned by half the Euler angles)");
  require(train.oracle_scale > 0, o, "train.oracle_scale", train.oracle_scale, "expected > 0");
  require(eval.every >= 0, o, "eval.every", eval.every, "expected >= 0");
  if (eval.every > 0) {
    require(eval.every % train.log_every == 0, o, "eval.every", eval.every,
            "expected a multiple of train.log_every (" + std::to_string(train.log_every) + ")");
    require(!eval.test_files.empty() || !eval.odometry_dir.empty(), o, "eval.every", eval.every,
            "expected eval.test_files (depth) or eval.odometry_dir (pose) to evaluate");
  }
  require(!eval.training_weights || optim.ema_decay > 0 || optim.average_from > 0, o, "eval.training_weights",
          "true",
          "expected optim.ema_decay > 0 or optim.average_from > 0 (without an average the curve already scores the "
          "training weights)");
  require(eval.test_files.empty() || !eval.kitti_dir.empty(), o, "eval.kitti_dir", "''",
          "expected the KITTI raw root of eval.test_files");
  require(eval.train_files.empty() || !eval.test_files.empty(), o, "eval.train_files", eval.train_files,
          "expected eval.test_files too (the baseline is scored on them)");
}

models::DispNetOptions Config::dispnet_options() const {
  models::DispNetOptions o;
  o.width = model.width_mult;
  o.initial_disparity = model.disp_init;
  o.batch_norm = model.batch_norm;
  o.align = model.align;
  o.decoder_activation = model.decoder_activation;
  o.disp_output = model.disp_output;
  o.decoder_padding = model.decoder_padding;
  return o;
}

models::PoseExpNetOptions Config::posexpnet_options() const {
  models::PoseExpNetOptions o;
  o.num_sources = num_sources();
  o.explainability = uses_explainability();
  o.width = model.pose_width_mult > 0 ? model.pose_width_mult : model.width_mult;
  o.batch_norm = model.batch_norm || model.pose_batch_norm;
  o.align = model.align;
  o.input = model.pose_input;
  o.cost_radius = model.cost_radius;
  o.motion = model.pose_motion;
  o.initial_speed = model.pose_init_speed;
  return o;
}

losses::LossOptions Config::loss_options() const { return loss; }

namespace {

// yaml-cpp keeps the first of two equal keys and drops the other silently
// (and an unknown key in the dropped copy would go unnoticed): refuse them,
// and keys that are not plain names.
void check_keys(const YAML::Node& node, const std::string& origin, int depth) {
  if (depth > 32) throw Error(origin + ":" + std::to_string(node.Mark().line + 1) + ": nested too deeply for a config");
  if (node.IsSequence()) {
    for (const auto& item : node) check_keys(item, origin, depth + 1);
  } else if (node.IsMap()) {
    std::map<std::string, int> lines;
    for (const auto& kv : node) {
      const int line = kv.first.Mark().line + 1;
      if (!kv.first.IsScalar()) throw Error(origin + ":" + std::to_string(line) + ": expected a plain key name");
      const auto key = kv.first.Scalar();
      if (lines.count(key)) {
        throw Error(origin + ":" + std::to_string(line) + ": key '" + key + "' appears twice (first on line " +
                    std::to_string(lines[key]) + ")");
      }
      lines[key] = line;
      check_keys(kv.second, origin, depth + 1);
    }
  }
}

}  // namespace

namespace {

Config parse(const std::string& yaml, const std::string& origin, const std::vector<std::string>& overrides,
             bool warn_deprecated) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml);
  } catch (const YAML::Exception& e) {
    throw Error(origin + ":" + std::to_string(e.mark.line + 1) + ": invalid YAML: " + e.msg);
  }
  if (root.IsNull()) root = YAML::Node(YAML::NodeType::Map);
  check_keys(root, origin, 0);
  for (const auto& o : overrides) apply_override(root, origin, o);
  Config c;
  Reader reader(root, origin);
  reader.warn_deprecated_ = warn_deprecated;
  visit(c, reader);
  reader.finish();
  c.validate(origin);
  return c;
}

}  // namespace

Config parse_config(const std::string& yaml, const std::string& origin, const std::vector<std::string>& overrides) {
  return parse(yaml, origin, overrides, /*warn_deprecated=*/true);
}

Config parse_embedded_config(const std::string& yaml, const std::string& origin) {
  return parse(yaml, origin, {}, /*warn_deprecated=*/false);
}

Config load_config(const std::string& path, const std::vector<std::string>& overrides) {
  return parse_config(read_text_file(path), path, overrides);
}

std::string to_yaml(const Config& config) {
  Config c = config;
  Writer w;
  w.out() << YAML::BeginMap;
  visit(c, w);
  w.out() << YAML::EndMap;
  return std::string(w.out().c_str()) + "\n";
}

std::optional<ModelDifference> dispnet_function_difference(const models::DispNetOptions& a,
                                                           const models::DispNetOptions& b) {
  std::optional<ModelDifference> d;
  auto check = [&](const char* key, auto member, const auto& names) {
    if (!d && a.*member != b.*member) d = ModelDifference{key, name_of(a.*member, names), name_of(b.*member, names)};
  };
  check("model.decoder_activation", &models::DispNetOptions::decoder_activation, kActivationNames);
  check("model.disp_output", &models::DispNetOptions::disp_output, kDispOutputNames);
  check("model.decoder_padding", &models::DispNetOptions::decoder_padding, kConvPaddingNames);
  return d;
}

}  // namespace sfm
