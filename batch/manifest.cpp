#include "batch/manifest.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cstdio>
#include <set>

#include "core/error.h"
#include "core/fs.h"

namespace photorig::batch {
namespace fs = std::filesystem;

std::string_view StepName(Step step) {
  switch (step) {
    case Step::kCalibrate:
      return "calibrate";
    case Step::kFit:
      return "fit";
    case Step::kExport:
      return "export";
  }
  return "?";
}

std::optional<Step> ParseStep(std::string_view name) {
  for (Step s : kAllSteps)
    if (StepName(s) == name) return s;
  return std::nullopt;
}

bool Entry::Has(Step step) const { return std::find(steps.begin(), steps.end(), step) != steps.end(); }

namespace {

// Options the batch sets itself: a manifest may not name them.
const std::set<std::string> kReserved = {"o", "output", "report", "html", "calibration"};

class Reader {
 public:
  Reader(fs::path path, const OptionCheck& check) : path_(std::move(path)), check_(check) {}

  [[noreturn]] void Fail(const YAML::Node& at, const std::string& where, const std::string& message) const {
    const YAML::Mark mark = at.Mark();
    const int line = mark.line >= 0 ? mark.line + 1 : 0;
    const int column = mark.column >= 0 ? mark.column + 1 : 0;
    throw core::InputError({path_.string(), line, column, where}, message);
  }

  std::string Scalar(const YAML::Node& node, const std::string& where) const {
    if (!node.IsScalar()) Fail(node, where, "expected a string");
    return node.Scalar();
  }

  void CheckKeys(const YAML::Node& map, const std::string& where, const std::set<std::string>& known) const {
    if (!map.IsMap()) Fail(map, where, "expected a mapping");
    for (const auto& kv : map) {
      const std::string key = kv.first.Scalar();
      if (!known.count(key)) {
        std::string list;
        for (const auto& k : known) list += (list.empty() ? "" : ", ") + k;
        Fail(kv.first, where.empty() ? key : where + "." + key,
             "unknown key '" + key + "' (expected one of: " + list + ")");
      }
    }
  }

  std::vector<Step> Steps(const YAML::Node& node, const std::string& where) const {
    if (!node.IsSequence() || node.size() == 0)
      Fail(node, where, "expected a non-empty list of steps (calibrate, fit, export)");
    std::vector<Step> steps;
    for (std::size_t i = 0; i < node.size(); ++i) {
      const std::string name = Scalar(node[i], where);
      const auto step = ParseStep(name);
      if (!step) Fail(node[i], where, "unknown step '" + name + "' (expected calibrate, fit or export)");
      if (std::find(steps.begin(), steps.end(), *step) != steps.end())
        Fail(node[i], where, "step '" + name + "' twice");
      steps.push_back(*step);
    }
    std::sort(steps.begin(), steps.end());
    return steps;
  }

  // A step's option mapping, checked key by key, into `merged` (a later mapping's key replaces
  // an earlier one's: an entry's options override the defaults').
  using Options = std::map<std::string, std::pair<YAML::Node, YAML::Node>>;  // key -> (key, value)
  void Collect(Step step, const YAML::Node& map, const std::string& where, Options* merged) const {
    if (!map.IsMap()) Fail(map, where, "expected a mapping of " + std::string(StepName(step)) + " options");
    for (const auto& kv : map) {
      const std::string key = kv.first.Scalar();
      const std::string at = where + "." + key;
      if (kReserved.count(key))
        Fail(kv.first, at, "'" + key + "' is set by the batch (each entry writes into its own folder)");
      const std::string why = check_(step, key);
      if (!why.empty()) Fail(kv.first, at, why);
      auto check_value = [&](const YAML::Node& v) {
        if (!v.IsScalar()) Fail(v, at, "expected a string, number or boolean");
      };
      if (kv.second.IsSequence()) {
        for (const auto& v : kv.second) check_value(v);
      } else {
        check_value(kv.second);
      }
      (*merged)[key] = {kv.first, kv.second};
    }
  }

  // `--key value` pairs in key order: a scalar once, a list once per element, true as a bare
  // flag, false left out.
  static std::vector<std::string> Flatten(const Options& options) {
    std::vector<std::string> argv;
    for (const auto& [key, nodes] : options) {
      const std::string flag = (key.size() == 1 ? "-" : "--") + key;
      auto add = [&](const YAML::Node& v) {
        const std::string s = v.Scalar();
        if (s == "true") {
          argv.push_back(flag);
        } else if (s != "false") {
          argv.push_back(flag);
          argv.push_back(s);
        }
      };
      if (nodes.second.IsSequence()) {
        for (const auto& v : nodes.second) add(v);
      } else {
        add(nodes.second);
      }
    }
    return argv;
  }

 private:
  fs::path path_;
  const OptionCheck& check_;
};

// FNV-1a, 64 bits, as 16 hex digits: stable across builds and machines.
std::string Digest(const std::string& text) {
  uint64_t h = 1469598103934665603ull;
  for (unsigned char c : text) {
    h ^= c;
    h *= 1099511628211ull;
  }
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

bool ValidName(const std::string& name) {
  if (name.empty() || name == "." || name == ".." || name[0] == '.' || name == "slurm") return false;
  return std::all_of(name.begin(), name.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.' || c == '+';
  });
}

}  // namespace

Manifest ParseManifest(const std::string& text, const fs::path& path, const OptionCheck& check) {
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throw core::InputError({path.string(), e.mark.line + 1, e.mark.column + 1, ""}, "not YAML or JSON: " + e.msg);
  }
  Reader r(path, check);
  if (!root.IsMap()) r.Fail(root, "", "expected a mapping with format, output, defaults and entries");
  r.CheckKeys(root, "", {"format", "output", "defaults", "entries"});
  if (!root["format"] || r.Scalar(root["format"], "format") != kManifestFormat)
    r.Fail(root, "format", "expected format: " + std::string(kManifestFormat));
  const fs::path base = fs::absolute(path).parent_path();
  Manifest m;
  m.path = fs::absolute(path);
  m.output = root["output"] ? (base / r.Scalar(root["output"], "output")).lexically_normal() : base / "batch-output";

  std::vector<Step> default_steps = {Step::kFit};
  std::map<Step, YAML::Node> default_options;
  if (const YAML::Node d = root["defaults"]) {
    r.CheckKeys(d, "defaults", {"steps", "calibrate", "fit", "export"});
    if (d["steps"]) default_steps = r.Steps(d["steps"], "defaults.steps");
    for (Step s : kAllSteps)
      if (d[std::string(StepName(s))]) default_options[s] = d[std::string(StepName(s))];
  }

  const YAML::Node entries = root["entries"];
  if (!entries || !entries.IsSequence() || entries.size() == 0)
    r.Fail(entries ? entries : root, "entries", "expected a non-empty list of entries");
  std::map<std::string, int> names;
  for (std::size_t i = 0; i < entries.size(); ++i) {
    const YAML::Node e = entries[i];
    const std::string where = "entries[" + std::to_string(i) + "]";
    if (e.IsScalar()) {
      // Shorthand: an entry that is only its input.
    } else {
      r.CheckKeys(e, where, {"name", "input", "steps", "calibrate", "fit", "export"});
      if (!e["input"]) r.Fail(e, where + ".input", "an entry needs an input (capture set or image folder)");
    }
    const YAML::Node input_node = e.IsScalar() ? e : e["input"];
    Entry entry;
    entry.index = int(i);
    entry.input = (base / r.Scalar(input_node, where + ".input")).lexically_normal();
    std::error_code ec;
    if (!fs::is_directory(entry.input, ec))
      r.Fail(input_node, where + ".input",
             "'" + entry.input.string() + "' is not a folder (expected a capture set or image folder)");
    const std::string default_name = entry.input.filename().string();
    entry.name = (!e.IsScalar() && e["name"]) ? r.Scalar(e["name"], where + ".name") : default_name;
    if (!ValidName(entry.name))
      r.Fail(
          e.IsScalar() ? e : (e["name"] ? e["name"] : e), where + ".name",
          "'" + entry.name + "' is not a folder name (letters, digits, - _ . +; not starting with '.', not 'slurm')");
    if (const auto it = names.find(entry.name); it != names.end())
      r.Fail(e, where + ".name",
             "output folder '" + entry.name + "' is also that of entries[" + std::to_string(it->second) +
                 "] (give one of them a name)");
    names[entry.name] = int(i);
    entry.steps = (!e.IsScalar() && e["steps"]) ? r.Steps(e["steps"], where + ".steps") : default_steps;
    for (Step s : entry.steps) {
      const std::string step = std::string(StepName(s));
      Reader::Options merged;
      if (default_options.count(s)) r.Collect(s, default_options[s], "defaults." + step, &merged);
      if (!e.IsScalar() && e[step]) r.Collect(s, e[step], where + "." + step, &merged);
      entry.args[s] = Reader::Flatten(merged);
    }
    if (!e.IsScalar())
      for (Step s : kAllSteps)
        if (e[std::string(StepName(s))] && !entry.Has(s))
          r.Fail(e[std::string(StepName(s))], where + "." + std::string(StepName(s)),
                 "options for step '" + std::string(StepName(s)) + "', which this entry does not run");
    // What each step needs.
    if (entry.Has(Step::kCalibrate) && !fs::exists(entry.input / "capture.json", ec))
      r.Fail(input_node, where + ".steps",
             "step calibrate needs a capture set (capture.json) in '" + entry.input.string() + "'");
    if (entry.Has(Step::kExport) && !entry.Has(Step::kFit))
      r.Fail(e, where + ".steps", "step export needs step fit (it exports the entry's material)");
    std::string canon = entry.input.string();
    for (Step s : entry.steps) {
      canon += "\n" + std::string(StepName(s));
      for (const auto& a : entry.args[s]) canon += "\t" + a;
    }
    entry.key = Digest(canon);
    m.entries.push_back(std::move(entry));
  }
  return m;
}

Manifest ReadManifest(const fs::path& path, const OptionCheck& check) {
  return ParseManifest(core::ReadFile(path), path, check);
}

}  // namespace photorig::batch
