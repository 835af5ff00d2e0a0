#include "fit/tiles.h"

#include <algorithm>
#include <chrono>
#include <string>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "core/material_writer.h"
#include "core/timer.h"

namespace photorig::fit {
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

using Clock = std::chrono::steady_clock;
using core::Since;

fs::path GlobalsPath(const fs::path& dir) { return dir / "globals.json"; }
fs::path TileRows(const fs::path& dir, int i) { return dir / ("tile-" + std::to_string(i) + ".exr"); }
fs::path TilePreview(const fs::path& dir, int i) { return dir / ("tile-" + std::to_string(i) + ".preview.exr"); }
fs::path TileRecord(const fs::path& dir, int i) { return dir / ("tile-" + std::to_string(i) + ".json"); }

// What a tile's bands depend on besides the globals: the data set and the options pass 2
// reads. A tile folder is used only by a process with the same values.
json PassTwoKey(const core::Dataset& d, const FitOptions& o, const StreamFitOptions& s) {
  return {{"dataset", d.root.filename().string()},
          {"width", d.info.width},
          {"height", d.info.height},
          {"lights", d.size()},
          {"model", o.auto_model ? std::string("auto") : std::string(ModelName(o.model))},
          {"quality", o.quality},
          {"holdout", o.holdout},
          {"light_stride", o.light_stride},
          {"normals", NormalsModeName(o.normals.mode)},
          {"normals_file", o.normals.file.string()},
          {"lambda", o.linear.lambda},
          {"linear_band_rows", o.linear.band_rows},
          {"saturation", o.validity.saturation},
          {"black", o.validity.black},
          {"fit_metrics_stride", o.fit_metrics_stride},
          {"band_rows", s.band_rows},
          {"reduce", s.reduce},
          {"compression", s.compression},
          {"zip_max_mib", s.zip_max_mib},
          {"preview_width", s.preview_width},
          {"fit_metric_pixels", s.fit_metric_pixels},
          {"held_out_metric_pixels", s.held_out_metric_pixels},
          {"tile_pixels", s.tile_pixels}};
}

json ReadJsonFile(const fs::path& path, const std::string& what) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) core::ThrowInput(path, 0, what + " not found (has its stage run?)");
  try {
    return json::parse(core::ReadFile(path));
  } catch (const json::exception& e) {
    core::ThrowInput(path, 0, what + ": not JSON (" + e.what() + ")");
  }
}

struct Folder {
  json doc;
  StreamGlobals globals;
  std::vector<std::pair<int, int>> tiles;
};

Folder ReadFolder(const core::Dataset& d, const FitOptions& o, const StreamFitOptions& s, const fs::path& dir) {
  const fs::path path = GlobalsPath(dir);
  Folder f;
  f.doc = ReadJsonFile(path, "the tiled fit's global terms");
  if (f.doc.value("format", "") != kTilesFormat)
    core::ThrowInput(path, 0, std::string("format: expected ") + kTilesFormat);
  const json key = PassTwoKey(d, o, s);
  const json& was = f.doc.at("key");
  for (const auto& [k, v] : key.items())
    if (!was.contains(k) || was[k] != v)
      throw core::InputError({path.string(), 0, 0, k},
                             "the tile folder was made with " + k + " = " + (was.contains(k) ? was[k].dump() : "?") +
                                 ", this run has " + v.dump() + ": run every stage with the same data set and options");
  f.globals = StreamGlobals::FromJson(f.doc.at("globals"), path);
  for (const auto& t : f.doc.at("tiles")) f.tiles.emplace_back(t.at(0).get<int>(), t.at(1).get<int>());
  return f;
}

std::vector<std::string> SampleChannels(const std::vector<int>& shown) {
  std::vector<std::string> names;
  for (int k : shown)
    for (const char* c : {"R", "G", "B"}) names.push_back("light" + std::to_string(k) + "." + c);
  return names;
}

}  // namespace

std::vector<std::pair<int, int>> TileBands(int bands, int tiles) {
  PHOTORIG_CHECK_GE(bands, 1);
  PHOTORIG_CHECK_GE(tiles, 1);
  tiles = std::min(tiles, bands);
  std::vector<std::pair<int, int>> out;
  for (int i = 0; i < tiles; ++i)
    out.emplace_back(int(int64_t(bands) * i / tiles), int(int64_t(bands) * (i + 1) / tiles));
  return out;
}

int TileCount(const fs::path& dir) {
  const json doc = ReadJsonFile(GlobalsPath(dir), "the tiled fit's global terms");
  try {
    return static_cast<int>(doc.at("tiles").size());
  } catch (const json::exception& e) {
    core::ThrowInput(GlobalsPath(dir), 0, std::string("tiles: ") + e.what());
  }
}

void FitTileGlobals(const core::Dataset& dataset, const FitOptions& options, const StreamFitOptions& stream, int tiles,
                    const fs::path& dir) {
  if (tiles < 1) throw core::InputError({"", 0, 0, "--tiles"}, "expected >= 1");
  const auto start = Clock::now();
  std::vector<uint8_t> mask = core::LoadMask(dataset);
  const StreamGlobals globals = FitStreamGlobals(dataset, options, stream, mask);
  const StreamBands bands(dataset, options, stream, globals, std::move(mask));
  json doc = {{"format", kTilesFormat}, {"key", PassTwoKey(dataset, options, stream)}};
  json ranges = json::array();
  for (const auto& [b0, b1] : TileBands(bands.bands(), tiles)) {
    const int y0 = b0 * bands.band_rows(), y1 = std::min(bands.height(), b1 * bands.band_rows());
    ranges.push_back({b0, b1, y0, y1});
  }
  doc["tiles"] = ranges;
  doc["globals"] = globals.ToJson();
  doc["seconds"] = Since(start);
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) core::ThrowErrno("create " + dir.string(), ec.value());
  core::WriteFileAtomic(GlobalsPath(dir), doc.dump(1) + "\n");
}

void FitTile(const core::Dataset& dataset, const FitOptions& options, const StreamFitOptions& stream,
             const fs::path& dir, int tile) {
  const auto start = Clock::now();
  const Folder f = ReadFolder(dataset, options, stream, dir);
  if (tile < 0 || tile >= int(f.tiles.size()))
    throw core::InputError({"", 0, 0, "--tile"}, "tile " + std::to_string(tile) + ": expected 0.." +
                                                     std::to_string(f.tiles.size() - 1) + " (the folder's tiles)");
  const StreamBands bands(dataset, options, stream, f.globals, core::LoadMask(dataset));
  const auto [b0, b1] = f.tiles[tile];
  const int y0 = b0 * bands.band_rows(), y1 = std::min(bands.height(), b1 * bands.band_rows());
  // A re-run (a task killed and started again) starts from nothing: the record goes first.
  std::error_code ec;
  fs::remove(TileRecord(dir, tile), ec);
  StreamFitResult result;
  bands.StartPreview(12, &result);
  core::MaterialWriterOptions wopt;
  wopt.compression = "none";  // a temporary file, read once by the merge
  core::MaterialWriter rows(TileRows(dir, tile), bands.width(), y1 - y0, bands.channel_names(), bands.header().model,
                            bands.header().params, bands.provenance(), wopt);
  const StreamBandTotals totals = bands.FitBands(
      b0, b1, [&rows](int h, const float* data) { rows.WriteRows(h, data); }, &result);
  rows.Commit();
  // The shown lights' samples at the preview points of the tile's rows.
  const auto [p0, p1] = bands.PreviewRows(b0, b1);
  if (p1 > p0 && !result.shown_lights.empty()) {
    const std::vector<std::string> names = SampleChannels(result.shown_lights);
    const int pw = result.preview_stack->width();
    std::vector<float> samples(std::size_t(p1 - p0) * pw * names.size());
    std::size_t i = 0;
    for (int py = p0; py < p1; ++py)
      for (int px = 0; px < pw; ++px)
        for (int k : result.shown_lights)
          for (int c = 0; c < 3; ++c)
            samples[i++] = result.preview_stack->storage() == core::StackStorage::kUInt16
                               ? float(result.preview_stack->U16(k).at(px, py, c))
                               : result.preview_stack->F32(k).at(px, py, c);
    core::MaterialWriter preview(TilePreview(dir, tile), pw, p1 - p0, names, "samples", json::object(), json::object(),
                                 wopt);
    preview.WriteRows(p1 - p0, samples.data());
    preview.Commit();
  }
  json record = {{"format", kTilesFormat},   {"tile", tile},
                 {"bands", {b0, b1}},        {"rows", {y0, y1}},
                 {"preview_rows", {p0, p1}}, {"totals", totals.ToJson()}};
  record["seconds"] = Since(start);
  core::WriteFileAtomic(TileRecord(dir, tile), record.dump(1) + "\n");
}

StreamFitResult MergeTiles(const core::Dataset& dataset, const FitOptions& options, const StreamFitOptions& stream,
                           const fs::path& dir, const fs::path& material_path, int shown_lights_max) {
  const auto start = Clock::now();
  const Folder f = ReadFolder(dataset, options, stream, dir);
  const StreamBands bands(dataset, options, stream, f.globals, core::LoadMask(dataset));
  // Every tile done, before anything is written.
  std::vector<json> records;
  for (int i = 0; i < int(f.tiles.size()); ++i) {
    records.push_back(ReadJsonFile(TileRecord(dir, i), "tile " + std::to_string(i) + "'s record"));
    const json& r = records.back();
    if (r.value("tile", -1) != i || r.at("bands") != json({f.tiles[i].first, f.tiles[i].second}))
      core::ThrowInput(TileRecord(dir, i), 0, "the record does not match the tile folder's plan");
  }
  StreamFitResult result;
  bands.StartPreview(shown_lights_max, &result);
  core::MaterialWriter writer(material_path, bands.width(), bands.height(), bands.channel_names(), bands.header().model,
                              bands.material_params(), bands.provenance(), bands.WriterOptions());
  StreamBandTotals totals;
  FitSummary::Tiles tiled;
  double task_seconds = f.doc.value("seconds", 0.0);
  const int nch = static_cast<int>(bands.channel_names().size());
  std::vector<float> band;
  for (int i = 0; i < int(f.tiles.size()); ++i) {
    const auto [b0, b1] = f.tiles[i];
    core::MaterialRowReader rows(TileRows(dir, i), bands.channel_names());
    const int y0 = b0 * bands.band_rows(), y1 = std::min(bands.height(), b1 * bands.band_rows());
    if (rows.width() != bands.width() || rows.height() != y1 - y0)
      core::ThrowInput(TileRows(dir, i), 0,
                       "expected " + std::to_string(bands.width()) + " x " + std::to_string(y1 - y0) + " rows");
    // The untiled fit's bands, in its order: the same WriteRows calls, the same bytes.
    for (int b = b0; b < b1; ++b) {
      const int by0 = b * bands.band_rows(), h = std::min(bands.height(), by0 + bands.band_rows()) - by0;
      band.resize(std::size_t(h) * bands.width() * nch);
      rows.ReadRows(h, band.data());
      bands.KeepPreview(by0, h, band.data(), nullptr, &result);
      writer.WriteRows(h, band.data());
    }
    const auto p = records[i].at("preview_rows");
    const int p0 = p.at(0).get<int>(), p1 = p.at(1).get<int>();
    if (p1 > p0 && !result.shown_lights.empty()) {
      core::MaterialRowReader samples(TilePreview(dir, i), SampleChannels(result.shown_lights));
      const int pw = result.preview_stack->width();
      if (samples.width() != pw || samples.height() != p1 - p0)
        core::ThrowInput(TilePreview(dir, i), 0, "preview samples of the wrong size");
      std::vector<float> s(std::size_t(p1 - p0) * pw * 3 * result.shown_lights.size());
      samples.ReadRows(p1 - p0, s.data());
      std::size_t at = 0;
      for (int py = p0; py < p1; ++py)
        for (int px = 0; px < pw; ++px)
          for (int k : result.shown_lights)
            for (int c = 0; c < 3; ++c, ++at) {
              if (result.preview_stack->storage() == core::StackStorage::kUInt16)
                result.preview_stack->U16(k).at(px, py, c) = static_cast<uint16_t>(s[at]);
              else
                result.preview_stack->F32(k).at(px, py, c) = s[at];
            }
    }
    totals.Add(StreamBandTotals::FromJson(records[i].at("totals"), TileRecord(dir, i)));
    task_seconds += records[i].value("seconds", 0.0);
    tiled.tiles.push_back({records[i].at("bands").get<std::array<int, 2>>(),
                           records[i].at("rows").get<std::array<int, 2>>(), records[i].value("seconds", 0.0)});
  }
  writer.Commit();
  bands.Finish(totals, Since(start), &result);
  tiled.globals_seconds = f.doc.value("seconds", 0.0);
  tiled.merge_seconds = Since(start);
  tiled.task_seconds = task_seconds + Since(start);
  result.summary.fit.tiles = std::move(tiled);
  return result;
}

}  // namespace photorig::fit
