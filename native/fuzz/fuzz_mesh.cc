// libFuzzer target: the PLY/OBJ proxy loader (io/mesh_io). See inputs.h for how the bytes are used.
// A bad input must end in sunshift::Error; any other exception escapes and libFuzzer reports it.
#include <cstddef>
#include <cstdint>
#include <string>

#include "core/error.h"
#include "inputs.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string folder = sunshift::fuzz::ScratchFolder();
  try {
    sunshift::fuzz::LoadMeshInput(data, size, folder);
  } catch (const sunshift::Error&) {
    // The documented outcome for bad input.
  }
  return 0;
}
