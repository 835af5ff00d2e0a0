#include "sim/scene.h"

#include <apriltag/apriltag.h>
#include <apriltag/tag36h11.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <thread>

#include "core/blinn_phong.h"
#include "core/error.h"
#include "core/parallel.h"

namespace photorig::sim {

bool SceneOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  auto nonneg = [](double v) { return std::isfinite(v) && v >= 0; };
  if (!nonneg(intrinsics_sigma) || intrinsics_sigma > 0.2) return fail("intrinsics_sigma must be in [0, 0.2]");
  if (!nonneg(pose_sigma_mm) || !nonneg(pose_sigma_deg)) return fail("pose sigmas must be >= 0");
  if (!nonneg(led_position_sigma_mm) || !nonneg(led_intensity_sigma) || led_intensity_sigma > 0.5)
    return fail("led_position_sigma_mm must be >= 0 and led_intensity_sigma in [0, 0.5]");
  if (!(radiometric_scale > 0 && radiometric_scale < 1e6)) return fail("radiometric_scale must be > 0");
  if (!(vignetting >= 0 && vignetting <= 0.9)) return fail("vignetting must be in [0, 0.9]");
  if (!nonneg(ambient)) return fail("ambient must be >= 0");
  if (!(led_radius_mm > 0)) return fail("led_radius_mm must be > 0");
  if (!(sphere_reflectance >= 0 && sphere_reflectance <= 1)) return fail("sphere_reflectance must be in [0, 1]");
  if (!(highlight_psf_sigma_px >= 0 && highlight_psf_sigma_px <= 5))
    return fail("highlight_psf_sigma_px must be in [0, 5]");
  if (!(board_white >= 0 && board_white <= 1 && board_black >= 0 && board_black <= 1 && background_albedo >= 0 &&
        background_albedo <= 1))
    return fail("board_white, board_black and background_albedo must be in [0, 1]");
  if (!(texel_mm > 0.001 && texel_mm <= 10)) return fail("texel_mm must be in (0.001, 10]");
  if (supersampling < 1 || supersampling > 16) return fail("supersampling must be in [1, 16]");
  if (sphere_supersampling < 1 || sphere_supersampling > 16) return fail("sphere_supersampling must be in [1, 16]");
  if (threads < 0) return fail("threads must be >= 0");
  return material.IsValid(why);
}

Eigen::Isometry3d CamFromSampleOfMount(const rigconfig::CameraMount& mount) {
  const Eigen::Vector3d z = (mount.look_at_mm - mount.position_mm).normalized();
  const Eigen::Vector3d up = mount.up_in_sample.normalized();
  // Image "down" (camera +y) is the rig's -up, made orthogonal to the viewing direction.
  const Eigen::Vector3d y = (-up + up.dot(z) * z).normalized();
  const Eigen::Vector3d x = y.cross(z);
  Eigen::Matrix3d sample_from_cam_r;
  sample_from_cam_r.col(0) = x;
  sample_from_cam_r.col(1) = y;
  sample_from_cam_r.col(2) = z;
  Eigen::Isometry3d sample_from_cam = Eigen::Isometry3d::Identity();
  sample_from_cam.linear() = sample_from_cam_r;
  sample_from_cam.translation() = mount.position_mm;
  return sample_from_cam.inverse();
}

double SampleResponse(const Eigen::Vector3d& normal, const Eigen::Vector3d& light, const Eigen::Vector3d& view,
                      double kd, double ks, double exponent, const Eigen::Vector3d& s) {
  const double nl = normal.dot(light);
  if (nl <= 0) return 0;
  const Eigen::Vector3d half = core::HalfVector(light, view);
  const double fr = core::BlinnPhongFromCosines(nl, normal.dot(half), kd, ks, exponent);
  return std::max(0.0, core::SrfReconstruct(fr, s.data(), half.data()));
}

namespace {

// Ray–sphere intersection: nearest t > 0, or < 0 when missed. `d` need not be unit.
double IntersectSphere(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Eigen::Vector3d& c, double r) {
  const Eigen::Vector3d oc = o - c;
  const double a = d.squaredNorm(), b = oc.dot(d), cc = oc.squaredNorm() - r * r;
  const double disc = b * b - a * cc;
  if (disc < 0) return -1;
  const double s = std::sqrt(disc);
  double t = (-b - s) / a;
  if (t <= 1e-9) t = (-b + s) / a;
  return t > 1e-9 ? t : -1;
}

}  // namespace

Scene::Scene(const rigconfig::Rig& rig, const SceneOptions& options) : rig_(rig), options_(options) {
  std::string why;
  PHOTORIG_CHECK(options.IsValid(&why));
  std::mt19937_64 rng(options.seed);
  std::normal_distribution<double> gauss(0.0, 1.0);

  // Camera truth: the guess, perturbed.
  const rigconfig::Camera& cam = rig.camera;
  core::CameraIntrinsics& k = camera_.intrinsics;
  k.width = cam.width;
  k.height = cam.height;
  k.fx = cam.intrinsics.fx * (1 + options.intrinsics_sigma * gauss(rng));
  k.fy = k.fx * (cam.intrinsics.fy / cam.intrinsics.fx) * (1 + 0.1 * options.intrinsics_sigma * gauss(rng));
  k.cx = cam.intrinsics.cx + 100 * options.intrinsics_sigma * gauss(rng);
  k.cy = cam.intrinsics.cy + 100 * options.intrinsics_sigma * gauss(rng);
  k.distortion.assign(cam.intrinsics.distortion.begin(), cam.intrinsics.distortion.end());
  k.distortion_model = "brown5";
  Eigen::Isometry3d sample_from_cam = CamFromSampleOfMount(cam.mount).inverse();
  const Eigen::Vector3d axis = Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng)).normalized();
  const double angle = options.pose_sigma_deg * gauss(rng) * M_PI / 180;
  sample_from_cam.linear() = Eigen::AngleAxisd(angle, axis).toRotationMatrix() * sample_from_cam.linear();
  sample_from_cam.translation() += options.pose_sigma_mm * Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng));
  camera_.cam_from_sample = sample_from_cam.inverse();
  camera_centre_ = sample_from_cam.translation();

  for (const rigconfig::Led& led : rig.leds) {
    TrueLed t;
    t.id = led.id;
    t.nominal_position_mm = led.position_mm;
    t.position_mm =
        led.position_mm + options.led_position_sigma_mm * Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng));
    t.position_mm.z() = std::max(t.position_mm.z(), 1.0);
    t.nominal_intensity = led.intensity;
    const double common = 1 + options.led_intensity_sigma * gauss(rng);
    for (int c = 0; c < 3; ++c) {
      t.intensity[c] = std::max(0.0, led.intensity[c] * (common + options.led_intensity_sigma / 3 * gauss(rng)));
    }
    leds_.push_back(t);
  }

  // The board: tag36h11 codes straight from the AprilTag library.
  if (rig.targets.board) {
    const rigconfig::AprilTagBoard& b = *rig.targets.board;
    apriltag_family_t* family = tag36h11_create();
    PHOTORIG_CHECK_EQ(family->total_width, 10);
    PHOTORIG_CHECK_EQ(family->width_at_border, 8);
    tag_patterns_.assign(std::size_t(b.rows) * b.cols, {});
    const double half = b.tag_size_mm / 2;
    for (int r = 0; r < b.rows; ++r) {
      for (int c = 0; c < b.cols; ++c) {
        const Eigen::Vector2d centre = b.TagCentre(r, c);
        if (b.skip_under_sample) {
          const Eigen::Vector2d lo = rig.sample.centre_mm - rig.sample.size_mm / 2;
          const Eigen::Vector2d hi = rig.sample.centre_mm + rig.sample.size_mm / 2;
          // The whole printed tag (with its white border) must clear the sample.
          const double reach = half * 10.0 / 8.0;
          if (centre.x() + reach > lo.x() && centre.x() - reach < hi.x() && centre.y() + reach > lo.y() &&
              centre.y() - reach < hi.y())
            continue;
        }
        const int id = b.first_id + r * b.cols + c;
        PHOTORIG_CHECK_LT(uint32_t(id), family->ncodes);
        // The 10×10 print as apriltag_to_image() draws it: white outer ring, black ring,
        // the 6×6 data bits (MSB first) at (bit_x + 1, bit_y + 1). Row 0 is the top.
        std::vector<uint8_t> pattern(100, 0);
        for (int i = 0; i < 10; ++i) {
          pattern[i] = pattern[90 + i] = pattern[i * 10] = pattern[i * 10 + 9] = 1;
        }
        const uint64_t code = family->codes[id];
        for (uint32_t i = 0; i < family->nbits; ++i) {
          if (code & (uint64_t(1) << (family->nbits - i - 1))) {
            pattern[(family->bit_y[i] + 1) * 10 + family->bit_x[i] + 1] = 1;
          }
        }
        tag_patterns_[std::size_t(r) * b.cols + c] = std::move(pattern);
        // AprilTag's corner order: tag coordinates (-1, 1), (1, 1), (1, -1), (-1, -1), with tag
        // x along the print's columns (rig +x) and tag y along its rows (rig -y).
        TrueTag tag;
        tag.id = id;
        tag.row = r;
        tag.col = c;
        const int tx[4] = {-1, 1, 1, -1}, ty[4] = {1, 1, -1, -1};
        for (int i = 0; i < 4; ++i) {
          tag.corners_mm[i] = Eigen::Vector3d(centre.x() + tx[i] * half, centre.y() - ty[i] * half, 0);
        }
        tags_.push_back(tag);
      }
    }
    tag36h11_destroy(family);
  }

  material_ = std::make_unique<MaterialField>(options.material, rig.sample.centre_mm, rig.sample.size_mm,
                                              options.texel_mm, options.seed);
  BuildGBuffer();
}

Scene::~Scene() = default;

double Scene::ExposureScale(double exposure_us) const {
  return options_.radiometric_scale * (exposure_us / 8000.0) * rig_.camera.gain;
}

bool Scene::InSample(double x, double y) const {
  const Eigen::Vector2d d = Eigen::Vector2d(x, y) - rig_.sample.centre_mm;
  return std::abs(d.x()) <= rig_.sample.size_mm.x() / 2 && std::abs(d.y()) <= rig_.sample.size_mm.y() / 2;
}

Eigen::Vector3f Scene::BoardAlbedo(double x, double y) const {
  const rigconfig::AprilTagBoard& b = *rig_.targets.board;
  const double pitch = b.tag_size_mm + b.spacing_mm;
  const double gx = (x - b.centre_mm.x()) / pitch + b.cols * 0.5;
  const double gy = (b.centre_mm.y() - y) / pitch + b.rows * 0.5;
  const float white = static_cast<float>(options_.board_white), black = static_cast<float>(options_.board_black);
  const int c = static_cast<int>(std::floor(gx)), r = static_cast<int>(std::floor(gy));
  if (c < 0 || r < 0 || c >= b.cols || r >= b.rows) return Eigen::Vector3f::Constant(white);
  const auto& pattern = tag_patterns_[std::size_t(r) * b.cols + c];
  if (pattern.empty()) return Eigen::Vector3f::Constant(white);
  const Eigen::Vector2d centre = b.TagCentre(r, c);
  const double cell = b.tag_size_mm / 8;
  const double u = (x - centre.x()) / cell + 5, v = (centre.y() - y) / cell + 5;
  if (u < 0 || v < 0 || u >= 10 || v >= 10) return Eigen::Vector3f::Constant(white);
  return Eigen::Vector3f::Constant(pattern[int(v) * 10 + int(u)] ? white : black);
}

Eigen::Vector3f Scene::PlaneAlbedo(double x, double y, Surface* surface) const {
  if (InSample(x, y)) {
    *surface = Surface::kSample;
    return material_->Albedo(x, y);
  }
  if (rig_.targets.board) {
    const rigconfig::AprilTagBoard& b = *rig_.targets.board;
    const double pitch = b.tag_size_mm + b.spacing_mm;
    const double hx = b.cols * pitch / 2 + b.spacing_mm, hy = b.rows * pitch / 2 + b.spacing_mm;
    if (std::abs(x - b.centre_mm.x()) <= hx && std::abs(y - b.centre_mm.y()) <= hy) {
      *surface = Surface::kBoard;
      return BoardAlbedo(x, y);
    }
  }
  *surface = Surface::kBackground;
  return Eigen::Vector3f::Constant(static_cast<float>(options_.background_albedo));
}

void Scene::BuildGBuffer() {
  const int w = width(), h = height();
  const Eigen::Matrix3d r = camera_.cam_from_sample.inverse().linear();
  // Rays (sample frame, not normalised) through the pixel corners (u - 0.5, v - 0.5).
  std::vector<Eigen::Vector3d> corner((w + 1) * std::size_t(h + 1));
  core::ParallelForRange(h + 1, options_.threads, [&](int j0, int j1) {
    for (int j = j0; j < j1; ++j) {
      for (int i = 0; i <= w; ++i)
        corner[std::size_t(j) * (w + 1) + i] = r * camera_.intrinsics.Unproject(i - 0.5, j - 0.5);
    }
  });
  const std::size_t n = std::size_t(w) * h;
  surface_.assign(n, Surface::kNone);
  point_.assign(n, Eigen::Vector3f::Zero());
  albedo_.assign(n, Eigen::Vector3f::Zero());
  vignetting_.assign(n, 1.0f);
  const int board_ss = options_.supersampling, sphere_ss = options_.sphere_supersampling;
  const Eigen::Vector3d o = camera_centre_;
  std::vector<std::vector<SphereSample>> per_row(h);
  const double corner_r2 = 0.25 * (double(w) * w + double(h) * h);
  core::ParallelForRange(h, options_.threads, [&](int j0, int j1) {
    for (int j = j0; j < j1; ++j) {
      for (int i = 0; i < w; ++i) {
        const std::size_t p = std::size_t(j) * w + i;
        const Eigen::Vector3d& c00 = corner[std::size_t(j) * (w + 1) + i];
        const Eigen::Vector3d& c10 = corner[std::size_t(j) * (w + 1) + i + 1];
        const Eigen::Vector3d& c01 = corner[std::size_t(j + 1) * (w + 1) + i];
        const Eigen::Vector3d& c11 = corner[std::size_t(j + 1) * (w + 1) + i + 1];
        auto ray = [&](double a, double b) -> Eigen::Vector3d {
          return (c00 * (1 - a) + c10 * a) * (1 - b) + (c01 * (1 - a) + c11 * a) * b;
        };
        const double du = i - (w - 1) * 0.5, dv = j - (h - 1) * 0.5;
        vignetting_[p] = static_cast<float>(1 - options_.vignetting * (du * du + dv * dv) / corner_r2);

        // Does any part of the pixel see a sphere?
        bool near_sphere = false;
        for (const auto& s : rig_.targets.spheres) {
          for (const Eigen::Vector3d& d : {ray(0.5, 0.5), c00, c10, c01, c11}) {
            if (IntersectSphere(o, d, s.centre_mm, s.radius_mm * 1.02) > 0) near_sphere = true;
          }
        }
        const Eigen::Vector3d dc = ray(0.5, 0.5);
        const bool plane_hit = dc.z() < 0;
        Eigen::Vector3d pc = plane_hit ? Eigen::Vector3d(o + (-o.z() / dc.z()) * dc) : Eigen::Vector3d::Zero();
        Surface centre_surface = Surface::kNone;
        Eigen::Vector3f centre_albedo = Eigen::Vector3f::Zero();
        if (plane_hit) centre_albedo = PlaneAlbedo(pc.x(), pc.y(), &centre_surface);
        if (centre_surface == Surface::kSample) pc.z() = material_->Height(pc.x(), pc.y());
        point_[p] = pc.cast<float>();

        const int ss = near_sphere ? sphere_ss : board_ss;
        const bool supersample = near_sphere || (ss > 1 && centre_surface == Surface::kBoard);
        if (!supersample) {
          surface_[p] = centre_surface;
          albedo_[p] = centre_albedo;
          continue;
        }
        Eigen::Vector3f sum = Eigen::Vector3f::Zero();
        const float weight = 1.0f / float(ss * ss);
        int sphere_hits_centre = -1;
        for (int b = 0; b < ss; ++b) {
          for (int a = 0; a < ss; ++a) {
            const Eigen::Vector3d d = ray((a + 0.5) / ss, (b + 0.5) / ss);
            double best = -1;
            int best_s = -1;
            for (std::size_t s = 0; s < rig_.targets.spheres.size(); ++s) {
              const double t =
                  IntersectSphere(o, d, rig_.targets.spheres[s].centre_mm, rig_.targets.spheres[s].radius_mm);
              if (t > 0 && (best < 0 || t < best)) {
                best = t;
                best_s = static_cast<int>(s);
              }
            }
            if (best_s >= 0) {
              const Eigen::Vector3d hit = o + best * d;
              const Eigen::Vector3d nrm = (hit - rig_.targets.spheres[best_s].centre_mm).normalized();
              const Eigen::Vector3d dn = d.normalized();
              const Eigen::Vector3d refl = dn - 2 * dn.dot(nrm) * nrm;
              SphereSample smp{p, hit.cast<float>(), refl.cast<float>(),
                               Eigen::Vector2f(float((a + 0.5) / ss - 0.5), float((b + 0.5) / ss - 0.5))};
              if (options_.sphere_glass) {
                // Unpolarised Fresnel reflectance of glass (n = 1.5) at this incidence.
                const double ci = std::clamp(-dn.dot(nrm), 0.0, 1.0), n_glass = 1.5;
                const double st2 = (1 - ci * ci) / (n_glass * n_glass), ct = std::sqrt(std::max(0.0, 1 - st2));
                const double rs = (ci - n_glass * ct) / (ci + n_glass * ct);
                const double rp = (n_glass * ci - ct) / (n_glass * ci + ct);
                smp.reflectance = static_cast<float>(0.5 * (rs * rs + rp * rp));
                if (refl.z() < 0) {
                  const Eigen::Vector3d q = hit + (-hit.z() / refl.z()) * refl;
                  bool blocked = false;
                  for (std::size_t s2 = 0; s2 < rig_.targets.spheres.size(); ++s2)
                    blocked = blocked || (static_cast<int>(s2) != best_s &&
                                          IntersectSphere(hit, refl, rig_.targets.spheres[s2].centre_mm,
                                                          rig_.targets.spheres[s2].radius_mm) > 0);
                  if (!blocked) {
                    Surface surf;
                    smp.plane_point = q.cast<float>();
                    smp.plane_albedo = PlaneAlbedo(q.x(), q.y(), &surf);
                  }
                }
              }
              per_row[j].push_back(smp);
              sphere_hits_centre = best_s;
              continue;
            }
            if (d.z() >= 0) continue;
            const Eigen::Vector3d q = o + (-o.z() / d.z()) * d;
            Surface s;
            sum += weight * PlaneAlbedo(q.x(), q.y(), &s);
          }
        }
        albedo_[p] = sum;
        // The centre's surface decides the shading model of the plane part.
        surface_[p] = centre_surface;
        if (sphere_hits_centre >= 0) {
          const double t = IntersectSphere(o, dc, rig_.targets.spheres[sphere_hits_centre].centre_mm,
                                           rig_.targets.spheres[sphere_hits_centre].radius_mm);
          if (t > 0) surface_[p] = Surface::kSphere;
        }
      }
    }
  });
  for (auto& row : per_row) sphere_samples_.insert(sphere_samples_.end(), row.begin(), row.end());
}

core::Image Scene::Render(const std::vector<int>& led_indices, double exposure_us) const {
  const int w = width(), h = height();
  core::Image image(w, h, 3, 0.0f);
  const float scale = static_cast<float>(ExposureScale(exposure_us));
  const MaterialSpec& m = material_->spec();
  const Eigen::Vector3d cam = camera_centre_;
  struct LitLed {
    Eigen::Vector3d pos;
    Eigen::Vector3f intensity;  // × d0²
  };
  std::vector<LitLed> lit;
  for (int k : led_indices) {
    PHOTORIG_CHECK(k >= 0 && k < int(leds_.size()));
    const TrueLed& led = leds_[k];
    lit.push_back({led.position_mm, (led.intensity * led.position_mm.squaredNorm()).cast<float>()});
  }
  const float ambient = static_cast<float>(options_.ambient);
  core::ParallelForRange(h, options_.threads, [&](int j0, int j1) {
    for (int j = j0; j < j1; ++j) {
      for (int i = 0; i < w; ++i) {
        const std::size_t p = std::size_t(j) * w + i;
        const Surface s = surface_[p];
        if (s == Surface::kNone) continue;
        const Eigen::Vector3d P = point_[p].cast<double>();
        Eigen::Vector3f colour = ambient * albedo_[p];
        if (s == Surface::kSample) {
          const Eigen::Vector3d N = material_->Normal(P.x(), P.y()).cast<double>();
          const Eigen::Vector3d V = (cam - P).normalized();
          for (const LitLed& led : lit) {
            const Eigen::Vector3d lv = led.pos - P;
            const double d2 = lv.squaredNorm();
            const Eigen::Vector3d L = lv / std::sqrt(d2);
            if (N.dot(L) <= 0 || material_->Shadowed(P.x(), P.y(), led.pos)) continue;
            for (int c = 0; c < 3; ++c) {
              const double f = SampleResponse(N, L, V, albedo_[p][c], m.ks[c], m.exponent,
                                              material_->S(P.x(), P.y(), c).cast<double>());
              colour[c] += static_cast<float>(f / d2) * led.intensity[c];
            }
          }
        } else {
          // Matte print (board, background, and the plane part of sphere pixels): kd max(N.L, 0).
          for (const LitLed& led : lit) {
            const Eigen::Vector3d lv = led.pos - P;
            const double d2 = lv.squaredNorm();
            const double nl = lv.z() / std::sqrt(d2);
            if (nl <= 0) continue;
            if (options_.sphere_glass && SphereShadow(P, led.pos)) continue;
            colour += (static_cast<float>(nl / d2) * led.intensity).cwiseProduct(albedo_[p]);
          }
        }
        float* out = &image.at(i, j, 0);
        for (int c = 0; c < 3; ++c) out[c] = colour[c] * scale * vignetting_[p];
      }
    }
  });
  // Mirror spheres: each sub-sample's reflected ray either meets an LED's glow or the dark room.
  if (!sphere_samples_.empty() && !lit.empty()) {
    const float weight = 1.0f / float(options_.sphere_supersampling * options_.sphere_supersampling);
    const double r = options_.led_radius_mm;
    const float refl = static_cast<float>(options_.sphere_reflectance);
    // The reflections on their own layer, blurred by the PSF, then added. Each sub-sample's
    // light is spread by the Gaussian PSF centred where the sub-sample lies in its pixel and
    // integrated over the receiving pixels (optics, then the pixel's area): a glint smaller
    // than a pixel keeps its sub-pixel position, as on a real sensor. (Binning the sub-samples
    // into their pixel first moved glints of far LEDs by up to 0.4 px.)
    struct Hit {
      std::size_t pixel;
      Eigen::Vector2f offset;
      Eigen::Vector3f value;
    };
    std::vector<Hit> hits;
    for (const SphereSample& ss : sphere_samples_) {
      Eigen::Vector3f add = Eigen::Vector3f::Zero();
      const float rho = options_.sphere_glass ? ss.reflectance : refl;
      for (const LitLed& led : lit) {
        if (IntersectSphere(ss.origin.cast<double>(), ss.direction.cast<double>(), led.pos, r) > 0) {
          // Radiance of a glowing sphere of radius r with intensity I·d0²: I·d0² / r².
          add += rho * led.intensity / float(r * r);
        }
        if (!ss.plane_albedo.isZero()) {
          // The lit plane, mirrored: its Lambertian radiance where the reflected ray meets it.
          const Eigen::Vector3d q = ss.plane_point.cast<double>();
          const Eigen::Vector3d lv = led.pos - q;
          const double d2 = lv.squaredNorm(), nl = lv.z() / std::sqrt(d2);
          if (nl > 0 && !SphereShadow(q, led.pos))
            add += rho * static_cast<float>(nl / d2) * led.intensity.cwiseProduct(ss.plane_albedo);
        }
      }
      if (!add.isZero()) hits.push_back({ss.pixel, ss.offset, weight * add * scale * vignetting_[ss.pixel]});
    }
    const double sigma = options_.highlight_psf_sigma_px;
    const int radius = sigma > 0 ? static_cast<int>(std::ceil(4 * sigma)) + 1 : 0;
    // The fraction of a unit Gaussian centred at `o` (pixels from the pixel centre) that falls
    // on each pixel of [−radius, radius], normalised over the window.
    auto kernel = [&](double o, float* k) {
      if (radius == 0) {
        k[0] = 1.0f;
        return;
      }
      double sum = 0;
      const double inv = 1.0 / (std::sqrt(2.0) * sigma);
      for (int t = -radius; t <= radius; ++t) {
        const double v = 0.5 * (std::erf((t - o + 0.5) * inv) - std::erf((t - o - 0.5) * inv));
        k[t + radius] = static_cast<float>(v);
        sum += v;
      }
      for (int t = 0; t <= 2 * radius; ++t) k[t] = static_cast<float>(k[t] / sum);
    };
    std::vector<float> kx(2 * radius + 1), ky(2 * radius + 1);
    for (const Hit& hit : hits) {
      const int i = int(hit.pixel % w), j = int(hit.pixel / w);
      kernel(hit.offset.x(), kx.data());
      kernel(hit.offset.y(), ky.data());
      for (int dy = -radius; dy <= radius; ++dy) {
        const int y = j + dy;
        if (y < 0 || y >= h) continue;
        for (int dx = -radius; dx <= radius; ++dx) {
          const int x = i + dx;
          if (x < 0 || x >= w) continue;
          const float k = kx[dx + radius] * ky[dy + radius];
          float* out = &image.at(x, y, 0);
          for (int c = 0; c < 3; ++c) out[c] += k * hit.value[c];
        }
      }
    }
  }
  return image;
}

bool Scene::SphereShadow(const Eigen::Vector3d& p, const Eigen::Vector3d& led) const {
  const Eigen::Vector3d d = led - p;
  for (const auto& s : rig_.targets.spheres) {
    const double t = IntersectSphere(p, d, s.centre_mm, s.radius_mm);
    if (t > 0 && t < 1) return true;
  }
  return false;
}

std::vector<std::string> Scene::TruthChannelNames() {
  return {"albedo.R", "albedo.G", "albedo.B", "s.R.x",    "s.R.y",    "s.R.z",    "s.G.x",  "s.G.y", "s.G.z",
          "s.B.x",    "s.B.y",    "s.B.z",    "normal.x", "normal.y", "normal.z", "height", "mask"};
}

core::Image Scene::TruthMaps() const {
  const int w = width(), h = height();
  core::Image maps(w, h, 17, 0.0f);
  for (int j = 0; j < h; ++j) {
    for (int i = 0; i < w; ++i) {
      const std::size_t p = std::size_t(j) * w + i;
      if (surface_[p] != Surface::kSample) continue;
      const double x = point_[p].x(), y = point_[p].y();
      float* o = &maps.at(i, j, 0);
      const Eigen::Vector3f a = material_->Albedo(x, y);
      for (int c = 0; c < 3; ++c) {
        o[c] = a[c];
        const Eigen::Vector3f s = material_->S(x, y, c);
        for (int d = 0; d < 3; ++d) o[3 + 3 * c + d] = s[d];
      }
      const Eigen::Vector3f n = material_->Normal(x, y);
      for (int d = 0; d < 3; ++d) o[12 + d] = n[d];
      o[15] = material_->Height(x, y);
      o[16] = 1.0f;
    }
  }
  return maps;
}

core::Image Scene::Vignetting() const {
  core::Image v(width(), height(), 1);
  std::copy(vignetting_.begin(), vignetting_.end(), v.data());
  return v;
}

Eigen::Vector3d Scene::SphereHighlightPoint(int sphere, int led) const {
  const rigconfig::MirrorSphere& s = rig_.targets.spheres.at(sphere);
  const Eigen::Vector3d lp = leds_.at(led).position_mm;
  // The mirror point: its normal bisects the unit directions to the camera and to the LED.
  Eigen::Vector3d n = ((camera_centre_ - s.centre_mm).normalized() + (lp - s.centre_mm).normalized()).normalized();
  for (int it = 0; it < 200; ++it) {
    const Eigen::Vector3d q = s.centre_mm + s.radius_mm * n;
    const Eigen::Vector3d next = ((camera_centre_ - q).normalized() + (lp - q).normalized()).normalized();
    if ((next - n).norm() < 1e-13) break;
    n = next;
  }
  return s.centre_mm + s.radius_mm * n;
}

std::optional<Eigen::Vector2d> Scene::SphereHighlightPixel(int sphere, int led) const {
  const Eigen::Vector3d q = SphereHighlightPoint(sphere, led);
  const rigconfig::MirrorSphere& s = rig_.targets.spheres.at(sphere);
  if ((camera_centre_ - q).dot(q - s.centre_mm) <= 0) return std::nullopt;
  const Eigen::Vector3d in_cam = camera_.cam_from_sample * q;
  if (in_cam.z() <= 0) return std::nullopt;
  const Eigen::Vector2d px = camera_.intrinsics.Project(in_cam);
  if (px.x() < -0.5 || px.y() < -0.5 || px.x() > width() - 0.5 || px.y() > height() - 0.5) return std::nullopt;
  return px;
}

namespace {

// Half extents of the printed board (white margin included), mm, as PlaneAlbedo draws it.
Eigen::Vector2d BoardHalfExtent(const rigconfig::AprilTagBoard& b) {
  const double pitch = b.tag_size_mm + b.spacing_mm;
  return {b.cols * pitch / 2 + b.spacing_mm, b.rows * pitch / 2 + b.spacing_mm};
}

}  // namespace

core::Image Scene::RenderBoardView(const Eigen::Isometry3d& cam_from_board, double white_level) const {
  PHOTORIG_CHECK(rig_.targets.board.has_value());
  const rigconfig::AprilTagBoard& b = *rig_.targets.board;
  const int w = width(), h = height();
  const Eigen::Isometry3d board_from_cam = cam_from_board.inverse();
  const Eigen::Matrix3d r = board_from_cam.linear();
  const Eigen::Vector3d o = board_from_cam.translation();  // the camera centre, board frame
  const Eigen::Vector2d half = BoardHalfExtent(b);
  const float level = static_cast<float>(white_level / std::max(1e-6, options_.board_white));
  const float background = static_cast<float>(options_.background_albedo) * level;
  // Rays (board frame, not normalised) through the pixel corners (u - 0.5, v - 0.5).
  std::vector<Eigen::Vector3d> corner((w + 1) * std::size_t(h + 1));
  core::ParallelForRange(h + 1, options_.threads, [&](int j0, int j1) {
    for (int j = j0; j < j1; ++j) {
      for (int i = 0; i <= w; ++i)
        corner[std::size_t(j) * (w + 1) + i] = r * camera_.intrinsics.Unproject(i - 0.5, j - 0.5);
    }
  });
  // Albedo where a ray meets the board's plane: the print inside its extent, else the room.
  auto albedo = [&](const Eigen::Vector3d& d, bool* on_print) -> float {
    *on_print = false;
    if (d.z() * o.z() >= 0) return background;  // parallel, or the print faces away
    const Eigen::Vector3d q = o + (-o.z() / d.z()) * d;
    if (std::abs(q.x() - b.centre_mm.x()) > half.x() || std::abs(q.y() - b.centre_mm.y()) > half.y()) return background;
    *on_print = true;
    return level * BoardAlbedo(q.x(), q.y())[0];
  };
  core::Image image(w, h, 3, 0.0f);
  const int ss = options_.supersampling;
  core::ParallelForRange(h, options_.threads, [&](int j0, int j1) {
    for (int j = j0; j < j1; ++j) {
      for (int i = 0; i < w; ++i) {
        const Eigen::Vector3d& c00 = corner[std::size_t(j) * (w + 1) + i];
        const Eigen::Vector3d& c10 = corner[std::size_t(j) * (w + 1) + i + 1];
        const Eigen::Vector3d& c01 = corner[std::size_t(j + 1) * (w + 1) + i];
        const Eigen::Vector3d& c11 = corner[std::size_t(j + 1) * (w + 1) + i + 1];
        bool any = false, hit;
        for (const Eigen::Vector3d* c : {&c00, &c10, &c01, &c11}) {
          albedo(*c, &hit);
          any = any || hit;
        }
        float value = background;
        if (any) {
          double sum = 0;
          for (int bb = 0; bb < ss; ++bb) {
            for (int a = 0; a < ss; ++a) {
              const double fa = (a + 0.5) / ss, fb = (bb + 0.5) / ss;
              sum += albedo((c00 * (1 - fa) + c10 * fa) * (1 - fb) + (c01 * (1 - fa) + c11 * fa) * fb, &hit);
            }
          }
          value = static_cast<float>(sum / (ss * ss));
        }
        value *= vignetting_[std::size_t(j) * w + i];
        float* out = &image.at(i, j, 0);
        out[0] = out[1] = out[2] = value;
      }
    }
  });
  return image;
}

std::vector<Eigen::Isometry3d> Scene::HandHeldBoardPoses(int count, double min_tilt_deg, double max_tilt_deg,
                                                         uint64_t seed) const {
  PHOTORIG_CHECK(rig_.targets.board.has_value());
  PHOTORIG_CHECK(count >= 0 && min_tilt_deg <= max_tilt_deg);
  const rigconfig::AprilTagBoard& b = *rig_.targets.board;
  const Eigen::Vector2d half = BoardHalfExtent(b);
  const Eigen::Vector3d centre(b.centre_mm.x(), b.centre_mm.y(), 0);
  std::mt19937_64 rng(seed ^ 0x626f61726476ULL);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  const int w = width(), h = height();
  const double margin = 0.03 * w;
  // Facing the camera: board +x → image right, board +y → image up, board +z → the camera.
  const Eigen::Matrix3d facing = Eigen::Vector3d(1, -1, -1).asDiagonal();
  std::vector<Eigen::Isometry3d> poses;
  for (int v = 0; v < count; ++v) {
    // Tilts by a golden-ratio sequence (every range of tilts for every axis), axes evenly round.
    const double frac = std::fmod(0.5 + v * 0.6180339887498949, 1.0);
    const double tilt = (min_tilt_deg + (max_tilt_deg - min_tilt_deg) * frac) * M_PI / 180;
    const double phi = 2 * M_PI * (v + 0.3 * u01(rng)) / std::max(1, count);
    const double roll = (2 * u01(rng) - 1) * 15 * M_PI / 180;
    const Eigen::Matrix3d rot =
        facing * Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitZ()).toRotationMatrix() *
        Eigen::AngleAxisd(tilt, Eigen::Vector3d(std::cos(phi), std::sin(phi), 0)).toRotationMatrix();
    const int g = v % 9;
    const double tu = w * (0.5 + 0.2 * (g % 3 - 1) + 0.04 * (u01(rng) - 0.5));
    const double tv = h * (0.5 + 0.2 * (g / 3 - 1) + 0.04 * (u01(rng) - 0.5));
    const Eigen::Vector3d ray = camera_.intrinsics.Unproject(tu, tv);
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    pose.linear() = rot;
    // From where the print would just fill the frame, outward until it fits.
    const double z0 = 0.9 * camera_.intrinsics.fx * std::max(2 * half.x() / w, 2 * half.y() / h);
    for (double z = z0; z < 100 * z0; z *= 1.02) {
      pose.translation() = ray * z - rot * centre;
      bool inside = true;
      for (int k = 0; k < 4 && inside; ++k) {
        const Eigen::Vector3d p =
            pose * (centre + Eigen::Vector3d((k & 1 ? 1 : -1) * half.x(), (k & 2 ? 1 : -1) * half.y(), 0));
        if (p.z() <= 1) {
          inside = false;
          break;
        }
        const Eigen::Vector2d px = camera_.intrinsics.Project(p);
        inside = px.x() >= margin && px.y() >= margin && px.x() <= w - 1 - margin && px.y() <= h - 1 - margin;
      }
      if (inside) break;
    }
    poses.push_back(pose);
  }
  return poses;
}

}  // namespace photorig::sim
