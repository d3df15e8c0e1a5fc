// Reading and writing the proxy mesh. PLY (ascii and binary) and OBJ are read through Assimp.
#pragma once

#include <string>

#include "geometry/mesh.h"

namespace sunshift {

// Reads a .ply or .obj file; polygons are triangulated, vertex colours kept when present.
// The vertex order of the file is preserved (Assimp's vertex joining is not used).
// Throws Error naming the file for a missing, unreadable, empty or invalid mesh.
Mesh ReadMesh(const std::string& path);

// Writes a binary little-endian PLY with float positions and, when present, uchar colours
// (linear [0,1] values scaled to 0..255). Written to a temporary name, then renamed.
void WritePly(const std::string& path, const Mesh& mesh);

}  // namespace sunshift
