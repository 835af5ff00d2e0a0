#pragma once
// JSON snapshot of a rig description (stored in capture.json's "rig" and in truth.json).

#include <nlohmann/json.hpp>

#include "rig-config/rig.h"

namespace photorig::rigconfig {

// Every field of the rig with the same key names as the YAML schema, plus
// "format": "photorig.rig/1". Finite values only.
nlohmann::json ToJson(const Rig& rig);

}  // namespace photorig::rigconfig
