// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Ruiz equilibration of a conic problem's data, keeping every cone invariant.

#include <algorithm>
#include <cmath>
#include <vector>

#include "coneflow/conic/cone.hpp"
#include "coneflow/conic/settings.hpp"
#include "coneflow/core/types.hpp"
#include "coneflow/linalg/parallel_vector.hpp"

namespace coneflow {
namespace detail {

/// Diagonal scalings D (variables), E (rows), a cost scale c and a solution scale beta such that
/// the scaled data Ps = c D P D, qs = c D q / beta, As = E A D, bs = E b / beta have rows and
/// columns of comparable infinity norm and |bs| = 1. Iterates map back as x = beta D xs,
/// s = beta E^{-1} ss, z = (beta / c) E zs. E is constant on every second-order and PSD cone
/// (their mean is taken), so s in K iff ss in K. beta matters for data in physical units: a
/// yield cone's offset in Pa (1e5) would otherwise put the iterates 1e5 away from the unit
/// starting point and leave the last digits of the cone margins to cancellation.
struct Equilibration {
  Vector D, E;
  double c = 1;
  double beta = 1;

  Vector unscale_x(const Vector& xs) const { return beta * D.cwiseProduct(xs); }
  Vector unscale_s(const Vector& ss) const { return beta * ss.cwiseQuotient(E); }
  Vector unscale_z(const Vector& zs) const { return (beta / c) * E.cwiseProduct(zs); }

  /// Scales P (full symmetric), q, A, b in place (P and A are made compressed first).
  void compute(SparseMatrix& P, Vector& q, SparseMatrix& A, Vector& b,
               const std::vector<ConeSpec>& cones, const Settings& settings) {
    const Index n = static_cast<Index>(q.size()), m = static_cast<Index>(b.size());
    D.setOnes(n);
    E.setOnes(m);
    c = 1;
    beta = 1;
    if (!settings.equilibrate_enable) return;
    P.makeCompressed();  // scale_and_measure walks the compressed arrays
    A.makeCompressed();
    const double lo = settings.equilibrate_min_scaling, hi = settings.equilibrate_max_scaling;
    auto clamp_inv_sqrt = [&](double v) {
      if (!(v > 0)) return 1.0;
      return std::clamp(1 / std::sqrt(v), lo, hi);
    };
    // Each pass over P and A scales them by the previous pass's factors and takes the maxima
    // of the scaled entries for the next factors (scale_and_measure): max_iter + 1 passes
    // instead of a norm pass and a scaling pass per iteration, on all threads. The same
    // arithmetic as one after the other, so the result does not depend on the thread count.
    Vector fx = Vector::Ones(n), fz = Vector::Ones(m), dx(n), dz(m), p_max(n);
    std::vector<Vector> dz_thread;
    const int passes = settings.equilibrate_max_iter;
    for (int it = 0; it <= passes; ++it) {
      const bool measure = it < passes;
      scale_and_measure(P, A, fz, fx, it > 0, measure, dx, dz, p_max, dz_thread);
      if (!measure) break;
      for (Index j = 0; j < n; ++j) fx[j] = clamp_inv_sqrt(dx[j]);
      for (Index i = 0; i < m; ++i) fz[i] = clamp_inv_sqrt(dz[i]);
      average_over_cones(fz, cones);
      D.array() *= fx.array();
      E.array() *= fz.array();
    }
    q.array() *= D.array();
    b.array() *= E.array();
    const double b_norm = m > 0 ? b.cwiseAbs().maxCoeff() : 0;
    if (b_norm > 0 && std::isfinite(b_norm)) {
      beta = b_norm;
      b /= beta;
      q /= beta;
    }
    // Cost scaling: bring the objective's typical magnitude to 1 (P's column maxima are the
    // last pass's, summed in column order).
    double p_mean = 0;
    for (Index j = 0; j < n; ++j) p_mean += p_max[j];
    p_mean = n > 0 ? p_mean / n : 0;
    const double q_norm = n > 0 ? q.cwiseAbs().maxCoeff() : 0;
    const double magnitude = std::max(p_mean, q_norm);
    c = magnitude > 0 ? std::clamp(1 / magnitude, lo, hi) : 1.0;
    double* pv = P.valuePtr();
    for_each_range(static_cast<Index>(P.nonZeros()), [&](Index begin, Index end) {
      for (Index k = begin; k < end; ++k) pv[k] *= c;
    });
    q *= c;
  }

  /// One pass over the columns of P and A (compressed), on the threads: with `apply`, each entry
  /// M(i, j) *= row_scale[i] * col_scale[j] (P: col_scale on both sides); then, of the entries
  /// as they are now, p_max[j] = max |P(:, j)| always and, with `measure`, dx[j] = max of
  /// |P(:, j)| and |A(:, j)|, dz[i] = max |A(i, :)| (a NaN entry is passed over, as std::max
  /// does). The row maxima are taken per thread (dz_thread) and merged: a maximum, so the
  /// same for any thread count.
  static void scale_and_measure(SparseMatrix& P, SparseMatrix& A, const Vector& row_scale,
                                const Vector& col_scale, bool apply, bool measure, Vector& dx,
                                Vector& dz, Vector& p_max, std::vector<Vector>& dz_thread) {
    const Index n = static_cast<Index>(A.cols()), m = static_cast<Index>(A.rows());
    int threads = 1;
#ifdef _OPENMP
    threads = std::max(1, omp_get_max_threads());
#endif
    if (measure && dz_thread.size() != static_cast<std::size_t>(threads))
      dz_thread.assign(static_cast<std::size_t>(threads), Vector());
    std::vector<char> used(static_cast<std::size_t>(threads), 0);
    using StorageIndex = SparseMatrix::StorageIndex;
    const StorageIndex* p_outer = P.outerIndexPtr();
    const StorageIndex* p_inner = P.innerIndexPtr();
    double* p_value = P.valuePtr();
    const StorageIndex* a_outer = A.outerIndexPtr();
    const StorageIndex* a_inner = A.innerIndexPtr();
    double* a_value = A.valuePtr();
    for_each_range(n, [&](Index begin, Index end) {
      int t = 0;
#ifdef _OPENMP
      t = omp_get_thread_num();
#endif
      Vector* rows = nullptr;
      if (measure) {
        rows = &dz_thread[static_cast<std::size_t>(t)];
        rows->setZero(m);
        used[static_cast<std::size_t>(t)] = 1;
      }
      for (Index j = begin; j < end; ++j) {
        double col = 0;
        for (StorageIndex k = p_outer[j]; k < p_outer[j + 1]; ++k) {
          if (apply) p_value[k] *= col_scale[p_inner[k]] * col_scale[j];
          col = std::max(col, std::abs(p_value[k]));
        }
        p_max[j] = col;
        if (!measure) {
          if (apply)
            for (StorageIndex k = a_outer[j]; k < a_outer[j + 1]; ++k)
              a_value[k] *= row_scale[a_inner[k]] * col_scale[j];
          continue;
        }
        for (StorageIndex k = a_outer[j]; k < a_outer[j + 1]; ++k) {
          if (apply) a_value[k] *= row_scale[a_inner[k]] * col_scale[j];
          const double v = std::abs(a_value[k]);
          col = std::max(col, v);
          double& r = (*rows)[a_inner[k]];
          r = std::max(r, v);
        }
        dx[j] = col;
      }
    });
    if (!measure) return;
    for_each_range(m, [&](Index begin, Index end) {
      for (Index i = begin; i < end; ++i) {
        double r = 0;
        for (int t = 0; t < threads; ++t)
          if (used[static_cast<std::size_t>(t)])
            r = std::max(r, dz_thread[static_cast<std::size_t>(t)][i]);
        dz[i] = r;
      }
    });
  }

  static void average_over_cones(Vector& dz, const std::vector<ConeSpec>& cones) {
    Index offset = 0;
    for (const ConeSpec& cone : cones) {
      const Index r = cone.rows();
      if (cone.kind != ConeKind::Zero && cone.kind != ConeKind::Nonnegative && r > 0) {
        const double mean = dz.segment(offset, r).mean();
        dz.segment(offset, r).setConstant(mean);
      }
      offset += r;
    }
  }

};

}  // namespace detail
}  // namespace coneflow
