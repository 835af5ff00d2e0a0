// photorigd against a hostile or careless local client (issue 15): a client that floods
// requests and never reads its replies, connections beyond the limit, symbolic links planted
// in a capture, and the end of a run that capture.json could not record. Real daemon process,
// Unix socket under a temp dir, every wait bounded; nothing is written outside the temp dir.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdlib>
#include <fstream>
#include <thread>

#include "capture/backend.h"
#include "capture/capture_job.h"
#include "capture/daemon/client.h"
#include "core/capture_set.h"
#include "core/error.h"
#include "core/fs.h"
#include "tests/capture/capture_test_util.h"
#include "tests/capture/daemon_fixture.h"

namespace photorig::capture {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

// Resident set of a process, MB (from /proc/PID/status).
double RssMb(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string key;
  while (in >> key) {
    if (key == "VmRSS:") {
      double kb = 0;
      in >> kb;
      return kb / 1024.0;
    }
    std::getline(in, key);
  }
  return -1;
}

int ConnectRaw(const fs::path& socket) {
  const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_un a{};
  a.sun_family = AF_UNIX;
  std::snprintf(a.sun_path, sizeof(a.sun_path), "%s", socket.c_str());
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

std::string Slurp(const fs::path& p) { return core::ReadFile(p); }

// Seconds of flood in the suite (the 30 s measurement: PHOTORIG_FLOOD_SECONDS=30, see
// docs/benchmarks.md, "Capture daemon under a flood").
double FloodSeconds() {
  const char* s = std::getenv("PHOTORIG_FLOOD_SECONDS");
  return s ? std::atof(s) : 6.0;
}

// One client writes `unit` over and over as fast as it can and never reads; another asks
// for status and switches the LEDs off every 20 ms, timing each reply.
void Flood(test::DaemonProcess* d, const fs::path& socket, const std::string& unit, const std::string& what) {
  const int flood_fd = ConnectRaw(socket);
  ASSERT_GE(flood_fd, 0);
  ::fcntl(flood_fd, F_SETFL, O_NONBLOCK);
  std::string burst;
  while (burst.size() < (256u << 10)) burst += unit;
  const double seconds = FloodSeconds();
  std::atomic<bool> stop{false};
  std::atomic<int64_t> flood_bytes{0};
  std::thread flooder([&] {
    const auto end = Clock::now() + std::chrono::duration<double>(seconds);
    std::size_t at = 0;
    while (!stop && Clock::now() < end) {
      const ssize_t n = ::send(flood_fd, burst.data() + at, burst.size() - at, MSG_NOSIGNAL);
      if (n > 0) {
        flood_bytes += n;
        at = (at + static_cast<std::size_t>(n)) % burst.size();
      } else if (n < 0 && errno == EAGAIN) {
        pollfd p{flood_fd, POLLOUT, 0};
        ::poll(&p, 1, 20);
      } else {
        break;
      }
    }
  });
  DaemonClient other(socket);
  double worst_status_ms = 0, worst_off_ms = 0, peak_rss = 0;
  std::vector<double> all_ms;
  int calls = 0;
  const auto end = Clock::now() + std::chrono::duration<double>(seconds);
  while (Clock::now() < end) {
    json st, off;
    auto t0 = Clock::now(), t1 = t0, t2 = t0;
    try {
      st = other.Call({{"cmd", "status"}}, milliseconds(5000));
      t1 = Clock::now();
      off = other.Call({{"cmd", "leds"}, {"action", "off"}}, milliseconds(5000));
      t2 = Clock::now();
    } catch (const core::SystemError& e) {
      ADD_FAILURE() << "the second client got no reply under the flood: " << e.what();
      break;
    }
    if (!st.value("ok", false) || !off.value("ok", false)) {
      ADD_FAILURE() << st.dump() << " " << off.dump();
      break;
    }
    worst_status_ms = std::max(worst_status_ms, std::chrono::duration<double, std::milli>(t1 - t0).count());
    worst_off_ms = std::max(worst_off_ms, std::chrono::duration<double, std::milli>(t2 - t1).count());
    all_ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
    all_ms.push_back(std::chrono::duration<double, std::milli>(t2 - t1).count());
    peak_rss = std::max(peak_rss, RssMb(d->pid()));
    ++calls;
    std::this_thread::sleep_for(milliseconds(20));
  }
  stop = true;
  flooder.join();
  const double flood_mb = static_cast<double>(flood_bytes.load()) / (1 << 20);
  std::sort(all_ms.begin(), all_ms.end());
  auto pct = [&](double q) { return all_ms.empty() ? 0.0 : all_ms[static_cast<std::size_t>(q * (all_ms.size() - 1))]; };
  std::printf(
      "flood of %s, %.0f s: flooder wrote %.1f MB; %d status + leds off pairs; worst status %.1f ms, "
      "worst leds off %.1f ms (all replies: median %.2f ms, p99 %.1f ms); photorigd peak RSS %.1f MB\n",
      what.c_str(), seconds, flood_mb, calls, worst_status_ms, worst_off_ms, pct(0.5), pct(0.99), peak_rss);
  EXPECT_GE(calls, static_cast<int>(seconds * 5)) << "the second client was starved";
  EXPECT_GT(peak_rss, 0);
  EXPECT_LT(peak_rss, 64.0) << "photorigd grew under the flood";
  // The bound the daemon keeps is 100 ms; the suite allows for a loaded 2-core box.
  EXPECT_LT(worst_status_ms, 500.0);
  EXPECT_LT(worst_off_ms, 500.0);
  ::close(flood_fd);
  DaemonClient after(socket);
  EXPECT_TRUE(after.Call({{"cmd", "ping"}}).value("ok", false));
  EXPECT_FALSE(d->Exited());
}

TEST_F(DaemonTest, FloodingClientStaysBoundedAndOthersAreServedAtOnce) {
  auto d = Start();
  // Requests whose replies it never reads: back-pressure stops reading it.
  Flood(d.get(), socket(), "{\"cmd\":\"status\"}\n", "status requests");
}

TEST_F(DaemonTest, ClientStreamingGarbageCannotStarveOthers) {
  auto d = Start();
  // One endless line (no reply to hold it back): the daemon reads and drops it 64 KiB a turn.
  Flood(d.get(), socket(), std::string(4096, 'x'), "one endless line");
}

TEST_F(DaemonTest, RefusedConnectionRunsNothingAndGetsOneReply) {
  auto d = Start();
  std::vector<std::unique_ptr<DaemonClient>> clients;
  for (int i = 0; i < 32; ++i) {
    clients.push_back(std::make_unique<DaemonClient>(socket()));
    ASSERT_TRUE(clients.back()->Call({{"cmd", "ping"}}).value("ok", false)) << i;
  }
  // The 33rd sends a command at once, before it could have read anything.
  const int fd = ConnectRaw(socket());
  ASSERT_GE(fd, 0);
  const std::string req = "{\"cmd\":\"leds\",\"action\":\"set\",\"leds\":[1,2]}\n{\"cmd\":\"ping\"}\n";
  [[maybe_unused]] const ssize_t sent = ::send(fd, req.data(), req.size(), MSG_NOSIGNAL);
  std::string got;
  const auto deadline = Clock::now() + milliseconds(5000);
  for (;;) {
    pollfd p{fd, POLLIN, 0};
    if (Clock::now() > deadline || ::poll(&p, 1, 100) < 0) break;
    char buf[4096];
    const ssize_t n = ::recv(fd, buf, sizeof(buf), MSG_DONTWAIT);
    if (n == 0 || (n < 0 && errno != EAGAIN && errno != EINTR)) break;  // closed
    if (n > 0) got.append(buf, static_cast<std::size_t>(n));
  }
  ::close(fd);
  EXPECT_LT(Clock::now(), deadline) << "the refused connection was not closed";
  ASSERT_EQ(std::count(got.begin(), got.end(), '\n'), 1) << got;
  const json reply = json::parse(got);
  EXPECT_FALSE(reply.value("ok", true));
  EXPECT_EQ(reply.value("error", ""), "too_many_clients");
  EXPECT_EQ(clients[0]->Call({{"cmd", "status"}})["leds_lit"], json::array()) << "the refused command ran";
  const auto events = ReadLedLog(tmp_ / "leds.log");
  EXPECT_TRUE(std::none_of(events.begin(), events.end(), [](const LedEvent& e) { return e.lit; }));
  // The client library reports the refusal (not a broken pipe), and a slot freed serves again.
  DaemonClient refused(socket());
  std::this_thread::sleep_for(milliseconds(300));  // let the daemon close it first
  EXPECT_EQ(refused.Call({{"cmd", "ping"}}).value("error", ""), "too_many_clients");
  clients.pop_back();
  EXPECT_TRUE(test::WaitFor(
      [&] {
        try {
          DaemonClient again(socket());
          return again.Call({{"cmd", "ping"}}).value("ok", false);
        } catch (const core::SystemError&) {
          return false;
        }
      },
      milliseconds(3000)));
}

TEST_F(DaemonTest, SecondAbortHasNothingToAbort) {
  test::TestRigOptions ro;
  ro.fps = 30;  // a run of a few seconds
  Prepare(ro);
  auto d = Start();
  DaemonClient c(socket());
  ASSERT_TRUE(c.Call({{"cmd", "start"}, {"name", "ab"}}).value("ok", false));
  // Both in one write: the second is handled while the first is still stopping the job.
  c.SendRaw("{\"cmd\":\"abort\",\"id\":1}\n{\"cmd\":\"abort\",\"id\":2}\n");
  std::vector<json> replies;
  json m;
  while (replies.size() < 2 && c.Receive(&m, milliseconds(5000))) {
    if (m.contains("reply")) replies.push_back(m);
  }
  ASSERT_EQ(replies.size(), 2u);
  EXPECT_TRUE(replies[0].value("ok", false)) << replies[0].dump();
  EXPECT_FALSE(replies[1].value("ok", true)) << replies[1].dump();
  EXPECT_EQ(replies[1].value("error", ""), "not_running") << replies[1].dump();
  EXPECT_NE(replies[1].value("message", "").find("nothing to abort"), std::string::npos) << replies[1].dump();
  WaitFinished(c);
  const json again = c.Call({{"cmd", "abort"}});
  EXPECT_EQ(again.value("error", ""), "not_running") << again.dump();
}

TEST_F(DaemonTest, ListSaysFailedOrInterruptedNotRunning) {
  {
    // A disk really full: the frame writes and the last capture.json fail alike.
    auto d = Start({"--inject-disk-full-after", "2", "--inject-disk-full-json"});
    DaemonClient c(socket());
    ASSERT_TRUE(c.Call({{"cmd", "start"}, {"name", "full"}}).value("ok", false));
    const json fin = WaitFinished(c);
    EXPECT_EQ(fin.value("result", ""), "failed") << fin.dump();
    const core::CaptureSet on_disk = core::ReadCaptureSet(tmp_ / "data" / "full");
    ASSERT_EQ(on_disk.extra["photorig_capture"].value("status", ""), "running") << "the end could not be recorded";
    const json list = c.Call({{"cmd", "list"}});
    ASSERT_EQ(list["captures"].size(), 1u) << list.dump();
    const json& item = list["captures"][0];
    EXPECT_EQ(item.value("status", ""), "failed") << item.dump();
    EXPECT_NE(item.value("error", "").find("No space"), std::string::npos) << item.dump();
    d->Stop(SIGTERM);
  }
  auto d = Start();
  DaemonClient c(socket());
  const json list = c.Call({{"cmd", "list"}});
  ASSERT_EQ(list["captures"].size(), 1u) << list.dump();
  EXPECT_EQ(list["captures"][0].value("status", ""), "interrupted") << list.dump();
  EXPECT_NE(list["captures"][0].value("error", "").find("resume"), std::string::npos) << list.dump();
}

TEST_F(DaemonTest, KilledMidCaptureListsAsInterrupted) {
  test::TestRigOptions ro;
  ro.fps = 30;
  Prepare(ro);
  {
    auto d = Start();
    DaemonClient c(socket());
    ASSERT_TRUE(c.Call({{"cmd", "start"}, {"name", "k"}}).value("ok", false));
    json m;
    ASSERT_TRUE(test::WaitFor([&] { return c.Receive(&m, milliseconds(100)) && m.value("phase", "") == "state_done"; },
                              milliseconds(5000)));
    d->Stop(SIGKILL);
  }
  auto d = Start();
  DaemonClient c(socket());
  const json list = c.Call({{"cmd", "list"}});
  ASSERT_EQ(list["captures"].size(), 1u) << list.dump();
  EXPECT_EQ(list["captures"][0].value("status", ""), "interrupted") << list.dump();
}

// A capture cut short by a (fault-injected) full disk, to plant links in before a resume.
class DaemonPathTest : public DaemonTest {
 protected:
  void Partial(const std::string& name) {
    auto d = Start({"--inject-disk-full-after", "2"});
    DaemonClient c(socket());
    ASSERT_TRUE(c.Call({{"cmd", "start"}, {"name", name}}).value("ok", false));
    EXPECT_EQ(WaitFinished(c).value("result", ""), "failed");
    d->Stop(SIGTERM);
    ASSERT_EQ(core::ReadCaptureSet(tmp_ / "data" / name).frames.size(), 2u);
  }
  std::size_t Count(const fs::path& dir) {
    return static_cast<std::size_t>(std::distance(fs::directory_iterator(dir), fs::directory_iterator()));
  }
};

TEST_F(DaemonPathTest, ResumeRefusesAFramesFolderThatIsALink) {
  Partial("p");
  const fs::path cap = tmp_ / "data" / "p";
  const fs::path outside = tmp_ / "outside";
  fs::rename(cap / "frames", outside);
  fs::create_directory_symlink(outside, cap / "frames");
  const std::size_t before = Count(outside);
  auto d = Start();
  DaemonClient c(socket());
  const json r = c.Call({{"cmd", "resume"}, {"name", "p"}});
  EXPECT_FALSE(r.value("ok", true)) << r.dump();
  EXPECT_EQ(r.value("error", ""), "unsafe_path") << r.dump();
  std::this_thread::sleep_for(milliseconds(300));
  EXPECT_EQ(Count(outside), before) << "frames were written outside the data root";
  EXPECT_TRUE(fs::is_symlink(cap / "frames"));
}

TEST_F(DaemonPathTest, ResumeRefusesACaptureJsonThatIsALink) {
  Partial("j");
  const fs::path cap = tmp_ / "data" / "j";
  const fs::path outside = tmp_ / "outside.json";
  fs::rename(cap / "capture.json", outside);
  fs::create_symlink(outside, cap / "capture.json");
  const std::string before = Slurp(outside);
  auto d = Start();
  DaemonClient c(socket());
  const json r = c.Call({{"cmd", "resume"}, {"name", "j"}});
  EXPECT_FALSE(r.value("ok", true)) << r.dump();
  EXPECT_EQ(r.value("error", ""), "unsafe_path") << r.dump();
  std::this_thread::sleep_for(milliseconds(300));
  EXPECT_EQ(Slurp(outside), before);
  // `list` does not read through it either.
  const json list = c.Call({{"cmd", "list"}});
  ASSERT_EQ(list["captures"].size(), 1u);
  EXPECT_NE(list["captures"][0].value("error", "").find("symbolic link"), std::string::npos) << list.dump();
}

TEST_F(DaemonPathTest, ResumeReplacesFrameNamesThatAreLinksAndWritesNothingOutside) {
  Partial("f");
  const fs::path cap = tmp_ / "data" / "f";
  core::CaptureSet set = core::ReadCaptureSet(cap);
  // A listed frame turned into a link to a copy outside; a missing frame's name planted as a
  // link to a file outside.
  const fs::path listed = cap / set.frames[0].file;
  const fs::path outside_copy = tmp_ / "outside-copy.png";
  fs::copy_file(listed, outside_copy);
  fs::remove(listed);
  fs::create_symlink(outside_copy, listed);
  const fs::path victim = tmp_ / "victim.txt";
  testing::WriteText(victim, "precious\n");
  const std::string missing_state = set.states[set.MissingStates().front()].name;
  fs::create_symlink(victim, cap / "frames" / (missing_state + ".png"));
  const std::string copy_before = Slurp(outside_copy);
  auto d = Start();
  DaemonClient c(socket());
  const json r = c.Call({{"cmd", "resume"}, {"name", "f"}});
  ASSERT_TRUE(r.value("ok", false)) << r.dump();
  const json fin = WaitFinished(c);
  EXPECT_EQ(fin.value("result", ""), "complete") << fin.dump();
  EXPECT_EQ(Slurp(victim), "precious\n");
  EXPECT_EQ(Slurp(outside_copy), copy_before);
  set = core::ReadCaptureSet(cap);
  EXPECT_TRUE(set.complete);
  for (const auto& e : fs::directory_iterator(cap / "frames")) {
    EXPECT_FALSE(fs::is_symlink(e.symlink_status())) << e.path() << " is still a link";
  }
  test::ExpectFramesMatchRecording(cap, recording_);
}

TEST_F(DaemonPathTest, ResumeRefusesAStateNameThatIsAPath) {
  Partial("s");
  const fs::path cap = tmp_ / "data" / "s";
  core::CaptureSet set = core::ReadCaptureSet(cap);
  // data/s/frames/../../../escaped.png is tmp/escaped.png, outside the data root.
  set.states[set.MissingStates().front()].name = "../../../escaped";
  core::WriteCaptureSet(cap, set);
  auto d = Start();
  DaemonClient c(socket());
  const json r = c.Call({{"cmd", "resume"}, {"name", "s"}});
  if (r.value("ok", false)) {
    const json fin = WaitFinished(c);
    EXPECT_EQ(fin.value("result", ""), "failed") << fin.dump();
    EXPECT_NE(fin.value("error", "").find("plain file name"), std::string::npos) << fin.dump();
  }
  EXPECT_FALSE(fs::exists(tmp_ / "escaped.png")) << "a frame was written outside the data root";
  EXPECT_FALSE(fs::exists(tmp_ / "data" / "escaped.png"));
}

TEST(CaptureJobPaths, StateNamesAndLinksCannotLeadOutOfTheRoot) {
  testing::TempDir tmp;
  const auto rig = test::TestRig({});
  Backend backend(rig, {});
  const fs::path root = tmp / "root";
  auto run = [&](const std::string& name, bool resume) {
    CaptureJobOptions o;  // root: dir's parent
    o.dir = root / name;
    o.resume = resume;
    o.sequencer = SequencerOptionsFromRig(rig);
    auto camera = backend.OpenCamera();
    return RunCaptureJob(rig, backend.leds(), camera.get(), o, {}, nullptr);
  };
  ASSERT_EQ(run("a", false).result, "complete");
  // A state renamed to a path in capture.json: refused, nothing written above the root.
  core::CaptureSet set = core::ReadCaptureSet(root / "a");
  set.frames.clear();
  set.complete = false;
  set.states[0].name = "../../../escaped";  // root/a/frames/../../../escaped.png = tmp/escaped.png
  core::WriteCaptureSet(root / "a", set);
  EXPECT_THROW(run("a", true), core::InputError);
  EXPECT_FALSE(fs::exists(tmp / "escaped.png"));
  // The capture folder itself a link: refused.
  fs::create_directory(tmp / "elsewhere");
  fs::create_directory_symlink(tmp / "elsewhere", root / "b");
  EXPECT_THROW(run("b", false), core::InputError);
  EXPECT_TRUE(fs::is_empty(tmp / "elsewhere"));
}

}  // namespace
}  // namespace photorig::capture
