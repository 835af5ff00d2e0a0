#pragma once
// A material that covers a crop of a data set's images (relight fits a crop of its photos)
// placed into the images' frame, so that `photorig eval --offset X,Y` can score it on them:
// pixels outside the crop are masked out.

#include "core/error.h"
#include "core/material.h"

namespace photorig::fit::exporter {

inline core::Material PlaceInFrame(const core::Material& m, int width, int height, int x0, int y0) {
  if (x0 < 0 || y0 < 0 || x0 + m.width() > width || y0 + m.height() > height)
    throw core::InputError({"", 0, 0, "--offset"}, "the material (" + std::to_string(m.width()) + "x" +
                                                       std::to_string(m.height()) + ") at offset " +
                                                       std::to_string(x0) + "," + std::to_string(y0) +
                                                       " does not fit in the images (" + std::to_string(width) + "x" +
                                                       std::to_string(height) + ")");
  core::Material out(width, height, m.channel_names());
  out.model = m.model;
  out.params = m.params;
  out.provenance = m.provenance;
  out.source = m.source;
  const int nz = m.FindChannel("normal.z");
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x)
      if (nz >= 0) out.at(x, y, nz) = 1.0f;
  for (int y = 0; y < m.height(); ++y)
    for (int x = 0; x < m.width(); ++x)
      for (int c = 0; c < m.channels(); ++c) out.at(x0 + x, y0 + y, c) = m.at(x, y, c);
  return out;
}

}  // namespace photorig::fit::exporter
