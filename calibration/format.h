#pragma once
// Number formatting for calibration's reasons, notes and report pages.
#include <sstream>
#include <string>

namespace photorig::calibration {

// v in fixed notation with `precision` decimals ("0.368").
inline std::string FormatFixed(double v, int precision) {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(precision);
  s << v;
  return s.str();
}

}  // namespace photorig::calibration
