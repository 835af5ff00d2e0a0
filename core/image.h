#pragma once
// Image and image-stack types.
//
//  - ImageView<T>: a non-owning, strided view of H × W × C interleaved samples.
//  - Image: an owning float image (linear RGB unless said otherwise).
//  - ImageStack: K images of one size in one contiguous buffer, stored as 16-bit
//    unsigned (normalised: value / 65535) or as 32-bit float; the fit streams over it.
//
// Ownership: views never own; an Image or ImageStack owns its samples and is movable,
// not copyable by accident (use Clone()).

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <memory>
#include <span>
#include <vector>

#include "core/error.h"

namespace photorig::core {

template <typename T>
class ImageView {
 public:
  ImageView() = default;
  // row_stride is in elements of T (not bytes); 0 means width * channels.
  ImageView(T* data, int width, int height, int channels, std::ptrdiff_t row_stride = 0)
      : data_(data),
        width_(width),
        height_(height),
        channels_(channels),
        row_stride_(row_stride != 0 ? row_stride : std::ptrdiff_t{width} * channels) {}

  // A view of const samples from a view of mutable ones.
  template <typename U>
  ImageView(const ImageView<U>& other)  // NOLINT: implicit T* -> const T*
      : ImageView(other.data(), other.width(), other.height(), other.channels(), other.row_stride()) {}

  T* data() const { return data_; }
  int width() const { return width_; }
  int height() const { return height_; }
  int channels() const { return channels_; }
  std::ptrdiff_t row_stride() const { return row_stride_; }
  bool empty() const { return data_ == nullptr || width_ == 0 || height_ == 0; }
  bool contiguous() const { return row_stride_ == std::ptrdiff_t{width_} * channels_; }

  T* row(int y) const { return data_ + y * row_stride_; }
  T& at(int x, int y, int c = 0) const { return data_[y * row_stride_ + std::ptrdiff_t{x} * channels_ + c]; }

  // Rows [y0, y0 + rows) as a view of the same storage.
  ImageView Rows(int y0, int rows) const { return ImageView(row(y0), width_, rows, channels_, row_stride_); }

 private:
  T* data_ = nullptr;
  int width_ = 0;
  int height_ = 0;
  int channels_ = 0;
  std::ptrdiff_t row_stride_ = 0;
};

class Image {
 public:
  Image() = default;
  Image(int width, int height, int channels, float fill = 0.0f);
  Image(Image&&) noexcept = default;
  Image& operator=(Image&&) noexcept = default;
  Image Clone() const { return *this; }

  int width() const { return width_; }
  int height() const { return height_; }
  int channels() const { return channels_; }
  bool empty() const { return pixels_.empty(); }
  std::size_t size() const { return pixels_.size(); }

  float* data() { return pixels_.data(); }
  const float* data() const { return pixels_.data(); }
  float& at(int x, int y, int c = 0) { return pixels_[(std::size_t(y) * width_ + x) * channels_ + c]; }
  float at(int x, int y, int c = 0) const { return pixels_[(std::size_t(y) * width_ + x) * channels_ + c]; }

  ImageView<float> view() { return {pixels_.data(), width_, height_, channels_}; }
  ImageView<const float> view() const { return {pixels_.data(), width_, height_, channels_}; }

 private:
  Image(const Image&) = default;
  Image& operator=(const Image&) = default;

  int width_ = 0;
  int height_ = 0;
  int channels_ = 0;
  std::vector<float> pixels_;
};

enum class StackStorage { kUInt16, kFloat };

class ImageStack {
 public:
  ImageStack() = default;
  ImageStack(int count, int width, int height, int channels, StackStorage storage);
  ImageStack(ImageStack&&) noexcept = default;
  ImageStack& operator=(ImageStack&&) noexcept = default;
  ImageStack(const ImageStack&) = delete;
  ImageStack& operator=(const ImageStack&) = delete;

  int count() const { return count_; }
  int width() const { return width_; }
  int height() const { return height_; }
  int channels() const { return channels_; }
  StackStorage storage() const { return storage_; }
  std::size_t pixels_per_image() const { return std::size_t(width_) * height_; }
  std::size_t bytes() const { return size_ * (storage_ == StackStorage::kUInt16 ? 2 : 4); }

  // Image k as a view; only the accessor matching storage() may be called.
  ImageView<uint16_t> U16(int k);
  ImageView<const uint16_t> U16(int k) const;
  ImageView<float> F32(int k);
  ImageView<const float> F32(int k) const;

  // Normalised linear value of one sample, whatever the storage (slow path; for tests
  // and metrics, not inner loops).
  float Value(int k, int x, int y, int c) const {
    const std::size_t i = ((std::size_t(k) * height_ + y) * width_ + x) * channels_ + c;
    return storage_ == StackStorage::kUInt16 ? static_cast<const uint16_t*>(data_.get())[i] * (1.0f / 65535.0f)
                                             : static_cast<const float*>(data_.get())[i];
  }

 private:
  int count_ = 0;
  int width_ = 0;
  int height_ = 0;
  int channels_ = 0;
  StackStorage storage_ = StackStorage::kFloat;
  // Zeroed by calloc: large stacks come from fresh pages, so rows a load never writes (outside
  // a mask's bounding rows) cost neither a memset nor a page fault.
  struct FreeDeleter {
    void operator()(void* p) const { std::free(p); }
  };
  std::size_t size_ = 0;  // samples
  std::unique_ptr<void, FreeDeleter> data_;
};

}  // namespace photorig::core
