#include "core/hdr.h"

#include <algorithm>

#include "core/error.h"

namespace photorig::core {

Image MergeHdr(const std::vector<Image>& brackets, const std::vector<double>& exposures_us, int reference,
               double saturation) {
  PHOTORIG_CHECK(!brackets.empty());
  PHOTORIG_CHECK_EQ(brackets.size(), exposures_us.size());
  PHOTORIG_CHECK(reference >= 0 && reference < static_cast<int>(brackets.size()));
  PHOTORIG_CHECK(saturation > 0 && saturation <= 1);
  const std::size_t n = brackets[0].size();
  for (const auto& b : brackets) PHOTORIG_CHECK_EQ(b.size(), n);
  for (double e : exposures_us) PHOTORIG_CHECK(e > 0);
  const int shortest =
      static_cast<int>(std::min_element(exposures_us.begin(), exposures_us.end()) - exposures_us.begin());
  const double ref = exposures_us[reference];
  Image out(brackets[0].width(), brackets[0].height(), brackets[0].channels());
  if (brackets.size() == 1) {
    const float* a = brackets[0].data();
    const double scale = ref / exposures_us[0];
    for (std::size_t i = 0; i < n; ++i) out.data()[i] = static_cast<float>(a[i] * scale);
    return out;
  }
  for (std::size_t i = 0; i < n; ++i) {
    double values = 0, exposure = 0;
    for (std::size_t b = 0; b < brackets.size(); ++b) {
      const double v = brackets[b].data()[i];
      if (v >= saturation) continue;
      values += v;
      exposure += exposures_us[b];
    }
    const double value =
        exposure > 0 ? values / exposure * ref : brackets[shortest].data()[i] * ref / exposures_us[shortest];
    out.data()[i] = static_cast<float>(value);
  }
  return out;
}

}  // namespace photorig::core
