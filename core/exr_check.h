#pragma once
// A bound on what an EXR header may make its reader allocate. OpenEXR (3.1) allocates each
// header attribute's declared size before reading it, so a 1 KB file that declares a 1.6 GB
// attribute costs 1.6 GB (found by tests/fuzz `fuzzmaterialexr`). Every EXR photorig opens —
// through OpenEXR or OpenImageIO — is checked first: each attribute of each header must fit in
// the bytes that follow it.

#include <cstdint>
#include <filesystem>
#include <istream>
#include <string>

namespace photorig::core {

// True when the stream does not start with EXR's magic number, or when every header
// attribute's declared size fits in the `size` bytes of the stream; else false with `why`
// naming the attribute.
bool ExrAttributesFit(std::istream& in, uint64_t size, std::string* why);

// InputError naming `path` and the attribute when an EXR file's header does not fit
// (ExrAttributesFit); nothing for other files.
void CheckExrHeader(const std::filesystem::path& path);

}  // namespace photorig::core
