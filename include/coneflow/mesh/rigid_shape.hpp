// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// The closed rigid bodies a simulation's material can touch (a box, a cylinder, a triangulated
/// surface), seen through the one query contact needs: for a point, the nearest point of the
/// body's surface, the unit normal there and the signed gap. Pure geometry: which nodes are in
/// contact and what the contact does is decided above (pfem/rigid_wall.hpp, fem/contact.hpp).

#include <string>

#include <Eigen/Core>
#include <Eigen/Geometry>  // cross

namespace coneflow {

/// The answer of RigidShape::closest for a point x: the gap is the signed distance of x from
/// the body's surface, positive outside the body (on the material's side), negative inside;
/// `normal` is the unit outward normal of the surface at `point` (from the body into the
/// material), so that x = point + gap * normal whenever x is off an edge or corner, and moving x
/// by (e - gap) * normal for e >= 0 puts it outside (that is what makes a crossed node
/// recoverable: the normal of a point inside always points the short way out).
struct SurfacePoint {
  double gap = 0;                                    ///< signed distance, > 0 outside [m]
  Eigen::Vector3d point = Eigen::Vector3d::Zero();   ///< nearest surface point [m]
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ(); ///< unit outward normal there [-]
};

/// A rigid body's shape in its position at t = 0 (a motion translates it: see RigidWall).
/// Implementations: BoxShape, CylinderShape (analytic), SurfaceShape (a triangulated closed or
/// open surface). Immutable after construction, so one shape can be shared by several walls
/// and threads.
class RigidShape {
 public:
  virtual ~RigidShape() = default;
  /// The nearest surface point of x [m], its outward normal and x's signed gap.
  virtual SurfacePoint closest(const Eigen::Vector3d& x) const = 0;
  /// A one-line description with every parameter at full precision (part of a run's
  /// configuration string: a resumed run must find the same shape).
  virtual std::string describe() const = 0;
};

namespace detail {
/// A unit vector orthogonal to unit `a`: a pure function of a (the cross product with the
/// coordinate axis least aligned with it), for the degenerate directions of the queries.
inline Eigen::Vector3d any_orthogonal(const Eigen::Vector3d& a) {
  int axis = 0;
  a.cwiseAbs().minCoeff(&axis);
  return a.cross(Eigen::Vector3d::Unit(axis)).normalized();
}
}  // namespace detail

}  // namespace coneflow
