// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// von Mises yield cone: sqrt(J2) <= k, one SOC(7) per stress node.

#include <array>
#include <cmath>

#include <Eigen/Core>

#include "coneflow/conic/cone.hpp"
#include "coneflow/material/isotropic_compliance.hpp"
#include "coneflow/material/node_context.hpp"
#include "coneflow/material/stress_invariants.hpp"

namespace coneflow {

/// von Mises material sqrt(J2) <= k, elastic (E, nu) inside. k [Pa] is the strength in pure
/// shear: the footing benchmark's "sqrt(J2) <= c" takes k = c (the undrained strength, for which
/// a weightless strip footing in plane strain gives N_c = 2 + pi); the uniaxial yield stress is
/// sqrt(3) k (use from_uniaxial). Cone: Drucker-Prager's eq. 41 rows with alpha = 0, d_0 = k.
class VonMises {
 public:
  static constexpr int rows = 7;   ///< cone rows per stress node (YieldCone)
  static constexpr int extra = 0;  ///< extra variables per stress node (YieldCone)
  static constexpr const char* name = "VonMises";  ///< the model in reports
  /// The cones of one stress node, in row order (YieldCone).
  static constexpr std::array<ConeSpec, 1> cone_layout() {
    return {{ConeSpec{ConeKind::SecondOrder, 7}}};
  }

  /// E [Pa], nu, k = shear strength [Pa] (> 0); throws Error on invalid input.
  VonMises(double young, double poisson, double k)
      : compliance_(isotropic_compliance(young, poisson)), k_(k) {
    detail::require_positive("von Mises shear strength k", k, "[Pa]");
  }

  /// From the uniaxial yield stress sigma_y [Pa]: k = sigma_y / sqrt3.
  static VonMises from_uniaxial(double young, double poisson, double sigma_y) {
    detail::require_positive("uniaxial yield stress sigma_y", sigma_y, "[Pa]");
    return VonMises(young, poisson, sigma_y / std::sqrt(3.0));
  }

  Eigen::Matrix<double, 6, 6> compliance() const { return compliance_; }  ///< [1/Pa]

  /// s = (k, sqrt(J2) rows of eq. 41) in SOC(7).
  void node_map(const NodeContext&, Eigen::Matrix<double, rows, 6>& H_stress,
                Eigen::Matrix<double, rows, extra>&, Eigen::Matrix<double, rows, 1>& d) const {
    H_stress.setZero();
    detail::write_sqrt_j2_rows(H_stress, 1, 1.0);
    d.setZero();
    d[0] = k_;
  }

  /// The extra variables' quadratic cost (YieldCone): none here.
  void extra_cost(const NodeContext&, Eigen::Matrix<double, extra, extra>&,
                  Eigen::Matrix<double, extra, 1>&) const {}

  /// sqrt(J2) - k [Pa].
  double yield_function(const Eigen::Matrix<double, 6, 1>& sigma) const {
    return std::sqrt(stress_j2(sigma)) - k_;
  }
  /// sqrt(J2) / k.
  double utilisation(const Eigen::Matrix<double, 6, 1>& sigma) const {
    return std::sqrt(stress_j2(sigma)) / k_;
  }

  double k() const { return k_; }  ///< shear strength [Pa]

 private:
  Eigen::Matrix<double, 6, 6> compliance_;
  double k_;
};

}  // namespace coneflow
