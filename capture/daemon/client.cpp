#include "capture/daemon/client.h"

#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "core/error.h"

namespace photorig::capture {

DaemonClient::DaemonClient(const std::filesystem::path& socket) {
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  const std::string path = socket.string();
  if (path.size() >= sizeof(addr.sun_path)) core::ThrowErrno("socket path too long: " + path, ENAMETOOLONG);
  std::memcpy(addr.sun_path, path.c_str(), path.size() + 1);
  fd_ = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd_ < 0) core::ThrowErrno("socket");
  if (::connect(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
    const int err = errno;
    ::close(fd_);
    fd_ = -1;
    core::ThrowErrno("cannot reach photorigd at " + path + " (is it running? --socket sets the path)", err);
  }
}

DaemonClient::~DaemonClient() {
  if (fd_ >= 0) ::close(fd_);
}

void DaemonClient::Send(const nlohmann::json& request) { SendRaw(request.dump() + "\n"); }

void DaemonClient::SendRaw(std::string_view bytes) {
  while (!bytes.empty()) {
    const ssize_t n = ::send(fd_, bytes.data(), bytes.size(), MSG_NOSIGNAL);
    if (n < 0) {
      if (errno == EINTR) continue;
      core::ThrowErrno("send to photorigd");
    }
    bytes.remove_prefix(static_cast<std::size_t>(n));
  }
}

bool DaemonClient::Receive(nlohmann::json* message, std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    const auto nl = in_.find('\n');
    if (nl != std::string::npos) {
      const std::string line = in_.substr(0, nl);
      in_.erase(0, nl + 1);
      *message = nlohmann::json::parse(line, nullptr, false);
      if (message->is_discarded()) core::ThrowErrno("photorigd sent a malformed line", EPROTO);
      return true;
    }
    const auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) return false;
    pollfd p{fd_, POLLIN, 0};
    const int r = ::poll(&p, 1, static_cast<int>(left.count()));
    if (r < 0) {
      if (errno == EINTR) continue;
      core::ThrowErrno("poll photorigd socket");
    }
    if (r == 0) return false;
    char buf[8192];
    const ssize_t n = ::recv(fd_, buf, sizeof(buf), 0);
    if (n < 0) {
      if (errno == EINTR || errno == EAGAIN) continue;
      core::ThrowErrno("recv from photorigd");
    }
    if (n == 0) core::ThrowErrno("photorigd closed the connection", ECONNRESET);
    in_.append(buf, static_cast<std::size_t>(n));
  }
}

nlohmann::json DaemonClient::Call(const nlohmann::json& request, std::chrono::milliseconds timeout) {
  try {
    Send(request);
  } catch (const core::SystemError& e) {
    // A refused connection (too_many_clients) is closed unread: its one reply is still here.
    if (e.code() != EPIPE && e.code() != ECONNRESET) throw;
    nlohmann::json m;
    if (Receive(&m, std::chrono::milliseconds(1000)) && m.contains("reply")) return m;
    throw;
  }
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    const auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    nlohmann::json m;
    if (left.count() <= 0 || !Receive(&m, left)) core::ThrowErrno("no reply from photorigd", ETIMEDOUT);
    if (m.contains("reply")) return m;
  }
}

}  // namespace photorig::capture
