// libFuzzer target: scene.json (io/scene). See inputs.h for how the bytes are used.
// A bad input must end in sunshift::Error; any other exception escapes and libFuzzer reports it.
#include <cstddef>
#include <cstdint>

#include "core/error.h"
#include "inputs.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    sunshift::fuzz::LoadSceneJsonInput(data, size);
  } catch (const sunshift::Error&) {
    // The documented outcome for bad input.
  }
  return 0;
}
