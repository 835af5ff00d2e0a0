#include "capture/daemon/server.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>

#include "capture/daemon/protocol.h"
#include "core/capture_set.h"
#include "core/error.h"
#include "core/log.h"

namespace photorig::capture {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::atomic<int> g_stop_fd{-1};
std::atomic<bool> g_stop{false};

void OnSignal(int) {
  g_stop.store(true);
  const int fd = g_stop_fd.load();
  if (fd >= 0) {
    const char c = 's';
    [[maybe_unused]] const ssize_t n = ::write(fd, &c, 1);
  }
}

}  // namespace

struct Daemon::Client {
  int fd = -1;
  std::string in;
  std::string out;
  bool watching = false;
  bool discarding = false;  // inside an oversized line: drop bytes up to the next newline
  bool closing = false;     // close once `out` is flushed
};

bool DaemonOptions::IsValid(std::string* why) const {
  if (max_clients < 1) {
    if (why) *why = "max_clients: must be ≥ 1";
    return false;
  }
  if (max_request_bytes < 64) {
    if (why) *why = "max_request_bytes: must be ≥ 64";
    return false;
  }
  if (!(led_test_ms > 0)) {
    if (why) *why = "led_test_ms: must be > 0";
    return false;
  }
  return sequencer.IsValid(why) && writer.IsValid(why);
}

void Daemon::RequestStop() { OnSignal(0); }

void Daemon::InstallSignalHandlers() {
  struct sigaction sa {};
  sa.sa_handler = OnSignal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
  signal(SIGPIPE, SIG_IGN);
}

Daemon::Daemon(const rigconfig::Rig& rig, Backend* backend, DaemonOptions options)
    : rig_(rig), backend_(backend), options_(std::move(options)) {
  std::string why;
  if (!options_.IsValid(&why)) throw core::InputError({"", 0, 0, "daemon"}, why);
  if (options_.socket_path.empty()) options_.socket_path = DefaultSocketPath();
  if (options_.data_root.empty()) options_.data_root = DefaultDataRoot();
  fs::create_directories(options_.data_root);
  options_.data_root = fs::canonical(options_.data_root);
  if (::pipe2(event_pipe_, O_CLOEXEC | O_NONBLOCK) != 0) core::ThrowErrno("pipe");
}

Daemon::~Daemon() {
  abort_ = true;
  if (job_.joinable()) job_.join();
  try {
    backend_->leds()->AllOff();
  } catch (const std::exception& e) {
    PHOTORIG_LOG(kError) << "could not switch the LEDs off: " << e.what();
  }
  for (auto& c : clients_) ::close(c->fd);
  if (listen_fd_ >= 0) {
    ::close(listen_fd_);
    std::error_code ec;
    fs::remove(options_.socket_path, ec);
  }
  g_stop_fd.store(-1);
  for (int fd : event_pipe_) {
    if (fd >= 0) ::close(fd);
  }
}

int Daemon::Run() {
  // The socket.
  const std::string path = options_.socket_path.string();
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  if (path.size() >= sizeof(addr.sun_path)) core::ThrowErrno("socket path too long: " + path, ENAMETOOLONG);
  std::memcpy(addr.sun_path, path.c_str(), path.size() + 1);
  if (options_.socket_path.has_parent_path()) fs::create_directories(options_.socket_path.parent_path());
  if (fs::exists(fs::symlink_status(options_.socket_path))) {
    // A live daemon answers; a stale socket (killed daemon) refuses: replace it.
    const int probe = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    const bool live = ::connect(probe, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0;
    ::close(probe);
    if (live) core::ThrowErrno("another photorigd listens on " + path, EADDRINUSE);
    if (!fs::is_socket(fs::symlink_status(options_.socket_path))) {
      core::ThrowErrno(path + " exists and is not a socket; not replacing it", EEXIST);
    }
    fs::remove(options_.socket_path);
  }
  listen_fd_ = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
  if (listen_fd_ < 0) core::ThrowErrno("socket");
  const mode_t old_mask = ::umask(0117);  // the socket is created 0660
  const int bound = ::bind(listen_fd_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr));
  const int bind_err = errno;
  ::umask(old_mask);
  if (bound != 0) core::ThrowErrno("bind " + path, bind_err);
  if (::chmod(path.c_str(), 0660) != 0) core::ThrowErrno("chmod " + path);
  if (::listen(listen_fd_, 16) != 0) core::ThrowErrno("listen " + path);

  int stop_pipe[2];
  if (::pipe2(stop_pipe, O_CLOEXEC | O_NONBLOCK) != 0) core::ThrowErrno("pipe");
  g_stop_fd.store(stop_pipe[1]);
  if (g_stop.load()) OnSignal(0);
  PHOTORIG_LOG(kInfo) << "photorigd: listening on " << path << ", data root " << options_.data_root.string();

  bool stopping = false;
  while (!stopping) {
    std::vector<pollfd> fds;
    fds.push_back({listen_fd_, POLLIN, 0});
    fds.push_back({stop_pipe[0], POLLIN, 0});
    fds.push_back({event_pipe_[0], POLLIN, 0});
    for (auto& c : clients_) {
      fds.push_back({c->fd, static_cast<short>(POLLIN | (c->out.empty() ? 0 : POLLOUT)), 0});
    }
    const int r = ::poll(fds.data(), fds.size(), 200);
    if (r < 0 && errno != EINTR) core::ThrowErrno("poll");
    if (fds[1].revents & POLLIN) stopping = true;
    if (fds[2].revents & POLLIN) {
      char buf[256];
      while (::read(event_pipe_[0], buf, sizeof(buf)) > 0) {
      }
    }
    DrainEvents();
    if (fds[0].revents & POLLIN) Accept();
    for (std::size_t i = 3; i < fds.size(); ++i) {
      Client& c = *clients_[i - 3];
      if (fds[i].revents & (POLLIN | POLLHUP | POLLERR)) ReadClient(c);
      if (!c.out.empty() && c.fd >= 0) {
        const ssize_t n = ::send(c.fd, c.out.data(), c.out.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
        if (n > 0) {
          c.out.erase(0, static_cast<std::size_t>(n));
        } else if (n < 0 && errno != EAGAIN && errno != EINTR) {
          c.closing = true;
          c.out.clear();
        }
      }
      if (c.out.size() > (8u << 20)) {  // a client that never reads: drop it
        c.closing = true;
        c.out.clear();
      }
    }
    clients_.erase(std::remove_if(clients_.begin(), clients_.end(),
                                  [](const std::unique_ptr<Client>& c) {
                                    if (c->closing && c->out.empty()) {
                                      ::close(c->fd);
                                      return true;
                                    }
                                    return false;
                                  }),
                   clients_.end());
  }
  PHOTORIG_LOG(kInfo) << "photorigd: stopping";
  abort_ = true;
  if (job_.joinable()) job_.join();
  DrainEvents();
  backend_->leds()->AllOff();
  for (auto& c : clients_) {
    if (!c->out.empty()) [[maybe_unused]]
      auto n = ::send(c->fd, c->out.data(), c->out.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
  }
  g_stop_fd.store(-1);
  ::close(stop_pipe[0]);
  ::close(stop_pipe[1]);
  return 0;
}

void Daemon::Accept() {
  for (;;) {
    const int fd = ::accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC | SOCK_NONBLOCK);
    if (fd < 0) return;
    auto c = std::make_unique<Client>();
    c->fd = fd;
    if (static_cast<int>(clients_.size()) >= options_.max_clients) {
      Reply(*c, ErrorReply("", "too_many_clients",
                           "photorigd serves at most " + std::to_string(options_.max_clients) + " clients"));
      c->closing = true;
    }
    clients_.push_back(std::move(c));
  }
}

void Daemon::ReadClient(Client& c) {
  char buf[16384];
  for (;;) {
    const ssize_t n = ::recv(c.fd, buf, sizeof(buf), MSG_DONTWAIT);
    if (n == 0) {
      c.closing = true;
      c.out.clear();
      return;
    }
    if (n < 0) {
      if (errno == EAGAIN || errno == EINTR) break;
      c.closing = true;
      c.out.clear();
      return;
    }
    std::size_t start = 0;
    for (ssize_t i = 0; i < n; ++i) {
      if (buf[i] != '\n') continue;
      if (c.discarding) {
        c.discarding = false;
      } else {
        c.in.append(buf + start, static_cast<std::size_t>(i) - start);
        std::string line;
        line.swap(c.in);
        if (!line.empty() && line.back() == '\r') line.pop_back();
        if (!line.empty()) Handle(c, line);
      }
      start = static_cast<std::size_t>(i) + 1;
    }
    if (!c.discarding) c.in.append(buf + start, static_cast<std::size_t>(n) - start);
    if (c.in.size() > options_.max_request_bytes) {
      Reply(c, ErrorReply("", "too_large",
                          "request longer than " + std::to_string(options_.max_request_bytes) + " bytes"));
      c.in.clear();
      c.discarding = true;
    }
  }
}

void Daemon::Reply(Client& c, const json& j) { c.out += j.dump(-1, ' ', false, json::error_handler_t::replace) + "\n"; }

void Daemon::Broadcast(const json& j) {
  for (auto& c : clients_) {
    if (c->watching && !c->closing) Reply(*c, j);
  }
}

void Daemon::PostEvent(json event) {
  {
    std::lock_guard lock(mutex_);
    events_.push_back(std::move(event));
  }
  const char c = 'e';
  [[maybe_unused]] const ssize_t n = ::write(event_pipe_[1], &c, 1);
}

void Daemon::DrainEvents() {
  std::vector<json> events;
  {
    std::lock_guard lock(mutex_);
    events.swap(events_);
  }
  for (const auto& e : events) Broadcast(e);
  if (job_done_.load()) {
    if (job_.joinable()) job_.join();
    job_done_ = false;
    std::lock_guard lock(mutex_);
    job_kind_.clear();
    job_name_.clear();
  }
}

json Daemon::Status() const {
  std::lock_guard lock(mutex_);
  json s = {{"reply", "status"},
            {"ok", true},
            {"version", kProtocolVersion},
            {"state", job_kind_.empty() ? "idle" : job_kind_},
            {"rig", rig_.name},
            {"data_root", options_.data_root.string()}};
  if (!job_name_.empty()) s["name"] = job_name_;
  if (!last_progress_.empty()) s["progress"] = last_progress_;
  if (!last_result_.empty()) s["last_result"] = last_result_;
  s["leds_lit"] = backend_->leds()->Lit();
  return s;
}

json Daemon::List() const {
  json captures = json::array();
  std::error_code ec;
  std::vector<fs::path> dirs;
  for (const auto& entry : fs::directory_iterator(options_.data_root, ec)) {
    if (entry.is_directory(ec) && !entry.is_symlink(ec)) dirs.push_back(entry.path());
  }
  std::sort(dirs.begin(), dirs.end());
  for (const auto& d : dirs) {
    json item = {{"name", d.filename().string()}};
    try {
      const core::CaptureSet set = core::ReadCaptureSet(d);
      item["complete"] = set.complete;
      item["frames"] = set.frames.size();
      item["states"] = set.states.size();
      item["created"] = set.created;
      if (set.extra.contains("photorig_capture")) item["status"] = set.extra["photorig_capture"].value("status", "");
    } catch (const std::exception& e) {
      item["error"] = e.what();
    }
    captures.push_back(item);
  }
  return {{"reply", "list"}, {"ok", true}, {"captures", captures}};
}

void Daemon::Handle(Client& c, const std::string& line) {
  const json req = json::parse(line, nullptr, false);
  if (req.is_discarded()) return Reply(c, ErrorReply("", "bad_json", "the request is not valid JSON"));
  if (!req.is_object()) return Reply(c, ErrorReply("", "bad_request", "a request is a JSON object with a \"cmd\""));
  if (!req.contains("cmd") || !req["cmd"].is_string()) {
    return Reply(c, ErrorReply("", "bad_request", "a request needs a string \"cmd\""));
  }
  const std::string cmd = req["cmd"].get<std::string>();
  auto reply = [&](json j) {
    if (req.contains("id")) j["id"] = req["id"];
    Reply(c, j);
  };
  auto busy = [&]() -> bool {
    std::lock_guard lock(mutex_);
    if (job_kind_.empty()) return false;
    reply(ErrorReply(cmd, "busy",
                     "photorigd is running " + job_kind_ + (job_name_.empty() ? "" : " '" + job_name_ + "'")));
    return true;
  };
  try {
    if (cmd == "ping") return reply({{"reply", cmd}, {"ok", true}, {"version", kProtocolVersion}});
    if (cmd == "status") return reply(Status());
    if (cmd == "list") return reply(List());
    if (cmd == "watch") {
      c.watching = true;
      json s = Status();
      s["reply"] = cmd;
      return reply(s);
    }
    if (cmd == "abort") {
      std::lock_guard lock(mutex_);
      if (job_kind_.empty()) return reply(ErrorReply(cmd, "not_running", "no capture is running"));
      abort_ = true;
      return reply({{"reply", cmd}, {"ok", true}, {"name", job_name_}});
    }
    if (cmd == "start" || cmd == "resume") {
      if (!req.contains("name") || !req["name"].is_string())
        return reply(ErrorReply(cmd, "bad_request", "\"name\" (a string) is required"));
      const std::string name = req["name"].get<std::string>();
      std::string why;
      if (!IsValidCaptureName(name, &why)) return reply(ErrorReply(cmd, "bad_name", why));
      const fs::path dir = options_.data_root / name;
      std::error_code ec;
      if (fs::is_symlink(fs::symlink_status(dir, ec)))
        return reply(ErrorReply(cmd, "bad_name", "'" + name + "' is a symbolic link"));
      if (cmd == "start" && fs::exists(dir))
        return reply(
            ErrorReply(cmd, "exists", "a capture named '" + name + "' exists (resume it, or choose another name)"));
      if (cmd == "resume" && !fs::is_directory(dir))
        return reply(ErrorReply(cmd, "not_found", "no capture named '" + name + "'"));
      if (busy()) return;
      c.watching = c.watching || req.value("watch", true);
      StartJob(cmd == "start" ? "capture" : "resume", name, json::object());
      return reply({{"reply", cmd}, {"ok", true}, {"name", name}, {"dir", dir.string()}});
    }
    if (cmd == "leds") {
      const std::string action = req.value("action", "");
      if (action == "off") {
        // Safety first: "off" always works; it aborts a running job.
        abort_ = true;
        {
          std::lock_guard lock(mutex_);
          if (job_kind_.empty()) backend_->leds()->AllOff();
        }
        return reply({{"reply", cmd}, {"ok", true}, {"action", action}});
      }
      if (action == "set" || action == "test") {
        std::vector<int> ids;
        if (req.contains("leds")) {
          if (!req["leds"].is_array()) return reply(ErrorReply(cmd, "bad_request", "\"leds\" is an array of LED ids"));
          for (const auto& v : req["leds"]) {
            if (!v.is_number_integer()) return reply(ErrorReply(cmd, "bad_request", "\"leds\" is an array of LED ids"));
            const int id = v.get<int>();
            if (rig_.FindLed(id) < 0)
              return reply(ErrorReply(cmd, "bad_led", "the rig has no LED " + std::to_string(id)));
            ids.push_back(id);
          }
        }
        if (busy()) return;
        if (action == "set") {
          backend_->leds()->Set(ids);
          return reply({{"reply", cmd}, {"ok", true}, {"action", action}, {"lit", backend_->leds()->Lit()}});
        }
        double ms = options_.led_test_ms;
        if (req.contains("ms")) {
          if (!req["ms"].is_number() || !(req["ms"].get<double>() > 0) || req["ms"].get<double>() > 60000) {
            return reply(ErrorReply(cmd, "bad_request", "\"ms\" is a number in (0, 60000]"));
          }
          ms = req["ms"].get<double>();
        }
        c.watching = true;
        StartJob("leds-test", "", {{"leds", ids}, {"ms", ms}});
        return reply({{"reply", cmd}, {"ok", true}, {"action", action}});
      }
      return reply(ErrorReply(cmd, "bad_request", "\"action\" is one of off, set, test"));
    }
    return reply(ErrorReply(cmd, "unknown_command",
                            "unknown cmd \"" + cmd + "\" (ping, status, watch, start, resume, abort, list, leds)"));
  } catch (const std::exception& e) {
    return reply(ErrorReply(cmd, "failed", e.what()));
  }
}

void Daemon::StartJob(const std::string& kind, const std::string& name, json args) {
  {
    std::lock_guard lock(mutex_);
    job_kind_ = kind;
    job_name_ = name;
    last_progress_ = json::object();
  }
  abort_ = false;
  job_done_ = false;
  job_ = std::thread([this, kind, name, args] {
    json finished = {{"event", "finished"}, {"kind", kind}, {"name", name}};
    try {
      if (kind == "leds-test") {
        std::vector<int> ids = args["leds"].get<std::vector<int>>();
        if (ids.empty()) {
          for (const auto& led : rig_.leds) ids.push_back(led.id);
        }
        const double ms = args["ms"].get<double>();
        LedOffGuard guard(backend_->leds());
        int done = 0;
        for (int id : ids) {
          if (abort_) break;
          backend_->leds()->Set({id});
          PostEvent({{"event", "progress"}, {"kind", kind}, {"led", id}, {"done", done}, {"total", ids.size()}});
          const auto until =
              std::chrono::steady_clock::now() + std::chrono::microseconds(static_cast<int64_t>(ms * 1000));
          while (!abort_ && std::chrono::steady_clock::now() < until)
            std::this_thread::sleep_for(std::chrono::milliseconds(2));
          ++done;
        }
        backend_->leds()->AllOff();
        finished["result"] = abort_ ? "aborted" : "complete";
      } else {
        CaptureJobOptions jo;
        jo.dir = options_.data_root / name;
        jo.resume = kind == "resume";
        jo.sequencer = options_.sequencer;
        jo.writer = options_.writer;
        LedOffGuard guard(backend_->leds());
        std::unique_ptr<FrameSource> camera = backend_->OpenCamera();
        auto progress = [&](const CaptureEvent& e) {
          if (e.phase == "switch") return;  // too chatty for clients
          json p = {{"event", "progress"}, {"kind", kind},     {"name", name},
                    {"phase", e.phase},    {"state", e.state}, {"state_name", e.state_name},
                    {"done", e.done},      {"total", e.total}};
          if (!e.message.empty()) p["message"] = e.message;
          {
            std::lock_guard lock(mutex_);
            last_progress_ = p;
          }
          PostEvent(p);
        };
        const CaptureJobSummary s = RunCaptureJob(rig_, backend_->leds(), camera.get(), jo, progress, &abort_);
        finished["result"] = s.result;
        finished["frames_on_disk"] = s.frames_on_disk;
        finished["states_total"] = s.states_total;
        finished["frames_dropped"] = s.sequence.frames_dropped;
        finished["report"] = s.BriefReport();
        if (!s.error.empty()) {
          finished["error"] = s.error;
          finished["errno"] = s.error_code;
        }
        PHOTORIG_LOG(kInfo) << s.BriefReport();
      }
    } catch (const std::exception& e) {
      finished["result"] = "failed";
      finished["error"] = e.what();
      PHOTORIG_LOG(kError) << kind << " '" << name << "' failed: " << e.what();
    }
    try {
      backend_->leds()->AllOff();
    } catch (const std::exception& e) {
      PHOTORIG_LOG(kError) << "could not switch the LEDs off: " << e.what();
    }
    {
      std::lock_guard lock(mutex_);
      last_result_ = finished;
    }
    job_done_ = true;
    PostEvent(finished);
  });
}

}  // namespace photorig::capture
