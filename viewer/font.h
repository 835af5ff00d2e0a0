#pragma once
// A tiny built-in 5×7 bitmap font (upper-case letters, digits and the punctuation the overlay
// needs; lower case is drawn as upper case, unknown characters as '?'), rasterised into an
// atlas the overlay uploads as one R8 texture.

#include <cstdint>
#include <string_view>
#include <vector>

namespace photorig::viewer {

inline constexpr int kGlyphWidth = 5;
inline constexpr int kGlyphHeight = 7;
inline constexpr int kCellWidth = 6;   // glyph + 1 column of spacing
inline constexpr int kCellHeight = 9;  // glyph + 2 rows of spacing
inline constexpr int kAtlasColumns = 16;
inline constexpr int kAtlasRows = 6;  // characters 32..127

struct FontAtlas {
  int width = kAtlasColumns * kCellWidth;
  int height = kAtlasRows * kCellHeight;
  std::vector<uint8_t> pixels;  // 0 or 255, row 0 at the top
};

// The 7 row bitmasks of a character (bit 4 = leftmost column).
const uint8_t* GlyphRows(char c);
FontAtlas BuildFontAtlas();
// Atlas cell of a character (column, row).
void AtlasCell(char c, int* column, int* row);

}  // namespace photorig::viewer
