#pragma once
// What the camera delivers: a frame of linear sensor values encoded in the rig's pixel format,
// and back. The recording (capture/replay/recording.h) stores these bytes; the capture set stores the
// decoded, linear 16-bit values.
//
//  - YUYV: sRGB-encoded (or linear, per the rig's transfer) R'G'B' → Y'CbCr by BT.601 with full
//    range (JFIF: Y' = 0.299 R' + 0.587 G' + 0.114 B', Cb/Cr centred on 128); the two pixels of
//    a pair share Cb and Cr (their mean); bytes Y0 Cb Y1 Cr. Width must be even.
//  - GREY: one byte of encoded luma; Y16: little-endian 16-bit linear luma;
//  - RGB24: R G B bytes, encoded.
// Monochrome formats carry the sensor's luminance Y = 0.2126 R + 0.7152 G + 0.0722 B (linear).

#include <cstdint>
#include <vector>

#include "core/image.h"
#include "rig-config/rig.h"

namespace photorig::sim {

// Channels of the linear image a format carries: 3 for colour formats, 1 for grey ones.
int FormatChannels(rigconfig::PixelFormat format);

// Encodes a linear image (FormatChannels() channels, values in [0, 1]; clamped) to bytes:
// width × height × BytesPerPixel(format) bytes, rows packed.
std::vector<uint8_t> EncodeFrame(const core::ImageView<const float>& linear, rigconfig::PixelFormat format,
                                 rigconfig::Transfer transfer);

// The same into a caller-owned buffer of exactly that size (rows are independent, so bands of
// rows may be encoded concurrently into their slices).
void EncodeFrameInto(const core::ImageView<const float>& linear, rigconfig::PixelFormat format,
                     rigconfig::Transfer transfer, uint8_t* out);

// Decodes bytes to normalised linear values × 65535 (FormatChannels() channels per pixel).
std::vector<uint16_t> DecodeFrame(const std::vector<uint8_t>& bytes, int width, int height,
                                  rigconfig::PixelFormat format, rigconfig::Transfer transfer);

// Decodes `rows` packed rows (width pixels each) into out (rows × width × FormatChannels()).
void DecodeRowsInto(const uint8_t* bytes, int width, int rows, rigconfig::PixelFormat format,
                    rigconfig::Transfer transfer, uint16_t* out);

}  // namespace photorig::sim
