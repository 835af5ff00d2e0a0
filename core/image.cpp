#include "core/image.h"

#include <new>

namespace photorig::core {

Image::Image(int width, int height, int channels, float fill)
    : width_(width), height_(height), channels_(channels), pixels_(std::size_t(width) * height * channels, fill) {
  PHOTORIG_CHECK_GE(width, 0);
  PHOTORIG_CHECK_GE(height, 0);
  PHOTORIG_CHECK_GT(channels, 0);
}

ImageStack::ImageStack(int count, int width, int height, int channels, StackStorage storage)
    : count_(count), width_(width), height_(height), channels_(channels), storage_(storage) {
  PHOTORIG_CHECK_GE(count, 0);
  size_ = std::size_t(count) * width * height * channels;
  if (size_ == 0) return;
  data_.reset(std::calloc(size_, storage == StackStorage::kUInt16 ? sizeof(uint16_t) : sizeof(float)));
  if (!data_) throw std::bad_alloc();
}

ImageView<uint16_t> ImageStack::U16(int k) {
  PHOTORIG_CHECK(storage_ == StackStorage::kUInt16);
  PHOTORIG_CHECK_LT(k, count_);
  return {static_cast<uint16_t*>(data_.get()) + std::size_t(k) * pixels_per_image() * channels_, width_, height_,
          channels_};
}
ImageView<const uint16_t> ImageStack::U16(int k) const { return const_cast<ImageStack*>(this)->U16(k); }

ImageView<float> ImageStack::F32(int k) {
  PHOTORIG_CHECK(storage_ == StackStorage::kFloat);
  PHOTORIG_CHECK_LT(k, count_);
  return {static_cast<float*>(data_.get()) + std::size_t(k) * pixels_per_image() * channels_, width_, height_,
          channels_};
}
ImageView<const float> ImageStack::F32(int k) const { return const_cast<ImageStack*>(this)->F32(k); }

}  // namespace photorig::core
