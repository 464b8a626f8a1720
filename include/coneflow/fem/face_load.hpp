// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Face (traction) loads int_face N_u' t dS on a triangular face of a tetrahedron (straight or,
/// for P2, curved through its mid-edge nodes),
/// and the map from a tetrahedron's local faces to its element nodes.
///
/// Face node order: vertices 0, 1, 2 then mid-edge nodes [0-1], [1-2], [2-0] (P2 only), dofs
/// node-major (x, y, z per node). The unit normal of a face (a, b, c) is
/// (b - a) x (c - a) / |...|; for the faces returned by tet_face_nodes() it points outward.

#include <algorithm>
#include <array>
#include <cmath>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "coneflow/core/error.hpp"
#include "coneflow/fem/element_order.hpp"
#include "coneflow/fem/quadrature.hpp"
#include "coneflow/mesh/boundary_faces.hpp"  // kTetrahedronFaces

namespace coneflow {

/// Element-local node indices (into the displacement nodes of Order) of local face f (0..3) in
/// face node order: the vertices of kTetrahedronFaces[f] (mesh/boundary_faces.hpp, so that a
/// BoundaryFace's local_face and its load agree by construction), then its edge midpoints. Throws Error for f outside 0..3.
template <class Order>
std::array<int, Order::face_nodes> tet_face_nodes(int face) {
  if (face < 0 || face > 3) detail::throw_invalid("local face", face, "0..3");
  std::array<int, Order::face_nodes> nodes{};
  const auto& v = kTetrahedronFaces[face];
  for (int i = 0; i < 3; ++i) nodes[i] = v[i];
  if constexpr (Order::face_nodes == 6) {
    for (int e = 0; e < 3; ++e) {
      const int a = v[kTriangleEdges[e][0]], b = v[kTriangleEdges[e][1]];
      for (int k = 0; k < 6; ++k) {
        const auto& te = kTetrahedronEdges[k];
        if ((te[0] == a && te[1] == b) || (te[0] == b && te[1] == a)) nodes[3 + e] = 4 + k;
      }
    }
  }
  return nodes;
}

/// Face load int_face N_u' t(x, n) dS (3 * face_nodes) [N] on the face whose nodes (face node
/// order, rows = current coordinates [m]) are `nodes`, mapped isoparametrically: x(s) =
/// sum N_a(s) x_a, so a P2 face with mid-edge nodes off its chords is curved, and the unit normal
/// n(s) = x_s x x_t / |x_s x x_t| turns over it. `traction(x, n)` returns the traction [Pa] at
/// physical point x given the unit normal n there (follower loads such as pressure use the
/// current orientation). Exact for a flat face and t a polynomial of degree <=
/// quadrature_degree - degree. Throws Error for a degenerate face (zero area element at a
/// quadrature point) or a non-finite traction.
template <class Order, class Traction>
Eigen::Matrix<double, 3 * Order::face_nodes, 1> curved_face_traction_load(
    const Eigen::Matrix<double, Order::face_nodes, 3>& nodes, const Traction& traction,
    int quadrature_degree) {
  const double scale = std::max((nodes.row(1) - nodes.row(0)).squaredNorm(),
                                (nodes.row(2) - nodes.row(0)).squaredNorm());
  Eigen::Matrix<double, 3 * Order::face_nodes, 1> f;
  f.setZero();
  const auto& rule = triangle_quadrature(quadrature_degree);
  for (int q = 0; q < rule.size(); ++q) {
    const Eigen::Vector2d& s = rule.points[q];
    const auto nv = Order::FaceShape::values(s);
    const Eigen::Matrix<double, 3, 2> tangents =
        nodes.transpose() * Order::FaceShape::gradients(s);
    const Eigen::Vector3d cross = tangents.col(0).cross(tangents.col(1));
    const double area2 = cross.norm();  // |dx/ds x dx/dt|: twice the area for a flat face
    if (!(area2 > 1e-14 * scale))
      throw Error(detail::concat("face traction load: face (", nodes.row(0), "), (", nodes.row(1),
                                 "), (", nodes.row(2), ") has area element ", 0.5 * area2,
                                 " [m^2] at reference point (", s.transpose(),
                                 "); it must be > 0"));
    const Eigen::Vector3d x = nodes.transpose() * nv;
    const Eigen::Vector3d t = traction(x, Eigen::Vector3d(cross / area2));
    if (!t.allFinite())
      throw Error(detail::concat("face traction load: traction at (", x.transpose(), ") is (",
                                 t.transpose(), "): it must be finite"));
    const double w = rule.weights[q] * area2;
    for (int i = 0; i < Order::face_nodes; ++i) f.template segment<3>(3 * i) += w * nv(i) * t;
  }
  return f;
}

/// The face nodes (face node order, rows [m]) of the straight triangle with vertex rows `face`:
/// the vertices, then (P2) the mid-edge points on the chords.
template <class Order>
Eigen::Matrix<double, Order::face_nodes, 3> straight_face_nodes(const Eigen::Matrix3d& face) {
  Eigen::Matrix<double, Order::face_nodes, 3> nodes;
  nodes.template topRows<3>() = face;
  if constexpr (Order::face_nodes == 6)
    for (int e = 0; e < 3; ++e)
      nodes.row(3 + e) = 0.5 * (face.row(kTriangleEdges[e][0]) + face.row(kTriangleEdges[e][1]));
  return nodes;
}

/// Face load int_face N_u' t(x, n) dS (3 * face_nodes) [N] on the straight triangle with vertex
/// rows `face` (3x3, current geometry [m]) and the unit normal of its plane; otherwise as
/// curved_face_traction_load (which it calls with the mid-edge nodes on the chords).
template <class Order, class Traction>
Eigen::Matrix<double, 3 * Order::face_nodes, 1> face_traction_load(
    const Eigen::Matrix3d& face, const Traction& traction, int quadrature_degree) {
  return curved_face_traction_load<Order>(straight_face_nodes<Order>(face), traction,
                                          quadrature_degree);
}

/// Face load of a constant traction t [Pa] (exact). For P2 the vertex entries are zero and the
/// mid-edge entries A/3 t.
template <class Order>
Eigen::Matrix<double, 3 * Order::face_nodes, 1> face_traction_load(const Eigen::Matrix3d& face,
                                                                  const Eigen::Vector3d& t) {
  return face_traction_load<Order>(
      face, [&t](const Eigen::Vector3d&, const Eigen::Vector3d&) { return t; },
      Order::displacement_degree);
}

/// Follower pressure load: traction -p n with n the unit normal of the current face geometry
/// (p > 0 pushes against the normal, i.e. into the body for an outward face) [Pa].
template <class Order>
Eigen::Matrix<double, 3 * Order::face_nodes, 1> face_pressure_load(const Eigen::Matrix3d& face,
                                                                  double pressure) {
  return face_traction_load<Order>(
      face,
      [pressure](const Eigen::Vector3d&, const Eigen::Vector3d& n) -> Eigen::Vector3d {
        return -pressure * n;
      },
      Order::displacement_degree);
}

}  // namespace coneflow
