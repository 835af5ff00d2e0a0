#include "core/lights.h"

#include <cmath>

#include "core/error.h"

namespace photorig::core {

const char* ToString(LightModel model) { return model == LightModel::kPoint ? "point" : "directional"; }

bool NormalizeDirection(Eigen::Vector3d* v) {
  if (!v->allFinite()) return false;
  const double scale = v->cwiseAbs().maxCoeff();
  if (!(scale > 1e-300)) return false;
  const Eigen::Vector3d u = (*v / scale).normalized();
  if (!u.allFinite()) return false;
  *v = u;
  return true;
}

double LightSet::ElevationDegrees(int k) const {
  const double z = std::clamp(lights.at(k).direction_in_sample.normalized().z(), -1.0, 1.0);
  return std::asin(z) * 180.0 / M_PI;
}

LightSet LightSet::Subset(const std::vector<int>& indices) const {
  LightSet out;
  out.model = model;
  out.lights.reserve(indices.size());
  for (int i : indices) {
    PHOTORIG_CHECK_LT(i, size());
    out.lights.push_back(lights[i]);
  }
  return out;
}

}  // namespace photorig::core
