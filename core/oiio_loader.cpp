// Loads libphotorig_oiio.so (core/oiio_module.h) on first use.
#include <dlfcn.h>
#include <unistd.h>

#include <cerrno>
#include <filesystem>
#include <mutex>
#include <string>
#include <vector>

#include "core/error.h"
#include "core/oiio_module.h"

namespace photorig::core::oiio {
namespace {

constexpr const char* kModuleName = "libphotorig_oiio.so";

std::vector<std::string> Candidates() {
  std::vector<std::string> paths;
  if (const char* env = std::getenv("PHOTORIG_OIIO_MODULE"); env && *env) paths.push_back(env);
#ifdef PHOTORIG_OIIO_MODULE_PATH
  paths.push_back(PHOTORIG_OIIO_MODULE_PATH);
#endif
  std::error_code ec;
  const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    paths.push_back((exe.parent_path() / kModuleName).string());
    paths.push_back((exe.parent_path().parent_path() / "lib" / kModuleName).string());
  }
  paths.push_back(kModuleName);  // the library search path
  return paths;
}

Backend* Load(std::string* why) {
  for (const std::string& path : Candidates()) {
    if (path.find('/') != std::string::npos && !std::filesystem::exists(path)) continue;
    void* handle = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
    if (!handle) {
      *why += std::string("; ") + dlerror();
      continue;
    }
    auto* factory = reinterpret_cast<Backend* (*)()>(dlsym(handle, "PhotorigOiioBackend"));
    Backend* backend = factory ? factory() : nullptr;
    if (backend && backend->version() == kInterfaceVersion) return backend;  // stays loaded
    *why += "; " + path + ": not a photorig OIIO module of interface version " + std::to_string(kInterfaceVersion);
    dlclose(handle);
  }
  return nullptr;
}

}  // namespace

Backend& Get() {
  static std::once_flag once;
  static Backend* backend = nullptr;
  static std::string why;
  std::call_once(once, [] { backend = Load(&why); });
  if (!backend)
    ThrowErrno(std::string("cannot load photorig's OpenImageIO module ") + kModuleName +
                   " (needed for this image format; set PHOTORIG_OIIO_MODULE to its path)" + why,
               ENOENT);
  return *backend;
}

}  // namespace photorig::core::oiio
