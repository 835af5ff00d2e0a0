#include "rig-config/rig.h"

#include <yaml-cpp/yaml.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <set>
#include <sstream>

#include "core/error.h"
#include "core/fs.h"
#include "rig-config/bundled_rigs.h"

namespace photorig::rigconfig {

const char* ToString(PixelFormat format) {
  switch (format) {
    case PixelFormat::kYuyv:
      return "YUYV";
    case PixelFormat::kGrey:
      return "GREY";
    case PixelFormat::kY16:
      return "Y16";
    case PixelFormat::kRgb24:
      return "RGB24";
  }
  return "?";
}

int BytesPerPixel(PixelFormat format) {
  switch (format) {
    case PixelFormat::kYuyv:
      return 2;
    case PixelFormat::kGrey:
      return 1;
    case PixelFormat::kY16:
      return 2;
    case PixelFormat::kRgb24:
      return 3;
  }
  return 0;
}

int BitsPerSample(PixelFormat format) { return format == PixelFormat::kY16 ? 16 : 8; }

bool IsColour(PixelFormat format) { return format == PixelFormat::kYuyv || format == PixelFormat::kRgb24; }

const char* ToString(Transfer transfer) { return transfer == Transfer::kSrgb ? "srgb" : "linear"; }

Eigen::Vector2d AprilTagBoard::TagCentre(int r, int c) const {
  const double pitch = tag_size_mm + spacing_mm;
  return {centre_mm.x() + (c - (cols - 1) * 0.5) * pitch, centre_mm.y() + ((rows - 1) * 0.5 - r) * pitch};
}

int Rig::FindLed(int id) const {
  for (std::size_t i = 0; i < leds.size(); ++i) {
    if (leds[i].id == id) return static_cast<int>(i);
  }
  return -1;
}

std::vector<int> Rig::CaptureOrder() const {
  std::vector<int> order;
  if (sequence.order.empty()) {
    for (std::size_t i = 0; i < leds.size(); ++i) order.push_back(static_cast<int>(i));
  } else {
    for (int id : sequence.order) {
      const int i = FindLed(id);
      PHOTORIG_CHECK_GE(i, 0);
      order.push_back(i);
    }
  }
  return order;
}

std::vector<double> Rig::Exposures() const {
  if (!sequence.exposure_brackets_us.empty()) return sequence.exposure_brackets_us;
  return {camera.exposure_us};
}

double Rig::BoardExposureUs() const {
  return std::max(1.0, Exposures().front() / double(std::max<std::size_t>(1, leds.size())));
}

std::string LedStateName(int id) {
  char name[32];
  std::snprintf(name, sizeof name, "led%02d", id);
  return name;
}

namespace {

std::string Describe(const YAML::Node& n) {
  switch (n.Type()) {
    case YAML::NodeType::Null:
      return "nothing";
    case YAML::NodeType::Sequence:
      return "a list";
    case YAML::NodeType::Map:
      return "a mapping";
    case YAML::NodeType::Scalar:
      return (n.Tag() == "!" ? "the quoted string \"" : "'") + n.Scalar() + (n.Tag() == "!" ? "\"" : "'");
    default:
      return "an undefined value";
  }
}

std::string FormatNumber(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

// A YAML node with its key path and file, for messages.
class Value {
 public:
  // `at` is the node whose position messages report (the key, for an empty value).
  Value(YAML::Node node, std::string path, const std::string* file, std::optional<YAML::Node> at = std::nullopt)
      : node_(std::move(node)), at_(at ? *at : node_), path_(std::move(path)), file_(file) {}

  const YAML::Node& node() const { return node_; }
  const std::string& path() const { return path_; }
  const std::string* file() const { return file_; }
  int line() const { return at_.Mark().line + 1; }
  int column() const { return at_.Mark().column + 1; }

  [[noreturn]] void Fail(const std::string& message) const {
    const YAML::Mark mark = at_.Mark();
    throw core::InputError(
        core::InputLocation{*file_, mark.is_null() ? 0 : mark.line + 1, mark.is_null() ? 0 : mark.column + 1, path_},
        message);
  }
  [[noreturn]] void Expected(const std::string& expected) const {
    Fail("expected " + expected + ", got " + Describe(node_));
  }

  double Number(double lo, double hi, const std::string& unit = "", bool open_lo = false) const {
    const std::string range =
        (open_lo ? "(" : "[") + FormatNumber(lo) + ", " + FormatNumber(hi) + "]" + (unit.empty() ? "" : " " + unit);
    double v = 0;
    if (!node_.IsScalar() || node_.Tag() == "!" || !YAML::convert<double>::decode(node_, v)) {
      Expected("a number in " + range);
    }
    if (!std::isfinite(v)) Expected("a finite number in " + range);
    if (v < lo || v > hi || (open_lo && v == lo)) Fail("value " + FormatNumber(v) + " out of range; expected " + range);
    return v;
  }

  int Int(int lo, int hi) const {
    const std::string range = "[" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
    long long v = 0;
    if (!node_.IsScalar() || node_.Tag() == "!" || !YAML::convert<long long>::decode(node_, v)) {
      Expected("an integer in " + range);
    }
    if (v < lo || v > hi) Fail("value " + std::to_string(v) + " out of range; expected an integer in " + range);
    return static_cast<int>(v);
  }

  bool Bool() const {
    bool v = false;
    if (!node_.IsScalar() || node_.Tag() == "!" || !YAML::convert<bool>::decode(node_, v)) {
      Expected("true or false");
    }
    return v;
  }

  std::string String() const {
    if (!node_.IsScalar() || node_.Scalar().empty()) Expected("a non-empty string");
    return node_.Scalar();
  }

  std::string Choice(const std::vector<std::string>& choices) const {
    std::string list;
    for (const auto& c : choices) list += (list.empty() ? "" : " | ") + c;
    if (!node_.IsScalar()) Expected("one of " + list);
    const std::string s = node_.Scalar();
    if (std::find(choices.begin(), choices.end(), s) == choices.end()) {
      Fail("unknown value '" + s + "'; expected one of " + list);
    }
    return s;
  }

  std::vector<Value> List(std::size_t min_size, const std::string& what) const {
    if (!node_.IsSequence()) Expected("a list of " + what);
    if (node_.size() < min_size) {
      Fail("expected at least " + std::to_string(min_size) + " " + what + ", got " + std::to_string(node_.size()));
    }
    std::vector<Value> items;
    for (std::size_t i = 0; i < node_.size(); ++i) {
      items.emplace_back(node_[i], path_ + "[" + std::to_string(i) + "]", file_);
    }
    return items;
  }

  template <int N>
  Eigen::Matrix<double, N, 1> Vector(double lo, double hi, const std::string& unit) const {
    const std::string form = "[" + std::string(N == 2 ? "x, y" : "x, y, z") + "] (" + std::to_string(N) + " numbers" +
                             (unit.empty() ? "" : ", " + unit) + ")";
    if (!node_.IsSequence() || node_.size() != N) Expected(form);
    Eigen::Matrix<double, N, 1> v;
    for (int i = 0; i < N; ++i) {
      v[i] = Value(node_[i], path_ + "[" + std::to_string(i) + "]", file_).Number(lo, hi, unit);
    }
    return v;
  }

 private:
  YAML::Node node_;
  YAML::Node at_;
  std::string path_;
  const std::string* file_;
};

// A mapping whose keys are consumed one by one; Finish() rejects the rest.
class Map {
 public:
  explicit Map(const Value& v, const std::string& what) : value_(v) {
    if (!v.node().IsMap()) v.Expected("a mapping (" + what + ")");
    std::map<std::string, int> seen;
    for (auto it = v.node().begin(); it != v.node().end(); ++it) {
      Value key(it->first, Child(it->first.IsScalar() ? it->first.Scalar() : "?"), v_file());
      if (!it->first.IsScalar()) key.Expected("a plain key");
      const std::string k = it->first.Scalar();
      if (auto s = seen.find(k); s != seen.end()) {
        key.Fail("duplicate key '" + k + "' (first given at line " + std::to_string(s->second) + ")");
      }
      seen[k] = key.line();
      entries_.push_back({k, it->first, it->second});
    }
  }

  std::optional<Value> Optional(const std::string& key) {
    known_.push_back(key);
    for (const auto& e : entries_) {
      if (e.key == key) {
        return Value(e.value, Child(key), v_file(),
                     e.value.IsNull() ? std::optional<YAML::Node>(e.key_node) : std::nullopt);
      }
    }
    return std::nullopt;
  }

  Value Required(const std::string& key, const std::string& expected) {
    auto v = Optional(key);
    if (!v) {
      throw core::InputError(core::InputLocation{*v_file(), value_.line(), value_.column(), Child(key)},
                             "missing required key '" + key + "'; expected " + expected);
    }
    return *v;
  }

  void Finish() const {
    for (const auto& e : entries_) {
      if (std::find(known_.begin(), known_.end(), e.key) != known_.end()) continue;
      std::string list;
      for (const auto& k : known_) list += (list.empty() ? "" : ", ") + k;
      Value(e.key_node, Child(e.key), v_file()).Fail("unknown key '" + e.key + "'; expected one of: " + list);
    }
  }

  const Value& value() const { return value_; }

 private:
  struct Entry {
    std::string key;
    YAML::Node key_node;
    YAML::Node value;
  };
  std::string Child(const std::string& key) const { return value_.path().empty() ? key : value_.path() + "." + key; }
  const std::string* v_file() const { return value_.file(); }

  Value value_;
  std::vector<Entry> entries_;
  std::vector<std::string> known_;
};

constexpr double kMaxCoordMm = 1e5;
constexpr int kTag36h11Codes = 587;

class Parser {
 public:
  explicit Parser(std::string file) : file_(std::move(file)) {}

  Rig Parse(const std::string& text) {
    YAML::Node root;
    try {
      root = YAML::Load(text);
    } catch (const YAML::ParserException& e) {
      throw core::InputError(core::InputLocation{file_, e.mark.line + 1, e.mark.column + 1, ""},
                             "YAML syntax error: " + e.msg);
    }
    Rig rig;
    rig.source = file_;
    Value root_value(root, "", &file_);
    if (root.IsNull()) {
      throw core::InputError(core::InputLocation{file_, 1, 1, ""},
                             "empty rig description; expected a mapping with camera and leds");
    }
    Map m = MakeMap(root_value, "the rig: camera, leds, sequence, targets, sample");
    if (auto v = m.Optional("format")) {
      if (v->String() != kRigFormat) v->Fail("unsupported format '" + v->String() + "'; expected " + kRigFormat);
    }
    if (auto v = m.Optional("name")) rig.name = v->String();
    ParseCamera(m.Required("camera", "a mapping with width, height, ..."), &rig.camera);
    ParseLeds(m.Required("leds", "a list of LEDs (id, line, position_mm, ...)"), &rig.leds);
    if (auto v = m.Optional("sequence")) ParseSequence(*v, rig, &rig.sequence);
    if (auto v = m.Optional("sample")) ParseSample(*v, &rig.sample);
    if (auto v = m.Optional("targets")) ParseTargets(*v, &rig.targets);
    m.Finish();
    if (rig.name.empty()) rig.name = std::filesystem::path(file_).stem().string();
    return rig;
  }

 private:
  static Map MakeMap(const Value& v, const std::string& what) { return Map(v, what); }

  void ParseCamera(const Value& value, Camera* cam) {
    Map m = MakeMap(value, "camera settings");
    if (auto v = m.Optional("device")) cam->device = v->String();
    const Value width = m.Required("width", "an integer in [16, 16384] (pixels)");
    cam->width = width.Int(16, 16384);
    cam->height = m.Required("height", "an integer in [16, 16384] (pixels)").Int(16, 16384);
    if (auto v = m.Optional("pixel_format")) {
      const std::string s = v->Choice({"YUYV", "GREY", "Y16", "RGB24"});
      cam->pixel_format = s == "YUYV"   ? PixelFormat::kYuyv
                          : s == "GREY" ? PixelFormat::kGrey
                          : s == "Y16"  ? PixelFormat::kY16
                                        : PixelFormat::kRgb24;
    }
    if (cam->pixel_format == PixelFormat::kYuyv && cam->width % 2 != 0) {
      width.Fail("YUYV packs pixel pairs; expected an even width, got " + std::to_string(cam->width));
    }
    cam->transfer = BitsPerSample(cam->pixel_format) == 16 ? Transfer::kLinear : Transfer::kSrgb;
    if (auto v = m.Optional("transfer")) {
      cam->transfer = v->Choice({"srgb", "linear"}) == "srgb" ? Transfer::kSrgb : Transfer::kLinear;
    }
    if (auto v = m.Optional("fps")) cam->fps = v->Number(0, 1000, "frames per second", true);
    if (auto v = m.Optional("exposure_us")) cam->exposure_us = v->Number(1, 1e7, "µs");
    if (auto v = m.Optional("gain")) cam->gain = v->Number(0, 1000);
    if (auto v = m.Optional("white_balance")) {
      Map wb = MakeMap(*v, "white balance: auto, red_gain, blue_gain");
      if (auto a = wb.Optional("auto")) cam->white_balance.automatic = a->Bool();
      if (auto a = wb.Optional("red_gain")) cam->white_balance.red_gain = a->Number(0, 8, "", true);
      if (auto a = wb.Optional("blue_gain")) cam->white_balance.blue_gain = a->Number(0, 8, "", true);
      wb.Finish();
    }
    cam->intrinsics = Intrinsics{double(cam->width), double(cam->width), cam->width * 0.5, cam->height * 0.5, {}};
    if (auto v = m.Optional("intrinsics_guess")) {
      Map k = MakeMap(*v, "intrinsics guess: fx, fy, cx, cy, distortion");
      cam->intrinsics.fx = k.Required("fx", "a focal length in pixels").Number(1, 1e6, "pixels");
      cam->intrinsics.fy = k.Required("fy", "a focal length in pixels").Number(1, 1e6, "pixels");
      cam->intrinsics.cx = k.Required("cx", "the principal point x in pixels").Number(0, cam->width, "pixels");
      cam->intrinsics.cy = k.Required("cy", "the principal point y in pixels").Number(0, cam->height, "pixels");
      if (auto d = k.Optional("distortion")) {
        const std::string form = "[k1, k2, p1, p2, k3] (5 numbers, OpenCV order)";
        if (!d->node().IsSequence() || d->node().size() != 5) d->Expected(form);
        const auto items = d->List(5, "numbers");
        for (int i = 0; i < 5; ++i) cam->intrinsics.distortion[i] = items[i].Number(-10, 10);
      }
      k.Finish();
    }
    if (auto v = m.Optional("mount")) {
      Map mm = MakeMap(*v, "camera mount: position_mm, look_at_mm, up");
      auto pos = mm.Required("position_mm", "[x, y, z] in mm, z > 0");
      cam->mount.position_mm = pos.Vector<3>(-kMaxCoordMm, kMaxCoordMm, "mm");
      if (cam->mount.position_mm.z() <= 0) pos.Fail("the camera must be above the sample plane: expected z > 0");
      if (auto a = mm.Optional("look_at_mm")) {
        cam->mount.look_at_mm = a->Vector<3>(-kMaxCoordMm, kMaxCoordMm, "mm");
        if ((cam->mount.look_at_mm - cam->mount.position_mm).norm() < 1e-6) {
          a->Fail("look_at_mm equals position_mm; expected a point the camera looks toward");
        }
      }
      if (auto a = mm.Optional("up")) {
        cam->mount.up_in_sample = a->Vector<3>(-1e3, 1e3, "");
        const Eigen::Vector3d view = (cam->mount.look_at_mm - cam->mount.position_mm).normalized();
        if (cam->mount.up_in_sample.norm() < 1e-9 || view.cross(cam->mount.up_in_sample.normalized()).norm() < 1e-3) {
          a->Fail("'up' is zero or parallel to the viewing direction; expected a direction across the view");
        }
      }
      mm.Finish();
    }
    m.Finish();
  }

  void ParseLeds(const Value& value, std::vector<Led>* leds) {
    std::map<int, int> id_line;
    std::map<std::pair<std::string, int>, int> gpio_line;
    for (const Value& item : value.List(1, "LEDs")) {
      Map m = MakeMap(item, "an LED: id, chip, line, active, position_mm, intensity, max_on_ms");
      Led led;
      const Value id = m.Required("id", "an integer in [0, 9999]");
      led.id = id.Int(0, 9999);
      if (auto v = m.Optional("chip")) led.chip = v->String();
      const Value line = m.Required("line", "a GPIO line offset in [0, 4095]");
      led.line = line.Int(0, 4095);
      if (auto v = m.Optional("active")) led.active_high = v->Choice({"high", "low"}) == "high";
      const Value pos = m.Required("position_mm", "[x, y, z] in mm (rig frame)");
      led.position_mm = pos.Vector<3>(-kMaxCoordMm, kMaxCoordMm, "mm");
      if (led.position_mm.z() <= 0) pos.Fail("the LED must be above the sample plane: expected z > 0");
      if (auto v = m.Optional("intensity")) {
        if (v->node().IsSequence()) {
          led.intensity = v->Vector<3>(0, 100, "");
        } else {
          led.intensity = Eigen::Vector3d::Constant(v->Number(0, 100));
        }
      }
      if (auto v = m.Optional("max_on_ms")) led.max_on_ms = v->Number(0, 600000, "ms", true);
      m.Finish();
      if (auto it = id_line.find(led.id); it != id_line.end()) {
        id.Fail("duplicate LED id " + std::to_string(led.id) + " (first given at line " + std::to_string(it->second) +
                "); expected ids unique");
      }
      id_line[led.id] = id.line();
      const auto key = std::make_pair(led.chip, led.line);
      if (auto it = gpio_line.find(key); it != gpio_line.end()) {
        line.Fail("GPIO line " + led.chip + ":" + std::to_string(led.line) + " already used by the LED at line " +
                  std::to_string(it->second) + "; expected each (chip, line) once");
      }
      gpio_line[key] = line.line();
      leds->push_back(led);
    }
  }

  void ParseSequence(const Value& value, const Rig& rig, Sequence* seq) {
    Map m = MakeMap(value,
                    "sequence: order, settle_frames, settle_ms, frames_per_state, dark_frames, "
                    "exposure_brackets_us");
    if (auto v = m.Optional("order")) {
      std::set<int> seen;
      for (const Value& item : v->List(1, "LED ids")) {
        const int id = item.Int(0, 9999);
        if (rig.FindLed(id) < 0) item.Fail("no LED has id " + std::to_string(id) + "; expected an id from leds");
        if (!seen.insert(id).second) item.Fail("LED id " + std::to_string(id) + " listed twice; expected each once");
        seq->order.push_back(id);
      }
    }
    if (auto v = m.Optional("settle_frames")) seq->settle_frames = v->Int(0, 100);
    if (auto v = m.Optional("settle_ms")) seq->settle_ms = v->Number(0, 10000, "ms");
    if (auto v = m.Optional("frames_per_state")) seq->frames_per_state = v->Int(1, 256);
    if (auto v = m.Optional("dark_frames")) seq->dark_frames = v->Int(0, 256);
    if (auto v = m.Optional("exposure_brackets_us")) {
      for (const Value& item : v->List(1, "exposures in µs"))
        seq->exposure_brackets_us.push_back(item.Number(1, 1e7, "µs"));
    }
    m.Finish();
  }

  void ParseSample(const Value& value, Sample* sample) {
    Map m = MakeMap(value, "sample region: centre_mm, size_mm");
    if (auto v = m.Optional("centre_mm")) sample->centre_mm = v->Vector<2>(-kMaxCoordMm, kMaxCoordMm, "mm");
    if (auto v = m.Optional("size_mm")) {
      sample->size_mm = v->Vector<2>(0, 1e4, "mm");
      if (sample->size_mm.minCoeff() <= 0) v->Fail("expected a positive width and height in mm");
    }
    m.Finish();
  }

  void ParseTargets(const Value& value, Targets* targets) {
    Map m = MakeMap(value, "targets: apriltag_board, mirror_spheres");
    if (auto v = m.Optional("apriltag_board")) {
      Map b = MakeMap(*v, "an AprilTag board: family, tag_size_mm, rows, cols, spacing_mm, first_id, centre_mm");
      AprilTagBoard board;
      if (auto a = b.Optional("family")) board.family = a->Choice({"tag36h11"});
      board.tag_size_mm = b.Required("tag_size_mm", "the black square's edge in mm").Number(0, 1000, "mm", true);
      board.rows = b.Required("rows", "an integer in [1, 100]").Int(1, 100);
      board.cols = b.Required("cols", "an integer in [1, 100]").Int(1, 100);
      if (auto a = b.Optional("spacing_mm")) {
        // tag36h11 needs its one-cell white border on each side: a gap of at least two
        // cells (tag_size / 8 each) keeps neighbouring tags detectable.
        board.spacing_mm = a->Number(board.tag_size_mm / 4, 1000, "mm (at least tag_size_mm / 4)");
      } else {
        board.spacing_mm = board.tag_size_mm / 4;
      }
      if (auto a = b.Optional("first_id")) {
        const Value first = *a;
        board.first_id = first.Int(0, kTag36h11Codes - 1);
        if (board.first_id + board.rows * board.cols > kTag36h11Codes) {
          first.Fail("ids " + std::to_string(board.first_id) + ".." +
                     std::to_string(board.first_id + board.rows * board.cols - 1) +
                     " exceed tag36h11's 587 codes; expected first_id + rows*cols <= 587");
        }
      } else if (board.rows * board.cols > kTag36h11Codes) {
        v->Fail("rows*cols exceeds tag36h11's 587 codes");
      }
      if (auto a = b.Optional("centre_mm")) board.centre_mm = a->Vector<2>(-kMaxCoordMm, kMaxCoordMm, "mm");
      if (auto a = b.Optional("skip_under_sample")) board.skip_under_sample = a->Bool();
      b.Finish();
      targets->board = board;
    }
    if (auto v = m.Optional("mirror_spheres")) {
      for (const Value& item : v->List(1, "mirror spheres")) {
        Map s = MakeMap(item, "a mirror sphere: radius_mm, centre_mm");
        MirrorSphere sphere;
        sphere.radius_mm = s.Required("radius_mm", "a radius in (0, 1000] mm").Number(0, 1000, "mm", true);
        const Value c = s.Required("centre_mm", "[x, y, z] in mm (rig frame)");
        sphere.centre_mm = c.Vector<3>(-kMaxCoordMm, kMaxCoordMm, "mm");
        if (sphere.centre_mm.z() + sphere.radius_mm <= 0) c.Fail("the sphere lies below the sample plane");
        s.Finish();
        targets->spheres.push_back(sphere);
      }
    }
    m.Finish();
  }

  std::string file_;
};

}  // namespace

Rig ParseRig(const std::string& text, const std::string& name) { return Parser(name).Parse(text); }

Rig LoadRig(const std::filesystem::path& path) { return ParseRig(core::ReadFile(path), path.string()); }

std::vector<std::string> BundledRigNames() {
  std::vector<std::string> names;
  for (const auto& r : internal::BundledRigs()) names.emplace_back(r.name);
  return names;
}

std::optional<std::string> BundledRigText(const std::string& name) {
  for (const auto& r : internal::BundledRigs()) {
    if (r.name == name) return std::string(r.text);
  }
  return std::nullopt;
}

Rig LoadRigOrBundled(const std::string& path_or_name) {
  std::error_code ec;
  if (std::filesystem::is_regular_file(path_or_name, ec)) return LoadRig(path_or_name);
  if (auto text = BundledRigText(path_or_name)) return ParseRig(*text, "<bundled " + path_or_name + ".yaml>");
  std::string names;
  for (const auto& n : BundledRigNames()) names += (names.empty() ? "" : ", ") + n;
  throw core::InputError(core::InputLocation{path_or_name, 0, 0, ""},
                         "no such file, and not a bundled rig; expected a rig YAML file or one of: " + names);
}

}  // namespace photorig::rigconfig
