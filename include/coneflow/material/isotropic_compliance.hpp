// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Validated isotropic elastic constants and their Voigt compliance (yield cones and fem).

#include <cmath>

#include <Eigen/Core>

#include "coneflow/core/error.hpp"

namespace coneflow {

namespace detail {
/// Throws Error naming `field` unless `value` is finite and > 0.
inline void require_positive(const char* field, double value, const char* unit) {
  if (!(std::isfinite(value) && value > 0))
    throw_invalid(field, value, concat("finite and > 0 ", unit));
}
}  // namespace detail

/// Compliance C with eps = C sigma for Voigt stress (xx, yy, zz, xy, xz, yz) and engineering shear
/// strain [1/Pa] (the paper's eq. 7): 1/E on the normal diagonal, -nu/E off it, 2(1 + nu)/E on
/// the shear diagonal. E > 0 [Pa], -1 < nu <= 0.5; throws Error naming the field otherwise.
/// The incompressible limit nu = 0.5 is allowed: C is then singular (C m = (1 - 2 nu)/E m = 0
/// for a mean stress m = (1, 1, 1, 0, 0, 0)) but finite, and the mixed (Hellinger-Reissner) step
/// needs only C, with the mean stress acting as the multiplier of zero volume change. The
/// stiffness D = C^-1 (fem/elasticity.hpp) does not exist there. The one implementation:
/// fem's compliance_matrix() forwards here.
inline Eigen::Matrix<double, 6, 6> isotropic_compliance(double young, double poisson) {
  detail::require_positive("Young's modulus E", young, "[Pa]");
  if (!(std::isfinite(poisson) && poisson > -1.0 && poisson <= 0.5))
    detail::throw_invalid("Poisson's ratio nu", poisson, "-1 < nu <= 0.5");
  Eigen::Matrix<double, 6, 6> c = Eigen::Matrix<double, 6, 6>::Zero();
  c.topLeftCorner<3, 3>().setConstant(-poisson / young);
  for (int i = 0; i < 3; ++i) {
    c(i, i) = 1.0 / young;
    c(3 + i, 3 + i) = 2.0 * (1.0 + poisson) / young;
  }
  return c;
}

}  // namespace coneflow
