#include "cli/commands.h"

namespace photorig::cli {

void RegisterCalibrate(CLI::App& app) { RegisterNotBuilt(app, "calibrate", "calibrate camera and lights", "issue 5"); }

}  // namespace photorig::cli
