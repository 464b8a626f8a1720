// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Stress invariants in Voigt form (xx, yy, zz, xy, xz, yz; tension positive) and the rows that
/// write sqrt(J2) as a Euclidean norm, shared by every cone built on J2.

#include <cmath>
#include <limits>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>

namespace coneflow {

/// First invariant I1 = sxx + syy + szz [Pa] of a Voigt stress.
inline double stress_i1(const Eigen::Matrix<double, 6, 1>& sigma) {
  return sigma[0] + sigma[1] + sigma[2];
}

/// Second invariant of the deviator, J2 = [(sxx-syy)^2 + (syy-szz)^2 + (szz-sxx)^2]/6 + sxy^2 +
/// sxz^2 + syz^2 [Pa^2] (the paper's eq. 38). Voigt shears are tensor components.
inline double stress_j2(const Eigen::Matrix<double, 6, 1>& sigma) {
  const double a = sigma[0] - sigma[1], b = sigma[1] - sigma[2], c = sigma[2] - sigma[0];
  return (a * a + b * b + c * c) / 6.0 + sigma[3] * sigma[3] + sigma[4] * sigma[4] +
         sigma[5] * sigma[5];
}

/// The symmetric 3x3 stress tensor of a Voigt stress [Pa].
inline Eigen::Matrix3d stress_tensor(const Eigen::Matrix<double, 6, 1>& sigma) {
  Eigen::Matrix3d s;
  s << sigma[0], sigma[3], sigma[4],  //
      sigma[3], sigma[1], sigma[5],   //
      sigma[4], sigma[5], sigma[2];
  return s;
}

/// Principal stresses in ascending order (lambda_min, lambda_mid, lambda_max) [Pa]. Closed-form
/// 3x3 eigenvalues: no allocation, suitable per node.
inline Eigen::Vector3d principal_stresses(const Eigen::Matrix<double, 6, 1>& sigma) {
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig;
  eig.computeDirect(stress_tensor(sigma), Eigen::EigenvaluesOnly);
  return eig.eigenvalues();
}

namespace detail {

/// Utilisation of a cone "shear <= capacity" (e.g. sqrt(J2) <= k - alpha I1): shear / capacity,
/// so 0 at no shear and 1 on the surface; +infinity where the capacity is negative (beyond a
/// cone's apex: inadmissible whatever the shear) or zero with shear.
inline double cone_utilisation(double shear, double capacity) {
  if (capacity > 0) return shear / capacity;
  if (capacity == 0 && shear == 0) return 0;  // at the apex, no shear
  return std::numeric_limits<double>::infinity();
}

/// Writes into rows [first, first + 6) of H the paper's eq. 41 rows 2..7: (sxx - syy)/sqrt6,
/// (syy - szz)/sqrt6, (szz - sxx)/sqrt6, sxy, sxz, syz, times `sign`. Their squared norm is
/// J2(sigma); only stress differences enter, so a hydrostatic stress maps to zero.
template <class Derived>
void write_sqrt_j2_rows(Eigen::MatrixBase<Derived>& H, int first, double sign) {
  const double r = sign / std::sqrt(6.0);
  H(first + 0, 0) = r;
  H(first + 0, 1) = -r;
  H(first + 1, 1) = r;
  H(first + 1, 2) = -r;
  H(first + 2, 2) = r;
  H(first + 2, 0) = -r;
  for (int i = 0; i < 3; ++i) H(first + 3 + i, 3 + i) = sign;
}

}  // namespace detail
}  // namespace coneflow
