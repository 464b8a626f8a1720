// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Eigen's simplicial LL' as a LinearBackend: in-header, simple, slow on 3D P2 stiffness patterns.

#include <Eigen/OrderingMethods>
#include <Eigen/SparseCholesky>

#include "coneflow/core/error.hpp"
#include "coneflow/core/types.hpp"

namespace coneflow {
namespace backend {

/// LinearBackend (docs/concepts/linear_backend.md) over Eigen::SimplicialLLT with AMD ordering.
/// Takes the lower triangle (diagonal included) of an SPD matrix in CSC form.
class Simplicial {
 public:
  static constexpr const char* name = "simplicial";  ///< the backend in reports

  /// Symbolic analysis (ordering, elimination tree, pattern of L): once per sparsity pattern.
  void analyze_pattern(const SparseMatrix& lower) {
    solver_.analyzePattern(lower);
    analyzed_ = solver_.info() == Eigen::Success;
    if (!analyzed_) throw Error("backend::Simplicial: symbolic analysis failed");
  }

  /// Numeric factorisation of a matrix with the analysed pattern; false if not positive definite.
  bool factorize(const SparseMatrix& lower) {
    if (!analyzed_) analyze_pattern(lower);
    solver_.factorize(lower);
    ok_ = solver_.info() == Eigen::Success;
    return ok_;
  }

  /// Whether the last factorisation succeeded.
  bool ok() const { return ok_; }

  /// Overwrites rhs (size n) with the solution of L L' x = rhs.
  void solve_in_place(Vector& rhs) const { rhs = solver_.solve(rhs); }

 private:
  Eigen::SimplicialLLT<SparseMatrix, Eigen::Lower, Eigen::AMDOrdering<Index>> solver_;
  bool analyzed_ = false;
  bool ok_ = false;
};

}  // namespace backend
}  // namespace coneflow
