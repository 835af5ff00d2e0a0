#pragma once
// Checked access to JSON documents that users or tools wrote: every failure is an
// InputError naming the file and the JSON pointer of the key, and the expected form.

#include <Eigen/Core>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

namespace photorig::core {

class JsonReader {
 public:
  JsonReader(const nlohmann::json& j, std::filesystem::path file, std::string pointer = "")
      : j_(j), file_(std::move(file)), pointer_(std::move(pointer)) {}

  // Parses text; InputError with line and column on a syntax error.
  static nlohmann::json Parse(const std::string& text, const std::filesystem::path& file);

  bool Has(const std::string& key) const { return j_.is_object() && j_.contains(key); }
  JsonReader At(const std::string& key) const;  // required key
  JsonReader At(std::size_t index) const;
  std::size_t ArraySize() const;  // InputError unless an array

  std::string String() const;
  double Number() const;  // finite
  int64_t Int() const;
  bool Bool() const;
  Eigen::Vector3d Vec3() const;  // [x, y, z], finite

  std::string String(const std::string& key, const std::string& fallback) const;
  double Number(const std::string& key, double fallback) const;

  const nlohmann::json& json() const { return j_; }
  const std::string& pointer() const { return pointer_; }
  [[noreturn]] void Fail(const std::string& expected) const;

 private:
  const nlohmann::json& j_;
  std::filesystem::path file_;
  std::string pointer_;
};

// Refuses NaN/Inf (a bug: CHECK) before serialising.
nlohmann::json Vec3Json(const Eigen::Vector3d& v);
nlohmann::json Vec3Json(const Eigen::Vector3f& v);

}  // namespace photorig::core
