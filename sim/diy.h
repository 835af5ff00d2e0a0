#pragma once
// `photorig simulate --diy`: a DIY dome's folder of photographs with a known answer — JPEG
// frames (one LED each, sRGB 8-bit, EXIF focal length), the rig's mirror spheres in view, no
// board, a dark background — and the truth: LED positions, sphere circles, every highlight's
// analytic pixel, the sample's and the spheres' pixels.
//
//   OUT/images/led_NNN.jpg   the frames (what `photorig calibrate spheres OUT/images` reads)
//   OUT/truth/truth.json     "photorig.simtruth-diy/1" (docs/simulator.md)
//   OUT/truth/sample.png     pixels that see the sample; spheres.png: pixels that see a sphere
//   OUT/truth/lights.lp      the true directions from the sample centre (image-aligned frame)

#include <filesystem>
#include <string>
#include <vector>

#include "rig-config/rig.h"
#include "sim/scene.h"

namespace photorig::sim {

struct DiyOptions {
  SceneOptions scene;               // geometry/radiometry truth; the board is removed from the rig
  double scale = 1.0;               // frame size and focal length × this, [0.25, 16]
  double background_albedo = 0.02;  // black cloth around the sample, [0, 1]
  bool glass_spheres = false;       // black glass spheres mirroring the lit plane (SceneOptions::sphere_glass)
  double pixel_pitch_mm = 0.004;    // sensor pixel pitch written to EXIF (focal mm = fx · pitch), > 0
  bool noise = true;
  double full_well_e = 4000;  // > 0
  double read_noise_e = 3.0;  // >= 0
  // Frames (LED indices) in which sphere `hide_sphere`'s highlight is hidden (a dark blot over
  // it, as a dust speck or an occluding fibre would): calibration must flag them by name.
  std::vector<int> hide_frames;
  int hide_sphere = 0;
  bool IsValid(std::string* why) const;
};

struct DiySummary {
  bool ok = false;
  int frames = 0;
  int width = 0, height = 0;
  double seconds = 0;
  std::filesystem::path images;
  std::string BriefReport() const;
};

// InputError when the rig has fewer than one mirror sphere or the options are out of range.
DiySummary SimulateDiy(const rigconfig::Rig& rig, const DiyOptions& options, const std::filesystem::path& out_dir);

}  // namespace photorig::sim
