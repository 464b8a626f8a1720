// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Drucker-Prager cones fitted to a Mohr-Coulomb material (c, phi): the choice of fit and the
/// resulting (alpha, k) of F = alpha I1 + sqrt(J2) - k <= 0 (tension positive).

#include <cmath>

namespace coneflow {

/// How a Drucker-Prager cone is matched to Mohr-Coulomb (c, phi). With tension positive, MC reads
/// lambda_max (1 + sin phi) - lambda_min (1 - sin phi) <= 2 c cos phi; on the triaxial meridians
/// q = (2 c cos phi - 2 p0 sin phi) / (1 -+ sin phi) (compression: -, extension: +; p0 the
/// confining stress, negative in compression). Each fit below is derived in
/// docs/concepts/yield_cone.md and checked against those closed forms in tests/material.
enum class DruckerPragerFit {
  /// Through the triaxial-extension vertices (the inner vertices of the MC hexagon), so it cuts
  /// the hexagon ("middle circumscribed"): alpha = 2 sin phi / (sqrt3 (3 + sin phi)),
  /// k = 6 c cos phi / (sqrt3 (3 + sin phi)). The paper's eq. 39 (Wang et al. 2022).
  Extension,
  /// Through the triaxial-compression vertices (outer vertices: circumscribes the hexagon):
  /// alpha = 2 sin phi / (sqrt3 (3 - sin phi)), k = 6 c cos phi / (sqrt3 (3 - sin phi)).
  Compression,
  /// Inscribed: touches the sides of the hexagon, inside MC everywhere:
  /// alpha = sin phi / (sqrt3 sqrt(3 + sin^2 phi)), k = sqrt3 c cos phi / sqrt(3 + sin^2 phi).
  Inscribed,
  /// Plane-strain match for associated flow (zero out-of-plane plastic strain gives the MC
  /// in-plane strength): alpha = tan phi / sqrt(9 + 12 tan^2 phi), k = 3 c / sqrt(9 + 12 tan^2 phi).
  /// The fit of Bui et al. (2008).
  PlaneStrain,
  /// The paper's choice, eq. 39 (= Extension).
  Paper = Extension
};

/// Stable lowercase name of a fit, for messages and reports.
constexpr const char* to_string(DruckerPragerFit fit) {
  switch (fit) {
    case DruckerPragerFit::Extension: return "extension";
    case DruckerPragerFit::Compression: return "compression";
    case DruckerPragerFit::Inscribed: return "inscribed";
    case DruckerPragerFit::PlaneStrain: return "plane_strain";
  }
  return "unknown";
}

/// Drucker-Prager (alpha, k): alpha [-] multiplies I1, k [Pa] is sqrt(J2) at I1 = 0.
struct DruckerPragerParameters {
  double alpha = 0;  ///< friction coefficient on I1 [-]
  double k = 0;  ///< strength in pure shear [Pa]
};

/// (alpha, k) of `fit` for cohesion c [Pa] and friction angle phi [rad]. No validation here (the
/// models validate their inputs); the formulas are those listed at DruckerPragerFit.
inline DruckerPragerParameters drucker_prager_parameters(DruckerPragerFit fit, double c,
                                                         double phi) {
  const double s = std::sin(phi), co = std::cos(phi), r3 = std::sqrt(3.0);
  switch (fit) {
    case DruckerPragerFit::Extension:
      return {2 * s / (r3 * (3 + s)), 6 * c * co / (r3 * (3 + s))};
    case DruckerPragerFit::Compression:
      return {2 * s / (r3 * (3 - s)), 6 * c * co / (r3 * (3 - s))};
    case DruckerPragerFit::Inscribed: {
      const double root = std::sqrt(3 + s * s);
      return {s / (r3 * root), r3 * c * co / root};
    }
    case DruckerPragerFit::PlaneStrain: {
      // tan phi / sqrt(9 + 12 tan^2) = sin phi / sqrt(9 + 3 sin^2): the second form stays finite
      // for every phi < 90 degrees without forming tan.
      const double root = std::sqrt(9 + 3 * s * s);
      return {s / root, 3 * c * co / root};
    }
  }
  return {};
}

}  // namespace coneflow
