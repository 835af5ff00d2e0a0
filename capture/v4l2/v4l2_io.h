#pragma once
// The thin seam under the V4L2 backend: the five system calls it makes. Each behaves like
// the call it wraps (returns -1 / MAP_FAILED and sets errno). SystemV4l2Io calls the
// kernel; FakeV4l2Device (fake_v4l2_device.h) follows the kernel's rules in memory.

#include <poll.h>
#include <sys/types.h>

#include <cstddef>
#include <memory>
#include <string>

namespace photorig::capture {

class V4l2Io {
 public:
  virtual ~V4l2Io() = default;
  virtual int Open(const std::string& path, int flags) = 0;
  virtual int Close(int fd) = 0;
  virtual int Ioctl(int fd, unsigned long request, void* arg) = 0;
  virtual void* Mmap(std::size_t length, int prot, int flags, int fd, off_t offset) = 0;
  virtual int Munmap(void* address, std::size_t length) = 0;
  virtual int Poll(pollfd* fds, nfds_t count, int timeout_ms) = 0;
};

// The kernel.
std::unique_ptr<V4l2Io> MakeSystemV4l2Io();

}  // namespace photorig::capture
