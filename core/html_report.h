#pragma once
// The one HTML report writer (fit, calibration and the demo's index all use it): a page
// builder with one style sheet, headings, paragraphs, notes, tables and figures (inline SVG
// plots from core/svg_plot.h, or image files beside the page).
//
// Markup exists only as `Html`, which is built from escaped text or by the functions here,
// so every text and attribute value is escaped: a dataset folder called
// `<img src=x onerror=alert(1)>` shows as that text, an output name `a".png` cannot leave an
// `src` attribute, and a file name with `#`, `?` or `%` still links to the file.

#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

namespace photorig::core {

struct SvgDocument;  // core/svg_plot.h

// `&`, `<`, `>`, `"` and `'` as entities: safe in text and in quoted attribute values.
std::string EscapeHtml(std::string_view text);

// A relative path as a URL path: each component percent-encoded (RFC 3986 unreserved
// characters kept), joined by '/'. Absolute paths keep their leading '/'.
std::string UrlFromPath(const std::filesystem::path& path);

// A piece of HTML that is safe to insert into a page.
class Html {
 public:
  Html() = default;
  // Text, escaped. Implicit, so that plain strings can be passed wherever Html is expected.
  Html(std::string_view text);    // NOLINT(google-explicit-constructor)
  Html(const std::string& text);  // NOLINT(google-explicit-constructor)
  Html(const char* text);         // NOLINT(google-explicit-constructor)

  static Html Bold(const Html& inner);
  static Html Code(const Html& inner);
  // `css_class`: one of the classes of the page's style sheet ("good", "bad", "muted", "tag").
  static Html Span(std::string_view css_class, const Html& inner);
  // A link to a file, relative to the page (percent-encoded).
  static Html Link(const std::filesystem::path& target, const Html& text);
  // An image file relative to the page; width 0 = natural size. `pixelated`: no smoothing
  // when scaled (material maps).
  static Html Image(const std::filesystem::path& src, std::string_view alt, int width_px = 0, bool pixelated = false);
  // An inline SVG plot (core/svg_plot.h escapes its own text).
  static Html Svg(const SvgDocument& svg);

  Html& operator+=(const Html& other);
  friend Html operator+(Html a, const Html& b) { return a += b; }
  const std::string& markup() const { return markup_; }
  bool empty() const { return markup_.empty(); }

 private:
  static Html Trusted(std::string markup);
  std::string markup_;
};

// A number with `precision` significant digits; "–" for NaN and infinities.
std::string FormatNumber(double value, int precision = 3);
// value·100 with `decimals` and " %".
std::string FormatPercent(double fraction, int decimals = 2);

// A report's JSON field as page text: strings as they are, numbers by FormatNumber(·, 4),
// booleans as yes / no; `fallback` when `j` is not an object or lacks the key.
std::string JsonText(const nlohmann::json& j, const char* key, const std::string& fallback = "");
// A numeric field, or `fallback`.
double JsonNumber(const nlohmann::json& j, const char* key, double fallback = std::nan(""));

struct HtmlTable {
  // Row kinds, each drawn apart and explained by the table's legend.
  enum class RowKind { kNormal, kChosen, kDropped, kFlagged };
  struct Row {
    std::vector<Html> cells;
    RowKind kind = RowKind::kNormal;
  };
  std::vector<Html> header;
  std::vector<Row> rows;
  // Columns (0-based) aligned right (numbers).
  std::vector<int> numeric_columns;
  Html caption;  // under the table (what the marks mean)

  void AddRow(std::vector<Html> cells, RowKind kind = RowKind::kNormal);
};

struct HtmlFigure {
  Html content;  // Html::Image or Html::Svg
  Html caption;
};

class HtmlPage {
 public:
  // The title is the page's <title> and its <h1>.
  explicit HtmlPage(std::string_view title);

  void Heading(const Html& text);     // a section (<h2>)
  void Subheading(const Html& text);  // <h3>
  void Paragraph(const Html& text);
  // A boxed remark: kInfo for "no held-out lights", kWarning for degenerate results.
  enum class NoteKind { kInfo, kWarning };
  void Note(const Html& text, NoteKind kind = NoteKind::kInfo);
  void List(const std::vector<Html>& items);
  // Label/value pairs as a two-column table.
  void Facts(const std::vector<std::pair<Html, Html>>& facts);
  void Table(const HtmlTable& table);
  // Figures side by side, wrapping.
  void Figures(const std::vector<HtmlFigure>& figures);

  std::string Render() const;
  // Render() written atomically (core/fs.h); the folder is created.
  void Write(const std::filesystem::path& path) const;

 private:
  std::string title_;
  std::string body_;
};

}  // namespace photorig::core
