// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Assembled load vectors: body forces over the elements, tractions over tagged boundary faces.

#include <cmath>
#include <functional>

#include <Eigen/Cholesky>
#include <Eigen/Geometry>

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
  /// The boundary tag of the loaded faces (BoundaryFace::tag; e.g. a box mesh's side number).
  Index tag = 0;
  /// traction(x, n): the traction [Pa] at point x [m] of a loaded face with unit outward normal
  /// n (evaluated at the quadrature points; a dead load on the initial faces, a follower load on
  /// the current ones). Must be set: an empty function is an error at assembly.
  std::function<Eigen::Vector3d(const Eigen::Vector3d&, const Eigen::Vector3d&)> traction;
  bool follower = false;  ///< true: the traction turns with the face (a pressure)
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

namespace detail {

/// The current nodes of boundary face `face` in face node order (rows [m]): all of them for a
/// curved space; for a straight one the vertices with the mid-edge points on the chords (the
/// face the affine element map sees).
template <class Order>
Eigen::Matrix<double, Order::face_nodes, 3> current_face_nodes(const FeSpace<Order>& space,
                                                               const BoundaryFace& face) {
  const auto& element = space.elements[static_cast<std::size_t>(face.element)];
  const auto local = tet_face_nodes<Order>(face.local_face);
  if (space.curved()) {
    Eigen::Matrix<double, Order::face_nodes, 3> nodes;
    for (int i = 0; i < Order::face_nodes; ++i) nodes.row(i) = space.nodes.row(element[local[i]]);
    return nodes;
  }
  Eigen::Matrix3d corners;
  for (int i = 0; i < 3; ++i) corners.row(i) = space.nodes.row(element[local[i]]);
  return straight_face_nodes<Order>(corners);
}

inline Error no_face_with_tag(const char* what, Index tag) {
  return Error(concat(what, ".tag = ", tag, ": no boundary face carries this tag"));
}

}  // namespace detail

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
    const Eigen::Matrix<double, 3 * Order::face_nodes, 1> fe = curved_face_traction_load<Order>(
        detail::current_face_nodes(space, face), load.traction, load.quadrature_degree);
    for (int a = 0; a < Order::face_nodes; ++a)
      f.segment<3>(3 * element[local[a]]) += fe.template segment<3>(3 * a);
  }
  if (faces == 0) throw detail::no_face_with_tag("SurfaceLoad", load.tag);
  return f;
}

/// Area, centroid, mean normal and second moment of the boundary faces carrying one tag, on the
/// current geometry, integrated over the same face maps and quadrature points as the loads.
struct FaceSection {
  double area = 0;                                          ///< [m^2]
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();       ///< area centroid [m]
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();         ///< int n dS / |int n dS| (outward)
  Eigen::Matrix3d second_moment = Eigen::Matrix3d::Zero();  ///< int (x-c)(x-c)' dS [m^4]
};

/// The FaceSection of the faces carrying `tag` (quadrature of `degree` on each face; the same
/// rule as a SurfaceLoad of that quadrature_degree). Throws Error if no face carries the tag.
template <class Order>
FaceSection face_section(const FeSpace<Order>& space, Index tag, int degree = 4) {
  const auto& rule = triangle_quadrature(degree);
  FaceSection s;
  Eigen::Vector3d first = Eigen::Vector3d::Zero(), normal = Eigen::Vector3d::Zero();
  Eigen::Matrix3d second = Eigen::Matrix3d::Zero();
  Index faces = 0;
  for (const BoundaryFace& face : space.boundary) {
    if (face.tag != tag) continue;
    ++faces;
    const auto nodes = detail::current_face_nodes(space, face);
    for (int q = 0; q < rule.size(); ++q) {
      const Eigen::Vector2d& p = rule.points[q];
      const Eigen::Vector3d x = nodes.transpose() * Order::FaceShape::values(p);
      const Eigen::Matrix<double, 3, 2> tangents =
          nodes.transpose() * Order::FaceShape::gradients(p);
      const Eigen::Vector3d da = rule.weights[q] * tangents.col(0).cross(tangents.col(1));
      const double w = da.norm();
      s.area += w;
      first += w * x;
      second += w * x * x.transpose();
      normal += da;
    }
  }
  if (faces == 0) throw detail::no_face_with_tag("face_section", tag);
  if (!(s.area > 0) || !(normal.norm() > 0))
    throw Error(detail::concat("face_section: the faces of tag ", tag, " have area ", s.area,
                               " [m^2] and mean normal ", normal.norm(), "; both must be > 0"));
  s.centroid = first / s.area;
  s.normal = normal.normalized();
  s.second_moment = second - s.area * s.centroid * s.centroid.transpose();
  return s;
}

/// A couple that follows the faces carrying `tag` (an end moment on a beam's section): on the
/// current faces, the traction sigma(x) nbar with nbar their mean unit normal and sigma linear
/// in x about their area centroid, sigma = k.(x - c), k in the faces' plane chosen from their
/// second moment so that the traction's resultant is exactly `moment` and no force, however
/// the faces warp or thin. `moment` [N m] is a fixed vector (the bending axis of a planar
/// problem); a linear normal traction makes no torque, so its component along nbar must be
/// negligible (it is dropped; follower_couple_gradient).
struct FollowerCouple {
  /// The boundary tag of the faces carrying the couple (the beam's end section).
  Index tag = 0;
  Eigen::Vector3d moment = Eigen::Vector3d::Zero();  ///< the couple [N m]
  /// Degree of the face quadrature (as SurfaceLoad::quadrature_degree): the traction is linear
  /// in x, so its product with a P2 test function is of degree 3 on a straight face and 4 is
  /// exact there, with one degree to spare for a curved face.
  int quadrature_degree = 4;
};

/// The stress gradient k [Pa/m] of a FollowerCouple on section `s`: k in the plane normal to
/// s.normal with (P J P) k = nbar x moment, J the second moment, P the projector on the plane.
/// The component of `moment` along the normal is dropped (a mesh that is not exactly symmetric
/// tilts the faces by ~1e-4); Error if it exceeds 1e-2 of the norm
/// (a torque the traction cannot make).
inline Eigen::Vector3d follower_couple_gradient(const FaceSection& s,
                                                const Eigen::Vector3d& moment) {
  const Eigen::Vector3d& n = s.normal;
  if (std::abs(moment.dot(n)) > 1e-2 * moment.norm())
    throw Error(detail::concat("FollowerCouple.moment = (", moment.transpose(),
                               ") has a component ", moment.dot(n), " along the faces' normal (",
                               n.transpose(), "): a linear normal traction makes no torque; ",
                               "the moment must lie in the faces' plane"));
  // An orthonormal basis (e1, e2) of the plane.
  const Eigen::Vector3d e1 = n.unitOrthogonal(), e2 = n.cross(e1);
  Eigen::Matrix<double, 3, 2> basis;
  basis << e1, e2;
  const Eigen::Matrix2d j = basis.transpose() * s.second_moment * basis;
  const Eigen::Vector2d k = j.ldlt().solve(basis.transpose() * n.cross(moment - moment.dot(n) * n));
  if (!k.allFinite() || j.determinant() <= 0)
    throw Error(detail::concat("FollowerCouple: the faces' second moment in their plane is "
                               "singular (det ", j.determinant(), " [m^8]): a couple needs "
                               "faces spread in two directions"));
  return basis * k;
}

/// Nodal forces [N] of a FollowerCouple on the current geometry (size num_dofs).
template <class Order>
Vector assemble_follower_couple(const FeSpace<Order>& space, const FollowerCouple& couple) {
  if (!couple.moment.allFinite())
    detail::throw_invalid("FollowerCouple.moment", couple.moment.transpose(), "finite values");
  if (couple.moment.isZero()) return Vector::Zero(space.num_dofs());
  const FaceSection s = face_section(space, couple.tag, couple.quadrature_degree);
  const Eigen::Vector3d k = follower_couple_gradient(s, couple.moment);
  SurfaceLoad load;
  load.tag = couple.tag;
  load.quadrature_degree = couple.quadrature_degree;
  load.traction = [&](const Eigen::Vector3d& x, const Eigen::Vector3d&) {
    return Eigen::Vector3d(k.dot(x - s.centroid) * s.normal);
  };
  return assemble_surface_load(space, load);
}

}  // namespace coneflow
