// Colour-space conversions. The one place where sRGB <-> linear lives.
#pragma once

#include <cmath>

namespace sunshift {

// IEC 61966-2-1 sRGB transfer function, inputs in [0, 1].
inline float SrgbToLinear(float v) {
  return v <= 0.04045f ? v / 12.92f : std::pow((v + 0.055f) / 1.055f, 2.4f);
}

inline float LinearToSrgb(float v) {
  if (!(v > 0.0f)) return 0.0f;  // also maps NaN to 0
  if (v >= 1.0f) return 1.0f;
  return v <= 0.0031308f ? v * 12.92f : 1.055f * std::pow(v, 1.0f / 2.4f) - 0.055f;
}

}  // namespace sunshift
