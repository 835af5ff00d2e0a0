#pragma once
// One registration function per subcommand, each in its own cli/<name>.cpp. argv is parsed
// here only: each file turns options into the module's Options struct and calls the module.

#include <CLI/CLI.hpp>

namespace photorig::cli {

void RegisterInfo(CLI::App& app);
void RegisterFit(CLI::App& app);
void RegisterEval(CLI::App& app);
void RegisterRender(CLI::App& app);
void RegisterBench(CLI::App& app);
void RegisterSimulate(CLI::App& app);
void RegisterCalibrate(CLI::App& app);
void RegisterCapture(CLI::App& app);
void RegisterLeds(CLI::App& app);
void RegisterView(CLI::App& app);
void RegisterDemo(CLI::App& app);

// Exit codes shared by every subcommand.
inline constexpr int kExitOk = 0;
inline constexpr int kExitFailure = 1;   // the work failed (device, OS)
inline constexpr int kExitBadInput = 2;  // bad input: file, option, config
inline constexpr int kExitNotBuilt = 3;  // the subcommand exists in the plan but not in this build

// Registers a subcommand that says it is not built yet and exits kExitNotBuilt.
void RegisterNotBuilt(CLI::App& app, const std::string& name, const std::string& description, const std::string& issue);

}  // namespace photorig::cli
