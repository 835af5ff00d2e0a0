// photorig: one command for the whole suite. Each subcommand lives in cli/<name>.cpp.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <iostream>

#include "cli/commands.h"
#include "core/error.h"

namespace photorig::cli {

void RegisterExport(CLI::App& app);  // cli/export.cpp

void RegisterNotBuilt(CLI::App& app, const std::string& name, const std::string& description,
                      const std::string& issue) {
  CLI::App* sub = app.add_subcommand(name, description + " [not built yet]");
  sub->allow_extras();
  sub->callback([name, issue] {
    std::fprintf(stderr, "photorig %s: not built yet in this version (planned: %s)\n", name.c_str(), issue.c_str());
    throw CLI::RuntimeError(kExitNotBuilt);
  });
}

}  // namespace photorig::cli

int main(int argc, char** argv) {
  using namespace photorig::cli;
  CLI::App app{"photorig: capture, calibrate, fit and relight materials with a homemade photometric rig"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "photorig 0.1.0");
  RegisterInfo(app);
  RegisterSimulate(app);
  RegisterCalibrate(app);
  RegisterCapture(app);
  RegisterLeds(app);
  RegisterFit(app);
  RegisterEval(app);
  RegisterRender(app);
  RegisterExport(app);
  RegisterBench(app);
  RegisterView(app);
  RegisterDemo(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);
    return rc == 0 ? 0 : (e.get_exit_code() == kExitNotBuilt ? kExitNotBuilt : (rc == 0 ? 0 : kExitBadInput));
  } catch (const photorig::core::InputError& e) {
    std::cerr << "photorig: error: " << e.what() << "\n";
    return kExitBadInput;
  } catch (const photorig::core::SystemError& e) {
    std::cerr << "photorig: error: " << e.what() << "\n";
    return kExitFailure;
  } catch (const std::exception& e) {
    std::cerr << "photorig: error: " << e.what() << "\n";
    return kExitFailure;
  }
  return kExitOk;
}
