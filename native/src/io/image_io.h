// Reading and writing images through OpenImageIO.
#pragma once

#include <string>
#include <vector>

#include "core/image.h"

namespace sunshift {

enum class ColorSpace { kLinear, kSrgb };

struct LoadedImage {
  Image rgb;          // 3 channels, linear radiance, rows top to bottom
  Mask valid;         // 0 where a pixel is clipped (integer formats), not finite or negative
  size_t clipped = 0; // pixels masked because a channel sat at the format's maximum
  size_t invalid = 0; // pixels masked because a value was NaN, Inf or negative (set to 0)
};

struct ImageHeader {
  int width = 0;
  int height = 0;
  int channels = 0;
  bool is_float = false;  // half/float formats (EXR): already linear
  std::vector<std::string> channel_names;
};

// Reads only the header; throws Error naming the file if it is missing or unreadable.
ImageHeader ReadImageHeader(const std::string& path);

// Reads an image as linear RGB. Float formats (EXR, float TIFF) are taken as linear; integer
// formats (PNG, JPEG, 8/16-bit TIFF) are decoded with `integer_space` (sRGB unless scene.json
// says "linear") and their clipped pixels masked out. Grey images are replicated to RGB; an alpha
// channel is ignored. If expected_width/height are positive, a size mismatch is an Error.
LoadedImage ReadImageRgb(const std::string& path, ColorSpace integer_space = ColorSpace::kSrgb,
                         int expected_width = 0, int expected_height = 0);

// Reads all channels of a file as floats (e.g. a layer EXR), with their names.
Image ReadImageChannels(const std::string& path, std::vector<std::string>* channel_names = nullptr);

// How an EXR's scan lines are compressed (both lossless zlib): kZip, 16 lines a block, the
// smallest; kZipS, one line a block: 5 % larger and 1.5x less CPU on decompose's 17-channel float
// layers, 2-4x faster with OpenEXR's threads (docs/solvers.md, session 8).
enum class ExrCompression { kZip, kZipS };

// Writes a float image; the format follows the extension. EXR is written half or float, ZIP
// (or ZIPS) compressed, with the given channel names (default R, G, B, A / Y). Atomic (temporary
// + rename).
void WriteImage(const std::string& path, const Image& image, const std::vector<std::string>& channel_names = {},
                bool half = true, ExrCompression compression = ExrCompression::kZip);

// Writes an 8-bit sRGB PNG preview of a linear RGB image (clamped to [0, 1]).
void WritePreviewPng(const std::string& path, const Image& linear_rgb);

}  // namespace sunshift
