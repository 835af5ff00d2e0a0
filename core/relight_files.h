#pragma once
// ReLight's (cnr-isti-vclab/relight) light files, read as light sources and written so that
// ReLight users can take photorig's calibration: the `.dome` (JSON: lightConfiguration
// "directional" | "spherical" | "lights3d", directions[] and positions3d[] as {x, y, z}
// objects, image-aligned frame — x right, y up, z toward the camera; positions in mm, origin at
// the image centre on the sample plane) and the `.relight` project (JSON: images[] with
// filename, skip and direction {x, y, z}).

#include <Eigen/Core>
#include <filesystem>
#include <string>
#include <vector>

namespace photorig::core {

struct RelightDome {
  std::string label;
  std::string configuration = "directional";  // "directional", "spherical" or "lights3d"
  std::vector<Eigen::Vector3d> directions;    // unit, image-aligned frame
  std::vector<Eigen::Vector3d> positions_mm;  // "lights3d": one per direction; else empty
  double dome_diameter_mm = 0;
  double image_width_mm = 0;
  double vertical_offset_mm = 0;
};

// InputError naming the file and key (e.g. "directions[3].y: expected a number") when the
// JSON is not a dome: no directions, a direction that is not three finite numbers or is zero,
// positions3d of another count than directions for "lights3d", an unknown configuration.
RelightDome ReadRelightDome(const std::filesystem::path& path);
void WriteRelightDome(const std::filesystem::path& path, const RelightDome& dome);

struct RelightImage {
  std::string file;           // relative to the project's folder
  Eigen::Vector3d direction;  // unit, image-aligned frame
};

// The images of a `.relight` project that are not skipped, with their directions. InputError
// naming the file and key when images[] is missing or empty, a filename is not a string, or a
// direction is not three finite numbers or is zero (ReLight writes 0,0,0 where it found no
// highlight: skip that image in ReLight, or calibrate the folder with `photorig calibrate
// spheres`).
std::vector<RelightImage> ReadRelightProject(const std::filesystem::path& path);

}  // namespace photorig::core
