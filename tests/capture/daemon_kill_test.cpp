// SIGKILL at random moments (20 times) during a capture and its resumes: every frame that
// capture.json lists stays intact and is the recorded frame of its state, none is lost, and a
// final resume completes the set. Real photorigd processes, replay backend.
#include <gtest/gtest.h>
#include <signal.h>

#include <random>

#include "tests/capture/daemon_fixture.h"

namespace photorig::capture {
namespace {

TEST_F(DaemonTest, SigkillAtRandomMomentsThenResumeCompletesTheSet) {
  test::TestRigOptions ro;
  // Long enough (24 states at 60 fps, about 1.2 s of capture) that most of the 20 kills,
  // 0-120 ms after each (re)start, land mid-capture however fast the machine is.
  ro.leds = 24;
  ro.fps = 60;
  Prepare(ro);
  const auto dir = tmp_ / "data" / "k";
  std::mt19937 rng(::testing::UnitTest::GetInstance()->random_seed() + 12345);
  std::uniform_int_distribution<int> delay_ms(0, 120);
  std::size_t frames_before = 0;
  int kills = 0, mid_capture = 0;
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < 20; ++i) {
    auto d = Start();
    ASSERT_FALSE(d->Exited()) << DaemonLog();
    {
      DaemonClient c(socket());
      const json r = c.Call({{"cmd", i == 0 ? "start" : "resume"}, {"name", "k"}});
      ASSERT_TRUE(r.value("ok", false)) << r.dump();
      std::this_thread::sleep_for(milliseconds(delay_ms(rng)));
      const json st = c.Call({{"cmd", "status"}});
      if (st.value("state", "") != "idle") ++mid_capture;
    }
    ASSERT_TRUE(::kill(d->pid(), SIGKILL) == 0);
    const int status = d->Stop(SIGKILL);
    EXPECT_TRUE(WIFSIGNALED(status)) << status;
    ++kills;
    // Whatever moment it died at: capture.json parses and every frame it lists is intact
    // and is the recorded frame of its state; no frame is lost.
    if (std::filesystem::exists(dir / "capture.json")) {
      const core::CaptureSet set = core::ReadCaptureSet(dir);
      EXPECT_GE(set.frames.size(), frames_before) << "a completed frame was lost after kill " << i;
      frames_before = set.frames.size();
      test::ExpectFramesMatchRecording(dir, recording_);
    }
    if (::testing::Test::HasFailure()) break;
  }
  EXPECT_EQ(kills, 20);
  EXPECT_GE(mid_capture, 5) << "too few kills landed mid-capture to mean anything";
  auto d = Start();
  DaemonClient c(socket());
  ASSERT_TRUE(c.Call({{"cmd", "resume"}, {"name", "k"}}).value("ok", false));
  EXPECT_EQ(WaitFinished(c).value("result", ""), "complete");
  const core::CaptureSet set = core::ReadCaptureSet(dir);
  EXPECT_TRUE(set.complete);
  EXPECT_EQ(set.frames.size(), set.states.size());
  test::ExpectFramesMatchRecording(dir, recording_);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  RecordProperty("seconds", std::to_string(seconds));
  EXPECT_LT(seconds, 150.0) << "hang guard (about 45 s on a loaded 2-core machine)";
}

}  // namespace
}  // namespace photorig::capture
