#include "intrinsic/matting.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

namespace sunshift {
namespace {

// Deterministic parallel sums (same input, same bits: DESIGN.md "Numerics"): K sums over n rows.
template <typename RowTerms>
std::vector<double> ParallelSums(size_t n, int k, const RowTerms& row_terms) {
  return tbb::parallel_deterministic_reduce(
      tbb::blocked_range<size_t>(0, n, 4096), std::vector<double>(k, 0.0),
      [&](const tbb::blocked_range<size_t>& range, std::vector<double> sums) {
        for (size_t i = range.begin(); i != range.end(); ++i) row_terms(i, sums.data());
        return sums;
      },
      [](std::vector<double> a, const std::vector<double>& b) {
        for (size_t j = 0; j < a.size(); ++j) a[j] += b[j];
        return a;
      });
}

template <typename Body>
void ParallelRows(size_t n, const Body& body) {
  tbb::parallel_for(tbb::blocked_range<size_t>(0, n, 4096), [&](const tbb::blocked_range<size_t>& range) {
    for (size_t i = range.begin(); i != range.end(); ++i) body(i);
  });
}

}  // namespace

// ---------------------------------------------------------------------------------------------
CgResult PreconditionedCg(const BlockOperator& apply, const BlockOperator& precondition, int columns,
                          const std::vector<double>& b, std::vector<double>* x, double tolerance,
                          int max_iterations) {
  SUNSHIFT_CHECK(columns >= 1 && x != nullptr && x->size() == b.size() && b.size() % columns == 0);
  const int nc = columns;
  const size_t n = b.size() / nc;
  std::vector<double>& xv = *x;
  std::vector<double> r(b.size()), z(b.size()), p(b.size()), q(b.size());

  const std::vector<double> b_norm2 = ParallelSums(n, nc, [&](size_t i, double* s) {
    for (int c = 0; c < nc; ++c) s[c] += b[i * nc + c] * b[i * nc + c];
  });
  // A zero right-hand side has the zero solution; its column stays out of the iteration.
  for (int c = 0; c < nc; ++c)
    if (b_norm2[c] == 0.0)
      for (size_t i = 0; i < n; ++i) xv[i * nc + c] = 0.0;

  // True residual r = b − A x; returns per-column ‖r‖² / ‖b‖².
  auto true_residual = [&]() {
    apply(xv, &q);
    const std::vector<double> rr = ParallelSums(n, nc, [&](size_t i, double* s) {
      for (int c = 0; c < nc; ++c) {
        const size_t k = i * nc + c;
        r[k] = b[k] - q[k];
        s[c] += r[k] * r[k];
      }
    });
    std::vector<double> rel(nc, 0.0);
    for (int c = 0; c < nc; ++c) rel[c] = b_norm2[c] > 0.0 ? rr[c] / b_norm2[c] : 0.0;
    return rel;
  };

  const double tol2 = tolerance * tolerance;
  CgResult result;
  std::vector<double> rel = true_residual();
  for (int restart = 0; restart <= 3; ++restart) {
    std::vector<char> active(nc);
    bool any = false;
    for (int c = 0; c < nc; ++c) any |= (active[c] = b_norm2[c] > 0.0 && rel[c] > tol2);
    if (!any || result.iterations >= max_iterations) break;

    precondition(r, &z);
    std::vector<double> rz = ParallelSums(n, nc, [&](size_t i, double* s) {
      for (int c = 0; c < nc; ++c) s[c] += r[i * nc + c] * z[i * nc + c];
    });
    p = z;
    std::vector<double> alpha(nc), beta(nc);
    while (result.iterations < max_iterations) {
      apply(p, &q);
      const std::vector<double> pq = ParallelSums(n, nc, [&](size_t i, double* s) {
        for (int c = 0; c < nc; ++c) s[c] += p[i * nc + c] * q[i * nc + c];
      });
      for (int c = 0; c < nc; ++c) {
        // pᵀAp <= 0 only by round-off once the column has converged as far as it can (or a
        // semi-definite A with an inconsistent column): stop that column rather than divide.
        if (active[c] && !(pq[c] > 0.0)) active[c] = 0;
        alpha[c] = active[c] ? rz[c] / pq[c] : 0.0;
      }
      const std::vector<double> rr = ParallelSums(n, nc, [&](size_t i, double* s) {
        for (int c = 0; c < nc; ++c) {
          const size_t k = i * nc + c;
          xv[k] += alpha[c] * p[k];
          r[k] -= alpha[c] * q[k];
          s[c] += r[k] * r[k];
        }
      });
      ++result.iterations;
      any = false;
      for (int c = 0; c < nc; ++c) {
        if (active[c] && rr[c] <= tol2 * b_norm2[c]) active[c] = 0;
        any |= active[c] != 0;
      }
      if (!any) break;
      precondition(r, &z);
      const std::vector<double> rz_new = ParallelSums(n, nc, [&](size_t i, double* s) {
        for (int c = 0; c < nc; ++c) s[c] += r[i * nc + c] * z[i * nc + c];
      });
      for (int c = 0; c < nc; ++c) {
        beta[c] = active[c] && rz[c] > 0.0 ? rz_new[c] / rz[c] : 0.0;
        rz[c] = rz_new[c];
      }
      ParallelRows(n, [&](size_t i) {
        for (int c = 0; c < nc; ++c) {
          const size_t k = i * nc + c;
          if (active[c]) p[k] = z[k] + beta[c] * p[k];
        }
      });
    }
    rel = true_residual();
  }
  double worst = 0.0;
  for (double v : rel) worst = std::max(worst, v);
  result.relative_residual = std::sqrt(worst);
  result.converged = result.relative_residual <= tolerance;
  return result;
}

// ---------------------------------------------------------------------------------------------
namespace {

void CheckGuide(const Image& guide, const Mask& domain) {
  if (guide.channels() != 3)
    throw Error(Format("matting guide must have 3 channels (linear RGB), got ", guide.channels()));
  if (domain.channels() != 1 || !domain.SameSize(guide))
    throw Error(Format("matting domain must be a ", guide.width(), "x", guide.height(), " one-channel mask, got ",
                       domain.width(), "x", domain.height(), "x", domain.channels()));
  for (int y = 0; y < guide.height(); ++y)
    for (int x = 0; x < guide.width(); ++x)
      if (domain.at(x, y))
        for (int c = 0; c < 3; ++c)
          if (!std::isfinite(guide.at(x, y, c)))
            throw Error(Format("matting guide is not finite at pixel (", x, ", ", y, ") channel ", c,
                               " inside the domain"));
}

// 99th percentile of max(R, G, B) over the domain; 1 if that is not positive (a black guide).
double GuideScale(const Image& guide, const Mask& domain) {
  std::vector<float> peak;
  peak.reserve(guide.pixel_count());
  for (int y = 0; y < guide.height(); ++y)
    for (int x = 0; x < guide.width(); ++x)
      if (domain.at(x, y)) {
        const float* g = guide.pixel(x, y);
        peak.push_back(std::max({g[0], g[1], g[2]}));
      }
  if (peak.empty()) return 1.0;
  const size_t k = std::min(peak.size() - 1, static_cast<size_t>(0.99 * static_cast<double>(peak.size())));
  std::nth_element(peak.begin(), peak.begin() + static_cast<std::ptrdiff_t>(k), peak.end());
  const double scale = peak[k];
  return scale > 1e-12 ? scale : 1.0;
}

// Per-window statistics of the local colour-line model: μ_k and (Σ_k + ε/n_k I)⁻¹ (symmetric).
struct Window {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  Eigen::Matrix3d inverse = Eigen::Matrix3d::Zero();
  int count = 0;  // n_k; 0 for pixels outside the domain
};

// The Laplacian of an already normalised guide (the guide is used as given).
MattingLaplacian BuildLaplacianNormalised(const Image& guide, const Mask& domain, double epsilon) {
  const int w = guide.width(), h = guide.height();
  MattingLaplacian out;
  out.unknown_of_pixel.assign(static_cast<size_t>(w) * h, -1);
  for (int i = 0; i < w * h; ++i)
    if (domain.data()[i]) {
      out.unknown_of_pixel[i] = static_cast<int>(out.pixel_of_unknown.size());
      out.pixel_of_unknown.push_back(i);
    }
  const int n = static_cast<int>(out.pixel_of_unknown.size());
  auto in = [&](int x, int y) { return x >= 0 && y >= 0 && x < w && y < h && domain.at(x, y) != 0; };
  auto colour = [&](int x, int y) {
    const float* g = guide.pixel(x, y);
    return Eigen::Vector3d(g[0], g[1], g[2]);
  };

  std::vector<Window> windows(static_cast<size_t>(w) * h);
  ParallelRows(static_cast<size_t>(n), [&](size_t u) {
    const int p = out.pixel_of_unknown[u], x = p % w, y = p / w;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    Eigen::Matrix3d sum2 = Eigen::Matrix3d::Zero();
    int count = 0;
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx)
        if (in(x + dx, y + dy)) {
          const Eigen::Vector3d c = colour(x + dx, y + dy);
          sum += c;
          sum2 += c * c.transpose();
          ++count;
        }
    Window& win = windows[p];
    win.count = count;
    win.mean = sum / count;
    const Eigen::Matrix3d covariance = sum2 / count - win.mean * win.mean.transpose();
    win.inverse = (covariance + (epsilon / count) * Eigen::Matrix3d::Identity()).inverse();
  });

  // Row i couples to the pixels j within ±2 that share a window centred on a domain pixel with it.
  // Pass 1 counts (the diagonal is always stored, 0 for an isolated pixel), pass 2 fills.
  auto row = [&](int u, bool fill, int* count, int* cols, double* vals) {
    const int p = out.pixel_of_unknown[u], x = p % w, y = p / w;
    std::array<double, 25> acc{};
    std::array<char, 25> used{};
    used[12] = 1;
    const Eigen::Vector3d ci = colour(x, y);
    for (int ky = y - 1; ky <= y + 1; ++ky)
      for (int kx = x - 1; kx <= x + 1; ++kx) {
        if (!in(kx, ky)) continue;
        const Window& win = windows[static_cast<size_t>(ky) * w + kx];
        if (win.count < 2) continue;  // a one-pixel window fits any α: L_k = 0
        const Eigen::Vector3d t = win.inverse * (ci - win.mean);
        for (int jy = ky - 1; jy <= ky + 1; ++jy)
          for (int jx = kx - 1; jx <= kx + 1; ++jx) {
            if (!in(jx, jy)) continue;
            const int slot = (jy - y + 2) * 5 + (jx - x + 2);
            used[slot] = 1;
            if (fill) {
              const double delta = (jx == x && jy == y) ? 1.0 : 0.0;
              acc[slot] += delta - (1.0 + t.dot(colour(jx, jy) - win.mean)) / win.count;
            }
          }
      }
    int k = 0;
    for (int slot = 0; slot < 25; ++slot) {
      if (!used[slot]) continue;
      if (fill) {
        const int jx = x + slot % 5 - 2, jy = y + slot / 5 - 2;
        cols[k] = out.unknown_of_pixel[static_cast<size_t>(jy) * w + jx];
        vals[k] = acc[slot];
      }
      ++k;
    }
    *count = k;
  };

  Eigen::SparseMatrix<double, Eigen::RowMajor>& m = out.matrix;
  m.resize(n, n);
  std::vector<int> row_count(n);
  ParallelRows(static_cast<size_t>(n), [&](size_t u) { row(static_cast<int>(u), false, &row_count[u], nullptr, nullptr); });
  int* outer = m.outerIndexPtr();
  outer[0] = 0;
  for (int u = 0; u < n; ++u) outer[u + 1] = outer[u] + row_count[u];
  m.resizeNonZeros(outer[n]);
  int* inner = m.innerIndexPtr();
  double* values = m.valuePtr();
  ParallelRows(static_cast<size_t>(n), [&](size_t u) {
    int count = 0;
    row(static_cast<int>(u), true, &count, inner + outer[u], values + outer[u]);
  });
  return out;
}

// CSR mat-vec on an n x C row-major block; rows in parallel (deterministic: one thread per row).
void Multiply(const Eigen::SparseMatrix<double, Eigen::RowMajor>& m, int nc, const std::vector<double>& in,
              std::vector<double>* out) {
  const int* outer = m.outerIndexPtr();
  const int* inner = m.innerIndexPtr();
  const double* values = m.valuePtr();
  ParallelRows(static_cast<size_t>(m.rows()), [&](size_t i) {
    double s[8] = {0, 0, 0, 0, 0, 0, 0, 0};
    double* o = out->data() + i * nc;
    if (nc <= 8) {
      for (int k = outer[i]; k < outer[i + 1]; ++k) {
        const double v = values[k];
        const double* src = in.data() + static_cast<size_t>(inner[k]) * nc;
        for (int c = 0; c < nc; ++c) s[c] += v * src[c];
      }
      for (int c = 0; c < nc; ++c) o[c] = s[c];
    } else {
      for (int c = 0; c < nc; ++c) o[c] = 0.0;
      for (int k = outer[i]; k < outer[i + 1]; ++k) {
        const double* src = in.data() + static_cast<size_t>(inner[k]) * nc;
        for (int c = 0; c < nc; ++c) o[c] += values[k] * src[c];
      }
    }
  });
}

struct SystemSolution {
  Image values;                     // C channels at the solved size; 0 outside the domain
  CgResult cg;
  std::vector<char> unconstrained;  // per pixel: in a domain component no constraint reaches
  size_t unconstrained_pixels = 0;
};

// (L + diag(weight)) α = weight ⊙ b on a normalised guide; weight > 0 marks a constraint.
SystemSolution SolveSystem(const Image& guide, const Mask& domain, const Image& values,
                           const std::vector<double>& weight, const MattingOptions& options, const Image* initial) {
  const int w = guide.width(), h = guide.height(), nc = values.channels();
  MattingLaplacian lap = BuildLaplacianNormalised(guide, domain, options.epsilon);
  Eigen::SparseMatrix<double, Eigen::RowMajor>& a = lap.matrix;
  const int n = static_cast<int>(a.rows());
  std::vector<double> b(static_cast<size_t>(n) * nc, 0.0), x(b.size(), 0.0), inv_diag(n, 1.0);
  std::vector<double> mean(nc, 0.0);
  double weight_sum = 0.0;
  for (int u = 0; u < n; ++u) {
    const int p = lap.pixel_of_unknown[u];
    const double wt = weight[p];
    if (wt > 0.0) {
      a.coeffRef(u, u) += wt;
      weight_sum += wt;
      for (int c = 0; c < nc; ++c) {
        b[static_cast<size_t>(u) * nc + c] = wt * values.data()[static_cast<size_t>(p) * nc + c];
        mean[c] += wt * values.data()[static_cast<size_t>(p) * nc + c];
      }
    }
    if (initial)
      for (int c = 0; c < nc; ++c) x[static_cast<size_t>(u) * nc + c] = initial->data()[static_cast<size_t>(p) * nc + c];
  }
  for (int c = 0; c < nc; ++c) mean[c] /= weight_sum;  // weight_sum > 0: checked by the caller

  // Components no constraint reaches are singular (L·1 = 0): multi-source BFS from the constraints
  // through the nonzero couplings; the rest keeps x = 0 during CG (b = 0 there, so CG never
  // touches them) and gets the mean constraint value afterwards.
  std::vector<char> reached(n, 0);
  std::vector<int> queue;
  for (int u = 0; u < n; ++u)
    if (weight[lap.pixel_of_unknown[u]] > 0.0) {
      reached[u] = 1;
      queue.push_back(u);
    }
  for (size_t head = 0; head < queue.size(); ++head) {
    const int u = queue[head];
    for (int k = a.outerIndexPtr()[u]; k < a.outerIndexPtr()[u + 1]; ++k) {
      const int v = a.innerIndexPtr()[k];
      if (!reached[v] && a.valuePtr()[k] != 0.0) {
        reached[v] = 1;
        queue.push_back(v);
      }
    }
  }
  SystemSolution out;
  out.unconstrained.assign(static_cast<size_t>(w) * h, 0);
  for (int u = 0; u < n; ++u) {
    const int p = lap.pixel_of_unknown[u];
    if (!reached[u]) {
      out.unconstrained[p] = 1;
      ++out.unconstrained_pixels;
      for (int c = 0; c < nc; ++c) x[static_cast<size_t>(u) * nc + c] = 0.0;
    }
  }
  for (int u = 0; u < n; ++u) {
    const double d = a.coeff(u, u);
    inv_diag[u] = d > 0.0 ? 1.0 / d : 1.0;  // an isolated unconstrained pixel has d = 0
  }

  const BlockOperator apply = [&](const std::vector<double>& in, std::vector<double>* o) { Multiply(a, nc, in, o); };
  const BlockOperator jacobi = [&](const std::vector<double>& in, std::vector<double>* o) {
    ParallelRows(static_cast<size_t>(n), [&](size_t u) {
      for (int c = 0; c < nc; ++c) (*o)[u * nc + c] = inv_diag[u] * in[u * nc + c];
    });
  };
  out.cg = PreconditionedCg(apply, jacobi, nc, b, &x, options.tolerance, options.max_iterations);

  out.values.Resize(w, h, nc, 0.0f);
  for (int u = 0; u < n; ++u) {
    const int p = lap.pixel_of_unknown[u];
    for (int c = 0; c < nc; ++c)
      out.values.data()[static_cast<size_t>(p) * nc + c] =
          static_cast<float>(reached[u] ? x[static_cast<size_t>(u) * nc + c] : mean[c]);
  }
  return out;
}

// Block means over the domain pixels of f x f blocks; coarse domain = blocks with a domain pixel.
// With `weights` (1 ch), each pixel counts with its weight (a block of zero weight stays 0).
Image DownsampleMean(const Image& image, const Mask& domain, int f, const Mask* only = nullptr,
                     const Image* weights = nullptr) {
  const int cw = (image.width() + f - 1) / f, ch = (image.height() + f - 1) / f, nc = image.channels();
  Image out(cw, ch, nc, 0.0f);
  for (int cy = 0; cy < ch; ++cy)
    for (int cx = 0; cx < cw; ++cx) {
      std::vector<double> sum(nc, 0.0);
      double count = 0;
      for (int y = cy * f; y < std::min(image.height(), cy * f + f); ++y)
        for (int x = cx * f; x < std::min(image.width(), cx * f + f); ++x)
          if (domain.at(x, y) && (!only || only->at(x, y))) {
            const double wt = weights ? weights->at(x, y) : 1.0;
            for (int c = 0; c < nc; ++c) sum[c] += wt * image.at(x, y, c);
            count += wt;
          }
      if (count > 0)
        for (int c = 0; c < nc; ++c) out.at(cx, cy, c) = static_cast<float>(sum[c] / count);
    }
  return out;
}

// Box mean over the (2r+1)² window ∩ domain of a per-pixel vector field (k values per pixel).
std::vector<double> BoxMean(const std::vector<double>& field, int k, const Mask& domain, int r) {
  const int w = domain.width(), h = domain.height();
  std::vector<double> out(field.size(), 0.0);
  ParallelRows(static_cast<size_t>(h), [&](size_t yy) {
    const int y = static_cast<int>(yy);
    for (int x = 0; x < w; ++x) {
      if (!domain.at(x, y)) continue;
      double* o = out.data() + (static_cast<size_t>(y) * w + x) * k;
      int count = 0;
      for (int j = std::max(0, y - r); j <= std::min(h - 1, y + r); ++j)
        for (int i = std::max(0, x - r); i <= std::min(w - 1, x + r); ++i)
          if (domain.at(i, j)) {
            const double* s = field.data() + (static_cast<size_t>(j) * w + i) * k;
            for (int c = 0; c < k; ++c) o[c] += s[c];
            ++count;
          }
      for (int c = 0; c < k; ++c) o[c] /= count;  // count >= 1: the centre is in the domain
    }
  });
  return out;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
MattingLaplacian BuildMattingLaplacian(const Image& guide, const Mask& domain, double epsilon) {
  CheckGuide(guide, domain);
  if (!(epsilon > 0.0)) throw Error(Format("matting epsilon must be > 0, got ", epsilon));
  const double scale = GuideScale(guide, domain);
  Image normalised = guide;
  for (float& v : normalised.values()) v = static_cast<float>(v / scale);
  MattingLaplacian out = BuildLaplacianNormalised(normalised, domain, epsilon);
  out.guide_scale = scale;
  return out;
}

Image GuidedUpsample(const Image& coarse_guide, const Mask& coarse_domain, const Image& coarse_values,
                     const Image& fine_guide, const Mask& fine_domain, int factor, int radius, double epsilon) {
  const int cw = coarse_guide.width(), chh = coarse_guide.height(), nc = coarse_values.channels();
  const int fw = fine_guide.width(), fh = fine_guide.height();
  if (coarse_guide.channels() != 3 || fine_guide.channels() != 3)
    throw Error("guided upsampling: guides must have 3 channels");
  if (!coarse_domain.SameSize(coarse_guide) || !coarse_values.SameSize(coarse_guide) ||
      !fine_domain.SameSize(fine_guide) || factor < 1 || cw != (fw + factor - 1) / factor ||
      chh != (fh + factor - 1) / factor)
    throw Error(Format("guided upsampling: sizes do not match (coarse ", cw, "x", chh, ", fine ", fw, "x", fh,
                       ", factor ", factor, ")"));
  if (radius < 0 || !(epsilon > 0.0)) throw Error("guided upsampling: radius must be >= 0 and epsilon > 0");
  for (int y = 0; y < fh; ++y)
    for (int x = 0; x < fw; ++x)
      if (fine_domain.at(x, y) && !coarse_domain.at(x / factor, y / factor))
        throw Error(Format("guided upsampling: fine pixel (", x, ", ", y, ") lies in no coarse domain pixel"));

  // Per coarse pixel: I (3), I Iᵀ (6), p (nc), I p (3 nc) → box means.
  const int k = 9 + 4 * nc;
  std::vector<double> moments(static_cast<size_t>(cw) * chh * k, 0.0);
  for (int y = 0; y < chh; ++y)
    for (int x = 0; x < cw; ++x) {
      if (!coarse_domain.at(x, y)) continue;
      double* m = moments.data() + (static_cast<size_t>(y) * cw + x) * k;
      const float* g = coarse_guide.pixel(x, y);
      const float* v = coarse_values.pixel(x, y);
      m[0] = g[0], m[1] = g[1], m[2] = g[2];
      m[3] = g[0] * double(g[0]), m[4] = g[0] * double(g[1]), m[5] = g[0] * double(g[2]);
      m[6] = g[1] * double(g[1]), m[7] = g[1] * double(g[2]), m[8] = g[2] * double(g[2]);
      for (int c = 0; c < nc; ++c) {
        m[9 + c] = v[c];
        for (int j = 0; j < 3; ++j) m[9 + nc + 3 * c + j] = double(g[j]) * v[c];
      }
    }
  const std::vector<double> means = BoxMean(moments, k, coarse_domain, radius);

  // Coefficients a (3 nc) and b (nc) per coarse pixel: a = (Σ + εI)⁻¹ cov(I, p), b = p̄ − aᵀμ.
  const int kc = 4 * nc;
  std::vector<double> coef(static_cast<size_t>(cw) * chh * kc, 0.0);
  for (int y = 0; y < chh; ++y)
    for (int x = 0; x < cw; ++x) {
      if (!coarse_domain.at(x, y)) continue;
      const double* m = means.data() + (static_cast<size_t>(y) * cw + x) * k;
      const Eigen::Vector3d mu(m[0], m[1], m[2]);
      Eigen::Matrix3d sigma;
      sigma << m[3], m[4], m[5], m[4], m[6], m[7], m[5], m[7], m[8];
      sigma -= mu * mu.transpose();
      const Eigen::Matrix3d inverse = (sigma + epsilon * Eigen::Matrix3d::Identity()).inverse();
      double* o = coef.data() + (static_cast<size_t>(y) * cw + x) * kc;
      for (int c = 0; c < nc; ++c) {
        const Eigen::Vector3d cov = Eigen::Vector3d(m[9 + nc + 3 * c], m[10 + nc + 3 * c], m[11 + nc + 3 * c]) -
                                    mu * m[9 + c];
        const Eigen::Vector3d a = inverse * cov;
        o[3 * c] = a[0], o[3 * c + 1] = a[1], o[3 * c + 2] = a[2];
        o[3 * nc + c] = m[9 + c] - a.dot(mu);
      }
    }
  const std::vector<double> mean_coef = BoxMean(coef, kc, coarse_domain, radius);

  // Bilinear interpolation of the coefficients between coarse pixel centres, over coarse domain
  // pixels only (weights renormalised; the pixel's own block always has weight >= 1/4).
  Image out(fw, fh, nc, 0.0f);
  ParallelRows(static_cast<size_t>(fh), [&](size_t yy) {
    const int y = static_cast<int>(yy);
    std::vector<double> acc(kc);
    const double v = (y + 0.5) / factor - 0.5;
    const int y0 = static_cast<int>(std::floor(v));
    const double fy = v - y0;
    for (int x = 0; x < fw; ++x) {
      if (!fine_domain.at(x, y)) continue;
      const double u = (x + 0.5) / factor - 0.5;
      const int x0 = static_cast<int>(std::floor(u));
      const double fx = u - x0;
      std::fill(acc.begin(), acc.end(), 0.0);
      double total = 0.0;
      for (int j = 0; j < 2; ++j)
        for (int i = 0; i < 2; ++i) {
          const int cx = std::clamp(x0 + i, 0, cw - 1), cy = std::clamp(y0 + j, 0, chh - 1);
          if (!coarse_domain.at(cx, cy)) continue;
          const double wt = (i ? fx : 1.0 - fx) * (j ? fy : 1.0 - fy);
          const double* s = mean_coef.data() + (static_cast<size_t>(cy) * cw + cx) * kc;
          for (int c = 0; c < kc; ++c) acc[c] += wt * s[c];
          total += wt;
        }
      const float* g = fine_guide.pixel(x, y);
      for (int c = 0; c < nc; ++c) {
        const double value = (acc[3 * c] * g[0] + acc[3 * c + 1] * g[1] + acc[3 * c + 2] * g[2] + acc[3 * nc + c]) / total;
        out.at(x, y, c) = static_cast<float>(value);
      }
    }
  });
  return out;
}

MattingOptions PropagationOptions() {
  MattingOptions options;
  options.clamp_max = std::numeric_limits<float>::infinity();
  options.tolerance = 1e-6;
  return options;
}

MatteResult SolveMatte(const Image& guide, const Mask& domain, const Image& constraint_values,
                       const Mask& constrained, const MattingOptions& options, const Image* initial,
                       const Image* constraint_weights) {
  CheckGuide(guide, domain);
  const int w = guide.width(), h = guide.height(), nc = constraint_values.channels();
  if (nc < 1 || !constraint_values.SameSize(guide))
    throw Error(Format("matting constraint values must be ", w, "x", h, " with >= 1 channel, got ",
                       constraint_values.width(), "x", constraint_values.height(), "x", nc));
  if (constrained.channels() != 1 || !constrained.SameSize(guide))
    throw Error(Format("matting constraint mask must be a ", w, "x", h, " one-channel mask"));
  if (initial && (!initial->SameSize(guide) || initial->channels() != nc))
    throw Error(Format("matting warm start must be ", w, "x", h, "x", nc));
  if (options.coarse_factor != 1 && options.coarse_factor != 2 && options.coarse_factor != 4)
    throw Error(Format("matting coarse_factor must be 1, 2 or 4, got ", options.coarse_factor));
  if (options.warm_start_factor != 0 && options.warm_start_factor != 2 && options.warm_start_factor != 4)
    throw Error(Format("matting warm_start_factor must be 0, 2 or 4, got ", options.warm_start_factor));
  if (!(options.epsilon > 0.0) || !(options.constraint_weight > 0.0) || !(options.tolerance > 0.0) ||
      options.max_iterations < 1)
    throw Error("matting options: epsilon, constraint_weight and tolerance must be > 0, max_iterations >= 1");

  if (constraint_weights && (constraint_weights->channels() != 1 || !constraint_weights->SameSize(guide)))
    throw Error(Format("matting constraint weights must be a ", w, "x", h, " one-channel image"));
  MatteResult result;
  result.alpha.Resize(w, h, nc, 0.0f);
  size_t domain_pixels = 0, constraints = 0;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      if (!domain.at(x, y)) continue;
      ++domain_pixels;
      if (!constrained.at(x, y)) continue;
      if (constraint_weights) {
        const float wt = constraint_weights->at(x, y);
        if (!(std::isfinite(wt) && wt >= 0.0f))
          throw Error(Format("matting constraint weight at pixel (", x, ", ", y, ") must be finite and >= 0, got ", wt));
        if (wt == 0.0f) continue;
      }
      ++constraints;
      for (int c = 0; c < nc; ++c)
        if (!std::isfinite(constraint_values.at(x, y, c)))
          throw Error(Format("matting constraint value is not finite at pixel (", x, ", ", y, ") channel ", c));
    }
  if (initial)
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x)
        for (int c = 0; c < nc && domain.at(x, y); ++c)
          if (!std::isfinite(initial->at(x, y, c)))
            throw Error(Format("matting warm start is not finite at pixel (", x, ", ", y, ") channel ", c));
  if (domain_pixels == 0) {
    result.converged = true;
    result.message = "empty domain: nothing to solve";
    return result;
  }
  if (constraints == 0) throw Error("matting: no constrained pixel inside the domain");

  const double scale = GuideScale(guide, domain);
  Image normalised = guide;
  for (float& v : normalised.values()) v = static_cast<float>(v / scale);

  const int f = options.coarse_factor;
  SystemSolution solution;
  std::string warm_note;
  MatteResult warm;
  if (f == 1 && !initial && options.warm_start_factor > 1) {
    MattingOptions coarse = options;
    coarse.coarse_factor = options.warm_start_factor;
    warm = SolveMatte(guide, domain, constraint_values, constrained, coarse, nullptr, constraint_weights);
    initial = &warm.alpha;
    warm_note = Format(" (warm start: x", coarse.coarse_factor, " coarse solve, ", warm.iterations, " iterations)");
  }
  if (f == 1) {
    std::vector<double> weight(static_cast<size_t>(w) * h, 0.0);
    for (int i = 0; i < w * h; ++i)
      if (domain.data()[i] && constrained.data()[i])
        weight[i] = options.constraint_weight * (constraint_weights ? constraint_weights->data()[i] : 1.0f);
    solution = SolveSystem(normalised, domain, constraint_values, weight, options, initial);
    result.alpha = std::move(solution.values);
    result.unconstrained_pixels = solution.unconstrained_pixels;
  } else {
    // Coarse system: block means of the guide, of the constraint values, and λ times the fraction
    // of the block's domain pixels that are constrained (the fine energy of a block-constant α).
    const int cw = (w + f - 1) / f, chh = (h + f - 1) / f;
    Mask coarse_domain(cw, chh, 1, 0);
    std::vector<double> weight(static_cast<size_t>(cw) * chh, 0.0);
    for (int cy = 0; cy < chh; ++cy)
      for (int cx = 0; cx < cw; ++cx) {
        int in = 0;
        double con = 0;
        for (int y = cy * f; y < std::min(h, cy * f + f); ++y)
          for (int x = cx * f; x < std::min(w, cx * f + f); ++x)
            if (domain.at(x, y)) {
              ++in;
              if (constrained.at(x, y)) con += constraint_weights ? constraint_weights->at(x, y) : 1.0;
            }
        coarse_domain.at(cx, cy) = in > 0;
        if (con > 0) weight[static_cast<size_t>(cy) * cw + cx] = options.constraint_weight * con / in;
      }
    const Image coarse_guide = DownsampleMean(normalised, domain, f);
    const Image coarse_values = DownsampleMean(constraint_values, domain, f, &constrained, constraint_weights);
    Image coarse_initial;
    if (initial) coarse_initial = DownsampleMean(*initial, domain, f);
    solution = SolveSystem(coarse_guide, coarse_domain, coarse_values, weight, options,
                           initial ? &coarse_initial : nullptr);
    result.alpha = GuidedUpsample(coarse_guide, coarse_domain, solution.values, normalised, domain, f,
                                  options.upsample_radius, options.upsample_epsilon);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x)
        if (domain.at(x, y) && solution.unconstrained[static_cast<size_t>(y / f) * cw + x / f])
          ++result.unconstrained_pixels;
  }
  result.iterations = solution.cg.iterations;
  result.relative_residual = solution.cg.relative_residual;
  result.converged = solution.cg.converged;

  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      if (!domain.at(x, y)) continue;
      for (int c = 0; c < nc; ++c) {
        float& v = result.alpha.at(x, y, c);
        const float clamped = std::clamp(v, options.clamp_min, options.clamp_max);
        if (clamped != v) ++result.clamped;
        v = clamped;
      }
    }
  const std::string method = f == 1 ? std::string("full-resolution CG") : Format("x", f, " coarse CG + guided upsampling");
  result.message = Format(method, warm_note, ": ", result.iterations, " iterations, relative residual ", result.relative_residual,
                          result.converged ? "" : " (NOT converged: iteration cap)", "; ", result.clamped,
                          " values clamped; ", result.unconstrained_pixels, " pixels no constraint reaches");
  return result;
}

MatteResult PropagateSparse(const Image& guide, const Mask& domain, const Image& values, const Mask& constrained,
                            const MattingOptions& options) {
  return SolveMatte(guide, domain, values, constrained, options);
}

}  // namespace sunshift
