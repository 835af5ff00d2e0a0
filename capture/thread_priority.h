#pragma once
// Thread priorities inside the capture process: the capture thread must dequeue every
// frame on time, while conversion and encoding only have to keep up on average.
//
// Linux shares the CPU between sessions first (autogroup), then between the threads of a
// session by nice value. Lowering the background threads' priority (no privilege needed)
// gives the capture thread the CPU before them; against other sessions' load only a
// real-time policy for the capture thread helps (SCHED_FIFO: needs CAP_SYS_NICE or an
// RLIMIT_RTPRIO, e.g. systemd's CPUSchedulingPolicy=fifo in photorigd.service).

namespace photorig::capture {

// Back to SCHED_OTHER if the thread inherited a real-time policy, then `increment` (≥ 0,
// capped at nice 19) added to the calling thread's nice value. Failures are ignored (the
// thread keeps its priority). Returns the nice value now in effect.
int LowerThisThreadPriority(int increment);

// While alive, the calling thread runs SCHED_FIFO at `priority` (1–99; 0 = do nothing);
// the previous policy comes back on destruction. Without the privilege it changes
// nothing; active() says whether it took effect.
class RealtimeScope {
 public:
  explicit RealtimeScope(int priority);
  ~RealtimeScope();
  RealtimeScope(const RealtimeScope&) = delete;
  RealtimeScope& operator=(const RealtimeScope&) = delete;
  bool active() const { return active_; }

 private:
  bool active_ = false;
  int old_policy_ = 0;
  int old_priority_ = 0;
};

}  // namespace photorig::capture
