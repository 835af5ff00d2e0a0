#include "capture/gpio/gpiod_leds.h"

#include <algorithm>
#include <cerrno>
#include <gpiod.hpp>
#include <map>
#include <system_error>

#include "core/error.h"

namespace photorig::capture {
namespace {

// libgpiod v1 reports failures as std::system_error; map them to our one errno helper.
[[noreturn]] void Rethrow(const std::string& what) {
  try {
    throw;
  } catch (const std::system_error& e) {
    core::ThrowErrno(what + " (" + e.what() + ")", e.code().value());
  } catch (const std::exception& e) {
    core::ThrowErrno(what + " (" + e.what() + ")", EIO);
  }
}

class GpiodLedDriver : public LedDriver {
 public:
  GpiodLedDriver(const std::vector<LedLine>& lines, const std::string& consumer) : lines_(lines) {
    for (const auto& l : lines_) {
      auto it = chips_.find(l.chip);
      if (it == chips_.end()) {
        try {
          it = chips_.emplace(l.chip, gpiod::chip(l.chip, gpiod::chip::OPEN_LOOKUP)).first;
        } catch (...) {
          Rethrow("cannot open GPIO chip '" + l.chip + "'");
        }
      }
      try {
        gpiod::line line = it->second.get_line(static_cast<unsigned>(l.line));
        gpiod::line_request request;
        request.consumer = consumer;
        request.request_type = gpiod::line_request::DIRECTION_OUTPUT;
        if (!l.active_high) request.flags = gpiod::line_request::FLAG_ACTIVE_LOW;
        // The value is logical (active_low applied by the kernel): 0 = LED off.
        line.request(request, 0);
        handles_.push_back(line);
      } catch (...) {
        Rethrow("cannot request GPIO " + l.chip + " line " + std::to_string(l.line) + " (LED " + std::to_string(l.id) +
                ")");
      }
    }
    lit_.assign(lines_.size(), false);
  }

  ~GpiodLedDriver() override {
    for (auto& h : handles_) {
      try {
        h.set_value(0);
        h.release();
      } catch (...) {
      }
    }
  }

  void Set(const std::vector<int>& lit) override {
    const std::vector<bool> want = WantedLines(lines_, lit);
    for (int pass = 0; pass < 2; ++pass) {  // off before on
      const bool target = pass == 1;
      for (std::size_t i = 0; i < lines_.size(); ++i) {
        if (want[i] != target || lit_[i] == target) continue;
        try {
          handles_[i].set_value(target ? 1 : 0);
        } catch (...) {
          Rethrow("cannot set GPIO " + lines_[i].chip + " line " + std::to_string(lines_[i].line));
        }
        lit_[i] = target;
      }
    }
  }

  std::vector<int> Lit() const override {
    std::vector<int> ids;
    for (std::size_t i = 0; i < lines_.size(); ++i) {
      if (lit_[i]) ids.push_back(lines_[i].id);
    }
    std::sort(ids.begin(), ids.end());
    return ids;
  }

 private:
  std::vector<LedLine> lines_;
  std::map<std::string, gpiod::chip> chips_;
  std::vector<gpiod::line> handles_;
  std::vector<bool> lit_;
};

}  // namespace

std::unique_ptr<LedDriver> OpenGpiodLeds(const std::vector<LedLine>& lines, const std::string& consumer) {
  return std::make_unique<GpiodLedDriver>(lines, consumer);
}

}  // namespace photorig::capture
