// libFuzzer target for the photorigd protocol (issue 15): bytes as one client's input go
// through the daemon's request framing, JSON parsing and dispatch (Daemon::ServeForTesting)
// against the replay backend's fake LEDs, with a data root holding a capture, a capture whose
// frames/ is a link, one whose capture.json is a link, and a link named like a capture.
// Captures are answered but not run (DaemonOptions::run_captures = false), so an input is
// deterministic and quick; LED tests do run, and are stopped when the input ends.
//
// The contract: no crash and no exception out of the daemon; every line it sends is a JSON
// object that is a reply ({"reply", "ok"}) or an event; at most one reply per request line,
// plus one too_large for an unfinished oversized line; nothing appears outside the data root.
//
// Built two ways, like fuzz_targets.cpp: with fuzz_main.cpp as the libFuzzer binary
// fuzzdaemonprotocol (tests/fuzz/run-fuzzers.sh), and into daemon_corpus_replay.cpp's test,
// replaying tests/fuzz/corpus/daemon_protocol/.
#include "tests/fuzz/fuzz_daemon.h"

#include <stdlib.h>

#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "capture/backend.h"
#include "capture/daemon/server.h"
#include "core/log.h"
#include "rig-config/rig.h"

namespace photorig::fuzz {
namespace {

namespace fs = std::filesystem;

constexpr const char* kRigYaml = R"(format: photorig.rig/1
name: fuzz-rig
camera:
  device: /dev/video0
  width: 32
  height: 24
  pixel_format: YUYV
  fps: 100
  exposure_us: 4000
  gain: 1.0
leds:
  - {id: 1, chip: gpiochip0, line: 4, active: high, max_on_ms: 2000, position_mm: [100, 0, 80]}
  - {id: 2, chip: gpiochip0, line: 5, active: low, max_on_ms: 2000, position_mm: [0, 100, 80]}
  - {id: 5, chip: gpiochip1, line: 6, active: high, max_on_ms: 2000, position_mm: [-100, 0, 80]}
sequence:
  settle_frames: 1
  frames_per_state: 1
  dark_frames: 1
)";

void Write(const fs::path& p, const std::string& text) { std::ofstream(p, std::ios::binary) << text; }

// Built once per process: the rig, the fake backend, the data root with its fixtures.
struct World {
  fs::path tmp;
  fs::path data;
  fs::path outside;
  rigconfig::Rig rig;
  std::unique_ptr<capture::Backend> backend;

  World() {
    core::SetLogLevel(core::LogLevel::kError);
    std::string templ = (fs::temp_directory_path() / "photorig-fuzz-daemon-XXXXXX").string();
    if (::mkdtemp(templ.data()) == nullptr) __builtin_trap();
    tmp = templ;
    data = tmp / "data";
    outside = tmp / "outside";
    fs::create_directories(data / "c1" / "frames");
    fs::create_directories(data / "fl");
    fs::create_directories(data / "jl" / "frames");
    fs::create_directories(outside);
    Write(outside / "capture.json", "{}");
    Write(data / "c1" / "capture.json", "{\"format\": \"photorig.capture/1\"}");
    fs::create_directory_symlink(outside, data / "linked");
    fs::create_directory_symlink(outside, data / "fl" / "frames");
    fs::create_symlink(outside / "capture.json", data / "jl" / "capture.json");
    rig = rigconfig::ParseRig(kRigYaml, "fuzz-rig.yaml");
    backend = std::make_unique<capture::Backend>(rig, capture::BackendOptions{});
  }
  ~World() {
    backend.reset();
    std::error_code ec;
    fs::remove_all(tmp, ec);
  }
  std::size_t OutsideEntries() const {
    return static_cast<std::size_t>(std::distance(fs::directory_iterator(outside), fs::directory_iterator()));
  }
};

World& TheWorld() {
  static World world;
  return world;
}

}  // namespace

int FuzzDaemonProtocol(std::string_view bytes) {
  World& w = TheWorld();
  capture::DaemonOptions o;
  o.socket_path = w.tmp / "never-bound.sock";
  o.data_root = w.data;
  o.sequencer = capture::SequencerOptionsFromRig(w.rig);
  o.led_test_ms = 1;
  o.run_captures = false;
  std::string sent;
  {
    capture::Daemon daemon(w.rig, w.backend.get(), o);
    sent = daemon.ServeForTesting(bytes);
  }
  // Every line sent is a reply or an event, and there are no more replies than requests.
  std::size_t replies = 0;
  std::size_t start = 0;
  while (start < sent.size()) {
    const std::size_t nl = sent.find('\n', start);
    if (nl == std::string::npos) __builtin_trap();  // a line without its newline
    const auto j = nlohmann::json::parse(sent.substr(start, nl - start), nullptr, false);
    if (j.is_discarded() || !j.is_object()) __builtin_trap();
    if (j.contains("reply")) {
      if (!j.contains("ok") || !j["ok"].is_boolean()) __builtin_trap();
      if (!j["ok"].get<bool>() && !(j.contains("error") && j["error"].is_string())) __builtin_trap();
      ++replies;
    } else if (!j.contains("event")) {
      __builtin_trap();
    }
    start = nl + 1;
  }
  const std::size_t requests = static_cast<std::size_t>(std::count(bytes.begin(), bytes.end(), '\n')) + 1;
  if (replies > requests) __builtin_trap();
  if (w.OutsideEntries() != 1) __builtin_trap();                             // nothing written through the links
  if (!w.backend->leds()->Lit().empty()) __builtin_trap();                   // the daemon's end switched them off
  if (fs::exists(w.data / "c1" / "frames" / "led01.png")) __builtin_trap();  // captures are not run
  return 0;
}

}  // namespace photorig::fuzz
