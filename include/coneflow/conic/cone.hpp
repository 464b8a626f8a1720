// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// The cones a conic problem's rows may belong to, and their row counts.

#include <string>

#include "coneflow/core/error.hpp"
#include "coneflow/core/types.hpp"

namespace coneflow {

/// Kind of a cone K_i in `A x + s = b, s in K = K_1 x ... x K_p`.
enum class ConeKind {
  Zero,                ///< {0}^d: equality rows.
  Nonnegative,         ///< R_+^d.
  SecondOrder,         ///< {(t, u) in R x R^{d-1} : t >= ||u||}.
  RotatedSecondOrder,  ///< {(t, v, u) : 2 t v >= ||u||^2, t, v >= 0}, d >= 2 (CBF's QR cone).
  PositiveSemidefinite ///< {svec(S) : S = S^T >= 0}, S of order n; see svec() below.
};

/// One cone of a product: its kind and its size. For PositiveSemidefinite, `dim` is the order n of
/// the matrix and the cone takes n(n+1)/2 rows, in the svec order of `svec_index`: the lower
/// triangle column by column, (0,0), (1,0), ..., (n-1,0), (1,1), ..., with off-diagonal entries
/// scaled by sqrt(2) so that svec(X)^T svec(Y) = trace(XY).
struct ConeSpec {
  ConeKind kind = ConeKind::Zero;  ///< which cone
  Index dim = 0;  ///< dimension (PSD: the matrix side n)

  /// Number of rows of A the cone occupies.
  Index rows() const {
    return kind == ConeKind::PositiveSemidefinite ? dim * (dim + 1) / 2 : dim;
  }
};

/// Row offset of entry (i, j), i >= j, of an order-n symmetric matrix in svec order.
inline Index svec_index(Index n, Index i, Index j) {
  if (i < j) std::swap(i, j);
  // Columns 0..j-1 hold n, n-1, ..., n-j+1 entries.
  return j * n - j * (j - 1) / 2 + (i - j);
}

/// Human-readable cone name, as used in messages and reports.
inline std::string to_string(ConeKind kind) {
  switch (kind) {
    case ConeKind::Zero: return "zero";
    case ConeKind::Nonnegative: return "nonnegative";
    case ConeKind::SecondOrder: return "second-order";
    case ConeKind::RotatedSecondOrder: return "rotated second-order";
    case ConeKind::PositiveSemidefinite: return "positive semidefinite";
  }
  return "unknown";
}

/// Shorthands for building cone lists: a cone of dimension d (psd_cone: of n x n matrices,
/// n (n + 1) / 2 rows in svec order).
/// @{
inline ConeSpec zero_cone(Index d) { return {ConeKind::Zero, d}; }
inline ConeSpec nonnegative_cone(Index d) { return {ConeKind::Nonnegative, d}; }
inline ConeSpec second_order_cone(Index d) { return {ConeKind::SecondOrder, d}; }
inline ConeSpec rotated_second_order_cone(Index d) { return {ConeKind::RotatedSecondOrder, d}; }
inline ConeSpec psd_cone(Index n) { return {ConeKind::PositiveSemidefinite, n}; }
/// @}

}  // namespace coneflow
