// Where two decompositions' casters differ (docs/casters.md): for the same scene and two output
// folders (e.g. the default and `--split-terminators`), rebuilds every view's relight caster
// (BuildCasterFromLayers + RelightSheet, as relight does) from each folder's layers, fuses them
// (FuseCasters), and classifies the caster triangles only one of them has by the stage that made
// the difference:
//
//   build/bin/caster_sensitivity SCENE OUT_A OUT_B [--json REPORT] [--write-hybrid DIR]
//
//   mask      the triangle's 2x2 block has a pixel whose shadow mask differs (label shadow ∨ v < τ_s)
//   distance  the block's mask is the same but a caster distance differs (> 1 %): the cluster's
//             nearest-hit fill or its standing-prism prior moved with a change elsewhere in it
//   carving   same mask and distances, but the lit-ray carving of the view's own sheet differs
//   on_proxy  in both views' built casters, but RelightSheet hands it to the proxy in one only (the
//             proxy triangles its rays hit crossed the ε = 3 lit-ray threshold)
//   vote      in both relight sheets, but the fusion's window vote removes it in one only
//
// and, per view, the proxy triangles whose relight shadowing (≤ ε lit-ray crossings) flips. It
// also prints, per class, how the photographed visibility v of the block's shadow pixels is spread.
// --write-hybrid DIR (DIR a copy of OUT_B): writes DIR/casters/fused.{ply,json}, B's fused caster
// with A's fusion decisions on the triangles both runs' sheets hold, so that `sunshift eval SCENE
// DIR` separates the votes' share of the casters' effect. Reports, never asserts.
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/error.h"
#include "geometry/view_maps.h"
#include "io/scene.h"
#include "lighting/gather.h"
#include "pipeline/casters.h"
#include "pipeline/relight.h"
#include "relight/caster.h"

namespace fs = std::filesystem;
using namespace sunshift;
using nlohmann::json;

namespace {

struct Side {
  IntrinsicLayers layers;
  ViewCaster built, sheet;
  std::vector<uint8_t> fused_keep;  // per sheet triangle
  std::vector<int> proxy_lit;       // ProxyLitCrossings of the built caster's mask
};

// Multiset of a caster's triangles keyed by block pixel (two per block when both are kept).
std::map<int32_t, int> TrianglesByPixel(const ViewCaster& c, const std::vector<uint8_t>* keep = nullptr) {
  std::map<int32_t, int> out;
  for (size_t t = 0; t < c.triangle_pixel.size(); ++t)
    if (!keep || (*keep)[t]) ++out[c.triangle_pixel[t]];
  return out;
}

// Marks, per sheet triangle of every view, whether FuseCasters kept it: the fused mesh keeps the
// triangles in input order (CompactMesh), so a sequential match on vertex coordinates finds them.
void MarkFused(std::vector<Side*>& sides, const Mesh& fused) {
  Eigen::Index next = 0;
  for (Side* s : sides) {
    const Mesh& m = s->sheet.mesh;
    s->fused_keep.assign(m.triangle_count(), 0);
    for (Eigen::Index t = 0; t < m.triangles.rows(); ++t) {
      if (next >= fused.triangles.rows()) break;
      bool same = true;
      for (int k = 0; k < 3 && same; ++k)
        same = m.vertices.row(m.triangles(t, k)) == fused.vertices.row(fused.triangles(next, k));
      if (same) {
        s->fused_keep[static_cast<size_t>(t)] = 1;
        ++next;
      }
    }
  }
  if (next != fused.triangles.rows()) throw InternalError("caster_sensitivity: fused triangles out of order");
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 4) {
    std::fprintf(stderr, "usage: caster_sensitivity SCENE OUT_A OUT_B [--json REPORT] [--write-hybrid DIR]\n");
    return 2;
  }
  std::string json_path, hybrid_dir;
  for (int i = 4; i + 1 < argc; i += 2) {
    if (std::string(argv[i]) == "--json") json_path = argv[i + 1];
    if (std::string(argv[i]) == "--write-hybrid") hybrid_dir = argv[i + 1];
  }
  try {
    SceneLoadOptions load;
    load.load_images = false;
    const Scene scene = LoadScene(argv[1], load);
    const fs::path outs[2] = {argv[2], argv[3]};
    const LightingModel model = ReadLightingModel((outs[0] / "lighting.json").string());
    const RayTracer proxy(scene.proxy);
    const Points3f normals = VertexNormals(scene.proxy);
    const size_t n_views = scene.views.size();
    std::vector<PixelLighting> geometry;
    std::vector<std::array<Side, 2>> sides(n_views);
    for (size_t k = 0; k < n_views; ++k) {
      const View& view = scene.views[k];
      const ViewMaps maps = RenderViewMaps(proxy, view.camera);
      VertexIrradiance none;
      none.sky_shading = Points3f::Zero(normals.rows(), 3);
      none.indirect_shading = none.sky_shading;
      geometry.push_back(SplatVertexLighting(proxy, view.camera, maps, normals, none, model.sun_direction));
    }
    for (int s = 0; s < 2; ++s) {
      std::vector<Side*> pointers;
      std::vector<const ViewCaster*> casters;
      std::vector<FusionView> views;
      for (size_t k = 0; k < n_views; ++k) {
        const View& view = scene.views[k];
        const std::string path = (outs[s] / "layers" / (view.name + ".exr")).string();
        std::optional<IntrinsicLayers> layers = ReadLayersFile(path, view.camera.width(), view.camera.height());
        if (!layers) throw Error(path + ": not found");
        Side& side = sides[k][s];
        side.layers = std::move(*layers);
        side.built = BuildCasterFromLayers(view, geometry[k], side.layers, proxy, model.sun_direction, model.up);
        side.sheet = RelightSheet(side.built, geometry[k], proxy, model.sun_direction);
        side.proxy_lit = ProxyLitCrossings(geometry[k], side.built.shadow_mask, proxy, model.sun_direction);
        pointers.push_back(&side);
        casters.push_back(&side.sheet);
        views.push_back(FusionViewOf(geometry[k], side.sheet, side.layers.visibility, view.camera));
      }
      // Each run fuses as its lighting.json says (its lit vote).
      const FusionOptions fusion = FusionOptionsOf(ReadLightingModel((outs[s] / "lighting.json").string()));
      const Mesh fused = FuseCasters(casters, views, proxy, model.sun_direction, model.up, fusion);
      MarkFused(pointers, fused);
      std::printf("%s: fused caster %zu triangles\n", outs[s].c_str(), fused.triangle_count());
    }

    if (!hybrid_dir.empty()) {
      // B's fused caster with the fusion's decisions of A wherever a triangle is in both runs'
      // relight sheets (the "vote" class below takes A's side; every other difference stays B's),
      // stamped for hybrid_dir's layers (a copy of OUT_B): `sunshift eval SCENE DIR` against B's
      // layers through A's and B's casters says how much of the casters' effect the votes are.
      Mesh hybrid;
      std::vector<Eigen::RowVector3f> vertices;
      std::vector<Eigen::RowVector3i> triangles;
      for (size_t k = 0; k < n_views; ++k) {
        const Side& a = sides[k][0];
        const Side& b = sides[k][1];
        std::map<int32_t, std::vector<uint8_t>> a_keep;  // pixel → A's fusion decisions, in order
        for (size_t t = 0; t < a.sheet.triangle_pixel.size(); ++t) a_keep[a.sheet.triangle_pixel[t]].push_back(a.fused_keep[t]);
        std::map<int32_t, size_t> seen;
        for (size_t t = 0; t < b.sheet.triangle_pixel.size(); ++t) {
          const int32_t pixel = b.sheet.triangle_pixel[t];
          const size_t j = seen[pixel]++;
          const auto it = a_keep.find(pixel);
          const bool keep = it != a_keep.end() && j < it->second.size() ? it->second[j] != 0 : b.fused_keep[t] != 0;
          if (!keep) continue;
          Eigen::RowVector3i tri;
          for (int c = 0; c < 3; ++c) {
            tri[c] = static_cast<int>(vertices.size());
            vertices.push_back(b.sheet.mesh.vertices.row(b.sheet.mesh.triangles(static_cast<Eigen::Index>(t), c)));
          }
          triangles.push_back(tri);
        }
      }
      hybrid.vertices.resize(static_cast<Eigen::Index>(vertices.size()), 3);
      for (size_t i = 0; i < vertices.size(); ++i) hybrid.vertices.row(static_cast<Eigen::Index>(i)) = vertices[i];
      hybrid.triangles.resize(static_cast<Eigen::Index>(triangles.size()), 3);
      for (size_t i = 0; i < triangles.size(); ++i) hybrid.triangles.row(static_cast<Eigen::Index>(i)) = triangles[i];
      const LayersFingerprints layers = FingerprintLayersFiles(scene, (fs::path(hybrid_dir) / "layers").string());
      const FusionOptions fusion = FusionOptionsOf(ReadLightingModel((fs::path(hybrid_dir) / "lighting.json").string()));
      WriteFusedCaster(hybrid_dir, hybrid, FusionCounts(),
                       FusedCasterFingerprint(scene, model.sun_direction, model.up, layers, fusion), layers);
      std::printf("hybrid (B's casters, A's fusion votes): %zu triangles -> %s/casters/fused.ply\n",
                  hybrid.triangle_count(), hybrid_dir.c_str());
    }
    const char* kClasses[] = {"mask", "distance", "carving", "on_proxy", "vote"};
    constexpr int kClassCount = 5;
    // v bins of the block's shadow pixels (side A's layers, then B's): < .5, .5-.8, >= .8 (label shadow).
    json report = json::object();
    std::map<std::string, std::array<size_t, 2>> total;  // class → {A only, B only}
    std::map<std::string, std::array<size_t, 3>> v_bins;
    size_t mask_px_total = 0, proxy_flips_total = 0;
    std::array<size_t, 4> lit_side_v{0, 0, 0, 0}, changed_cos{0, 0, 0, 0}, lit_cos{0, 0, 0, 0};
    json per_view = json::array();
    for (size_t k = 0; k < n_views; ++k) {
      const View& view = scene.views[k];
      const int w = view.camera.width();
      const Side& a = sides[k][0];
      const Side& b = sides[k][1];
      const size_t n_pixels = a.built.shadow_mask.pixel_count();
      size_t mask_px = 0;
      // v of the pixels whose mask differs, in the side that calls them lit: < .8 (labelled shadow
      // elsewhere), .8-.9, .9-.98, >= .98.
      for (size_t p = 0; p < n_pixels; ++p) {
        const bool ma = a.built.shadow_mask.values()[p], mb = b.built.shadow_mask.values()[p];
        if (ma == mb) continue;
        const float v = (ma ? b : a).layers.visibility.values()[p];
        ++lit_side_v[v < 0.8f ? 0 : v < 0.9f ? 1 : v < 0.98f ? 2 : 3];
      }
      // n·ω of the sun-facing pixels whose mask differs, and of all lit ones: < .1, .1-.3, .3-.6, >= .6.
      for (size_t p = 0; p < n_pixels; ++p) {
        if (!geometry[k].covered.values()[p]) continue;
        const float c = Eigen::Map<const Eigen::Vector3f>(geometry[k].normal_world.data() + 3 * p)
                            .dot(model.sun_direction.cast<float>());
        if (!(c > 0.0f)) continue;
        const int bin = c < 0.1f ? 0 : c < 0.3f ? 1 : c < 0.6f ? 2 : 3;
        const bool ma = a.built.shadow_mask.values()[p], mb = b.built.shadow_mask.values()[p];
        if (ma != mb) ++changed_cos[bin];
        if (!ma) ++lit_cos[bin];
      }
      std::vector<uint8_t> mask_diff(n_pixels, 0), distance_diff(n_pixels, 0);
      for (size_t p = 0; p < n_pixels; ++p) {
        const bool ma = a.built.shadow_mask.values()[p], mb = b.built.shadow_mask.values()[p];
        mask_diff[p] = ma != mb;
        mask_px += mask_diff[p];
        const float da = a.built.caster_distance.values()[p], db = b.built.caster_distance.values()[p];
        distance_diff[p] = ma && mb && std::abs(da - db) > 0.01f * std::max(da, db);
      }
      const auto block_has = [&](const std::vector<uint8_t>& flag, int32_t pixel) {
        const int x = pixel % w, y = pixel / w;
        for (int j = 0; j < 4; ++j) {
          const size_t q = static_cast<size_t>(y + (j >> 1)) * w + x + (j & 1);
          if (q < n_pixels && flag[q]) return true;
        }
        return false;
      };
      const auto bin_v = [&](const std::string& cls, int32_t pixel, const Side& side) {
        const int x = pixel % w, y = pixel / w;
        for (int j = 0; j < 4; ++j) {
          const size_t q = static_cast<size_t>(y + (j >> 1)) * w + x + (j & 1);
          if (q >= n_pixels || !side.built.shadow_mask.values()[q]) continue;
          const float v = side.layers.visibility.values()[q];
          ++v_bins[cls][v < 0.5f ? 0 : v < 0.8f ? 1 : 2];
        }
      };
      std::map<std::string, std::array<size_t, 2>> counts;
      const std::map<int32_t, int> built[2] = {TrianglesByPixel(a.built), TrianglesByPixel(b.built)};
      const std::map<int32_t, int> sheet[2] = {TrianglesByPixel(a.sheet), TrianglesByPixel(b.sheet)};
      const std::map<int32_t, int> fused[2] = {TrianglesByPixel(a.sheet, &a.fused_keep),
                                               TrianglesByPixel(b.sheet, &b.fused_keep)};
      for (int s = 0; s < 2; ++s) {
        const Side& side = s == 0 ? a : b;
        const std::map<int32_t, int>& other_built = built[1 - s];
        const std::map<int32_t, int>& other_sheet = sheet[1 - s];
        for (const auto& [pixel, n] : fused[s]) {
          const auto lookup = [](const std::map<int32_t, int>& m, int32_t p) {
            const auto it = m.find(p);
            return it == m.end() ? 0 : it->second;
          };
          const int missing = n - lookup(fused[1 - s], pixel);
          if (missing <= 0) continue;
          std::string cls;
          if (lookup(other_built, pixel) < n)
            cls = block_has(mask_diff, pixel) ? "mask" : block_has(distance_diff, pixel) ? "distance" : "carving";
          else if (lookup(other_sheet, pixel) < n)
            cls = "on_proxy";
          else
            cls = "vote";
          counts[cls][s] += static_cast<size_t>(missing);
          total[cls][s] += static_cast<size_t>(missing);
          bin_v(cls, pixel, side);
        }
      }
      size_t proxy_flips = 0;
      for (size_t t = 0; t < a.proxy_lit.size(); ++t) proxy_flips += (a.proxy_lit[t] <= 3) != (b.proxy_lit[t] <= 3);
      mask_px_total += mask_px;
      proxy_flips_total += proxy_flips;
      json entry = {{"name", view.name}, {"mask_px", mask_px}, {"proxy_shadowing_flips", proxy_flips}};
      std::printf("%-10s mask px %5zu  proxy flips %4zu ", view.name.c_str(), mask_px, proxy_flips);
      for (int c = 0; c < kClassCount; ++c) {
        const auto it = counts.find(kClasses[c]);
        const std::array<size_t, 2> n = it == counts.end() ? std::array<size_t, 2>{0, 0} : it->second;
        entry[kClasses[c]] = {n[0], n[1]};
        std::printf(" %s %zu/%zu", kClasses[c], n[0], n[1]);
      }
      std::printf("\n");
      per_view.push_back(entry);
    }
    std::printf("total: mask px %zu, proxy-shadowing flips %zu; fused triangles only in A / only in B:\n",
                mask_px_total, proxy_flips_total);
    std::printf("mask-changed pixels, v where lit: < .8 %zu, .8-.9 %zu, .9-.98 %zu, >= .98 %zu\n", lit_side_v[0],
                lit_side_v[1], lit_side_v[2], lit_side_v[3]);
    std::printf("n.w of mask-changed pixels: < .1 %zu, .1-.3 %zu, .3-.6 %zu, >= .6 %zu (all lit in A: %zu, %zu, %zu, %zu)\n",
                changed_cos[0], changed_cos[1], changed_cos[2], changed_cos[3], lit_cos[0], lit_cos[1], lit_cos[2],
                lit_cos[3]);
    json totals = json::object();
    for (int c = 0; c < kClassCount; ++c) {
      const std::array<size_t, 2> n = total.count(kClasses[c]) ? total[kClasses[c]] : std::array<size_t, 2>{0, 0};
      const std::array<size_t, 3> v = v_bins.count(kClasses[c]) ? v_bins[kClasses[c]] : std::array<size_t, 3>{0, 0, 0};
      std::printf("  %-9s %6zu / %6zu   block shadow px v<.5 %zu, .5-.8 %zu, >=.8 %zu\n", kClasses[c], n[0], n[1],
                  v[0], v[1], v[2]);
      totals[kClasses[c]] = {{"only_a", n[0]}, {"only_b", n[1]}, {"v_bins", v}};
    }
    report = {{"views", per_view}, {"totals", totals}, {"mask_px", mask_px_total}, {"mask_px_lit_v", lit_side_v},
              {"proxy_shadowing_flips", proxy_flips_total}};
    if (!json_path.empty()) std::ofstream(json_path) << report.dump(2) << "\n";
  } catch (const std::exception& e) {
    std::fprintf(stderr, "caster_sensitivity: %s\n", e.what());
    return 1;
  }
  return 0;
}
