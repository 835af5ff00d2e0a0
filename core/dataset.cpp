#include "core/dataset.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <sstream>

#include "core/capture_set.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/json_util.h"
#include "core/parallel.h"
#include "core/progress.h"
#include "core/relight_files.h"
#include "core/text_reader.h"

namespace photorig::core {
namespace fs = std::filesystem;

namespace {

bool IsFile(const fs::path& p) {
  std::error_code ec;
  return fs::is_regular_file(p, ec);
}

// Why `p` is not an image file to read: "not found", "is a folder", "is a FIFO", ...
std::string NotAFile(const fs::path& p) {
  std::error_code ec;
  const fs::file_status st = fs::status(p, ec);
  switch (st.type()) {
    case fs::file_type::not_found:
      return "not found";
    case fs::file_type::directory:
      return "is a folder, not an image file";
    case fs::file_type::fifo:
      return "is a FIFO, not an image file";
    case fs::file_type::character:
    case fs::file_type::block:
      return "is a device, not an image file";
    case fs::file_type::socket:
      return "is a socket, not an image file";
    default:
      return ec ? "cannot be read (" + ec.message() + ")" : "is not a regular file";
  }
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

// Per-light RGB intensities divide the samples: each must be a normal positive float within
// a factor 1e6 of the set's median (a 0 or a 1e-300 would turn noise into a huge albedo).
// `where(k)` names the light's file/line/key in the error.
template <typename Where>
void CheckIntensities(const LightSet& lights, Where&& where) {
  std::vector<float> all;
  for (const Light& l : lights.lights)
    for (int c = 0; c < 3; ++c) all.push_back(l.intensity[c]);
  if (all.empty()) return;
  std::vector<float> sorted = all;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  const double median = sorted[sorted.size() / 2];
  for (std::size_t k = 0; k < lights.lights.size(); ++k)
    for (int c = 0; c < 3; ++c) {
      const double v = lights.lights[k].intensity[c];
      if (!(v >= 1e-30) || !std::isfinite(v) || !(median > 0) || v < median * 1e-6 || v > median * 1e6) {
        std::ostringstream m;
        m << "light intensity " << v << " (channel "
          << "RGB"[c] << ") is unusable: expected a positive value within "
          << "a factor 1e6 of the set's median (" << median << ")";
        where(static_cast<int>(k), m.str());
      }
    }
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

// A dataset of `format` described by `descriptor`, its images found relative to `root`.
Dataset NewDataset(DatasetFormat format, const fs::path& descriptor, const fs::path& root,
                   const OpenDatasetOptions& options) {
  Dataset d;
  d.format = format;
  d.descriptor = descriptor;
  d.root = root;
  d.read.decode = options.decode;
  return d;
}

// The folder of a descriptor file ("." for a bare file name).
fs::path FolderOf(const fs::path& file) { return file.has_parent_path() ? file.parent_path() : fs::path("."); }

Dataset OpenLp(const fs::path& lp, const OpenDatasetOptions& options) {
  Dataset d = NewDataset(DatasetFormat::kLp, lp, FolderOf(lp), options);
  for (const LpEntry& e : ReadLp(lp)) {
    fs::path image = fs::path(e.file).is_absolute() ? fs::path(e.file) : d.root / e.file;
    if (!IsFile(image))
      ThrowInput(lp, e.line, "image '" + e.file + "' " + NotAFile(image) + " (paths are relative to the .lp's folder)");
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
  Dataset d = NewDataset(DatasetFormat::kDiligent, dir / "light_directions.txt", dir, options);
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
    if (!IsFile(image)) ThrowInput(names_file, names[i].number, "image '" + names[i].text + "' " + NotAFile(image));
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
  if (d.has_intensities)
    CheckIntensities(d.lights, [&](int k, const std::string& m) { ThrowInput(intens_file, k + 1, m); });
  d.exposure_scale.assign(d.images.size(), 1.0);
  if (IsFile(dir / "mask.png")) d.mask = dir / "mask.png";
  CheckImages(&d, options);
  return d;
}

Dataset OpenCapture(const fs::path& file, const OpenDatasetOptions& options) {
  const CaptureSet set = ReadCaptureSet(file);
  Dataset d = NewDataset(DatasetFormat::kCaptureSet, file, file.parent_path(), options);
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
    if (s.kind != StateKind::kLight || s.leds.size() != 1) continue;
    const fs::path image = d.root / f.file;
    if (!IsFile(image))
      ThrowInput(file, 0,
                 "frame '" + f.file + "' of state '" + s.name + "' " +
                     (NotAFile(image) == "not found" ? "is missing" : NotAFile(image)));
    d.images.push_back(image);
    ids.push_back(s.leds[0]);
    exposures.push_back(f.exposure_us > 0 ? f.exposure_us : set.camera.exposure_us);
  }
  if (d.images.empty()) ThrowInput(file, 0, "no single-LED light frames captured yet");
  if (calibration) {
    d.calibration_file = cal_path;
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
  CheckIntensities(d.lights, [&](int k, const std::string& m) {
    if (d.calibration_file)
      throw InputError({d.calibration_file->string(), 0, 0, "leds (id " + std::to_string(ids[k]) + ")/intensity"}, m);
    throw InputError({file.string(), 0, 0, "leds (id " + std::to_string(ids[k]) + ")/intensity"}, m);
  });
  // Exposures: all known (> 0) or all unknown (0: taken as equal); never a mix.
  const auto known = std::count_if(exposures.begin(), exposures.end(), [](double e) { return e > 0; });
  if (known != 0 && known != static_cast<std::ptrdiff_t>(exposures.size()))
    ThrowInput(file, 0,
               "frames/exposure_us: " + std::to_string(exposures.size() - known) + " of " +
                   std::to_string(exposures.size()) +
                   " light frames have no exposure (0) and neither has camera/exposure_us; expected every "
                   "exposure > 0, or none given");
  for (double& e : exposures)
    if (!(e > 0)) e = 1.0;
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
  if (d.info.width != set.camera.width || d.info.height != set.camera.height)
    throw InputError({file.string(), 0, 0, "/camera/width"},
                     "camera is " + std::to_string(set.camera.width) + "x" + std::to_string(set.camera.height) +
                         " but the frames are " + std::to_string(d.info.width) + "x" + std::to_string(d.info.height) +
                         "; expected the frames' size");
  if (d.camera && (d.camera->intrinsics.width != d.info.width || d.camera->intrinsics.height != d.info.height))
    throw InputError({cal_path.string(), 0, 0, "/camera/intrinsics/width"},
                     "intrinsics are for " + std::to_string(d.camera->intrinsics.width) + "x" +
                         std::to_string(d.camera->intrinsics.height) + " images but the frames are " +
                         std::to_string(d.info.width) + "x" + std::to_string(d.info.height) +
                         "; calibrate this camera mode");
  return d;
}

// A folder calibrated by `photorig calibrate spheres`: calibration.json lists the frames
// ("images", one per LED, relative to the json) beside its lights, camera and sample mask.
Dataset OpenImageFolder(const fs::path& json_path, const OpenDatasetOptions& options) {
  const nlohmann::json doc = JsonReader::Parse(ReadFile(json_path), json_path);
  const Calibration cal = CalibrationFromJson(doc, json_path);
  const JsonReader images = JsonReader(doc, json_path).At("images");
  if (images.ArraySize() != cal.leds.size())
    images.Fail(std::to_string(cal.leds.size()) + " image names (one per LED of \"leds\"), found " +
                std::to_string(images.ArraySize()));
  Dataset d = NewDataset(DatasetFormat::kImageFolder, json_path, FolderOf(json_path), options);
  std::vector<int> ids;
  for (std::size_t i = 0; i < images.ArraySize(); ++i) {
    const std::string name = images.At(i).String();
    const fs::path image = fs::path(name).is_absolute() ? fs::path(name) : d.root / name;
    if (!IsFile(image)) ThrowInput(json_path, 0, "images[" + std::to_string(i) + "]: '" + name + "' not found");
    d.images.push_back(image);
    ids.push_back(cal.leds[i].id);
  }
  d.lights = cal.Lights(ids, json_path);
  d.camera = cal.camera;
  d.has_intensities = true;
  if (!cal.flat_field.empty()) d.flat_field = d.root / cal.flat_field;
  if (!cal.sample_mask.empty()) d.mask = d.root / cal.sample_mask;
  d.exposure_scale.assign(d.images.size(), 1.0);
  CheckImages(&d, options);
  return d;
}

// A ReLight project: "*.relight", or the hidden ".relight" ReLight writes into an image folder.
bool IsRelightProject(const fs::path& p) {
  return Lower(p.extension().string()) == ".relight" || Lower(p.filename().string()) == ".relight";
}

bool IsImageFolderCalibration(const fs::path& json_path) {
  if (!IsFile(json_path)) return false;
  const nlohmann::json doc = JsonReader::Parse(ReadFile(json_path), json_path);
  return doc.is_object() && doc.contains("images") && doc.contains("leds");
}

// ReLight's light files: a .relight project names its images; a .dome holds only directions,
// one per image of its folder in name order.
Dataset OpenRelight(const fs::path& file, const OpenDatasetOptions& options) {
  Dataset d = NewDataset(DatasetFormat::kRelight, file, FolderOf(file), options);
  auto add = [&](const fs::path& image, const Eigen::Vector3d& direction) {
    d.images.push_back(image);
    Light light;
    light.direction_in_sample = direction.normalized();
    d.lights.lights.push_back(light);
  };
  if (IsRelightProject(file)) {
    for (const RelightImage& e : ReadRelightProject(file)) {
      const fs::path image = d.root / e.file;
      if (!IsFile(image)) ThrowInput(file, 0, "image '" + e.file + "' not found (relative to the project's folder)");
      add(image, e.direction);
    }
  } else {
    const RelightDome dome = ReadRelightDome(file);
    std::vector<fs::path> frames;
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(d.root, ec)) {
      const std::string stem = Lower(e.path().stem().string());
      if (e.is_regular_file() && IsImageName(e.path()) && Lower(e.path().extension().string()) != ".exr" &&
          stem.rfind("sphere_", 0) != 0 && stem.find("mask") == std::string::npos)
        frames.push_back(e.path());
    }
    std::sort(frames.begin(), frames.end());
    if (frames.size() != dome.directions.size())
      ThrowInput(file, 0,
                 std::to_string(dome.directions.size()) + " light directions but the folder holds " +
                     std::to_string(frames.size()) + " images; expected one direction per image (in name order)");
    for (std::size_t i = 0; i < frames.size(); ++i) add(frames[i], dome.directions[i]);
  }
  d.exposure_scale.assign(d.images.size(), 1.0);
  d.mask = FindMaskBeside(d.root, d.images);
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
    case DatasetFormat::kImageFolder:
      return "image folder calibrated by `photorig calibrate spheres`";
    case DatasetFormat::kRelight:
      return "ReLight project / dome folder";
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
    if (ext == ".json" && IsImageFolderCalibration(path)) return OpenImageFolder(path, options);
    if (ext == ".json") return OpenCapture(path, options);
    if (IsRelightProject(path) || ext == ".dome") return OpenRelight(path, options);
    ThrowInput(path, 0,
               "unknown data set file; expected a folder, a capture.json, a calibration.json, an .lp, a .relight or a "
               ".dome file");
  }
  if (IsFile(path / "capture.json")) return OpenCapture(path / "capture.json", options);
  // DiLiGenT files carry intensities and a mask, so they win over an .lp in the same folder.
  if (IsFile(path / "light_directions.txt") && IsFile(path / "filenames.txt")) return OpenDiligent(path, options);
  if (IsImageFolderCalibration(path / "calibration.json")) return OpenImageFolder(path / "calibration.json", options);
  std::vector<fs::path> lps, relights;
  for (const auto& e : fs::directory_iterator(path, ec)) {
    const std::string ext = Lower(e.path().extension().string());
    if (e.is_regular_file() && ext == ".lp") lps.push_back(e.path());
    if (e.is_regular_file() && (IsRelightProject(e.path()) || ext == ".dome")) relights.push_back(e.path());
  }
  std::sort(lps.begin(), lps.end());
  if (lps.size() == 1) return OpenLp(lps[0], options);
  if (lps.size() > 1) {
    ThrowInput(path, 0,
               "several .lp files here (" + lps[0].filename().string() + ", " + lps[1].filename().string() +
                   ", ...); name the one to use");
  }
  // A .relight project names its images: it wins over a .dome beside it.
  std::sort(relights.begin(), relights.end(), [](const fs::path& a, const fs::path& b) {
    return std::make_pair(!IsRelightProject(a), a) < std::make_pair(!IsRelightProject(b), b);
  });
  if (!relights.empty()) return OpenRelight(relights[0], options);
  ThrowInput(path, 0,
             "not a data set: expected capture.json (photorig capture set), filenames.txt + light_directions.txt "
             "(DiLiGenT), calibration.json (`photorig calibrate spheres FOLDER`), one .lp file (RTI) or a ReLight "
             ".relight/.dome");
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
  // So does a flat field (corrected values exceed 1 where the lens vignettes).
  const bool flat = dataset.flat_field && options.apply_flat_field;
  const StackStorage storage =
      options.storage.value_or(dataset.info.is_float || scaled || flat ? StackStorage::kFloat : StackStorage::kUInt16);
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
  if (flat) {
    const std::optional<Image> field = LoadFlatField(dataset, {});
    PHOTORIG_CHECK(storage == StackStorage::kFloat);  // a forced 16-bit storage cannot hold corrected values
    ApplyFlatField(*field, 0, 1, options.flat_saturation, &stack);  // rows not decoded stay 0
  }
  return stack;
}

std::optional<Image> LoadFlatField(const Dataset& dataset, const std::vector<uint8_t>& mask) {
  if (!dataset.flat_field) return std::nullopt;
  const fs::path& path = *dataset.flat_field;
  if (!IsFile(path)) ThrowInput(path, 0, "flat field named by the calibration " + NotAFile(path));
  ReadOptions read;
  read.decode = ReadOptions::Decode::kLinear;
  read.channels = 1;
  Image flat = ReadImage(path, read);
  if (flat.width() != dataset.info.width || flat.height() != dataset.info.height)
    ThrowInput(path, 0,
               "flat field is " + std::to_string(flat.width()) + "x" + std::to_string(flat.height()) +
                   ", expected the images' size " + std::to_string(dataset.info.width) + "x" +
                   std::to_string(dataset.info.height));
  float max = 0;
  for (std::size_t i = 0; i < flat.size(); ++i) max = std::max(max, flat.data()[i]);
  if (!(max > 0)) ThrowInput(path, 0, "flat field holds no positive value; expected the relative response (max 1)");
  for (std::size_t i = 0; i < flat.size(); ++i) {
    flat.data()[i] /= max;
    if ((mask.empty() || mask[i]) && !(flat.data()[i] > 1e-3f))
      ThrowInput(path, 0,
                 "flat field is " + std::to_string(flat.data()[i]) + " of its max at pixel (" +
                     std::to_string(i % flat.width()) + ", " + std::to_string(i / flat.width()) +
                     "); expected > 0.001 on the sample");
  }
  return flat;
}

void ApplyFlatField(const Image& flat, int row0, int reduce, float saturation, ImageStack* stack) {
  PHOTORIG_CHECK(stack->storage() == StackStorage::kFloat);
  PHOTORIG_CHECK_GE(reduce, 1);
  PHOTORIG_CHECK_EQ(flat.channels(), 1);
  const int w = stack->width(), h = stack->height(), ch = stack->channels();
  // Per stack pixel: 1 / (mean flat over its block), 1 where the flat field is ~0 (off the sample).
  std::vector<float> inv(std::size_t(w) * h, 1.0f);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      double sum = 0;
      int n = 0;
      for (int fy = row0 + y * reduce; fy < std::min(flat.height(), row0 + (y + 1) * reduce); ++fy)
        for (int fx = x * reduce; fx < std::min(flat.width(), (x + 1) * reduce); ++fx, ++n) sum += flat.at(fx, fy);
      if (n > 0 && sum / n > 1e-3) inv[std::size_t(y) * w + x] = static_cast<float>(n / sum);
    }
  for (int k = 0; k < stack->count(); ++k) {
    float* d = stack->F32(k).data();
    for (std::size_t p = 0; p < inv.size(); ++p) {
      float* s = d + p * ch;
      float mx = 0;
      for (int c = 0; c < ch; ++c) mx = std::max(mx, s[c]);
      const bool saturated = mx >= saturation;
      for (int c = 0; c < ch; ++c) s[c] *= inv[p];
      if (saturated && inv[p] < 1.0f)
        for (int c = 0; c < ch; ++c) s[c] = std::max(s[c], saturation);
    }
  }
}

std::vector<fs::path> DatasetFiles(const Dataset& dataset) {
  std::vector<fs::path> files = dataset.images;
  files.push_back(dataset.descriptor);
  if (dataset.mask) files.push_back(*dataset.mask);
  if (dataset.flat_field) files.push_back(*dataset.flat_field);
  if (dataset.calibration_file) files.push_back(*dataset.calibration_file);
  if (dataset.format == DatasetFormat::kDiligent) {
    files.push_back(dataset.root / "filenames.txt");
    files.push_back(dataset.root / "light_intensities.txt");
  }
  return files;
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

namespace {
void ApplyRoi(const Dataset& d, std::vector<uint8_t>* mask) {
  if (!d.roi) return;
  const auto [x0, y0, w, h] = *d.roi;
  if (x0 < 0 || y0 < 0 || w <= 0 || h <= 0 || x0 + w > d.info.width || y0 + h > d.info.height)
    throw InputError({"", 0, 0, "--roi"}, "X,Y,W,H = " + std::to_string(x0) + "," + std::to_string(y0) + "," +
                                              std::to_string(w) + "," + std::to_string(h) +
                                              ": expected a rectangle inside the " + std::to_string(d.info.width) +
                                              "x" + std::to_string(d.info.height) + " images");
  for (int y = 0; y < d.info.height; ++y)
    for (int x = 0; x < d.info.width; ++x)
      if (x < x0 || y < y0 || x >= x0 + w || y >= y0 + h) (*mask)[std::size_t(y) * d.info.width + x] = 0;
}
}  // namespace

std::vector<uint8_t> LoadMask(const Dataset& dataset) {
  const std::size_t n = std::size_t(dataset.info.width) * dataset.info.height;
  if (!dataset.mask) {
    std::vector<uint8_t> all(n, 1);
    ApplyRoi(dataset, &all);
    return all;
  }
  ReadOptions read;
  read.decode = ReadOptions::Decode::kLinear;
  read.channels = 1;
  const Image m = ReadImage(*dataset.mask, read);
  if (m.width() != dataset.info.width || m.height() != dataset.info.height)
    ThrowInput(*dataset.mask, 0, "mask size differs from the images'");
  std::vector<uint8_t> mask(n);
  for (std::size_t i = 0; i < n; ++i) mask[i] = m.data()[i] > 0.5f ? 1 : 0;
  ApplyRoi(dataset, &mask);
  return mask;
}

}  // namespace photorig::core
