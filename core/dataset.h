#pragma once
// A multi-light image set, whatever folder it came from: a photorig capture set, an RTI
// folder with an .lp file, or a DiLiGenT folder. OpenDataset() detects the format, checks
// every image header (present, readable, one size) and returns images + lights + mask;
// LoadStack() decodes the images in parallel, once.

#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/calibration_file.h"
#include "core/image.h"
#include "core/image_io.h"
#include "core/lights.h"

namespace photorig::core {

// kImageFolder: a folder of frames with the calibration.json `photorig calibrate spheres` wrote
// (its "images" list); kRelight: a folder with a ReLight .relight project or .dome file.
enum class DatasetFormat { kCaptureSet, kLp, kDiligent, kImageFolder, kRelight };
const char* ToString(DatasetFormat format);

struct Dataset {
  DatasetFormat format = DatasetFormat::kLp;
  std::filesystem::path root;                 // the folder
  std::filesystem::path descriptor;           // capture.json, the .lp file or light_directions.txt
  std::vector<std::filesystem::path> images;  // one per light, resolved paths
  LightSet lights;                            // same order as images
  std::vector<double> exposure_scale;         // per image: multiply samples by this (1 unless exposures differ)
  std::optional<std::filesystem::path> mask;
  std::optional<CameraGeometry> camera;                   // from a capture set's calibration
  std::optional<std::filesystem::path> flat_field;        // from the calibration; LoadStack applies it
  std::optional<std::filesystem::path> calibration_file;  // the calibration.json read, if any
  ReadOptions read;                                       // how images are decoded
  ImageInfo info;                                         // of the first image (all share size and depth)
  bool has_intensities = false;                           // per-light RGB intensities came from the data
  // x, y, width, height (pixels): LoadMask keeps only this rectangle of the mask (--roi).
  std::optional<std::array<int, 4>> roi;

  int size() const { return static_cast<int>(images.size()); }
};

struct OpenDatasetOptions {
  // Decoding of 8-bit images (kAuto = sRGB).
  ReadOptions::Decode decode = ReadOptions::Decode::kAuto;
  // Read every image's header to check presence, readability and size (cheap; on by default).
  bool check_images = true;
  // Capture sets: this calibration.json instead of the one the set names (or the one beside it).
  std::filesystem::path calibration;
};

// `path` may be a folder (detected: capture.json, else DiLiGenT's light_directions.txt +
// filenames.txt, else a calibration.json listing its images (`photorig calibrate spheres`),
// else a single *.lp, else a single ReLight .relight or .dome) or a file (capture.json,
// calibration.json, an .lp, a .relight or a .dome). InputError naming the file and line on
// anything malformed.
Dataset OpenDataset(const std::filesystem::path& path, const OpenDatasetOptions& options = {});

// Every file the data set is read from (images, descriptor, mask, calibration, flat field,
// DiLiGenT's side files): what no output may replace (core::CheckOutputPath).
std::vector<std::filesystem::path> DatasetFiles(const Dataset& dataset);

// --- .lp files -------------------------------------------------------------------------------

struct LpEntry {
  std::string file;           // as written (may contain spaces; relative to the .lp's folder)
  Eigen::Vector3d direction;  // unit, x right, y up, z toward the camera
  int line = 0;
};

// First line: count N; then N lines "file lx ly lz". CRLF, blank lines and '#' comments are
// accepted; a count that disagrees with the lines, non-numeric or non-finite values and zero
// vectors are InputErrors naming file:line.
std::vector<LpEntry> ReadLp(const std::filesystem::path& path);
// The same for text in memory; `source` names it in errors.
std::vector<LpEntry> ParseLp(std::string_view text, const std::filesystem::path& source);
// Writes an .lp atomically; directions are normalised.
void WriteLp(const std::filesystem::path& path, const std::vector<LpEntry>& entries);

// --- decoding --------------------------------------------------------------------------------

struct LoadStackOptions {
  int threads = 0;           // 0 = all cores
  std::vector<int> indices;  // images to load (dataset order); empty = all
  int channels = 3;          // 1 or 3
  bool progress = true;      // show a progress reporter on stderr
  // Storage: 16-bit for 8/16-bit files of one exposure, float for float files or when the
  // exposures differ (Dataset::exposure_scale is applied in float storage only), unless forced.
  std::optional<StackStorage> storage;
  // Decode only rows [row_begin, row_end) of every image (row_end < 0: through the last row);
  // the stack's other rows stay 0. PNGs stop decoding after row_end - 1, so a fit that reads
  // only its mask's bounding rows (MaskRows) passes them here and decodes less.
  int row_begin = 0;
  int row_end = -1;
  // With a flat field: a sample saturated before the correction stays >= this after it (as
  // fit::SampleValidity::saturation, so the fit still leaves it out).
  float flat_saturation = 0.995f;
  // Divide by the set's flat field when it has one (off for raw statistics: `photorig info`).
  bool apply_flat_field = true;
};

// Decodes the selected images in parallel into one stack (normalised linear values, exposure
// scale applied for float storage only — see Dataset::exposure_scale). With a flat field the
// storage is float and every sample is divided by it (ApplyFlatField).
ImageStack LoadStack(const Dataset& dataset, const LoadStackOptions& options = {});

// --- flat field (vignetting) -----------------------------------------------------------------

// The calibration's flat field as one float channel normalised to max 1, or nullopt when the
// set has none. InputError naming the file when its size differs from the images', or when
// a value is not finite, or not positive (> 1e-3 of the max) inside the mask.
std::optional<Image> LoadFlatField(const Dataset& dataset, const std::vector<uint8_t>& mask);

// Divides rows [0, stack->height()) of every image of a float stack by the flat field's rows
// [row0, row0 + height), averaged over `reduce` x `reduce` blocks for a reduced stack (its
// pixel (x, y) covers flat pixels [x·reduce, (x+1)·reduce) and rows row0 + the same in y). A
// sample whose largest channel is >= `saturation` before is kept >= it (still saturated).
void ApplyFlatField(const Image& flat, int row0, int reduce, float saturation, ImageStack* stack);

// The mask as one byte per pixel (1 = sample), all ones when the dataset has none, limited to
// Dataset::roi when set. InputError when the mask's size differs from the images' or the roi
// lies outside them.
std::vector<uint8_t> LoadMask(const Dataset& dataset);

// The bounding rows [*row_begin, *row_end) of the set pixels of a width-wide mask
// (both 0 when none is set).
void MaskRows(const std::vector<uint8_t>& mask, int width, int* row_begin, int* row_end);

}  // namespace photorig::core
