#pragma once
/// @file
/// Kernels for the small dense matrices of the condensed KKT solves (one element's stresses and
/// inertia variables: n = 10, 24, 30): triangular solves with a lower Cholesky factor and the
/// products with a tall Y (n x ne), each in a portable form and an AVX2+FMA form chosen per call
/// (`wide`, from simd::supported). Y y and the substitutions' panel updates are simd_gemm.hpp's
/// y += alpha A x kernel (gemv_n_avx2); Y't has a kernel of its own (below). A build for
/// baseline x86-64 compiles the portable forms for SSE2, two doubles per instruction and no
/// fused multiply-add, and Eigen's fixed-size kernels likewise; these passes are bound by their
/// per-block work, not by memory bandwidth (docs/performance.md, sessions 10 and 11), so the
/// machine's 4-wide FMA units are worth the second form.
///
/// Storage: column-major, leading dimension n. A factor is n x n, prepared for the solves by
/// prepare_solves: L's strictly lower triangle, L' mirrored into the strictly upper one, and
/// 1 / L(j, j) on the diagonal. Both substitutions are then column updates (contiguous loads,
/// independent multiply-adds), and the chain from one unknown to the next is a multiply and a
/// multiply-add instead of a division (13-20 cycles of latency each, 24 in a row for n = 24).
/// N is n when known at compile time, else Eigen::Dynamic (-1) and the run-time n is used.

#include <algorithm>
#include <cstddef>

#include "coneflow/core/types.hpp"
#include "coneflow/linalg/simd_gemm.hpp"

namespace coneflow {
namespace detail {
namespace small_dense {

template <int N>
constexpr Index size_of(Index n) {
  return N > 0 ? static_cast<Index>(N) : n;
}

/// Turns the lower Cholesky factor in the n x n `l` (upper triangle unused) into the solves'
/// form: the strictly lower triangle copied into the strictly upper one, the diagonal inverted.
inline void prepare_solves(double* l, Index n) {
  for (Index j = 0; j < n; ++j) {
    for (Index i = j + 1; i < n; ++i) l[j + i * n] = l[i + j * n];
    l[j + j * n] = 1.0 / l[j + j * n];
  }
}

// ---- portable forms --------------------------------------------------------------------------

template <int N>
void solve_lower_portable(const double* l, Index n_, double* x) {
  const Index n = size_of<N>(n_);
  for (Index j = 0; j < n; ++j) {
    const double xj = x[j] * l[j + j * n];
    x[j] = xj;
    for (Index i = j + 1; i < n; ++i) x[i] -= l[i + j * n] * xj;
  }
}

template <int N>
void solve_lower_transpose_portable(const double* l, Index n_, double* x) {
  const Index n = size_of<N>(n_);
  for (Index i = n - 1; i >= 0; --i) {
    const double xi = x[i] * l[i + i * n];
    x[i] = xi;
    for (Index r = 0; r < i; ++r) x[r] -= l[r + i * n] * xi;
  }
}

template <int N>
void add_transposed_product_portable(const double* Y, Index n_, Index ne, const double* t,
                                     double* out) {
  const Index n = size_of<N>(n_);
  for (Index j = 0; j < ne; ++j) {
    const double* y = Y + static_cast<std::ptrdiff_t>(j) * n;
    double sum = 0;
    for (Index i = 0; i < n; ++i) sum += y[i] * t[i];
    out[j] += sum;
  }
}

template <int N>
void subtract_product_portable(const double* Y, Index n_, Index ne, const double* y, double* t) {
  const Index n = size_of<N>(n_);
  for (Index j = 0; j < ne; ++j) {
    const double* c = Y + static_cast<std::ptrdiff_t>(j) * n;
    const double yj = y[j];
    for (Index i = 0; i < n; ++i) t[i] -= c[i] * yj;
  }
}

// ---- AVX2+FMA forms --------------------------------------------------------------------------

#ifdef CONEFLOW_DETAIL_SIMD_GEMM

// Forward substitution in panels of four columns: the 4 x 4 diagonal block scalar, the rows
// below it in one 4-column update (simd::gemv_n_avx2, y -= A x).
template <int N>
__attribute__((target("avx2,fma"))) void solve_lower_avx2(const double* l, Index n_, double* x) {
  const Index n = size_of<N>(n_);
  for (Index j0 = 0; j0 < n; j0 += 4) {
    const Index j1 = std::min<Index>(j0 + 4, n);
    for (Index j = j0; j < j1; ++j) {
      const double xj = x[j] * l[j + j * n];
      x[j] = xj;
      for (Index i = j + 1; i < j1; ++i) x[i] -= l[i + j * n] * xj;
    }
    if (j1 == n) break;
    simd::gemv_n_avx2(n - j1, j1 - j0, -1.0, l + j1 + static_cast<std::ptrdiff_t>(j0) * n, n,
                      x + j0, x + j1);
  }
}

// Back substitution with L' from the strictly upper triangle, in panels of four columns aligned
// at 0 (the last one may be narrower): its diagonal block scalar, then the rows above it.
template <int N>
__attribute__((target("avx2,fma"))) void solve_lower_transpose_avx2(const double* l, Index n_,
                                                                    double* x) {
  const Index n = size_of<N>(n_);
  if (n == 0) return;
  for (Index b0 = ((n - 1) / 4) * 4; b0 >= 0; b0 -= 4) {
    const Index b1 = std::min<Index>(b0 + 4, n);
    for (Index i = b1 - 1; i >= b0; --i) {
      const double xi = x[i] * l[i + i * n];
      x[i] = xi;
      for (Index r = b0; r < i; ++r) x[r] -= l[r + i * n] * xi;
    }
    if (b0 == 0) break;
    simd::gemv_n_avx2(b0, b1 - b0, -1.0, l + static_cast<std::ptrdiff_t>(b0) * n, n, x + b0, x);
  }
}

// Four columns at a time: one 4-wide partial sum per column over the rows, the four reduced
// together (two horizontal adds and a lane swap) and added to out[j..j+3] in one store. Not
// simd::gemv_t_sub_avx2 (y -= A'x, the supernodal solves'): that one reduces each column on its
// own and steps 8 rows, leaving n = 10 and 30 partly scalar; the block passes were about 5%
// slower on it (same-time pairs, session 11).
template <int N>
__attribute__((target("avx2,fma"))) void add_transposed_product_avx2(const double* Y, Index n_,
                                                                     Index ne, const double* t,
                                                                     double* out) {
  const Index n = size_of<N>(n_);
  const Index n4 = n - n % 4;
  Index j = 0;
  for (; j + 4 <= ne; j += 4) {
    const double* y0 = Y + static_cast<std::ptrdiff_t>(j) * n;
    const double *y1 = y0 + n, *y2 = y1 + n, *y3 = y2 + n;
    __m256d s0 = _mm256_setzero_pd(), s1 = s0, s2 = s0, s3 = s0;
    for (Index i = 0; i < n4; i += 4) {
      const __m256d tv = _mm256_loadu_pd(t + i);
      s0 = _mm256_fmadd_pd(_mm256_loadu_pd(y0 + i), tv, s0);
      s1 = _mm256_fmadd_pd(_mm256_loadu_pd(y1 + i), tv, s1);
      s2 = _mm256_fmadd_pd(_mm256_loadu_pd(y2 + i), tv, s2);
      s3 = _mm256_fmadd_pd(_mm256_loadu_pd(y3 + i), tv, s3);
    }
    const __m256d h01 = _mm256_hadd_pd(s0, s1), h23 = _mm256_hadd_pd(s2, s3);
    __m256d sum = _mm256_add_pd(_mm256_permute2f128_pd(h01, h23, 0x20),
                                _mm256_permute2f128_pd(h01, h23, 0x31));
    if (n4 < n) {
      double tail[4] = {0, 0, 0, 0};
      for (Index i = n4; i < n; ++i) {
        tail[0] += y0[i] * t[i];
        tail[1] += y1[i] * t[i];
        tail[2] += y2[i] * t[i];
        tail[3] += y3[i] * t[i];
      }
      sum = _mm256_add_pd(sum, _mm256_loadu_pd(tail));
    }
    _mm256_storeu_pd(out + j, _mm256_add_pd(_mm256_loadu_pd(out + j), sum));
  }
  for (; j < ne; ++j) {
    const double* y = Y + static_cast<std::ptrdiff_t>(j) * n;
    double sum = 0;
    for (Index i = 0; i < n; ++i) sum += y[i] * t[i];
    out[j] += sum;
  }
}

#endif  // CONEFLOW_DETAIL_SIMD_GEMM

// ---- dispatch --------------------------------------------------------------------------------

/// Whether this CPU runs the AVX2+FMA forms (read once).
inline bool wide_kernels() { return simd::supported(simd::Isa::Avx2); }

/// x = L^{-1} x (a factor in prepare_solves form).
template <int N>
void solve_lower(bool wide, const double* l, Index n, double* x) {
#ifdef CONEFLOW_DETAIL_SIMD_GEMM
  if (wide) return solve_lower_avx2<N>(l, n, x);
#endif
  (void)wide;
  solve_lower_portable<N>(l, n, x);
}

/// x = L^{-T} x (a factor in prepare_solves form).
template <int N>
void solve_lower_transpose(bool wide, const double* l, Index n, double* x) {
#ifdef CONEFLOW_DETAIL_SIMD_GEMM
  if (wide) return solve_lower_transpose_avx2<N>(l, n, x);
#endif
  (void)wide;
  solve_lower_transpose_portable<N>(l, n, x);
}

/// out[j] += Y(:, j)' t for the ne columns of Y (n x ne).
template <int N>
void add_transposed_product(bool wide, const double* Y, Index n, Index ne, const double* t,
                            double* out) {
#ifdef CONEFLOW_DETAIL_SIMD_GEMM
  if (wide) return add_transposed_product_avx2<N>(Y, n, ne, t, out);
#endif
  (void)wide;
  add_transposed_product_portable<N>(Y, n, ne, t, out);
}

/// t -= Y y (Y n x ne, y of length ne).
template <int N>
void subtract_product(bool wide, const double* Y, Index n, Index ne, const double* y, double* t) {
#ifdef CONEFLOW_DETAIL_SIMD_GEMM
  if (wide) return simd::gemv_n_avx2(size_of<N>(n), ne, -1.0, Y, size_of<N>(n), y, t);
#endif
  (void)wide;
  subtract_product_portable<N>(Y, n, ne, y, t);
}

}  // namespace small_dense
}  // namespace detail
}  // namespace coneflow
