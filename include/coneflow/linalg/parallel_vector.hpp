// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
// Coefficient-wise vector arithmetic over the OpenMP threads, for the interior-point method's
// per-iteration vector work (dozens of passes over vectors of a million entries on a
// finite-element step, each of them a serial Eigen loop otherwise; docs/performance.md, session
// 12). Only coefficient-wise work is split: every entry is computed exactly as the serial
// expression computes it, so the results do not depend on the thread count. Reductions whose
// value would depend on the summation order (dot products) stay with Eigen.

#include <algorithm>
#include <cmath>
#include <limits>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "coneflow/core/types.hpp"

namespace coneflow {
namespace detail {

/// From this many coefficients on, the functions below split the work over the threads; below,
/// a parallel region's start-up (microseconds) would cost as much as the loop.
constexpr Index kParallelVectorSize = Index(1) << 16;

/// The largest |v| of a stream of values, NaN-sticky: a NaN anywhere makes the result NaN, so
/// that a residual with a NaN can never pass a tolerance (Eigen's maxCoeff leaves NaN
/// unspecified). Padded to a cache line: one per thread, side by side in an array.
struct alignas(64) MaxAbs {
  double value = 0;
  bool nan = false;
  void add(double v) {
    const double a = std::abs(v);
    if (a > value)
      value = a;
    else if (a != a)
      nan = true;
  }
  void merge(const MaxAbs& other) {
    value = std::max(value, other.value);
    nan = nan || other.nan;
  }
  double result() const { return nan ? std::numeric_limits<double>::quiet_NaN() : value; }
};

/// Calls f(begin, end) on contiguous ranges covering [0, n), one per thread (range starts a
/// multiple of 8 coefficients, so Eigen's aligned packets line up), or once on [0, n) when n is
/// small. f must only write coefficients of its own range.
template <class F>
void for_each_range(Index n, F&& f) {
#ifdef _OPENMP
  if (n >= kParallelVectorSize && omp_get_max_threads() > 1) {
#pragma omp parallel
    {
      const Index t = omp_get_thread_num(), nt = omp_get_num_threads();
      auto start = [&](Index k) { return k == nt ? n : std::min(n, (n * k / nt) & ~Index(7)); };
      const Index begin = start(t), end = start(t + 1);
      if (end > begin) f(begin, end);
    }
    return;
  }
#endif
  f(Index(0), n);
}

/// dst = expr for a coefficient-wise expression (sums, scalings, quotients of vectors; no
/// products of matrices), over the threads. expr may read dst at the same index (x = x + a dx).
template <class Expr>
void parallel_assign(Vector& dst, const Eigen::MatrixBase<Expr>& expr) {
  const Index n = expr.size();
  if (dst.size() != n) dst.resize(n);
  const Expr& e = expr.derived();
  for_each_range(n, [&](Index begin, Index end) {
    dst.segment(begin, end - begin) = e.segment(begin, end - begin);
  });
}

/// max |v_i| over the threads; 0 for an empty vector, NaN if any entry is NaN (so that a residual
/// with a NaN never passes a tolerance).
inline double parallel_inf_norm(const Vector& v) {
  const Index n = v.size();
  MaxAbs all;
#pragma omp parallel if (n >= kParallelVectorSize)
  {
    MaxAbs mine;
#pragma omp for schedule(static) nowait
    for (Index i = 0; i < n; ++i) mine.add(v[i]);
#pragma omp critical(coneflow_parallel_inf_norm)
    all.merge(mine);  // a maximum: the order of the merges does not matter
  }
  return all.result();
}

/// Whether every entry of v is finite, over the threads.
inline bool parallel_all_finite(const Vector& v) {
  const Index n = v.size();
  bool bad = false;
#pragma omp parallel for schedule(static) reduction(|| : bad) if (n >= kParallelVectorSize)
  for (Index i = 0; i < n; ++i) bad = bad || !std::isfinite(v[i]);
  return !bad;
}

}  // namespace detail
}  // namespace coneflow
