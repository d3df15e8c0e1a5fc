#include "intrinsic/segmentation.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <utility>

#include "core/error.h"

namespace sunshift {

Eigen::Vector3f LinearRgbToLab(float r, float g, float b, float white_level) {
  // sRGB primaries, D65 (IEC 61966-2-1), XYZ normalised so that white has Y = 1.
  const float s = white_level > 0 ? 1.0f / white_level : 1.0f;
  r = std::max(r, 0.0f) * s;
  g = std::max(g, 0.0f) * s;
  b = std::max(b, 0.0f) * s;
  const float x = (0.4124564f * r + 0.3575761f * g + 0.1804375f * b) / 0.95047f;
  const float y = 0.2126729f * r + 0.7151522f * g + 0.0721750f * b;
  const float z = (0.0193339f * r + 0.1191920f * g + 0.9503041f * b) / 1.08883f;
  // CIE 1976: cube root above (6/29)³, linear segment below.
  const auto f = [](float t) {
    constexpr float kDelta = 6.0f / 29.0f;
    return t > kDelta * kDelta * kDelta ? std::cbrt(t) : t / (3.0f * kDelta * kDelta) + 4.0f / 29.0f;
  };
  const float fx = f(x), fy = f(y), fz = f(z);
  return {116.0f * fy - 16.0f, 500.0f * (fx - fy), 200.0f * (fy - fz)};
}

namespace {

// Input checks shared by both segmenters; returns the validity of every pixel (mask and finite).
std::vector<uint8_t> ValidPixels(const Image& linear_rgb, const Mask& mask, const char* what) {
  if (linear_rgb.channels() < 3)
    throw Error(Format(what, ": image must have at least 3 channels (linear RGB), got ", linear_rgb.channels()));
  if (!mask.empty() && (!mask.SameSize(linear_rgb) || mask.channels() != 1))
    throw Error(Format(what, ": mask is ", mask.width(), "x", mask.height(), "x", mask.channels(), ", expected ",
                       linear_rgb.width(), "x", linear_rgb.height(), "x1"));
  const int w = linear_rgb.width(), h = linear_rgb.height();
  std::vector<uint8_t> valid(linear_rgb.pixel_count());
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const float* p = linear_rgb.pixel(x, y);
      const bool finite = std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]);
      valid[static_cast<size_t>(y) * w + x] = finite && (mask.empty() || mask.at(x, y) != 0);
    }
  return valid;
}

// Lab of every valid pixel, planar (L, a, b planes of N floats each), scaled by `scale`.
std::vector<float> LabPlanes(const Image& linear_rgb, const std::vector<uint8_t>& valid, float white_level,
                             float scale) {
  const size_t n = linear_rgb.pixel_count();
  std::vector<float> lab(3 * n, 0.0f);
  const int w = linear_rgb.width();
  tbb::parallel_for(tbb::blocked_range<int>(0, linear_rgb.height()), [&](const tbb::blocked_range<int>& rows) {
    for (int y = rows.begin(); y < rows.end(); ++y)
      for (int x = 0; x < w; ++x) {
        const size_t i = static_cast<size_t>(y) * w + x;
        if (!valid[i]) continue;
        const float* p = linear_rgb.pixel(x, y);
        const Eigen::Vector3f v = LinearRgbToLab(p[0], p[1], p[2], white_level) * scale;
        lab[i] = v[0];
        lab[n + i] = v[1];
        lab[2 * n + i] = v[2];
      }
  });
  return lab;
}

struct UnionFind {
  explicit UnionFind(size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  int Find(int i) {
    while (parent[i] != i) i = parent[i] = parent[parent[i]];
    return i;
  }
  // The smaller root becomes the parent, so the result does not depend on the call order.
  void Union(int a, int b) {
    a = Find(a);
    b = Find(b);
    if (a == b) return;
    if (a < b) std::swap(a, b);
    parent[a] = b;
  }
  std::vector<int> parent;
};

// Renumbers region ids (any non-negative ints, -1 kept) to 0..count-1 in raster order.
int CompactLabels(std::vector<int>* labels) {
  std::vector<int> remap;
  int count = 0;
  int max_id = -1;
  for (int v : *labels) max_id = std::max(max_id, v);
  remap.assign(static_cast<size_t>(max_id + 1), -1);
  for (int& v : *labels) {
    if (v < 0) continue;
    if (remap[v] < 0) remap[v] = count++;
    v = remap[v];
  }
  return count;
}

// From a per-pixel region id (compact, -1 excluded): merges regions smaller than min_size into the
// adjacent region with the closest mean feature (planar 3-vector per pixel), repeating until no
// small region with a neighbour is left. Regions with no neighbour (islands in the mask) stay.
Segmentation FinishRegions(std::vector<int> labels, int count, const std::vector<float>& feature, int w, int h,
                           int min_size) {
  const size_t n = labels.size();
  for (int pass = 0; pass < 64 && min_size > 1; ++pass) {
    std::vector<int> size(count, 0);
    std::vector<double> sum(3 * static_cast<size_t>(count), 0.0);
    for (size_t i = 0; i < n; ++i) {
      const int r = labels[i];
      if (r < 0) continue;
      ++size[r];
      for (int c = 0; c < 3; ++c) sum[3 * r + c] += feature[c * n + i];
    }
    bool any_small = false;
    for (int r = 0; r < count && !any_small; ++r) any_small = size[r] < min_size;
    if (!any_small) break;

    std::vector<std::pair<int, int>> pairs;
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const size_t i = static_cast<size_t>(y) * w + x;
        const int a = labels[i];
        if (a < 0) continue;
        if (x + 1 < w && labels[i + 1] >= 0 && labels[i + 1] != a)
          pairs.emplace_back(std::min(a, labels[i + 1]), std::max(a, labels[i + 1]));
        if (y + 1 < h && labels[i + w] >= 0 && labels[i + w] != a)
          pairs.emplace_back(std::min(a, labels[i + w]), std::max(a, labels[i + w]));
      }
    std::sort(pairs.begin(), pairs.end());
    pairs.erase(std::unique(pairs.begin(), pairs.end()), pairs.end());
    std::vector<std::vector<int>> adjacent(count);
    for (const auto& [a, b] : pairs) {
      adjacent[a].push_back(b);
      adjacent[b].push_back(a);
    }

    std::vector<int> order(count);
    std::iota(order.begin(), order.end(), 0);
    std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return size[a] < size[b]; });
    std::vector<int> parent(count);
    std::iota(parent.begin(), parent.end(), 0);
    const auto find = [&](int r) {
      while (parent[r] != r) r = parent[r] = parent[parent[r]];
      return r;
    };
    bool merged = false;
    for (int r : order) {
      if (size[r] >= min_size) break;  // sorted by size; merged sizes only grow
      if (find(r) != r) continue;
      int best = -1;
      double best_distance = std::numeric_limits<double>::infinity();
      for (int q0 : adjacent[r]) {
        const int q = find(q0);
        if (q == r) continue;
        double d = 0;
        for (int c = 0; c < 3; ++c) {
          const double diff = sum[3 * r + c] / size[r] - sum[3 * q + c] / size[q];
          d += diff * diff;
        }
        if (d < best_distance || (d == best_distance && q < best)) {
          best_distance = d;
          best = q;
        }
      }
      if (best < 0) continue;
      parent[r] = best;
      size[best] += size[r];
      for (int c = 0; c < 3; ++c) sum[3 * best + c] += sum[3 * r + c];
      merged = true;
    }
    if (!merged) break;
    for (int& v : labels)
      if (v >= 0) v = find(v);
    count = CompactLabels(&labels);
  }

  Segmentation out;
  out.labels.Resize(w, h, 1, -1);
  count = CompactLabels(&labels);
  std::copy(labels.begin(), labels.end(), out.labels.data());
  out.count = count;
  return out;
}

// Connected components (4-neighbours) of pixels for which `same(i, j)` holds; -1 where invalid.
template <typename Same>
std::pair<std::vector<int>, int> Components(const std::vector<uint8_t>& valid, int w, int h, Same same) {
  const size_t n = valid.size();
  UnionFind sets(n);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const size_t i = static_cast<size_t>(y) * w + x;
      if (!valid[i]) continue;
      if (x + 1 < w && valid[i + 1] && same(i, i + 1)) sets.Union(static_cast<int>(i), static_cast<int>(i + 1));
      if (y + 1 < h && valid[i + w] && same(i, i + w)) sets.Union(static_cast<int>(i), static_cast<int>(i + w));
    }
  std::vector<int> labels(n, -1);
  for (size_t i = 0; i < n; ++i)
    if (valid[i]) labels[i] = sets.Find(static_cast<int>(i));
  const int count = CompactLabels(&labels);
  return {std::move(labels), count};
}

}  // namespace

Segmentation MeanShiftSegment(const Image& linear_rgb, const Mask& mask, const MeanShiftOptions& options) {
  if (!(options.spatial_bandwidth_px >= 1) || !(options.range_bandwidth_lab > 0))
    throw Error(Format("mean-shift: bandwidths must be h_s >= 1 px and h_r > 0, got ", options.spatial_bandwidth_px,
                       " and ", options.range_bandwidth_lab));
  if (options.max_iterations < 1 || options.tile_px < 1)
    throw Error("mean-shift: max_iterations and tile_px must be positive");
  const std::vector<uint8_t> valid = ValidPixels(linear_rgb, mask, "mean-shift");
  const int w = linear_rgb.width(), h = linear_rgb.height();
  const size_t n = valid.size();
  // Range coordinates in units of h_r; spatial ones stay in pixels and are compared to h_s.
  const std::vector<float> lab =
      LabPlanes(linear_rgb, valid, options.white_level, static_cast<float>(1.0 / options.range_bandwidth_lab));
  // Invalid pixels sit far outside every range ball, so the kernel loop needs no validity test.
  std::vector<float> lab_far = lab;
  for (size_t i = 0; i < n; ++i)
    if (!valid[i]) lab_far[i] = 1e9f;
  const float* lab_l = lab_far.data();
  const float* lab_a = lab_far.data() + n;
  const float* lab_b = lab_far.data() + 2 * n;
  struct Lab {
    float l, a, b;
  };

  const float hs = static_cast<float>(options.spatial_bandwidth_px);
  const float hs2 = hs * hs;
  const float inv_hs2 = 1.0f / hs2;
  const float basin2 = static_cast<float>(options.basin_radius * options.basin_radius);
  const float tol2 = static_cast<float>(options.tolerance * options.tolerance);

  // Mode (range part, units of h_r) per pixel. state: 0 not done, 1 has its mode, 2 on the current
  // trajectory's basin list. The speed-up only reads and writes pixels of the trajectory's own tile,
  // so tiles are independent and the result does not depend on scheduling.
  std::vector<Lab> mode(n, Lab{0, 0, 0});
  std::vector<uint8_t> state(n, 0);
  const int tile = options.tile_px;
  const int tiles_x = (w + tile - 1) / tile, tiles_y = (h + tile - 1) / tile;

  tbb::parallel_for(tbb::blocked_range<int>(0, tiles_x * tiles_y), [&](const tbb::blocked_range<int>& range) {
    std::vector<size_t> basin;
    for (int t = range.begin(); t < range.end(); ++t) {
      const int tx0 = (t % tiles_x) * tile, ty0 = (t / tiles_x) * tile;
      const int tx1 = std::min(w, tx0 + tile), ty1 = std::min(h, ty0 + tile);
      const auto in_tile = [&](int x, int y) { return x >= tx0 && x < tx1 && y >= ty0 && y < ty1; };
      for (int py = ty0; py < ty1; ++py)
        for (int px = tx0; px < tx1; ++px) {
          const size_t p = static_cast<size_t>(py) * w + px;
          if (!valid[p] || state[p] != 0) continue;
          basin.assign(1, p);
          state[p] = 2;
          float yx = static_cast<float>(px), yy = static_cast<float>(py);
          Lab y{lab_l[p], lab_a[p], lab_b[p]};
          for (int it = 0; it < options.max_iterations; ++it) {
            // Flat kernels: spatial disk of radius h_s (row by row) × range ball of radius 1.
            float sx = 0, sy = 0, sl = 0, sa = 0, sb = 0, count = 0;
            const int qy0 = std::max(0, static_cast<int>(std::ceil(yy - hs)));
            const int qy1 = std::min(h - 1, static_cast<int>(std::floor(yy + hs)));
            for (int qy = qy0; qy <= qy1; ++qy) {
              const float dy = static_cast<float>(qy) - yy;
              const float half = std::sqrt(std::max(0.0f, hs2 - dy * dy));
              const int qx0 = std::max(0, static_cast<int>(std::ceil(yx - half)));
              const int qx1 = std::min(w - 1, static_cast<int>(std::floor(yx + half)));
              const size_t row = static_cast<size_t>(qy) * w;
              float row_count = 0;
              for (int qx = qx0; qx <= qx1; ++qx) {
                const size_t q = row + qx;
                const float fl = lab_l[q], fa = lab_a[q], fb = lab_b[q];
                const float dl = fl - y.l, da = fa - y.a, db = fb - y.b;
                const float in = dl * dl + da * da + db * db < 1.0f ? 1.0f : 0.0f;
                sx += in * static_cast<float>(qx);
                sl += in * fl;
                sa += in * fa;
                sb += in * fb;
                row_count += in;
              }
              sy += row_count * static_cast<float>(qy);
              count += row_count;
            }
            // Pixels close to the trajectory in the joint space will climb to the same mode.
            if (basin2 > 0) {
              const float reach = hs * static_cast<float>(options.basin_radius);
              for (int qy = std::max(ty0, static_cast<int>(std::ceil(yy - reach)));
                   qy <= std::min(ty1 - 1, static_cast<int>(std::floor(yy + reach))); ++qy) {
                const float dy = static_cast<float>(qy) - yy;
                for (int qx = std::max(tx0, static_cast<int>(std::ceil(yx - reach)));
                     qx <= std::min(tx1 - 1, static_cast<int>(std::floor(yx + reach))); ++qx) {
                  const size_t q = static_cast<size_t>(qy) * w + qx;
                  if (state[q] != 0) continue;
                  const float dx = static_cast<float>(qx) - yx;
                  const float dl = lab_l[q] - y.l, da = lab_a[q] - y.a, db = lab_b[q] - y.b;
                  const float dr2 = dl * dl + da * da + db * db;
                  if ((dx * dx + dy * dy) * inv_hs2 + dr2 < basin2) {
                    state[q] = 2;
                    basin.push_back(q);
                  }
                }
              }
            }
            if (count == 0) break;  // cannot happen from a pixel start; guards the division
            const float inv = 1.0f / count;
            const float mx = sx * inv, my = sy * inv;
            const Lab m{sl * inv, sa * inv, sb * inv};
            const float step2 = ((mx - yx) * (mx - yx) + (my - yy) * (my - yy)) * inv_hs2 + (m.l - y.l) * (m.l - y.l) +
                                (m.a - y.a) * (m.a - y.a) + (m.b - y.b) * (m.b - y.b);
            yx = mx, yy = my, y = m;
            if (step2 < tol2) break;
            // Landed on a pixel whose mode is known and close in colour: that is our mode too.
            const int rx = static_cast<int>(std::lround(yx)), ry = static_cast<int>(std::lround(yy));
            if (basin2 > 0 && in_tile(rx, ry)) {
              const size_t r = static_cast<size_t>(ry) * w + rx;
              if (state[r] == 1) {
                const Lab& e = mode[r];
                if ((e.l - y.l) * (e.l - y.l) + (e.a - y.a) * (e.a - y.a) + (e.b - y.b) * (e.b - y.b) < basin2) {
                  y = e;
                  break;
                }
              }
            }
          }
          for (size_t q : basin) {
            mode[q] = y;
            state[q] = 1;
          }
        }
    }
  });

  const float connect2 = static_cast<float>(options.connect_distance * options.connect_distance);
  auto [labels, count] = Components(valid, w, h, [&](size_t i, size_t j) {
    const float dl = mode[i].l - mode[j].l, da = mode[i].a - mode[j].a, db = mode[i].b - mode[j].b;
    return dl * dl + da * da + db * db < connect2;
  });
  std::vector<float> mode_planes(3 * n);
  for (size_t i = 0; i < n; ++i) {
    mode_planes[i] = mode[i].l;
    mode_planes[n + i] = mode[i].a;
    mode_planes[2 * n + i] = mode[i].b;
  }
  return FinishRegions(std::move(labels), count, mode_planes, w, h, options.min_region_px);
}

Segmentation SlicSegment(const Image& linear_rgb, const Mask& mask, const SlicOptions& options) {
  if (options.region_size_px < 2 || !(options.compactness > 0) || options.iterations < 1)
    throw Error(Format("SLIC: need region_size_px >= 2, compactness > 0, iterations >= 1; got ", options.region_size_px,
                       ", ", options.compactness, ", ", options.iterations));
  const std::vector<uint8_t> valid = ValidPixels(linear_rgb, mask, "SLIC");
  const int w = linear_rgb.width(), h = linear_rgb.height();
  const size_t n = valid.size();
  const std::vector<float> lab = LabPlanes(linear_rgb, valid, options.white_level, 1.0f);
  const int step = options.region_size_px;
  const int cells_x = std::max(1, (w + step - 1) / step), cells_y = std::max(1, (h + step - 1) / step);

  // One centre per grid cell (x, y, L, a, b); cells without a valid pixel have none (x < 0).
  struct Centre {
    float x = -1, y = 0, l = 0, a = 0, b = 0;
  };
  std::vector<Centre> centres(static_cast<size_t>(cells_x) * cells_y);
  const auto gradient = [&](int x, int y) {
    // Squared Lab gradient by central differences; invalid neighbours count as the pixel itself.
    const size_t i = static_cast<size_t>(y) * w + x;
    const auto at = [&](int qx, int qy) {
      qx = std::clamp(qx, 0, w - 1), qy = std::clamp(qy, 0, h - 1);
      const size_t q = static_cast<size_t>(qy) * w + qx;
      return valid[q] ? q : i;
    };
    float g = 0;
    for (int c = 0; c < 3; ++c) {
      const float gx = lab[c * n + at(x + 1, y)] - lab[c * n + at(x - 1, y)];
      const float gy = lab[c * n + at(x, y + 1)] - lab[c * n + at(x, y - 1)];
      g += gx * gx + gy * gy;
    }
    return g;
  };
  for (int cy = 0; cy < cells_y; ++cy)
    for (int cx = 0; cx < cells_x; ++cx) {
      const int x0 = cx * step, y0 = cy * step;
      const int x1 = std::min(w, x0 + step), y1 = std::min(h, y0 + step);
      const int mx = (x0 + x1 - 1) / 2, my = (y0 + y1 - 1) / 2;
      // Start at the cell centre, or the valid pixel of the cell closest to it; then move to the
      // lowest gradient of its 3×3 neighbourhood (Achanta et al.), staying on valid pixels.
      int bx = -1, by = -1;
      long best = std::numeric_limits<long>::max();
      for (int y = y0; y < y1; ++y)
        for (int x = x0; x < x1; ++x) {
          if (!valid[static_cast<size_t>(y) * w + x]) continue;
          const long d = static_cast<long>(x - mx) * (x - mx) + static_cast<long>(y - my) * (y - my);
          if (d < best) best = d, bx = x, by = y;
        }
      if (bx < 0) continue;
      int sx = bx, sy = by;
      float best_gradient = gradient(bx, by);
      for (int y = std::max(0, by - 1); y <= std::min(h - 1, by + 1); ++y)
        for (int x = std::max(0, bx - 1); x <= std::min(w - 1, bx + 1); ++x) {
          if (!valid[static_cast<size_t>(y) * w + x]) continue;
          const float g = gradient(x, y);
          if (g < best_gradient) best_gradient = g, sx = x, sy = y;
        }
      const size_t i = static_cast<size_t>(sy) * w + sx;
      centres[static_cast<size_t>(cy) * cells_x + cx] = {static_cast<float>(sx), static_cast<float>(sy), lab[i],
                                                         lab[n + i], lab[2 * n + i]};
    }

  const float spatial_weight = static_cast<float>((options.compactness / step) * (options.compactness / step));
  std::vector<int> assignment(n, -1);
  for (int it = 0; it < options.iterations; ++it) {
    // Assignment: every pixel picks the closest centre among those of the 3×3 cells around its own.
    tbb::parallel_for(tbb::blocked_range<int>(0, h), [&](const tbb::blocked_range<int>& rows) {
      for (int y = rows.begin(); y < rows.end(); ++y) {
        const int cy = y / step;
        for (int x = 0; x < w; ++x) {
          const size_t i = static_cast<size_t>(y) * w + x;
          if (!valid[i]) continue;
          const int cx = x / step;
          int best = -1;
          float best_d = std::numeric_limits<float>::infinity();
          for (int ny = std::max(0, cy - 1); ny <= std::min(cells_y - 1, cy + 1); ++ny)
            for (int nx = std::max(0, cx - 1); nx <= std::min(cells_x - 1, cx + 1); ++nx) {
              const int k = ny * cells_x + nx;
              const Centre& c = centres[k];
              if (c.x < 0) continue;
              const float dl = lab[i] - c.l, da = lab[n + i] - c.a, db = lab[2 * n + i] - c.b;
              const float dx = static_cast<float>(x) - c.x, dy = static_cast<float>(y) - c.y;
              const float d = dl * dl + da * da + db * db + spatial_weight * (dx * dx + dy * dy);
              if (d < best_d) best_d = d, best = k;  // ties: the lower cell index (scan order)
            }
          assignment[i] = best;
        }
      }
    });
    // Update: each centre moves to the mean of its pixels (serial: a fixed summation order).
    std::vector<double> sums(6 * centres.size(), 0.0);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const size_t i = static_cast<size_t>(y) * w + x;
        const int k = assignment[i];
        if (k < 0) continue;
        double* s = &sums[6 * static_cast<size_t>(k)];
        s[0] += x, s[1] += y, s[2] += lab[i], s[3] += lab[n + i], s[4] += lab[2 * n + i], s[5] += 1;
      }
    for (size_t k = 0; k < centres.size(); ++k) {
      const double* s = &sums[6 * k];
      if (s[5] == 0) {
        centres[k].x = -1;  // lost all its pixels: drop it
        continue;
      }
      centres[k] = {static_cast<float>(s[0] / s[5]), static_cast<float>(s[1] / s[5]), static_cast<float>(s[2] / s[5]),
                    static_cast<float>(s[3] / s[5]), static_cast<float>(s[4] / s[5])};
    }
  }

  // Connectivity: a cluster may come out in several pieces; each piece is a segment, small ones merge.
  auto [labels, count] = Components(valid, w, h, [&](size_t i, size_t j) { return assignment[i] == assignment[j]; });
  const int min_size = options.min_region_px > 0 ? options.min_region_px : std::max(1, step * step / 4);
  return FinishRegions(std::move(labels), count, lab, w, h, min_size);
}

std::vector<SegmentStats> ComputeSegmentStats(const Segmentation& segmentation, const Image& linear_rgb,
                                              const SegmentStatsOptions& options) {
  const ImageI& labels = segmentation.labels;
  if (!labels.SameSize(linear_rgb) || linear_rgb.channels() < 3)
    throw Error(Format("segment stats: image is ", linear_rgb.width(), "x", linear_rgb.height(), "x",
                       linear_rgb.channels(), ", expected ", labels.width(), "x", labels.height(),
                       " with >= 3 channels"));
  if (options.histogram_bins < 1 || !(options.l_range[1] > options.l_range[0]) ||
      !(options.ab_range[1] > options.ab_range[0]))
    throw Error("segment stats: histogram_bins must be >= 1 and ranges increasing");
  const int bins = options.histogram_bins;
  const int w = labels.width(), h = labels.height();
  std::vector<SegmentStats> stats(segmentation.count);
  for (SegmentStats& s : stats) s.histogram.assign(3 * static_cast<size_t>(bins), 0.0f);
  std::vector<Eigen::Vector2d> position_sum(segmentation.count, Eigen::Vector2d::Zero());
  std::vector<Eigen::Vector3d> lab_sum(segmentation.count, Eigen::Vector3d::Zero());
  std::vector<std::pair<int, int>> pairs;

  const float lo[3] = {options.l_range[0], options.ab_range[0], options.ab_range[0]};
  const float hi[3] = {options.l_range[1], options.ab_range[1], options.ab_range[1]};
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const int s = labels.at(x, y);
      if (s < 0) continue;
      SUNSHIFT_CHECK(s < segmentation.count);
      SegmentStats& st = stats[s];
      ++st.pixel_count;
      position_sum[s] += Eigen::Vector2d(x, y);
      const float* p = linear_rgb.pixel(x, y);
      const Eigen::Vector3f lab = LinearRgbToLab(p[0], p[1], p[2], options.white_level);
      if (lab.allFinite()) {
        lab_sum[s] += lab.cast<double>();
        for (int c = 0; c < 3; ++c) {
          // Bin centres at lo + (j + ½)·width; linear split between the two nearest.
          const float u = std::clamp((lab[c] - lo[c]) / (hi[c] - lo[c]) * bins - 0.5f, 0.0f, bins - 1.0f);
          const int j = std::min(static_cast<int>(u), bins - 1);
          const float frac = u - j;
          st.histogram[c * bins + j] += 1.0f - frac;
          if (j + 1 < bins) st.histogram[c * bins + j + 1] += frac;
        }
      }
      if (x + 1 < w && labels.at(x + 1, y) >= 0 && labels.at(x + 1, y) != s)
        pairs.emplace_back(std::min(s, labels.at(x + 1, y)), std::max(s, labels.at(x + 1, y)));
      if (y + 1 < h && labels.at(x, y + 1) >= 0 && labels.at(x, y + 1) != s)
        pairs.emplace_back(std::min(s, labels.at(x, y + 1)), std::max(s, labels.at(x, y + 1)));
    }
  std::sort(pairs.begin(), pairs.end());
  pairs.erase(std::unique(pairs.begin(), pairs.end()), pairs.end());
  for (const auto& [a, b] : pairs) {
    stats[a].neighbours.push_back(b);
    stats[b].neighbours.push_back(a);
  }
  for (int s = 0; s < segmentation.count; ++s) {
    SegmentStats& st = stats[s];
    std::sort(st.neighbours.begin(), st.neighbours.end());
    if (st.pixel_count == 0) continue;
    st.centroid_px = (position_sum[s] / st.pixel_count).cast<float>();
    st.mean_lab = (lab_sum[s] / st.pixel_count).cast<float>();
    for (int c = 0; c < 3; ++c) {
      float total = 0;
      for (int j = 0; j < bins; ++j) total += st.histogram[c * bins + j];
      if (total > 0)
        for (int j = 0; j < bins; ++j) st.histogram[c * bins + j] /= total;
    }
  }
  return stats;
}

double ChiSquaredDistance(const std::vector<float>& h, const std::vector<float>& g) {
  if (h.size() != g.size() || h.size() % 3 != 0)
    throw Error(Format("χ² distance: histograms of ", h.size(), " and ", g.size(),
                       " bins, expected equal sizes divisible by 3"));
  double d = 0;
  for (size_t i = 0; i < h.size(); ++i) {
    const double sum = static_cast<double>(h[i]) + g[i];
    if (sum > 0) d += 0.5 * (h[i] - g[i]) * (h[i] - g[i]) / sum;
  }
  return d / 3.0;
}

}  // namespace sunshift
