// photorig leds off|set|test: LED switching for operators — through photorigd when it runs,
// or straight on the GPIO lines (--direct; what the systemd unit's ExecStopPost uses).
#include "capture/leds.h"

#include <chrono>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <thread>

#include "capture/daemon/client.h"
#include "capture/daemon/protocol.h"
#include "capture/gpio/gpiod_leds.h"
#include "cli/commands.h"
#include "cli/validators.h"
#include "core/error.h"
#include "rig-config/rig.h"

namespace photorig::cli {
namespace {

struct LedsCliOptions {
  std::string socket;
  bool direct = false;
  std::string rig = rigconfig::kDefaultRigName;
  std::vector<int> leds;
  double ms = 300;
};

void Run(const LedsCliOptions& o, const std::string& action) {
  if (!o.direct) {
    capture::DaemonClient client(o.socket.empty() ? capture::DefaultSocketPath() : std::filesystem::path(o.socket));
    nlohmann::json req = {{"cmd", "leds"}, {"action", action}};
    if (action != "off") req["leds"] = o.leds;
    if (action == "test") req["ms"] = o.ms;
    const nlohmann::json reply = client.Call(req);
    if (!reply.value("ok", false)) {
      const std::string code = reply.value("error", "");
      if (code == "bad_led" || code == "bad_request")
        throw core::InputError({"", 0, 0, "leds"}, reply.value("message", ""));
      core::ThrowErrno("photorigd: " + reply.value("message", "") + " [" + code + "]", EIO);
    }
    if (action == "test") {  // follow until the test ends
      const auto deadline =
          std::chrono::steady_clock::now() + std::chrono::milliseconds(static_cast<int64_t>(o.ms * 300 + 10000));
      nlohmann::json m;
      while (std::chrono::steady_clock::now() < deadline) {
        if (!client.Receive(&m, std::chrono::milliseconds(500))) continue;
        if (m.value("event", "") == "progress") std::cout << "LED " << m.value("led", -1) << " on" << std::endl;
        if (m.value("event", "") == "finished") break;
      }
    }
    std::cout << "leds " << action << ": ok" << std::endl;
    return;
  }
  const rigconfig::Rig rig = rigconfig::LoadRigOrBundled(o.rig);
  const auto lines = capture::LedLinesFromRig(rig);
  for (int id : o.leds) {
    if (rig.FindLed(id) < 0)
      throw core::InputError({rig.source, 0, 0, "leds"}, "the rig has no LED " + std::to_string(id));
  }
  // SafeLedDriver: the watchdog bounds on-times and every LED goes off when this returns.
  capture::SafeLedDriver leds(capture::OpenGpiodLeds(lines, "photorig-leds"), lines);
  if (action == "off") {
    leds.AllOff();
  } else if (action == "set") {
    // Lines are released on exit, so "set" holds them until max_on_ms or Ctrl-C.
    leds.Set(o.leds);
    double hold_ms = 1e9;
    for (int id : o.leds) hold_ms = std::min(hold_ms, rig.leds[rig.FindLed(id)].max_on_ms);
    std::cout << "holding for " << hold_ms << " ms (max on-time)" << std::endl;
    std::this_thread::sleep_for(std::chrono::microseconds(static_cast<int64_t>(hold_ms * 1000)));
  } else {
    std::vector<int> ids = o.leds;
    if (ids.empty()) {
      for (const auto& led : rig.leds) ids.push_back(led.id);
    }
    for (int id : ids) {
      leds.Set({id});
      std::cout << "LED " << id << " on" << std::endl;
      std::this_thread::sleep_for(std::chrono::microseconds(static_cast<int64_t>(o.ms * 1000)));
    }
  }
  leds.AllOff();
  std::cout << "leds " << action << ": ok" << std::endl;
}

}  // namespace

void RegisterLeds(CLI::App& app) {
  auto opts = std::make_shared<LedsCliOptions>();
  CLI::App* leds = app.add_subcommand("leds", "switch LEDs for operators (through photorigd, or --direct on GPIO)");
  leds->require_subcommand(1);
  leds->add_option("--socket", opts->socket,
                   "photorigd socket (default " + capture::DefaultSocketPath().string() + ")");
  leds->add_flag("--direct", opts->direct, "drive the GPIO lines directly (photorigd must not be running)");
  leds->add_option("--rig", opts->rig, "rig description for --direct (YAML file or bundled name)")
      ->capture_default_str();
  leds->add_subcommand("off", "switch every LED off")->callback([opts] { Run(*opts, "off"); });
  CLI::App* set = leds->add_subcommand("set", "light exactly these LEDs (ids), the others off");
  set->add_option("ids", opts->leds, "LED ids")->required();
  set->callback([opts] { Run(*opts, "set"); });
  CLI::App* test = leds->add_subcommand("test", "light each LED in turn (all when no ids are given)");
  test->add_option("ids", opts->leds, "LED ids");
  test->add_option("--ms", opts->ms, "on-time per LED, ms")->capture_default_str()->check(Positive(60000));
  test->callback([opts] { Run(*opts, "test"); });
}

}  // namespace photorig::cli
