// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
// One pass over the interior-point method's constraint matrix A (and its symmetric P) for the
// products every residual and termination test needs, with the arithmetic that consumes them
// done in the same pass (docs/performance.md, session 12).
//
// Why: on a finite-element step A is the largest array the iterations read besides the condensed
// blocks (about 270 MB at 22k elements), and each KKT residual used to be one pass over A for
// A x and A'z followed by eight passes of vector arithmetic over the results, each its own loop
// on one thread. Handing every column's and every row's products to a callback lets the caller
// finish ex(j) and ez(i), and their norms, while the values are in registers, on all threads.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "coneflow/core/types.hpp"
#include "coneflow/linalg/parallel_vector.hpp"

namespace coneflow {
namespace detail {

/// Most threads a product pass runs on; the callers' per-thread partial results are fixed-size
/// arrays of this length (no allocation inside the iterations).
constexpr int kMaxPassThreads = 64;

/// Threads a product pass over M uses: one below 200,000 nonzeros (a parallel region would cost
/// as much as the pass), else OpenMP's count, at most kMaxPassThreads.
inline int product_pass_threads(const SparseMatrix& M) {
#ifdef _OPENMP
  if (M.nonZeros() >= 200000) return std::min(omp_get_max_threads(), kMaxPassThreads);
#else
  (void)M;
#endif
  return 1;
}

/// Column j's products, handed to a pass's column callback. With Absolute also the products of
/// the absolute values; without P, px and abs_px are 0.
struct ColumnProducts {
  double atz = 0;      ///< (A'z)_j
  double abs_atz = 0;  ///< (|A|'|z|)_j
  double px = 0;       ///< (P x)_j = (P'x)_j, P symmetric
  double abs_px = 0;   ///< (|P||x|)_j
};

/// One pass over the columns of A (rows x cols, column-major) and, if given, of the symmetric
/// P (cols x cols). Calls on_column(thread, j, ColumnProducts) once for every column j and then
/// on_row(thread, i, (A x)_i, (|A||x|)_i) once for every row i (abs 0 without Absolute), each
/// from the thread numbered `thread` (below product_pass_threads(A)), so that a caller can keep
/// per-thread partial results without locks. All on_column calls finish before the first
/// on_row.
///
/// Columns go to the threads in ranges of equal nonzeros of A; A x (and |A||x|) is added into a
/// per-thread slice of `scratch` (grown once) and the slices are summed row-parallel, in thread
/// order, so the results depend on the thread count only through that sum. Column j's entries
/// are summed in storage order, in the order Eigen's row-major product sums them (P'x with P
/// column-major), so the products equal Eigen's (M.transpose() * z, P.transpose() * x) to the
/// last bit; on one thread A x equals Eigen's too. Works on uncompressed matrices as well.
template <bool Absolute, class OnColumn, class OnRow>
void product_pass(const SparseMatrix& A, const SparseMatrix* P, const Vector& x, const Vector& z,
                  Vector& scratch, OnColumn&& on_column, OnRow&& on_row) {
  const Index rows = A.rows(), cols = A.cols();
  const int threads = product_pass_threads(A);
  constexpr int per_thread = Absolute ? 2 : 1;  // slices per thread: A x, and |A||x|
  const std::ptrdiff_t stride = rows;
  if (scratch.size() < stride * threads * per_thread) scratch.resize(stride * threads * per_thread);
  const Index* a_outer = A.outerIndexPtr();
  const Index* a_count = A.innerNonZeroPtr();  // null when compressed
  const Index* a_inner = A.innerIndexPtr();
  const double* a_value = A.valuePtr();
  const Index* p_outer = P ? P->outerIndexPtr() : nullptr;
  const Index* p_count = P ? P->innerNonZeroPtr() : nullptr;
  const Index* p_inner = P ? P->innerIndexPtr() : nullptr;
  const double* p_value = P ? P->valuePtr() : nullptr;
  const double nnz = static_cast<double>(a_outer[cols]);
  const double* xd = x.data();
  const double* zd = z.data();
  double* slices = scratch.data();
#pragma omp parallel num_threads(threads) if (threads > 1)
  {
    int t = 0, nt = 1;
#ifdef _OPENMP
    t = omp_get_thread_num();
    nt = omp_get_num_threads();
#endif
    auto first_column = [&](int share) {
      const Index target = static_cast<Index>(nnz * share / nt);
      return static_cast<Index>(std::lower_bound(a_outer, a_outer + cols, target) - a_outer);
    };
    const Index c0 = first_column(t), c1 = t + 1 == nt ? cols : first_column(t + 1);
    double* ax = slices + stride * per_thread * t;
    double* abs_ax = Absolute ? ax + stride : nullptr;
    std::fill(ax, ax + rows, 0.0);
    if (Absolute) std::fill(abs_ax, abs_ax + rows, 0.0);
    for (Index j = c0; j < c1; ++j) {
      ColumnProducts c;
      const double xj = xd[j];
      const Index a_end = a_count ? a_outer[j] + a_count[j] : a_outer[j + 1];
      if (Absolute) {
        const double abs_xj = std::abs(xj);
        for (Index p = a_outer[j]; p < a_end; ++p) {
          const Index i = a_inner[p];
          const double v = a_value[p], abs_v = std::abs(v);
          ax[i] += v * xj;
          abs_ax[i] += abs_v * abs_xj;
          c.atz += v * zd[i];
          c.abs_atz += abs_v * std::abs(zd[i]);
        }
      } else {
        for (Index p = a_outer[j]; p < a_end; ++p) {
          const Index i = a_inner[p];
          ax[i] += a_value[p] * xj;
          c.atz += a_value[p] * zd[i];
        }
      }
      if (P) {
        const Index p_end = p_count ? p_outer[j] + p_count[j] : p_outer[j + 1];
        for (Index p = p_outer[j]; p < p_end; ++p) {
          c.px += p_value[p] * xd[p_inner[p]];
          if (Absolute) c.abs_px += std::abs(p_value[p]) * std::abs(xd[p_inner[p]]);
        }
      }
      on_column(t, j, c);
    }
#pragma omp barrier
#pragma omp for schedule(static)
    for (Index i = 0; i < rows; ++i) {
      double sum = 0, abs_sum = 0;
      for (int u = 0; u < nt; ++u) {
        sum += slices[stride * per_thread * u + i];
        if (Absolute) abs_sum += slices[stride * (per_thread * u + 1) + i];
      }
      on_row(t, i, sum, abs_sum);
    }
  }
}

}  // namespace detail
}  // namespace coneflow
