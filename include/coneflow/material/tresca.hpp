// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Tresca yield cone: Mohr-Coulomb at phi = 0.

#include "coneflow/material/isotropic_compliance.hpp"
#include "coneflow/material/mohr_coulomb.hpp"

namespace coneflow {

/// Tresca material lambda_max - lambda_min <= 2 s_u, with s_u [Pa] the undrained shear strength
/// (for a weightless strip footing in plane strain: N_c = 2 + pi). The Mohr-Coulomb cone at
/// phi = 0: two PSD(3) cones and one linear row per node, extra (a, b).
class Tresca : public MohrCoulomb {
 public:
  static constexpr const char* name = "Tresca";  ///< the model in reports

  /// E [Pa], nu, s_u [Pa] > 0; throws Error on invalid input.
  Tresca(double young, double poisson, double undrained_strength)
      : MohrCoulomb(young, poisson, checked(undrained_strength), 0.0) {}

  double undrained_strength() const { return strength().cohesion; }  ///< s_u [Pa]

 private:
  static double checked(double su) {
    detail::require_positive("undrained shear strength s_u", su, "[Pa]");
    return su;
  }
};

}  // namespace coneflow
