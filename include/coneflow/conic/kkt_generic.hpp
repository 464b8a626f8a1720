// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// The generic Newton-system solver: quasi-definite LDL' of the whole sparse KKT matrix.

#include <Eigen/OrderingMethods>
#include <Eigen/SparseCholesky>
#include <algorithm>
#include <vector>

#include "coneflow/conic/cone_product.hpp"
#include "coneflow/conic/settings.hpp"
#include "coneflow/core/types.hpp"

namespace coneflow {
namespace detail {

/// Factors K = [P + delta I, A'; A, -(H + delta I)] (H = W'W, block diagonal by cone, zero on
/// zero-cone rows). With delta > 0, K is quasi-definite, so an LDL' exists for every symmetric
/// ordering and needs no pivoting: Eigen's simplicial LDL' with AMD suffices. The pattern and the
/// symbolic analysis are built once; each iteration writes H's values into fixed slots.
class GenericKkt {
 public:
  static constexpr const char* name = "generic";

  /// P: full symmetric n x n, A: m x n (both already equilibrated).
  void setup(const SparseMatrix& P, const SparseMatrix& A, ConeProduct& cones) {
    n_ = static_cast<Index>(P.rows());
    m_ = static_cast<Index>(A.rows());
    const Index N = n_ + m_;
    std::vector<Triplet> t;
    t.reserve(static_cast<std::size_t>(P.nonZeros() + A.nonZeros() + N));
    for (Index j = 0; j < n_; ++j) {
      t.emplace_back(j, j, 0.0);
      for (SparseMatrix::InnerIterator e(P, j); e; ++e)
        if (e.row() >= j) t.emplace_back(e.row(), j, e.value());
      for (SparseMatrix::InnerIterator e(A, j); e; ++e) t.emplace_back(n_ + e.row(), j, e.value());
    }
    for (Index i = 0; i < m_; ++i) t.emplace_back(n_ + i, n_ + i, 0.0);
    cones.for_each([&](const auto& c) {
      const Index d = ConeProduct::rows_of(c);
      for (Index jj = 0; jj < d; ++jj)
        for (Index ii = jj + 1; ii < d; ++ii)
          t.emplace_back(n_ + c.offset + ii, n_ + c.offset + jj, 0.0);
    });
    K_.resize(N, N);
    K_.setFromTriplets(t.begin(), t.end());
    K_.makeCompressed();
    base_values_.assign(K_.valuePtr(), K_.valuePtr() + K_.nonZeros());
    diag_slot_.resize(static_cast<std::size_t>(N));
    for (Index j = 0; j < N; ++j) diag_slot_[static_cast<std::size_t>(j)] = slot(j, j);
    // Slots of each cone's lower-triangular H entries, in cone visiting order.
    h_slots_.clear();
    Index max_rows = 0;
    cones.for_each([&](const auto& c) {
      const Index d = ConeProduct::rows_of(c);
      max_rows = std::max(max_rows, d);
      for (Index jj = 0; jj < d; ++jj)
        for (Index ii = jj; ii < d; ++ii)
          h_slots_.push_back(slot(n_ + c.offset + ii, n_ + c.offset + jj));
    });
    hessian_.resize(max_rows, max_rows);
    ldlt_.analyzePattern(K_);
  }

  /// Writes H of the current scaling and the regularisation delta, factors. False on failure.
  bool factor(const ConeProduct& cones, double delta) {
    std::copy(base_values_.begin(), base_values_.end(), K_.valuePtr());
    double* v = K_.valuePtr();
    // On a variable with P_jj > 0 the regularisation is relative to P_jj: finite-element
    // compliance entries are tiny after equilibration and an absolute delta would swamp them.
    for (Index j = 0; j < n_; ++j) {
      const double pjj = base_values_[static_cast<std::size_t>(diag_slot_[static_cast<std::size_t>(j)])];
      v[diag_slot_[static_cast<std::size_t>(j)]] += delta * (pjj > 0 ? std::min(1.0, pjj) : 1.0);
    }
    for (Index i = 0; i < m_; ++i) v[diag_slot_[static_cast<std::size_t>(n_ + i)]] -= delta;
    std::size_t k = 0;
    cones.for_each([&](const auto& c) {
      const Index d = ConeProduct::rows_of(c);
      auto H = hessian_.topLeftCorner(d, d);
      c.hessian(H);
      for (Index jj = 0; jj < d; ++jj)
        for (Index ii = jj; ii < d; ++ii) v[h_slots_[k++]] -= H(ii, jj);
    });
    ldlt_.factorize(K_);
    return ldlt_.info() == Eigen::Success;
  }

  /// Solves the regularised system for (x, z) given (rx, rz).
  void solve(const Vector& rx, const Vector& rz, Vector& x, Vector& z) {
    rhs_.resize(n_ + m_);
    rhs_.head(n_) = rx;
    rhs_.tail(m_) = rz;
    sol_ = ldlt_.solve(rhs_);
    x = sol_.head(n_);
    z = sol_.tail(m_);
  }

 private:
  Index slot(Index row, Index col) const {
    const Index* begin = K_.innerIndexPtr() + K_.outerIndexPtr()[col];
    const Index* end = K_.innerIndexPtr() + K_.outerIndexPtr()[col + 1];
    const Index* it = std::lower_bound(begin, end, row);
    return static_cast<Index>(it - K_.innerIndexPtr());
  }

  Index n_ = 0, m_ = 0;
  SparseMatrix K_;
  std::vector<double> base_values_;
  std::vector<Index> diag_slot_, h_slots_;
  Matrix hessian_;  // one cone's H, in the top-left corner (sized for the largest cone)
  Eigen::SimplicialLDLT<SparseMatrix, Eigen::Lower, Eigen::AMDOrdering<Index>> ldlt_;
  Vector rhs_, sol_;
};

}  // namespace detail
}  // namespace coneflow
