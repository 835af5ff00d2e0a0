#include "calibration/board.h"

#include <apriltag/apriltag.h>
#include <apriltag/tag16h5.h>
#include <apriltag/tag25h9.h>
#include <apriltag/tag36h11.h>
#include <apriltag/tagStandard41h12.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "core/error.h"
#include "core/fs.h"
#include "core/json_util.h"
#include "rig-config/rig.h"

namespace photorig::calibration {
namespace {

bool Fail(std::string* why, const std::string& m) {
  if (why) *why = m;
  return false;
}

// The cells of one tag's code image (total_width² cells, 1 = white), from AprilTag itself.
struct FamilyCodes {
  int total_width = 0;
  int border_width = 0;  // width_at_border: the black square, in cells
  int ncodes = 0;
  std::vector<std::vector<uint8_t>> cells;
};

FamilyCodes LoadFamily(const std::string& name) {
  apriltag_family_t* (*create)() = nullptr;
  void (*destroy)(apriltag_family_t*) = nullptr;
  if (name == "tag36h11")
    create = tag36h11_create, destroy = tag36h11_destroy;
  else if (name == "tag25h9")
    create = tag25h9_create, destroy = tag25h9_destroy;
  else if (name == "tag16h5")
    create = tag16h5_create, destroy = tag16h5_destroy;
  else if (name == "tagStandard41h12")
    create = tagStandard41h12_create, destroy = tagStandard41h12_destroy;
  PHOTORIG_CHECK(create != nullptr);
  apriltag_family_t* fam = create();
  FamilyCodes codes;
  codes.total_width = fam->total_width;
  codes.border_width = fam->width_at_border;
  codes.ncodes = static_cast<int>(fam->ncodes);
  for (int i = 0; i < codes.ncodes; ++i) {
    image_u8_t* im = apriltag_to_image(fam, i);
    std::vector<uint8_t> c(std::size_t(im->width) * im->height);
    for (int y = 0; y < im->height; ++y)
      for (int x = 0; x < im->width; ++x) c[std::size_t(y) * im->width + x] = im->buf[y * im->stride + x] > 127;
    // Debian's libapriltag does not export image_u8_destroy; it is exactly these two frees
    // (image_u8_create_alignment callocs the struct and the buffer).
    std::free(im->buf);
    std::free(im);
    codes.cells.push_back(std::move(c));
  }
  destroy(fam);
  return codes;
}

const FamilyCodes& Codes(const std::string& family) {
  static const FamilyCodes t36 = LoadFamily("tag36h11");
  static const FamilyCodes t25 = LoadFamily("tag25h9");
  static const FamilyCodes t16 = LoadFamily("tag16h5");
  static const FamilyCodes t41 = LoadFamily("tagStandard41h12");
  if (family == "tag25h9") return t25;
  if (family == "tag16h5") return t16;
  if (family == "tagStandard41h12") return t41;
  return t36;
}

bool KnownFamily(const std::string& f) {
  return f == "tag36h11" || f == "tag25h9" || f == "tag16h5" || f == "tagStandard41h12";
}

}  // namespace

bool TagBoard::IsValid(std::string* why) const {
  if (!KnownFamily(family)) return Fail(why, "family: '" + family + "' is not a supported AprilTag family");
  if (!(tag_size_mm > 0 && tag_size_mm <= 1000)) return Fail(why, "tag_size_mm: must be in (0, 1000]");
  if (tags.empty()) return Fail(why, "tags: a board needs at least one tag");
  const int ncodes = Codes(family).ncodes;
  for (std::size_t i = 0; i < tags.size(); ++i) {
    if (tags[i].id < 0 || tags[i].id >= ncodes)
      return Fail(why, "tags[" + std::to_string(i) + "].id: " + std::to_string(tags[i].id) + " is not in [0, " +
                           std::to_string(ncodes - 1) + "]");
    for (std::size_t j = 0; j < i; ++j)
      if (tags[j].id == tags[i].id)
        return Fail(why, "tags[" + std::to_string(i) + "].id: duplicate id " + std::to_string(tags[i].id));
  }
  return true;
}

const BoardTag* TagBoard::Find(int id) const {
  for (const BoardTag& t : tags)
    if (t.id == id) return &t;
  return nullptr;
}

std::optional<std::array<Eigen::Vector3d, 4>> TagBoard::Corners(int id) const {
  const BoardTag* t = Find(id);
  if (!t) return std::nullopt;
  const double h = tag_size_mm / 2;
  const double x = t->centre_mm.x(), y = t->centre_mm.y();
  // AprilTag's corner order in the tag's own (y-down) frame: (-1,1), (1,1), (1,-1), (-1,-1);
  // printed with the tag's top toward +y that is bottom-left, bottom-right, top-right, top-left.
  return std::array<Eigen::Vector3d, 4>{Eigen::Vector3d(x - h, y - h, 0), Eigen::Vector3d(x + h, y - h, 0),
                                        Eigen::Vector3d(x + h, y + h, 0), Eigen::Vector3d(x - h, y + h, 0)};
}

Eigen::Vector4d TagBoard::Extent() const {
  const FamilyCodes& codes = Codes(family);
  const double half = 0.5 * tag_size_mm * codes.total_width / codes.border_width;
  Eigen::Vector4d e(1e300, 1e300, -1e300, -1e300);
  for (const BoardTag& t : tags) {
    e[0] = std::min(e[0], t.centre_mm.x() - half);
    e[1] = std::min(e[1], t.centre_mm.y() - half);
    e[2] = std::max(e[2], t.centre_mm.x() + half);
    e[3] = std::max(e[3], t.centre_mm.y() + half);
  }
  return e;
}

bool GridBoardOptions::IsValid(std::string* why) const {
  if (!KnownFamily(family)) return Fail(why, "family: '" + family + "' is not a supported AprilTag family");
  if (rows < 1 || rows > 100) return Fail(why, "rows: " + std::to_string(rows) + " is not in [1, 100]");
  if (cols < 1 || cols > 100) return Fail(why, "cols: " + std::to_string(cols) + " is not in [1, 100]");
  if (!(tag_size_mm > 0 && tag_size_mm <= 1000)) return Fail(why, "tag_size_mm: must be in (0, 1000]");
  if (!(spacing_mm >= tag_size_mm / 4 && spacing_mm <= 1000))
    return Fail(why, "spacing_mm: " + std::to_string(spacing_mm) +
                         " must be in [tag_size/4, 1000] (room for the white border)");
  if (first_id < 0 || first_id + rows * cols > Codes(family).ncodes)
    return Fail(why, "first_id: ids " + std::to_string(first_id) + ".." + std::to_string(first_id + rows * cols - 1) +
                         " exceed the family's " + std::to_string(Codes(family).ncodes) + " codes");
  if (hole_mm.x() < 0 || hole_mm.y() < 0) return Fail(why, "hole_mm: must be >= 0");
  return true;
}

TagBoard MakeGridBoard(const GridBoardOptions& o) {
  std::string why;
  if (!o.IsValid(&why)) throw core::InputError({"", 0, 0, "board"}, why);
  TagBoard b;
  b.family = o.family;
  b.tag_size_mm = o.tag_size_mm;
  const double pitch = o.tag_size_mm + o.spacing_mm;
  const FamilyCodes& codes = Codes(o.family);
  const double half_printed = 0.5 * o.tag_size_mm * codes.total_width / codes.border_width;
  for (int r = 0; r < o.rows; ++r) {
    for (int c = 0; c < o.cols; ++c) {
      const Eigen::Vector2d centre(o.centre_mm.x() + (c - (o.cols - 1) * 0.5) * pitch,
                                   o.centre_mm.y() + ((o.rows - 1) * 0.5 - r) * pitch);
      if (o.hole_mm.x() > 0 && o.hole_mm.y() > 0) {
        const Eigen::Vector2d d = (centre - o.centre_mm).cwiseAbs();
        if (d.x() < o.hole_mm.x() / 2 + half_printed && d.y() < o.hole_mm.y() / 2 + half_printed) continue;
      }
      b.tags.push_back({o.first_id + r * o.cols + c, centre});
    }
  }
  return b;
}

std::optional<TagBoard> BoardFromRig(const rigconfig::Rig& rig, bool apply_hole) {
  if (!rig.targets.board) return std::nullopt;
  const rigconfig::AprilTagBoard& rb = *rig.targets.board;
  GridBoardOptions o;
  o.family = rb.family;
  o.rows = rb.rows;
  o.cols = rb.cols;
  o.tag_size_mm = rb.tag_size_mm;
  o.spacing_mm = rb.spacing_mm;
  o.first_id = rb.first_id;
  o.centre_mm = rb.centre_mm;
  TagBoard b = MakeGridBoard(o);
  // Tag centres from the rig's own formula, so both always agree.
  for (BoardTag& t : b.tags) {
    const int k = t.id - rb.first_id;
    t.centre_mm = rb.TagCentre(k / rb.cols, k % rb.cols);
  }
  if (apply_hole && rb.skip_under_sample) {
    const FamilyCodes& codes = Codes(b.family);
    const double half_printed = 0.5 * b.tag_size_mm * codes.total_width / codes.border_width;
    std::vector<BoardTag> kept;
    for (const BoardTag& t : b.tags) {
      const Eigen::Vector2d d = (t.centre_mm - rig.sample.centre_mm).cwiseAbs();
      if (d.x() < rig.sample.size_mm.x() / 2 + half_printed && d.y() < rig.sample.size_mm.y() / 2 + half_printed)
        continue;
      kept.push_back(t);
    }
    b.tags = kept;
  }
  return b;
}

void WriteBoard(const std::filesystem::path& path, const TagBoard& board) {
  nlohmann::json j;
  j["format"] = kBoardFormat;
  j["family"] = board.family;
  j["tag_size_mm"] = board.tag_size_mm;
  auto& tags = j["tags"] = nlohmann::json::array();
  for (const BoardTag& t : board.tags)
    tags.push_back({{"id", t.id}, {"centre_mm", {t.centre_mm.x(), t.centre_mm.y()}}});
  core::WriteFileAtomic(path, j.dump(2) + "\n");
}

TagBoard ReadBoard(const std::filesystem::path& path) {
  const nlohmann::json doc = core::JsonReader::Parse(core::ReadFile(path), path);
  const core::JsonReader r(doc, path);
  if (!doc.is_object()) r.Fail("a JSON object (a photorig board)");
  if (r.At("format").String() != kBoardFormat) r.At("format").Fail(std::string("\"") + kBoardFormat + "\"");
  TagBoard b;
  b.family = r.String("family", "tag36h11");
  b.tag_size_mm = r.At("tag_size_mm").Number();
  const core::JsonReader tags = r.At("tags");
  for (std::size_t i = 0; i < tags.ArraySize(); ++i) {
    const core::JsonReader t = tags.At(i);
    BoardTag bt;
    bt.id = static_cast<int>(t.At("id").Int());
    const core::JsonReader c = t.At("centre_mm");
    if (c.ArraySize() != 2) c.Fail("[x, y] in mm");
    bt.centre_mm = {c.At(std::size_t{0}).Number(), c.At(std::size_t{1}).Number()};
    b.tags.push_back(bt);
  }
  std::string why;
  if (!b.IsValid(&why)) throw core::InputError({path.string(), 0, 0, why.substr(0, why.find(':'))}, why);
  return b;
}

bool Chessboard::IsValid(std::string* why) const {
  if (cols < 2 || cols > 100) return Fail(why, "cols: inner corners per row must be in [2, 100]");
  if (rows < 2 || rows > 100) return Fail(why, "rows: inner corners per column must be in [2, 100]");
  if (!(square_mm > 0)) return Fail(why, "square_mm: must be > 0");
  return true;
}

bool BoardRenderOptions::IsValid(std::string* why) const {
  if (!(dpi >= 30 && dpi <= 2400)) return Fail(why, "dpi: " + std::to_string(dpi) + " is not in [30, 2400]");
  if (!(margin_mm >= 0 && margin_mm <= 1000)) return Fail(why, "margin_mm: must be in [0, 1000]");
  return true;
}

BoardTexture::BoardTexture(const TagBoard& board) : board_(board) {
  const FamilyCodes& codes = Codes(board.family);
  total_width_ = codes.total_width;
  border_width_ = codes.border_width;
  for (const BoardTag& t : board_.tags) bits_.push_back(codes.cells.at(t.id));
}

double BoardTexture::At(const Eigen::Vector2d& p) const {
  const double cell = board_.tag_size_mm / border_width_;
  const double half = 0.5 * cell * total_width_;
  for (std::size_t i = 0; i < board_.tags.size(); ++i) {
    const Eigen::Vector2d d = p - board_.tags[i].centre_mm;
    if (std::abs(d.x()) >= half || std::abs(d.y()) >= half) continue;
    const int cx = std::clamp(static_cast<int>(std::floor((d.x() + half) / cell)), 0, total_width_ - 1);
    const int cy = std::clamp(static_cast<int>(std::floor((half - d.y()) / cell)), 0, total_width_ - 1);  // row 0 at +y
    return bits_[i][std::size_t(cy) * total_width_ + cx];
  }
  return 1.0;
}

BoardRendering RenderBoard(const TagBoard& board, const BoardRenderOptions& options) {
  std::string why;
  if (!board.IsValid(&why)) throw core::InputError({"", 0, 0, "board"}, why);
  if (!options.IsValid(&why)) throw core::InputError({"", 0, 0, "board rendering"}, why);
  const Eigen::Vector4d e = board.Extent();
  BoardRendering r;
  r.px_per_mm = options.dpi / 25.4;
  r.top_left_mm = {e[0] - options.margin_mm, e[3] + options.margin_mm};
  const int w = static_cast<int>(std::ceil((e[2] - e[0] + 2 * options.margin_mm) * r.px_per_mm));
  const int h = static_cast<int>(std::ceil((e[3] - e[1] + 2 * options.margin_mm) * r.px_per_mm));
  PHOTORIG_CHECK(w > 0 && h > 0 && std::int64_t(w) * h < (std::int64_t(1) << 31));
  r.image.width = w;
  r.image.height = h;
  r.image.pixels.assign(std::size_t(w) * h, 255);
  const BoardTexture tex(board);
  // Point-sample pixel centres: cells are many pixels wide at print resolutions.
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const Eigen::Vector2d p(r.top_left_mm.x() + (x + 0.5) / r.px_per_mm, r.top_left_mm.y() - (y + 0.5) / r.px_per_mm);
      r.image.pixels[std::size_t(y) * w + x] = tex.At(p) > 0.5 ? 255 : 0;
    }
  }
  return r;
}

BoardFiles WritePrintableBoard(const std::filesystem::path& stem, const TagBoard& board,
                               const BoardRenderOptions& options) {
  BoardFiles files;
  files.png = stem.string() + ".png";
  files.svg = stem.string() + ".svg";
  files.json = stem.string() + ".json";
  const BoardRendering r = RenderBoard(board, options);
  {
    core::AtomicFile out(files.png);
    const cv::Mat m(r.image.height, r.image.width, CV_8UC1, const_cast<uint8_t*>(r.image.pixels.data()));
    if (!cv::imwrite(out.temp_path().string(), m)) core::ThrowErrno("writing " + files.png.string());
    out.Commit();
  }
  // SVG: one rect per black cell, true size in mm.
  const FamilyCodes& codes = Codes(board.family);
  const Eigen::Vector4d e = board.Extent();
  const double m = options.margin_mm;
  const double width = e[2] - e[0] + 2 * m, height = e[3] - e[1] + 2 * m;
  std::ostringstream s;
  s.precision(6);
  s << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
    << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << width << "mm\" height=\"" << height
    << "mm\" viewBox=\"0 0 " << width << " " << height << "\">\n"
    << "<!-- photorig " << board.family << " board, tag size " << board.tag_size_mm
    << " mm (black square). Print at 100% scale. Definition: " << files.json.filename().string() << " -->\n"
    << "<rect x=\"0\" y=\"0\" width=\"" << width << "\" height=\"" << height << "\" fill=\"white\"/>\n";
  const double cell = board.tag_size_mm / codes.border_width;
  for (const BoardTag& t : board.tags) {
    const double x0 = t.centre_mm.x() - 0.5 * cell * codes.total_width - (e[0] - m);
    const double y0 = (e[3] + m) - (t.centre_mm.y() + 0.5 * cell * codes.total_width);
    const auto& bits = codes.cells.at(t.id);
    s << "<g id=\"tag" << t.id << "\">";
    for (int cy = 0; cy < codes.total_width; ++cy)
      for (int cx = 0; cx < codes.total_width; ++cx)
        if (!bits[std::size_t(cy) * codes.total_width + cx])
          s << "<rect x=\"" << x0 + cx * cell << "\" y=\"" << y0 + cy * cell << "\" width=\"" << cell * 1.001
            << "\" height=\"" << cell * 1.001 << "\"/>";
    s << "</g>\n";
  }
  s << "</svg>\n";
  core::WriteFileAtomic(files.svg, s.str());
  WriteBoard(files.json, board);
  return files;
}

}  // namespace photorig::calibration
