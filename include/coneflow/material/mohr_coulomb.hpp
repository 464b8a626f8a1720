// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Exact 3D Mohr-Coulomb as a conic constraint: two 3x3 PSD cones and one linear inequality per
/// stress node.

#include <array>
#include <cmath>

#include <Eigen/Core>

#include "coneflow/conic/cone.hpp"
#include "coneflow/material/frictional_strength.hpp"
#include "coneflow/material/node_context.hpp"
#include "coneflow/material/stress_invariants.hpp"

namespace coneflow {

/// Mohr-Coulomb material, tension positive: lambda_max(sigma)(1 + sin phi) - lambda_min(sigma)
/// (1 - sin phi) <= 2 c cos phi, elastic (E, nu) inside.
///
/// Cone: extra variables xi = (a, b) bound the principal stresses, a >= lambda_max and b <=
/// lambda_min, written as a I - sigma >= 0 and sigma - b I >= 0 (PSD 3x3, rows 0-5 and 6-11 in the
/// svec order of conic/cone.hpp: lower triangle by columns, off-diagonals times sqrt2; the Voigt
/// shears are tensor components), and k_tilde - a (1 + sin psi) + b (1 - sin psi) >= 0 (row 12).
/// For psi = phi, k_tilde = 2 c cos phi and the set of admissible sigma is exactly MC (take a =
/// lambda_max, b = lambda_min; any other feasible (a, b) makes row 12 smaller).
///
/// Non-associated flow (psi < phi), the same construction as the paper's eq. 46 for
/// Drucker-Prager: writing MC as (lambda_max - lambda_min) + (lambda_max + lambda_min) sin phi <=
/// 2 c cos phi, the friction term is split into sin psi (kept in the cone, so that the cone's
/// normal is the gradient of the MC plastic potential with psi) and (sin phi - sin psi) times
/// (lambda_max + lambda_min) of NodeContext::sigma_previous, moved into k_tilde = 2 c cos phi -
/// (sin phi - sin psi)(lambda_max + lambda_min)_previous. At sigma = sigma_previous the cone
/// coincides with MC.
///
/// Apex: as for DruckerPrager, a node whose previous stress is within apex_margin 2 c cos phi of
/// the apex (2 c cos phi - (lambda_max + lambda_min) sin phi <= apex_margin 2 c cos phi, or
/// beyond it in tension) uses the associated cone for the step; otherwise k_tilde could be
/// negative and the step infeasible.
class MohrCoulomb : public detail::FrictionalElasticity {
 public:
  static constexpr int rows = 13;   ///< cone rows per stress node (YieldCone)
  static constexpr int extra = 2;  ///< extra variables per stress node (YieldCone)
  static constexpr const char* name = "MohrCoulomb";  ///< the model in reports
  /// The cones of one stress node, in row order (YieldCone).
  static constexpr std::array<ConeSpec, 3> cone_layout() {
    return {{ConeSpec{ConeKind::PositiveSemidefinite, 3},
             ConeSpec{ConeKind::PositiveSemidefinite, 3}, ConeSpec{ConeKind::Nonnegative, 1}}};
  }

  /// Associated flow. E [Pa], nu, c [Pa], phi [rad]; throws Error on invalid input.
  MohrCoulomb(double young, double poisson, double cohesion, double friction)
      : MohrCoulomb(young, poisson, cohesion, friction, friction) {}

  /// Non-associated flow with dilation angle psi [rad], 0 <= psi <= phi.
  MohrCoulomb(double young, double poisson, double cohesion, double friction, double dilation)
      : FrictionalElasticity(young, poisson, cohesion, friction, dilation),
        sin_phi_(std::sin(friction)),
        sin_psi_(strength().associated() ? sin_phi_ : std::sin(dilation)),
        two_c_cos_phi_(2 * cohesion * std::cos(friction)) {
    // The constant part of the map, built once: Voigt component v is tensor entry (i, j).
    constexpr int ti[6] = {0, 1, 2, 1, 2, 2}, tj[6] = {0, 1, 2, 0, 0, 1};
    H_stress_.setZero();
    H_extra_.setZero();
    for (int v = 0; v < 6; ++v) {
      const int r = svec_index(3, ti[v], tj[v]);
      const double scale = v < 3 ? 1.0 : std::sqrt(2.0);
      H_stress_(r, v) = -scale;      // svec(a I - sigma)
      H_stress_(6 + r, v) = scale;   // svec(sigma - b I)
      if (v < 3) {
        H_extra_(r, 0) = 1;
        H_extra_(6 + r, 1) = -1;
      }
    }
    H_extra_(12, 0) = -(1 + sin_psi_);
    H_extra_(12, 1) = 1 - sin_psi_;
  }

  /// Fills the node's map (see the class comment); xi = (a, b) [Pa].
  void node_map(const NodeContext& node, Eigen::Matrix<double, rows, 6>& H_stress,
                Eigen::Matrix<double, rows, extra>& H_extra,
                Eigen::Matrix<double, rows, 1>& d) const {
    H_stress = H_stress_;
    H_extra = H_extra_;
    d.setZero();
    d[12] = two_c_cos_phi_;
    if (strength().associated()) return;
    // The eigenvalues of sigma_previous once per node, for both the apex test and k_tilde.
    const Eigen::Vector3d l = principal_stresses(node.sigma_previous);
    if (near_apex(l)) {
      H_extra(12, 0) = -(1 + sin_phi_);
      H_extra(12, 1) = 1 - sin_phi_;
    } else {
      d[12] = k_tilde(l);
    }
  }

  /// (a, b) carry no cost.
  void extra_cost(const NodeContext&, Eigen::Matrix<double, extra, extra>& P,
                  Eigen::Matrix<double, extra, 1>& q) const {
    P.setZero();
    q.setZero();
  }

  /// lambda_max (1 + sin phi) - lambda_min (1 - sin phi) - 2 c cos phi [Pa] (twice the usual
  /// tau-form).
  double yield_function(const Eigen::Matrix<double, 6, 1>& sigma) const {
    const Eigen::Vector3d l = principal_stresses(sigma);
    return l[2] * (1 + sin_phi_) - l[0] * (1 - sin_phi_) - two_c_cos_phi_;
  }

  /// (lambda_max - lambda_min) / (2 c cos phi - (lambda_max + lambda_min) sin phi): 0 at no
  /// shear, 1 on the surface (+infinity beyond the apex).
  double utilisation(const Eigen::Matrix<double, 6, 1>& sigma) const {
    const Eigen::Vector3d l = principal_stresses(sigma);
    return detail::cone_utilisation(l[2] - l[0], two_c_cos_phi_ - (l[2] + l[0]) * sin_phi_);
  }

  /// See the class comment (apex).
  static constexpr double apex_margin = 0.02;

  /// Whether the node's previous stress is within apex_margin of the apex of MC, or beyond it.
  bool near_apex(const NodeContext& node) const {
    return near_apex(principal_stresses(node.sigma_previous));
  }

  /// k_tilde of row 12 for this node [Pa] (= 2 c cos phi when associated or near the apex).
  double k_tilde(const NodeContext& node) const {
    if (strength().associated()) return two_c_cos_phi_;
    const Eigen::Vector3d l = principal_stresses(node.sigma_previous);
    return near_apex(l) ? two_c_cos_phi_ : k_tilde(l);
  }

 private:
  /// near_apex and k_tilde (non-associated, away from the apex) of the previous stress's
  /// principal values l (ascending) [Pa].
  bool near_apex(const Eigen::Vector3d& l) const {
    return two_c_cos_phi_ - (l[2] + l[0]) * sin_phi_ <= apex_margin * two_c_cos_phi_;
  }
  double k_tilde(const Eigen::Vector3d& l) const {
    return two_c_cos_phi_ - (sin_phi_ - sin_psi_) * (l[2] + l[0]);
  }

  double sin_phi_, sin_psi_, two_c_cos_phi_;
  Eigen::Matrix<double, rows, 6> H_stress_;
  Eigen::Matrix<double, rows, extra> H_extra_;
};

}  // namespace coneflow
