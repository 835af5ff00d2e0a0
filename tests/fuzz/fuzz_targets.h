#pragma once
#include <unistd.h>

#include <string_view>

namespace photorig::fuzz {
int FuzzLp(std::string_view text);
int FuzzCaptureJson(std::string_view text);
int FuzzCalibrationJson(std::string_view text);
int FuzzVectorLines(std::string_view text);
int FuzzRigYaml(std::string_view text);
}  // namespace photorig::fuzz
