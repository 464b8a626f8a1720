// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// C -= A B' for column-major double matrices with micro-kernels for AVX2+FMA and AVX-512,
/// chosen at run time from the CPU (CPUID), so a binary built for baseline x86-64 (SSE2, what
/// Eigen's kernels are compiled for without -march) still gets the machine's vector units. The
/// dense updates of backend::Supernodal (SimdKernels policy) are this product; its triangular
/// solves use the matrix-vector products y += alpha A x and y -= A' x at the end of this file.
///
/// The scheme is the usual one of optimised BLAS (Goto & van de Geijn, ACM TOMS 34(3), 2008):
/// B's depth panel is packed into slivers of NR rows, A's into slivers of MR rows, and a
/// register-blocked MR x NR micro-kernel runs over the packed slivers. Packing buffers are
/// per thread and grow only (no allocation once they reached the largest panel).

#include <algorithm>
#include <cstddef>
#include <cstring>
#include <vector>

#include "coneflow/core/types.hpp"

#if (defined(__x86_64__) || defined(_M_X64)) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>
#define CONEFLOW_DETAIL_SIMD_GEMM 1
#endif

namespace coneflow {

/// Instruction sets the SIMD kernels (SimdKernels) exist for, best last. None: the portable
/// product of the caller (Eigen's kernels, compiled for the build's instruction set).
enum class SimdIsa { None, Avx2, Avx512 };

/// Kernel policy of backend::BasicSupernodal (the default): the rank updates and the bulk of
/// the triangular solves are detail::simd::gemm_nt_sub, whose micro-kernel is chosen at run time
/// for the CPU (AVX-512, else AVX2+FMA); the small diagonal LL' and triangular blocks, and every
/// kernel on a CPU with neither instruction set, are Eigen's (as EigenKernels).
struct SimdKernels {
  static constexpr const char* name = "simd";  ///< the kernels in reports
};

namespace detail {
namespace simd {

using Isa = SimdIsa;

inline const char* to_string(Isa isa) {
  switch (isa) {
    case Isa::Avx2: return "avx2+fma";
    case Isa::Avx512: return "avx512f";
    default: return "none";
  }
}

/// Whether this CPU (and compiler) can run the kernels for `isa`. CPUID is read once: the
/// dispatchers below ask on every call, once per supernode in the triangular solves.
inline bool supported(Isa isa) {
#ifdef CONEFLOW_DETAIL_SIMD_GEMM
  static const bool avx2 = (__builtin_cpu_init(),  // needed when first called from a static
                            __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma"));
  static const bool avx512 = (__builtin_cpu_init(), __builtin_cpu_supports("avx512f") != 0);
  switch (isa) {
    case Isa::Avx2: return avx2;
    case Isa::Avx512: return avx512;
    default: return true;
  }
#else
  return isa == Isa::None;
#endif
}

/// The best instruction set of this CPU, detected once.
inline Isa best_isa() {
  static const Isa isa = supported(Isa::Avx512) ? Isa::Avx512
                         : supported(Isa::Avx2) ? Isa::Avx2
                                                : Isa::None;
  return isa;
}

#ifdef CONEFLOW_DETAIL_SIMD_GEMM

constexpr Index kDepth = 256;    // KC: depth of a packed panel (A sliver + B sliver fit L1)
constexpr Index kRowBlock = 96;  // MC: rows of A packed at once (96 x 256 doubles: 192 KiB, L2)
constexpr Index kColBlock = 2048;  // NC: rows of B packed at once (4 MiB)

// Per-thread packing storage, grown to the largest request and then reused.
inline double* pack_buffer(int which, std::size_t doubles) {
  thread_local std::vector<double> buffers[2];
  std::vector<double>& b = buffers[which];
  if (b.size() < doubles) b.resize(doubles);
  return b.data();
}

// Rows [r0, r0 + rows) of the columns [p0, p0 + depth) of M (column-major, leading dimension
// ld), packed into slivers of R rows: sliver s holds, for p = 0..depth-1, its R rows of column
// p0 + p (zero beyond the last row).
template <int R>
void pack_slivers(const double* M, Index ld, Index r0, Index rows, Index p0, Index depth,
                  double* out) {
  for (Index s = 0; s < rows; s += R) {
    const Index valid = std::min<Index>(R, rows - s);
    const double* src = M + (r0 + s) + p0 * ld;
    if (valid == R) {
      for (Index p = 0; p < depth; ++p, out += R) std::memcpy(out, src + p * ld, sizeof(double) * R);
    } else {
      for (Index p = 0; p < depth; ++p, out += R) {
        Index i = 0;
        for (; i < valid; ++i) out[i] = src[p * ld + i];
        for (; i < R; ++i) out[i] = 0.0;
      }
    }
  }
}

// C(0:mr, 0:nr) -= tile (MR x NR, column-major) for an edge tile.
template <int MR, int NR>
void subtract_tile(const double* tile, double* c, Index ldc, Index mr, Index nr) {
  for (Index j = 0; j < nr; ++j)
    for (Index i = 0; i < mr; ++i) c[i + j * ldc] -= tile[i + j * MR];
}

// The accumulators of both micro-kernels must live in registers for the whole depth loop. GCC
// keeps an array of vector accumulators in memory (a store per FMA, measured 11-13 GFlop/s
// instead of 26-44 for AVX2 on a Zen 3 core) unless every access to it has a constant index
// after full unrolling: hence the unroll pragmas on the AVX-512 kernel's column loops (its 24
// accumulators, checked in the disassembly: no stack access in the loop) and named accumulators
// in the AVX2 one, for which the pragmas did not suffice.

// AVX-512 micro-kernel: C (24 x 8) -= a-sliver (24 x depth) * b-sliver' (depth x 8); 24 of the
// 32 zmm registers hold C.
constexpr int kMr512 = 24, kNr512 = 8;
__attribute__((target("avx512f"))) inline void kernel_avx512(Index depth, const double* a,
                                                              const double* b, double* c,
                                                              Index ldc, Index mr, Index nr) {
  __m512d c0[kNr512], c1[kNr512], c2[kNr512];
#pragma GCC unroll 8
  for (int j = 0; j < kNr512; ++j) c0[j] = c1[j] = c2[j] = _mm512_setzero_pd();
  for (Index p = 0; p < depth; ++p, a += kMr512, b += kNr512) {
    const __m512d a0 = _mm512_loadu_pd(a), a1 = _mm512_loadu_pd(a + 8),
                  a2 = _mm512_loadu_pd(a + 16);
#pragma GCC unroll 8
    for (int j = 0; j < kNr512; ++j) {
      const __m512d bj = _mm512_set1_pd(b[j]);
      c0[j] = _mm512_fmadd_pd(a0, bj, c0[j]);
      c1[j] = _mm512_fmadd_pd(a1, bj, c1[j]);
      c2[j] = _mm512_fmadd_pd(a2, bj, c2[j]);
    }
  }
  if (mr == kMr512 && nr == kNr512) {
#pragma GCC unroll 8
    for (int j = 0; j < kNr512; ++j) {
      double* cj = c + j * ldc;
      _mm512_storeu_pd(cj, _mm512_sub_pd(_mm512_loadu_pd(cj), c0[j]));
      _mm512_storeu_pd(cj + 8, _mm512_sub_pd(_mm512_loadu_pd(cj + 8), c1[j]));
      _mm512_storeu_pd(cj + 16, _mm512_sub_pd(_mm512_loadu_pd(cj + 16), c2[j]));
    }
    return;
  }
  alignas(64) double tile[kMr512 * kNr512];
#pragma GCC unroll 8
  for (int j = 0; j < kNr512; ++j) {
    _mm512_store_pd(tile + j * kMr512, c0[j]);
    _mm512_store_pd(tile + j * kMr512 + 8, c1[j]);
    _mm512_store_pd(tile + j * kMr512 + 16, c2[j]);
  }
  subtract_tile<kMr512, kNr512>(tile, c, ldc, mr, nr);
}

// One column of the AVX2 tile: c0..c2 (rows 0-3, 4-7, 8-11) += a0..a2 * b. Inlined into the
// kernel, where c0..c2 are its named accumulators (registers, see above).
__attribute__((target("avx2,fma"), always_inline)) inline void tile_column_avx2(
    __m256d a0, __m256d a1, __m256d a2, const double* b, __m256d& c0, __m256d& c1, __m256d& c2) {
  const __m256d bj = _mm256_broadcast_sd(b);
  c0 = _mm256_fmadd_pd(a0, bj, c0);
  c1 = _mm256_fmadd_pd(a1, bj, c1);
  c2 = _mm256_fmadd_pd(a2, bj, c2);
}

// AVX2 + FMA micro-kernel: C (12 x 4) -= a-sliver (12 x depth) * b-sliver' (depth x 4); 12 of
// the 16 ymm registers hold C, accumulator cIJ for rows 4I..4I+3 of column J.
constexpr int kMr256 = 12, kNr256 = 4;
__attribute__((target("avx2,fma"))) inline void kernel_avx2(Index depth, const double* a,
                                                             const double* b, double* c,
                                                             Index ldc, Index mr, Index nr) {
  __m256d c00 = _mm256_setzero_pd(), c10 = c00, c20 = c00, c01 = c00, c11 = c00, c21 = c00,
          c02 = c00, c12 = c00, c22 = c00, c03 = c00, c13 = c00, c23 = c00;
  for (Index p = 0; p < depth; ++p, a += kMr256, b += kNr256) {
    const __m256d a0 = _mm256_loadu_pd(a), a1 = _mm256_loadu_pd(a + 4),
                  a2 = _mm256_loadu_pd(a + 8);
    tile_column_avx2(a0, a1, a2, b, c00, c10, c20);
    tile_column_avx2(a0, a1, a2, b + 1, c01, c11, c21);
    tile_column_avx2(a0, a1, a2, b + 2, c02, c12, c22);
    tile_column_avx2(a0, a1, a2, b + 3, c03, c13, c23);
  }
  const __m256d columns[kNr256][3] = {
      {c00, c10, c20}, {c01, c11, c21}, {c02, c12, c22}, {c03, c13, c23}};
  if (mr == kMr256 && nr == kNr256) {
    for (int j = 0; j < kNr256; ++j) {
      double* cj = c + j * ldc;
      _mm256_storeu_pd(cj, _mm256_sub_pd(_mm256_loadu_pd(cj), columns[j][0]));
      _mm256_storeu_pd(cj + 4, _mm256_sub_pd(_mm256_loadu_pd(cj + 4), columns[j][1]));
      _mm256_storeu_pd(cj + 8, _mm256_sub_pd(_mm256_loadu_pd(cj + 8), columns[j][2]));
    }
    return;
  }
  alignas(32) double tile[kMr256 * kNr256];
  for (int j = 0; j < kNr256; ++j) {
    _mm256_store_pd(tile + j * kMr256, columns[j][0]);
    _mm256_store_pd(tile + j * kMr256 + 4, columns[j][1]);
    _mm256_store_pd(tile + j * kMr256 + 8, columns[j][2]);
  }
  subtract_tile<kMr256, kNr256>(tile, c, ldc, mr, nr);
}

// The blocked loops around a micro-kernel of MR x NR.
template <int MR, int NR, class Kernel>
void gemm_nt_sub_blocked(Index m, Index n, Index k, const double* A, Index lda, const double* B,
                         Index ldb, double* C, Index ldc, Kernel kernel) {
  const Index nc_max = std::min(n, kColBlock), kc_max = std::min(k, kDepth);
  const Index mc_max = std::min(m, kRowBlock);
  double* bpack = pack_buffer(0, static_cast<std::size_t>((nc_max + NR - 1) / NR * NR * kc_max));
  double* apack = pack_buffer(1, static_cast<std::size_t>((mc_max + MR - 1) / MR * MR * kc_max));
  for (Index jc = 0; jc < n; jc += kColBlock) {
    const Index nc = std::min(kColBlock, n - jc);
    for (Index pc = 0; pc < k; pc += kDepth) {
      const Index kc = std::min(kDepth, k - pc);
      pack_slivers<NR>(B, ldb, jc, nc, pc, kc, bpack);
      for (Index ic = 0; ic < m; ic += kRowBlock) {
        const Index mc = std::min(kRowBlock, m - ic);
        pack_slivers<MR>(A, lda, ic, mc, pc, kc, apack);
        for (Index jr = 0; jr < nc; jr += NR) {
          const Index nr = std::min<Index>(NR, nc - jr);
          const double* bs = bpack + jr * kc;
          for (Index ir = 0; ir < mc; ir += MR) {
            const Index mr = std::min<Index>(MR, mc - ir);
            kernel(kc, apack + ir * kc, bs, C + (ic + ir) + (jc + jr) * ldc, ldc, mr, nr);
          }
        }
      }
    }
  }
}

// Matrix-vector products for AVX2+FMA (also what an AVX-512 CPU runs: they stream the matrix
// from memory or L2, where 512-bit registers gain little). Four columns at a time: y += alpha A x
// adds their four products into y in one load and store of y (two independent sums, so one FMA
// chain is not the bound); y -= A'x keeps two 4-wide partial sums per column over 8 rows.
__attribute__((target("avx2,fma"))) inline double horizontal_sum(__m256d v) {
  const __m128d lo = _mm256_castpd256_pd128(v), hi = _mm256_extractf128_pd(v, 1);
  const __m128d pair = _mm_add_pd(lo, hi);
  return _mm_cvtsd_f64(_mm_add_sd(pair, _mm_unpackhi_pd(pair, pair)));
}

__attribute__((target("avx2,fma"))) inline void gemv_n_avx2(Index m, Index n, double alpha,
                                                             const double* A, Index lda,
                                                             const double* x, double* y) {
  Index j = 0;
  for (; j + 4 <= n; j += 4) {
    const double* a0 = A + static_cast<std::ptrdiff_t>(j) * lda;
    const double *a1 = a0 + lda, *a2 = a1 + lda, *a3 = a2 + lda;
    const double s0 = alpha * x[j], s1 = alpha * x[j + 1], s2 = alpha * x[j + 2],
                 s3 = alpha * x[j + 3];
    const __m256d x0 = _mm256_set1_pd(s0), x1 = _mm256_set1_pd(s1), x2 = _mm256_set1_pd(s2),
                  x3 = _mm256_set1_pd(s3);
    Index i = 0;
    for (; i + 4 <= m; i += 4) {
      __m256d u = _mm256_mul_pd(_mm256_loadu_pd(a0 + i), x0);
      __m256d v = _mm256_mul_pd(_mm256_loadu_pd(a1 + i), x1);
      u = _mm256_fmadd_pd(_mm256_loadu_pd(a2 + i), x2, u);
      v = _mm256_fmadd_pd(_mm256_loadu_pd(a3 + i), x3, v);
      _mm256_storeu_pd(y + i, _mm256_add_pd(_mm256_loadu_pd(y + i), _mm256_add_pd(u, v)));
    }
    for (; i < m; ++i) y[i] += (a0[i] * s0 + a1[i] * s1) + (a2[i] * s2 + a3[i] * s3);
  }
  for (; j < n; ++j) {
    const double* a = A + static_cast<std::ptrdiff_t>(j) * lda;
    const double xj = alpha * x[j];
    for (Index i = 0; i < m; ++i) y[i] += a[i] * xj;
  }
}

__attribute__((target("avx2,fma"))) inline void gemv_t_sub_avx2(Index m, Index n, const double* A,
                                                                 Index lda, const double* x,
                                                                 double* y) {
  Index j = 0;
  for (; j + 4 <= n; j += 4) {
    const double* a0 = A + static_cast<std::ptrdiff_t>(j) * lda;
    const double *a1 = a0 + lda, *a2 = a1 + lda, *a3 = a2 + lda;
    __m256d s0 = _mm256_setzero_pd(), s1 = s0, s2 = s0, s3 = s0, t0 = s0, t1 = s0, t2 = s0,
            t3 = s0;
    Index i = 0;
    for (; i + 8 <= m; i += 8) {
      const __m256d xa = _mm256_loadu_pd(x + i), xb = _mm256_loadu_pd(x + i + 4);
      s0 = _mm256_fmadd_pd(_mm256_loadu_pd(a0 + i), xa, s0);
      s1 = _mm256_fmadd_pd(_mm256_loadu_pd(a1 + i), xa, s1);
      s2 = _mm256_fmadd_pd(_mm256_loadu_pd(a2 + i), xa, s2);
      s3 = _mm256_fmadd_pd(_mm256_loadu_pd(a3 + i), xa, s3);
      t0 = _mm256_fmadd_pd(_mm256_loadu_pd(a0 + i + 4), xb, t0);
      t1 = _mm256_fmadd_pd(_mm256_loadu_pd(a1 + i + 4), xb, t1);
      t2 = _mm256_fmadd_pd(_mm256_loadu_pd(a2 + i + 4), xb, t2);
      t3 = _mm256_fmadd_pd(_mm256_loadu_pd(a3 + i + 4), xb, t3);
    }
    double r0 = horizontal_sum(_mm256_add_pd(s0, t0)), r1 = horizontal_sum(_mm256_add_pd(s1, t1));
    double r2 = horizontal_sum(_mm256_add_pd(s2, t2)), r3 = horizontal_sum(_mm256_add_pd(s3, t3));
    for (; i < m; ++i) {
      r0 += a0[i] * x[i];
      r1 += a1[i] * x[i];
      r2 += a2[i] * x[i];
      r3 += a3[i] * x[i];
    }
    y[j] -= r0;
    y[j + 1] -= r1;
    y[j + 2] -= r2;
    y[j + 3] -= r3;
  }
  for (; j < n; ++j) {
    const double* a = A + static_cast<std::ptrdiff_t>(j) * lda;
    double r = 0;
    for (Index i = 0; i < m; ++i) r += a[i] * x[i];
    y[j] -= r;
  }
}

#endif  // CONEFLOW_DETAIL_SIMD_GEMM

// Whether the matrix-vector kernels run for `isa`: any SIMD set (an AVX-512 CPU has AVX2+FMA).
inline bool gemv_kernels_run(Isa isa) { return isa != Isa::None && supported(Isa::Avx2); }

/// y += alpha A x with A m x n column-major (leading dimension lda), y of m entries, for `isa`
/// (AVX2 and AVX-512 both run the AVX2+FMA kernel). Returns false (y untouched) when `isa` is
/// None or not available here: the caller then uses its portable product.
inline bool gemv_n_add(Isa isa, Index m, Index n, double alpha, const double* A, Index lda,
                       const double* x, double* y) {
#ifdef CONEFLOW_DETAIL_SIMD_GEMM
  if (gemv_kernels_run(isa)) {
    gemv_n_avx2(m, n, alpha, A, lda, x, y);
    return true;
  }
#else
  (void)m, (void)n, (void)alpha, (void)A, (void)lda, (void)x, (void)y;
#endif
  (void)isa;
  return false;
}

/// y -= A' x with A m x n column-major (leading dimension lda), x of m and y of n entries; the
/// kernels and the return value as for gemv_n_add.
inline bool gemv_t_sub(Isa isa, Index m, Index n, const double* A, Index lda, const double* x,
                       double* y) {
#ifdef CONEFLOW_DETAIL_SIMD_GEMM
  if (gemv_kernels_run(isa)) {
    gemv_t_sub_avx2(m, n, A, lda, x, y);
    return true;
  }
#else
  (void)m, (void)n, (void)A, (void)lda, (void)x, (void)y;
#endif
  (void)isa;
  return false;
}

/// C -= A B' with C m x n, A m x k, B n x k, all column-major with the given leading dimensions,
/// by the kernels of `isa`. Returns false (C untouched) when `isa` is None or not available
/// here: the caller then uses its portable product.
inline bool gemm_nt_sub(Isa isa, Index m, Index n, Index k, const double* A, Index lda,
                        const double* B, Index ldb, double* C, Index ldc) {
  if (m <= 0 || n <= 0 || k <= 0) return true;  // nothing to subtract
#ifdef CONEFLOW_DETAIL_SIMD_GEMM
  if (isa == Isa::Avx512 && supported(Isa::Avx512)) {
    gemm_nt_sub_blocked<kMr512, kNr512>(m, n, k, A, lda, B, ldb, C, ldc, kernel_avx512);
    return true;
  }
  if (isa == Isa::Avx2 && supported(Isa::Avx2)) {
    gemm_nt_sub_blocked<kMr256, kNr256>(m, n, k, A, lda, B, ldb, C, ldc, kernel_avx2);
    return true;
  }
#else
  (void)A, (void)lda, (void)B, (void)ldb, (void)C, (void)ldc;
#endif
  (void)isa;
  return false;
}

}  // namespace simd
}  // namespace detail
}  // namespace coneflow
