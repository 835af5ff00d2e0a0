#include "cli/commands.h"

namespace photorig::cli {

void RegisterView(CLI::App& app) { RegisterNotBuilt(app, "view", "relight a material in real time", "issue 7"); }

}  // namespace photorig::cli
