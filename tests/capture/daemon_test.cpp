// The real photorigd process against the replay backend (fake LEDs + fake V4L2 device
// serving a recording written to disk): protocol robustness, captures whose every frame is
// the recorded frame of its state, faults, signals, and SIGKILL at random moments followed
// by resume. Sockets are Unix sockets under a temp dir; every wait is bounded.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <cerrno>
#include <random>

#include "capture/daemon/client.h"
#include "capture/replay/recording.h"
#include "core/capture_set.h"
#include "core/error.h"
#include "tests/capture/capture_test_util.h"
#include "tests/capture/daemon_fixture.h"

namespace photorig::capture {
namespace {

TEST_F(DaemonTest, BadRequestsGetErrorsAndTheDaemonKeepsRunning) {
  auto d = Start();
  struct stat st {};
  ASSERT_EQ(::stat(socket().c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0660u) << "socket mode";
  DaemonClient c(socket());
  auto error_of = [&](const std::string& raw) {
    c.SendRaw(raw);
    json m;
    EXPECT_TRUE(c.Receive(&m, milliseconds(5000))) << raw;
    EXPECT_FALSE(m.value("ok", true)) << raw;
    return m.value("error", "");
  };
  EXPECT_EQ(error_of("this is not json\n"), "bad_json");
  EXPECT_EQ(error_of("[1,2,3]\n"), "bad_request");
  EXPECT_EQ(error_of("{\"nocmd\":1}\n"), "bad_request");
  EXPECT_EQ(error_of("{\"cmd\":42}\n"), "bad_request");
  EXPECT_EQ(error_of("{\"cmd\":\"format-disk\"}\n"), "unknown_command");
  EXPECT_EQ(error_of(std::string(200000, 'x') + "\n"), "too_large");
  EXPECT_EQ(error_of("{\"cmd\":\"start\"}\n"), "bad_request");
  for (const char* name : {"../escape", "a/b", ".hidden", "", "-rf", "x\\y", "a b"}) {
    EXPECT_EQ(error_of(json({{"cmd", "start"}, {"name", name}}).dump() + "\n"), "bad_name") << name;
  }
  EXPECT_EQ(error_of(json({{"cmd", "start"}, {"name", std::string(65, 'a')}}).dump() + "\n"), "bad_name");
  EXPECT_EQ(error_of("{\"cmd\":\"resume\",\"name\":\"nothing-here\"}\n"), "not_found");
  EXPECT_EQ(error_of("{\"cmd\":\"abort\"}\n"), "not_running");
  EXPECT_EQ(error_of("{\"cmd\":\"leds\",\"action\":\"set\",\"leds\":[99]}\n"), "bad_led");
  EXPECT_EQ(error_of("{\"cmd\":\"leds\",\"action\":\"dance\"}\n"), "bad_request");
  // Nothing escaped the data root.
  EXPECT_FALSE(std::filesystem::exists(tmp_ / "escape"));
  // A request split over several writes, with an id echoed; CRLF accepted.
  c.SendRaw("{\"cmd\":\"pi");
  c.SendRaw("ng\",\"id\":7}\r\n");
  json m;
  ASSERT_TRUE(c.Receive(&m, milliseconds(5000)));
  EXPECT_TRUE(m.value("ok", false));
  EXPECT_EQ(m.value("id", 0), 7);
  // A client that vanishes mid-line does not hurt.
  {
    DaemonClient rude(socket());
    rude.SendRaw("{\"cmd\":");
  }
  DaemonClient c2(socket());
  EXPECT_TRUE(c2.Call({{"cmd", "ping"}}).value("ok", false));
  EXPECT_EQ(c2.Call({{"cmd", "status"}}).value("state", ""), "idle");
  EXPECT_FALSE(d->Exited());
}

TEST_F(DaemonTest, CaptureKeepsOnlyRecordedFramesOfTheLitStateAndEndsAllOff) {
  auto d = Start({"--latency-frames", "1"});
  DaemonClient c(socket());
  const json reply = c.Call({{"cmd", "start"}, {"name", "set1"}});
  ASSERT_TRUE(reply.value("ok", false)) << reply.dump();
  DaemonClient other(socket());
  EXPECT_EQ(other.Call({{"cmd", "start"}, {"name", "set2"}}).value("error", ""), "busy");
  const json fin = WaitFinished(c);
  EXPECT_EQ(fin.value("result", ""), "complete") << fin.dump();
  const auto dir = tmp_ / "data" / "set1";
  const core::CaptureSet set = core::ReadCaptureSet(dir);
  EXPECT_TRUE(set.complete);
  EXPECT_EQ(set.frames.size(), set.states.size());
  test::ExpectFramesMatchRecording(dir, recording_);
  // Frames were taken after their state's switch, none while switching: at each kept
  // frame's content instant (timestamp − 1 frame of latency) exactly its LEDs were lit.
  const auto events = ReadLedLog(tmp_ / "leds.log");
  FakeLedDriver replay_leds(LedLinesFromRig(rig_));
  for (const auto& f : set.frames) {
    const int64_t t = f.timestamp_ns - static_cast<int64_t>(1e9 / rig_options_.fps);
    std::vector<int> lit;
    for (const auto& e : events) {
      if (e.t_ns > t) break;
      if (e.lit)
        lit.push_back(e.id);
      else
        lit.erase(std::remove(lit.begin(), lit.end(), e.id), lit.end());
    }
    std::sort(lit.begin(), lit.end());
    EXPECT_EQ(lit, set.states[f.state].leds) << set.states[f.state].name;
  }
  const json list = c.Call({{"cmd", "list"}});
  ASSERT_EQ(list["captures"].size(), 1u);
  EXPECT_TRUE(list["captures"][0].value("complete", false));
  EXPECT_EQ(c.Call({{"cmd", "start"}, {"name", "set1"}}).value("error", ""), "exists");
  const int status = d->Stop(SIGTERM);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << status;
  test::ExpectOneStateAtATime(ReadLedLog(tmp_ / "leds.log"), LightStates());
  EXPECT_FALSE(std::filesystem::exists(socket())) << "the socket is removed on exit";
}

TEST_F(DaemonTest, LedCommandsAndTest) {
  auto d = Start();
  DaemonClient c(socket());
  json r = c.Call({{"cmd", "leds"}, {"action", "set"}, {"leds", {2}}});
  ASSERT_TRUE(r.value("ok", false)) << r.dump();
  EXPECT_EQ(c.Call({{"cmd", "status"}})["leds_lit"], json({2}));
  EXPECT_TRUE(c.Call({{"cmd", "leds"}, {"action", "off"}}).value("ok", false));
  EXPECT_EQ(c.Call({{"cmd", "status"}})["leds_lit"], json::array());
  r = c.Call({{"cmd", "leds"}, {"action", "test"}, {"ms", 20}});
  ASSERT_TRUE(r.value("ok", false)) << r.dump();
  EXPECT_EQ(WaitFinished(c).value("result", ""), "complete");
  EXPECT_EQ(c.Call({{"cmd", "status"}})["leds_lit"], json::array());
  d->Stop(SIGTERM);
  const auto events = ReadLedLog(tmp_ / "leds.log");
  EXPECT_GE(events.size(), 2u + 2u * rig_.leds.size());
  test::ExpectOneStateAtATime(events, LightStates());
}

TEST_F(DaemonTest, WatchdogSwitchesOffAnLedLeftOn) {
  test::TestRigOptions ro;
  ro.max_on_ms = 50;
  Prepare(ro);
  auto d = Start();
  DaemonClient c(socket());
  ASSERT_TRUE(c.Call({{"cmd", "leds"}, {"action", "set"}, {"leds", {1}}}).value("ok", false));
  EXPECT_TRUE(test::WaitFor([&] { return c.Call({{"cmd", "status"}})["leds_lit"].empty(); }, milliseconds(3000)));
  const auto events = ReadLedLog(tmp_ / "leds.log");
  ASSERT_GE(events.size(), 2u);
  EXPECT_FALSE(events.back().lit);
  EXPECT_LT((events.back().t_ns - events[events.size() - 2].t_ns) / 1e6, 1000.0);
}

TEST_F(DaemonTest, UnplugMidRunFailsAsDocumentedAndResumeCompletes) {
  auto d = Start({"--unplug-at", "8"});
  DaemonClient c(socket());
  ASSERT_TRUE(c.Call({{"cmd", "start"}, {"name", "u"}}).value("ok", false));
  const json fin = WaitFinished(c);
  EXPECT_EQ(fin.value("result", ""), "failed");
  EXPECT_EQ(fin.value("errno", 0), ENODEV) << fin.dump();
  EXPECT_NE(fin.value("error", "").find("unplugged"), std::string::npos);
  const auto dir = tmp_ / "data" / "u";
  const std::size_t kept = core::ReadCaptureSet(dir).frames.size();
  EXPECT_GE(kept, 1u);
  EXPECT_LE(kept, 2u);
  test::ExpectFramesMatchRecording(dir, recording_);
  EXPECT_TRUE(c.Call({{"cmd", "status"}})["leds_lit"].empty());
  ASSERT_TRUE(c.Call({{"cmd", "resume"}, {"name", "u"}}).value("ok", false));
  EXPECT_EQ(WaitFinished(c).value("result", ""), "complete");
  EXPECT_TRUE(core::ReadCaptureSet(dir).complete);
  test::ExpectFramesMatchRecording(dir, recording_);
}

TEST_F(DaemonTest, DropsStallsAndCorruptFramesStillComplete) {
  auto d = Start({"--drop-every", "3", "--corrupt-seq", "5", "--corrupt-seq", "11", "--stall-at", "9", "--stall-ms",
                  "5000", "--frame-timeout-ms", "40"});
  DaemonClient c(socket());
  ASSERT_TRUE(c.Call({{"cmd", "start"}, {"name", "f"}}).value("ok", false));
  const json fin = WaitFinished(c);
  EXPECT_EQ(fin.value("result", ""), "complete") << fin.dump();
  EXPECT_GT(fin.value("frames_dropped", 0), 0);
  test::ExpectFramesMatchRecording(tmp_ / "data" / "f", recording_);
}

TEST_F(DaemonTest, FullDiskFailsKeepingFramesThenResumeCompletes) {
  {
    auto d = Start({"--inject-disk-full-after", "3"});
    DaemonClient c(socket());
    ASSERT_TRUE(c.Call({{"cmd", "start"}, {"name", "disk"}}).value("ok", false));
    const json fin = WaitFinished(c);
    EXPECT_EQ(fin.value("result", ""), "failed");
    EXPECT_EQ(fin.value("errno", 0), ENOSPC) << fin.dump();
    EXPECT_TRUE(c.Call({{"cmd", "ping"}}).value("ok", false)) << "the daemon survives a full disk";
    d->Stop(SIGTERM);
  }
  const auto dir = tmp_ / "data" / "disk";
  EXPECT_EQ(core::ReadCaptureSet(dir).frames.size(), 3u);
  test::ExpectFramesMatchRecording(dir, recording_);
  auto d = Start();
  DaemonClient c(socket());
  ASSERT_TRUE(c.Call({{"cmd", "resume"}, {"name", "disk"}}).value("ok", false));
  EXPECT_EQ(WaitFinished(c).value("result", ""), "complete");
  test::ExpectFramesMatchRecording(dir, recording_);
}

TEST_F(DaemonTest, SigtermMidCaptureAbortsAndSwitchesOff) {
  test::TestRigOptions ro;
  ro.fps = 40;  // slow enough to catch it mid-run
  Prepare(ro);
  auto d = Start();
  DaemonClient c(socket());
  ASSERT_TRUE(c.Call({{"cmd", "start"}, {"name", "t"}}).value("ok", false));
  json m;
  ASSERT_TRUE(test::WaitFor([&] { return c.Receive(&m, milliseconds(100)) && m.value("phase", "") == "state_done"; },
                            milliseconds(5000)));
  const int status = d->Stop(SIGTERM);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << status;
  const core::CaptureSet set = core::ReadCaptureSet(tmp_ / "data" / "t");
  EXPECT_FALSE(set.complete);
  EXPECT_EQ(set.extra["photorig_capture"].value("status", ""), "aborted");
  test::ExpectFramesMatchRecording(tmp_ / "data" / "t", recording_);
  test::ExpectOneStateAtATime(ReadLedLog(tmp_ / "leds.log"), LightStates());
}

TEST_F(DaemonTest, CliClientStartsListsAndSwitches) {
  const auto photorig = testing::BinDir() / "photorig";
  if (!std::filesystem::exists(photorig)) GTEST_SKIP() << "photorig not built";
  auto d = Start();
  const std::string base = photorig.string() + " ";
  const std::string sock = " --socket " + socket().string();
  std::string out;
  EXPECT_EQ(testing::RunCommand(base + "capture" + sock + " start cli1", &out), 0) << out;
  EXPECT_NE(out.find("complete"), std::string::npos) << out;
  EXPECT_EQ(testing::RunCommand(base + "capture" + sock + " list", &out), 0) << out;
  EXPECT_NE(out.find("cli1"), std::string::npos) << out;
  EXPECT_EQ(testing::RunCommand(base + "capture" + sock + " start cli1", &out), 2) << "exists is bad input: " << out;
  EXPECT_EQ(testing::RunCommand(base + "capture" + sock + " start ../up", &out), 2) << out;
  EXPECT_EQ(testing::RunCommand(base + "capture" + sock + " status", &out), 0) << out;
  EXPECT_NE(out.find("idle"), std::string::npos) << out;
  EXPECT_EQ(testing::RunCommand(base + "leds" + sock + " set 1", &out), 0) << out;
  DaemonClient c(socket());
  EXPECT_EQ(c.Call({{"cmd", "status"}})["leds_lit"], json({1}));
  EXPECT_EQ(testing::RunCommand(base + "leds" + sock + " off", &out), 0) << out;
  EXPECT_EQ(c.Call({{"cmd", "status"}})["leds_lit"], json::array());
  EXPECT_EQ(testing::RunCommand(base + "leds" + sock + " set 42", &out), 2) << out;
  EXPECT_EQ(testing::RunCommand(base + "capture --socket " + (tmp_ / "none.sock").string() + " status", &out), 1)
      << out;
  EXPECT_EQ(testing::RunCommand(base + "capture --help", &out), 0) << out;
}

}  // namespace
}  // namespace photorig::capture
