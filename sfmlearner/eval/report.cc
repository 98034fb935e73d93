#include "sfmlearner/eval/report.h"

#include <cstdio>
#include <map>
#include <nlohmann/json.hpp>

#include "sfmlearner/core/error.h"
#include "sfmlearner/core/text_io.h"
#include "sfmlearner/eval/published.h"

namespace sfm {

using nlohmann::json;

namespace {

struct Row {
  std::string method, data;
  std::vector<double> values;
  bool published;
};

// Table 1 of the paper (Eigen split), cap 80 m then cap 50 m.
const std::vector<Row> kDepth80 = {
    {"Train set mean", "K", {published::kTrainSetMeanKitti.begin(), published::kTrainSetMeanKitti.end()}, true},
    {"Eigen et al. Coarse (depth sup.)", "K", {0.214, 1.605, 6.563, 0.292, 0.673, 0.884, 0.957}, true},
    {"Eigen et al. Fine (depth sup.)", "K", {0.203, 1.548, 6.307, 0.282, 0.702, 0.890, 0.958}, true},
    {"Liu et al. (depth sup.)", "K", {0.202, 1.614, 6.523, 0.275, 0.678, 0.895, 0.965}, true},
    {"Godard et al. (pose sup.)", "K", {0.148, 1.344, 5.927, 0.247, 0.803, 0.922, 0.964}, true},
    {"Godard et al. (pose sup.)", "CS + K", {0.124, 1.076, 5.311, 0.219, 0.847, 0.942, 0.973}, true},
    {"SfMLearner (w/o explainability)", "K",
     {published::kSfmLearnerNoExpKitti.begin(), published::kSfmLearnerNoExpKitti.end()}, true},
    {"SfMLearner", "K", {published::kSfmLearnerKitti.begin(), published::kSfmLearnerKitti.end()}, true},
    {"SfMLearner", "CS", {0.267, 2.686, 7.580, 0.334, 0.577, 0.840, 0.937}, true},
    {"SfMLearner", "CS + K", {0.198, 1.836, 6.565, 0.275, 0.718, 0.901, 0.960}, true},
};
const std::vector<Row> kDepth50 = {
    {"Garg et al. (pose sup.)", "K", {0.169, 1.080, 5.104, 0.273, 0.740, 0.904, 0.962}, true},
    {"SfMLearner (w/o explainability)", "K", {0.208, 1.551, 5.452, 0.273, 0.695, 0.900, 0.964}, true},
    {"SfMLearner", "K", {0.201, 1.391, 5.181, 0.264, 0.696, 0.900, 0.966}, true},
    {"SfMLearner", "CS", {0.260, 2.232, 6.148, 0.321, 0.590, 0.852, 0.945}, true},
    {"SfMLearner", "CS + K", {0.190, 1.436, 4.975, 0.258, 0.735, 0.915, 0.968}, true},
};
// Table 2 (Make3D).
const std::vector<Row> kMake3d = {
    {"Train set mean (depth sup.)", "", {0.876, 13.98, 12.27, 0.307}, true},
    {"Karsch et al. (depth sup.)", "", {0.428, 5.079, 8.389, 0.149}, true},
    {"Liu et al. (depth sup.)", "", {0.475, 6.562, 10.05, 0.165}, true},
    {"Laina et al. (depth sup.)", "", {0.204, 1.840, 5.683, 0.084}, true},
    {"Godard et al. (pose sup.)", "", {0.544, 10.94, 11.76, 0.193}, true},
    {"SfMLearner", "", {0.383, 5.321, 10.47, 0.478}, true},
};
// Table 3 (ATE, mean and std): seq 09 then seq 10.
const std::vector<Row> kPose = {
    {"ORB-SLAM (full)", "", {0.014, 0.008, 0.012, 0.011}, true},
    {"ORB-SLAM (short)", "", {0.064, 0.141, 0.064, 0.130}, true},
    {"Mean Odom.", "", {published::kMeanOdometry.begin(), published::kMeanOdometry.end()}, true},
    {"SfMLearner", "", {published::kSfmLearnerPose.begin(), published::kSfmLearnerPose.end()}, true},
};

const char* kDepthKeys[] = {"abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3"};

std::string fmt(double v) {
  char b[32];
  std::snprintf(b, sizeof(b), "%.3f", v);
  return b;
}

std::string tag(const Row& r) { return r.published ? "published" : "measured"; }

void depth_table(const std::string& title, const std::vector<Row>& published, const std::vector<Row>& measured,
                 Report& rep) {
  rep.markdown += "\n### " + title + "\n\n| Method | Data | | abs_rel | sq_rel | rmse | rmse_log | d<1.25 | d<1.25^2 | "
                  "d<1.25^3 |\n|---|---|---|---|---|---|---|---|---|---|\n";
  rep.latex += "% " + title + "\nMethod & Data & & Abs Rel & Sq Rel & RMSE & RMSE log & $\\delta<1.25$ & "
               "$\\delta<1.25^2$ & $\\delta<1.25^3$ \\\\\n\\hline\n";
  for (const auto* rows : {&published, &measured}) {
    for (const auto& r : *rows) {
      std::string md = "| " + r.method + " | " + r.data + " | " + tag(r);
      std::string tex = r.method + " & " + r.data + " & " + tag(r);
      for (double v : r.values) md += " | " + fmt(v), tex += " & " + fmt(v);
      rep.markdown += md + " |\n";
      rep.latex += tex + " \\\\\n";
    }
  }
}

}  // namespace

Report make_report(const std::vector<std::string>& files) {
  if (files.empty()) throw Error("report: give one or more summary.json files (from eval-depth, eval-make3d, eval-pose)");
  std::vector<Row> d80, d50, make3d;
  std::map<std::string, std::vector<std::pair<std::string, std::pair<double, double>>>> pose;  // seq -> (name, ate)
  Report rep;
  for (const auto& f : files) {
    json j;
    try {
      j = json::parse(read_text_file(f));
      const std::string table = j.at("table").get<std::string>();
      const std::string name = j.value("name", std::string("ours"));
      if (table == "depth") {
        Row r{name, j.value("data", std::string("-")), {}, false};
        for (const char* k : kDepthKeys) r.values.push_back(j.at("metrics").at(k).get<double>());
        const double cap = j.value("max_depth", 80.0);
        (cap <= 50 ? d50 : d80).push_back(r);
        if (j.contains("baseline")) {
          Row b{"train set mean (" + name + "'s data)", r.data, {}, false};
          for (const char* k : kDepthKeys) b.values.push_back(j["baseline"].at(k).get<double>());
          (cap <= 50 ? d50 : d80).push_back(b);
        }
        ++rep.depth_rows;
      } else if (table == "make3d") {
        Row r{name, "", {}, false};
        for (const char* k : {"abs_rel", "sq_rel", "rmse", "rmse_log"}) r.values.push_back(j.at("metrics").at(k).get<double>());
        make3d.push_back(r);
        ++rep.make3d_rows;
      } else if (table == "pose") {
        const std::string seq = j.at("sequence").get<std::string>();
        pose[seq].push_back({name, {j.at("ate_mean").get<double>(), j.at("ate_std").get<double>()}});
        pose[seq].push_back({"mean odometry (" + name + "'s run)",
                             {j.at("mean_odometry_mean").get<double>(), j.at("mean_odometry_std").get<double>()}});
        ++rep.pose_rows;
      } else {
        fail(f, "unknown table \"" + table + "\" (expected depth, make3d or pose)");
      }
    } catch (const json::exception& e) {
      fail(f, std::string("not a summary.json from the eval commands: ") + e.what());
    }
  }
  rep.markdown = "## Table 1: single-view depth, KITTI Eigen split\n";
  depth_table("cap 80 m", kDepth80, d80, rep);
  depth_table("cap 50 m", kDepth50, d50, rep);

  rep.markdown += "\n## Table 2: Make3D (no Make3D training; central crop, depth < 70 m)\n\n"
                  "| Method | | abs_rel | sq_rel | rmse | rmse_log |\n|---|---|---|---|---|---|\n";
  rep.latex += "% Table 2 (Make3D)\nMethod & & Abs Rel & Sq Rel & RMSE & RMSE log \\\\\n\\hline\n";
  for (const std::vector<Row>* rows : {&kMake3d, static_cast<const std::vector<Row>*>(&make3d)}) {
    for (const auto& r : *rows) {
      rep.markdown += "| " + r.method + " | " + tag(r);
      rep.latex += r.method + " & " + tag(r);
      for (double v : r.values) rep.markdown += " | " + fmt(v), rep.latex += " & " + fmt(v);
      rep.markdown += " |\n";
      rep.latex += " \\\\\n";
    }
  }

  rep.markdown += "\n## Table 3: absolute trajectory error, 5-frame snippets, KITTI odometry\n\n"
                  "| Method | | Seq. 09 | Seq. 10 |\n|---|---|---|---|\n";
  rep.latex += "% Table 3 (ATE)\nMethod & & Seq. 09 & Seq. 10 \\\\\n\\hline\n";
  auto pm = [](double m, double s) { return fmt(m) + " +- " + fmt(s); };
  auto pt = [](double m, double s) { return "$" + fmt(m) + " \\pm " + fmt(s) + "$"; };
  for (const auto& r : kPose) {
    rep.markdown += "| " + r.method + " | published | " + pm(r.values[0], r.values[1]) + " | " + pm(r.values[2], r.values[3]) + " |\n";
    rep.latex += r.method + " & published & " + pt(r.values[0], r.values[1]) + " & " + pt(r.values[2], r.values[3]) + " \\\\\n";
  }
  for (const auto& [seq, rows] : pose) {
    for (const auto& [name, ate] : rows) {
      const bool col09 = seq == "09", col10 = seq == "10";
      const std::string label = (col09 || col10) ? name : name + " (seq " + seq + ")";
      const std::string cell = pm(ate.first, ate.second), tcell = pt(ate.first, ate.second);
      rep.markdown += "| " + label + " | measured | " + (col10 ? "" : cell) + " | " + (col10 ? cell : "") + " |\n";
      rep.latex += label + " & measured & " + (col10 ? "" : tcell) + " & " + (col10 ? tcell : "") + " \\\\\n";
    }
  }
  rep.markdown += "\nPublished rows are copied from the paper (Zhou et al., CVPR 2017, Tables 1-3); measured rows "
                  "come from the summary files given.\n";
  return rep;
}

}  // namespace sfm
