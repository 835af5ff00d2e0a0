#include "fit/fit_report.h"

#include <sstream>

#include "core/error.h"

namespace photorig::fit {

namespace {

constexpr const char* kFitReportFormat = "photorig.fit-report/1";

nlohmann::json PerLight(const std::vector<ErrorStats>& stats) {
  nlohmann::json per = nlohmann::json::array();
  for (const auto& s : stats) per.push_back(s.ToJson());
  return per;
}

}  // namespace

nlohmann::json DecodeChoice::ToJson() const {
  nlohmann::json j;
  j["chosen"] = linear ? "linear" : "srgb";
  j["why"] = why;
  j["metric"] = "rmse_code8";
  j["other_selection"] = other_selection;
  j["candidates"] = nlohmann::json::array();
  for (const Candidate& c : candidates)
    j["candidates"].push_back({{"decode", c.decode},
                               {"model", c.model},
                               {"cv_error", c.cv_error},
                               {"cv_se", c.cv_se},
                               {"held_out_rmse_code8", c.held_out_rmse_code8}});
  return j;
}

nlohmann::json FitSummary::Selection::ToJson() const {
  nlohmann::json j = table;
  j["brief"] = brief;
  if (!note.empty()) j["note"] = note;
  return j;
}

std::string FitSummary::BriefReport() const {
  if (!run) return "fit: not run";
  std::ostringstream s;
  s << "fit " << model << ": fitted lights rel MSE " << 100.0 * fit.RelMse() << "% (PSNR " << fit.Psnr() << " dB, RMSE "
    << fit.Rmse8() << " sRGB8)";
  if (held_out.samples > 0)
    s << "; held-out rel MSE " << 100.0 * held_out.RelMse() << "% (PSNR " << held_out.Psnr() << " dB, RMSE "
      << held_out.Rmse8() << ")";
  if (loo.samples > 0) s << "; leave-one-out rel MSE " << 100.0 * loo.RelMse() << "%";
  s << "; " << seconds << " s";
  return s.str();
}

nlohmann::json FitSummary::ToJson() const {
  nlohmann::json r;
  r["format"] = kFitReportFormat;
  r["dataset"] = {{"path", dataset.path},   {"format", dataset.format}, {"lights", dataset.lights},
                  {"width", dataset.width}, {"height", dataset.height}, {"transfer", dataset.transfer}};
  r["model"] = model;
  r["quality"] = quality;
  r["lights"] = {{"fit", lights.fit},
                 {"held_out", lights.held_out},
                 {"holdout", lights.holdout},
                 {"light_stride", lights.light_stride}};
  r["warnings"] = warnings;
  r["geometry"] = {{"light_model", geometry.light_model},
                   {"light_model_note", geometry.light_model_note},
                   {"per_pixel_view", geometry.per_pixel_view},
                   {"mask_pixels", geometry.mask_pixels}};
  if (normals) {
    const NormalsSummary& ns = normals->used;
    r["normals"] = {{"requested", normals->requested},
                    {"used", ns.mode},
                    {"reason", ns.reason},
                    {"ps_mean_spread_deg", ns.mean_spread_deg},
                    {"flat_residual", ns.flat_residual},
                    {"ps_residual", ns.ps_residual},
                    {"failed_pixels", ns.failed_pixels}};
  }
  if (selection) r["selection"] = selection->ToJson();
  if (lobe) {
    r["lobe"] = lobe->ToJson();
    if (lobe_reduce > 0) r["lobe"]["reduce"] = lobe_reduce;
  }
  if (linear) {
    const LinearFitSummary& l = linear->fit;
    r["linear"] = {{"pixels", l.pixels},
                   {"samples", l.samples},
                   {"weighted_samples", l.weighted_samples},
                   {"no_data_pixels", l.no_data_pixels},
                   {"ill_conditioned_pixels", l.ill_conditioned_pixels},
                   {"cond_log10_mean", l.cond_log10_mean},
                   {"cond_log10_max", l.cond_log10_max},
                   {"lambda", linear->lambda}};
  }
  if (extended) r["extended"] = extended->ToJson();
  if (bytes_per_pixel > 0) r["bytes_per_pixel"] = bytes_per_pixel;
  if (!blend_parts.empty()) r["blend"] = {{"parts", core::BlendPartsJson(blend_parts)}};
  if (metrics) {
    r["metrics"] = MetricsJson(metrics->fit, metrics->held_out);
    r["metrics"]["fit_pixel_stride"] = metrics->fit_pixel_stride;
    r["metrics"]["rmse_metric"] = metrics->file_codes ? "rmse_code8" : "rmse_srgb8";
    if (metrics->held_out_pixel_stride) r["metrics"]["held_out_pixel_stride"] = *metrics->held_out_pixel_stride;
    if (metrics->loo) r["metrics"]["loo"] = {{"overall", loo.ToJson()}, {"per_light", PerLight(*metrics->loo)}};
  }
  if (streaming) {
    const Streaming& s = *streaming;
    r["streaming"] = {{"band_rows", s.band_rows},
                      {"bands_fitted", s.bands_fitted},
                      {"reduce", s.reduce},
                      {"reduce_jpeg_dct_images", s.reduce_jpeg_dct_images},
                      {"residual_tile_rows", s.residual_tile_rows},
                      {"compression", s.compression},
                      {"preview_step", s.preview_step},
                      {"in_memory_bytes_estimate", s.in_memory_bytes_estimate},
                      {"streaming_bytes_estimate", s.streaming_bytes_estimate},
                      {"lobe_means_max_rel_diff", s.lobe_means_max_rel_diff}};
    if (!s.reason.empty()) r["streaming"]["reason"] = s.reason;
  }
  if (tiles) {
    nlohmann::json per = nlohmann::json::array();
    for (const Tiles::Tile& t : tiles->tiles)
      per.push_back({{"bands", t.bands}, {"rows", t.rows}, {"seconds", t.seconds}});
    r["tiles"] = {{"count", tiles->tiles.size()},
                  {"globals_seconds", tiles->globals_seconds},
                  {"tiles", per},
                  {"merge_seconds", tiles->merge_seconds},
                  {"task_seconds", tiles->task_seconds}};
  }
  if (decode_choice) r["decode_choice"] = decode_choice->ToJson();
  r["timings_s"] = timings_s;
  if (!material.empty()) r["material"] = material;
  if (material_encoding) r["material_encoding"] = *material_encoding;
  if (working_space) r["working_space"] = *working_space;
  if (stack_bytes) r["stack_bytes"] = *stack_bytes;
  if (memory_plan) r["memory_plan"] = *memory_plan;
  return r;
}

FitSummary FitSummary::FromJson(const nlohmann::json& j, const std::filesystem::path& source) {
  FitSummary s;
  try {
    if (j.at("format") != kFitReportFormat)
      core::ThrowInput(source, 0, std::string("report: expected format ") + kFitReportFormat);
    const nlohmann::json& d = j.at("dataset");
    s.dataset = {
        d.at("path").get<std::string>(), d.at("format").get<std::string>(), d.at("transfer").get<std::string>(),
        d.at("lights").get<int>(),       d.at("width").get<int>(),          d.at("height").get<int>()};
    s.model = j.at("model").get<std::string>();
    s.quality = j.at("quality").get<std::string>();
    const nlohmann::json& l = j.at("lights");
    s.lights = {l.at("fit").get<std::vector<int>>(), l.at("held_out").get<std::vector<int>>(),
                l.at("holdout").get<int>(), l.at("light_stride").get<int>()};
    s.warnings = j.at("warnings").get<std::vector<std::string>>();
    const nlohmann::json& g = j.at("geometry");
    s.geometry = {g.at("light_model").get<std::string>(), g.at("light_model_note").get<std::string>(),
                  g.at("per_pixel_view").get<bool>(), g.at("mask_pixels").get<int64_t>()};
    if (j.contains("selection")) {
      Selection sel;
      sel.table = j.at("selection");
      sel.brief = sel.table.at("brief").get<std::string>();
      sel.note = sel.table.value("note", std::string());
      sel.table.erase("brief");
      sel.table.erase("note");
      s.selection = std::move(sel);
    }
    if (j.contains("lobe")) {
      s.lobe = LobeFitSummary::FromJson(j.at("lobe"), source.string());
      s.lobe_reduce = j.at("lobe").value("reduce", 0);
    }
    s.timings_s = j.at("timings_s").get<std::map<std::string, double>>();
  } catch (const nlohmann::json::exception& e) {
    core::ThrowInput(source, 0, std::string("report: ") + e.what());
  }
  return s;
}

}  // namespace photorig::fit
