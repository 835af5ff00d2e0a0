#include "core/json_util.h"

#include <cmath>

#include "core/error.h"

namespace photorig::core {

nlohmann::json JsonReader::Parse(const std::string& text, const std::filesystem::path& file) {
  try {
    return nlohmann::json::parse(text);
  } catch (const nlohmann::json::parse_error& e) {
    // Byte offset → line and column.
    int line = 1, column = 1;
    for (std::size_t i = 0; i + 1 < e.byte && i < text.size(); ++i) {
      if (text[i] == '\n') {
        ++line;
        column = 1;
      } else {
        ++column;
      }
    }
    throw InputError(InputLocation{file.string(), line, column, ""}, std::string("invalid JSON: ") + e.what());
  } catch (const nlohmann::json::exception& e) {
    // e.g. out_of_range for a number literal too large for a double.
    throw InputError(InputLocation{file.string(), 0, 0, ""}, std::string("invalid JSON: ") + e.what());
  }
}

void JsonReader::Fail(const std::string& expected) const {
  std::string found = j_.is_null() ? "null" : j_.dump();
  if (found.size() > 60) found = found.substr(0, 57) + "...";
  throw InputError(InputLocation{file_.string(), 0, 0, pointer_.empty() ? "/" : pointer_},
                   "expected " + expected + ", found " + found);
}

JsonReader JsonReader::At(const std::string& key) const {
  if (!j_.is_object()) Fail("an object with key '" + key + "'");
  const auto it = j_.find(key);
  if (it == j_.end()) {
    throw InputError(InputLocation{file_.string(), 0, 0, pointer_ + "/" + key},
                     "required key '" + key + "' is missing");
  }
  return JsonReader(*it, file_, pointer_ + "/" + key);
}

JsonReader JsonReader::At(std::size_t index) const {
  if (!j_.is_array() || index >= j_.size()) Fail("an array with at least " + std::to_string(index + 1) + " entries");
  return JsonReader(j_[index], file_, pointer_ + "/" + std::to_string(index));
}

std::size_t JsonReader::ArraySize() const {
  if (!j_.is_array()) Fail("an array");
  return j_.size();
}

std::string JsonReader::String() const {
  if (!j_.is_string()) Fail("a string");
  return j_.get<std::string>();
}

double JsonReader::Number() const {
  if (!j_.is_number()) Fail("a number");
  const double v = j_.get<double>();
  if (!std::isfinite(v)) Fail("a finite number");
  return v;
}

int64_t JsonReader::Int() const {
  if (!j_.is_number_integer() && !j_.is_number_unsigned()) Fail("an integer");
  return j_.get<int64_t>();
}

bool JsonReader::Bool() const {
  if (!j_.is_boolean()) Fail("true or false");
  return j_.get<bool>();
}

Eigen::Vector3d JsonReader::Vec3() const {
  if (!j_.is_array() || j_.size() != 3) Fail("an array of 3 numbers [x, y, z]");
  return {At(0).Number(), At(1).Number(), At(2).Number()};
}

std::string JsonReader::String(const std::string& key, const std::string& fallback) const {
  return Has(key) ? At(key).String() : fallback;
}

double JsonReader::Number(const std::string& key, double fallback) const {
  return Has(key) ? At(key).Number() : fallback;
}

nlohmann::json Vec3Json(const Eigen::Vector3d& v) {
  PHOTORIG_CHECK(v.allFinite());
  return nlohmann::json::array({v.x(), v.y(), v.z()});
}

nlohmann::json Vec3Json(const Eigen::Vector3f& v) { return Vec3Json(Eigen::Vector3d(v.cast<double>())); }

}  // namespace photorig::core
