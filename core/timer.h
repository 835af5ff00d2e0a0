#pragma once
// The one stopwatch for the `seconds` fields of summaries: wall time on the steady clock.

#include <chrono>

namespace photorig::core {

using SteadyClock = std::chrono::steady_clock;

// Seconds from `start` to now.
inline double Since(SteadyClock::time_point start) {
  return std::chrono::duration<double>(SteadyClock::now() - start).count();
}

}  // namespace photorig::core
