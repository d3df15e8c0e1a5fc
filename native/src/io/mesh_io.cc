#include "io/mesh_io.h"

#include <assimp/Importer.hpp>
#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <vector>

#include "core/error.h"
#include "io/atomic_file.h"

namespace sunshift {
namespace {

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

// Bytes of a binary PLY scalar type; 0 for a name that is not one.
int PlyScalarBytes(const std::string& type) {
  if (type == "char" || type == "uchar" || type == "int8" || type == "uint8") return 1;
  if (type == "short" || type == "ushort" || type == "int16" || type == "uint16") return 2;
  if (type == "int" || type == "uint" || type == "float" || type == "int32" || type == "uint32" ||
      type == "float32")
    return 4;
  if (type == "double" || type == "float64") return 8;
  return 0;
}

bool IsPlyIntegerType(const std::string& type) {
  return PlyScalarBytes(type) > 0 && type != "float" && type != "double" && type != "float32" &&
         type != "float64";
}

// Reads and checks the PLY header before Assimp sees the file. Assimp 5.2 allocates what a header
// declares before reading the data (a header claiming 2e9 vertices costs ~24 GB, or the OOM killer:
// inside Blender, the artist's session), loops forever on a header without end_header, and leaks
// on malformed property lines (all found by fuzz_mesh). So: every header line must be well formed
// (format, comment, obj_info, element NAME COUNT, property TYPE NAME, property list TYPE TYPE NAME,
// end_header), and the element counts must fit in the bytes after the header.
// A PLY element or property name: a letter or '_' first, then letters, digits, '_' or '-'.
bool IsPlyName(const std::string& name) {
  if (name.empty() || !(std::isalpha(static_cast<unsigned char>(name[0])) || name[0] == '_')) return false;
  for (const char c : name)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-')) return false;
  return true;
}

void CheckPlyHeader(const std::string& path) {
  std::ifstream file(path, std::ios::binary);
  std::string line;
  if (!std::getline(file, line) || line.rfind("ply", 0) != 0) return;  // Assimp says what is wrong
  bool binary = false, has_format = false;
  struct Element {
    std::string name;
    unsigned long long count = 0;
    unsigned long long min_bytes = 0;  // per element: binary scalar sizes, or 2 chars per ascii value
    std::vector<bool> is_list;         // per property, in order
  };
  std::vector<Element> elements;
  bool header_ends = false;
  for (int number = 2; number < 10000 && std::getline(file, line); ++number) {
    std::istringstream in(line);
    std::vector<std::string> t;
    for (std::string token; in >> token;) t.push_back(token);
    const auto bad = [&](const std::string& what) {
      return Error(Format(path, ": PLY header line ", number, ": ", what, " (corrupt file?)"));
    };
    // Assimp hangs on a header line with content after end_header behind a \v (fuzz_mesh):
    // only spaces and tabs may separate header tokens, a CR may end a line, and end_header
    // stands alone.
    for (size_t i = 0; i < line.size(); ++i) {
      const char c = line[i];
      if (static_cast<unsigned char>(c) < 0x20 && c != '\t' && c != '\r')
        throw bad(Format("control character ", static_cast<int>(static_cast<unsigned char>(c))));
      // Assimp reads forever on a line of bare CRs before end_header (fuzz_mesh): a CR may only
      // end a line (CRLF).
      if (c == '\r' && i + 1 != line.size()) throw bad("carriage return inside a line");
    }
    if (t.empty()) continue;
    const std::string& word = t[0];
    if (word == "end_header") {
      if (t.size() != 1) throw bad("text after 'end_header'");
      header_ends = true;
      break;
    }
    if (word == "comment" || word == "obj_info") continue;
    if (word == "format") {
      if (t.size() != 3 || (t[1] != "ascii" && t[1] != "binary_little_endian" && t[1] != "binary_big_endian"))
        throw bad("expected 'format ascii|binary_little_endian|binary_big_endian VERSION'");
      binary = t[1] != "ascii";
      has_format = true;
    } else if (word == "element") {
      if (t.size() != 3) throw bad("expected 'element NAME COUNT'");
      // Assimp reads a count out of a name that starts with digits ("4294967295vertex": 100 GB).
      if (!IsPlyName(t[1])) throw bad(Format("element name '", t[1], "' is not a name"));
      // Assimp's PLY loader corrupts its heap on a second element of the same name (a 2-property
      // and a 3-property 'vertex': fuzz_mesh, ASan in Assimp's ReadFile); PLY names each once.
      for (const Element& e : elements)
        if (e.name == t[1]) throw bad(Format("a second '", t[1], "' element"));
      Element element;
      element.name = t[1];
      if (t[2].find_first_not_of("0123456789") != std::string::npos || t[2].size() > 19)
        throw Error(Format(path, ": PLY header declares '", t[2], "' ", t[1], " elements, not a count"));
      element.count = std::stoull(t[2]);
      elements.push_back(element);
    } else if (word == "property") {
      if (elements.empty()) throw bad("a property before any element");
      const bool list = t.size() == 5 && t[1] == "list";
      if (list ? !(IsPlyIntegerType(t[2]) && PlyScalarBytes(t[3]) > 0 && IsPlyName(t[4]))
               : !(t.size() == 3 && PlyScalarBytes(t[1]) > 0 && IsPlyName(t[2])))
        throw bad("expected 'property TYPE NAME' or 'property list INTEGER_TYPE TYPE NAME' with PLY "
                  "types (char, uchar, short, ushort, int, uint, float, double, int8 ... float64)");
      // A list may be empty: its minimum is its length field alone.
      elements.back().min_bytes += binary ? PlyScalarBytes(list ? t[2] : t[1]) : 2;
      elements.back().is_list.push_back(list);
    } else {
      throw bad(Format("unknown keyword '", word, "'"));
    }
  }
  if (!header_ends)
    throw Error(Format(path, ": PLY header has no 'end_header' line within its first 10000 lines "
                             "(truncated or corrupt file)"));
  if (!has_format) throw Error(Format(path, ": PLY header has no 'format' line (corrupt file?)"));
  const long double data_bytes =
      static_cast<long double>(std::filesystem::file_size(path)) - static_cast<long double>(file.tellg());
  long double needed = 0;
  for (const Element& e : elements) {
    needed += static_cast<long double>(e.count) * static_cast<long double>(e.min_bytes);
    if (needed > data_bytes + 1)  // + 1: the last ascii value needs no separator
      throw Error(Format(path, ": PLY header declares ", e.count, " ", e.name, " elements, more than the ",
                         static_cast<unsigned long long>(data_bytes),
                         " bytes after the header can hold (truncated or corrupt file)"));
  }
  if (binary) return;
  // ASCII body: Assimp allocates a list by its length field before reading it (fuzz_mesh: a face
  // "42949672950 2 3" asked for 32 GB). One element per line; every list length must be an integer
  // no larger than the values left on its line.
  unsigned long long line_number = 0;
  for (const Element& e : elements)
    for (unsigned long long i = 0; i < e.count && std::getline(file, line); ++i) {
      ++line_number;
      std::istringstream in(line);
      std::vector<std::string> t;
      for (std::string token; in >> token;) t.push_back(token);
      size_t at = 0;
      for (const bool list : e.is_list) {
        if (at >= t.size()) break;  // short line: Assimp reports it
        if (!list) {
          ++at;
          continue;
        }
        const std::string& length = t[at++];
        const bool integer = !length.empty() && length.size() <= 19 &&
                             length.find_first_not_of("0123456789") == std::string::npos;
        if (!integer || std::stoull(length) > t.size() - at)
          throw Error(Format(path, ": PLY ", e.name, " ", i, " (body line ", line_number, "): list length '", length,
                             "' but ", t.size() - at, " values follow (corrupt file?)"));
        at += static_cast<size_t>(std::stoull(length));
      }
    }
}

}  // namespace

Mesh ReadMesh(const std::string& path) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) throw Error(Format(path, ": mesh file not found"));
  const std::string ext = Lower(fs::path(path).extension().string());
  if (ext != ".ply" && ext != ".obj")
    throw Error(Format(path, ": unsupported mesh format '", ext, "' (expected .ply or .obj)"));

  if (ext == ".ply") CheckPlyHeader(path);

  Assimp::Importer importer;
  // No vertex joining for PLY, so vertex i of the file stays vertex i. OBJ stores separate
  // position / uv / normal indices and Assimp unrolls them per corner: joining restores sharing.
  unsigned flags = aiProcess_Triangulate | aiProcess_ValidateDataStructure | aiProcess_SortByPType;
  if (ext == ".obj") flags |= aiProcess_JoinIdenticalVertices;
  importer.SetPropertyInteger(AI_CONFIG_PP_SBP_REMOVE, aiPrimitiveType_POINT | aiPrimitiveType_LINE);
  // Read without post-processing first: Assimp 5.2 crashes (SIGBUS) inside ReadFile's
  // post-processing on a face with no indices, which a corrupt ascii PLY gives (found by fuzz_mesh).
  // ApplyPostProcessing validates the data structure before its other steps.
  const aiScene* scene = importer.ReadFile(path, 0);
  if (scene == nullptr)
    throw Error(Format(path, ": cannot read mesh: ", importer.GetErrorString()));
  for (unsigned m = 0; m < scene->mNumMeshes; ++m)
    for (unsigned f = 0; f < scene->mMeshes[m]->mNumFaces; ++f)
      if (scene->mMeshes[m]->mFaces[f].mNumIndices == 0 || scene->mMeshes[m]->mFaces[f].mIndices == nullptr)
        throw Error(Format(path, ": cannot read mesh: face ", f, " has no vertex indices (corrupt file?)"));
  scene = importer.ApplyPostProcessing(flags);
  if (scene == nullptr)
    throw Error(Format(path, ": cannot read mesh: ", importer.GetErrorString()));

  size_t vertex_total = 0, triangle_total = 0;
  bool all_colored = scene->mNumMeshes > 0;
  for (unsigned m = 0; m < scene->mNumMeshes; ++m) {
    const aiMesh* mesh = scene->mMeshes[m];
    vertex_total += mesh->mNumVertices;
    for (unsigned f = 0; f < mesh->mNumFaces; ++f) triangle_total += mesh->mFaces[f].mNumIndices == 3;
    all_colored = all_colored && mesh->HasVertexColors(0);
  }

  Mesh out;
  out.vertices.resize(static_cast<Eigen::Index>(vertex_total), 3);
  out.triangles.resize(static_cast<Eigen::Index>(triangle_total), 3);
  if (all_colored) out.colors.resize(static_cast<Eigen::Index>(vertex_total), 3);
  Eigen::Index v_offset = 0, t = 0;
  for (unsigned m = 0; m < scene->mNumMeshes; ++m) {
    const aiMesh* mesh = scene->mMeshes[m];
    for (unsigned v = 0; v < mesh->mNumVertices; ++v) {
      const aiVector3D& p = mesh->mVertices[v];
      out.vertices.row(v_offset + v) << p.x, p.y, p.z;
      if (all_colored) {
        const aiColor4D& c = mesh->mColors[0][v];
        out.colors.row(v_offset + v) << c.r, c.g, c.b;
      }
    }
    for (unsigned f = 0; f < mesh->mNumFaces; ++f) {
      const aiFace& face = mesh->mFaces[f];
      if (face.mNumIndices != 3) continue;
      for (int k = 0; k < 3; ++k)
        out.triangles(t, k) = static_cast<int32_t>(v_offset + face.mIndices[k]);
      ++t;
    }
    v_offset += mesh->mNumVertices;
  }
  ValidateMesh(out, path);
  return out;
}

void WritePly(const std::string& path, const Mesh& mesh) {
  ValidateMesh(mesh, path);
  const bool colored = mesh.colors.rows() == mesh.vertices.rows();
  WriteAtomically(path, [&](const std::string& temporary) {
    std::ofstream file(temporary, std::ios::binary);
    if (!file) throw Error(Format(path, ": cannot open for writing"));
    file << "ply\nformat binary_little_endian 1.0\ncomment written by sunshift\n"
         << "element vertex " << mesh.vertex_count() << "\n"
         << "property float x\nproperty float y\nproperty float z\n";
    if (colored) file << "property uchar red\nproperty uchar green\nproperty uchar blue\n";
    file << "element face " << mesh.triangle_count() << "\n"
         << "property list uchar int vertex_indices\nend_header\n";
    static_assert(sizeof(float) == 4 && sizeof(int32_t) == 4, "PLY float/int are 32-bit");
    for (Eigen::Index i = 0; i < mesh.vertices.rows(); ++i) {
      file.write(reinterpret_cast<const char*>(mesh.vertices.row(i).data()), 12);
      if (colored) {
        uint8_t rgb[3];
        for (int c = 0; c < 3; ++c) {
          const float value = std::clamp(mesh.colors(i, c), 0.0f, 1.0f);  // also maps NaN to 0
          rgb[c] = static_cast<uint8_t>(std::lround((std::isnan(value) ? 0.0f : value) * 255.0f));
        }
        file.write(reinterpret_cast<const char*>(rgb), 3);
      }
    }
    for (Eigen::Index f = 0; f < mesh.triangles.rows(); ++f) {
      const uint8_t three = 3;
      file.write(reinterpret_cast<const char*>(&three), 1);
      file.write(reinterpret_cast<const char*>(mesh.triangles.row(f).data()), 12);
    }
    if (!file.flush()) throw Error(Format(path, ": write failed"));
  });
}

}  // namespace sunshift
