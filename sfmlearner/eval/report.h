// sfmlearner report: measured rows (the summary.json files eval-depth,
// eval-make3d and eval-pose write) assembled into the paper's Tables 1, 2 and
// 3, with the paper's published rows alongside, marked as published.
#pragma once

#include <string>
#include <vector>

namespace sfm {

struct Report {
  std::string markdown;
  std::string latex;
  int depth_rows = 0, make3d_rows = 0, pose_rows = 0;
};

// Each file is a summary.json; an unknown "table" or a malformed file is an
// error naming it.
Report make_report(const std::vector<std::string>& summary_files);

}  // namespace sfm
