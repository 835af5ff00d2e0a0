#include "cli/commands.h"

namespace photorig::cli {

void RegisterDemo(CLI::App& app) { RegisterNotBuilt(app, "demo", "run the whole pipeline on the bundled rig", "issue 9"); }

}  // namespace photorig::cli
