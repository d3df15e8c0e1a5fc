// Test helper: the flat per-pixel lighting and the blank, all-valid photo that the stage-5/6 tests
// paint their cases on (covered everywhere, one sun cosine, the proxy seeing everything lit, no
// indirect light; sky shading and radiance left for the test to fill).
#pragma once

#include "intrinsic/layers.h"
#include "io/scene.h"

namespace sunshift::testing {

inline PixelLighting FlatLighting(int w, int h, float sun_cosine) {
  PixelLighting lighting;
  lighting.covered.Resize(w, h, 1, 1);
  lighting.sun_cosine.Resize(w, h, 1, sun_cosine);
  lighting.visibility.Resize(w, h, 1, 1.0f);
  lighting.sky_shading.Resize(w, h, 3);
  lighting.indirect_shading.Resize(w, h, 3, 0.0f);
  return lighting;
}

// Sizes the view's photo to its camera's w × h, every pixel valid (RGB zero until painted).
inline void BlankPhoto(View* view, int w, int h) {
  view->image.rgb.Resize(w, h, 3);
  view->image.valid.Resize(w, h, 1, 1);
}

}  // namespace sunshift::testing
