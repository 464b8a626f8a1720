// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Kernels for the small dense matrices of the condensed KKT system (one element's stresses and
/// inertia variables: n = 10, 24, 30): in the assembly of S, the Cholesky factor of each block
/// (cholesky_prepared) and its E Q^{-1} E' (solve_gram); in the solves, triangular solves with
/// that factor and the products with a tall Y (n x ne). Each in a portable form and an AVX2+FMA
/// form chosen per call (`wide`, from simd::supported). Y y and the substitutions' panel updates are simd_gemm.hpp's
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
#include <cmath>
#include <cstddef>
#include <limits>
#include <type_traits>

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

// Cholesky factorisation into the prepare_solves form, left-looking: column j of L is
// (Q(j:n, j) - L(j:n, 0:j) L(j, 0:j)') / L(j, j), where L(j, 0:j) is the mirrored, contiguous
// column j above the diagonal (written as each earlier column finished). `update` is the
// column update y -= A x (the portable loop or simd::gemv_n_avx2). False when a pivot is not
// positive and finite (NaN included), the rest of l then unspecified.
template <class Update>
bool cholesky_prepared_with(double* l, Index n, Update&& update) {
  for (Index j = 0; j < n; ++j) {
    double* col = l + static_cast<std::ptrdiff_t>(j) * n;
    update(n - j, j, l + j, n, col, col + j);
    const double pivot = col[j];
    if (!(pivot > 0) || !(pivot < std::numeric_limits<double>::infinity())) return false;
    const double inv = 1.0 / std::sqrt(pivot);
    col[j] = inv;
    for (Index i = j + 1; i < n; ++i) {
      const double lij = col[i] * inv;
      col[i] = lij;
      l[j + static_cast<std::ptrdiff_t>(i) * n] = lij;
    }
  }
  return true;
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

/// Rows of the scratch that solve_gram works in: ne rounded up to whole 4-wide vectors.
inline Index padded_rows(Index ne) { return (ne + 3) / 4 * 4; }

// Z(:, j) = E(:, j) (or, with y_ready, the row j of Y', i.e. Y's column entries Y(j, :)) for the
// n columns of the padded scratch z (ld = padded_rows(ne)), zeros below row ne.
inline void load_gram_scratch(const double* E, Index n, Index ne, const double* Y, bool y_ready,
                              double* z) {
  const Index ld = padded_rows(ne);
  for (Index j = 0; j < n; ++j) {
    double* zj = z + static_cast<std::ptrdiff_t>(j) * ld;
    if (y_ready)
      for (Index i = 0; i < ne; ++i) zj[i] = Y[j + static_cast<std::ptrdiff_t>(i) * n];
    else
      std::copy(E + static_cast<std::ptrdiff_t>(j) * ne,
                E + static_cast<std::ptrdiff_t>(j + 1) * ne, zj);
    std::fill(zj + ne, zj + ld, 0.0);
  }
}

// Y = Z' (n x ne, leading dimension n) from the padded scratch.
inline void store_gram_solution(const double* z, Index n, Index ne, double* Y) {
  const Index ld = padded_rows(ne);
  for (Index i = 0; i < ne; ++i)
    for (Index j = 0; j < n; ++j)
      Y[j + static_cast<std::ptrdiff_t>(i) * n] = z[i + static_cast<std::ptrdiff_t>(j) * ld];
}

template <int N>
void solve_gram_portable(const double* l, Index n_, Index ne, bool solve, double* z, double* m) {
  const Index n = size_of<N>(n_), ld = padded_rows(ne);
  for (Index j = 0; solve && j < n; ++j) {
    double* zj = z + static_cast<std::ptrdiff_t>(j) * ld;
    const double* u = l + static_cast<std::ptrdiff_t>(j) * n;  // L(j, 0:j), mirrored
    for (Index k = 0; k < j; ++k) {
      const double* zk = z + static_cast<std::ptrdiff_t>(k) * ld;
      const double ujk = u[k];
      for (Index i = 0; i < ld; ++i) zj[i] -= zk[i] * ujk;
    }
    const double inv = l[j + static_cast<std::ptrdiff_t>(j) * n];
    for (Index i = 0; i < ld; ++i) zj[i] *= inv;
  }
  for (Index c = 0; c < ne; ++c)
    for (Index i = c; i < ne; ++i) {
      double sum = 0;
      for (Index k = 0; k < n; ++k)
        sum += z[i + static_cast<std::ptrdiff_t>(k) * ld] *
               z[c + static_cast<std::ptrdiff_t>(k) * ld];
      m[i + static_cast<std::ptrdiff_t>(c) * ld] = sum;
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

// Rows [0, 4V) of solve_gram's triangular solve, z offset to the first of them: V 4-wide
// accumulators per column of Z (V <= 8 keeps them and the broadcast in the 16 registers), the
// columns in order, each against all the earlier ones.
template <int V>
__attribute__((target("avx2,fma"))) void solve_gram_rows_avx2(const double* l, Index n, double* z,
                                                              Index ld) {
  for (Index j = 0; j < n; ++j) {
    double* zj = z + static_cast<std::ptrdiff_t>(j) * ld;
    const double* u = l + static_cast<std::ptrdiff_t>(j) * n;
    __m256d acc[V];
    for (int v = 0; v < V; ++v) acc[v] = _mm256_loadu_pd(zj + 4 * v);
    for (Index k = 0; k < j; ++k) {
      const __m256d s = _mm256_broadcast_sd(u + k);
      const double* zk = z + static_cast<std::ptrdiff_t>(k) * ld;
      for (int v = 0; v < V; ++v) acc[v] = _mm256_fnmadd_pd(_mm256_loadu_pd(zk + 4 * v), s, acc[v]);
    }
    const __m256d inv = _mm256_broadcast_sd(l + j + static_cast<std::ptrdiff_t>(j) * n);
    for (int v = 0; v < V; ++v) _mm256_storeu_pd(zj + 4 * v, _mm256_mul_pd(acc[v], inv));
  }
}

// Rows [0, 4V) of column c of the Gram Z Z' (z offset to the first row, zc = &Z(c, 0)).
template <int V>
__attribute__((target("avx2,fma"))) void gram_rows_avx2(const double* z, Index ld, Index n,
                                                        const double* zc, double* out) {
  __m256d acc[V];
  for (int v = 0; v < V; ++v) acc[v] = _mm256_setzero_pd();
  for (Index k = 0; k < n; ++k) {
    const __m256d s = _mm256_broadcast_sd(zc + static_cast<std::ptrdiff_t>(k) * ld);
    const double* zk = z + static_cast<std::ptrdiff_t>(k) * ld;
    for (int v = 0; v < V; ++v) acc[v] = _mm256_fmadd_pd(_mm256_loadu_pd(zk + 4 * v), s, acc[v]);
  }
  for (int v = 0; v < V; ++v) _mm256_storeu_pd(out + 4 * v, acc[v]);
}

// Calls f(std::integral_constant<int, V>) for the chunks of up to 8 vectors covering rows
// [r0, ld), with the chunk's first row.
template <class F>
void for_each_row_chunk(Index r0, Index ld, F&& f) {
  for (; r0 < ld; r0 += 32) {
    switch (std::min<Index>(8, (ld - r0) / 4)) {
      case 1: f(std::integral_constant<int, 1>{}, r0); break;
      case 2: f(std::integral_constant<int, 2>{}, r0); break;
      case 3: f(std::integral_constant<int, 3>{}, r0); break;
      case 4: f(std::integral_constant<int, 4>{}, r0); break;
      case 5: f(std::integral_constant<int, 5>{}, r0); break;
      case 6: f(std::integral_constant<int, 6>{}, r0); break;
      case 7: f(std::integral_constant<int, 7>{}, r0); break;
      default: f(std::integral_constant<int, 8>{}, r0); break;
    }
  }
}

template <int N>
__attribute__((target("avx2,fma"))) void solve_gram_avx2(const double* l, Index n_, Index ne,
                                                         bool solve, double* z, double* m) {
  const Index n = size_of<N>(n_), ld = padded_rows(ne);
  if (solve)
    for_each_row_chunk(0, ld, [&](auto v, Index r0) {
      solve_gram_rows_avx2<decltype(v)::value>(l, n, z + r0, ld);
    });
  for (Index c = 0; c < ne; ++c)
    for_each_row_chunk(c / 4 * 4, ld, [&](auto v, Index r0) {
      gram_rows_avx2<decltype(v)::value>(z + r0, ld, n, z + c,
                                         m + r0 + static_cast<std::ptrdiff_t>(c) * ld);
    });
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

/// Factors the SPD matrix Q in `l` (n x n, its lower triangle with the diagonal read, the
/// upper triangle overwritten) as Q = L L' straight into the prepare_solves form (the solves'
/// and solve_gram's input). Eigen's LLT on the fixed-size 24 x 24 took 1.9 us, its column
/// updates being dynamic-size products; this one's are the AVX2 gemv (wide) or a plain loop.
/// False when Q is not numerically positive definite (a pivot <= 0, inf or NaN).
template <int N>
bool cholesky_prepared(bool wide, double* l, Index n) {
  const Index nn = size_of<N>(n);
#ifdef CONEFLOW_DETAIL_SIMD_GEMM
  if (wide)
    return cholesky_prepared_with(l, nn, [](Index m, Index k, const double* A, Index lda,
                                            const double* x, double* y) {
      simd::gemv_n_avx2(m, k, -1.0, A, lda, x, y);
    });
#endif
  (void)wide;
  return cholesky_prepared_with(l, nn, [](Index m, Index k, const double* A, Index lda,
                                          const double* x, double* y) {
    for (Index c = 0; c < k; ++c) {
      const double* a = A + static_cast<std::ptrdiff_t>(c) * lda;
      const double xc = x[c];
      for (Index i = 0; i < m; ++i) y[i] -= a[i] * xc;
    }
  });
}

/// Y = L^{-1} E' and the lower triangle of Y'Y, the condensed KKT's E Q^{-1} E' for Q = L L'
/// (a factor in prepare_solves form, n x n; E ne x n and Y n x ne, column-major with leading
/// dimensions ne and n). Computed as Z = Y' = E L^{-T} in the scratch `z` (padded_rows(ne) x n,
/// the rows padded with zeros to whole 4-wide vectors): the rows of Z are independent
/// substitutions, so each column j, (E(:, j) - Z(:, 0:j) L(j, 0:j)') / L(j, j), is a handful of
/// vector multiply-adds per earlier column, L's row j being the mirrored, contiguous column j
/// of the prepared form. Then Y'Y = Z Z'. Eigen's triangular solve and rank update took 9 us
/// on n = 24, ne = 30 (their blocking and packing are for large matrices). With y_ready, Y is
/// given (a free group sharing an earlier one's matrices) and only its Gram is formed. The
/// Gram's lower triangle (rows i >= c of column c, i < ne) goes to `m`, leading dimension
/// padded_rows(ne); `m` needs padded_rows(ne)^2 doubles.
template <int N>
void solve_gram(bool wide, const double* l, Index n, const double* E, Index ne, double* Y,
                bool y_ready, double* z, double* m) {
  const Index nn = size_of<N>(n);
  load_gram_scratch(E, nn, ne, Y, y_ready, z);
#ifdef CONEFLOW_DETAIL_SIMD_GEMM
  if (wide)
    solve_gram_avx2<N>(l, nn, ne, !y_ready, z, m);
  else
#endif
    solve_gram_portable<N>(l, nn, ne, !y_ready, z, m);
  (void)wide;
  if (!y_ready) store_gram_solution(z, nn, ne, Y);
}

}  // namespace small_dense
}  // namespace detail
}  // namespace coneflow
