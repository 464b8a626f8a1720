// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// A rigid capped circular cylinder (a pile, a roller, a pipe) for contact: closest point,
/// outward normal and signed gap in closed form.

#include <cmath>
#include <string>

#include <Eigen/Core>

#include "coneflow/core/error.hpp"
#include "coneflow/mesh/rigid_shape.hpp"

namespace coneflow {

/// A solid cylinder: axis through `center` along unit `axis`, radius `radius`, extending
/// `half_length` either side of the centre along the axis (flat caps) [m]; half_length may be
/// +infinity (an endless cylinder).
///
/// With z the axial and r the radial coordinate of x: outside, the nearest point is on the
/// mantle (|z| <= half_length), on a cap (r <= radius) or on a rim circle (both exceeded, the
/// normal then the direction from the rim point to x); inside, the nearer of the mantle
/// (slack radius - r) and the nearer cap (slack half_length - |z|), ties to the mantle. On the
/// axis itself the radial direction is a fixed orthogonal of the axis.
class CylinderShape final : public RigidShape {
 public:
  /// Throws Error for a non-finite centre, an axis not of unit length (to 1e-9), a radius not
  /// finite and > 0, or a half length not > 0.
  CylinderShape(const Eigen::Vector3d& center, const Eigen::Vector3d& axis, double radius,
                double half_length)
      : center_(center), axis_(axis), radius_(radius), half_length_(half_length) {
    if (!center.allFinite())
      throw Error(detail::concat("CylinderShape: center = (", center.transpose(), ") is invalid: finite [m]"));
    if (!axis.allFinite() || !(std::abs(axis.norm() - 1) <= 1e-9))
      throw Error(detail::concat("CylinderShape: axis = (", axis.transpose(),
                                 ") is invalid: a finite unit vector (to 1e-9)"));
    if (!(radius > 0 && std::isfinite(radius)))
      detail::throw_invalid("CylinderShape: radius", radius, "finite and > 0 [m]");
    if (!(half_length > 0)) detail::throw_invalid("CylinderShape: half_length", half_length, "> 0 (+inf allowed) [m]");
  }

  SurfacePoint closest(const Eigen::Vector3d& x) const override {
    const Eigen::Vector3d rel = x - center_;
    const double z = axis_.dot(rel);
    const Eigen::Vector3d radial = rel - z * axis_;
    const double r = radial.norm();
    const Eigen::Vector3d u = r > 0 ? Eigen::Vector3d(radial / r) : detail::any_orthogonal(axis_);
    const double zs = z >= 0 ? 1.0 : -1.0;
    const bool beyond_cap = std::abs(z) > half_length_, beyond_mantle = r > radius_;
    SurfacePoint s;
    if (beyond_cap && beyond_mantle) {  // nearest to a rim circle
      s.point = center_ + zs * half_length_ * axis_ + radius_ * u;
      const Eigen::Vector3d d = x - s.point;
      s.gap = d.norm();
      s.normal = d / s.gap;
    } else if (beyond_cap) {
      s.gap = std::abs(z) - half_length_;
      s.normal = zs * axis_;
      s.point = center_ + zs * half_length_ * axis_ + radial;
    } else if (beyond_mantle) {
      s.gap = r - radius_;
      s.normal = u;
      s.point = center_ + z * axis_ + radius_ * u;
    } else {  // inside or on the surface: the nearer of mantle and cap
      const double mantle = radius_ - r, cap = half_length_ - std::abs(z);
      if (cap < mantle) {
        s.gap = -cap;
        s.normal = zs * axis_;
        s.point = center_ + zs * half_length_ * axis_ + radial;
      } else {
        s.gap = -mantle;
        s.normal = u;
        s.point = center_ + z * axis_ + radius_ * u;
      }
    }
    return s;
  }

  std::string describe() const override {
    return detail::concat("cylinder(c=", center_.transpose(), " a=", axis_.transpose(),
                          " r=", radius_, " h=", half_length_, ")");
  }

 private:
  Eigen::Vector3d center_, axis_;
  double radius_, half_length_;
};

}  // namespace coneflow
