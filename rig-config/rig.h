#pragma once
// The rig description: what a user writes (YAML, format "photorig.rig/1") for their own
// camera, LEDs, lighting sequence, calibration targets and sample. docs/rig-config.md lists
// every key with its unit, default and range.
//
// Frame: the rig frame is the sample frame — origin at the centre of the sample plane,
// z = outward normal toward the camera, x and y in the plane; millimetres.
//
// The parser is strict: an unknown key, a wrong type, a value out of range, a missing
// required key, a duplicated LED id or a duplicated (chip, line) pair throws
// core::InputError naming file, line, column, the key path (e.g. "leds[3].line") and the
// expected form.

#include <Eigen/Core>
#include <array>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace photorig::rigconfig {

inline constexpr const char* kRigFormat = "photorig.rig/1";

// Pixel formats the camera may deliver (V4L2 fourcc names).
enum class PixelFormat {
  kYuyv,   // "YUYV": 8-bit 4:2:2 Y'CbCr (BT.601, full range), 2 bytes per pixel
  kGrey,   // "GREY": 8-bit luma, 1 byte per pixel
  kY16,    // "Y16 ": 16-bit little-endian luma, 2 bytes per pixel
  kRgb24,  // "RGB3": 8-bit R, G, B, 3 bytes per pixel
};
// The fourcc text as written in files: "YUYV", "GREY", "Y16", "RGB24".
const char* ToString(PixelFormat format);
int BytesPerPixel(PixelFormat format);
int BitsPerSample(PixelFormat format);  // 8 or 16
bool IsColour(PixelFormat format);

// How the camera's code values relate to linear light.
enum class Transfer { kSrgb, kLinear };
const char* ToString(Transfer transfer);

// Pinhole + OpenCV distortion (k1, k2, p1, p2, k3), pixels.
struct Intrinsics {
  double fx = 0, fy = 0, cx = 0, cy = 0;
  std::array<double, 5> distortion{};  // k1, k2, p1, p2, k3
};

// Where the camera is mounted, in the rig frame (mm). The camera looks from position_mm
// toward look_at_mm; `up_in_sample` is the rig direction that appears toward the top of
// the image (it fixes the roll; it must not be parallel to the viewing direction).
struct CameraMount {
  Eigen::Vector3d position_mm{0, 0, 300};
  Eigen::Vector3d look_at_mm{0, 0, 0};
  Eigen::Vector3d up_in_sample{0, 1, 0};
};

struct WhiteBalance {
  bool automatic = false;  // false: the camera's gains are fixed at red/blue below
  double red_gain = 1.0;   // (0, 8]
  double blue_gain = 1.0;  // (0, 8]
};

struct Camera {
  std::string device = "/dev/video0";
  int width = 640;   // pixels, [16, 16384]
  int height = 480;  // pixels, [16, 16384]
  PixelFormat pixel_format = PixelFormat::kYuyv;
  Transfer transfer = Transfer::kSrgb;  // default: sRGB for 8-bit formats, linear for Y16
  double fps = 30;                      // frames per second, (0, 1000]
  double exposure_us = 10000;           // µs, [1, 10^7]
  double gain = 1.0;                    // analogue gain, [0, 1000]
  WhiteBalance white_balance;
  // The intrinsics guess. When absent from the file: fx = fy = width, cx = width / 2,
  // cy = height / 2, no distortion.
  Intrinsics intrinsics;
  CameraMount mount;
};

struct Led {
  int id = 0;                              // unique, [0, 9999]
  std::string chip = "gpiochip0";          // GPIO chip name or path
  int line = 0;                            // line offset on the chip, [0, 4095]; (chip, line) unique
  bool active_high = true;                 // "active: high|low"
  Eigen::Vector3d position_mm{0, 0, 100};  // rig frame
  Eigen::Vector3d intensity{1, 1, 1};      // nominal RGB radiant intensity (relative), [0, 100]
  double max_on_ms = 2000;                 // the driver never keeps it lit longer, (0, 600000]
};

struct Sequence {
  std::vector<int> order;                    // LED ids in capture order; empty = file order
  int settle_frames = 2;                     // frames dropped after each switch, [0, 100]
  double settle_ms = 0;                      // extra wait after each switch, ms, [0, 10000]
  int frames_per_state = 1;                  // frames averaged per state, [1, 256]
  int dark_frames = 1;                       // frames of the all-off (dark) state, [0, 256]
  std::vector<double> exposure_brackets_us;  // µs each in [1, 10^7]; empty = camera.exposure_us
};

// A planar tag36h11 board. Tags lie on a rows × cols grid centred at centre_mm; the tag at
// grid (row r, column c) has id first_id + r·cols + c, row 0 at the +y side, column 0 at
// the −x side. Grid cells that overlap the sample region are left empty when
// skip_under_sample is set (their ids are not printed), so the board surrounds the sample.
struct AprilTagBoard {
  std::string family = "tag36h11";
  double tag_size_mm = 10;  // edge of the black square (the corners AprilTag reports), (0, 1000]
  int rows = 6;             // [1, 100]
  int cols = 6;             // [1, 100]
  double spacing_mm = 3;    // gap between neighbouring black squares, [tag_size/4, 1000]
  int first_id = 0;         // [0, 586], and first_id + rows·cols ≤ 587
  Eigen::Vector2d centre_mm{0, 0};
  bool skip_under_sample = true;

  // The black square's centre of grid cell (r, c), rig frame (z = 0).
  Eigen::Vector2d TagCentre(int r, int c) const;
};

struct MirrorSphere {
  double radius_mm = 12.7;  // (0, 1000]
  Eigen::Vector3d centre_mm{0, 0, 12.7};
};

struct Targets {
  std::optional<AprilTagBoard> board;
  std::vector<MirrorSphere> spheres;
};

// The sample region on the plane z = 0 (rig frame): a rectangle.
struct Sample {
  Eigen::Vector2d centre_mm{0, 0};
  Eigen::Vector2d size_mm{40, 40};  // each in (0, 10000]
};

struct Rig {
  std::string name;    // free text; defaults to the file stem
  std::string source;  // file the rig was read from (for messages), "" when built in code
  Camera camera;
  std::vector<Led> leds;  // at least one
  Sequence sequence;
  Targets targets;
  Sample sample;

  // Index into leds of the LED with this id, or -1.
  int FindLed(int id) const;
  // LED indices in capture order (sequence.order mapped to indices, or 0..n-1).
  std::vector<int> CaptureOrder() const;
  // Exposures of each state, µs (the brackets, or the camera exposure).
  std::vector<double> Exposures() const;
  // The "board" state's one exposure, µs: every LED at once at 1/N of the first exposure
  // (at least 1 µs), so that the board is evenly lit, not clipped, for AprilTag detection.
  // The daemon's plan and the simulator's recording both use it, so replays serve the state.
  double BoardExposureUs() const;
};

// Name of the capture state of LED `id` alone ("led07"): the daemon, the simulator and the
// replay recordings agree on it.
std::string LedStateName(int id);

// Parses YAML text; `name` is used as the file name in error messages.
Rig ParseRig(const std::string& text, const std::string& name);
// Reads and parses a file. InputError when it is unreadable or malformed.
Rig LoadRig(const std::filesystem::path& path);

// Example rigs compiled into the library ("arc-8", "dome-24", "dome-40"); the default is
// dome-24 (24 LEDs, 640×480).
inline constexpr const char* kDefaultRigName = "dome-24";
std::vector<std::string> BundledRigNames();
// The YAML text of a bundled rig, or nullopt.
std::optional<std::string> BundledRigText(const std::string& name);
// A path to an existing file is loaded; otherwise a bundled rig name is looked up;
// otherwise InputError naming both possibilities.
Rig LoadRigOrBundled(const std::string& path_or_name);

}  // namespace photorig::rigconfig
