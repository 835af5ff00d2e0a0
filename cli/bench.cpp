#include "cli/commands.h"

namespace photorig::cli {

void RegisterBench(CLI::App& app) { RegisterNotBuilt(app, "bench", "measure speed against accuracy", "issue 3"); }

}  // namespace photorig::cli
