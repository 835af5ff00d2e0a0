#include "core/text_reader.h"

#include <charconv>
#include <cmath>

#include "core/error.h"
#include "core/fs.h"
#include "core/lights.h"

namespace photorig::core {

std::vector<TextLine> ReadTextLines(const std::filesystem::path& path) { return SplitTextLines(ReadFile(path)); }

std::vector<Eigen::Vector3d> ParseVectorLines(std::string_view contents, const std::filesystem::path& file,
                                              const std::string& what, bool unit) {
  std::vector<Eigen::Vector3d> out;
  for (const TextLine& line : SplitTextLines(contents)) {
    const auto fields = SplitFields(line.text);
    if (fields.size() != 3) {
      ThrowInput(file, line.number,
                 "expected 3 numbers (" + what + "), found " + std::to_string(fields.size()) + " fields");
    }
    Eigen::Vector3d v;
    for (int i = 0; i < 3; ++i) v[i] = ParseFinite(fields[i], file, line.number, what);
    if (unit) {
      if (!NormalizeDirection(&v)) ThrowInput(file, line.number, "zero vector; expected a light direction");
    } else if ((v.array() < 0).any()) {
      ThrowInput(file, line.number, "negative " + what + "; expected non-negative RGB values");
    }
    out.push_back(v);
  }
  return out;
}

std::vector<TextLine> SplitTextLines(std::string_view contents) {
  std::vector<TextLine> lines;
  int number = 0;
  std::size_t start = 0;
  while (start <= contents.size()) {
    std::size_t end = contents.find('\n', start);
    if (end == std::string::npos) end = contents.size();
    ++number;
    std::string_view line(contents.data() + start, end - start);
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ' || line.back() == '\t')) line.remove_suffix(1);
    while (!line.empty() && (line.front() == ' ' || line.front() == '\t' || line.front() == '\xef' ||
                             line.front() == '\xbb' || line.front() == '\xbf'))  // blanks and a UTF-8 BOM
      line.remove_prefix(1);
    if (!line.empty() && line.front() != '#') lines.push_back({number, std::string(line)});
    if (end == contents.size()) break;
    start = end + 1;
  }
  return lines;
}

std::vector<std::string_view> SplitFields(std::string_view text) {
  std::vector<std::string_view> fields;
  std::size_t i = 0;
  while (i < text.size()) {
    while (i < text.size() && (text[i] == ' ' || text[i] == '\t')) ++i;
    const std::size_t start = i;
    while (i < text.size() && text[i] != ' ' && text[i] != '\t') ++i;
    if (i > start) fields.push_back(text.substr(start, i - start));
  }
  return fields;
}

double ParseFinite(std::string_view field, const std::filesystem::path& file, int line, const std::string& what) {
  double value = 0.0;
  const char* begin = field.data();
  const char* end = field.data() + field.size();
  if (!field.empty() && *begin == '+') ++begin;
  const auto [ptr, ec] = std::from_chars(begin, end, value);
  if (ec != std::errc() || ptr != end) {
    ThrowInput(file, line, "expected a number for " + what + ", found '" + std::string(field) + "'");
  }
  if (!std::isfinite(value)) {
    ThrowInput(file, line, "expected a finite number for " + what + ", found '" + std::string(field) + "'");
  }
  return value;
}

}  // namespace photorig::core
