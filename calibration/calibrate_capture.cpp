#include "calibration/calibrate_capture.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <sstream>

#include "calibration/radiometry.h"
#include "calibration/report.h"
#include "core/capture_set.h"
#include "core/dataset.h"
#include "core/error.h"
#include "core/image_io.h"
#include "core/log.h"
#include "core/progress.h"
#include "rig-config/rig.h"

namespace photorig::calibration {
namespace fs = std::filesystem;
namespace {

// rigconfig::ToJson writes empty lists (sequence.order, exposure brackets) that the strict
// YAML parser refuses ("at least 1"); an absent key means the same default.
nlohmann::json PruneEmptyArrays(nlohmann::json j) {
  if (!j.is_object()) return j;
  for (auto it = j.begin(); it != j.end();) {
    if (it->is_array() && it->empty()) {
      it = j.erase(it);
    } else {
      *it = PruneEmptyArrays(*it);
      ++it;
    }
  }
  return j;
}

}  // namespace

bool CalibrateCaptureOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(highlight_sigma_px > 0)) return fail("highlight_sigma_px: must be > 0");
  if (!(min_confidence >= 0 && min_confidence <= 1)) return fail("min_confidence: must be in [0, 1]");
  return tags.IsValid(why) && intrinsics_options.IsValid(why) && pose.IsValid(why) && highlight.IsValid(why) &&
         outline.IsValid(why) && sphere_refine.IsValid(why) && light_model.IsValid(why);
}

std::string CalibrateCaptureSummary::BriefReport() const {
  std::ostringstream s;
  s << (usable ? "calibrated" : "calibration failed: " + message) << "; " << tags_found << " tags; "
    << intrinsics.BriefReport() << "; " << pose.BriefReport() << "; " << highlights_used << " highlights used, "
    << highlights_missing << " missing; lights: " << light_model.reason;
  if (!calibration_file.empty()) s << "; wrote " << calibration_file.string();
  return s.str();
}

namespace {

// One calibration of a capture set, stage by stage (the sections of CalibrateCapture before
// it was split); each stage reads what the ones before it left in the members.
struct CaptureCalibration {
  CaptureCalibration(const fs::path& capture_dir, const CalibrateCaptureOptions& options)
      : o(options),
        set(core::ReadCaptureSet(capture_dir)),
        dir(fs::is_directory(capture_dir) ? capture_dir : capture_dir.parent_path()),
        capture_json(dir / "capture.json"),
        detector(o.tags) {
    // The rig snapshot is JSON, which is YAML: the strict rig parser reads it back.
    if (!set.rig.empty()) rig = rigconfig::ParseRig(PruneEmptyArrays(set.rig).dump(), capture_json.string() + " (rig)");
    if (rig) spheres = rig->targets.spheres;
    sample_centre = rig ? rig->sample.centre_mm : Eigen::Vector2d::Zero();
    sample_size = rig ? rig->sample.size_mm : Eigen::Vector2d(40, 40);
    out = o.output.empty() ? dir / "calibration.json" : o.output;
  }

  // The board frame: its tags (options.tags), the board definition.
  void DetectBoard() {
    board_frame = -1;
    for (std::size_t i = 0; i < set.frames.size(); ++i)
      if (set.states[set.frames[i].state].kind == core::StateKind::kBoard) board_frame = static_cast<int>(i);
    if (!o.board_file.empty()) {
      board = ReadBoard(o.board_file);
    } else if (rig && BoardFromRig(*rig)) {
      board = *BoardFromRig(*rig);
    } else {
      core::ThrowInput(capture_json, 0, "the rig has no apriltag_board; give a board definition (--board)");
    }
    if (board_frame < 0) core::ThrowInput(capture_json, 0, "no frame of kind \"board\" in the capture set");
    board_image = core::ReadImage(dir / set.frames[board_frame].file);
    width = board_image.width();
    height = board_image.height();
    // The frames are linear; AprilTag expects what a camera delivers: re-encode as sRGB.
    const GreyImage board_grey = ToGrey(board_image, true);
    const auto detections = detector.Detect(board_grey.view());
    board_view = BoardObservations(detections, board, set.frames[board_frame].file);
    s.tags_found = board_view.size() / 4;
  }

  // The intrinsics: given, the rig's guess, or estimated from the board views
  // (options.intrinsics_options).
  void EstimateIntrinsics() {
    guess = core::CameraIntrinsics();
    guess.width = width;
    guess.height = height;
    if (rig) {
      const auto& gi = rig->camera.intrinsics;
      guess.fx = gi.fx, guess.fy = gi.fy, guess.cx = gi.cx, guess.cy = gi.cy;
      guess.distortion.assign(gi.distortion.begin(), gi.distortion.end());
      guess.distortion_model = "brown5";
    } else {
      guess.fx = guess.fy = width, guess.cx = width / 2.0, guess.cy = height / 2.0;
    }
    intrinsics = guess;
    if (o.intrinsics) {
      intrinsics = *o.intrinsics;
      s.intrinsics.usable = true;
      s.intrinsics.intrinsics = intrinsics;
      s.intrinsics.message = "given";
      s.notes.push_back("intrinsics given, not estimated");
    } else {
      std::vector<ViewObservations> views;
      // Hand-held board views: this capture set's, then those of the other capture sets given.
      auto add_board_views = [&](const core::CaptureSet& cs, const fs::path& cs_dir, const std::string& label) {
        for (const auto& f : cs.frames) {
          if (cs.states[f.state].kind != core::StateKind::kBoardView) continue;
          const GreyImage g = ToGrey(core::ReadImage(cs_dir / f.file), true);
          views.push_back(BoardObservations(detector.Detect(g.view()), board, label + f.file));
        }
      };
      add_board_views(set, dir, "");
      for (const auto& other : o.intrinsics_captures) {
        const fs::path other_dir = fs::is_directory(other) ? other : other.parent_path();
        add_board_views(core::ReadCaptureSet(other), other_dir, other_dir.filename().string() + "/");
      }
      for (const auto& p : o.intrinsics_images) {
        const GreyImage g = ReadGrey(p.string());
        views.push_back(BoardObservations(detector.Detect(g.view()), board, p.filename().string()));
      }
      views.push_back(board_view);
      s.board_views = static_cast<int>(views.size());
      if (views.size() < 3) {
        // One or two views of a plane cannot separate the focal length from the distance (the
        // board on the sample is nearly fronto-parallel): keep the rig's intrinsics.
        s.intrinsics.usable = true;
        s.intrinsics.intrinsics = guess;
        s.intrinsics.message = "the rig's intrinsics_guess";
        s.intrinsics.model_reason = "fewer than 3 board views: intrinsics not estimated";
        s.notes.push_back(
            "intrinsics: the rig's intrinsics_guess (" + std::to_string(views.size()) +
            " board view(s); at least 3 at different tilts are needed to estimate them: "
            "board_view frames, --intrinsics-from, --intrinsics-images or `photorig calibrate intrinsics`)");
      } else {
        IntrinsicsOptions io = o.intrinsics_options;
        io.guess = guess;
        s.intrinsics = CalibrateIntrinsics(views, width, height, io);
        if (s.intrinsics.usable) {
          intrinsics = s.intrinsics.intrinsics;
        } else {
          s.notes.push_back("intrinsics not estimated (" + s.intrinsics.message + "); using the rig's guess");
        }
      }
    }
  }

  // The board's pose (options.pose); false when there is none.
  bool EstimateBoardPose() {
    s.pose = EstimatePose(board_view, intrinsics, o.pose);
    if (!s.pose.usable) {
      s.message =
          "no pose from the board frame: " + s.pose.message + " (" + std::to_string(s.tags_found) + " tags found)";
      return false;
    }
    camera = core::CameraGeometry{intrinsics, s.pose.cam_from_sample};
    return true;
  }

  // The light frames, and the spheres' centres in the camera frame (options.outline).
  void LocateSpheres() {
    for (const auto& f : set.frames) {
      const auto& st = set.states[f.state];
      if (st.kind == core::StateKind::kLight && st.leds.size() == 1) light_frames.push_back({st.leds[0], dir / f.file});
    }
    if (light_frames.empty()) core::ThrowInput(capture_json, 0, "no single-LED light frames");
    if (rig) spheres = rig->targets.spheres;
    // The spheres' centres (camera frame): placed by the pose, their directions refined by
    // their outlines in the board frame.
    for (std::size_t si = 0; si < spheres.size(); ++si) {
      const auto& sp = spheres[si];
      Eigen::Vector3d c = camera.cam_from_sample * sp.centre_mm;
      if (o.sphere_outline && c.z() > sp.radius_mm) {
        const SphereCircle predicted = ProjectSphere(intrinsics, c, sp.radius_mm);
        const SphereOutline outline = MeasureSphereOutline(board_image, intrinsics, predicted, o.outline);
        const double shift_rad = outline.ok ? AngleDeg(outline.axis_in_cam, c) * M_PI / 180 : 0;
        std::ostringstream n;
        n.precision(3);
        if (outline.ok && shift_rad < 0.2 * sp.radius_mm / c.norm()) {
          c = outline.axis_in_cam * c.norm();
          n << "sphere " << si << ": centre direction from its outline (" << outline.edge_px.size() << " points, "
            << outline.rejected << " dropped, rms " << outline.rms_px << " px), " << shift_rad * intrinsics.fx
            << " px from the pose's prediction";
        } else {
          n << "sphere " << si
            << ": placed by the pose only (outline: " << (outline.ok ? "too far from the prediction" : outline.note)
            << ")";
        }
        s.notes.push_back(n.str());
      }
      sphere_in_cam.push_back(c);
    }
  }

  // Each light frame's highlight on each sphere (options.highlight), the sphere centres refined
  // jointly (options.sphere_refine), the reflected rays toward each LED.
  void MeasureHighlights() {
    rays.assign(light_frames.size(), {});
    mean_conf.assign(light_frames.size(), 0.0);
    const Eigen::Isometry3d sample_from_cam = camera.cam_from_sample.inverse();
    for (std::size_t k = 0; k < light_frames.size(); ++k) {
      images.push_back(core::ReadImage(light_frames[k].file));
      for (std::size_t si = 0; si < spheres.size(); ++si) {
        const auto& sp = spheres[si];
        const Eigen::Vector3d c = sphere_in_cam[si];
        if (c.z() <= sp.radius_mm) continue;
        const SphereCircle circle = ProjectSphere(intrinsics, c, sp.radius_mm);
        const Highlight h = FindHighlight(images.back(), circle, o.highlight);
        if (!h.found || h.confidence < o.min_confidence) {
          ++s.highlights_missing;
          continue;
        }
        highlights.push_back({static_cast<int>(k), static_cast<int>(si), h.pixel,
                              ReflectionAngleSigma(circle.radius_px, h.rim_fraction, o.highlight_sigma_px),
                              h.confidence});
      }
    }
    // The spheres' centres refined jointly from all their reflections (calibration/sphere_refine.h).
    if (o.refine_spheres && spheres.size() >= 2) {
      std::vector<double> radii;
      for (const auto& sp : spheres) radii.push_back(sp.radius_mm);
      s.sphere_refine = RefineSphereCentres(camera, radii, highlights, &sphere_in_cam, o.sphere_refine);
      s.notes.push_back(s.sphere_refine.BriefReport());
    }
    for (const auto& hl : highlights) {
      const auto refl =
          ReflectPerspective(intrinsics, sphere_in_cam[hl.sphere], spheres[hl.sphere].radius_mm, hl.pixel);
      if (!refl) {
        ++s.highlights_missing;
        continue;
      }
      rays[hl.led].push_back({sample_from_cam * refl->point_in_cam, sample_from_cam.linear() * refl->light_dir_in_cam,
                              hl.sigma_rad, hl.weight});
      mean_conf[hl.led] += hl.weight;
      ++s.highlights_used;
    }
    for (std::size_t k = 0; k < light_frames.size(); ++k)
      if (!rays[k].empty()) mean_conf[k] /= rays[k].size();
  }

  // The light model (options.light_model, force_light_model), then each LED's direction or
  // position and its errors.
  void CalibrateLights() {
    cal.camera = camera;
    const bool measured = s.highlights_used > 0;
    for (const auto& lf : light_frames) {
      const core::CaptureLed* led = set.FindLed(lf.led);
      rig_positions.push_back(led && led->position_mm ? *led->position_mm : Eigen::Vector3d(0, 0, 1000));
    }
    s.light_model = measured ? ChooseLightModel(rays, o.light_model)
                             : ChooseLightModelFromPositions(rig_positions, sample_centre, sample_size, o.light_model);
    if (o.force_light_model) {
      s.light_model.model = *o.force_light_model;
      s.light_model.reason = std::string("forced ") + core::ToString(*o.force_light_model) +
                             " (the data said: " + s.light_model.reason + ")";
    }
    cal.light_model = s.light_model.model;
    cal.light_model_reason = s.light_model.reason;
    for (std::size_t k = 0; k < light_frames.size(); ++k) CalibrateLed(k, measured);
  }

  void CalibrateLed(std::size_t k, bool measured) {
    core::LedCalibration lc;
    lc.id = light_frames[k].led;
    double residual = 0;
    std::optional<NearLightEstimate> near;
    if (rays[k].size() >= 2) near = TriangulateRays(rays[k]);
    if (cal.light_model == core::LightModel::kPoint) {
      if (near && near->ok) {
        lc.position_in_sample_mm = near->position_mm;
        lc.position_sigma_mm = near->sigma_mm;
        residual = near->rms_angle_deg;
        lc.source = "spheres";
      } else {
        lc.position_in_sample_mm = rig_positions[k];
        lc.source = "rig";
        if (!rays[k].empty()) residual = AngleDeg(rays[k][0].direction, rig_positions[k] - rays[k][0].origin_mm);
      }
      lc.direction_in_sample = lc.position_in_sample_mm->normalized();
    } else if (!rays[k].empty()) {
      lc.direction_in_sample = MeanDirection(rays[k], &residual);
      lc.source = rays[k].size() > 1 ? "spheres" : "sphere";
    } else {
      lc.direction_in_sample = rig_positions[k].normalized();
      lc.source = "rig";
    }
    lc.confidence = rays[k].empty() ? (measured ? 0.0 : 1.0) : mean_conf[k];
    nlohmann::json e = {{"id", lc.id}, {"rays", rays[k].size()}, {"residual_deg", residual}};
    if (near && near->ok) e["near_rms_deg"] = near->rms_angle_deg, e["near_sigma_mm"] = near->sigma_mm;
    led_errors.push_back(e);
    report.leds.push_back({lc.id, lc.direction_in_sample, residual, lc.confidence, lc.source});
    cal.leds.push_back(lc);
  }

  // The sample region in the image, and the intensities (options.intensity_reference).
  void EstimateLedIntensities() {
    sample_mask = SampleMask(camera, sample_centre, sample_size);
    // The board's white paper when enough of it is in view (a diffuse, flat reference under
    // every LED), else the sample's robust median.
    IntensityInput in;
    std::string reference = "board paper";
    using Reference = CalibrateCaptureOptions::IntensityReference;
    if (o.intensity_reference != Reference::kSample) in = BoardPaperPixels(camera, board, sample_centre, sample_size);
    if (o.intensity_reference == Reference::kSample ||
        (o.intensity_reference == Reference::kAuto && in.pixels.size() < 500)) {
      if (o.intensity_reference == Reference::kAuto)
        s.notes.push_back("intensities: only " + std::to_string(in.pixels.size()) +
                          " board paper pixels in view (< 500): the sample's robust median instead");
      in = IntensityInput{};
      reference = "the sample's robust median";
      const int step = std::max(1, static_cast<int>(std::sqrt(double(width) * height / 20000.0)));
      for (int y = 0; y < height; y += step) {
        for (int x = 0; x < width; x += step) {
          if (sample_mask.at(x, y) == 0.0f) continue;
          in.pixels.push_back(y * width + x);
          in.points_mm.push_back(*camera.PointOnSample(x, y));
        }
      }
    }
    s.notes.push_back("intensities from " + reference + " (" + std::to_string(in.pixels.size()) + " pixels)");
    core::LightSet lights = cal.Lights(
        [&] {
          std::vector<int> ids;
          for (const auto& lf : light_frames) ids.push_back(lf.led);
          return ids;
        }(),
        capture_json);
    std::vector<const core::Image*> ptrs;
    for (const auto& im : images) ptrs.push_back(&im);
    if (!in.pixels.empty()) {
      const auto intens = EstimateIntensities(ptrs, lights, in);
      for (std::size_t k = 0; k < cal.leds.size(); ++k) cal.leds[k].intensity = intens[k];
    } else {
      s.notes.push_back("no " + reference + " in view: intensities left at 1");
    }
  }

  // Flat field and sample mask beside calibration.json.
  void WriteImages() {
    // Flat field from a "white" frame, when the capture has one.
    for (const auto& f : set.frames) {
      if (set.states[f.state].kind != core::StateKind::kWhite) continue;
      const FlatFieldSummary ff = FitFlatField(core::ReadImage(dir / f.file));
      s.notes.push_back(ff.BriefReport());
      if (ff.usable) {
        const fs::path flat = out.parent_path() / "flat_field.exr";
        core::WriteOptions wo;
        wo.bits = 32;
        core::WriteImage(flat, ff.flat.view(), wo);
        cal.flat_field = flat.filename().string();
      }
      break;
    }
    // The sample mask: the default mask of every fit of this capture set. Written only when the
    // rig says where the sample is (without it the region above is a guess).
    if (rig) {
      std::size_t on = 0;
      for (std::size_t i = 0; i < sample_mask.size(); ++i) on += sample_mask.data()[i] != 0.0f;
      if (on > 0) {
        const fs::path mask = out.parent_path() / "sample_mask.png";
        core::WriteOptions wo;
        wo.bits = 8;
        wo.encode = core::WriteOptions::Encode::kLinear;
        core::WriteImage(mask, sample_mask.view(), wo);
        cal.sample_mask = mask.filename().string();
        std::ostringstream note;
        note << "sample mask: " << on << " pixels (" << std::setprecision(3) << 100.0 * on / sample_mask.size()
             << "% of the frame) -> " << mask.filename().string();
        s.notes.push_back(note.str());
      } else {
        s.notes.push_back("the sample is not in view: no sample mask written");
      }
    }
  }

  nlohmann::json Errors() const {
    nlohmann::json views = nlohmann::json::array();
    for (std::size_t i = 0; i < s.intrinsics.view_names.size(); ++i)
      views.push_back({{"name", s.intrinsics.view_names[i]},
                       {"rms_px", s.intrinsics.view_rms_px[i]},
                       {"kept", static_cast<bool>(s.intrinsics.view_kept[i])}});
    return {{"intrinsics",
             {{"rms_px", s.intrinsics.rms_px}, {"model_reason", s.intrinsics.model_reason}, {"views", views}}},
            {"pose",
             {{"rms_px", s.pose.rms_px},
              {"points", s.pose.points_used},
              {"rotation_sigma_deg", s.pose.rotation_sigma_deg},
              {"translation_sigma_mm", s.pose.translation_sigma_mm}}},
            {"light_model", s.light_model.ToJson()},
            {"leds", led_errors},
            {"notes", s.notes}};
  }

  void WriteFiles() {
    fs::create_directories(out.parent_path().empty() ? fs::path(".") : out.parent_path());
    core::WriteCalibration(out, cal);
    s.calibration_file = out;
    if (!o.lp_output.empty()) {
      std::vector<core::LpEntry> entries;
      for (std::size_t k = 0; k < light_frames.size(); ++k) {
        const fs::path rel = fs::relative(
            light_frames[k].file, o.lp_output.parent_path().empty() ? fs::path(".") : o.lp_output.parent_path());
        const Eigen::Vector3d d =
            ImageAlignedFromCam(camera.cam_from_sample.linear() * cal.leds[k].direction_in_sample);
        entries.push_back({rel.string(), d.normalized(), 0});
      }
      core::WriteLp(o.lp_output, entries);
    }
  }

  void WriteCalibrationReport() {
    if (o.write_report) {
      report.summary_lines = {s.intrinsics.BriefReport(), s.pose.BriefReport(), "Lights: " + s.light_model.reason};
      for (const auto& n : s.notes) report.summary_lines.push_back(n);
      report.view_names = s.intrinsics.view_names;
      report.view_rms_px = s.intrinsics.view_rms_px;
      report.view_kept = s.intrinsics.view_kept;
      if (report.view_names.empty()) {  // intrinsics not estimated: the board frame's pose fit
        report.view_names = {set.frames[board_frame].file};
        report.view_rms_px = {s.pose.rms_px};
        report.view_kept = {true};
      }
      WriteReport(o.report_dir.empty() ? out.parent_path() / "calibration-report" : o.report_dir, report);
    }
  }

  const CalibrateCaptureOptions& o;
  CalibrateCaptureSummary s;
  const core::CaptureSet set;
  const fs::path dir, capture_json;
  const TagDetector detector;
  std::optional<rigconfig::Rig> rig;
  std::vector<rigconfig::MirrorSphere> spheres;
  Eigen::Vector2d sample_centre, sample_size;
  fs::path out;
  // The board frame.
  int board_frame = -1;
  TagBoard board;
  core::Image board_image;
  int width = 0, height = 0;
  ViewObservations board_view;
  // The camera.
  core::CameraIntrinsics guess, intrinsics;
  core::CameraGeometry camera;
  // The lights.
  struct LightFrame {
    int led;
    fs::path file;
  };
  std::vector<LightFrame> light_frames;
  std::vector<Eigen::Vector3d> sphere_in_cam;
  std::vector<core::Image> images;
  std::vector<SphereHighlightObservation> highlights;
  std::vector<std::vector<LightRay>> rays;
  std::vector<double> mean_conf;
  std::vector<Eigen::Vector3d> rig_positions;
  core::Calibration cal;
  nlohmann::json led_errors = nlohmann::json::array();
  ReportData report;
  core::Image sample_mask;
};

}  // namespace

CalibrateCaptureSummary CalibrateCapture(const fs::path& capture_dir, const CalibrateCaptureOptions& o) {
  std::string why;
  if (!o.IsValid(&why)) throw core::InputError({"", 0, 0, "calibrate options"}, why);
  CaptureCalibration c(capture_dir, o);
  core::ProgressOptions progress_options;
  progress_options.quiet = !o.progress;
  core::Progress progress("calibrate (board, intrinsics, pose, lights, intensities, output)", 6, progress_options);
  c.DetectBoard();
  progress.Advance();
  c.EstimateIntrinsics();
  progress.Advance();
  if (!c.EstimateBoardPose()) return c.s;
  progress.Advance();
  c.LocateSpheres();
  c.MeasureHighlights();
  c.CalibrateLights();
  progress.Advance();
  c.EstimateLedIntensities();
  progress.Advance();
  c.WriteImages();
  c.cal.errors = c.Errors();
  c.WriteFiles();
  c.WriteCalibrationReport();
  progress.Advance();
  c.s.calibration = c.cal;
  c.s.usable = true;
  c.s.message = "ok";
  return c.s;
}

}  // namespace photorig::calibration
