#pragma once
// A tiny task loop over std::thread: tasks [0, count) are taken in order by `threads`
// workers (0 = all cores). The first exception thrown by a task is rethrown on the caller.

#include <algorithm>
#include <atomic>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace photorig::fit {

inline int ResolveThreads(int threads) {
  return threads > 0 ? threads : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
}

template <typename Fn>
void ParallelFor(int count, int threads, Fn&& fn) {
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

}  // namespace photorig::fit
