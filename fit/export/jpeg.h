#pragma once
// 8-bit RGB JPEG in memory (libjpeg), for the export planes: YCbCr without chroma subsampling
// (4:4:4; the three channels of a plane are independent coefficients), so a plane's error is
// the DCT quantisation alone.

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace photorig::fit::exporter {

// rgb: width × height × 3 bytes, rows top to bottom. quality 1..100.
std::vector<uint8_t> EncodeJpeg(const uint8_t* rgb, int width, int height, int quality);

// Decodes an RGB (or grey, expanded) JPEG. InputError naming `source` when the data is not a
// JPEG, is truncated, or its size is not expected_width × expected_height (when given, > 0).
std::vector<uint8_t> DecodeJpeg(const std::vector<uint8_t>& bytes, const std::filesystem::path& source,
                                int expected_width, int expected_height, int* width = nullptr, int* height = nullptr);

}  // namespace photorig::fit::exporter
