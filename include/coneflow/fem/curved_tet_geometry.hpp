// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// The isoparametric (curved) map of a 10-node tetrahedron, x(xi) = sum_a N_a(xi) x_a over the
/// quadratic shape functions, and its validity check.
///
/// Why: in an updated-Lagrangian P2 step the mid-edge nodes move with the quadratic displacement.
/// A straight-sided element (TetGeometry) keeps only the chord of each curved edge, so every step
/// drops the part of the deformation that curved the element; in bending, where each element
/// turns by a different angle at its two ends, that is a geometric error of first order in the
/// element length that the next step's strains inherit. The curved map keeps it.

#include <cmath>

#include <Eigen/Core>
#include <Eigen/LU>

#include "coneflow/core/error.hpp"
#include "coneflow/core/types.hpp"
#include "coneflow/fem/quadrature.hpp"
#include "coneflow/fem/reference_tetrahedron.hpp"
#include "coneflow/fem/tet_geometry.hpp"

namespace coneflow {

/// Node coordinates of one 10-node tetrahedron, row a = node a (reference_tetrahedron.hpp order:
/// vertices 0..3, then mid-edge nodes 4..9) [m].
using Tet10Nodes = Eigen::Matrix<double, 10, 3>;

/// The quadratic map of a 10-node tetrahedron. J(xi) = X' dN/dxi is linear in xi, det J cubic,
/// so volume and the element matrices of P2P1 stay polynomial integrands up to degree 5 once
/// multiplied by det J (see ElementOrder's curved_* quadrature degrees).
struct CurvedTetGeometry {
  static constexpr bool affine = false;  ///< the Jacobian varies over the element

  Tet10Nodes nodes;  ///< the 10 nodes' positions [m]
  double volume = 0;  ///< int det J dxi [m^3] (exact: degree-3 rule)

  /// dx/dxi at reference point xi (column k = dx/dxi_k).
  Eigen::Matrix3d jacobian_at(const Eigen::Vector3d& xi) const {
    return nodes.transpose() * LagrangeTetrahedron<2>::gradients(xi);
  }
  /// det(dx/dxi) at reference point xi: the local volume ratio (x 6 for the reference
  /// tetrahedron's volume 1/6), > 0 on a valid element, varying over a curved one.
  double det_jacobian_at(const Eigen::Vector3d& xi) const { return jacobian_at(xi).determinant(); }
  /// (dx/dxi)^-1 at reference point xi (3 x 3, row k = dxi_k/dx [1/m]): maps the shape functions'
  /// reference gradients to physical ones. Recomputed at every point (a curved element's
  /// Jacobian varies).
  Eigen::Matrix3d inverse_jacobian_at(const Eigen::Vector3d& xi) const {
    return jacobian_at(xi).inverse();
  }
  /// Physical point of reference point xi.
  Eigen::Vector3d map(const Eigen::Vector3d& xi) const {
    return nodes.transpose() * LagrangeTetrahedron<2>::values(xi);
  }
};

/// Builds the curved map of a 10-node tetrahedron and checks it. Throws Error naming the element
/// (when `element` >= 0) if a coordinate is not finite, the chord tetrahedron of its vertices is
/// inverted or degenerate (tet_geometry()), or det J is not positive at a vertex, at the
/// centroid or at a point of the degree-5 rule (the element folds over itself: its mid-edge
/// nodes moved too far from the chords). det J > `relative_tolerance` * (chord det J) is asked
/// for, so that J can be inverted reliably.
inline CurvedTetGeometry curved_tet_geometry(const Tet10Nodes& x, Index element = -1,
                                             double relative_tolerance = 1e-3) {
  if (!x.allFinite())
    throw Error(detail::concat("tetrahedron ", element,
                               " has a non-finite node coordinate (10-node element)"));
  const TetGeometry chord = tet_geometry(x.topRows<4>(), element);
  CurvedTetGeometry g;
  g.nodes = x;
  const double floor = relative_tolerance * chord.det_jacobian;
  auto check = [&](const Eigen::Vector3d& xi) {
    const double d = g.det_jacobian_at(xi);
    if (!(d > floor))
      throw Error(detail::concat(
          "tetrahedron ", element, " (curved, 10 nodes) has det J = ", d, " at reference point (",
          xi.transpose(), "), against ", chord.det_jacobian,
          " for the chord of its vertices; it must exceed ", floor,
          " (the mid-edge nodes have moved so far off the chords that the element folds)"));
  };
  for (int a = 0; a < 4; ++a) check(LagrangeTetrahedron<2>::node(a));
  check(Eigen::Vector3d::Constant(0.25));
  const auto& rule5 = tetrahedron_quadrature(5);
  for (int q = 0; q < rule5.size(); ++q) check(rule5.points[q]);
  const auto& rule3 = tetrahedron_quadrature(3);
  for (int q = 0; q < rule3.size(); ++q) g.volume += rule3.weights[q] * g.det_jacobian_at(rule3.points[q]);
  return g;
}

}  // namespace coneflow
