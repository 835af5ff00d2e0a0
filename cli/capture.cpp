// photorig capture start|resume|status|watch|abort|list: the client of photorigd.
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>

#include "capture/daemon/client.h"
#include "capture/daemon/protocol.h"
#include "cli/commands.h"
#include "cli/validators.h"
#include "core/error.h"
#include "core/progress.h"

namespace photorig::cli {
namespace {

struct CaptureCliOptions {
  std::string socket;
  std::string name;
  bool wait = true;
  bool json = false;
  int timeout_s = 0;  // 0: wait for as long as the capture runs
};

std::filesystem::path SocketOf(const CaptureCliOptions& o) {
  return o.socket.empty() ? capture::DefaultSocketPath() : std::filesystem::path(o.socket);
}

void Check(const nlohmann::json& reply) {
  if (reply.value("ok", false)) return;
  const std::string code = reply.value("error", "");
  const std::string message = reply.value("message", "");
  if (code == "bad_name" || code == "exists" || code == "not_found" || code == "bad_request" || code == "bad_led") {
    throw core::InputError({"", 0, 0, "name"}, message + " [" + code + "]");
  }
  core::ThrowErrno("photorigd: " + message + " [" + code + "]", EIO);
}

// Follows progress events until "finished"; a progress bar on a terminal, lines otherwise.
void Follow(capture::DaemonClient& client, const CaptureCliOptions& o) {
  std::unique_ptr<core::Progress> bar;
  const auto deadline =
      std::chrono::steady_clock::now() + std::chrono::seconds(o.timeout_s > 0 ? o.timeout_s : 1 << 28);
  for (;;) {
    nlohmann::json m;
    if (std::chrono::steady_clock::now() > deadline) core::ThrowErrno("capture did not finish in time", ETIMEDOUT);
    if (!client.Receive(&m, std::chrono::milliseconds(1000))) continue;
    if (o.json) std::cout << m.dump() << std::endl;
    const std::string event = m.value("event", "");
    if (event == "progress" && m.value("phase", "") == "state_done" && !o.json) {
      const int total = m.value("total", 0);
      if (!bar) bar = std::make_unique<core::Progress>("capture " + o.name, total);
      bar->Advance(m.value("done", 0) - bar->done());
    } else if (event == "progress" && m.value("phase", "") == "warning" && !o.json) {
      std::cerr << "photorig capture: warning: " << m.value("state_name", "") << ": " << m.value("message", "") << "\n";
    } else if (event == "finished") {
      if (bar) bar->Finish();
      const std::string result = m.value("result", "");
      if (!o.json) std::cout << m.value("report", "capture " + result) << std::endl;
      if (result != "complete")
        core::ThrowErrno("capture " + result + (m.contains("error") ? ": " + m.value("error", "") : ""), EIO);
      return;
    }
  }
}

void StartOrResume(const CaptureCliOptions& o, const std::string& cmd) {
  capture::DaemonClient client(SocketOf(o));
  Check(client.Call({{"cmd", cmd}, {"name", o.name}, {"watch", o.wait}}));
  if (!o.json) std::cout << cmd << ": capture '" << o.name << "' under way" << std::endl;
  if (o.wait) Follow(client, o);
}

void Simple(const CaptureCliOptions& o, const std::string& cmd) {
  capture::DaemonClient client(SocketOf(o));
  const nlohmann::json reply = client.Call({{"cmd", cmd}});
  if (o.json || cmd == "status") {
    std::cout << reply.dump(o.json ? -1 : 2) << std::endl;
    Check(reply);
    return;
  }
  Check(reply);
  if (cmd == "list") {
    for (const auto& c : reply["captures"]) {
      std::cout << c.value("name", "") << "  " << c.value("frames", 0) << "/" << c.value("states", 0) << " frames"
                << (c.value("complete", false) ? "  complete" : "  incomplete")
                << (c.contains("status") ? "  (" + c.value("status", "") + ")" : "")
                << (c.contains("error") ? "  " + c.value("error", "") : "") << "\n";
    }
  } else {
    std::cout << cmd << ": ok" << std::endl;
  }
}

}  // namespace

void RegisterCapture(CLI::App& app) {
  auto opts = std::make_shared<CaptureCliOptions>();
  CLI::App* cap = app.add_subcommand("capture", "capture through the photorigd daemon");
  cap->require_subcommand(1);
  cap->add_option("--socket", opts->socket, "photorigd socket (default " + capture::DefaultSocketPath().string() + ")");
  cap->add_flag("--json", opts->json, "print the daemon's JSON lines");
  auto add_name = [&](CLI::App* s) {
    s->add_option("name", opts->name, "capture name ([A-Za-z0-9._-], under the daemon's data root)")->required();
  };
  CLI::App* start = cap->add_subcommand("start", "start a capture and follow its progress");
  add_name(start);
  start->add_flag("!--no-wait", opts->wait, "return once the capture has started");
  start->add_option("--timeout", opts->timeout_s, "give up following after this many seconds")->check(InRange(0, 1e7));
  start->callback([opts] { StartOrResume(*opts, "start"); });
  CLI::App* resume = cap->add_subcommand("resume", "capture only the frames a capture set is missing");
  add_name(resume);
  resume->add_flag("!--no-wait", opts->wait, "return once the capture has started");
  resume->add_option("--timeout", opts->timeout_s, "give up following after this many seconds")->check(InRange(0, 1e7));
  resume->callback([opts] { StartOrResume(*opts, "resume"); });
  cap->add_subcommand("status", "what the daemon is doing")->callback([opts] { Simple(*opts, "status"); });
  cap->add_subcommand("abort", "abort the running capture (what was captured is kept)")->callback([opts] {
    Simple(*opts, "abort");
  });
  cap->add_subcommand("list", "capture sets under the daemon's data root")->callback([opts] { Simple(*opts, "list"); });
  CLI::App* watch = cap->add_subcommand("watch", "follow the running capture");
  watch->callback([opts] {
    capture::DaemonClient client(SocketOf(*opts));
    const nlohmann::json reply = client.Call({{"cmd", "watch"}});
    Check(reply);
    if (reply.value("state", "idle") == "idle") {
      std::cout << "photorigd is idle" << std::endl;
      return;
    }
    opts->name = reply.value("name", "");
    Follow(client, *opts);
  });
}

}  // namespace photorig::cli
