// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// The conic problem container: min 1/2 x'Px + q'x + c  s.t.  A x + s = b, s in K.

#include <cmath>
#include <vector>

#include "coneflow/conic/cone.hpp"
#include "coneflow/core/error.hpp"
#include "coneflow/core/types.hpp"

namespace coneflow {

/// Optional description of a block-separable problem, which the condensed KKT path exploits.
///
/// Variables are split into contiguous blocks, block k owning `[variable_offsets[k],
/// variable_offsets[k+1])`. The first `global_rows` rows of A are equalities (zero cones) that may
/// couple blocks (in the finite-element step: equilibrium, one row per free dof). Every other row
/// belongs to one block, block k owning rows `[row_offsets[k], row_offsets[k+1])`
/// (row_offsets[0] == global_rows), may reference only that block's variables, and lies in a cone
/// (not the zero cone) that does not straddle two blocks. P must be block diagonal.
///
/// The last `global_variables` variables may belong to no block (a bordered unknown such as the
/// load multiplier of limit analysis): their columns may touch only the global rows and P must
/// be zero on them. The condensed path eliminates them by a small dense border system.
struct BlockStructure {
  Index global_rows = 0;                 ///< leading equality rows shared by the blocks
  Index global_variables = 0;            ///< trailing variables outside every block
  std::vector<Index> variable_offsets;  ///< size blocks()+1, from 0 to n - global_variables
  std::vector<Index> row_offsets;       ///< size blocks()+1, from global_rows to m

  /// Number of blocks.
  Index blocks() const {
    return variable_offsets.empty() ? 0 : static_cast<Index>(variable_offsets.size()) - 1;
  }
  bool empty() const { return variable_offsets.empty(); }  ///< no block structure declared
};

/// A convex conic problem with a quadratic objective,
///
///     minimise  1/2 x'Px + q'x + objective_constant
///     subject to  A x + s = b,  s in K = cones[0] x cones[1] x ...,
///
/// with x in R^n, s in R^m. The cones take A's rows in order; their row counts add up to m.
/// The dual is: maximise -1/2 x'Px - b'z + c subject to Px + q + A'z = 0, z in K* (= K here, all
/// cones being self-dual).
struct ConicProblem {
  SparseMatrix P;                 ///< n x n, symmetric PSD, upper triangle only (may be empty: LP)
  Vector q;                       ///< size n
  SparseMatrix A;                 ///< m x n
  Vector b;                       ///< size m
  std::vector<ConeSpec> cones;    ///< in row order; row counts sum to m
  Scalar objective_constant = 0;  ///< added to the reported objective
  BlockStructure blocks;          ///< optional: enables the condensed KKT path

  Index variables() const { return static_cast<Index>(q.size()); }  ///< n, the size of x
  Index rows() const { return static_cast<Index>(b.size()); }       ///< m, the rows of A

  /// Checks dimensions, cone sizes, finiteness and the P storage convention; throws Error naming
  /// the offending field and value.
  void validate() const {
    const Index n = variables();
    const Index m = rows();
    if (A.rows() != m || A.cols() != n)
      throw Error(detail::concat("ConicProblem.A is ", A.rows(), " x ", A.cols(),
                                 ": it must be rows() x variables() = ", m, " x ", n));
    if (P.size() != 0 && (P.rows() != n || P.cols() != n))
      throw Error(detail::concat("ConicProblem.P is ", P.rows(), " x ", P.cols(),
                                 ": it must be empty or ", n, " x ", n));
    Index total = 0;
    for (std::size_t i = 0; i < cones.size(); ++i) {
      const ConeSpec& c = cones[i];
      const Index min_dim = c.kind == ConeKind::SecondOrder          ? 1
                            : c.kind == ConeKind::RotatedSecondOrder ? 2
                                                                     : 1;
      if (c.dim < min_dim)
        throw Error(detail::concat("ConicProblem.cones[", i, "].dim = ", c.dim, " for a ",
                                   to_string(c.kind), " cone: it must be >= ", min_dim));
      total += c.rows();
    }
    if (total != m)
      throw Error(detail::concat("ConicProblem.cones take ", total,
                                 " rows in all: they must take rows() = ", m));
    auto check_finite = [](const char* field, const Scalar* v, Index size) {
      for (Index i = 0; i < size; ++i)
        if (!std::isfinite(v[i]))
          throw Error(detail::concat("ConicProblem.", field, " entry ", i, " = ", v[i],
                                     ": all entries must be finite"));
    };
    check_finite("q", q.data(), n);
    check_finite("b", b.data(), m);
    if (!std::isfinite(objective_constant))
      detail::throw_invalid("ConicProblem.objective_constant", objective_constant, "finite");
    for (int k = 0; k < A.outerSize(); ++k)
      for (SparseMatrix::InnerIterator it(A, k); it; ++it)
        if (!std::isfinite(it.value()))
          throw Error(detail::concat("ConicProblem.A(", it.row(), ", ", it.col(),
                                     ") = ", it.value(), ": all entries must be finite"));
    for (int k = 0; k < P.outerSize(); ++k)
      for (SparseMatrix::InnerIterator it(P, k); it; ++it) {
        if (!std::isfinite(it.value()))
          throw Error(detail::concat("ConicProblem.P(", it.row(), ", ", it.col(),
                                     ") = ", it.value(), ": all entries must be finite"));
        if (it.row() > it.col() && it.value() != 0)
          throw Error(detail::concat("ConicProblem.P(", it.row(), ", ", it.col(), ") = ",
                                     it.value(),
                                     " lies below the diagonal: P holds the upper triangle only"));
      }
  }
};

}  // namespace coneflow
