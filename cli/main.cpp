// photorig: one command for the whole suite. Each subcommand lives in cli/<name>.cpp; this file
// builds the command tree and gives it git-style manners: options of a parent command also
// after its subcommand (`photorig capture status --socket S`), `photorig help [COMMAND...]`,
// "unknown command 'bogus'" with the list of commands, and the help when no command is given.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cstdio>
#include <cstring>
#include <functional>
#include <iostream>

#include "cli/commands.h"
#include "core/error.h"

namespace photorig::cli {
namespace {

// Every subcommand lets the options it does not know fall through to its parents.
void FallThrough(CLI::App* app) {
  for (CLI::App* sub : app->get_subcommands({})) {
    sub->fallthrough();
    FallThrough(sub);
  }
}

std::string CommandList(const CLI::App& app) {
  std::string s;
  for (const CLI::App* sub : app.get_subcommands({})) {
    if (sub->get_name() == "help" || sub->get_group().empty()) continue;
    char line[160];
    std::snprintf(line, sizeof line, "  %-10s %s\n", sub->get_name().c_str(), sub->get_description().c_str());
    s += line;
  }
  return s;
}

// "photorig bogus": the first word that is not an option names no command.
bool UnknownCommand(const CLI::App& app, int argc, char** argv, std::string* word) {
  if (argc < 2 || argv[1][0] == '-') return false;
  *word = argv[1];
  try {
    app.get_subcommand(*word);
    return false;
  } catch (const CLI::OptionNotFound&) {
    return true;
  }
}

}  // namespace

void RegisterHelp(CLI::App& app) {
  auto words = std::make_shared<std::vector<std::string>>();
  CLI::App* sub = app.add_subcommand("help", "show the help of photorig or of a command: photorig help [COMMAND...]");
  sub->add_option("command", *words, "command (and subcommand) to describe");
  sub->callback([&app, words] {
    CLI::App* target = &app;
    for (const auto& w : *words) {
      try {
        target = target->get_subcommand(w);
      } catch (const CLI::OptionNotFound&) {
        std::cerr << "photorig help: unknown command '" << w << "'; the commands are:\n" << CommandList(*target);
        throw CLI::RuntimeError(kExitBadInput);
      }
    }
    std::cout << target->help();
  });
}

// `photorig completion bash`: a bash completion script written from the command tree, so it
// never falls behind the commands (the build installs its output; hidden from the help).
void CompletionCases(const CLI::App& app, const std::string& path, std::string* cases, std::string* paths) {
  std::string words;
  for (const CLI::App* sub : app.get_subcommands({}))
    if (!sub->get_group().empty()) words += sub->get_name() + " ";
  for (const CLI::Option* o : app.get_options()) {
    for (const std::string& n : o->get_lnames()) words += "--" + n + " ";
    for (const std::string& n : o->get_snames()) words += "-" + n + " ";
  }
  *cases += "    '" + path + "') words='" + words + "' ;;\n";
  if (!path.empty()) *paths += path + "|";
  for (const CLI::App* sub : app.get_subcommands({}))
    if (!sub->get_group().empty())
      CompletionCases(*sub, path.empty() ? sub->get_name() : path + " " + sub->get_name(), cases, paths);
}

void RegisterCompletion(CLI::App& app) {
  auto shell = std::make_shared<std::string>("bash");
  CLI::App* sub = app.add_subcommand("completion", "print a shell completion script (bash)");
  sub->group("");  // hidden
  sub->add_option("shell", *shell, "bash")->check(CLI::IsMember({"bash"}));
  sub->callback([&app, shell] {  // `shell` must outlive the parse: the option writes into it
    std::string cases, paths = "|";
    CompletionCases(app, "", &cases, &paths);
    std::cout << "# bash completion for photorig, written by `photorig completion bash` from its command tree.\n"
                 "_photorig() {\n"
                 "  local cur=${COMP_WORDS[COMP_CWORD]} path='' cand i words\n"
                 "  local paths='"
              << paths
              << "'\n"
                 "  for ((i = 1; i < COMP_CWORD; i++)); do\n"
                 "    [[ ${COMP_WORDS[i]} == -* ]] && continue\n"
                 "    cand=\"${path:+$path }${COMP_WORDS[i]}\"\n"
                 "    [[ $paths == *\"|$cand|\"* ]] && path=$cand\n"
                 "  done\n"
                 "  case \"$path\" in\n"
              << cases
              << "    *) words='' ;;\n"
                 "  esac\n"
                 "  COMPREPLY=($(compgen -W \"$words\" -- \"$cur\"))\n"
                 "  [[ ${#COMPREPLY[@]} -eq 0 ]] && COMPREPLY=($(compgen -f -- \"$cur\"))\n"
                 "  return 0\n"
                 "}\n"
                 "complete -F _photorig photorig\n";
  });
}

std::vector<std::string>& MutableCommandLine() {
  static std::vector<std::string> args;
  return args;
}

void SetCommandLine(int argc, char** argv) { MutableCommandLine().assign(argv + std::min(argc, 1), argv + argc); }
const std::vector<std::string>& CommandLine() { return MutableCommandLine(); }

}  // namespace photorig::cli

int main(int argc, char** argv) {
  using namespace photorig::cli;
  SetCommandLine(argc, argv);
  CLI::App app{"photorig: capture, calibrate, fit and relight materials with a homemade photometric rig"};
  app.set_version_flag("--version", "photorig 0.1.0");
  app.footer("Run `photorig help COMMAND` (or `photorig COMMAND --help`) for a command's options; docs/guide.md.");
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
  RegisterHelp(app);
  RegisterCompletion(app);
  FallThrough(&app);
  // `photorig help fit`: walked here, before CLI11 would take "fit" for the fit command itself.
  if (argc >= 2 && std::strcmp(argv[1], "help") == 0) {
    CLI::App* target = &app;
    for (int i = 2; i < argc; ++i) {
      try {
        target = target->get_subcommand(argv[i]);
      } catch (const CLI::OptionNotFound&) {
        std::cerr << "photorig help: unknown command '" << argv[i] << "'; the commands are:\n" << CommandList(*target);
        return kExitBadInput;
      }
    }
    std::cout << target->help();
    return kExitOk;
  }
  std::string word;
  if (UnknownCommand(app, argc, argv, &word)) {
    std::cerr << "photorig: unknown command '" << word << "'; the commands are:\n"
              << CommandList(app) << "See `photorig help`.\n";
    return kExitBadInput;
  }
  try {
    app.parse(argc, argv);
    if (app.get_subcommands().empty()) {  // no command: the help, as git does
      std::cout << app.help();
      return argc > 1 ? kExitBadInput : kExitOk;
    }
  } catch (const CLI::RuntimeError& e) {
    return e.get_exit_code();  // a subcommand's own exit code (kExitFailure)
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
