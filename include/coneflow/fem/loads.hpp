#pragma once
/// @file
/// Assembled load vectors: body forces over the elements, tractions over tagged boundary faces.

#include <functional>

#include "coneflow/core/error.hpp"
#include "coneflow/fem/element_matrices.hpp"
#include "coneflow/fem/face_load.hpp"
#include "coneflow/fem/fe_space.hpp"

namespace coneflow {

/// A traction on the boundary faces carrying `tag`: `traction(x, n)` [Pa] at point x with unit
/// outward normal n. A dead load is integrated once on the initial geometry and keeps its nodal
/// forces; a follower load is integrated on the current geometry every step, so it turns and
/// stretches with the face (pressure, an end moment that follows the section).
struct SurfaceLoad {
  Index tag = 0;
  std::function<Eigen::Vector3d(const Eigen::Vector3d&, const Eigen::Vector3d&)> traction;
  bool follower = false;
  int quadrature_degree = 4;  ///< exact for tractions of degree <= 4 - displacement degree
};

/// Nodal forces [N] of a constant body force b [N/m^3] on the current geometry (size num_dofs).
template <class Order>
Vector assemble_body_force(const FeSpace<Order>& space, const Eigen::Vector3d& b) {
  if (!b.allFinite()) throw Error("body force has a non-finite component");
  Vector f = Vector::Zero(space.num_dofs());
  for (Index e = 0; e < space.num_elements(); ++e) {
    const auto fe = space.with_geometry(
        e, [&b](const auto& g) { return element_body_force<Order>(g, b); });
    const auto& nodes = space.elements[static_cast<std::size_t>(e)];
    for (int a = 0; a < Order::displacement_nodes; ++a)
      f.segment<3>(3 * nodes[a]) += fe.template segment<3>(3 * a);
  }
  return f;
}

/// Nodal forces [N] of a surface load on the current geometry (size num_dofs). Throws Error if
/// no boundary face carries the load's tag.
template <class Order>
Vector assemble_surface_load(const FeSpace<Order>& space, const SurfaceLoad& load) {
  if (!load.traction) throw Error("SurfaceLoad.traction is empty: give a function (x, n) -> t");
  Vector f = Vector::Zero(space.num_dofs());
  Index faces = 0;
  for (const BoundaryFace& face : space.boundary) {
    if (face.tag != load.tag) continue;
    ++faces;
    const auto& element = space.elements[static_cast<std::size_t>(face.element)];
    const auto local = tet_face_nodes<Order>(face.local_face);
    Eigen::Matrix<double, 3 * Order::face_nodes, 1> fe;
    if (space.curved()) {  // the face as the curved element sees it: all its nodes
      Eigen::Matrix<double, Order::face_nodes, 3> nodes;
      for (int i = 0; i < Order::face_nodes; ++i) nodes.row(i) = space.nodes.row(element[local[i]]);
      fe = curved_face_traction_load<Order>(nodes, load.traction, load.quadrature_degree);
    } else {
      Eigen::Matrix3d corners;
      for (int i = 0; i < 3; ++i) corners.row(i) = space.nodes.row(element[local[i]]);
      fe = face_traction_load<Order>(corners, load.traction, load.quadrature_degree);
    }
    for (int a = 0; a < Order::face_nodes; ++a)
      f.segment<3>(3 * element[local[a]]) += fe.template segment<3>(3 * a);
  }
  if (faces == 0)
    throw Error(detail::concat("SurfaceLoad.tag = ", load.tag,
                               ": no boundary face carries this tag"));
  return f;
}

}  // namespace coneflow
