#pragma once
// Line-oriented text parsing shared by the .lp, DiLiGenT and other plain-text readers:
// CRLF and LF endings, '#' comments, blank lines, numbers checked to be finite.

#include <Eigen/Core>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

namespace photorig::core {

struct TextLine {
  int number = 0;    // 1-based line number in the file
  std::string text;  // without the line ending, trailing '\r' or surrounding blanks
};

// All non-blank, non-comment lines of a file (InputError if it cannot be read).
std::vector<TextLine> ReadTextLines(const std::filesystem::path& path);
// The same for text already in memory.
std::vector<TextLine> SplitTextLines(std::string_view contents);

// Lines of exactly three finite numbers ("x y z"), as in DiLiGenT's light files. `unit`
// normalises each (a zero vector is an error); otherwise negative values are errors.
std::vector<Eigen::Vector3d> ParseVectorLines(std::string_view contents, const std::filesystem::path& source,
                                              const std::string& what, bool unit);

// Splits on blanks (spaces, tabs).
std::vector<std::string_view> SplitFields(std::string_view text);

// Parses a finite double; InputError naming file:line and `what` otherwise.
double ParseFinite(std::string_view field, const std::filesystem::path& file, int line, const std::string& what);

}  // namespace photorig::core
