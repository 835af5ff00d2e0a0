#pragma once
// Writes a material EXR (core/material.h, "photorig.material/1") band by band, for materials
// too large to hold in memory: the header (model, params, provenance, channel names) is fixed
// at Open; rows are appended top to bottom; Commit() closes the file and renames it into
// place. Until then the file exists only under a temporary name (removed if the writer is
// destroyed uncommitted), so nothing half-written is ever left under the final name.

#include <filesystem>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace photorig::core {

struct MaterialWriterOptions {
  // OpenEXR compression: "zip" (as WriteMaterial; ~40 MB/s of input on this machine's cores),
  // "zips", "rle", "piz" or "none" (fastest, largest).
  std::string compression = "zip";
  // Optional preview: when set, the file also holds channels R, G, B (the material under a
  // default light, so that any EXR viewer shows something); preview(y0, rows, data, rgb) fills
  // rows × width × 3 floats from the band's rows × width × channels. ReadMaterial drops them.
  std::function<void(int y0, int rows, const float* data, float* rgb)> preview;

  bool IsValid(std::string* why) const;
};

class MaterialWriter {
 public:
  MaterialWriter(const std::filesystem::path& path, int width, int height, std::vector<std::string> channel_names,
                 const std::string& model, const nlohmann::json& params, const nlohmann::json& provenance,
                 const MaterialWriterOptions& options = {});
  ~MaterialWriter();
  MaterialWriter(const MaterialWriter&) = delete;
  MaterialWriter& operator=(const MaterialWriter&) = delete;

  int width() const { return width_; }
  int height() const { return height_; }
  int channels() const { return static_cast<int>(names_.size()); }
  int next_row() const { return next_row_; }

  // Appends `rows` rows (rows × width × channels floats, packed). Non-finite samples are a bug.
  void WriteRows(int rows, const float* data);
  // After the last row: closes and renames the file into place.
  void Commit();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::filesystem::path path_;
  int width_ = 0;
  int height_ = 0;
  std::vector<std::string> names_;
  int next_row_ = 0;
};

// Reads a scanline EXR of FLOAT channels (a material as MaterialWriter writes it, or any file
// of named float channels) band by band, top to bottom, for the tile merge of a tiled fit
// (fit/tiles.h): memory stays bounded by the band. InputError naming the file when it cannot
// be opened, is not a scanline file, or lacks a requested channel.
class MaterialRowReader {
 public:
  // Reads `channel_names` (in that order; each must be a channel of the file).
  MaterialRowReader(const std::filesystem::path& path, std::vector<std::string> channel_names);
  ~MaterialRowReader();
  MaterialRowReader(const MaterialRowReader&) = delete;
  MaterialRowReader& operator=(const MaterialRowReader&) = delete;

  int width() const { return width_; }
  int height() const { return height_; }
  int next_row() const { return next_row_; }
  // The file's string attribute `name` (e.g. "photorig:model"); empty when absent.
  std::string Attribute(const std::string& name) const;

  // The next `rows` rows into data (rows × width × channels floats, packed).
  void ReadRows(int rows, float* data);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::filesystem::path path_;
  int width_ = 0;
  int height_ = 0;
  std::vector<std::string> names_;
  int next_row_ = 0;
};

}  // namespace photorig::core
