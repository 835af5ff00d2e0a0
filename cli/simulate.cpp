#include "cli/commands.h"

namespace photorig::cli {

void RegisterSimulate(CLI::App& app) { RegisterNotBuilt(app, "simulate", "simulate a capture of a rig with known ground truth", "issue 4"); }

}  // namespace photorig::cli
