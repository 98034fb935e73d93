// sfmlearner eval-depth / eval-pose: the paper's Table 1 and Table 3 protocols.
#include "sfmlearner/core/text_io.h"
#include "sfmlearner/eval/eval_tools.h"
#include "sfmlearner/eval/make3d.h"
#include "sfmlearner/eval/report.h"
#include "tools/commands.h"

namespace sfm::tools {

void add_eval_depth_command(CLI::App& app) {
  auto o = std::make_shared<eval::EvalDepthOptions>();
  auto gt = std::make_shared<std::string>("vel-depth");
  auto clamp = std::make_shared<std::string>("scale-then-clamp");
  auto* cmd = app.add_subcommand("eval-depth", "Depth on the Eigen split (Table 1): velodyne ground truth, crop, "
                                               "median scaling, seven metrics");
  cmd->add_option("--kitti-dir", o->kitti_dir, "KITTI raw root (date folders)")->required();
  cmd->add_option("--test-files", o->test_files, "Test list, e.g. splits/eigen/test_files.txt")->required();
  add_model_options(cmd, o->model, "depth.pt",
                    cmd->add_option("--predictions", o->predictions,
                                    "Or an [N,H,W] float32 .npy of depths, one per test line"));
  cmd->add_option("--max-depth", o->protocol.max_depth, "Depth cap: 80 (upper half of Table 1) or 50")->capture_default_str();
  cmd->add_option("--min-depth", o->protocol.min_depth, "Minimum valid depth")->capture_default_str();
  cmd->add_option("--gt", *gt, "Ground-truth depth: vel-depth (velodyne x, the reference; default) or cam-z (the port)")
      ->capture_default_str()
      ->check(CLI::IsMember({"vel-depth", "cam-z"}));
  cmd->add_option("--clamp", *clamp, "scale-then-clamp (PROTOCOLS.md, the port; default) or clamp-then-scale (TF reference)")
      ->capture_default_str()
      ->check(CLI::IsMember({"scale-then-clamp", "clamp-then-scale"}));
  cmd->add_option("--train-files", o->train_files, "Also score the 'train set mean' baseline over this list");
  cmd->add_flag("--skip-missing", o->skip_missing, "Evaluate the present images when some of the list are missing");
  cmd->add_option("--out", o->out_dir, "Write predictions.npy, per_image.csv, summary.md and summary.tex here");
  cmd->add_flag("--post-process", o->post_process,
                "Also predict the mirrored image and blend the two disparities (Godard et al.'s post-processing, "
                "the 'pp' rows of later papers; not the SfMLearner paper's protocol)");
  cmd->add_flag("--pictures", o->pictures,
                "Also write OUT/pictures/LLLL_<image>.png (LLLL: its line in the test list): the image over our depth (median-scaled) over the ground "
                "truth, inverse depth in one colour scale (bright: 3 m or nearer; black: far or no ground truth)");
  cmd->add_option("--name", o->name, "Row name in the table")->capture_default_str();
  cmd->callback([o, gt, clamp] {
    o->protocol.gt = *gt == "cam-z" ? kitti::GtDepth::CameraZ : kitti::GtDepth::VeloX;
    o->protocol.clamp_before_scale = *clamp == "clamp-then-scale";
    const auto r = eval::run_eval_depth(*o);
    std::printf("%lld images%s\n%s", static_cast<long long>(r.images),
                r.missing ? (" (" + std::to_string(r.missing) + " missing, skipped)").c_str() : "",
                r.table_markdown.c_str());
  });
}

void add_eval_pose_command(CLI::App& app) {
  auto o = std::make_shared<eval::EvalPoseOptions>();
  auto* cmd = app.add_subcommand("eval-pose", "Pose on KITTI odometry (Table 3): snippet ATE with scale alignment, "
                                              "mean-odometry baseline, chained-trajectory KITTI errors");
  cmd->add_option("--odometry-dir", o->odometry_dir, "Folder holding sequences/NN/ and poses/NN.txt")->required();
  cmd->add_option("--sequence", o->sequence, "Sequence")->capture_default_str();
  add_model_options(cmd, o->model, "pose.pt (taking --seq-length frames)",
                    cmd->add_option("--predictions", o->predictions,
                                    "Or a folder of TUM snippet files (000000.txt, ...)"));
  cmd->add_option("--seq-length", o->seq_length, "Frames per snippet")->capture_default_str();
  cmd->add_option("--write-gt-snippets", o->write_gt_snippets, "Write the ground-truth snippets (TUM format) here");
  cmd->add_option("--out", o->out_dir,
                  "Write per_snippet.csv, pred_snippets/, trajectories, summary.md and summary.json here");
  cmd->add_option("--name", o->name, "Row name in the table")->capture_default_str();
  cmd->add_option("--refine-steps", o->refine.steps,
                  "Refine each snippet's motion by direct photometric alignment with the predicted depth: Adam "
                  "iterations per pyramid level (0: the pose network's motion as it is)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--refine-levels", o->refine.levels, "Pyramid levels of the alignment, coarse to fine")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--refine-lr", o->refine.lr, "Adam's step size in the alignment")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option_function<std::string>(
         "--refine-motion",
         [o](const std::string& m) {
           o->refine.motion = m == "rotation"  ? losses::AlignMotion::rotation
                              : m == "vehicle" ? losses::AlignMotion::vehicle
                                               : losses::AlignMotion::full;
         },
         "What the alignment may change: full (6 degrees of freedom), rotation (the translation kept), vehicle (a "
         "car's camera: each source's rotation, and its position on the optical axis turned half-way by it, the "
         "snippet at one speed)")
      ->check(CLI::IsMember({"full", "rotation", "vehicle"}))
      ->default_str("full");
  cmd->add_option("--depth-model", o->depth_model,
                  "Depth network for --refine-steps: depth.pt or a checkpoint (default: the --checkpoint's DispNet; "
                  "needed with --model)");
  cmd->callback([o] {
    const auto r = eval::run_eval_pose(*o);
    if (o->model.empty() && o->predictions.empty()) {
      std::printf("wrote %lld ground-truth snippets to %s\n", static_cast<long long>(r.snippets),
                  o->write_gt_snippets.c_str());
      return;
    }
    std::printf("%s", r.table_markdown.c_str());
  });
}

void add_eval_make3d_command(CLI::App& app) {
  auto o = std::make_shared<eval::EvalMake3dOptions>();
  auto* cmd = app.add_subcommand("eval-make3d", "Depth on Make3D (Table 2): central crop, laser depth < 70 m, "
                                                "median scaling, four metrics");
  cmd->add_option("--make3d-dir", o->make3d_dir, "Folder holding Test134/img-*.jpg and Gridlaserdata/depth_sph_corr-*.mat")
      ->required();
  add_model_options(cmd, o->model, "depth.pt",
                    cmd->add_option("--predictions", o->predictions,
                                    "Or an [N,H,W] float32 .npy of depths for the cropped images, sorted by image name"));
  cmd->add_option("--max-depth", o->max_depth, "Errors only where the laser depth is below this")->capture_default_str();
  cmd->add_option("--out", o->out_dir, "Write per_image.csv, summary.md and summary.json here");
  cmd->add_option("--name", o->name, "Row name in the table")->capture_default_str();
  cmd->callback([o] {
    const auto r = eval::run_eval_make3d(*o);
    std::printf("%lld images\n%s", static_cast<long long>(r.images), r.table_markdown.c_str());
  });
}

void add_report_command(CLI::App& app) {
  struct Args {
    std::vector<std::string> files;
    std::string out, latex;
  };
  auto a = std::make_shared<Args>();
  auto* cmd = app.add_subcommand("report", "Tables 1, 2 and 3 in the paper's layout from eval summaries, with the "
                                           "paper's published rows alongside (marked published)");
  cmd->add_option("summaries", a->files, "summary.json files written by eval-depth, eval-make3d and eval-pose --out")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--out", a->out, "Also write the Markdown here");
  cmd->add_option("--latex", a->latex, "Also write the LaTeX rows here");
  cmd->callback([a] {
    const auto r = make_report(a->files);
    std::printf("%s", r.markdown.c_str());
    if (!a->out.empty()) write_file_atomic(a->out, r.markdown);
    if (!a->latex.empty()) write_file_atomic(a->latex, r.latex);
  });
}

}  // namespace sfm::tools
