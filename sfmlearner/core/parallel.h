// Runs fn(i) for i in [0, n) on `threads` threads, each taking the next index.
// The first exception stops the others from starting new items and is
// rethrown once all threads have joined.
#pragma once

#include <cstddef>
#include <functional>

namespace sfm {

void parallel_for(size_t n, int threads, const std::function<void(size_t)>& fn);

}  // namespace sfm
