#pragma once
// sim/ uses the project's one thread-pool idiom (core/parallel.h): fn(begin, end) over [0, n)
// in chunks of rows.
#include "core/parallel.h"

namespace photorig::sim {

template <typename Fn>
void ParallelFor(int n, int threads, const Fn& fn, int chunk = 8) {
  core::ParallelForRange(n, threads, fn, chunk);
}

}  // namespace photorig::sim
