// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// A rigid rectangular box (a footing, a plate, a gate) for contact: closest point, outward
/// normal and signed gap in closed form.

#include <cmath>
#include <string>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "coneflow/core/error.hpp"
#include "coneflow/mesh/rigid_shape.hpp"

namespace coneflow {

/// A box with centre `center`, orthonormal right-handed axes (the columns of `axes`) and half
/// extents `half_extents` along them [m]; a half extent may be +infinity (a strip footing
/// infinite in y, a wall infinite in depth), at least one must be finite.
///
/// Outside the box the nearest point is the clamp of x into the box in the box's frame, and
/// the normal is the unit direction from it to x: on a face that is the face normal, at an edge
/// or corner it turns continuously between the faces', so a node approaching a corner is pushed
/// the short way round it. Inside, the nearest face (smallest slack) gives the gap (minus the
/// slack) and the normal (that face's), ties going to the first axis: the normal always leads
/// out by the shortest way, which is what lets a crossed node be put back.
class BoxShape final : public RigidShape {
 public:
  /// Throws Error for a non-finite centre, axes that are not orthonormal and right-handed (to
  /// 1e-9) or half extents that are not > 0 (NaN, <= 0) or all infinite.
  BoxShape(const Eigen::Vector3d& center, const Eigen::Vector3d& half_extents,
           const Eigen::Matrix3d& axes = Eigen::Matrix3d::Identity())
      : center_(center), half_(half_extents), axes_(axes) {
    if (!center.allFinite())
      throw Error(detail::concat("BoxShape: center = (", center.transpose(), ") is invalid: finite [m]"));
    for (int i = 0; i < 3; ++i)
      if (!(half_[i] > 0))
        detail::throw_invalid(detail::concat("BoxShape: half_extents[", i, "]"), half_[i],
                              "> 0 (+inf allowed) [m]");
    if (std::isinf(half_[0]) && std::isinf(half_[1]) && std::isinf(half_[2]))
      throw Error("BoxShape: half_extents are all infinite: at least one must be finite");
    if (!axes.allFinite() || !((axes.transpose() * axes - Eigen::Matrix3d::Identity()).norm() <= 1e-9) ||
        !(axes.determinant() > 0))
      throw Error(detail::concat("BoxShape: axes = [", axes, "] are invalid: the columns must be "
                                 "orthonormal and right-handed (to 1e-9)"));
  }

  /// The box's centre [m], axes (columns) and half extents [m].
  const Eigen::Vector3d& center() const { return center_; }
  const Eigen::Matrix3d& axes() const { return axes_; }            ///< orthonormal columns
  const Eigen::Vector3d& half_extents() const { return half_; }    ///< [m], +inf allowed

  SurfacePoint closest(const Eigen::Vector3d& x) const override {
    const Eigen::Vector3d y = axes_.transpose() * (x - center_);  // box frame
    const Eigen::Vector3d q = y.cwiseMax(-half_).cwiseMin(half_);
    SurfacePoint s;
    const Eigen::Vector3d d = y - q;
    const double dist = d.norm();
    if (dist > 0) {  // outside: clamp, normal towards x
      s.gap = dist;
      s.point = center_ + axes_ * q;
      s.normal = axes_ * (d / dist);
      return s;
    }
    int k = -1;  // inside or on the surface: the face with the least slack
    double slack = 0;
    for (int i = 0; i < 3; ++i) {
      const double si = half_[i] - std::abs(y[i]);
      if (k < 0 || si < slack) k = i, slack = si;
    }
    const double side = y[k] >= 0 ? 1.0 : -1.0;
    Eigen::Vector3d p = y;
    p[k] = side * half_[k];
    s.gap = -slack;
    s.point = center_ + axes_ * p;
    s.normal = side * axes_.col(k);
    return s;
  }

  std::string describe() const override {
    return detail::concat("box(c=", center_.transpose(), " h=", half_.transpose(), " R=",
                          Eigen::Map<const Eigen::Matrix<double, 1, 9>>(axes_.data()), ")");
  }

 private:
  Eigen::Vector3d center_, half_;
  Eigen::Matrix3d axes_;
};

}  // namespace coneflow
