#pragma once
// photorigd's server: a Unix socket (mode 0660) served by one poll() loop; one job at a
// time (a capture, a resume or an LED test) on a worker thread; events fanned out to the
// clients that watch. Malformed, oversized or unknown requests get an error reply and the
// daemon keeps running. Captures live in data_root/<name>, names checked, nothing written
// through a symbolic link (capture/dir_fd.h). The LEDs are switched off on every exit path:
// job end, abort, SIGINT/SIGTERM, exceptions (and, past a LED's max on-time, by the
// SafeLedDriver watchdog).
//
// Bounds per client (docs/capture.md, "What one client can do"): input is read 64 KiB at a
// time and at most max_request_bytes of an unfinished line are kept; a client whose unsent
// replies reach max_reply_backlog is not read again until it has read them (back-pressure:
// its writes then block in the kernel); one loop turn serves a client at most 64 requests
// or 2 ms, so every other client is served within a turn; a watcher whose unsent events
// pass max_output_bytes is disconnected. A connection beyond max_clients gets one
// too_many_clients reply and is closed unread.

#include <atomic>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include "capture/backend.h"
#include "capture/capture_job.h"
#include "capture/dir_fd.h"
#include "rig-config/rig.h"

namespace photorig::capture {

struct DaemonOptions {
  std::filesystem::path socket_path;  // empty = DefaultSocketPath()
  std::filesystem::path data_root;    // empty = DefaultDataRoot(); created when absent
  SequencerOptions sequencer;         // usually SequencerOptionsFromRig()
  CaptureWriterOptions writer;
  int max_clients = 32;  // further connections get one error line and are closed unread
  std::size_t max_request_bytes = 64 * 1024;
  // Unsent reply bytes of one client at which its requests stop being read, ≥ 4096.
  std::size_t max_reply_backlog = 256 * 1024;
  // Unsent bytes of one client at which it is disconnected (a watcher that never reads
  // events), ≥ max_reply_backlog.
  std::size_t max_output_bytes = 1u << 20;
  double led_test_ms = 300;  // default on-time per LED of "leds test"
  // false (fuzzing): start and resume are checked and answered as usual, but their job
  // touches neither camera nor disk and finishes at once with result "not run".
  bool run_captures = true;

  bool IsValid(std::string* why) const;
};

class Daemon {
 public:
  Daemon(const rigconfig::Rig& rig, Backend* backend, DaemonOptions options);
  ~Daemon();

  // Binds the socket (a stale socket file left by a killed daemon is replaced; a live one
  // is an error EADDRINUSE), then serves until RequestStop() or a stop signal. Returns 0.
  int Run();
  // Async-signal-safe: asks every running daemon in the process to stop.
  static void RequestStop();
  // Installs SIGINT/SIGTERM handlers that call RequestStop(), and ignores SIGPIPE.
  static void InstallSignalHandlers();

  // Tests and fuzzing, without a socket: serves `bytes` as one client's input (every complete
  // request, as Run() would, events included) and returns what the daemon would send back;
  // then stops and joins any job it started, so each call begins idle.
  std::string ServeForTesting(std::string_view bytes);

 private:
  struct Client;
  void Accept();
  void ReadClient(Client& c);
  // Handles the complete requests buffered for `c` within one turn's budget (or all of them
  // when `unbounded`).
  void ServeRequests(Client& c, bool unbounded);
  void Flush(Client& c);
  bool WantsRead(const Client& c) const;
  void Handle(Client& c, const std::string& line);
  void Reply(Client& c, const nlohmann::json& j);
  void Broadcast(const nlohmann::json& j);
  void StartJob(const std::string& kind, const std::string& name, nlohmann::json args);
  void DrainEvents();
  void PostEvent(nlohmann::json event);
  nlohmann::json Status() const;
  nlohmann::json List() const;

  rigconfig::Rig rig_;
  Backend* backend_;
  DaemonOptions options_;
  DirFd root_;  // options_.data_root, held open
  int listen_fd_ = -1;
  int event_pipe_[2] = {-1, -1};
  std::vector<std::unique_ptr<Client>> clients_;

  mutable std::mutex mutex_;            // guards the fields below
  std::vector<nlohmann::json> events_;  // posted by the job thread, sent by the loop
  std::string job_kind_;                // "" (idle), "capture", "resume", "leds-test"
  std::string job_name_;
  nlohmann::json last_progress_ = nlohmann::json::object();
  nlohmann::json last_result_ = nlohmann::json::object();
  // How this daemon's runs ended, by capture name ("result", "error"): `list` reports them
  // when capture.json could not record the end (a full disk).
  std::map<std::string, nlohmann::json> ended_;
  std::atomic<bool> abort_{false};
  std::atomic<bool> job_done_{false};
  std::thread job_;
};

}  // namespace photorig::capture
