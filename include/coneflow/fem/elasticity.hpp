// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Isotropic linear elasticity in Voigt form: stress (xx, yy, zz, xy, xz, yz), strain with
/// engineering shears (exx, eyy, ezz, 2exy, 2exz, 2eyz), the paper's eqs. (2)-(3).

#include <cmath>

#include <Eigen/Core>

#include "coneflow/core/error.hpp"
#include "coneflow/material/isotropic_compliance.hpp"

namespace coneflow {

/// 6x6 symmetric matrix acting on Voigt stress/strain vectors.
using VoigtMatrix = Eigen::Matrix<double, 6, 6>;
/// Voigt stress (xx, yy, zz, xy, xz, yz) [Pa] or engineering strain [-].
using VoigtVector = Eigen::Matrix<double, 6, 1>;

/// Elasticity (stiffness) matrix D with sigma = D eps (engineering shear strains): normal block
/// lambda + 2 mu on the diagonal and lambda off it, mu on the shear diagonal. E [Pa], nu in
/// (-1, 0.5). Throws Error otherwise.
inline VoigtMatrix elasticity_matrix(double young, double poisson) {
  detail::require_positive("Young's modulus E", young, "[Pa]");
  if (!(std::isfinite(poisson) && poisson > -1.0 && poisson < 0.5))
    detail::throw_invalid("Poisson's ratio nu", poisson, "-1 < nu < 0.5 (D is infinite at 0.5)");
  const double mu = young / (2.0 * (1.0 + poisson));
  const double lambda = young * poisson / ((1.0 + poisson) * (1.0 - 2.0 * poisson));
  VoigtMatrix d = VoigtMatrix::Zero();
  d.topLeftCorner<3, 3>().setConstant(lambda);
  for (int i = 0; i < 3; ++i) {
    d(i, i) = lambda + 2.0 * mu;
    d(3 + i, 3 + i) = mu;
  }
  return d;
}

/// Compliance matrix Cmat = D^-1 with eps = Cmat sigma (the paper's eq. 7), E [Pa], nu in
/// (-1, 0.5]: material's isotropic_compliance() (material/isotropic_compliance.hpp), under the
/// name fem has always used. Finite and singular at nu = 0.5 (unlike D), which is why the mixed
/// formulation works with it. Throws Error otherwise.
inline VoigtMatrix compliance_matrix(double young, double poisson) {
  return isotropic_compliance(young, poisson);
}

}  // namespace coneflow
