#pragma once
// One registration function per subcommand, each in its own cli/<name>.cpp. argv is parsed
// here only: each file turns options into the module's Options struct and calls the module.

#include <CLI/CLI.hpp>
#include <string>
#include <vector>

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
void RegisterExport(CLI::App& app);
void RegisterBatch(CLI::App& app);
// `photorig help [COMMAND...]` (cli/main.cpp); register last, after every command.
void RegisterHelp(CLI::App& app);

// The process's arguments (argv[1..]), kept by main() before parsing: `fit --tiles N --slurm`
// gives its stages' jobs the same command line.
void SetCommandLine(int argc, char** argv);
const std::vector<std::string>& CommandLine();

// Exit codes shared by every subcommand.
inline constexpr int kExitOk = 0;
inline constexpr int kExitFailure = 1;   // the work failed (device, OS)
inline constexpr int kExitBadInput = 2;  // bad input: file, option, config

}  // namespace photorig::cli
