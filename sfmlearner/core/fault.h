// Kill points for the interruption tests. With SFM_KILL_AT=<point>:<n> in the
// environment, the n-th pass (counted from 1 in this process) through kill
// point <point> kills the process with SIGKILL, as `kill -9` or a power cut
// would, at an exact moment: halfway through writing a checkpoint, say.
// Without the variable a pass costs one comparison.
//
// Points: "step" (after a training step, before its logs and checkpoint),
// "checkpoint-write" (a checkpoint's temporary file half written),
// "checkpoint-rename" (written in full, not yet renamed into place),
// "file-write" (any other file written through write_file_atomic, half written).
#pragma once

#include <functional>

namespace sfm {

// If this pass is the one SFM_KILL_AT names: runs `before` (which leaves the
// half-done state, e.g. truncates a temporary file), then SIGKILL.
void kill_point(const char* point, const std::function<void()>& before = {});

}  // namespace sfm
