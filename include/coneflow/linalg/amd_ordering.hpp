// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Approximate minimum degree ordering (Eigen's AMD) as an Ordering policy of the sparse backends.

#include <Eigen/OrderingMethods>
#include <vector>

#include "coneflow/core/error.hpp"
#include "coneflow/core/types.hpp"

namespace coneflow {

/// Ordering policy: approximate minimum degree (Eigen::AMDOrdering) of the graph of A.
/// `operator()` takes the lower triangle (CSC, n x n) and returns perm with perm[new] = old.
struct AmdOrdering {
  static constexpr const char* name = "amd";  ///< the ordering in reports

  /// The fill-reducing permutation of the n x n symmetric matrix whose lower triangle (CSC) is
  /// `lower`: perm (size n) with perm[new] = old. Throws Error if `lower` is not square.
  std::vector<Index> operator()(const SparseMatrix& lower) const {
    if (lower.rows() != lower.cols())
      detail::throw_invalid("AmdOrdering matrix rows", lower.rows(),
                            detail::concat("equal to cols = ", lower.cols()));
    const Index n = static_cast<Index>(lower.rows());
    std::vector<Index> perm(static_cast<std::size_t>(n));
    if (n == 0) return perm;
    // Eigen's AMD symmetrises A + A' itself and returns the new-to-old map (it is the P^-1 that
    // SimplicialLLT applies).
    Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, Index> p;
    Eigen::AMDOrdering<Index> amd;
    amd(lower, p);
    for (Index k = 0; k < n; ++k) perm[static_cast<std::size_t>(k)] = p.indices()[k];
    return perm;
  }
};

}  // namespace coneflow
