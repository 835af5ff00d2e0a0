#include "fit/export/export.h"

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <iostream>

#include "core/error.h"
#include "core/fs.h"
#include "core/material_writer.h"
#include "fit/export/deepzoom.h"
#include "fit/export/display.h"
#include "fit/export/legacy.h"
#include "fit/export/maps.h"
#include "fit/export/web.h"
#include "fit/fit.h"
#include "fit/models.h"

namespace photorig::fit::exporter {
namespace {

double Since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

constexpr double kAssumedFitMse = 1e-4;  // PSNR 40 dB: the reference error when none is known

// The basis a format writes the model to, or nullopt when it needs --reproject.
std::optional<ModelKind> DirectTarget(ExportFormat f, ModelKind kind) {
  const bool ptm = kind == ModelKind::kPtm || kind == ModelKind::kPtmLrgb;
  const bool hsh = kind == ModelKind::kHsh2 || kind == ModelKind::kHsh3;
  if (f == ExportFormat::kWeb && (ptm || hsh)) return kind;
  if (f == ExportFormat::kPtm && ptm) return kind;
  if (f == ExportFormat::kRti && hsh) return kind;
  return std::nullopt;
}

std::optional<ModelKind> TypeOption(const std::string& type) {
  if (type == "ptm") return ModelKind::kPtm;
  if (type == "lptm") return ModelKind::kPtmLrgb;
  if (type == "hsh") return ModelKind::kHsh3;
  return std::nullopt;
}

// The output's temporary sibling and the commit that renames it into place.
struct Staging {
  std::filesystem::path final_path, temp;
  bool committed = false;
  Staging(const std::filesystem::path& out, bool dir) : final_path(out) {
    temp = out.parent_path() / ("." + out.filename().string() + ".tmp-" + std::to_string(::getpid()));
    std::error_code ec;
    std::filesystem::remove_all(temp, ec);
    if (dir) std::filesystem::create_directories(temp);
  }
  ~Staging() {
    if (!committed) {
      std::error_code ec;
      std::filesystem::remove_all(temp, ec);
    }
  }
  void Commit(bool force) {
    std::error_code ec;
    std::filesystem::path old;
    if (std::filesystem::exists(final_path, ec)) {
      PHOTORIG_CHECK(force);
      old = final_path.parent_path() / ("." + final_path.filename().string() + ".old-" + std::to_string(::getpid()));
      std::filesystem::remove_all(old, ec);
      std::filesystem::rename(final_path, old);
    }
    std::filesystem::rename(temp, final_path);
    committed = true;
    if (!old.empty()) std::filesystem::remove_all(old, ec);
    core::SyncPath(final_path.parent_path().empty() ? std::filesystem::path(".") : final_path.parent_path());
  }
};

struct Scored {
  core::Material quantized;
  Fidelity fidelity;
  double loss_db = 0;
  int quality = 0;
  WebPlanes planes;
  std::string bytes;
};

}  // namespace

std::optional<ExportFormat> ParseExportFormat(const std::string& name) {
  if (name == "web") return ExportFormat::kWeb;
  if (name == "brdf") return ExportFormat::kBrdf;
  if (name == "ptm") return ExportFormat::kPtm;
  if (name == "rti") return ExportFormat::kRti;
  if (name == "maps") return ExportFormat::kMaps;
  return std::nullopt;
}

const char* ExportFormatName(ExportFormat f) {
  switch (f) {
    case ExportFormat::kWeb:
      return "web";
    case ExportFormat::kBrdf:
      return "brdf";
    case ExportFormat::kPtm:
      return "ptm";
    case ExportFormat::kRti:
      return "rti";
    case ExportFormat::kMaps:
      return "maps";
  }
  return "?";
}

bool ExportOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& w) {
    if (why) *why = w;
    return false;
  };
  if (output.empty()) return fail("-o: an output path is required");
  if (type != "auto" && !TypeOption(type)) return fail("--type '" + type + "': expected auto, ptm, lptm or hsh");
  if (quality < 0 || quality > 100) return fail("--quality: expected 1..100 (0 = chosen by --max-loss)");
  if (!(max_loss_db > 0) || !std::isfinite(max_loss_db)) return fail("--max-loss: expected a positive number of dB");
  if (!(clip >= 0 && clip < 0.05)) return fail("--clip: expected a quantile in [0, 0.05)");
  if (tiles != "none" && tiles != "deepzoom") return fail("--tiles '" + tiles + "': expected none or deepzoom");
  if (tiles == "deepzoom" && format != ExportFormat::kWeb) return fail("--tiles deepzoom applies to --format web");
  if (fidelity_pixels < 0) return fail("fidelity pixels must be >= 0");
  if (!projection_output.empty() && (format == ExportFormat::kMaps || format == ExportFormat::kBrdf))
    return fail("--write-projection applies to --format web, ptm and rti");
  if (!projection_output.empty() && projection_output.extension() != ".exr")
    return fail("--write-projection '" + projection_output.string() + "': expected a .exr path");
  return true;
}

namespace {

using Lights = std::vector<Eigen::Vector3f>;  // ExportLights

// `maps` and `brdf`: the surface maps of the material (and OpenLIME's lobe for brdf).
void ExportSurfaceMaps(const core::Material& material, ModelKind kind, const Lights& lights, const ExportOptions& o,
                       nlohmann::json* report) {
  if (o.format == ExportFormat::kBrdf && !UsesLobe(kind) && !IsExtendedModel(kind) && !o.reproject)
    core::ThrowInput(material.source, 0,
                     "model '" + material.model +
                         "' has no specular lobe for OpenLIME's BRDF layer; pass --reproject to export its "
                         "photometric-stereo normals and albedo (ks = 0)");
  Staging stage(o.output, true);
  SurfaceMaps maps = ExtractMaps(material, lights, o.threads);
  if (o.format == ExportFormat::kBrdf) (*report)["lobe_fit"] = FitOpenLimeLobe(material, lights, o.threads, &maps);
  (*report)["files"] = o.format == ExportFormat::kMaps ? WriteMaps(stage.temp, maps) : WriteBrdf(stage.temp, maps);
  stage.Commit(o.force);
}

// The basis the format carries the material in: its own where the format has it (or --type
// names it), nullopt for "choose by projection" (--reproject); refused otherwise.
std::optional<ModelKind> TargetBasis(const core::Material& material, ModelKind kind, const ExportOptions& o) {
  std::optional<ModelKind> target = DirectTarget(o.format, kind);
  if (o.type != "auto") {
    const ModelKind t = *TypeOption(o.type);
    const bool ok = (o.format == ExportFormat::kWeb) || (o.format == ExportFormat::kPtm && t != ModelKind::kHsh3) ||
                    (o.format == ExportFormat::kRti && t == ModelKind::kHsh3);
    if (!ok)
      throw core::InputError({"", 0, 0, "--type"},
                             "--type " + o.type + " cannot be written as " + ExportFormatName(o.format));
    if (!target || *target != t) {
      if (!(target && t == ModelKind::kHsh3 && (*target == ModelKind::kHsh2))) target = std::nullopt;
      if (!target && !o.reproject)
        core::ThrowInput(material.source, 0,
                         "model '" + material.model + "' is not of type " + o.type + "; pass --reproject");
      if (!target) target = t;
    }
  }
  if (!target && !o.reproject)
    core::ThrowInput(material.source, 0,
                     "model '" + material.model + "' cannot be written as " + ExportFormatName(o.format) +
                         " directly (" +
                         (o.format == ExportFormat::kPtm   ? "ptm carries ptm and ptm-lrgb"
                          : o.format == ExportFormat::kRti ? "rti carries hsh2 and hsh3"
                                                           : "web carries ptm, ptm-lrgb, hsh2 and hsh3") +
                         "); pass --reproject to project it onto the format's basis (its error is reported)");
  return target;
}

// The material in display values in the target basis (the best of the format's bases when
// *target is nullopt; *target is set to the one used), with the projection's report.
core::Material ProjectForExport(const core::Material& material, ModelKind kind, const Lights& lights,
                                const ExportOptions& o, std::optional<ModelKind>* target, nlohmann::json* projection) {
  const auto tp = std::chrono::steady_clock::now();
  core::Material display;
  if (*target && IsDisplayMaterial(material) && material.model == ModelName(**target)) {
    display = material;
    *projection = {{"kind", "none (already display-encoded)"}};
  } else {
    std::vector<ModelKind> candidates;
    if (*target) {
      candidates = {**target};
    } else if (o.format == ExportFormat::kPtm) {
      candidates = {ModelKind::kPtm};
    } else if (o.format == ExportFormat::kRti) {
      candidates = {ModelKind::kHsh3};
    } else {
      candidates = {ModelKind::kPtm, ModelKind::kHsh3};
    }
    nlohmann::json tried = nlohmann::json::array();
    double best = 1e30;
    for (ModelKind c : candidates) {
      ProjectionStats ps;
      core::Material d = ProjectToDisplay(material, c, lights, o.threads, &ps);
      const Fidelity f = CompareRenderings(material, d, lights, int64_t(1) << 16, o.threads);
      tried.push_back({{"target", ps.target}, {"psnr_db", f.psnr_db}, {"rmse_srgb8", f.rmse_srgb8}});
      if (f.mse < best) best = f.mse, display = std::move(d), *target = c;
    }
    *projection = {{"kind", DirectTarget(o.format, kind) ? "srgb (the model's own basis, in display values)"
                                                         : "reprojection onto another basis"},
                   {"target", ModelName(**target)},
                   {"candidates", tried}};
  }
  const Fidelity proj_fid = CompareRenderings(material, display, lights, o.fidelity_pixels, o.threads);
  (*projection)["fidelity"] = proj_fid.ToJson();
  (*projection)["seconds"] = Since(tp);
  if (!o.projection_output.empty()) {
    core::WriteMaterial(o.projection_output, display);
    (*projection)["written_to"] = o.projection_output.filename().string();
  }
  return display;
}

// Quantises the display material to the format (web: the JPEG quality searched up to the loss
// budget) and measures the loss against the float material: the chosen export and its
// fidelity report.
Scored QuantizeForExport(const core::Material& material, bool display_space, const core::Material& display,
                         const Lights& lights, const ExportOptions& o, nlohmann::json* fidelity_out) {
  double fit_mse = FitMseFromReport(material);
  std::string fit_mse_source = fit_mse > 0 ? "fit report" : "assumed (no fit report beside the material)";
  if (!(fit_mse > 0)) fit_mse = kAssumedFitMse;
  // The loss compares like with like: a display-valued material's fit error is in its working
  // space, display values (a fit of 8-bit codes), so the export's error is taken there too.
  const auto export_mse = [display_space](const Fidelity& f) {
    return display_space ? (f.rmse_srgb8 / 255.0) * (f.rmse_srgb8 / 255.0) : f.mse;
  };
  const auto score = [&](int quality, int64_t pixels) {
    Scored s;
    s.quality = quality;
    if (o.format == ExportFormat::kWeb) {
      s.planes = QuantizeWeb(display, quality, o.clip);
      s.quantized = DequantizeWeb(s.planes);
    } else if (o.format == ExportFormat::kPtm) {
      s.quantized = QuantizePtm(display, o.clip, &s.bytes);
    } else {
      s.quantized = QuantizeRti(display, o.clip, &s.bytes);
    }
    s.fidelity = CompareRenderings(material, s.quantized, lights, pixels, o.threads);
    s.loss_db = LossDb(export_mse(s.fidelity), fit_mse);
    return s;
  };
  Scored chosen;
  nlohmann::json search = nlohmann::json::array();
  if (o.format == ExportFormat::kWeb && o.quality == 0) {
    for (int q : {70, 80, 85, 90, 95, 98, 100}) {
      chosen = score(q, int64_t(1) << 16);
      search.push_back({{"quality", q}, {"loss_db", chosen.loss_db}, {"psnr_db", chosen.fidelity.psnr_db}});
      if (chosen.loss_db <= o.max_loss_db) break;
    }
  } else {
    chosen = score(o.quality > 0 ? o.quality : 95, int64_t(1) << 16);
  }
  // The reported figures: on the full fidelity pixel budget.
  chosen.fidelity = CompareRenderings(material, chosen.quantized, lights, o.fidelity_pixels, o.threads);
  chosen.loss_db = LossDb(export_mse(chosen.fidelity), fit_mse);
  const Fidelity quant_only = CompareRenderings(display, chosen.quantized, lights, o.fidelity_pixels, o.threads);
  nlohmann::json fidelity = {
      {"vs_float", chosen.fidelity.ToJson()},
      {"quantisation_only", quant_only.ToJson()},
      {"fit_mse", fit_mse},
      {"fit_mse_source", fit_mse_source},
      {"loss_db", chosen.loss_db},
      {"max_loss_db", o.max_loss_db},
      {"within_target", chosen.loss_db <= o.max_loss_db},
      {"definition", display_space
                         ? "loss_db = 10 log10(1 + mse(export, float) / mse(float, data)); in display values "
                           "(the material's working space: 8-bit codes / 255), clamped to [0, 1], over the "
                           "lights"
                         : "loss_db = 10 log10(1 + mse(export, float) / mse(float, data)); renderings linear, "
                           "clamped to [0, 1], over the lights"}};
  if (o.format == ExportFormat::kWeb) {
    fidelity["jpeg_quality"] = chosen.quality;
    fidelity["search"] = search;
  }
  if (!o.dataset.empty()) {
    EvalOptions eo;
    eo.threads = o.threads;
    const auto ef = EvaluateMaterial(material, o.dataset, eo);
    const auto ex = EvaluateMaterial(chosen.quantized, o.dataset, eo);
    const double pf = ef["overall"]["psnr_db"].get<double>(), px = ex["overall"]["psnr_db"].get<double>();
    fidelity["dataset"] = {{"path", o.dataset.filename().string()},
                           {"float_psnr_db", pf},
                           {"export_psnr_db", px},
                           {"measured_loss_db", pf - px}};
    double measured = pf - px;
    if (display_space) {  // in display values, as the estimate: the PSNR of the sRGB8 RMSE against the images
      const double rf = ef["overall"]["rmse_srgb8"].get<double>(), rx = ex["overall"]["rmse_srgb8"].get<double>();
      measured = rf > 0 && rx > 0 ? 20.0 * std::log10(rx / rf) : 0.0;
      fidelity["dataset"]["float_rmse_srgb8"] = rf;
      fidelity["dataset"]["export_rmse_srgb8"] = rx;
      fidelity["dataset"]["measured_loss_db"] = measured;
      fidelity["dataset"]["measured_in"] = "display values: 20 log10(export / float sRGB8 RMSE against the images)";
    }
    // Measured against the images, the loss is the data's verdict (it may be negative: the
    // display projection clamps as the images do).
    fidelity["loss_db"] = measured;
    fidelity["loss_source"] = "measured on the data set";
    fidelity["within_target"] = measured <= o.max_loss_db;
  }
  *fidelity_out = std::move(fidelity);
  return chosen;
}

// Writes the chosen export under o.output (staged: nothing under the final name until whole).
void WriteExport(const core::Material& material, ModelKind target, const Scored& chosen, const Lights& lights,
                 const ExportOptions& o, nlohmann::json* report) {
  const nlohmann::json extra = {{"format", "photorig.web-export/1"},
                                {"model", material.model},
                                {"projected_to", ModelName(target)},
                                {"loss_db", chosen.loss_db},
                                {"psnr_vs_float_db", chosen.fidelity.psnr_db}};
  if (o.format == ExportFormat::kWeb) {
    Staging stage(o.output, true);
    nlohmann::json flat = nlohmann::json::array();
    for (const auto& l : LightsToJson(lights))
      for (const auto& v : l) flat.push_back(v);
    const nlohmann::json info = WebInfo(chosen.planes, flat, extra);
    WriteWebFiles(stage.temp, chosen.planes, info);
    if (o.tiles == "deepzoom")
      (*report)["tiles"] = WriteDeepZoom(stage.temp, chosen.planes.jpegs.size(), chosen.quality);
    stage.Commit(o.force);
    (*report)["web"] = {{"type", chosen.planes.type()},
                        {"colorspace", chosen.planes.colorspace()},
                        {"nplanes", chosen.planes.nplanes()},
                        {"quality", chosen.quality}};
    int64_t bytes = 0;
    for (const auto& j : chosen.planes.jpegs) bytes += int64_t(j.size());
    (*report)["bytes"] = bytes;
  } else {
    Staging stage(o.output, false);
    core::WriteFileAtomic(stage.temp, chosen.bytes);
    stage.Commit(o.force);
    (*report)["bytes"] = chosen.bytes.size();
  }
}

}  // namespace

nlohmann::json Export(const core::Material& material, const ExportOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  std::string why;
  if (!o.IsValid(&why)) throw core::InputError({"", 0, 0, "export"}, why);
  const Reconstructor recon(material);  // validates the model
  const ModelKind kind = recon.kind();
  std::error_code ec;
  if (std::filesystem::exists(o.output, ec) && !o.force)
    core::ThrowInput(o.output, 0, "output exists; pass --force to replace it");
  if (!o.projection_output.empty() && std::filesystem::exists(o.projection_output, ec) && !o.force)
    core::ThrowInput(o.projection_output, 0, "--write-projection: file exists; pass --force to replace it");
  std::string light_source;
  const auto lights = ExportLights(material, &light_source);
  nlohmann::json report = {{"format", "photorig.export-report/1"},
                           {"export", ExportFormatName(o.format)},
                           {"model", material.model},
                           {"output", o.output.filename().string()},
                           {"lights", {{"source", light_source}, {"count", lights.size()}}}};
  if (o.format == ExportFormat::kMaps || o.format == ExportFormat::kBrdf) {
    ExportSurfaceMaps(material, kind, lights, o, &report);
    report["seconds"] = Since(t0);
    return report;
  }
  std::optional<ModelKind> target = TargetBasis(material, kind, o);
  nlohmann::json projection;
  const core::Material display = ProjectForExport(material, kind, lights, o, &target, &projection);
  report["projection"] = projection;
  const auto tq = std::chrono::steady_clock::now();
  nlohmann::json fidelity;
  const Scored chosen = QuantizeForExport(material, recon.display_encoded(), display, lights, o, &fidelity);
  report["fidelity"] = fidelity;
  report["quantisation_seconds"] = Since(tq);
  WriteExport(material, *target, chosen, lights, o, &report);
  report["seconds"] = Since(t0);
  return report;
}

core::Material OpenAnyMaterial(const std::filesystem::path& path) {
  if (IsWebPath(path)) return ReadWeb(path);
  if (IsLegacyRtiPath(path)) return ReadLegacyRti(path);
  return core::ReadMaterial(path);
}

Eigen::Vector3f PreviewLight() { return Eigen::Vector3f(0.3f, 0.4f, 0.866f).normalized(); }

std::function<void(int, int, const float*, float*)> PreviewFunction(const std::string& model,
                                                                    const nlohmann::json& params,
                                                                    const std::vector<std::string>& channels, int width,
                                                                    int height) {
  return [=](int y0, int rows, const float* data, float* rgb) {
    core::Material band(width, rows, channels);
    band.model = model;
    band.params = params;
    std::copy(data, data + std::size_t(width) * rows * channels.size(), band.data());
    const Reconstructor recon(band);
    // A stand-in of the full image for the per-pixel view (ViewAt reads no pixels).
    core::Material geometry(1, 1, channels);
    geometry.model = model;
    geometry.params = params;
    const Reconstructor full(geometry);
    const Eigen::Vector3f l = PreviewLight();
    (void)height;
    for (int y = 0; y < rows; ++y)
      for (int x = 0; x < width; ++x) {
        float* out = rgb + (std::size_t(y) * width + x) * 3;
        if (!recon.Masked(x, y)) {
          out[0] = out[1] = out[2] = 0.0f;
          continue;
        }
        float v[3];
        full.ViewAt(x, y0 + y, v);
        recon.RenderPixel(x, y, l.data(), v, out);
        for (int c = 0; c < 3; ++c) out[c] = std::clamp(std::isfinite(out[c]) ? out[c] : 0.0f, 0.0f, 1.0f);
      }
  };
}

void WriteMaterialWithPreview(const std::filesystem::path& path, const core::Material& m) {
  WriteMaterialWithPreview(path, m, m.params, m.provenance);
}

void WriteMaterialWithPreview(const std::filesystem::path& path, const core::Material& m, const nlohmann::json& params,
                              const nlohmann::json& provenance) {
  core::MaterialWriterOptions wo;
  wo.preview = PreviewFunction(m.model, params, m.channel_names(), m.width(), m.height());
  core::MaterialWriter writer(path, m.width(), m.height(), m.channel_names(), m.model, params, provenance, wo);
  writer.WriteRows(m.height(), m.data());
  writer.Commit();
}

}  // namespace photorig::fit::exporter
