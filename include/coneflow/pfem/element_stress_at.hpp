// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// One element's stress (or any field with the stress interpolation) at a point, through the
/// element's straight-sided map, and the shape-function weights behind it, shared with the
/// field mapping (pfem/field_mapping.hpp).

#include <array>
#include <vector>

#include <Eigen/Core>

#include "coneflow/core/error.hpp"
#include "coneflow/core/types.hpp"
#include "coneflow/fem/fe_space.hpp"
#include "coneflow/fem/reference_tetrahedron.hpp"
#include "coneflow/fem/tet_geometry.hpp"

namespace coneflow {
namespace detail {

/// The Lagrange shape functions of degree `Degree` (0, 1, 2) of a straight-sided tetrahedron
/// with vertices `x` at the point `p` whose barycentric coordinates there are `lambda`.
///
/// With `snap`, a p that is bit for bit one of the element's nodes (a vertex, or for degree 2
/// the midpoint 0.5 (x_i + x_j) of an edge) gets that node's unit weight, not the rounded
/// values of lambda: a point the old and the new mesh share (a particle, the middle of an edge
/// both meshes have) then takes the old node's value exactly, and repeated remeshing adds no
/// rounding noise to the values it keeps.
template <int Degree>
Eigen::Matrix<double, LagrangeTetrahedron<Degree>::nodes, 1> snapped_shape_values(
    const std::array<double, 4>& lambda, const TetVertices& x, const Eigen::Vector3d& p,
    bool snap) {
  using Shape = LagrangeTetrahedron<Degree>;
  using Values = Eigen::Matrix<double, Shape::nodes, 1>;
  if constexpr (Degree == 0) {
    return Values::Ones();
  } else {
    if (snap) {
      for (int i = 0; i < 4; ++i)
        if (x.row(i).transpose() == p) return Values::Unit(i);
      if constexpr (Degree == 2) {
        for (int k = 0; k < 6; ++k) {
          const auto& edge = kTetrahedronEdges[static_cast<std::size_t>(k)];
          if ((0.5 * (x.row(edge[0]) + x.row(edge[1]))).transpose() == p)
            return Values::Unit(4 + k);
        }
      }
    }
    return Shape::values(Eigen::Vector3d(lambda[1], lambda[2], lambda[3]));
  }
}

/// sum_a w_a f_a for a node-major field f with `Components` values per node (Nodes nodes).
template <int Components, int Nodes, class Field>
Eigen::Matrix<double, Components, 1> combine_nodes(const Eigen::Matrix<double, Nodes, 1>& w,
                                                   const Field& f) {
  Eigen::Matrix<double, Components, 1> out = Eigen::Matrix<double, Components, 1>::Zero();
  for (int a = 0; a < Nodes; ++a) out += w[a] * f.template segment<Components>(Components * a);
  return out;
}

}  // namespace detail

/// The stress [Pa] (Voigt xx, yy, zz, xy, xz, yz) of element `element` of `space` at the point
/// `x` [m]: the element's stress field (Order::StressShape: linear in its 4 vertex values for
/// P2P1, the constant for P1P0) through the straight map of its four vertices. x may lie
/// outside the element: the linear field is then extrapolated (exact for a field that is
/// linear across the element). `stress` is per element, node-major Voigt (StepState::stress).
/// A Curved space is evaluated on its vertices' straight map as well, as the mapping does.
/// Throws Error for an element out of range, a stress vector of the wrong size, a non-finite x
/// or an inverted or degenerate element (tet_geometry()).
template <class Order>
Eigen::Matrix<double, 6, 1> element_stress_at(
    const FeSpace<Order>& space,
    const std::vector<Eigen::Matrix<double, Order::stress_dofs, 1>>& stress, Index element,
    const Eigen::Vector3d& x) {
  if (element < 0 || element >= space.num_elements())
    detail::throw_invalid("element_stress_at element", element,
                          detail::concat("0..", space.num_elements() - 1));
  if (static_cast<Index>(stress.size()) != space.num_elements())
    throw Error(detail::concat("element_stress_at: stress has ", stress.size(),
                               " elements: the space has ", space.num_elements()));
  if (!x.allFinite())
    throw Error(detail::concat("element_stress_at: point (", x.transpose(),
                               "): coordinates must be finite"));
  const TetGeometry g = tet_geometry(space.element_vertices(element), element);
  const Eigen::Vector3d l = g.inverse_jacobian * (x - g.vertices.row(0).transpose());
  const std::array<double, 4> lambda{{1.0 - l.sum(), l[0], l[1], l[2]}};
  const auto w =
      detail::snapped_shape_values<Order::stress_degree>(lambda, g.vertices, x, /*snap=*/true);
  return detail::combine_nodes<6>(w, stress[static_cast<std::size_t>(element)]);
}

}  // namespace coneflow
