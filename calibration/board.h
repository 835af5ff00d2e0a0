#pragma once
// Calibration boards: AprilTag boards (a set of tags with known centres on a plane) and
// chessboards, their definition files ("photorig.board/1" JSON), and printable renderings.
//
// Board frame = the plane the board lies on: x, y in the plane (mm), z = 0 on the board,
// +z toward the camera. A tag prints upright: its image's top row toward +y.

#include <Eigen/Core>
#include <array>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "calibration/tags.h"

namespace photorig::rigconfig {
struct Rig;
}

namespace photorig::calibration {

inline constexpr const char* kBoardFormat = "photorig.board/1";

struct BoardTag {
  int id = 0;
  Eigen::Vector2d centre_mm = Eigen::Vector2d::Zero();  // centre of the black square
};

struct TagBoard {
  std::string family = "tag36h11";
  double tag_size_mm = 10;  // edge of the black square (what AprilTag's corners span)
  std::vector<BoardTag> tags;

  bool IsValid(std::string* why) const;
  const BoardTag* Find(int id) const;
  // The four corners of tag `id` in the board frame (z = 0), in TagDetection's order
  // (bottom-left, bottom-right, top-right, top-left as printed). nullopt for unknown ids.
  std::optional<std::array<Eigen::Vector3d, 4>> Corners(int id) const;
  // Bounding box of the printed tags (white borders included), mm: min x, min y, max x, max y.
  Eigen::Vector4d Extent() const;
};

// A rows × cols grid of tags, ids first_id + r·cols + c, row 0 at +y, column 0 at −x,
// centred on centre_mm; cells whose tag square overlaps `hole_mm` (a centred rectangle
// of that size, e.g. the sample) are left out.
struct GridBoardOptions {
  std::string family = "tag36h11";
  int rows = 6;             // [1, 100]
  int cols = 8;             // [1, 100]
  double tag_size_mm = 20;  // (0, 1000]
  double spacing_mm = 5;    // gap between black squares, ≥ tag_size / 4 (room for the white border)
  int first_id = 0;         // ≥ 0
  Eigen::Vector2d centre_mm = Eigen::Vector2d::Zero();
  Eigen::Vector2d hole_mm = Eigen::Vector2d::Zero();  // (0, 0) = no hole

  bool IsValid(std::string* why) const;
};
TagBoard MakeGridBoard(const GridBoardOptions& options);

// The board of a rig description (targets.apriltag_board); nullopt when the rig has none.
// With `apply_hole` (for printing) the cells under the sample are left out when the rig
// says skip_under_sample; detection keeps every cell (an id never seen costs nothing).
std::optional<TagBoard> BoardFromRig(const rigconfig::Rig& rig, bool apply_hole = false);

void WriteBoard(const std::filesystem::path& path, const TagBoard& board);
// InputError naming file and key on anything malformed.
TagBoard ReadBoard(const std::filesystem::path& path);

// A chessboard: `cols` × `rows` inner corners, square edge square_mm. Corner (i, j) lies at
// (i·square, j·square, 0) in the board frame (OpenCV's convention).
struct Chessboard {
  int cols = 9;
  int rows = 6;
  double square_mm = 25;
  bool IsValid(std::string* why) const;
};

// A printable rendering: white paper, black tags, `margin_mm` around the tags.
struct BoardRenderOptions {
  double dpi = 300;       // dots per inch, [30, 2400]
  double margin_mm = 10;  // ≥ 0
  bool IsValid(std::string* why) const;
};
struct BoardRendering {
  GreyImage image;
  double px_per_mm = 0;
  // Board-frame position (mm) of the top-left corner of pixel (0, 0) of `image`.
  Eigen::Vector2d top_left_mm = Eigen::Vector2d::Zero();
};
BoardRendering RenderBoard(const TagBoard& board, const BoardRenderOptions& options = {});
// The texture value (0 black, 1 white) of the board at a board-frame point; white off the tags.
// Used by tests and the report to synthesise views; `family` codes come from AprilTag.
class BoardTexture {
 public:
  explicit BoardTexture(const TagBoard& board);
  double At(const Eigen::Vector2d& point_mm) const;

 private:
  TagBoard board_;
  std::vector<std::vector<uint8_t>> bits_;  // per tag: total_width² cells, 1 = white
  int total_width_ = 0;
  int border_width_ = 0;
};

// Writes the board as PNG (rendered at options.dpi: print it at that DPI), as SVG (vector, true
// size in mm) and the definition JSON beside them: <stem>.png, <stem>.svg, <stem>.json.
struct BoardFiles {
  std::filesystem::path png, svg, json;
};
BoardFiles WritePrintableBoard(const std::filesystem::path& stem, const TagBoard& board,
                               const BoardRenderOptions& options = {});

}  // namespace photorig::calibration
