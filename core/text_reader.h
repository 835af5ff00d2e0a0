#pragma once
// Line-oriented text parsing shared by the .lp, DiLiGenT and other plain-text readers:
// CRLF and LF endings, '#' comments, blank lines, numbers checked to be finite.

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

// Splits on blanks (spaces, tabs).
std::vector<std::string_view> SplitFields(std::string_view text);

// Parses a finite double; InputError naming file:line and `what` otherwise.
double ParseFinite(std::string_view field, const std::filesystem::path& file, int line, const std::string& what);

}  // namespace photorig::core
