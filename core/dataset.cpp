#include "core/dataset.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <sstream>

#include "core/capture_set.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/parallel.h"
#include "core/progress.h"
#include "core/text_reader.h"

namespace photorig::core {
namespace fs = std::filesystem;

namespace {

bool IsFile(const fs::path& p) {
  std::error_code ec;
  return fs::is_regular_file(p, ec);
}

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

bool IsImageName(const fs::path& p) {
  const std::string ext = Lower(p.extension().string());
  return ext == ".png" || ext == ".jpg" || ext == ".jpeg" || ext == ".tif" || ext == ".tiff" || ext == ".exr";
}

// A mask beside the images of an .lp folder: "mask.png" or "<anything>mask.png", not itself listed.
std::optional<fs::path> FindMaskBeside(const fs::path& dir, const std::vector<fs::path>& images) {
  std::vector<fs::path> candidates;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    if (!e.is_regular_file() || !IsImageName(e.path())) continue;
    const std::string stem = Lower(e.path().stem().string());
    if (stem.size() >= 4 && stem.compare(stem.size() - 4, 4, "mask") == 0 &&
        std::find(images.begin(), images.end(), e.path()) == images.end())
      candidates.push_back(e.path());
  }
  std::sort(candidates.begin(), candidates.end());
  if (candidates.empty()) return std::nullopt;
  return candidates.front();
}

void CheckImages(Dataset* d, const OpenDatasetOptions& options) {
  if (d->images.empty()) ThrowInput(d->descriptor, 0, "the set lists no images");
  for (std::size_t i = 0; i < d->images.size(); ++i) {
    if (!options.check_images && i > 0) break;
    const ImageInfo info = ReadImageInfo(d->images[i], d->read);
    if (i == 0) {
      d->info = info;
      continue;
    }
    if (info.width != d->info.width || info.height != d->info.height) {
      ThrowInput(d->images[i], 0,
                 "image is " + std::to_string(info.width) + "x" + std::to_string(info.height) + " but " +
                     d->images[0].filename().string() + " is " + std::to_string(d->info.width) + "x" +
                     std::to_string(d->info.height) + "; every image of a set must have one size");
    }
  }
  if (d->mask) {
    const ImageInfo m = ReadImageInfo(*d->mask);
    if (m.width != d->info.width || m.height != d->info.height)
      ThrowInput(*d->mask, 0,
                 "mask is " + std::to_string(m.width) + "x" + std::to_string(m.height) +
                     ", expected the images' size " + std::to_string(d->info.width) + "x" +
                     std::to_string(d->info.height));
  }
}

Dataset OpenLp(const fs::path& lp, const OpenDatasetOptions& options) {
  Dataset d;
  d.format = DatasetFormat::kLp;
  d.descriptor = lp;
  d.root = lp.has_parent_path() ? lp.parent_path() : fs::path(".");
  d.read.decode = options.decode;
  for (const LpEntry& e : ReadLp(lp)) {
    fs::path image = fs::path(e.file).is_absolute() ? fs::path(e.file) : d.root / e.file;
    if (!IsFile(image))
      ThrowInput(lp, e.line, "image '" + e.file + "' not found (paths are relative to the .lp's folder)");
    d.images.push_back(image);
    Light light;
    light.direction_in_sample = e.direction;
    d.lights.lights.push_back(light);
  }
  d.exposure_scale.assign(d.images.size(), 1.0);
  d.mask = FindMaskBeside(d.root, d.images);
  CheckImages(&d, options);
  return d;
}

std::vector<Eigen::Vector3d> ReadTriples(const fs::path& file, const std::string& what, bool unit) {
  return ParseVectorLines(ReadFile(file), file, what, unit);
}

Dataset OpenDiligent(const fs::path& dir, const OpenDatasetOptions& options) {
  Dataset d;
  d.format = DatasetFormat::kDiligent;
  d.root = dir;
  d.descriptor = dir / "light_directions.txt";
  d.read.decode = options.decode;
  const fs::path names_file = dir / "filenames.txt";
  std::vector<TextLine> names = ReadTextLines(names_file);
  const auto dirs = ReadTriples(d.descriptor, "light direction x y z", true);
  if (dirs.size() != names.size()) {
    ThrowInput(d.descriptor, 0,
               std::to_string(dirs.size()) + " light directions but " + names_file.filename().string() + " lists " +
                   std::to_string(names.size()) + " images; expected one line per image");
  }
  std::vector<Eigen::Vector3d> intensities;
  const fs::path intens_file = dir / "light_intensities.txt";
  if (IsFile(intens_file)) {
    intensities = ReadTriples(intens_file, "light intensity r g b", false);
    if (intensities.size() != names.size())
      ThrowInput(intens_file, 0,
                 std::to_string(intensities.size()) + " intensities for " + std::to_string(names.size()) +
                     " images; expected one 'r g b' line per image");
    d.has_intensities = true;
  }
  for (std::size_t i = 0; i < names.size(); ++i) {
    const fs::path image = dir / names[i].text;
    if (!IsFile(image)) ThrowInput(names_file, names[i].number, "image '" + names[i].text + "' not found");
    d.images.push_back(image);
    Light light;
    light.direction_in_sample = dirs[i];
    if (!intensities.empty()) {
      if ((intensities[i].array() <= 0).any())
        ThrowInput(intens_file, static_cast<int>(i + 1), "zero intensity; expected positive RGB values");
      light.intensity = intensities[i].cast<float>();
    }
    d.lights.lights.push_back(light);
  }
  d.exposure_scale.assign(d.images.size(), 1.0);
  if (IsFile(dir / "mask.png")) d.mask = dir / "mask.png";
  CheckImages(&d, options);
  return d;
}

Dataset OpenCapture(const fs::path& file, const OpenDatasetOptions& options) {
  const CaptureSet set = ReadCaptureSet(file);
  Dataset d;
  d.format = DatasetFormat::kCaptureSet;
  d.descriptor = file;
  d.root = file.parent_path();
  d.read.decode = options.decode;
  // Calibration: the one the set names, else calibration.json beside it.
  std::optional<Calibration> calibration;
  fs::path cal_path = set.calibration.empty() ? d.root / "calibration.json" : d.root / set.calibration;
  if (!options.calibration.empty()) {
    cal_path = options.calibration;
    if (!IsFile(cal_path)) ThrowInput(cal_path, 0, "calibration not found (expected a calibration.json)");
  }
  if (IsFile(cal_path))
    calibration = ReadCalibration(cal_path);
  else if (!set.calibration.empty())
    ThrowInput(file, 0, "calibration '" + set.calibration + "' not found");

  std::vector<int> ids;
  std::vector<double> exposures;
  for (const CaptureFrame& f : set.frames) {
    const CaptureState& s = set.states[f.state];
    if (s.kind != "light" || s.leds.size() != 1) continue;
    const fs::path image = d.root / f.file;
    if (!IsFile(image)) ThrowInput(file, 0, "frame '" + f.file + "' of state '" + s.name + "' is missing");
    d.images.push_back(image);
    ids.push_back(s.leds[0]);
    exposures.push_back(f.exposure_us > 0 ? f.exposure_us
                                          : (set.camera.exposure_us > 0 ? set.camera.exposure_us : 1.0));
  }
  if (d.images.empty()) ThrowInput(file, 0, "no single-LED light frames captured yet");
  if (calibration) {
    d.lights = calibration->Lights(ids, cal_path);
    d.camera = calibration->camera;
    if (!calibration->flat_field.empty()) d.flat_field = cal_path.parent_path() / calibration->flat_field;
    d.has_intensities = true;
  } else {
    for (int id : ids) {
      const CaptureLed* led = set.FindLed(id);
      PHOTORIG_CHECK(led != nullptr);
      Light light;
      light.intensity = led->intensity;
      if (led->direction) {
        light.direction_in_sample = *led->direction;
      } else if (led->position_mm) {
        light.position_in_sample_mm = *led->position_mm;
        light.direction_in_sample = led->position_mm->normalized();
        d.lights.model = LightModel::kPoint;
      } else {
        ThrowInput(file, 0,
                   "LED " + std::to_string(id) + " has neither a direction nor a position; run `photorig calibrate`");
      }
      d.lights.lights.push_back(light);
    }
  }
  // Normalise exposures to the median so values keep their usual range.
  std::vector<double> sorted = exposures;
  std::sort(sorted.begin(), sorted.end());
  const double ref = sorted[sorted.size() / 2];
  for (double e : exposures) d.exposure_scale.push_back(ref / e);
  // The capture set's own mask wins; otherwise the sample region the calibration saw.
  if (!set.mask.empty())
    d.mask = d.root / set.mask;
  else if (calibration && !calibration->sample_mask.empty())
    d.mask = cal_path.parent_path() / calibration->sample_mask;
  CheckImages(&d, options);
  return d;
}

}  // namespace

const char* ToString(DatasetFormat format) {
  switch (format) {
    case DatasetFormat::kCaptureSet:
      return "photorig capture set";
    case DatasetFormat::kLp:
      return "RTI .lp folder";
    case DatasetFormat::kDiligent:
      return "DiLiGenT folder";
  }
  return "?";
}

std::vector<LpEntry> ReadLp(const fs::path& path) { return ParseLp(ReadFile(path), path); }

std::vector<LpEntry> ParseLp(std::string_view text, const fs::path& path) {
  const std::vector<TextLine> lines = SplitTextLines(text);
  if (lines.empty()) ThrowInput(path, 0, "empty .lp file; expected a count line followed by 'file lx ly lz' lines");
  const auto head = SplitFields(lines[0].text);
  if (head.size() != 1) ThrowInput(path, lines[0].number, "expected the image count alone on the first line");
  const double count_d = ParseFinite(head[0], path, lines[0].number, "the image count");
  if (count_d < 1 || count_d != std::floor(count_d))
    ThrowInput(path, lines[0].number, "expected a positive integer image count, found '" + std::string(head[0]) + "'");
  const std::size_t count = static_cast<std::size_t>(count_d);
  if (lines.size() - 1 != count) {
    ThrowInput(path, lines[0].number,
               "count says " + std::to_string(count) + " images but " + std::to_string(lines.size() - 1) +
                   " light lines follow");
  }
  std::vector<LpEntry> entries;
  for (std::size_t i = 1; i < lines.size(); ++i) {
    const TextLine& line = lines[i];
    const auto fields = SplitFields(line.text);
    if (fields.size() < 4) {
      ThrowInput(path, line.number, "expected 'file lx ly lz', found " + std::to_string(fields.size()) + " fields");
    }
    LpEntry e;
    e.line = line.number;
    for (int k = 0; k < 3; ++k) {
      e.direction[k] = ParseFinite(fields[fields.size() - 3 + k], path, line.number, std::string("l") + "xyz"[k]);
    }
    if (!NormalizeDirection(&e.direction)) ThrowInput(path, line.number, "zero light vector; expected a direction");
    // The file name is everything before the three numbers: it may contain spaces.
    const char* name_end = fields[fields.size() - 4].data() + fields[fields.size() - 4].size();
    e.file = std::string(line.text.data(), name_end);
    if (e.file.size() >= 2 && e.file.front() == '"' && e.file.back() == '"')
      e.file = e.file.substr(1, e.file.size() - 2);
    entries.push_back(e);
  }
  return entries;
}

void WriteLp(const fs::path& path, const std::vector<LpEntry>& entries) {
  std::ostringstream s;
  s << entries.size() << "\n" << std::setprecision(9);
  for (const auto& e : entries) {
    PHOTORIG_CHECK(e.direction.allFinite() && e.direction.norm() > 0);
    const Eigen::Vector3d d = e.direction.normalized();
    s << e.file << " " << d.x() << " " << d.y() << " " << d.z() << "\n";
  }
  WriteFileAtomic(path, s.str());
}

Dataset OpenDataset(const fs::path& path, const OpenDatasetOptions& options) {
  std::error_code ec;
  if (!fs::exists(path, ec)) ThrowInput(path, 0, "no such file or folder");
  if (IsFile(path)) {
    const std::string ext = Lower(path.extension().string());
    if (ext == ".lp") return OpenLp(path, options);
    if (ext == ".json") return OpenCapture(path, options);
    ThrowInput(path, 0, "unknown data set file; expected a folder, a capture.json or an .lp file");
  }
  if (IsFile(path / "capture.json")) return OpenCapture(path / "capture.json", options);
  // DiLiGenT files carry intensities and a mask, so they win over an .lp in the same folder.
  if (IsFile(path / "light_directions.txt") && IsFile(path / "filenames.txt")) return OpenDiligent(path, options);
  std::vector<fs::path> lps;
  for (const auto& e : fs::directory_iterator(path, ec)) {
    if (e.is_regular_file() && Lower(e.path().extension().string()) == ".lp") lps.push_back(e.path());
  }
  std::sort(lps.begin(), lps.end());
  if (lps.size() == 1) return OpenLp(lps[0], options);
  if (lps.size() > 1) {
    ThrowInput(path, 0,
               "several .lp files here (" + lps[0].filename().string() + ", " + lps[1].filename().string() +
                   ", ...); name the one to use");
  }
  ThrowInput(path, 0,
             "not a data set: expected capture.json (photorig capture set), filenames.txt + light_directions.txt "
             "(DiLiGenT) or one .lp file (RTI)");
}

ImageStack LoadStack(const Dataset& dataset, const LoadStackOptions& options) {
  PHOTORIG_CHECK(options.channels == 1 || options.channels == 3);
  std::vector<int> indices = options.indices;
  if (indices.empty()) {
    for (int i = 0; i < dataset.size(); ++i) indices.push_back(i);
  }
  // Exposure differences need float storage (scaled values may exceed 1).
  const bool scaled =
      std::any_of(dataset.exposure_scale.begin(), dataset.exposure_scale.end(), [](double s) { return s != 1.0; });
  const StackStorage storage =
      options.storage.value_or(dataset.info.is_float || scaled ? StackStorage::kFloat : StackStorage::kUInt16);
  ImageStack stack(static_cast<int>(indices.size()), dataset.info.width, dataset.info.height, options.channels,
                   storage);
  ProgressOptions popts;
  popts.quiet = !options.progress;
  Progress progress("decode", static_cast<int64_t>(indices.size()), popts);
  ReadOptions read = dataset.read;
  read.channels = options.channels;
  const int row_begin = std::clamp(options.row_begin, 0, dataset.info.height);
  const int row_end =
      options.row_end < 0 ? dataset.info.height : std::clamp(options.row_end, row_begin, dataset.info.height);
  ParallelFor(static_cast<int>(indices.size()), options.threads, [&](int i, int) {
    const int k = indices[i];
    PHOTORIG_CHECK_LT(k, dataset.size());
    if (storage == StackStorage::kUInt16) {
      ReadImageRowsInto(dataset.images[k], read, stack.U16(i), row_begin, row_end);
    } else {
      Image image = ReadImage(dataset.images[k], read);
      auto out = stack.F32(i);
      if (image.width() != out.width() || image.height() != out.height())
        ThrowInput(dataset.images[k], 0, "image size differs from the set's");
      const float scale = static_cast<float>(dataset.exposure_scale.empty() ? 1.0 : dataset.exposure_scale[k]);
      const std::size_t row_values = std::size_t(image.width()) * image.channels();
      for (std::size_t j = row_begin * row_values; j < row_end * row_values; ++j)
        out.data()[j] = image.data()[j] * scale;
    }
    progress.Advance();
  });
  return stack;
}

void MaskRows(const std::vector<uint8_t>& mask, int width, int* row_begin, int* row_end) {
  PHOTORIG_CHECK(width > 0);
  const int height = static_cast<int>(mask.size() / std::size_t(width));
  *row_begin = *row_end = 0;
  bool any = false;
  for (int y = 0; y < height; ++y) {
    const uint8_t* m = &mask[std::size_t(y) * width];
    if (std::any_of(m, m + width, [](uint8_t v) { return v != 0; })) {
      if (!any) *row_begin = y;
      *row_end = y + 1;
      any = true;
    }
  }
}

std::vector<uint8_t> LoadMask(const Dataset& dataset) {
  const std::size_t n = std::size_t(dataset.info.width) * dataset.info.height;
  if (!dataset.mask) return std::vector<uint8_t>(n, 1);
  ReadOptions read;
  read.decode = ReadOptions::Decode::kLinear;
  read.channels = 1;
  const Image m = ReadImage(*dataset.mask, read);
  if (m.width() != dataset.info.width || m.height() != dataset.info.height)
    ThrowInput(*dataset.mask, 0, "mask size differs from the images'");
  std::vector<uint8_t> mask(n);
  for (std::size_t i = 0; i < n; ++i) mask[i] = m.data()[i] > 0.5f ? 1 : 0;
  return mask;
}

}  // namespace photorig::core
