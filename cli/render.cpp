// photorig render MATERIAL --light x,y,z [--view x,y,z] -o OUT.png|exr: the CPU reconstruction
// (fit::Reconstructor, the code the metrics use) for any light.
#include <iostream>

#include "cli/commands.h"
#include "cli/validators.h"
#include "cli/vector_option.h"
#include "core/error.h"
#include "core/image_io.h"
#include "core/material.h"
#include "fit/export/export.h"
#include "fit/models.h"

namespace photorig::cli {
namespace {

struct RenderCliOptions {
  std::string material;
  std::string light;
  std::string view;
  std::string output;
  double exposure = 1.0;
};

Eigen::Vector3f ToVector(const std::string& text, const char* option) {
  const std::array<float, 3> v = ParseDirection(text, option);
  return Eigen::Vector3f(v[0], v[1], v[2]).normalized();
}

void RunRender(const RenderCliOptions& o) {
  CheckOutputs({{"-o", o.output}}, {o.material});
  const core::Material material = fit::exporter::OpenAnyMaterial(o.material);
  const fit::Reconstructor recon(material);
  const Eigen::Vector3f light = ToVector(o.light, "--light");
  std::optional<Eigen::Vector3f> view;
  if (!o.view.empty()) view = ToVector(o.view, "--view");
  core::Image image = recon.Render(light, view);
  if (o.exposure != 1.0)
    for (std::size_t i = 0; i < image.size(); ++i) image.data()[i] *= float(o.exposure);
  const std::string ext = std::filesystem::path(o.output).extension().string();
  core::WriteOptions wo;
  if (ext == ".exr") {
    wo.bits = 32;
  } else {
    wo.bits = 8;  // PNG/JPEG: clamped to [0,1], sRGB-encoded
    wo.encode = core::WriteOptions::Encode::kSrgb;
  }
  core::WriteImage(o.output, image.view(), wo);
  std::cout << "rendered " << material.model << " " << image.width() << "x" << image.height() << " for L = ("
            << light.x() << ", " << light.y() << ", " << light.z() << ") -> " << o.output << "\n";
}

}  // namespace

void RegisterRender(CLI::App& app) {
  auto o = std::make_shared<RenderCliOptions>();
  CLI::App* sub = app.add_subcommand("render", "render a material for any light on the CPU (equation 5)");
  sub->add_option("material", o->material, "material (.exr, a web export folder or relight output, .ptm, .rti)")
      ->required();
  AddDirectionOption(sub, "--light", &o->light, "light direction, toward the light")->required();
  AddDirectionOption(sub, "--view", &o->view, "view direction (default: the material's)");
  sub->add_option("-o,--output", o->output, "output image: .png (8-bit sRGB, clamped) or .exr (float, linear)")
      ->required();
  sub->add_option("--exposure", o->exposure, "multiply the radiance by this before writing")->check(Positive(1e6));
  sub->callback([o] { RunRender(*o); });
}

}  // namespace photorig::cli
