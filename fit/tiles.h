#pragma once
// The tiled fit (`photorig fit --tiles N`, docs/fit.md "Tiled fit"): the streaming fit's bands
// of rows split into N tiles of whole bands, each fitted as a task of its own — on this machine
// one after another, or as a Slurm job array — with the global terms fitted once and shared:
//
//   globals  FitStreamGlobals (pass 1: lights, normals verdict, model selection, lobe)
//            → DIR/globals.json
//   tile i   StreamBands::FitBands over the tile's bands, with the globals read back
//            → DIR/tile-i.exr (its material rows), DIR/tile-i.preview.exr (the report's
//              samples of the shown lights) and DIR/tile-i.json (its sums; written last: the
//              tile's done record)
//   merge    the tiles' rows, in order and in the same bands, into one material; the sums
//            added; the report
//
// A tile holds whole bands, and each band is fitted from the same rows with the same global
// terms as in the untiled streaming fit, so the merged material is byte-identical to
// FitStreaming's with the same options (the test checks it); the report's metrics are sums
// associated differently (equal within float rounding). Memory per task is the streaming
// fit's: a few bands, the mask, the preview — not the tile.

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "core/dataset.h"
#include "fit/fit.h"
#include "fit/stream_fit.h"

namespace photorig::fit {

inline constexpr const char* kTilesFormat = "photorig.fit-tiles/1";

// Bands [first, second) of each tile: `tiles` runs of whole bands, as equal as can be
// (tiles > bands gives `bands` tiles).
std::vector<std::pair<int, int>> TileBands(int bands, int tiles);

// The stages. `dir` is the tile folder (created by the globals stage). Every stage checks that
// the folder was made for this dataset and these options (InputError naming the option that
// differs).
void FitTileGlobals(const core::Dataset& dataset, const FitOptions& options, const StreamFitOptions& stream, int tiles,
                    const std::filesystem::path& dir);
void FitTile(const core::Dataset& dataset, const FitOptions& options, const StreamFitOptions& stream,
             const std::filesystem::path& dir, int tile);
// Writes the material to `material_path` (atomically) and returns what FitStreaming returns
// (report "tiles" added). InputError naming the tile when one is missing or incomplete.
StreamFitResult MergeTiles(const core::Dataset& dataset, const FitOptions& options, const StreamFitOptions& stream,
                           const std::filesystem::path& dir, const std::filesystem::path& material_path,
                           int shown_lights_max = 12);

// The tile count a folder was made for (its globals.json); InputError when it has none.
int TileCount(const std::filesystem::path& dir);

}  // namespace photorig::fit
