// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// CHOLMOD's supernodal LL' (SuiteSparse) as a LinearBackend. The only coneflow header that
/// includes CHOLMOD: link the CMake target coneflow::cholmod to use it.

#include <Eigen/CholmodSupport>

#include "coneflow/core/error.hpp"
#include "coneflow/core/types.hpp"

namespace coneflow {
namespace backend {

/// LinearBackend (docs/concepts/linear_backend.md) over Eigen::CholmodSupernodalLLT. CHOLMOD picks
/// its own fill-reducing ordering (AMD, and METIS when the fill of AMD is high). Takes the lower
/// triangle (diagonal included) of an SPD matrix in CSC form.
class Cholmod {
 public:
  static constexpr const char* name = "cholmod";  ///< the backend in reports

  Cholmod() {
    // Indefinite matrices are an expected outcome (factorize returns false), not an event to
    // print: CHOLMOD stays silent (failures are reported through ok()).
    solver_.cholmod().print = 0;
  }

  /// Symbolic analysis (ordering, elimination tree, supernodes): once per sparsity pattern.
  void analyze_pattern(const SparseMatrix& lower) {
    if (lower.rows() != lower.cols())
      detail::throw_invalid("backend::Cholmod matrix rows", lower.rows(),
                            detail::concat("equal to cols = ", lower.cols()));
    solver_.analyzePattern(lower);
    analyzed_ = solver_.info() == Eigen::Success;
    ok_ = false;
    if (!analyzed_) throw Error("backend::Cholmod: symbolic analysis failed");
    nnz_l_ = solver_.cholmod().lnz;
    flops_ = solver_.cholmod().fl;
  }

  /// Numeric factorisation of a matrix with the analysed pattern; false if not positive definite.
  bool factorize(const SparseMatrix& lower) {
    if (!analyzed_) analyze_pattern(lower);
    solver_.factorize(lower);
    ok_ = solver_.info() == Eigen::Success;
    return ok_;
  }

  /// Nonzeros of L (diagonal included) that CHOLMOD's analysis predicts.
  double nnz_l() const { return nnz_l_; }
  /// Floating-point operations of one factorisation, as counted by CHOLMOD's analysis.
  double flops() const { return flops_; }

  /// Whether the last factorisation succeeded.
  bool ok() const { return ok_; }

  /// Overwrites rhs (size n) with the solution of A x = rhs; requires ok().
  void solve_in_place(Vector& rhs) const {
    if (!ok_) throw Error("backend::Cholmod::solve_in_place: no successful factorisation");
    rhs = solver_.solve(rhs);
  }

 private:
  Eigen::CholmodSupernodalLLT<SparseMatrix, Eigen::Lower> solver_;
  bool analyzed_ = false;
  bool ok_ = false;
  double nnz_l_ = 0.0, flops_ = 0.0;
};

}  // namespace backend
}  // namespace coneflow
