// The image type of the whole pipeline.
//
// Interleaved (pixel-major) float storage, rows top to bottom: pixel (x, y) channel c lives at
// data[(y * width + x) * channels + c]. Interleaved because every stage works on whole pixels
// (RGB ratios, chromaticity, per-pixel rays), because OpenImageIO reads and writes this layout
// without a copy, and because it is exactly a C-contiguous numpy array of shape (H, W, C).
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "core/error.h"

namespace sunshift {

template <typename T>
class ImageT {
 public:
  ImageT() = default;
  ImageT(int width, int height, int channels, T fill = T(0)) { Resize(width, height, channels, fill); }

  void Resize(int width, int height, int channels, T fill = T(0)) {
    if (width < 0 || height < 0 || channels < 0)
      throw Error(Format("image size must be non-negative, got ", width, "x", height, "x", channels));
    width_ = width;
    height_ = height;
    channels_ = channels;
    data_.assign(static_cast<size_t>(width) * height * channels, fill);
  }

  int width() const { return width_; }
  int height() const { return height_; }
  int channels() const { return channels_; }
  size_t pixel_count() const { return static_cast<size_t>(width_) * height_; }
  bool empty() const { return data_.empty(); }

  T& at(int x, int y, int c = 0) { return data_[Index(x, y, c)]; }
  const T& at(int x, int y, int c = 0) const { return data_[Index(x, y, c)]; }
  T* pixel(int x, int y) { return data_.data() + Index(x, y, 0); }
  const T* pixel(int x, int y) const { return data_.data() + Index(x, y, 0); }

  T* data() { return data_.data(); }
  const T* data() const { return data_.data(); }
  std::vector<T>& values() { return data_; }
  const std::vector<T>& values() const { return data_; }

  // Same width and height, whatever the pixel type (an Image against its Mask, say).
  template <typename U>
  bool SameSize(const ImageT<U>& other) const {
    return width_ == other.width() && height_ == other.height();
  }

 private:
  size_t Index(int x, int y, int c) const {
    return (static_cast<size_t>(y) * width_ + x) * channels_ + c;
  }

  int width_ = 0;
  int height_ = 0;
  int channels_ = 0;
  std::vector<T> data_;
};

using Image = ImageT<float>;         // radiance, shading, depth, normals
using ImageI = ImageT<int32_t>;      // triangle ids (-1 = no hit)
using Mask = ImageT<uint8_t>;        // 1 = valid / set, 0 = not

}  // namespace sunshift
