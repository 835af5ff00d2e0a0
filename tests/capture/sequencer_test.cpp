// The sequencer and the capture-set writer, in process, against the replay backend (fake
// LEDs + fake V4L2 device serving a synthesised recording) — the real V4L2 backend code.
#include "capture/sequencer.h"

#include <gtest/gtest.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <cerrno>
#include <thread>

#include "capture/backend.h"
#include "capture/capture_job.h"
#include "capture/thread_priority.h"
#include "core/capture_set.h"
#include "core/hdr.h"
#include "core/image_io.h"
#include "rig-config/plan.h"
#include "tests/capture/capture_test_util.h"

namespace photorig::capture {
namespace {

using test::TestRig;
using test::TestRigOptions;

struct JobRun {
  CaptureJobSummary summary;
  std::vector<LedEvent> history;
};

std::vector<std::vector<int>> LightStates(const rigconfig::Rig& rig) {
  std::vector<std::vector<int>> s;
  for (const auto& l : rig.leds) s.push_back({l.id});
  return s;
}

JobRun Capture(const rigconfig::Rig& rig, Backend* backend, const std::filesystem::path& dir, bool resume = false,
               const std::function<void(CaptureJobOptions*)>& tweak = {}, const std::atomic<bool>* abort = nullptr,
               const std::function<void(const CaptureEvent&)>& progress = {}) {
  CaptureJobOptions o;
  o.dir = dir;
  o.resume = resume;
  o.sequencer = SequencerOptionsFromRig(rig);
  if (tweak) tweak(&o);
  auto camera = backend->OpenCamera();
  JobRun r;
  r.summary = RunCaptureJob(rig, backend->leds(), camera.get(), o, progress, abort);
  r.history = backend->fake_leds()->History();
  return r;
}

TEST(Sequencer, PlanHasDarkFramesAtBothEnds) {
  const auto states = rigconfig::PlanStates(TestRig());
  ASSERT_EQ(states.size(), 6u);
  EXPECT_EQ(states.front().name, "dark-start");
  EXPECT_EQ(states.back().name, "dark-end");
  EXPECT_EQ(states[1].name, "led00");
  EXPECT_EQ(states[1].leds, std::vector<int>{0});
  TestRigOptions o;
  o.dark_frames = 0;
  EXPECT_EQ(rigconfig::PlanStates(TestRig(o)).size(), 4u);
}

TEST(Sequencer, KeptFramesAreTheRecordedFramesOfTheLitState) {
  testing::TempDir tmp;
  const auto rig = TestRig();
  BackendOptions bo;
  bo.replay.latency_frames = 1;  // the first frame after a switch still shows the old state
  Backend backend(rig, bo);
  const JobRun r = Capture(rig, &backend, tmp / "set");
  ASSERT_EQ(r.summary.result, "complete") << r.summary.BriefReport();
  EXPECT_EQ(r.summary.frames_on_disk, 6);
  test::ExpectFramesMatchRecording(tmp / "set", *backend.recording());
  test::ExpectOneStateAtATime(r.history, LightStates(rig));
  // Each kept frame's content instant lies after its state's switch: the LEDs lit at
  // (timestamp − latency) are the state's.
  const core::CaptureSet set = core::ReadCaptureSet(tmp / "set");
  EXPECT_TRUE(set.complete);
  const double period_ns = 1e9 / rig.camera.fps;
  for (const auto& f : set.frames) {
    EXPECT_EQ(backend.fake_leds()->LitAt(f.timestamp_ns - static_cast<int64_t>(period_ns)), set.states[f.state].leds)
        << set.states[f.state].name;
    ASSERT_EQ(f.sequence.size(), 1u);
  }
  // At least the settle frames (the partial one included) were discarded; a loaded machine
  // may add a backlog frame or a drop, which the checks above prove harmless.
  EXPECT_GE(r.summary.sequence.frames_discarded, 6 * 2);
}

TEST(Sequencer, TooFewSettleFramesForTheLatencyShowsTheOldState) {
  // The check above can fail: with a 2-frame latency and 1 settle frame, kept frames show
  // the previous state.
  testing::TempDir tmp;
  TestRigOptions ro;
  ro.settle_frames = 1;
  const auto rig = TestRig(ro);
  BackendOptions bo;
  bo.replay.latency_frames = 2;
  Backend backend(rig, bo);
  const JobRun r = Capture(rig, &backend, tmp / "set");
  ASSERT_EQ(r.summary.result, "complete");
  const core::CaptureSet set = core::ReadCaptureSet(tmp / "set");
  int wrong = 0;
  for (const auto& f : set.frames) {
    const core::Image got = core::ReadImage(tmp / "set" / f.file);
    if (test::MaxDiff(got, test::ExpectedImage(*backend.recording(), set.states[f.state].leds, f.exposure_us)) > 1e-3)
      ++wrong;
  }
  EXPECT_GE(wrong, 4);
}

TEST(Sequencer, AveragesFramesAndMergesBracketsToHdr) {
  testing::TempDir tmp;
  TestRigOptions ro;
  ro.frames_per_state = 3;
  ro.brackets = {1000, 4000};
  ro.leds = 2;
  const auto rig = TestRig(ro);
  BackendOptions bo;
  bo.replay.synth.frames_per_state = 3;  // three recorded frames per state, different noise
  Backend backend(rig, bo);
  const JobRun r = Capture(rig, &backend, tmp / "set");
  ASSERT_EQ(r.summary.result, "complete") << r.summary.BriefReport();
  const core::CaptureSet set = core::ReadCaptureSet(tmp / "set");
  const Recording& rec = *backend.recording();
  for (const auto& f : set.frames) {
    EXPECT_TRUE(f.hdr);
    EXPECT_EQ(f.frames_averaged, f.state == 0 || f.state == 3 ? 1 : 3);
    EXPECT_EQ(f.file.substr(f.file.size() - 4), ".exr");
    EXPECT_DOUBLE_EQ(f.exposure_us, 1000.0) << "HDR values are scaled to the shortest bracket";
    const auto& st = set.states[f.state];
    // Expected: per bracket, the mean of the recorded frames served (3 consecutive
    // sequence numbers cover all 3 recorded frames), then the same merge.
    std::vector<core::Image> brackets;
    for (double e : ro.brackets) {
      const RecordedState* rs = rec.Find(st.leds, e);
      ASSERT_NE(rs, nullptr);
      core::Image mean;
      const int n = f.frames_averaged;
      for (int k = 0; k < n; ++k) {
        RawFrame raw;
        raw.format = rec.format;
        raw.bytes = rs->frames[n == 1 ? 0 : k].bytes;
        core::Image one;
        ConvertToLinear(raw, {}, &one);
        if (mean.empty()) mean = core::Image(one.width(), one.height(), one.channels());
        for (std::size_t i = 0; i < one.size(); ++i) mean.data()[i] += one.data()[i] / n;
      }
      brackets.push_back(std::move(mean));
    }
    if (f.frames_averaged == 1) continue;  // dark: 1 frame, which recorded one depends on the sequence
    const core::Image want = core::MergeHdr(brackets, ro.brackets, 0, 0.98);
    const core::Image got = core::ReadImage(tmp / "set" / f.file);
    EXPECT_LT(test::MaxDiff(got, want), 1e-4) << st.name;
  }
}

TEST(Sequencer, MergeHdrUsesUnsaturatedBrackets) {
  core::Image short_e(1, 2, 1), long_e(1, 2, 1);
  short_e.at(0, 0) = 0.1f;  // long one saturates here
  long_e.at(0, 0) = 1.0f;
  short_e.at(0, 1) = 0.02f;  // both valid: 0.02 @1 and 0.08 @4 agree
  long_e.at(0, 1) = 0.08f;
  std::vector<core::Image> brackets;
  brackets.push_back(short_e.Clone());
  brackets.push_back(long_e.Clone());
  const core::Image m = core::MergeHdr(brackets, {1000, 4000}, 0, 0.98);
  EXPECT_NEAR(m.at(0, 0), 0.1, 1e-6);
  EXPECT_NEAR(m.at(0, 1), 0.02, 1e-6);
  const core::Image m4 = core::MergeHdr(brackets, {1000, 4000}, 1, 0.98);
  EXPECT_NEAR(m4.at(0, 0), 0.4, 1e-6);
}

TEST(Sequencer, DropsAndCorruptBuffersAreRetried) {
  testing::TempDir tmp;
  const auto rig = TestRig();
  BackendOptions bo;
  bo.replay.drop_every = 4;
  for (int64_t q = 1; q < 60; q += 2) bo.replay.corrupt_sequences.insert(q);  // every odd frame
  Backend backend(rig, bo);
  const JobRun r = Capture(rig, &backend, tmp / "set");
  ASSERT_EQ(r.summary.result, "complete") << r.summary.BriefReport();
  EXPECT_GT(r.summary.sequence.frames_dropped, 0);
  EXPECT_GT(r.summary.sequence.corrupt, 0);
  test::ExpectFramesMatchRecording(tmp / "set", *backend.recording());
  test::ExpectOneStateAtATime(r.history, LightStates(rig));
}

TEST(Sequencer, StallTimesOutThenTheStreamIsRestarted) {
  testing::TempDir tmp;
  const auto rig = TestRig();
  BackendOptions bo;
  bo.replay.stall_at_sequence = 7;
  bo.replay.stall_ms = 3000;
  Backend backend(rig, bo);
  const JobRun r = Capture(rig, &backend, tmp / "set", false, [](CaptureJobOptions* o) {
    o->sequencer.frame_timeout = std::chrono::milliseconds(50);
    o->sequencer.max_timeouts = 2;
  });
  ASSERT_EQ(r.summary.result, "complete") << r.summary.BriefReport();
  EXPECT_EQ(r.summary.sequence.restarts, 1);
  EXPECT_EQ(r.summary.sequence.timeouts, 3);
  test::ExpectFramesMatchRecording(tmp / "set", *backend.recording());
}

TEST(Sequencer, UnplugFailsKeepsFramesAndResumeCompletes) {
  testing::TempDir tmp;
  const auto rig = TestRig();
  BackendOptions bo;
  bo.replay.unplug_at_sequence = 10;  // during the 4th state
  Backend backend(rig, bo);
  const JobRun r = Capture(rig, &backend, tmp / "set");
  EXPECT_EQ(r.summary.result, "failed");
  EXPECT_EQ(r.summary.error_code, ENODEV);
  EXPECT_NE(r.summary.error.find("unplugged"), std::string::npos) << r.summary.error;
  // Frame 10 comes during the 4th state when nothing is dropped; under load, earlier.
  EXPECT_GE(r.summary.frames_on_disk, 1);
  EXPECT_LE(r.summary.frames_on_disk, 3);
  EXPECT_TRUE(backend.fake_leds()->Lit().empty()) << "LEDs left on after the unplug";
  core::CaptureSet set = core::ReadCaptureSet(tmp / "set");
  EXPECT_FALSE(set.complete);
  EXPECT_EQ(set.extra["photorig_capture"]["status"], "failed");
  test::ExpectFramesMatchRecording(tmp / "set", *backend.recording());
  // Replugged (the next camera opened is healthy): resume captures only the rest.
  const JobRun r2 = Capture(rig, &backend, tmp / "set", true);
  ASSERT_EQ(r2.summary.result, "complete") << r2.summary.BriefReport();
  EXPECT_EQ(r2.summary.states_before, r.summary.frames_on_disk);
  EXPECT_EQ(r2.summary.sequence.states_done, 6 - r.summary.frames_on_disk);
  set = core::ReadCaptureSet(tmp / "set");
  EXPECT_TRUE(set.complete);
  test::ExpectFramesMatchRecording(tmp / "set", *backend.recording());
  test::ExpectOneStateAtATime(r2.history, LightStates(rig));
}

TEST(Sequencer, FullDiskFailsKeepsFramesAndResumeCompletes) {
  testing::TempDir tmp;
  const auto rig = TestRig();
  Backend backend(rig, {});
  const JobRun r =
      Capture(rig, &backend, tmp / "set", false, [](CaptureJobOptions* o) { o->writer.fail_after_frames = 2; });
  EXPECT_EQ(r.summary.result, "failed");
  EXPECT_NE(r.summary.error.find("No space"), std::string::npos) << r.summary.error;
  EXPECT_TRUE(backend.fake_leds()->Lit().empty());
  core::CaptureSet set = core::ReadCaptureSet(tmp / "set");
  EXPECT_EQ(set.frames.size(), 2u);
  EXPECT_EQ(set.extra["photorig_capture"]["status"], "failed");
  test::ExpectFramesMatchRecording(tmp / "set", *backend.recording());
  const JobRun r2 = Capture(rig, &backend, tmp / "set", true);
  ASSERT_EQ(r2.summary.result, "complete") << r2.summary.BriefReport();
  EXPECT_EQ(r2.summary.sequence.states_done, 4);
  test::ExpectFramesMatchRecording(tmp / "set", *backend.recording());
}

TEST(Sequencer, ResumeRecapturesAnUnreadableFrame) {
  testing::TempDir tmp;
  const auto rig = TestRig();
  Backend backend(rig, {});
  ASSERT_EQ(Capture(rig, &backend, tmp / "set").summary.result, "complete");
  const core::CaptureSet set = core::ReadCaptureSet(tmp / "set");
  testing::WriteText(tmp / "set" / set.frames[2].file, "not a png");
  const JobRun r = Capture(rig, &backend, tmp / "set", true);
  ASSERT_EQ(r.summary.result, "complete");
  EXPECT_EQ(r.summary.frames_repaired, 1);
  EXPECT_EQ(r.summary.sequence.states_done, 1);
  test::ExpectFramesMatchRecording(tmp / "set", *backend.recording());
}

TEST(Sequencer, AbortKeepsWhatWasCapturedAndSwitchesOff) {
  testing::TempDir tmp;
  const auto rig = TestRig();
  Backend backend(rig, {});
  std::atomic<bool> abort{false};
  const JobRun r = Capture(rig, &backend, tmp / "set", false, {}, &abort, [&](const CaptureEvent& e) {
    if (e.phase == "state_done" && e.done == 2) abort = true;
  });
  EXPECT_EQ(r.summary.result, "incomplete");
  EXPECT_TRUE(r.summary.sequence.aborted);
  EXPECT_TRUE(backend.fake_leds()->Lit().empty());
  EXPECT_EQ(core::ReadCaptureSet(tmp / "set").extra["photorig_capture"]["status"], "aborted");
  EXPECT_GE(r.summary.frames_on_disk, 2);
  test::ExpectOneStateAtATime(r.history, LightStates(rig));
}

TEST(Sequencer, FreshStartRefusesAnExistingCapture) {
  testing::TempDir tmp;
  const auto rig = TestRig();
  Backend backend(rig, {});
  ASSERT_EQ(Capture(rig, &backend, tmp / "set").summary.result, "complete");
  EXPECT_THROW(Capture(rig, &backend, tmp / "set"), core::InputError);
}

TEST(Sequencer, GreyAndY16AndTiff) {
  for (const char* pf : {"GREY", "Y16"}) {
    testing::TempDir tmp;
    TestRigOptions ro;
    ro.pixel_format = pf;
    const auto rig = TestRig(ro);
    BackendOptions bo;
    bo.replay.synth.fourcc = *ParseFourcc(pf);
    Backend backend(rig, bo);
    const JobRun r =
        Capture(rig, &backend, tmp / "set", false, [](CaptureJobOptions* o) { o->writer.image_format = "tiff"; });
    ASSERT_EQ(r.summary.result, "complete") << pf << ": " << r.summary.BriefReport();
    const core::CaptureSet set = core::ReadCaptureSet(tmp / "set");
    EXPECT_EQ(set.frames[1].file, "frames/led00.tif");
    for (const auto& f : set.frames) {
      const core::Image got = core::ReadImage(tmp / "set" / f.file);
      EXPECT_EQ(got.channels(), 1);
      const bool srgb = std::string(pf) == "GREY";
      EXPECT_LT(
          test::MaxDiff(got, test::ExpectedImage(*backend.recording(), set.states[f.state].leds, f.exposure_us, srgb)),
          2e-5)
          << pf << " " << f.file;
    }
  }
}

// The sink runs on the conversion stage, not on the capture thread: a slow sink (a busy
// disk) delays nothing the camera does, every state still arrives, in plan order, with the
// recorded content of its LEDs.
TEST(Sequencer, SlowSinkGetsEveryStateInOrderOffTheCaptureThread) {
  TestRigOptions ro;
  ro.frames_per_state = 2;
  ro.dark_frames = 2;
  const auto rig = TestRig(ro);
  Backend backend(rig, {});
  auto camera = backend.OpenCamera();
  const auto states = rigconfig::PlanStates(rig);
  std::vector<int> todo;
  for (int i = 0; i < static_cast<int>(states.size()); ++i) todo.push_back(i);
  const std::thread::id caller = std::this_thread::get_id();
  std::vector<StateResult> got;
  bool on_caller_thread = false;
  SequencerOptions o = SequencerOptionsFromRig(rig);
  o.queue_frames = 2;  // the capture thread blocks on the stage now and then: still correct
  const SequenceSummary s = RunSequence(
      states, todo, o, backend.leds(), camera.get(),
      [&](StateResult&& r) {
        on_caller_thread |= std::this_thread::get_id() == caller;
        std::this_thread::sleep_for(std::chrono::milliseconds(30));
        got.push_back(std::move(r));
      },
      {}, nullptr);
  ASSERT_TRUE(s.ok()) << s.BriefReport();
  EXPECT_FALSE(on_caller_thread);
  EXPECT_EQ(s.states_done, static_cast<int>(states.size()));
  EXPECT_GE(s.seconds, s.capture_seconds);
  ASSERT_EQ(got.size(), states.size());
  for (std::size_t i = 0; i < got.size(); ++i) {
    EXPECT_EQ(got[i].state, static_cast<int>(i));
    EXPECT_EQ(got[i].frame.frames_averaged, 2);
    EXPECT_EQ(got[i].frame.sequence.size(), 2u);
    EXPECT_LT(test::MaxDiff(got[i].image,
                            test::ExpectedImage(*backend.recording(), states[i].leds, got[i].frame.exposure_us)),
              1e-5)
        << states[i].name;
  }
  EXPECT_TRUE(backend.fake_leds()->Lit().empty());
}

TEST(Sequencer, SinkErrorEndsTheRunWithTheLedsOff) {
  const auto rig = TestRig();
  Backend backend(rig, {});
  auto camera = backend.OpenCamera();
  const auto states = rigconfig::PlanStates(rig);
  std::vector<int> todo;
  for (int i = 0; i < static_cast<int>(states.size()); ++i) todo.push_back(i);
  int delivered = 0;
  const SequenceSummary s = RunSequence(
      states, todo, SequencerOptionsFromRig(rig), backend.leds(), camera.get(),
      [&](StateResult&&) {
        if (++delivered == 2) throw std::runtime_error("sink refused state 2");
      },
      {}, nullptr);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.error.find("sink refused"), std::string::npos) << s.error;
  EXPECT_EQ(s.states_done, 1);
  EXPECT_EQ(delivered, 2) << "no state is delivered after the sink failed";
  EXPECT_TRUE(backend.fake_leds()->Lit().empty());
}

TEST(ThreadPriority, BackgroundThreadsAreNicedAndRealtimeIsScoped) {
  std::thread t([] {
    const id_t tid = static_cast<id_t>(::syscall(SYS_gettid));
    const int before = ::getpriority(PRIO_PROCESS, tid);
    const int after = LowerThisThreadPriority(5);
    EXPECT_EQ(after, std::min(19, before + 5));
    EXPECT_EQ(::getpriority(PRIO_PROCESS, tid), after);
    EXPECT_EQ(LowerThisThreadPriority(0), after);
  });
  t.join();
  const RealtimeScope none(0);
  EXPECT_FALSE(none.active());
  int policy = -1;
  sched_param p{};
  {
    const RealtimeScope rt(5);  // takes effect only with the privilege; either way scoped
    ASSERT_EQ(pthread_getschedparam(pthread_self(), &policy, &p), 0);
    EXPECT_EQ(policy == SCHED_FIFO, rt.active());
  }
  ASSERT_EQ(pthread_getschedparam(pthread_self(), &policy, &p), 0);
  EXPECT_EQ(policy, SCHED_OTHER);
}

}  // namespace
}  // namespace photorig::capture
