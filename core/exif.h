#pragma once
// The few EXIF fields a light calibration needs (the lens's focal length and the sensor's
// pixel pitch), read from a JPEG's APP1 segment without a third-party library, and written
// into one (the simulator's DIY frames carry them as a camera would).

#include <filesystem>
#include <optional>

namespace photorig::core {

struct ExifFocal {
  double focal_mm = 0;           // FocalLength (0x920A), mm; 0 = absent
  double focal_35mm = 0;         // FocalLengthIn35mmFilm (0xA405), mm; 0 = absent
  double focal_plane_x_res = 0;  // FocalPlaneXResolution (0xA20E), pixels per unit; 0 = absent
  int focal_plane_unit = 2;      // FocalPlaneResolutionUnit (0xA210): 2 inch, 3 cm, 4 mm
  int pixel_x_dimension = 0;     // PixelXDimension (0xA002): the width the resolution refers to; 0 = absent

  // Focal length in pixels for an image `width` pixels wide: from the focal-plane resolution
  // when present, else from the 35 mm equivalent (36 mm wide frame); 0 when neither is known.
  double FocalPixels(int width) const;
};

// The EXIF focal fields of a JPEG; nullopt when the file has no (readable) EXIF block.
// Never throws on malformed EXIF (it is optional metadata): nullopt instead.
std::optional<ExifFocal> ReadExifFocal(const std::filesystem::path& jpeg);

// Rewrites a JPEG file with an EXIF APP1 segment holding FocalLength, FocalPlaneXResolution /
// YResolution (pixels per mm, unit 4) and PixelXDimension, after its SOI marker (any previous
// APP1 is kept after it). InputError when the file is not a JPEG.
void WriteExifFocal(const std::filesystem::path& jpeg, double focal_mm, double pixels_per_mm, int width);

}  // namespace photorig::core
