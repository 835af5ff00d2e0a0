#pragma once
// A client of photorigd (the `photorig capture` and `photorig leds` commands, and tests).

#include <chrono>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

namespace photorig::capture {

class DaemonClient {
 public:
  // Connects to the daemon's socket; core::SystemError (ENOENT, ECONNREFUSED, ...) naming
  // the socket when no daemon listens there.
  explicit DaemonClient(const std::filesystem::path& socket);
  ~DaemonClient();
  DaemonClient(const DaemonClient&) = delete;
  DaemonClient& operator=(const DaemonClient&) = delete;

  void Send(const nlohmann::json& request);
  // Raw bytes (tests send malformed requests with it).
  void SendRaw(std::string_view bytes);
  // The next line from the daemon, parsed. false on timeout; SystemError(ECONNRESET) when
  // the daemon closed the connection.
  bool Receive(nlohmann::json* message, std::chrono::milliseconds timeout);
  // Sends a request and waits for its reply (event lines received meanwhile are dropped);
  // SystemError(ETIMEDOUT) when none comes in time.
  nlohmann::json Call(const nlohmann::json& request,
                      std::chrono::milliseconds timeout = std::chrono::milliseconds(10000));

 private:
  int fd_ = -1;
  std::string in_;
};

}  // namespace photorig::capture
