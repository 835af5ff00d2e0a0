#pragma once
// The project's one thread pool idiom: tasks [0, count) taken in order by `threads` workers
// (0 = all cores) over std::thread. The first exception a task throws stops the hand-out of
// further tasks and is rethrown on the caller once every worker has returned.

#include <algorithm>
#include <atomic>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace photorig::core {

// Worker count for a `threads` option: > 0 as given, 0 = hardware concurrency (at least 1).
inline int ResolveThreads(int threads) {
  return threads > 0 ? threads : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
}

// fn(task, worker): worker in [0, workers) identifies per-worker scratch space.
template <typename Fn>
void ParallelFor(int count, int threads, Fn&& fn) {
  if (count <= 0) return;
  const int workers = std::max(1, std::min(ResolveThreads(threads), count));
  std::atomic<int> next{0};
  std::exception_ptr error;
  std::mutex error_mutex;
  auto work = [&](int worker) {
    for (;;) {
      const int task = next.fetch_add(1);
      if (task >= count) return;
      try {
        fn(task, worker);
      } catch (...) {
        std::lock_guard lock(error_mutex);
        if (!error) error = std::current_exception();
        next.store(count);
      }
    }
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < workers; ++t) pool.emplace_back(work, t);
  work(0);
  for (auto& t : pool) t.join();
  if (error) std::rethrow_exception(error);
}

// fn(begin, end) over [0, n) in chunks of `chunk` (rows of an image, say).
template <typename Fn>
void ParallelForRange(int n, int threads, Fn&& fn, int chunk = 8) {
  if (n <= 0) return;
  chunk = std::max(1, chunk);
  const int tasks = (n + chunk - 1) / chunk;
  ParallelFor(tasks, threads, [&](int task, int) { fn(task * chunk, std::min(n, (task + 1) * chunk)); });
}

}  // namespace photorig::core
