#include "cli/commands.h"

namespace photorig::cli {

void RegisterLeds(CLI::App& app) { RegisterNotBuilt(app, "leds", "switch LEDs for operators", "issue 6"); }

}  // namespace photorig::cli
