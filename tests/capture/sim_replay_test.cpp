// The real photorigd replaying a simulator recording (sim::Simulate → OUT/recording): every
// kept frame is a recorded, settled frame of its state's LEDs, the LED history shows one
// state at a time and all off at the end, and the frames agree with the simulator's own
// capture set.
#include <gtest/gtest.h>

#include "capture/convert.h"
#include "capture/daemon/client.h"
#include "capture/replay/recording.h"
#include "core/capture_set.h"
#include "sim/simulate.h"
#include "tests/capture/capture_test_util.h"

namespace photorig::capture {
namespace {

using nlohmann::json;
using std::chrono::milliseconds;

TEST(SimReplay, DaemonCapturesTheRecordedFramesOfEachState) {
  testing::TempDir tmp;
  test::TestRigOptions ro;
  ro.width = 64;
  ro.height = 48;
  ro.fps = 100;
  ro.leds = 5;
  testing::WriteText(tmp / "rig.yaml", test::TestRigYaml(ro));
  const rigconfig::Rig rig = rigconfig::LoadRig(tmp / "rig.yaml");
  sim::SimulateOptions so;
  so.scene.threads = 2;
  so.write_truth = false;
  const sim::SimulateSummary ss = sim::Simulate(rig, so, tmp / "sim");
  ASSERT_TRUE(ss.ok) << ss.BriefReport();
  const Recording rec = ReadRecording(tmp / "sim");
  ASSERT_FALSE(rec.states.empty());
  EXPECT_EQ(rec.format.width, 64);
  EXPECT_FALSE(rec.gpio_events.empty());

  test::DaemonProcess d(
      {"--rig", (tmp / "rig.yaml").string(), "--backend", "replay", "--socket", (tmp / "d.sock").string(),
       "--data-root", (tmp / "data").string(), "--recording", (tmp / "sim" / "recording").string(), "--led-log",
       (tmp / "leds.log").string(), "--latency-frames", "1"},
      tmp / "d.sock", tmp / "daemon.log");
  ASSERT_TRUE(d.WaitReady());
  {
    DaemonClient c(tmp / "d.sock");
    ASSERT_TRUE(c.Call({{"cmd", "start"}, {"name", "s"}}).value("ok", false));
    json m;
    ASSERT_TRUE(test::WaitFor([&] { return c.Receive(&m, milliseconds(200)) && m.value("event", "") == "finished"; },
                              milliseconds(20000)));
    ASSERT_EQ(m.value("result", ""), "complete") << m.dump();
  }
  EXPECT_EQ(d.Stop(SIGTERM), 0);

  const core::CaptureSet set = core::ReadCaptureSet(tmp / "data" / "s");
  const core::CaptureSet sim_set = core::ReadCaptureSet(tmp / "sim" / "capture");
  ASSERT_EQ(set.frames.size(), set.states.size());
  for (const auto& f : set.frames) {
    const auto& st = set.states[f.state];
    const RecordedState* rs = rec.Find(st.leds, f.exposure_us);
    ASSERT_NE(rs, nullptr) << st.name;
    const core::Image got = core::ReadImage(tmp / "data" / "s" / f.file);
    double best = INFINITY;
    for (const auto& rf : rs->frames) {
      ASSERT_TRUE(rf.settled) << "an unsettled frame is served for " << st.name;
      RawFrame raw;
      raw.format = rec.format;
      raw.bytes = rf.bytes;
      core::Image want;
      ConvertToLinear(raw, {}, &want);
      best = std::min(best, test::MaxDiff(got, want));
    }
    EXPECT_LT(best, 2e-5) << st.name << " is not a recorded settled frame of its LEDs";
    // The simulator's own capture of the same LEDs (same noise model, another frame).
    for (std::size_t k = 0; k < sim_set.states.size(); ++k) {
      if (sim_set.states[k].leds != st.leds || sim_set.FrameOfState(static_cast<int>(k)) < 0) continue;
      const core::Image theirs =
          core::ReadImage(tmp / "sim" / "capture" / sim_set.frames[sim_set.FrameOfState(static_cast<int>(k))].file);
      ASSERT_EQ(theirs.size(), got.size());
      double mean_abs = 0;
      for (std::size_t i = 0; i < got.size(); ++i) mean_abs += std::abs(got.data()[i] - theirs.data()[i]);
      mean_abs /= got.size();
      EXPECT_LT(mean_abs, 0.02) << st.name << " differs from the simulator's capture";
    }
  }
  std::vector<std::vector<int>> allowed;
  for (const auto& l : rig.leds) allowed.push_back({l.id});
  test::ExpectOneStateAtATime(ReadLedLog(tmp / "leds.log"), allowed);
}

}  // namespace
}  // namespace photorig::capture
