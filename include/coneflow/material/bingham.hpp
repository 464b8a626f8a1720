// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Bingham viscoplastic fluid as a yield cone plus a viscous cost.

#include <array>
#include <cmath>
#include <limits>

#include <Eigen/Core>

#include "coneflow/conic/cone.hpp"
#include "coneflow/material/isotropic_compliance.hpp"
#include "coneflow/material/node_context.hpp"
#include "coneflow/material/stress_invariants.hpp"

namespace coneflow {

/// Bingham fluid: yield stress tau_y [Pa] (in sqrt(J2), so simple shear flows at tau = tau_y +
/// eta gamma_dot), viscosity eta [Pa s], and an elastic bulk modulus K [Pa] for the volumetric part.
///
/// The deviator is split as dev(sigma) = s_y + s_v. The extra variables xi = s_v (6 Voigt
/// components, tensor shears) are the viscous stress; the cone bounds the plastic part,
/// sqrt(J2(sigma - s_v)) <= tau_y, as SOC(7) with d_0 = tau_y and rows 1..6 the eq. 41 rows
/// applied to sigma - s_v (H_extra = -those rows). The viscous dissipation potential
/// (dt/(4 eta)) s_v:s_v, s:s = sum of normal^2 + 2 sum of shear^2, is the cost 1/2 xi'P xi with
/// P = weight dt/(2 eta) diag(1, 1, 1, 2, 2, 2): its gradient P xi is the viscous strain increment
/// dt s_v/(2 eta) in Voigt (engineering shear). The cone sees only the deviator of s_v, so the
/// cost drives trace(s_v) to 0.
class Bingham {
 public:
  static constexpr int rows = 7;   ///< cone rows per stress node (YieldCone)
  static constexpr int extra = 6;  ///< extra variables per stress node (YieldCone)
  static constexpr const char* name = "Bingham";  ///< the model in reports
  /// The cones of one stress node, in row order (YieldCone).
  static constexpr std::array<ConeSpec, 1> cone_layout() {
    return {{ConeSpec{ConeKind::SecondOrder, 7}}};
  }

  /// tau_y [Pa] >= 0, eta [Pa s] > 0, K [Pa] > 0; throws Error on invalid input.
  Bingham(double yield_stress, double viscosity, double bulk_modulus)
      : tau_y_(yield_stress), eta_(viscosity), bulk_(bulk_modulus) {
    if (!(std::isfinite(yield_stress) && yield_stress >= 0))
      detail::throw_invalid("Bingham yield stress tau_y", yield_stress, "finite and >= 0 [Pa]");
    detail::require_positive("viscosity eta", viscosity, "[Pa s]");
    detail::require_positive("bulk modulus K", bulk_modulus, "[Pa]");
  }

  /// Volumetric compliance only, (1/(9K)) m m' with m = (1, 1, 1, 0, 0, 0) [1/Pa]: the deviatoric
  /// response is rigid-viscoplastic.
  Eigen::Matrix<double, 6, 6> compliance() const {
    Eigen::Matrix<double, 6, 6> c = Eigen::Matrix<double, 6, 6>::Zero();
    c.topLeftCorner<3, 3>().setConstant(1.0 / (9.0 * bulk_));
    return c;
  }

  /// s = (tau_y, J2 rows of sigma - s_v) in SOC(7).
  void node_map(const NodeContext&, Eigen::Matrix<double, rows, 6>& H_stress,
                Eigen::Matrix<double, rows, extra>& H_extra,
                Eigen::Matrix<double, rows, 1>& d) const {
    H_stress.setZero();
    H_extra.setZero();
    detail::write_sqrt_j2_rows(H_stress, 1, 1.0);
    detail::write_sqrt_j2_rows(H_extra, 1, -1.0);
    d.setZero();
    d[0] = tau_y_;
  }

  /// P = weight dt/(2 eta) diag(1, 1, 1, 2, 2, 2) [m^3 s/(Pa s) = m^3/Pa], q = 0.
  void extra_cost(const NodeContext& node, Eigen::Matrix<double, extra, extra>& P,
                  Eigen::Matrix<double, extra, 1>& q) const {
    const double f = node.weight * node.dt / (2 * eta_);
    P.setZero();
    for (int i = 0; i < 3; ++i) {
      P(i, i) = f;
      P(3 + i, 3 + i) = 2 * f;
    }
    q.setZero();
  }

  /// sqrt(J2(sigma)) - tau_y [Pa]: > 0 where the fluid flows.
  double yield_function(const Eigen::Matrix<double, 6, 1>& sigma) const {
    return std::sqrt(stress_j2(sigma)) - tau_y_;
  }
  /// sqrt(J2(sigma)) / tau_y: > 1 where the fluid flows (for tau_y = 0: 0 at no shear, +infinity
  /// with shear).
  double utilisation(const Eigen::Matrix<double, 6, 1>& sigma) const {
    return detail::cone_utilisation(std::sqrt(stress_j2(sigma)), tau_y_);
  }

  double yield_stress() const { return tau_y_; }   ///< tau_y [Pa]
  double viscosity() const { return eta_; }        ///< eta [Pa s]
  double bulk_modulus() const { return bulk_; }    ///< K [Pa]

 private:
  double tau_y_, eta_, bulk_;
};

}  // namespace coneflow
