// photorig: one command for the whole suite. Each subcommand lives in cli/<name>.cpp.
#include <CLI/CLI.hpp>
#include <iostream>

#include "cli/commands.h"
#include "core/error.h"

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
  RegisterBatch(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::RuntimeError& e) {
    return e.get_exit_code();  // a subcommand's own exit code (kExitFailure, kExitNotBuilt)
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? kExitOk : kExitBadInput;  // --help, --version: 0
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
