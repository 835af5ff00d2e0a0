#pragma once
// fit/ uses the project's one thread-pool idiom (core/parallel.h).
#include "core/parallel.h"

namespace photorig::fit {
using core::ParallelFor;
using core::ResolveThreads;
}  // namespace photorig::fit
