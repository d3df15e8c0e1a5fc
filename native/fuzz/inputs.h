// What each fuzz target does with one input, shared by the libFuzzer targets (fuzz_*.cc) and the
// corpus regression test (regression_test.cc), so a crash input replays through the same code.
// Each function returns what the loader returned, or throws sunshift::Error when the input is bad,
// as the loaders do; anything else escaping (another exception, a sanitizer report, a signal) is a bug.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "geometry/mesh.h"
#include "io/colmap.h"
#include "io/image_io.h"
#include "io/scene.h"

namespace sunshift::fuzz {

// The proxy loader (io/mesh_io): the bytes become a .ply file if they start with "ply", else a
// .obj file, written in `scratch_folder` (ReadMesh takes a path: Assimp picks the format by name).
Mesh LoadMeshInput(const uint8_t* data, size_t size, const std::string& scratch_folder);

// The COLMAP text loader (io/colmap): the bytes before the first NUL are cameras.txt, the bytes
// after it images.txt (no NUL: all of it is cameras.txt and images.txt is empty).
std::vector<ColmapImage> LoadColmapInput(const uint8_t* data, size_t size);

// scene.json (io/scene): parsed and validated, the sun resolved (solar position included).
SceneFile LoadSceneJsonInput(const uint8_t* data, size_t size);

// The photo loader (io/image_io), as LoadScene uses it: the bytes become a file whose extension
// follows their magic number (EXR, PNG, JPEG, TIFF; else .exr); its header is read, then its pixels
// with ReadImageRgb, expecting the header's size if it is at most 2^20 pixels (bounded memory)
// and 64x48 otherwise (a size mismatch, refused before decoding, as for a camera of that size).
LoadedImage LoadImageInput(const uint8_t* data, size_t size, const std::string& scratch_folder);

// The folder the mesh and image targets writes its file in: /dev/shm when it exists (no disk writes), else
// the system temporary folder.
std::string ScratchFolder();

}  // namespace sunshift::fuzz
