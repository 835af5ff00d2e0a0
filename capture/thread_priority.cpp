#include "capture/thread_priority.h"

#include <pthread.h>
#include <sched.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>

namespace photorig::capture {

int LowerThisThreadPriority(int increment) {
  int policy = 0;
  sched_param param{};
  if (pthread_getschedparam(pthread_self(), &policy, &param) == 0 && (policy == SCHED_FIFO || policy == SCHED_RR)) {
    param.sched_priority = 0;
    pthread_setschedparam(pthread_self(), SCHED_OTHER, &param);
  }
  // On Linux, PRIO_PROCESS with a thread id sets that one thread's nice value.
  const id_t tid = static_cast<id_t>(::syscall(SYS_gettid));
  errno = 0;
  const int now = ::getpriority(PRIO_PROCESS, tid);
  if (now == -1 && errno != 0) return 0;
  if (increment <= 0) return now;
  const int want = std::min(19, now + increment);
  if (::setpriority(PRIO_PROCESS, tid, want) != 0) return now;
  return want;
}

RealtimeScope::RealtimeScope(int priority) {
  if (priority <= 0) return;
  sched_param old{};
  if (pthread_getschedparam(pthread_self(), &old_policy_, &old) != 0) return;
  old_priority_ = old.sched_priority;
  sched_param want{};
  want.sched_priority = std::clamp(priority, sched_get_priority_min(SCHED_FIFO), sched_get_priority_max(SCHED_FIFO));
  active_ = pthread_setschedparam(pthread_self(), SCHED_FIFO, &want) == 0;
}

RealtimeScope::~RealtimeScope() {
  if (!active_) return;
  sched_param old{};
  old.sched_priority = old_priority_;
  pthread_setschedparam(pthread_self(), old_policy_, &old);
}

}  // namespace photorig::capture
