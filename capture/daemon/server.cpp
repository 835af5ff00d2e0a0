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
#include <chrono>
#include <cstring>

#include "capture/daemon/protocol.h"
#include "core/capture_set.h"
#include "core/error.h"
#include "core/json_util.h"
#include "core/log.h"

namespace photorig::capture {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// One loop turn serves a client at most this many requests or this long (then the others).
constexpr int kRequestsPerTurn = 64;
constexpr auto kTurnBudget = std::chrono::milliseconds(2);
constexpr std::size_t kReadChunk = 64 * 1024;  // bytes read from one client per turn, at most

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
  int fd = -1;      // -1: ServeForTesting's client
  std::string in;   // received, not yet handled; at most max_request_bytes + kReadChunk
  std::string out;  // to send, from out_sent on
  std::size_t out_sent = 0;
  bool watching = false;
  bool discarding = false;  // inside an oversized line: drop bytes up to the next newline
  bool closing = false;     // no more requests read; closed once `out` is flushed
  bool peer_gone = false;   // hung up: what is left of its input is served, replies dropped
  std::size_t Unsent() const { return out.size() - out_sent; }
  bool HasRequest() const { return in.find('\n') != std::string::npos; }  // a complete line waits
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
  if (max_reply_backlog < 4096) {
    if (why) *why = "max_reply_backlog: must be ≥ 4096";
    return false;
  }
  if (max_output_bytes < max_reply_backlog) {
    if (why) *why = "max_output_bytes: must be ≥ max_reply_backlog";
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
  root_ = DirFd::OpenRoot(options_.data_root);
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
  for (auto& c : clients_) {
    if (c->fd >= 0) ::close(c->fd);
  }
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
  PHOTORIG_LOG(kInfo) << "listening on " << path << ", data root " << options_.data_root.string();

  bool stopping = false;
  bool more = false;  // requests left over by a turn's budget: poll without waiting
  while (!stopping) {
    std::vector<pollfd> fds;
    fds.push_back({listen_fd_, POLLIN, 0});
    fds.push_back({stop_pipe[0], POLLIN, 0});
    fds.push_back({event_pipe_[0], POLLIN, 0});
    for (auto& c : clients_) {
      const short events = static_cast<short>((WantsRead(*c) ? POLLIN : 0) | (c->Unsent() > 0 ? POLLOUT : 0));
      fds.push_back({c->fd, events, 0});
    }
    const int r = ::poll(fds.data(), fds.size(), more ? 0 : 200);
    if (r < 0 && errno != EINTR) core::ThrowErrno("poll");
    if (fds[1].revents & POLLIN) stopping = true;
    if (fds[2].revents & POLLIN) {
      char buf[256];
      while (::read(event_pipe_[0], buf, sizeof(buf)) > 0) {
      }
    }
    DrainEvents();
    if (fds[0].revents & POLLIN) Accept();
    more = false;
    for (std::size_t i = 3; i < fds.size(); ++i) {
      Client& c = *clients_[i - 3];
      if (fds[i].revents & (POLLHUP | POLLERR)) {
        // Nobody reads what we would send; the requests it sent before hanging up still run.
        c.peer_gone = true;
        c.out.clear();
        c.out_sent = 0;
      }
      if ((fds[i].revents & (POLLIN | POLLHUP | POLLERR)) && WantsRead(c)) ReadClient(c);
      ServeRequests(c, false);
      Flush(c);
      if (c.HasRequest() && c.Unsent() < options_.max_reply_backlog) more = true;
    }
    clients_.erase(std::remove_if(clients_.begin(), clients_.end(),
                                  [](const std::unique_ptr<Client>& c) {
                                    if (c->closing && c->Unsent() == 0 && !c->HasRequest()) {
                                      ::close(c->fd);
                                      return true;
                                    }
                                    return false;
                                  }),
                   clients_.end());
  }
  PHOTORIG_LOG(kInfo) << "stopping";
  abort_ = true;
  if (job_.joinable()) job_.join();
  DrainEvents();
  backend_->leds()->AllOff();
  for (auto& c : clients_) Flush(*c);
  g_stop_fd.store(-1);
  ::close(stop_pipe[0]);
  ::close(stop_pipe[1]);
  return 0;
}

void Daemon::Accept() {
  for (;;) {
    const int fd = ::accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC | SOCK_NONBLOCK);
    if (fd < 0) return;
    if (static_cast<int>(clients_.size()) >= options_.max_clients) {
      // Refused: one reply (a fresh socket's buffer takes it whole), nothing read, closed.
      const std::string line = ErrorReply("", "too_many_clients",
                                          "photorigd serves at most " + std::to_string(options_.max_clients) +
                                              " clients; this connection is closed unread")
                                   .dump() +
                               "\n";
      [[maybe_unused]] const ssize_t n = ::send(fd, line.data(), line.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
      ::close(fd);
      continue;
    }
    auto c = std::make_unique<Client>();
    c->fd = fd;
    clients_.push_back(std::move(c));
  }
}

bool Daemon::WantsRead(const Client& c) const {
  return !c.closing && c.Unsent() < options_.max_reply_backlog && c.in.size() <= options_.max_request_bytes;
}

void Daemon::ReadClient(Client& c) {
  // One chunk per turn: the rest waits in the kernel (whose buffer, once full, blocks the
  // sender) while the other clients are served.
  const std::size_t had = c.in.size();
  c.in.resize(had + kReadChunk);
  const ssize_t n = ::recv(c.fd, c.in.data() + had, kReadChunk, MSG_DONTWAIT);
  c.in.resize(had + static_cast<std::size_t>(std::max<ssize_t>(n, 0)));
  if (n == 0 || (n < 0 && errno != EAGAIN && errno != EINTR)) {
    // End of input: what it sent is served below, then the connection closes.
    c.closing = true;
    if (n < 0) c.peer_gone = true;
  }
}

void Daemon::ServeRequests(Client& c, bool unbounded) {
  const auto start = std::chrono::steady_clock::now();
  int served = 0;
  std::size_t pos = 0;
  for (;;) {
    const std::size_t nl = c.in.find('\n', pos);
    if (nl == std::string::npos) {
      if (c.in.size() - pos > options_.max_request_bytes) {
        if (!c.discarding) {
          Reply(c, ErrorReply("", "too_large",
                              "request longer than " + std::to_string(options_.max_request_bytes) + " bytes"));
        }
        c.discarding = true;
        pos = c.in.size();
      }
      break;
    }
    if (!unbounded && (c.Unsent() >= options_.max_reply_backlog || served >= kRequestsPerTurn ||
                       std::chrono::steady_clock::now() - start > kTurnBudget)) {
      break;  // the next turn goes on (at once, or when POLLOUT says the client read)
    }
    std::string line = c.in.substr(pos, nl - pos);
    pos = nl + 1;
    if (c.discarding) {
      c.discarding = false;
      continue;
    }
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) continue;
    ++served;
    if (line.size() > options_.max_request_bytes) {
      Reply(c, ErrorReply("", "too_large",
                          "request longer than " + std::to_string(options_.max_request_bytes) + " bytes"));
      continue;
    }
    Handle(c, line);
  }
  c.in.erase(0, pos);
}

void Daemon::Flush(Client& c) {
  if (c.fd < 0 || c.Unsent() == 0) return;
  const ssize_t n = ::send(c.fd, c.out.data() + c.out_sent, c.Unsent(), MSG_NOSIGNAL | MSG_DONTWAIT);
  if (n > 0) {
    c.out_sent += static_cast<std::size_t>(n);
  } else if (n < 0 && errno != EAGAIN && errno != EINTR) {
    c.peer_gone = true;
    c.closing = true;
  }
  if (c.peer_gone || c.out_sent == c.out.size()) {
    c.out.clear();
    c.out_sent = 0;
  } else if (c.out_sent > kReadChunk) {
    c.out.erase(0, c.out_sent);
    c.out_sent = 0;
  }
}

void Daemon::Reply(Client& c, const json& j) {
  if (c.peer_gone) return;
  c.out += j.dump(-1, ' ', false, json::error_handler_t::replace) + "\n";
}

void Daemon::Broadcast(const json& j) {
  for (auto& c : clients_) {
    if (!c->watching || c->closing || c->peer_gone) continue;
    Reply(*c, j);
    if (c->Unsent() > options_.max_output_bytes) {
      PHOTORIG_LOG(kWarning) << "a watching client has not read " << c->Unsent()
                             << " bytes of events; disconnecting it";
      c->peer_gone = true;  // drop what it did not read and what it sent
      c->closing = true;
      c->in.clear();
      c->out.clear();
      c->out_sent = 0;
    }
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
  if (!job_kind_.empty() && abort_) s["stopping"] = true;
  if (!last_progress_.empty()) s["progress"] = last_progress_;
  if (!last_result_.empty()) s["last_result"] = last_result_;
  s["leds_lit"] = backend_->leds()->Lit();
  return s;
}

json Daemon::List() const {
  json captures = json::array();
  std::error_code ec;
  std::vector<std::string> names;
  for (const auto& entry : fs::directory_iterator(options_.data_root, ec)) {
    if (entry.is_directory(ec) && !entry.is_symlink(ec)) names.push_back(entry.path().filename().string());
  }
  std::sort(names.begin(), names.end());
  std::string running;
  std::map<std::string, json> ended;
  {
    std::lock_guard lock(mutex_);
    if (job_kind_ == "capture" || job_kind_ == "resume") running = job_name_;
    ended = ended_;
  }
  for (const auto& name : names) {
    json item = {{"name", name}};
    try {
      const DirFd dir = root_.OpenDir(name, false);
      const fs::path shown = dir.path() / "capture.json";
      const core::CaptureSet set =
          core::CaptureSetFromJson(core::JsonReader::Parse(dir.ReadFile("capture.json"), shown), shown);
      item["complete"] = set.complete;
      item["frames"] = set.frames.size();
      item["states"] = set.states.size();
      item["created"] = set.created;
      if (set.extra.contains("photorig_capture") && set.extra["photorig_capture"].is_object()) {
        const json& info = set.extra["photorig_capture"];
        const json status = info.value("status", json(""));
        item["status"] = status.is_string() ? status.get<std::string>() : "";
        if (info.contains("error") && info["error"].is_string()) item["error"] = info["error"];
      }
      if (item.value("status", "") == "running" && name != running) {
        // capture.json could not record how the run ended: a full disk (this daemon knows
        // the outcome), or the daemon was killed (nobody does).
        if (const auto e = ended.find(name); e != ended.end()) {
          const std::string result = e->second.value("result", "failed");
          item["status"] = result == "incomplete" ? "aborted" : result;
          item["error"] = e->second.value("error", "");
        } else {
          item["status"] = "interrupted";
          item["error"] =
              "the run ended without recording its end in capture.json (photorigd stopped, or the disk was "
              "full); resume it";
        }
      }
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
      if (job_kind_.empty() || job_done_)
        return reply(ErrorReply(cmd, "not_running", "nothing to abort: no job is running"));
      if (abort_) {
        return reply(ErrorReply(cmd, "not_running",
                                "nothing to abort: " + job_kind_ + (job_name_.empty() ? "" : " '" + job_name_ + "'") +
                                    " is already stopping"));
      }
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
      const DirFd::Kind kind = root_.KindOf(name);
      if (kind == DirFd::Kind::kSymlink) return reply(ErrorReply(cmd, "bad_name", "'" + name + "' is a symbolic link"));
      if (cmd == "start" && kind != DirFd::Kind::kMissing)
        return reply(
            ErrorReply(cmd, "exists", "a capture named '" + name + "' exists (resume it, or choose another name)"));
      if (cmd == "resume") {
        if (kind != DirFd::Kind::kDirectory)
          return reply(ErrorReply(cmd, "not_found", "no capture named '" + name + "'"));
        // Nothing in it may lead out of the data root (the job checks again as it opens them).
        const DirFd d = root_.OpenDir(name, false);
        for (const char* entry : {"capture.json", "frames"}) {
          const DirFd::Kind k = d.KindOf(entry);
          const DirFd::Kind want = std::string(entry) == "frames" ? DirFd::Kind::kDirectory : DirFd::Kind::kFile;
          if (k != DirFd::Kind::kMissing && k != want) {
            return reply(
                ErrorReply(cmd, "unsafe_path",
                           "'" + name + "/" + entry + "' is " +
                               (k == DirFd::Kind::kSymlink ? "a symbolic link" : "not a plain file or folder") +
                               "; photorigd writes only under its data root and follows no link there"));
          }
        }
      }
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
      } else if (!options_.run_captures) {
        finished["result"] = "not run";
      } else {
        CaptureJobOptions jo;
        jo.root = options_.data_root;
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
      if (kind != "leds-test") {
        if (ended_.size() >= 1000) ended_.erase(ended_.begin());
        ended_[name] = finished;
      }
    }
    job_done_ = true;
    PostEvent(finished);
  });
}

std::string Daemon::ServeForTesting(std::string_view bytes) {
  auto owned = std::make_unique<Client>();
  Client* c = owned.get();
  clients_.push_back(std::move(owned));  // so that events reach it when it watches
  c->in.assign(bytes.data(), bytes.size());
  c->closing = true;  // end of input after `bytes`
  std::string sent;
  for (;;) {
    ServeRequests(*c, true);
    DrainEvents();
    if (!c->HasRequest()) break;
  }
  abort_ = true;
  if (job_.joinable()) job_.join();
  DrainEvents();
  sent = c->out;
  clients_.erase(std::find_if(clients_.begin(), clients_.end(), [&](const auto& p) { return p.get() == c; }));
  return sent;
}

}  // namespace photorig::capture
