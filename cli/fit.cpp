#include "cli/commands.h"

namespace photorig::cli {

void RegisterFit(CLI::App& app) { RegisterNotBuilt(app, "fit", "fit a relightable material to a multi-light image set", "issue 3"); }

}  // namespace photorig::cli
