// Stage 1, gather (thesis §3.2, DESIGN.md stage 1): which views really see each proxy vertex, and
// the median radiance over them — the "coloured proxy" and the radiance source of indirect light.
#pragma once

#include <vector>

#include "core/image.h"
#include "core/progress.h"
#include "geometry/mesh.h"
#include "geometry/normal_filter.h"
#include "geometry/view_maps.h"
#include "io/scene.h"

namespace sunshift {

struct GatherOptions {
  // A view sees a vertex when the proxy depth at its projection agrees within this fraction of
  // the depth: the vertex is not hidden by other geometry.
  double depth_tolerance = 0.01;
  // Reject views that see the surface at a grazing angle or from behind (n · to_camera below this).
  double min_view_cosine = 0.1;
  // Reject samples next to a depth discontinuity of the proxy (3x3 max/min depth ratio above
  // 1 + this): an inaccurate proxy reprojects there onto the wrong surface.
  double discontinuity_ratio = 0.05;
  // The proxy's vertex normals (geometry/normal_filter.h; off by default): every later stage, the
  // casters and relight use these normals (relight reads the options back from lighting.json).
  NormalFilterOptions normal_filter;
};

// A vertex that a view really sees, and where (pixel coordinates, COLMAP convention).
struct ViewSample {
  int vertex;
  Eigen::Vector2f pixel;
};

struct VertexRadiance {
  Points3f normals;             // VertexNormals(mesh, options.normal_filter)
  NormalFilterReport normal_filter;
  Points3f median_radiance;     // per-channel median over the views that see the vertex; 0 if none
  std::vector<int> view_count;  // how many views see the vertex
  size_t seen_vertices = 0;     // vertices seen by at least one view
  std::vector<std::vector<ViewSample>> view_samples;  // per view, in vertex order
};

VertexRadiance GatherVertexRadiance(const Mesh& mesh, const std::vector<View>& views,
                                    const std::vector<ViewMaps>& maps,
                                    const GatherOptions& options = {},
                                    const Progress& progress = Progress());

}  // namespace sunshift
