// photorig export MATERIAL --format web|brdf|ptm|rti|maps -o OUT: publishes a material where
// its users view it (fit/export/export.h; docs/formats.md "Exports").
#include "fit/export/export.h"

#include <iostream>

#include "cli/commands.h"
#include "core/error.h"

namespace photorig::cli {
namespace {

struct ExportCliOptions {
  std::string material;
  std::string format;
  std::string output;
  bool force = false;
  bool reproject = false;
  std::string type = "auto";
  int quality = 0;
  double max_loss = 0.5;
  double clip = 0.0;
  std::string tiles = "none";
  std::string dataset;
  std::string projection;
  int threads = 0;
  bool json = false;
};

void RunExport(const ExportCliOptions& o) {
  const auto format = fit::exporter::ParseExportFormat(o.format);
  if (!format)
    throw core::InputError({"", 0, 0, "--format"}, "'" + o.format + "': expected web, brdf, ptm, rti or maps");
  const core::Material material = fit::exporter::OpenAnyMaterial(o.material);
  fit::exporter::ExportOptions e;
  e.format = *format;
  e.output = o.output;
  e.force = o.force;
  e.reproject = o.reproject;
  e.type = o.type;
  e.quality = o.quality;
  e.max_loss_db = o.max_loss;
  e.clip = o.clip;
  e.tiles = o.tiles;
  e.dataset = o.dataset;
  e.projection_output = o.projection;
  e.threads = o.threads;
  std::string why;
  if (!e.IsValid(&why)) throw core::InputError({"", 0, 0, "export"}, why);
  const nlohmann::json r = fit::exporter::Export(material, e);
  if (o.json) {
    std::cout << r.dump(2) << "\n";
    return;
  }
  std::cout << "exported " << material.model << " as " << o.format << " -> " << o.output;
  if (r.contains("bytes")) std::cout << " (" << r["bytes"].get<int64_t>() << " bytes)";
  std::cout << "\n";
  if (r.contains("projection")) {
    const auto& p = r["projection"];
    std::cout << "  projection: " << p["kind"].get<std::string>();
    if (p.contains("target")) std::cout << " -> " << p["target"].get<std::string>();
    std::cout << ", PSNR " << p["fidelity"]["psnr_db"].get<double>() << " dB vs the float material ("
              << p["fidelity"]["rmse_srgb8"].get<double>() << " sRGB8 RMSE)\n";
  }
  if (r.contains("fidelity")) {
    const auto& f = r["fidelity"];
    std::cout << "  export: PSNR " << f["vs_float"]["psnr_db"].get<double>() << " dB vs the float material over "
              << r["lights"]["count"].get<int>() << " " << r["lights"]["source"].get<std::string>() << " lights; loss "
              << f["loss_db"].get<double>() << " dB (target " << f["max_loss_db"].get<double>() << ", fit error from "
              << f["fit_mse_source"].get<std::string>() << ")";
    if (f.contains("jpeg_quality")) std::cout << ", JPEG quality " << f["jpeg_quality"].get<int>();
    std::cout << "\n";
    if (f.contains("dataset"))
      std::cout << "  on " << f["dataset"]["path"].get<std::string>() << ": float "
                << f["dataset"]["float_psnr_db"].get<double>() << " dB, export "
                << f["dataset"]["export_psnr_db"].get<double>() << " dB\n";
    if (!f["within_target"].get<bool>())
      std::cerr << "photorig export: warning: loss " << f["loss_db"].get<double>() << " dB exceeds --max-loss "
                << f["max_loss_db"].get<double>() << " dB\n";
  }
}

}  // namespace

void RegisterExport(CLI::App& app) {
  auto o = std::make_shared<ExportCliOptions>();
  CLI::App* sub = app.add_subcommand(
      "export", "publish a material: relight/OpenLIME web, OpenLIME BRDF, RTIViewer .ptm/.rti, texture maps");
  sub->add_option("material", o->material, "material (.exr, a web folder, .ptm or .rti)")->required();
  sub->add_option("--format", o->format, "web, brdf, ptm, rti or maps")->required();
  sub->add_option("-o,--output", o->output, "output folder (web, brdf, maps) or file (.ptm, .rti)")->required();
  sub->add_flag("--force", o->force, "replace an existing output");
  sub->add_flag("--reproject", o->reproject,
                "project a model the format cannot carry onto its basis (the error is reported)");
  sub->add_option("--type", o->type, "web/ptm/rti basis: auto, ptm, lptm or hsh");
  sub->add_option("--quality", o->quality, "JPEG quality of web planes 1..100 (default: chosen by --max-loss)");
  sub->add_option("--max-loss", o->max_loss, "largest export loss in dB PSNR (default 0.5): size against loss");
  sub->add_option("--clip", o->clip, "quantile of each plane clipped by its scale/bias (default 0)");
  sub->add_option("--tiles", o->tiles, "web planes as: none or deepzoom (libvips pyramids)");
  sub->add_option("--dataset", o->dataset, "also measure the loss against this data set's images");
  sub->add_option("--write-projection", o->projection,
                  "web/ptm/rti: also write the float display material (before 8-bit quantisation) to this .exr");
  sub->add_option("--threads", o->threads, "worker threads (0 = all cores)");
  sub->add_flag("--json", o->json, "print the export report as JSON");
  sub->callback([o] { RunExport(*o); });
}

}  // namespace photorig::cli
