// photorig calibrate: camera and lights.
//   photorig calibrate CAPTURE_DIR        everything from a capture set → calibration.json
//   photorig calibrate board -o STEM      a printable AprilTag board (PNG, SVG, definition)
//   photorig calibrate intrinsics IMG...  intrinsics from board or chessboard views
//   photorig calibrate pose IMG           cam_from_sample from one view of a board on the sample
//   photorig calibrate lights IMG...      light directions from a mirror sphere (orthographic)
#include <cstdio>
#include <iostream>
#include <map>
#include <memory>
#include <sstream>
#include <stdexcept>

#include "calibration/board.h"
#include "calibration/calibrate_capture.h"
#include "calibration/calibrate_spheres.h"
#include "calibration/intrinsics.h"
#include "calibration/lights.h"
#include "calibration/pose.h"
#include "calibration/spheres.h"
#include "cli/commands.h"
#include "cli/validators.h"
#include "core/calibration_file.h"
#include "core/dataset.h"
#include "core/image_io.h"
#include "rig-config/rig.h"

namespace photorig::cli {
namespace {

namespace cal = photorig::calibration;
namespace fs = std::filesystem;

void AddTagOptions(CLI::App* sub, cal::TagDetectorOptions* t) {
  sub->add_option("--quad-decimate", t->quad_decimate, "AprilTag quad_decimate (>= 1; 1 = full resolution)")
      ->capture_default_str()
      ->check(InRange(1, 64));
  sub->add_option("--quad-sigma", t->quad_sigma, "AprilTag quad_sigma (blur, pixels)")
      ->capture_default_str()
      ->check(NonNegative(100));
  sub->add_flag("--refine-edges", t->refine_edges, "AprilTag refine_edges (the default)");
  sub->add_flag_callback(
      "--no-refine-edges", [t] { t->refine_edges = false; }, "AprilTag refine_edges off");
  sub->add_option("--tag-threads", t->threads, "AprilTag detector threads")
      ->capture_default_str()
      ->check(InRange(1, 1024));
}

cal::TagBoard BoardFrom(const std::string& board_file, const std::string& rig) {
  if (!board_file.empty()) return cal::ReadBoard(board_file);
  const auto b = cal::BoardFromRig(rigconfig::LoadRigOrBundled(rig.empty() ? rigconfig::kDefaultRigName : rig), false);
  if (!b) throw core::InputError({rig, 0, 0, "targets.apriltag_board"}, "the rig has no AprilTag board");
  return *b;
}

core::CameraIntrinsics IntrinsicsFrom(const std::string& path) {
  const core::Calibration c = core::ReadCalibration(path);
  if (!c.camera) throw core::InputError({path, 0, 0, "camera"}, "a calibration with camera intrinsics");
  return c.camera->intrinsics;
}

void RegisterBoard(CLI::App* parent) {
  struct O {
    std::string out, rig;
    cal::GridBoardOptions grid;
    cal::BoardRenderOptions render;
    bool from_grid = false;
  };
  auto o = std::make_shared<O>();
  CLI::App* sub = parent->add_subcommand("board", "write a printable AprilTag board: STEM.png, STEM.svg, STEM.json");
  sub->add_option("-o,--output", o->out, "output stem (STEM.png, STEM.svg, STEM.json)")->required();
  sub->add_option("--rig", o->rig, "take the board from this rig description (file or bundled name)");
  sub->add_option("--rows", o->grid.rows, "tag rows")->capture_default_str()->check(InRange(1, 1000));
  sub->add_option("--cols", o->grid.cols, "tag columns")->capture_default_str()->check(InRange(1, 1000));
  sub->add_option("--tag-size", o->grid.tag_size_mm, "black square edge, mm")
      ->capture_default_str()
      ->check(Positive(1e4));
  sub->add_option("--spacing", o->grid.spacing_mm, "gap between black squares, mm")
      ->capture_default_str()
      ->check(NonNegative(1e4));
  sub->add_option("--first-id", o->grid.first_id, "id of the first tag")->capture_default_str()->check(InRange(0, 1e6));
  sub->add_option("--family", o->grid.family, "tag family")->capture_default_str();
  sub->add_option("--dpi", o->render.dpi, "PNG resolution, dots per inch")
      ->capture_default_str()
      ->check(InRange(30, 2400));
  sub->add_option("--margin", o->render.margin_mm, "white margin, mm")->capture_default_str()->check(NonNegative(1e3));
  sub->callback([o] {
    cal::TagBoard board;
    if (!o->rig.empty()) {
      const auto b = cal::BoardFromRig(rigconfig::LoadRigOrBundled(o->rig), true);
      if (!b) throw core::InputError({o->rig, 0, 0, "targets.apriltag_board"}, "the rig has no AprilTag board");
      board = *b;
    } else {
      board = cal::MakeGridBoard(o->grid);
    }
    CheckOutputs({{"-o (.png)", o->out + ".png"}, {"-o (.svg)", o->out + ".svg"}, {"-o (.json)", o->out + ".json"}});
    const cal::BoardFiles f = cal::WritePrintableBoard(o->out, board, o->render);
    std::printf("board: %zu %s tags of %.3g mm; wrote %s, %s, %s (print at %.0f dpi / 100%%)\n", board.tags.size(),
                board.family.c_str(), board.tag_size_mm, f.png.c_str(), f.svg.c_str(), f.json.c_str(), o->render.dpi);
  });
}

void RegisterIntrinsics(CLI::App* parent) {
  struct O {
    std::vector<std::string> images;
    std::string board, rig, chessboard, out, model;
    double square_mm = 25;
    bool fix_aspect = false;
    cal::TagDetectorOptions tags;
  };
  auto o = std::make_shared<O>();
  CLI::App* sub = parent->add_subcommand("intrinsics", "camera intrinsics from several views of a board or chessboard");
  sub->add_option("images", o->images, "board images")->required()->check(CLI::ExistingFile);
  sub->add_option("--board", o->board, "AprilTag board definition (JSON from `calibrate board`)");
  sub->add_option("--rig", o->rig, "use this rig's AprilTag board");
  sub->add_option("--chessboard", o->chessboard, "chessboard inner corners COLSxROWS, e.g. 9x6");
  sub->add_option("--square", o->square_mm, "chessboard square, mm")->capture_default_str()->check(Positive(1e4));
  sub->add_option("--model", o->model, "force a distortion model (none, radial2, radial3, brown5, rational8)");
  sub->add_flag("--fix-aspect", o->fix_aspect, "fx = fy");
  sub->add_option("-o,--output", o->out, "write a calibration.json holding the camera");
  AddTagOptions(sub, &o->tags);
  sub->callback([o] {
    CheckOutputs({{"-o", o->out}}, std::vector<fs::path>(o->images.begin(), o->images.end()));
    std::vector<cal::ViewObservations> views;
    int width = 0, height = 0;
    std::optional<cal::TagBoard> board;
    cal::ChessboardOptions copt;
    if (!o->chessboard.empty()) {
      if (std::sscanf(o->chessboard.c_str(), "%dx%d", &copt.board.cols, &copt.board.rows) != 2)
        throw core::InputError({"", 0, 0, "--chessboard"}, "COLSxROWS inner corners, e.g. 9x6");
      copt.board.square_mm = o->square_mm;
    } else {
      board = BoardFrom(o->board, o->rig);
    }
    const cal::TagDetector detector(o->tags);
    for (const auto& path : o->images) {
      const cal::GreyImage g = cal::ReadGrey(path);
      width = g.width, height = g.height;
      if (board) {
        views.push_back(cal::BoardObservations(detector.Detect(g.view()), *board, fs::path(path).filename().string()));
      } else if (auto v = cal::DetectChessboard(g, copt, fs::path(path).filename().string())) {
        views.push_back(*v);
      } else {
        std::fprintf(stderr, "%s: chessboard not found\n", path.c_str());
      }
    }
    cal::IntrinsicsOptions io;
    io.force_model = o->model;
    io.fix_aspect_ratio = o->fix_aspect;
    const cal::IntrinsicsSummary s = cal::CalibrateIntrinsics(views, width, height, io);
    std::printf("%s\n", s.BriefReport().c_str());
    for (std::size_t i = 0; i < s.view_names.size(); ++i)
      std::printf("  %-24s %s rms %.3f px\n", s.view_names[i].c_str(), s.view_kept[i] ? "kept    " : "rejected",
                  s.view_rms_px[i]);
    if (!s.usable) throw std::runtime_error("intrinsics: " + s.message);
    if (!o->out.empty()) {
      core::Calibration c;
      c.camera = core::CameraGeometry{s.intrinsics, Eigen::Isometry3d::Identity()};
      c.errors = {{"intrinsics", {{"rms_px", s.rms_px}, {"model_reason", s.model_reason}}}};
      core::WriteCalibration(o->out, c);
      std::printf("wrote %s\n", o->out.c_str());
    }
  });
}

void RegisterPose(CLI::App* parent) {
  struct O {
    std::string image, board, rig, intrinsics, out;
    cal::TagDetectorOptions tags;
  };
  auto o = std::make_shared<O>();
  CLI::App* sub = parent->add_subcommand("pose", "cam_from_sample from one view of a board lying on the sample plane");
  sub->add_option("image", o->image, "board image")->required()->check(CLI::ExistingFile);
  sub->add_option("--intrinsics", o->intrinsics, "calibration.json holding the camera intrinsics")->required();
  sub->add_option("--board", o->board, "board definition (JSON)");
  sub->add_option("--rig", o->rig, "use this rig's AprilTag board");
  sub->add_option("-o,--output", o->out, "write a calibration.json with intrinsics and pose");
  AddTagOptions(sub, &o->tags);
  sub->callback([o] {
    CheckOutputs({{"-o", o->out}}, {o->image, o->board});  // -o may update --intrinsics in place
    const cal::TagBoard board = BoardFrom(o->board, o->rig);
    const cal::TagDetector detector(o->tags);
    const core::CameraIntrinsics in = IntrinsicsFrom(o->intrinsics);
    const cal::GreyImage g = cal::ReadGrey(o->image);
    const cal::PoseSummary s = cal::EstimatePose(cal::BoardObservations(detector.Detect(g.view()), board), in);
    std::printf("%s\n", s.BriefReport().c_str());
    if (!s.usable) throw std::runtime_error("pose: " + s.message);
    if (!o->out.empty()) {
      core::Calibration c;
      c.camera = core::CameraGeometry{in, s.cam_from_sample};
      c.errors = {{"pose", {{"rms_px", s.rms_px}, {"rotation_sigma_deg", s.rotation_sigma_deg}}}};
      core::WriteCalibration(o->out, c);
      std::printf("wrote %s\n", o->out.c_str());
    }
  });
}

void RegisterLights(CLI::App* parent) {
  struct O {
    std::vector<std::string> images;
    std::string mask, circle, lp;
    double min_radius = 0, max_radius = 0;
  };
  auto o = std::make_shared<O>();
  CLI::App* sub = parent->add_subcommand(
      "lights", "light directions from a mirror sphere in each image (orthographic camera; image-aligned frame)");
  sub->add_option("images", o->images, "one image per light")->required()->check(CLI::ExistingFile);
  sub->add_option("--mask", o->mask, "the sphere's mask image (white = sphere)")->check(CLI::ExistingFile);
  sub->add_option("--circle", o->circle, "the sphere's outline CX,CY,R in pixels");
  sub->add_option("--min-radius", o->min_radius, "search: smallest sphere radius, pixels")->check(NonNegative(1e6));
  sub->add_option("--max-radius", o->max_radius, "search: largest sphere radius, pixels")->check(NonNegative(1e6));
  sub->add_option("--lp", o->lp, "write the directions as an .lp file");
  sub->callback([o] {
    std::vector<std::filesystem::path> inputs(o->images.begin(), o->images.end());
    inputs.push_back(o->mask);
    CheckOutputs({{"--lp", o->lp}}, inputs);
    std::vector<core::Image> images;
    for (const auto& p : o->images) images.push_back(core::ReadImage(p, {core::ReadOptions::Decode::kAuto, 1}));
    std::optional<cal::SphereCircle> circle;
    if (!o->circle.empty()) {
      cal::SphereCircle c;
      if (std::sscanf(o->circle.c_str(), "%lf,%lf,%lf", &c.centre_px.x(), &c.centre_px.y(), &c.radius_px) != 3 ||
          !(c.radius_px > 0))
        throw core::InputError({"", 0, 0, "--circle"}, "CX,CY,R in pixels with R > 0");
      circle = c;
    } else if (!o->mask.empty()) {
      const core::Image m = core::ReadImage(o->mask, {core::ReadOptions::Decode::kLinear, 1});
      circle = cal::CircleFromMask(m.view());
    } else {
      core::Image mean(images[0].width(), images[0].height(), 1);
      for (const auto& im : images) {
        if (im.width() != mean.width() || im.height() != mean.height())
          throw core::InputError({"", 0, 0, "images"}, "images of one size");
        for (std::size_t i = 0; i < im.size(); ++i) mean.data()[i] += im.data()[i] / images.size();
      }
      cal::FindSphereOptions fo;
      fo.min_radius_px = o->min_radius;
      fo.max_radius_px = o->max_radius;
      circle = cal::FindSphere(mean, fo);
    }
    if (!circle) throw std::runtime_error("lights: no sphere found (give --mask or --circle)");
    std::printf("sphere: centre (%.2f, %.2f) radius %.2f px\n", circle->centre_px.x(), circle->centre_px.y(),
                circle->radius_px);
    std::vector<core::LpEntry> entries;
    for (std::size_t k = 0; k < images.size(); ++k) {
      const cal::Highlight h = cal::FindHighlight(images[k], *circle);
      const auto d = h.found ? cal::ReflectOrthographic(*circle, h.pixel) : std::nullopt;
      if (!d) {
        std::printf("%-28s no highlight: %s\n", o->images[k].c_str(), h.note.c_str());
        continue;
      }
      std::printf("%-28s highlight (%.2f, %.2f) confidence %.2f -> %.5f %.5f %.5f\n", o->images[k].c_str(), h.pixel.x(),
                  h.pixel.y(), h.confidence, d->x(), d->y(), d->z());
      const fs::path base = o->lp.empty() ? fs::path(".") : fs::absolute(o->lp).parent_path();
      entries.push_back({fs::relative(fs::absolute(o->images[k]), base).string(), *d, 0});
    }
    if (!o->lp.empty()) {
      core::WriteLp(o->lp, entries);
      std::printf("wrote %s (%zu lights)\n", o->lp.c_str(), entries.size());
    }
  });
}

void RegisterSpheres(CLI::App* parent) {
  struct O {
    std::string folder, output, report;
    std::vector<std::string> spheres;
    bool no_report = false;
    cal::CalibrateSpheresOptions options;
  };
  auto o = std::make_shared<O>();
  CLI::App* sub = parent->add_subcommand(
      "spheres",
      "lights of a folder of photographs (one LED each) from the mirror spheres in view; writes calibration.json, "
      "sample_mask.png, calibration.lp and calibration.dome beside the images");
  sub->add_option("folder", o->folder, "folder of photographs, one per light")
      ->required()
      ->check(CLI::ExistingDirectory);
  sub->add_option("-o,--output", o->output, "calibration.json to write (default: in the folder)");
  sub->add_option("--sphere", o->spheres, "a sphere's circle CX,CY,R in pixels (repeat for each; default: searched)");
  sub->add_option("--sphere-diameter-mm", o->options.sphere_diameter_mm,
                  "the spheres' diameter, mm (with a focal length: near-light positions from two or more spheres)");
  sub->add_option("--focal-mm", o->options.focal_mm, "lens focal length, mm (default: EXIF)");
  sub->add_option("--sensor-width-mm", o->options.sensor_width_mm, "sensor width, mm (default: EXIF)");
  sub->add_option("--max-spheres", o->options.max_spheres, "search: at most this many spheres")->capture_default_str();
  sub->add_flag("--fill-missing", o->options.fill_missing,
                "interpolate a light with no usable highlight from its neighbours (else it is left out)");
  sub->add_option("--min-confidence", o->options.min_confidence, "highlights below this count as missing")
      ->capture_default_str();
  sub->add_option("--threads", o->options.threads, "worker threads (0 = all cores)");
  sub->add_option("--report", o->report, "report folder (default: calibration-report beside the output)");
  sub->add_flag("--no-report", o->no_report, "do not write the report");
  sub->callback([o] {
    cal::CalibrateSpheresOptions opt = o->options;
    for (const auto& text : o->spheres) {
      cal::SphereCircle c;
      char tail = 0;
      if (std::sscanf(text.c_str(), "%lf,%lf,%lf%c", &c.centre_px.x(), &c.centre_px.y(), &c.radius_px, &tail) != 3 ||
          !(c.radius_px > 0))
        throw core::InputError({"", 0, 0, "--sphere"}, "'" + text + "': expected CX,CY,R in pixels with R > 0");
      opt.spheres.push_back(c);
    }
    opt.output = o->output;
    opt.report_dir = o->report;
    opt.write_report = !o->no_report;
    const cal::CalibrateSpheresSummary s = cal::CalibrateSpheres(o->folder, opt);
    std::printf("%s\n", s.BriefReport().c_str());
    for (const auto& n : s.notes) std::printf("note: %s\n", n.c_str());
    for (const auto& f : s.flags)
      std::printf("flag: %s: %s%s: %s\n", f.file.c_str(), f.kind.c_str(),
                  f.sphere >= 0 ? (" (sphere " + std::to_string(f.sphere) + ")").c_str() : "", f.detail.c_str());
    if (!s.usable) throw std::runtime_error(s.message);
    std::printf("wrote %s, %s, %s%s%s\n", s.calibration_file.string().c_str(), s.lp_file.string().c_str(),
                s.dome_file.string().c_str(), s.mask_file.empty() ? "" : (", " + s.mask_file.string()).c_str(),
                s.report_html.empty() ? "" : (", " + s.report_html.string()).c_str());
  });
}

}  // namespace

void RegisterCalibrate(CLI::App& app) {
  struct O {
    std::string capture, output, board, intrinsics, lp, report, light_model;
    std::vector<std::string> intrinsics_images, intrinsics_from;
    bool no_report = false;
    bool quiet = false;
    cal::CalibrateCaptureOptions options;
  };
  auto o = std::make_shared<O>();
  CLI::App* sub = app.add_subcommand(
      "calibrate", "calibrate camera and lights: `photorig calibrate CAPTURE_DIR` does all from a capture set");
  sub->require_subcommand(0, 1);
  sub->add_option("capture", o->capture, "capture set folder (holding capture.json)");
  sub->add_option("-o,--output", o->output, "calibration.json to write (default: beside capture.json)");
  sub->add_option("--board", o->board, "board definition (default: the rig's board)");
  sub->add_option("--intrinsics", o->intrinsics, "use the camera intrinsics of this calibration.json");
  sub->add_option("--intrinsics-images", o->intrinsics_images, "extra board views for the intrinsics")
      ->check(CLI::ExistingFile);
  sub->add_option("--intrinsics-from", o->intrinsics_from,
                  "capture sets whose hand-held board views (state kind board_view) join the intrinsics views")
      ->check(CLI::ExistingPath);
  sub->add_option("--lp", o->lp, "also write the lights as an .lp file");
  sub->add_option("--report", o->report, "report folder (default: calibration-report beside the output)");
  sub->add_flag("--no-report", o->no_report, "do not write the report");
  sub->add_flag("-q,--quiet", o->quiet,
                "no progress on stderr (shown by default: a bar on a terminal, lines in a pipe)");
  sub->add_option("--light-model", o->light_model, "force the light model instead of choosing it")
      ->check(CLI::IsMember({"directional", "point"}));
  using Reference = cal::CalibrateCaptureOptions::IntensityReference;
  sub->add_option(
         "--intensity-reference", o->options.intensity_reference,
         "diffuse reference for per-LED intensities: board (its white paper), sample (its robust median) or auto")
      ->transform(CLI::CheckedTransformer(std::map<std::string, Reference>{
          {"auto", Reference::kAuto}, {"board", Reference::kBoard}, {"sample", Reference::kSample}}))
      ->default_str("auto");
  AddTagOptions(sub, &o->options.tags);
  RegisterBoard(sub);
  RegisterIntrinsics(sub);
  RegisterPose(sub);
  RegisterLights(sub);
  RegisterSpheres(sub);
  sub->callback([o, sub] {
    if (!sub->get_subcommands().empty()) return;
    if (o->capture.empty()) throw CLI::CallForHelp();
    {
      // Outputs checked before any work; the capture set's own files are never replaced.
      const fs::path dir = fs::is_directory(o->capture) ? fs::path(o->capture) : fs::path(o->capture).parent_path();
      const fs::path out = o->output.empty() ? dir / "calibration.json" : fs::path(o->output);
      std::vector<fs::path> inputs = {dir / "capture.json", o->board};
      inputs.insert(inputs.end(), o->intrinsics_images.begin(), o->intrinsics_images.end());
      std::error_code ec;
      for (const auto& e : fs::recursive_directory_iterator(dir / "frames", ec))
        if (e.is_regular_file(ec)) inputs.push_back(e.path());
      CheckOutputs({{"-o", out}, {"--lp", o->lp}}, inputs);
      if (!o->no_report)
        CheckOutputFolder(o->report.empty() ? out.parent_path() / "calibration-report" : fs::path(o->report),
                          "--report");
    }
    cal::CalibrateCaptureOptions opt = o->options;
    opt.output = o->output;
    opt.board_file = o->board;
    for (const auto& p : o->intrinsics_images) opt.intrinsics_images.push_back(p);
    for (const auto& p : o->intrinsics_from) opt.intrinsics_captures.push_back(p);
    if (!o->intrinsics.empty()) opt.intrinsics = IntrinsicsFrom(o->intrinsics);
    opt.lp_output = o->lp;
    opt.report_dir = o->report;
    opt.write_report = !o->no_report;
    if (o->light_model == "point") opt.force_light_model = core::LightModel::kPoint;
    if (o->light_model == "directional") opt.force_light_model = core::LightModel::kDirectional;
    opt.progress = !o->quiet;
    const cal::CalibrateCaptureSummary s = cal::CalibrateCapture(o->capture, opt);
    std::printf("%s\n", s.BriefReport().c_str());
    for (const auto& n : s.notes) std::printf("note: %s\n", n.c_str());
    if (!s.usable) throw std::runtime_error(s.message);
  });
}

}  // namespace photorig::cli
