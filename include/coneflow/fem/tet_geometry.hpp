// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// The affine map of a straight-sided tetrahedron and its validity check.

#include <algorithm>
#include <cmath>
#include <string>

#include <Eigen/Core>
#include <Eigen/LU>

#include "coneflow/core/error.hpp"
#include "coneflow/core/types.hpp"

namespace coneflow {

/// Vertex coordinates of one tetrahedron, row i = vertex i (x, y, z) [m].
using TetVertices = Eigen::Matrix<double, 4, 3>;

/// The affine map x(xi) = x_0 + J xi of a straight-sided tetrahedron (mid-edge nodes at edge
/// midpoints). J's column k is x_{k+1} - x_0; det J = 6 * volume > 0 for a valid element.
/// Physical gradients of shape functions are G_x = G_xi * J^-1 (rows = nodes).
struct TetGeometry {
  /// The map is affine: J is the same at every point (CurvedTetGeometry is not).
  static constexpr bool affine = true;

  TetVertices vertices;  ///< the 4 vertices' positions [m]
  Eigen::Matrix3d jacobian;  ///< dx/dxi (constant)
  Eigen::Matrix3d inverse_jacobian;  ///< its inverse
  double det_jacobian = 0;  ///< 6 * volume [m^3]
  double volume = 0;        ///< [m^3]

  /// Physical point of reference point xi.
  Eigen::Vector3d map(const Eigen::Vector3d& xi) const {
    return vertices.row(0).transpose() + jacobian * xi;
  }
  /// The interface shared with CurvedTetGeometry (constant here).
  double det_jacobian_at(const Eigen::Vector3d& /*xi*/) const { return det_jacobian; }
  /// (dx/dxi)^-1 (3 x 3 [1/m]), the same at every xi of a straight tetrahedron: the interface
  /// shared with CurvedTetGeometry, returned by reference since nothing is computed.
  const Eigen::Matrix3d& inverse_jacobian_at(const Eigen::Vector3d& /*xi*/) const {
    return inverse_jacobian;
  }
};

namespace detail {
inline std::string describe_vertices(const TetVertices& x) {
  std::string s;
  for (int i = 0; i < 4; ++i)
    s += concat(i ? ", " : "", "(", x(i, 0), ", ", x(i, 1), ", ", x(i, 2), ")");
  return s;
}
}  // namespace detail

/// Builds the affine map of a tetrahedron and checks it. Throws Error naming the element (when
/// `element` >= 0), its vertices and its signed volume if a coordinate is not finite, the volume
/// is negative (inverted: vertex order not positively oriented) or the volume is below
/// `relative_tolerance` * (longest edge)^3 (degenerate: J cannot be inverted reliably).
inline TetGeometry tet_geometry(const TetVertices& x, Index element = -1,
                                double relative_tolerance = 1e-12) {
  TetGeometry g;
  g.vertices = x;
  if (!x.allFinite())
    throw Error(detail::concat("tetrahedron ", element, " has a non-finite vertex coordinate: ",
                               detail::describe_vertices(x)));
  for (int k = 0; k < 3; ++k) g.jacobian.col(k) = (x.row(k + 1) - x.row(0)).transpose();
  g.det_jacobian = g.jacobian.determinant();
  g.volume = g.det_jacobian / 6.0;
  double longest = 0;
  for (int i = 0; i < 4; ++i)
    for (int j = i + 1; j < 4; ++j) longest = std::max(longest, (x.row(i) - x.row(j)).norm());
  const double min_volume = relative_tolerance * longest * longest * longest;
  if (g.volume < 0)
    throw Error(detail::concat("tetrahedron ", element, " is inverted: vertices ",
                               detail::describe_vertices(x), " give volume ", g.volume,
                               " [m^3]; it must be > 0 (reorder the vertices)"));
  if (!(g.volume > min_volume))
    throw Error(detail::concat("tetrahedron ", element, " is degenerate: vertices ",
                               detail::describe_vertices(x), " give volume ", g.volume,
                               " [m^3]; it must exceed ", min_volume,
                               " (relative tolerance times longest edge cubed)"));
  g.inverse_jacobian = g.jacobian.inverse();
  return g;
}

}  // namespace coneflow
