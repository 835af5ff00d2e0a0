#pragma once
// Raw camera frames to linear float images (the capture set is linear).

#include "capture/frame.h"
#include "core/image.h"

namespace photorig::capture {

struct ConvertOptions {
  // 8-bit formats are sRGB-encoded by the camera (true) or already linear (false). 16-bit
  // (Y16) and raw Bayer are always taken as linear.
  bool srgb_8bit = true;
  // YUYV quantisation: true = BT.601 full range (JFIF; what the rig schema and the simulator
  // define); false = BT.601 limited range (16–235), converted by OpenCV.
  bool yuv_full_range = true;
};

// YUYV (BT.601, full or limited range), MJPEG (decoded by OpenCV), RGB24, raw Bayer 8-bit
// (demosaiced by OpenCV, linear), GREY and Y16 → linear float, values in [0, 1].
// Colour formats give 3 channels (R, G, B), GREY and Y16 give 1. `out` is resized when its
// size differs. Throws core::SystemError(EBADMSG) on a short or undecodable frame.
void ConvertToLinear(const RawFrame& frame, const ConvertOptions& options, core::Image* out);
int ChannelsOf(uint32_t fourcc);

// *sum += the linear image of `frame` (what averaging N frames does N times). An empty
// *sum is first sized and zeroed. 8-bit formats go from OpenCV's 8-bit RGB straight into
// the sum through a table, in parallel, without an intermediate float image; `scratch`
// holds the float image for the other formats.
void AccumulateLinear(const RawFrame& frame, const ConvertOptions& options, core::Image* sum, core::Image* scratch);

}  // namespace photorig::capture
