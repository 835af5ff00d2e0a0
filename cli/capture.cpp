#include "cli/commands.h"

namespace photorig::cli {

void RegisterCapture(CLI::App& app) { RegisterNotBuilt(app, "capture", "capture through the photorigd daemon", "issue 6"); }

}  // namespace photorig::cli
