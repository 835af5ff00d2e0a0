#pragma once
// 8-bit RGB JPEG in memory (libjpeg), for the export planes: stored as RGB (Adobe marker,
// transform 0; no YCbCr transform, no chroma subsampling), since the three channels of a plane
// are independent coefficients; a plane's error is then each channel's DCT quantisation alone.
// At the same quality this loses 0.05–0.2 dB less than 4:4:4 YCbCr and picks a lower quality
// for the same loss (docs/benchmarks.md "Export"). Browsers (Chromium, libjpeg-turbo), libvips
// and libjpeg readers honour the marker.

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
