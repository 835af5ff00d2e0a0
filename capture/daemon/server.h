#pragma once
// photorigd's server: a Unix socket (mode 0660) served by one poll() loop; one job at a
// time (a capture, a resume or an LED test) on a worker thread; events fanned out to the
// clients that watch. Malformed, oversized or unknown requests get an error reply and the
// daemon keeps running. Captures live in data_root/<name>, names checked. The LEDs are
// switched off on every exit path: job end, abort, SIGINT/SIGTERM, exceptions (and, past a
// LED's max on-time, by the SafeLedDriver watchdog).

#include <atomic>
#include <filesystem>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "capture/backend.h"
#include "capture/capture_job.h"
#include "rig-config/rig.h"

namespace photorig::capture {

struct DaemonOptions {
  std::filesystem::path socket_path;  // empty = DefaultSocketPath()
  std::filesystem::path data_root;    // empty = DefaultDataRoot(); created when absent
  SequencerOptions sequencer;         // usually SequencerOptionsFromRig()
  CaptureWriterOptions writer;
  int max_clients = 32;  // further connections are refused with an error line
  std::size_t max_request_bytes = 64 * 1024;
  double led_test_ms = 300;  // default on-time per LED of "leds test"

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

 private:
  struct Client;
  void Accept();
  void ReadClient(Client& c);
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
  int listen_fd_ = -1;
  int event_pipe_[2] = {-1, -1};
  std::vector<std::unique_ptr<Client>> clients_;

  mutable std::mutex mutex_;            // guards the fields below
  std::vector<nlohmann::json> events_;  // posted by the job thread, sent by the loop
  std::string job_kind_;                // "" (idle), "capture", "resume", "leds-test"
  std::string job_name_;
  nlohmann::json last_progress_ = nlohmann::json::object();
  nlohmann::json last_result_ = nlohmann::json::object();
  std::atomic<bool> abort_{false};
  std::atomic<bool> job_done_{false};
  std::thread job_;
};

}  // namespace photorig::capture
