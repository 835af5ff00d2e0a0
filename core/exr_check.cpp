#include "core/exr_check.h"

#include <array>
#include <fstream>

#include "core/error.h"

namespace photorig::core {
namespace {

// A NUL-terminated name of at most `max` bytes (31, or 255 with long names).
bool ReadName(std::istream& in, std::size_t max, std::string* out) {
  out->clear();
  for (char c; in.get(c);) {
    if (c == '\0') return true;
    if (out->size() >= max) return false;
    out->push_back(c);
  }
  return false;
}

}  // namespace

bool ExrAttributesFit(std::istream& in, uint64_t size, std::string* why) {
  std::array<unsigned char, 8> head{};
  if (!in.read(reinterpret_cast<char*>(head.data()), 8)) return true;  // too short: not ours to judge
  if (head[0] != 0x76 || head[1] != 0x2f || head[2] != 0x31 || head[3] != 0x01) return true;  // not EXR
  const uint32_t flags = uint32_t(head[5]) | uint32_t(head[6]) << 8 | uint32_t(head[7]) << 16;
  const bool long_names = flags & 0x4, multipart = flags & 0x10;  // version bits 10 and 12
  const std::size_t max_name = long_names ? 255 : 31;
  uint64_t pos = 8;
  for (int part = 0;; ++part) {
    int attributes = 0;
    for (;; ++attributes) {
      std::string name, type;
      if (!ReadName(in, max_name, &name)) return *why = "a header attribute name is unterminated or too long", false;
      if (name.empty()) break;  // end of this header
      if (!ReadName(in, max_name, &type)) return *why = "attribute '" + name + "': type unterminated", false;
      std::array<unsigned char, 4> s{};
      if (!in.read(reinterpret_cast<char*>(s.data()), 4)) return *why = "attribute '" + name + "': no size", false;
      const int32_t n = int32_t(uint32_t(s[0]) | uint32_t(s[1]) << 8 | uint32_t(s[2]) << 16 | uint32_t(s[3]) << 24);
      pos = uint64_t(static_cast<std::streamoff>(in.tellg()));
      if (n < 0 || uint64_t(n) > size - std::min(size, pos))
        return *why = "attribute '" + name + "' (" + type + ") declares " + std::to_string(n) + " bytes, but only " +
                      std::to_string(size - std::min(size, pos)) + " follow",
               false;
      in.seekg(n, std::ios::cur);
    }
    if (!multipart || attributes == 0) return true;  // a multipart file ends its headers with an empty one
    if (part > 1024) return *why = "more than 1024 parts", false;
  }
}

void CheckExrHeader(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return;  // the reader reports it
  in.seekg(0, std::ios::end);
  const uint64_t size = uint64_t(static_cast<std::streamoff>(in.tellg()));
  in.seekg(0);
  std::string why;
  if (!ExrAttributesFit(in, size, &why)) ThrowInput(path, 0, "not a valid EXR header: " + why);
}

}  // namespace photorig::core
