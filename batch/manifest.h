#pragma once
// The batch manifest (docs/formats.md "Batch manifest"): a YAML or JSON file listing capture sets
// or image folders and, per entry or as defaults, the steps to run on each (calibrate, fit,
// export) with their options. Read strictly: an unknown key, a missing input, two entries with
// one output folder or a step an entry cannot run is an InputError naming the entry and the key,
// before anything runs or is submitted.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace photorig::batch {

inline constexpr std::string_view kManifestFormat = "photorig.batch/1";

// The steps, in the order they run.
enum class Step { kCalibrate, kFit, kExport };
inline constexpr Step kAllSteps[] = {Step::kCalibrate, Step::kFit, Step::kExport};
std::string_view StepName(Step step);  // "calibrate", "fit", "export"
std::optional<Step> ParseStep(std::string_view name);

struct Entry {
  int index = 0;                                  // position in the manifest: the Slurm array task index
  std::string name;                               // its folder under the batch output; unique
  std::filesystem::path input;                    // capture set or image folder (absolute)
  std::vector<Step> steps;                        // in pipeline order, no repeats
  std::map<Step, std::vector<std::string>> args;  // per step: the command's extra options
  // Digest of what the entry runs (input, steps, options): a done record counts only for the
  // same key, so an edited entry runs again.
  std::string key;

  bool Has(Step step) const;
};

struct Manifest {
  std::filesystem::path path;    // the manifest file (absolute)
  std::filesystem::path output;  // batch root: one folder per entry, the report, slurm/
  std::vector<Entry> entries;

  std::filesystem::path EntryFolder(const Entry& entry) const { return output / entry.name; }
};

// Says whether `option` (a long name without the dashes) is an option of `step`'s command:
// empty when it is, else what is wrong (the text goes into the InputError).
using OptionCheck = std::function<std::string(Step step, const std::string& option)>;

// Reads and checks a manifest; paths in it are relative to its folder.
Manifest ReadManifest(const std::filesystem::path& path, const OptionCheck& check);
Manifest ParseManifest(const std::string& text, const std::filesystem::path& path, const OptionCheck& check);

}  // namespace photorig::batch
