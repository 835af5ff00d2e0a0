#include "cli/commands.h"

namespace photorig::cli {

void RegisterRender(CLI::App& app) { RegisterNotBuilt(app, "render", "render a material under any light on the CPU", "issue 3"); }

}  // namespace photorig::cli
