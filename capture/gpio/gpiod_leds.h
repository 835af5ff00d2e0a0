#pragma once
// The libgpiod backend of LedDriver. gpiod_leds.cpp is the only file that includes
// <gpiod.hpp> (libgpiod 1.6, the v1 C++ API), so a move to the v2 API touches one file.

#include <memory>
#include <string>
#include <vector>

#include "capture/leds.h"

namespace photorig::capture {

// Requests every line as an output, initially off (active_low honoured through the line
// request flag), on as many chips as the lines name. Throws core::SystemError naming the
// chip and line when a chip is absent or a line is busy.
std::unique_ptr<LedDriver> OpenGpiodLeds(const std::vector<LedLine>& lines, const std::string& consumer = "photorigd");

}  // namespace photorig::capture
