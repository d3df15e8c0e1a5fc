#include "intrinsic/propagation.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <Eigen/SparseCholesky>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <vector>

#include "intrinsic/matting.h"

namespace sunshift {
namespace {

// Rows of a w-wide grid in parallel, at least kPixelsPerTask pixels a task: a V-cycle runs some 40
// such loops, most on coarse grids, and smaller tasks cost more in scheduling than they compute
// (docs/solvers.md, session 8). Every row is computed alike whatever the split: same bits.
constexpr int kPixelsPerTask = 16384;

template <typename Body>
void ForRows(int w, int h, const Body& body) {
  const int grain = std::max(8, kPixelsPerTask / std::max(1, w));
  tbb::parallel_for(tbb::blocked_range<int>(0, h, grain), [&](const tbb::blocked_range<int>& range) {
    for (int y = range.begin(); y != range.end(); ++y) body(y);
  });
}

// One grid of the hierarchy. Arrays hold rows -1 .. h (one zero row above and below) so that the
// stencil needs no bounds checks: pixel (x, y) is at (y + 1) * w + x. Horizontal edge weights
// are 0 at the right border, so the wrap-around from one row's end to the next reads a zero weight.
struct Level {
  int w = 0, h = 0;
  // The smoother is memory-bound: coefficients are floats (edge weights are dyadic, exact in float;
  // the rounded 1/A_ii keeps symmetric Gauss-Seidel SPD), iterates doubles. The finest level's
  // A u for CG is exact: its weights are 0 or 1 and A_ii is kept in double.
  std::vector<uint8_t> mask;
  std::vector<float> east, south;  // edge weights (x, y)–(x + 1, y) and (x, y)–(x, y + 1); 0: no edge
  std::vector<float> inverse;      // 1 / A_ii; 0 outside the mask (keeps u = 0 there)
  std::vector<double> diagonal;    // A_ii = Σ edge weights + d_i; 0 outside the mask
  std::vector<double> d;           // the screening diagonal
  std::vector<double> u, f, r;
  // Prolongation from the next coarser level, per pixel: weights of its own coarse pixel, the
  // horizontal and the vertical coarse neighbour on its side, and the diagonal one (bilinear
  // 9/16, 3/16, 3/16, 1/16), kept only where the coarse pixels are connected, renormalised.
  std::vector<std::array<float, 4>> prolong;

  size_t At(int x, int y) const { return static_cast<size_t>(y + 1) * w + x; }
  size_t Size() const { return static_cast<size_t>(h + 2) * w; }
};

// Geometric multigrid for A = weighted 5-point graph Laplacian + d on a masked grid.
// Coarsening 2:1 (cell-centred): a coarse pixel is in the mask if one of its 2x2 children is; a
// coarse edge weighs (sum of the fine edge weights crossing between the two blocks) / 8, which is
// the bilinear Galerkin scaling (¼·L_c) where the mask is full and 0 across a wall, so the coarse
// problem keeps the fine one's connectivity; coarse d = (sum of the children's d) / 4.
class Multigrid {
 public:
  // hierarchy = false builds the finest level only (for A u; Precondition is then unavailable).
  Multigrid(int w, int h, const std::vector<uint8_t>& mask, const std::vector<double>& d, int smoothing,
            bool hierarchy)
      : smoothing_(smoothing), hierarchy_(hierarchy) {
    Level fine;
    fine.w = w, fine.h = h;
    Allocate(&fine);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const size_t i = static_cast<size_t>(y) * w + x;
        if (!mask[i]) continue;
        fine.mask[fine.At(x, y)] = 1;
        fine.d[fine.At(x, y)] = d[i];
        if (x + 1 < w && mask[i + 1]) fine.east[fine.At(x, y)] = 1.0;
        if (y + 1 < h && mask[i + w]) fine.south[fine.At(x, y)] = 1.0;
      }
    Finish(&fine);
    levels_.push_back(std::move(fine));
    if (!hierarchy) return;
    while (Unknowns(levels_.back()) > 400 && (levels_.back().w > 1 || levels_.back().h > 1)) {
      Level coarse = Coarsen(levels_.back());
      SetProlongation(coarse, &levels_.back());
      levels_.push_back(std::move(coarse));
    }
    FactorCoarsest();
  }

  int levels() const { return static_cast<int>(levels_.size()); }

  // z = B r: one symmetric V-cycle from a zero initial guess. B is SPD: the post-smoother is the
  // adjoint of the pre-smoother, R = Pᵀ/4 with the same P, A_c is SPD, the coarsest solve is exact.
  void Precondition(const std::vector<double>& r, std::vector<double>* z) {
    SUNSHIFT_CHECK(hierarchy_);
    Level& l = levels_[0];
    for (int y = 0; y < l.h; ++y)
      std::copy(r.begin() + static_cast<ptrdiff_t>(y) * l.w, r.begin() + static_cast<ptrdiff_t>(y + 1) * l.w,
                l.f.begin() + static_cast<ptrdiff_t>(l.At(0, y)));
    std::fill(l.u.begin(), l.u.end(), 0.0);
    Cycle(0);
    for (int y = 0; y < l.h; ++y)
      std::copy(l.u.begin() + static_cast<ptrdiff_t>(l.At(0, y)), l.u.begin() + static_cast<ptrdiff_t>(l.At(0, y) + l.w),
                z->begin() + static_cast<ptrdiff_t>(y) * l.w);
  }

  // out = A u on the finest level (unpadded vectors of w * h).
  void Apply(const std::vector<double>& u, std::vector<double>* out) const {
    const Level& l = levels_[0];
    const int w = l.w, h = l.h;
    ForRows(w, h, [&](int y) {
      for (int x = 0; x < w; ++x) {
        const size_t i = static_cast<size_t>(y) * w + x, p = l.At(x, y);
        double s = l.diagonal[p] * u[i];
        if (x > 0) s -= double(l.east[p - 1]) * u[i - 1];
        if (x + 1 < w) s -= double(l.east[p]) * u[i + 1];
        if (y > 0) s -= double(l.south[p - w]) * u[i - w];
        if (y + 1 < h) s -= double(l.south[p]) * u[i + w];
        (*out)[i] = s;
      }
    });
  }

 private:
  static void Allocate(Level* l) {
    const size_t n = l->Size();
    l->mask.assign(n, 0);
    l->east.assign(n, 0.0f), l->south.assign(n, 0.0f), l->d.assign(n, 0.0);
  }

  static void Finish(Level* l) {
    const size_t n = l->Size();
    l->diagonal.assign(n, 0.0), l->inverse.assign(n, 0.0f);
    l->u.assign(n, 0.0), l->f.assign(n, 0.0), l->r.assign(n, 0.0);
    const int w = l->w;
    ForRows(l->w, l->h, [&](int y) {
      for (int x = 0; x < w; ++x) {
        const size_t p = l->At(x, y);
        if (!l->mask[p]) continue;
        const double a = double(l->east[p]) + l->east[p - 1] + l->south[p] + l->south[p - w] + l->d[p];
        l->diagonal[p] = a;
        l->inverse[p] = a > 0.0 ? static_cast<float>(1.0 / a) : 0.0f;  // a = 0: singular, excluded by the caller
      }
    });
  }

  static size_t Unknowns(const Level& l) { return static_cast<size_t>(std::count(l.mask.begin(), l.mask.end(), 1)); }

  static Level Coarsen(const Level& f) {
    Level c;
    c.w = (f.w + 1) / 2, c.h = (f.h + 1) / 2;
    Allocate(&c);
    ForRows(c.w, c.h, [&](int cy) {
      for (int cx = 0; cx < c.w; ++cx) {
        const size_t q = c.At(cx, cy);
        for (int y = 2 * cy; y < std::min(f.h, 2 * cy + 2); ++y)
          for (int x = 2 * cx; x < std::min(f.w, 2 * cx + 2); ++x) {
            const size_t p = f.At(x, y);
            if (!f.mask[p]) continue;
            c.mask[q] = 1;
            c.d[q] += 0.25 * f.d[p];
            // Fine edges leaving the block to the east / south add to the coarse edge.
            if (x % 2 == 1) c.east[q] += f.east[p] / 8.0f;
            if (y % 2 == 1) c.south[q] += f.south[p] / 8.0f;
          }
      }
    });
    Finish(&c);
    return c;
  }

  static void SetProlongation(const Level& c, Level* f) {
    f->prolong.assign(f->Size(), {0.0f, 0.0f, 0.0f, 0.0f});
    auto edge_x = [&](int x0, int y) {  // coarse edge between (x0, y) and (x0 + 1, y)
      return x0 >= 0 && x0 + 1 < c.w && y >= 0 && y < c.h && c.east[c.At(x0, y)] > 0.0;
    };
    auto edge_y = [&](int x, int y0) {
      return y0 >= 0 && y0 + 1 < c.h && x >= 0 && x < c.w && c.south[c.At(x, y0)] > 0.0;
    };
    ForRows(f->w, f->h, [&](int y) {
      for (int x = 0; x < f->w; ++x) {
        const size_t p = f->At(x, y);
        if (!f->mask[p]) continue;
        const int cx = x / 2, cy = y / 2, nx = x % 2 ? cx + 1 : cx - 1, ny = y % 2 ? cy + 1 : cy - 1;
        const bool horizontal = edge_x(std::min(cx, nx), cy), vertical = edge_y(cx, std::min(cy, ny));
        const bool diagonal = (horizontal && edge_y(nx, std::min(cy, ny))) || (vertical && edge_x(std::min(cx, nx), ny));
        std::array<float, 4> weights = {9.0f, horizontal ? 3.0f : 0.0f, vertical ? 3.0f : 0.0f, diagonal ? 1.0f : 0.0f};
        const float total = weights[0] + weights[1] + weights[2] + weights[3];
        for (float& v : weights) v /= total;
        f->prolong[p] = weights;
      }
    });
  }

  // Gauss-Seidel on the pixels with (x + y) % 2 == colour; within a colour the updates are
  // independent, so rows run in parallel and the result does not depend on the thread count.
  static void Smooth(Level& l, int colour) {
    const int w = l.w;
    ForRows(l.w, l.h, [&](int y) {
      const size_t row = l.At(0, y);
      for (int x = (colour + y) & 1; x < w; x += 2) {
        const size_t p = row + x;
        const double s = l.f[p] + double(l.east[p]) * l.u[p + 1] + double(l.east[p - 1]) * l.u[p - 1] +
                         double(l.south[p]) * l.u[p + w] + double(l.south[p - w]) * l.u[p - w];
        l.u[p] = s * double(l.inverse[p]);
      }
    });
  }

  static void Residual(Level& l) {
    const int w = l.w;
    ForRows(l.w, l.h, [&](int y) {
      const size_t row = l.At(0, y);
      for (int x = 0; x < w; ++x) {
        const size_t p = row + x;
        const double au = l.diagonal[p] * l.u[p] - double(l.east[p]) * l.u[p + 1] -
                          double(l.east[p - 1]) * l.u[p - 1] - double(l.south[p]) * l.u[p + w] -
                          double(l.south[p - w]) * l.u[p - w];
        l.r[p] = l.mask[p] ? l.f[p] - au : 0.0;
      }
    });
  }

  // coarse f = Pᵀ r / 4: each coarse pixel gathers from the 4x4 fine pixels whose stencil reaches it.
  static void Restrict(const Level& f, Level* c) {
    ForRows(c->w, c->h, [&](int cy) {
      for (int cx = 0; cx < c->w; ++cx) {
        const size_t q = c->At(cx, cy);
        double sum = 0.0;
        if (c->mask[q])
          for (int y = std::max(0, 2 * cy - 1); y <= std::min(f.h - 1, 2 * cy + 2); ++y)
            for (int x = std::max(0, 2 * cx - 1); x <= std::min(f.w - 1, 2 * cx + 2); ++x) {
              const size_t p = f.At(x, y);
              if (!f.mask[p]) continue;
              const int slot = (x / 2 == cx ? 0 : 1) + (y / 2 == cy ? 0 : 2);
              sum += f.prolong[p][slot] * f.r[p];
            }
        c->f[q] = 0.25 * sum;
      }
    });
  }

  static void Prolong(const Level& c, Level* f) {
    ForRows(f->w, f->h, [&](int y) {
      const int cy = y / 2, ny = std::clamp(y % 2 ? cy + 1 : cy - 1, 0, c.h - 1);
      for (int x = 0; x < f->w; ++x) {
        const size_t p = f->At(x, y);
        if (!f->mask[p]) continue;
        const int cx = x / 2, nx = std::clamp(x % 2 ? cx + 1 : cx - 1, 0, c.w - 1);
        const std::array<float, 4>& wt = f->prolong[p];
        f->u[p] += wt[0] * c.u[c.At(cx, cy)] + wt[1] * c.u[c.At(nx, cy)] + wt[2] * c.u[c.At(cx, ny)] +
                   wt[3] * c.u[c.At(nx, ny)];
      }
    });
  }

  void Cycle(int level) {
    Level& l = levels_[level];
    if (level + 1 == levels()) {
      SolveCoarsest();
      return;
    }
    for (int s = 0; s < smoothing_; ++s) Smooth(l, 0), Smooth(l, 1);
    Residual(l);
    Level& c = levels_[level + 1];
    Restrict(l, &c);
    std::fill(c.u.begin(), c.u.end(), 0.0);
    Cycle(level + 1);
    Prolong(c, &l);
    for (int s = 0; s < smoothing_; ++s) Smooth(l, 1), Smooth(l, 0);  // the adjoint order: symmetric
  }

  void FactorCoarsest() {
    const Level& l = levels_.back();
    coarse_index_.assign(l.Size(), -1);
    int n = 0;
    for (size_t p = 0; p < l.Size(); ++p)
      if (l.mask[p]) coarse_index_[p] = n++;
    std::vector<Eigen::Triplet<double>> entries;
    for (int y = 0; y < l.h; ++y)
      for (int x = 0; x < l.w; ++x) {
        const size_t p = l.At(x, y);
        if (!l.mask[p]) continue;
        entries.emplace_back(coarse_index_[p], coarse_index_[p], l.diagonal[p]);
        if (l.east[p] > 0.0) {
          entries.emplace_back(coarse_index_[p], coarse_index_[p + 1], -double(l.east[p]));
          entries.emplace_back(coarse_index_[p + 1], coarse_index_[p], -double(l.east[p]));
        }
        if (l.south[p] > 0.0) {
          entries.emplace_back(coarse_index_[p], coarse_index_[p + l.w], -double(l.south[p]));
          entries.emplace_back(coarse_index_[p + l.w], coarse_index_[p], -double(l.south[p]));
        }
      }
    Eigen::SparseMatrix<double> a(n, n);
    a.setFromTriplets(entries.begin(), entries.end());
    coarse_solver_.compute(a);
    coarse_direct_ = coarse_solver_.info() == Eigen::Success;
    coarse_rhs_.resize(n);
  }

  void SolveCoarsest() {
    Level& l = levels_.back();
    if (coarse_direct_) {
      for (size_t p = 0; p < l.Size(); ++p)
        if (coarse_index_[p] >= 0) coarse_rhs_[coarse_index_[p]] = l.f[p];
      const Eigen::VectorXd solution = coarse_solver_.solve(coarse_rhs_);
      for (size_t p = 0; p < l.Size(); ++p)
        if (coarse_index_[p] >= 0) l.u[p] = solution[coarse_index_[p]];
      return;
    }
    // The factorisation failed (not expected: every coarse component carries d > 0): symmetric sweeps.
    std::fill(l.u.begin(), l.u.end(), 0.0);
    for (int s = 0; s < 50; ++s) Smooth(l, 0), Smooth(l, 1);
    for (int s = 0; s < 50; ++s) Smooth(l, 1), Smooth(l, 0);
  }

  int smoothing_;
  bool hierarchy_;
  std::vector<Level> levels_;
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> coarse_solver_;
  std::vector<int> coarse_index_;
  Eigen::VectorXd coarse_rhs_;
  bool coarse_direct_ = false;
};

void CheckMask(const char* what, const Mask& mask, int w, int h) {
  if (mask.channels() != 1 || mask.width() != w || mask.height() != h)
    throw Error(Format(what, " must be a ", w, "x", h, " one-channel mask, got ", mask.width(), "x", mask.height(), "x",
                       mask.channels()));
}

}  // namespace

// ---------------------------------------------------------------------------------------------
PoissonResult SolveScreenedPoisson(const Mask& domain, const Image& diagonal, const Image& rhs,
                                   const ScreenedPoissonOptions& options, const Image* initial) {
  const int w = domain.width(), h = domain.height(), nc = rhs.channels();
  CheckMask("screened Poisson domain", domain, w, h);
  if (diagonal.channels() != 1 || !diagonal.SameSize(domain))
    throw Error(Format("screened Poisson diagonal must be ", w, "x", h, "x1"));
  if (nc < 1 || !rhs.SameSize(domain)) throw Error(Format("screened Poisson right-hand side must be ", w, "x", h));
  if (initial && (!initial->SameSize(domain) || initial->channels() != nc))
    throw Error(Format("screened Poisson warm start must be ", w, "x", h, "x", nc));
  if (!(options.tolerance > 0.0) || options.max_iterations < 1 || options.cg_max_iterations < 1 || options.smoothing < 1)
    throw Error("screened Poisson options: tolerance > 0, iteration caps >= 1 and smoothing >= 1 expected");
  const size_t n = static_cast<size_t>(w) * h;
  for (size_t i = 0; i < n; ++i) {
    if (!domain.data()[i]) continue;
    const float d = diagonal.data()[i];
    if (!std::isfinite(d) || d < 0.0f)
      throw Error(Format("screened Poisson diagonal must be finite and >= 0, got ", d, " at pixel (", i % w, ", ",
                         i / w, ")"));
    for (int c = 0; c < nc; ++c) {
      if (!std::isfinite(rhs.data()[i * nc + c]))
        throw Error(Format("screened Poisson right-hand side is not finite at pixel (", i % w, ", ", i / w, ")"));
      if (initial && !std::isfinite(initial->data()[i * nc + c]))
        throw Error(Format("screened Poisson warm start is not finite at pixel (", i % w, ", ", i / w, ")"));
    }
  }

  PoissonResult result;
  result.solution.Resize(w, h, nc, 0.0f);
  result.singular.Resize(w, h, 1, 0);

  // Unknowns: domain pixels outside singular components (4-connected, d = 0 everywhere).
  std::vector<uint8_t> mask(n, 0);
  std::vector<double> diag(n, 0.0);
  std::vector<int> component(n, -1), queue;
  bool all_screened = true;  // d > 0 everywhere: no singular component, no search
  for (size_t i = 0; i < n; ++i)
    if (domain.data()[i]) {
      mask[i] = 1;
      diag[i] = diagonal.data()[i];
      all_screened = all_screened && diag[i] > 0.0;
    }
  for (size_t seed = 0; seed < n && !all_screened; ++seed) {
    if (!domain.data()[seed] || component[seed] >= 0) continue;
    queue.assign(1, static_cast<int>(seed));
    component[seed] = static_cast<int>(seed);
    bool regular = false;
    for (size_t head = 0; head < queue.size(); ++head) {
      const int i = queue[head], x = i % w, y = i / w;
      regular |= diagonal.data()[i] > 0.0f;
      const int neighbours[4][2] = {{x - 1, y}, {x + 1, y}, {x, y - 1}, {x, y + 1}};
      for (const auto& nb : neighbours) {
        if (nb[0] < 0 || nb[1] < 0 || nb[0] >= w || nb[1] >= h) continue;
        const int j = nb[1] * w + nb[0];
        if (domain.data()[j] && component[j] < 0) {
          component[j] = static_cast<int>(seed);
          queue.push_back(j);
        }
      }
    }
    if (!regular)
      for (int i : queue) {
        mask[i] = 0;
        result.singular.data()[i] = 1;
        ++result.singular_pixels;
      }
  }
  const size_t unknowns = static_cast<size_t>(std::count(mask.begin(), mask.end(), 1));
  if (unknowns == 0) {
    result.converged = true;
    result.message = Format("no regular unknown (", result.singular_pixels, " singular pixels set to 0)");
    return result;
  }

  // The finest level gives A u for CG; the coarse levels are built for the multigrid solver only.
  const bool use_multigrid = options.solver == PoissonSolver::kMultigrid;
  Multigrid multigrid(w, h, mask, diag, options.smoothing, use_multigrid);
  const BlockOperator apply = [&](const std::vector<double>& in, std::vector<double>* out) {
    multigrid.Apply(in, out);
  };
  std::vector<double> inverse_diagonal(n, 0.0);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const size_t i = static_cast<size_t>(y) * w + x;
      if (!mask[i]) continue;
      const int count = (x > 0 && mask[i - 1]) + (x + 1 < w && mask[i + 1]) + (y > 0 && mask[i - w]) +
                        (y + 1 < h && mask[i + w]);
      inverse_diagonal[i] = 1.0 / (count + diag[i]);  // > 0: a regular component has an edge or d > 0
    }
  const BlockOperator jacobi = [&](const std::vector<double>& in, std::vector<double>* out) {
    ForRows(w, h, [&](int y) {
      for (size_t i = static_cast<size_t>(y) * w; i < static_cast<size_t>(y + 1) * w; ++i)
        (*out)[i] = inverse_diagonal[i] * in[i];
    });
  };
  const BlockOperator v_cycle = [&](const std::vector<double>& in, std::vector<double>* out) {
    multigrid.Precondition(in, out);
  };

  result.converged = true;
  for (int c = 0; c < nc; ++c) {
    std::vector<double> f(n, 0.0), u(n, 0.0);
    for (size_t i = 0; i < n; ++i)
      if (mask[i]) {
        f[i] = rhs.data()[i * nc + c];
        if (initial) u[i] = initial->data()[i * nc + c];
      }
    CgResult cg;
    if (use_multigrid) {
      cg = PreconditionedCg(apply, v_cycle, 1, f, &u, options.tolerance, options.max_iterations);
      result.iterations += cg.iterations;
      if (!cg.converged && options.cg_fallback) {
        cg = PreconditionedCg(apply, jacobi, 1, f, &u, options.tolerance, options.cg_max_iterations);
        result.fallback_iterations += cg.iterations;
        result.used_fallback = true;
      }
    } else {
      cg = PreconditionedCg(apply, jacobi, 1, f, &u, options.tolerance, options.cg_max_iterations);
      result.iterations += cg.iterations;
    }
    result.relative_residual = std::max(result.relative_residual, cg.relative_residual);
    result.converged = result.converged && cg.converged;
    for (size_t i = 0; i < n; ++i)
      if (mask[i]) result.solution.data()[i * nc + c] = static_cast<float>(u[i]);
  }
  result.message = Format(use_multigrid ? Format("multigrid-preconditioned CG (", multigrid.levels(), " levels)")
                                        : std::string("Jacobi CG"),
                          ": ", result.iterations, " iterations",
                          result.used_fallback ? Format(" + ", result.fallback_iterations, " Jacobi-CG fallback") : "",
                          ", relative residual ", result.relative_residual,
                          result.converged ? "" : " (NOT converged: iteration cap)",
                          result.singular_pixels ? Format("; ", result.singular_pixels, " singular pixels set to 0") : "");
  return result;
}

// ---------------------------------------------------------------------------------------------
DiffusionFillResult DiffusionFill(const Image& values, const Mask& known, const Mask& fill,
                                  const ScreenedPoissonOptions& options) {
  const int w = values.width(), h = values.height(), nc = values.channels();
  CheckMask("diffusion fill known mask", known, w, h);
  CheckMask("diffusion fill band mask", fill, w, h);
  if (nc < 1) throw Error("diffusion fill: values need at least one channel");
  DiffusionFillResult result;
  result.values = values;

  std::vector<double> mean(nc, 0.0);
  size_t known_count = 0, band_count = 0;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      if (known.at(x, y)) {
        ++known_count;
        for (int c = 0; c < nc; ++c) {
          const float v = values.at(x, y, c);
          if (!std::isfinite(v))
            throw Error(Format("diffusion fill: known value is not finite at pixel (", x, ", ", y, ") channel ", c));
          mean[c] += v;
        }
      } else if (fill.at(x, y)) {
        ++band_count;
      }
    }
  if (band_count == 0) {
    result.converged = true;
    result.message = "empty band: nothing to fill";
    return result;
  }
  if (known_count == 0) throw Error("diffusion fill: a band to fill but no known pixel");
  for (double& m : mean) m /= static_cast<double>(known_count);

  // Dirichlet: each known 4-neighbour adds 1 to the diagonal and its value to the right-hand side.
  Mask unknown(w, h, 1, 0);
  Image diagonal(w, h, 1, 0.0f), rhs(w, h, nc, 0.0f);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      if (known.at(x, y) || !fill.at(x, y)) continue;
      unknown.at(x, y) = 1;
      const int neighbours[4][2] = {{x - 1, y}, {x + 1, y}, {x, y - 1}, {x, y + 1}};
      for (const auto& nb : neighbours) {
        if (nb[0] < 0 || nb[1] < 0 || nb[0] >= w || nb[1] >= h || !known.at(nb[0], nb[1])) continue;
        diagonal.at(x, y) += 1.0f;
        for (int c = 0; c < nc; ++c) rhs.at(x, y, c) += values.at(nb[0], nb[1], c);
      }
    }
  // Warm start from the mean: the fill is then a correction of O(the known values' spread).
  Image initial(w, h, nc, 0.0f);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      if (unknown.at(x, y))
        for (int c = 0; c < nc; ++c) initial.at(x, y, c) = static_cast<float>(mean[c]);
  const PoissonResult solve = SolveScreenedPoisson(unknown, diagonal, rhs, options, &initial);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      if (unknown.at(x, y))
        for (int c = 0; c < nc; ++c) result.values.at(x, y, c) = solve.solution.at(x, y, c);
  // Singular components (no known neighbour anywhere): the documented fallback, the known mean.
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      if (solve.singular.at(x, y)) {
        ++result.isolated_pixels;
        for (int c = 0; c < nc; ++c) result.values.at(x, y, c) = static_cast<float>(mean[c]);
      }
  result.iterations = solve.iterations + solve.fallback_iterations;
  result.relative_residual = solve.relative_residual;
  result.converged = solve.converged;
  result.message = Format("diffusion fill of ", band_count, " pixels: ", solve.message,
                          result.isolated_pixels ? Format("; ", result.isolated_pixels, " isolated pixels set to the known mean") : "");
  return result;
}

// ---------------------------------------------------------------------------------------------
EnvRefinementResult RefineEnvShading(const Image& env_shading, const Mask& domain, const Image& offsets,
                                     const Mask& constrained, const EnvRefinementOptions& options) {
  const int w = env_shading.width(), h = env_shading.height(), nc = env_shading.channels();
  CheckMask("S_env refinement domain", domain, w, h);
  CheckMask("S_env refinement constraint mask", constrained, w, h);
  if (nc < 1 || offsets.channels() != nc || !offsets.SameSize(env_shading))
    throw Error(Format("S_env refinement offsets must be ", w, "x", h, "x", nc));
  if (!(options.screen_weight >= 0.0) || !(options.constraint_weight > 0.0) || options.max_rounds < 1)
    throw Error("S_env refinement options: screen_weight >= 0, constraint_weight > 0, max_rounds >= 1 expected");
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      if (!domain.at(x, y)) continue;
      for (int c = 0; c < nc; ++c) {
        const float s = env_shading.at(x, y, c);
        if (!std::isfinite(s) || s < 0.0f)
          throw Error(Format("S_env must be finite and >= 0 on the domain, got ", s, " at pixel (", x, ", ", y,
                             ") channel ", c));
        if (constrained.at(x, y) && !std::isfinite(offsets.at(x, y, c)))
          throw Error(Format("S_env offset x_sl is not finite at pixel (", x, ", ", y, ") channel ", c));
      }
    }

  EnvRefinementResult result;
  result.env_shading = env_shading;
  result.converged = true;
  const float kappa = static_cast<float>(options.constraint_weight);
  for (int c = 0; c < nc; ++c) {
    Mask fixed(w, h, 1, 0);  // hard constraints u = 0 (S^n = S), added by the re-constraint rounds
    Image u_previous;
    for (int round = 1;; ++round) {
      // Unknowns: domain minus fixed. A fixed 4-neighbour is a Dirichlet edge of value 0: +1 on d.
      Mask unknown(w, h, 1, 0);
      Image diagonal(w, h, 1, 0.0f), rhs(w, h, 1, 0.0f);
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
          if (!domain.at(x, y) || fixed.at(x, y)) continue;
          unknown.at(x, y) = 1;
          float d = static_cast<float>(options.screen_weight);
          if (constrained.at(x, y)) {
            d += kappa;
            rhs.at(x, y) = kappa * offsets.at(x, y, c);
          }
          const int neighbours[4][2] = {{x - 1, y}, {x + 1, y}, {x, y - 1}, {x, y + 1}};
          for (const auto& nb : neighbours)
            if (nb[0] >= 0 && nb[1] >= 0 && nb[0] < w && nb[1] < h && domain.at(nb[0], nb[1]) && fixed.at(nb[0], nb[1]))
              d += 1.0f;
          diagonal.at(x, y) = d;
        }
      const PoissonResult solve =
          SolveScreenedPoisson(unknown, diagonal, rhs, options.solver, u_previous.empty() ? nullptr : &u_previous);
      result.iterations += solve.iterations + solve.fallback_iterations;
      result.relative_residual = std::max(result.relative_residual, solve.relative_residual);
      result.converged = result.converged && solve.converged;
      result.rounds = std::max(result.rounds, round);

      size_t negative = 0;
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
          if (!unknown.at(x, y)) continue;
          const float refined = env_shading.at(x, y, c) + solve.solution.at(x, y);
          result.env_shading.at(x, y, c) = refined;
          if (refined < 0.0f) ++negative;
        }
      if (negative == 0) break;
      if (round == options.max_rounds) {
        for (int y = 0; y < h; ++y)
          for (int x = 0; x < w; ++x)
            if (unknown.at(x, y) && result.env_shading.at(x, y, c) < 0.0f) {
              result.env_shading.at(x, y, c) = 0.0f;
              ++result.remaining_negative;
            }
        break;
      }
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x)
          if (unknown.at(x, y) && result.env_shading.at(x, y, c) < 0.0f) {
            fixed.at(x, y) = 1;
            result.env_shading.at(x, y, c) = env_shading.at(x, y, c);
            ++result.reconstrained;
          }
      u_previous = solve.solution;
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x)
          if (fixed.at(x, y)) u_previous.at(x, y) = 0.0f;
    }
  }
  result.message = Format("S_env refinement: ", result.rounds, " round(s), ", result.reconstrained,
                          " pixel-channels re-constrained, ", result.remaining_negative, " clamped after the cap; ",
                          result.iterations, " solver iterations, worst relative residual ", result.relative_residual,
                          result.converged ? "" : " (NOT converged)");
  return result;
}

}  // namespace sunshift
