#pragma once
// A tiny parallel-for over [0, n): chunks of rows handed out dynamically to `threads` workers
// (0 = hardware concurrency). fn(begin, end) must be safe to run concurrently on disjoint ranges.

#include <algorithm>
#include <atomic>
#include <thread>
#include <vector>

namespace photorig::sim {

template <typename Fn>
void ParallelFor(int n, int threads, const Fn& fn, int chunk = 8) {
  if (n <= 0) return;
  int t = threads > 0 ? threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  t = std::min(t, (n + chunk - 1) / chunk);
  if (t <= 1) {
    fn(0, n);
    return;
  }
  std::atomic<int> next{0};
  auto worker = [&] {
    for (;;) {
      const int b = next.fetch_add(chunk);
      if (b >= n) return;
      fn(b, std::min(n, b + chunk));
    }
  };
  std::vector<std::thread> pool;
  for (int i = 1; i < t; ++i) pool.emplace_back(worker);
  worker();
  for (auto& th : pool) th.join();
}

}  // namespace photorig::sim
