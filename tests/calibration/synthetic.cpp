#include "tests/calibration/synthetic.h"

#include <cmath>
#include <random>

namespace photorig::calibration::testing {

Eigen::Isometry3d LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target, const Eigen::Vector3d& up) {
  const Eigen::Vector3d z = (target - eye).normalized();  // forward
  const Eigen::Vector3d x = z.cross(up).normalized();     // right = forward × up
  const Eigen::Vector3d y = z.cross(x);                   // down
  Eigen::Matrix3d sample_from_cam_r;
  sample_from_cam_r.col(0) = x;
  sample_from_cam_r.col(1) = y;
  sample_from_cam_r.col(2) = z;
  Eigen::Isometry3d sample_from_cam = Eigen::Isometry3d::Identity();
  sample_from_cam.linear() = sample_from_cam_r;
  sample_from_cam.translation() = eye;
  return sample_from_cam.inverse();
}

GreyImage RenderBoardView(const TagBoard& board, const core::CameraGeometry& camera, int ss, double noise_sigma,
                          unsigned seed) {
  const BoardTexture tex(board);
  const auto& in = camera.intrinsics;
  GreyImage g;
  g.width = in.width;
  g.height = in.height;
  g.pixels.resize(std::size_t(g.width) * g.height);
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, noise_sigma);
  const Eigen::Vector4d extent = board.Extent();
  for (int y = 0; y < g.height; ++y) {
    for (int x = 0; x < g.width; ++x) {
      double sum = 0;
      for (int sy = 0; sy < ss; ++sy) {
        for (int sx = 0; sx < ss; ++sx) {
          const double u = x - 0.5 + (sx + 0.5) / ss, v = y - 0.5 + (sy + 0.5) / ss;
          const auto p = camera.PointOnSample(u, v);
          double value = 0.3;  // the table beyond the board
          if (p && p->x() > extent[0] - 15 && p->x() < extent[2] + 15 && p->y() > extent[1] - 15 &&
              p->y() < extent[3] + 15)
            value = tex.At(p->head<2>()) > 0.5 ? 0.85 : 0.05;
          sum += value;
        }
      }
      const double v = std::clamp(sum / (ss * ss) + noise(rng), 0.0, 1.0);
      g.pixels[std::size_t(y) * g.width + x] = static_cast<uint8_t>(std::lround(255 * v));
    }
  }
  return g;
}

core::Image RenderSpheres(const core::CameraGeometry& camera, const std::vector<SphereTruth>& spheres,
                          const Eigen::Vector3d& led, double lobe_sigma_deg, int ss) {
  const auto& in = camera.intrinsics;
  core::Image img(in.width, in.height, 1, 0.05f);
  const Eigen::Isometry3d sample_from_cam = camera.cam_from_sample.inverse();
  const double sigma = lobe_sigma_deg * M_PI / 180;
  for (const SphereTruth& s : spheres) {
    const Eigen::Vector3d c = camera.cam_from_sample * s.centre_in_sample;
    // Bounding box from the projected centre and a generous radius.
    const Eigen::Vector2d pc = in.Project(c);
    const double r_px = 1.3 * in.fx * s.radius_mm / c.z();
    for (int y = std::max(0, int(pc.y() - r_px)); y <= std::min(in.height - 1, int(pc.y() + r_px)); ++y) {
      for (int x = std::max(0, int(pc.x() - r_px)); x <= std::min(in.width - 1, int(pc.x() + r_px)); ++x) {
        double sum = 0;
        int hits = 0;
        for (int sy = 0; sy < ss; ++sy) {
          for (int sx = 0; sx < ss; ++sx) {
            const double u = x - 0.5 + (sx + 0.5) / ss, v = y - 0.5 + (sy + 0.5) / ss;
            const Eigen::Vector3d d = in.Unproject(u, v).normalized();
            const double b = d.dot(c), disc = b * b - c.squaredNorm() + s.radius_mm * s.radius_mm;
            if (disc < 0) continue;
            ++hits;
            const Eigen::Vector3d p = (b - std::sqrt(disc)) * d;
            const Eigen::Vector3d n = (p - c).normalized();
            const Eigen::Vector3d refl = d - 2 * d.dot(n) * n;  // reflected ray, camera frame
            const Eigen::Vector3d to_led = (sample_from_cam.inverse() * led - p).normalized();
            const double theta = std::atan2(refl.cross(to_led).norm(), refl.dot(to_led));
            sum += 0.02 + 0.9 * std::exp(-0.5 * theta * theta / (sigma * sigma));
          }
        }
        if (hits == 0) continue;
        const double bg = 0.05;
        img.at(x, y) = static_cast<float>((sum + bg * (ss * ss - hits)) / (ss * ss));
      }
    }
  }
  return img;
}

}  // namespace photorig::calibration::testing
