// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Validated Mohr-Coulomb strength parameters (c, phi, psi), shared by the frictional cones, and
/// the elastic-frictional part the frictional cones' constructors share.

#include <cmath>

#include <Eigen/Core>

#include "coneflow/core/error.hpp"
#include "coneflow/material/isotropic_compliance.hpp"

namespace coneflow {

/// Cohesion c [Pa], friction angle phi [rad] and dilation angle psi [rad] of a frictional
/// material. The constructor validates: c >= 0 and finite, 0 <= phi < pi/2, 0 <= psi <= phi,
/// and c > 0 when phi = 0 (a cone with neither cohesion nor friction has no strength and no
/// interior). Throws Error naming the field, the value and the allowed range.
struct FrictionalStrength {
  double cohesion = 0;  ///< c [Pa]
  double friction = 0;  ///< phi [rad]
  double dilation = 0;  ///< psi [rad]; psi < phi is non-associated flow

  /// c [Pa], phi and psi [rad], checked as said above.
  FrictionalStrength(double c, double phi, double psi) : cohesion(c), friction(phi), dilation(psi) {
    const double half_pi = std::acos(-1.0) / 2;
    if (!(std::isfinite(c) && c >= 0)) detail::throw_invalid("cohesion c", c, "finite and >= 0 [Pa]");
    if (!(phi >= 0 && phi < half_pi))
      detail::throw_invalid("friction angle phi", phi,
                            "0 <= phi < pi/2 [rad] (0 to 90 degrees, 90 excluded)");
    if (!(psi >= 0 && psi <= phi))
      detail::throw_invalid("dilation angle psi", psi,
                            detail::concat("0 <= psi <= phi = ", phi, " [rad]"));
    if (c == 0 && phi == 0)
      throw Error("cohesion c = 0 with friction angle phi = 0 is invalid: the material has no "
                  "strength; c > 0 is required when phi = 0");
  }

  /// Whether the flow is associated (psi = phi, compared exactly): the plastic strain rate is
  /// then normal to the yield surface and the materials skip their non-associated terms (a
  /// separate flow cone of angle psi).
  bool associated() const { return dilation == friction; }
};

namespace detail {

/// What DruckerPrager and MohrCoulomb (and so Tresca) hold alike: isotropic elasticity (E, nu)
/// with its compliance, built once, and the strength (c, phi, psi); the constructor validates
/// all five (E, nu first, as isotropic_compliance does) and throws Error.
class FrictionalElasticity {
 public:
  FrictionalElasticity(double young, double poisson, double cohesion, double friction,
                       double dilation)
      : compliance_(isotropic_compliance(young, poisson)),
        young_(young),
        poisson_(poisson),
        strength_(cohesion, friction, dilation) {}

  /// Elastic compliance [1/Pa], Voigt with engineering shear.
  Eigen::Matrix<double, 6, 6> compliance() const { return compliance_; }
  double young() const { return young_; }                           ///< E [Pa]
  double poisson() const { return poisson_; }                       ///< nu [-]
  const FrictionalStrength& strength() const { return strength_; }  ///< c, phi, psi

 private:
  Eigen::Matrix<double, 6, 6> compliance_;
  double young_, poisson_;
  FrictionalStrength strength_;
};

}  // namespace detail

}  // namespace coneflow
