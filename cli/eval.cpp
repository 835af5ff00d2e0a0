#include "cli/commands.h"

namespace photorig::cli {

void RegisterEval(CLI::App& app) { RegisterNotBuilt(app, "eval", "score a saved material on a data set", "issue 3"); }

}  // namespace photorig::cli
