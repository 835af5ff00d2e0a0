#include "core/html_report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "core/fs.h"
#include "core/svg_plot.h"

namespace photorig::core {
namespace {

// The one style sheet of every report.
constexpr const char* kStyle =
    "body{font-family:'DejaVu Sans',Verdana,sans-serif;font-size:15px;line-height:1.45;color:#222;"
    "max-width:1180px;margin:1.5em auto;padding:0 1em}"
    "h1{font-size:1.6em;margin:.2em 0 .6em}h2{font-size:1.25em;margin:1.6em 0 .5em;border-bottom:1px solid #ddd}"
    "h3{font-size:1.05em;margin:1.2em 0 .4em}"
    "table{border-collapse:collapse;margin:.4em 0}th,td{border:1px solid #d4d4d4;padding:3px 9px;text-align:left;"
    "vertical-align:top}th{background:#f2f2f2}td.num{text-align:right;font-variant-numeric:tabular-nums}"
    "tr.chosen td{background:#e3f3e3;font-weight:bold}tr.dropped td{color:#888}tr.flagged td{background:#fdeaea}"
    "table.facts td:first-child{color:#555}"
    ".caption{color:#555;font-size:.9em;margin:.2em 0 1em}"
    ".note{border-left:4px solid #4a7fb5;background:#eef4fa;padding:.5em .8em;margin:.6em 0}"
    ".note.warning{border-color:#c0392b;background:#fcefed}"
    ".figures{display:flex;flex-wrap:wrap;gap:14px;align-items:flex-start}"
    // The caption wraps at its figure's width (a table caption), so that thumbnails line up.
    "figure{margin:0;display:table}figcaption{display:table-caption;caption-side:bottom;color:#444;"
    "font-size:.9em;max-width:420px}"
    "img{border:1px solid #ccc;display:block}img.pixelated{image-rendering:pixelated}"
    "code{background:#f4f4f4;padding:0 3px}.good{color:#1d7a1d}.bad{color:#b0281a}.muted{color:#888}"
    ".tag{font-size:.8em;background:#eee;border-radius:3px;padding:0 4px;margin-left:4px}";

bool Unreserved(unsigned char c) {
  return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '-' || c == '.' ||
         c == '_' || c == '~';
}

}  // namespace

std::string EscapeHtml(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  for (char c : text) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      case '\'':
        out += "&#39;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

std::string UrlFromPath(const std::filesystem::path& path) {
  std::string out;
  const std::string s = path.generic_string();
  for (unsigned char c : s) {
    if (Unreserved(c) || c == '/') {
      out += static_cast<char>(c);
    } else {
      char buf[4];
      std::snprintf(buf, sizeof buf, "%%%02X", c);
      out += buf;
    }
  }
  return out;
}

Html::Html(std::string_view text) : markup_(EscapeHtml(text)) {}
Html::Html(const std::string& text) : markup_(EscapeHtml(text)) {}
Html::Html(const char* text) : markup_(EscapeHtml(text ? std::string_view(text) : std::string_view())) {}

Html Html::Trusted(std::string markup) {
  Html h;
  h.markup_ = std::move(markup);
  return h;
}

Html Html::Bold(const Html& inner) { return Trusted("<b>" + inner.markup_ + "</b>"); }
Html Html::Code(const Html& inner) { return Trusted("<code>" + inner.markup_ + "</code>"); }
Html Html::Span(std::string_view css_class, const Html& inner) {
  return Trusted("<span class=\"" + EscapeHtml(css_class) + "\">" + inner.markup_ + "</span>");
}
Html Html::Link(const std::filesystem::path& target, const Html& text) {
  return Trusted("<a href=\"" + EscapeHtml(UrlFromPath(target)) + "\">" + text.markup_ + "</a>");
}
Html Html::Image(const std::filesystem::path& src, std::string_view alt, int width_px, bool pixelated) {
  std::string m = "<img src=\"" + EscapeHtml(UrlFromPath(src)) + "\" alt=\"" + EscapeHtml(alt) + "\"";
  if (width_px > 0) m += " width=\"" + std::to_string(width_px) + "\"";
  if (pixelated) m += " class=\"pixelated\"";
  return Trusted(m + ">");
}
Html Html::Svg(const SvgDocument& svg) { return Trusted(svg.svg); }

Html& Html::operator+=(const Html& other) {
  markup_ += other.markup_;
  return *this;
}

std::string JsonText(const nlohmann::json& j, const char* key, const std::string& fallback) {
  if (!j.is_object() || !j.contains(key)) return fallback;
  const nlohmann::json& v = j[key];
  if (v.is_string()) return v.get<std::string>();
  if (v.is_number()) return FormatNumber(v.get<double>(), 4);
  if (v.is_boolean()) return v.get<bool>() ? "yes" : "no";
  return fallback;
}

double JsonNumber(const nlohmann::json& j, const char* key, double fallback) {
  return j.is_object() && j.contains(key) && j[key].is_number() ? j[key].get<double>() : fallback;
}

std::string FormatNumber(double value, int precision) {
  if (!std::isfinite(value)) return "–";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*g", std::max(1, precision), value);
  return buf;
}

std::string FormatPercent(double fraction, int decimals) {
  if (!std::isfinite(fraction)) return "–";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f %%", std::max(0, decimals), 100.0 * fraction);
  return buf;
}

void HtmlTable::AddRow(std::vector<Html> cells, RowKind kind) { rows.push_back({std::move(cells), kind}); }

HtmlPage::HtmlPage(std::string_view title) : title_(title) { body_ += "<h1>" + EscapeHtml(title) + "</h1>\n"; }

void HtmlPage::Heading(const Html& text) { body_ += "<h2>" + text.markup() + "</h2>\n"; }
void HtmlPage::Subheading(const Html& text) { body_ += "<h3>" + text.markup() + "</h3>\n"; }
void HtmlPage::Paragraph(const Html& text) { body_ += "<p>" + text.markup() + "</p>\n"; }

void HtmlPage::Note(const Html& text, NoteKind kind) {
  body_ += std::string("<div class=\"note") + (kind == NoteKind::kWarning ? " warning" : "") + "\">" + text.markup() +
           "</div>\n";
}

void HtmlPage::List(const std::vector<Html>& items) {
  body_ += "<ul>\n";
  for (const Html& i : items) body_ += "<li>" + i.markup() + "</li>\n";
  body_ += "</ul>\n";
}

void HtmlPage::Facts(const std::vector<std::pair<Html, Html>>& facts) {
  body_ += "<table class=\"facts\">\n";
  for (const auto& [k, v] : facts) body_ += "<tr><td>" + k.markup() + "</td><td>" + v.markup() + "</td></tr>\n";
  body_ += "</table>\n";
}

void HtmlPage::Table(const HtmlTable& t) {
  auto numeric = [&](std::size_t c) {
    return std::find(t.numeric_columns.begin(), t.numeric_columns.end(), static_cast<int>(c)) !=
           t.numeric_columns.end();
  };
  body_ += "<table>\n<tr>";
  for (const Html& h : t.header) body_ += "<th>" + h.markup() + "</th>";
  body_ += "</tr>\n";
  for (const auto& r : t.rows) {
    switch (r.kind) {
      case HtmlTable::RowKind::kNormal:
        body_ += "<tr>";
        break;
      case HtmlTable::RowKind::kChosen:
        body_ += "<tr class=\"chosen\">";
        break;
      case HtmlTable::RowKind::kDropped:
        body_ += "<tr class=\"dropped\">";
        break;
      case HtmlTable::RowKind::kFlagged:
        body_ += "<tr class=\"flagged\">";
        break;
    }
    for (std::size_t c = 0; c < r.cells.size(); ++c)
      body_ += (numeric(c) ? "<td class=\"num\">" : "<td>") + r.cells[c].markup() + "</td>";
    body_ += "</tr>\n";
  }
  body_ += "</table>\n";
  if (!t.caption.empty()) body_ += "<div class=\"caption\">" + t.caption.markup() + "</div>\n";
}

void HtmlPage::Figures(const std::vector<HtmlFigure>& figures) {
  body_ += "<div class=\"figures\">\n";
  for (const auto& f : figures) {
    body_ += "<figure>" + f.content.markup();
    if (!f.caption.empty()) body_ += "<figcaption>" + f.caption.markup() + "</figcaption>";
    body_ += "</figure>\n";
  }
  body_ += "</div>\n";
}

std::string HtmlPage::Render() const {
  return "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n<meta name=\"viewport\" "
         "content=\"width=device-width\">\n<title>" +
         EscapeHtml(title_) + "</title>\n<style>" + kStyle + "</style></head>\n<body>\n" + body_ + "</body></html>\n";
}

void HtmlPage::Write(const std::filesystem::path& path) const {
  if (path.has_parent_path()) std::filesystem::create_directories(path.parent_path());
  WriteFileAtomic(path, Render());
}

}  // namespace photorig::core
