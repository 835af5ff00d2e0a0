#pragma once
// The photorigd test fixture: a rig file, a recording on disk, and a daemon process on a
// Unix socket under a temp dir.
#include <gtest/gtest.h>

#include "capture/daemon/client.h"
#include "capture/replay/recording.h"
#include "core/capture_set.h"
#include "tests/capture/capture_test_util.h"

namespace photorig::capture {

using nlohmann::json;
using std::chrono::milliseconds;

class DaemonTest : public ::testing::Test {
 protected:
  void SetUp() override { Prepare({}); }

  void Prepare(const test::TestRigOptions& ro) {
    rig_options_ = ro;
    testing::WriteText(tmp_ / "rig.yaml", test::TestRigYaml(ro));
    rig_ = test::TestRig(ro);
    SynthRecordingOptions so;
    so.width = ro.width;
    so.height = ro.height;
    so.fps = ro.fps;
    WriteRecording(tmp_ / "rec", SynthesizeRecording(rig_, so));
    recording_ = ReadRecording(tmp_ / "rec");
  }

  std::unique_ptr<test::DaemonProcess> Start(std::vector<std::string> extra = {}) {
    std::vector<std::string> args = {"--rig",       (tmp_ / "rig.yaml").string(),
                                     "--backend",   "replay",
                                     "--socket",    socket().string(),
                                     "--data-root", (tmp_ / "data").string(),
                                     "--recording", (tmp_ / "rec").string(),
                                     "--led-log",   (tmp_ / "leds.log").string()};
    args.insert(args.end(), extra.begin(), extra.end());
    auto d = std::make_unique<test::DaemonProcess>(args, socket(), tmp_ / "daemon.log");
    EXPECT_TRUE(d->WaitReady()) << DaemonLog();
    return d;
  }

  std::filesystem::path socket() const { return tmp_ / "d.sock"; }
  std::string DaemonLog() const {
    std::string s;
    testing::RunCommand("tail -20 " + (tmp_ / "daemon.log").string(), &s);
    return s;
  }

  // Waits for the "finished" event on a watching client.
  json WaitFinished(DaemonClient& c, milliseconds timeout = milliseconds(20000)) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    json m;
    while (std::chrono::steady_clock::now() < deadline) {
      if (c.Receive(&m, milliseconds(200)) && m.value("event", "") == "finished") return m;
    }
    ADD_FAILURE() << "no finished event within " << timeout.count() << " ms; " << DaemonLog();
    return json::object();
  }

  std::vector<std::vector<int>> LightStates() const {
    std::vector<std::vector<int>> s;
    for (const auto& l : rig_.leds) s.push_back({l.id});
    return s;
  }

  testing::TempDir tmp_;
  test::TestRigOptions rig_options_;
  rigconfig::Rig rig_;
  Recording recording_;
};

}  // namespace photorig::capture
