// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Drucker-Prager yield cone, the paper's eqs. 38-47: one SOC(7) per stress node.

#include <array>
#include <cmath>

#include <Eigen/Core>

#include "coneflow/conic/cone.hpp"
#include "coneflow/material/drucker_prager_fit.hpp"
#include "coneflow/material/frictional_strength.hpp"
#include "coneflow/material/node_context.hpp"
#include "coneflow/material/stress_invariants.hpp"

namespace coneflow {

namespace detail {
constexpr const char* drucker_prager_name(DruckerPragerFit fit) {
  switch (fit) {
    case DruckerPragerFit::Extension: return "DruckerPrager(extension)";
    case DruckerPragerFit::Compression: return "DruckerPrager(compression)";
    case DruckerPragerFit::Inscribed: return "DruckerPrager(inscribed)";
    case DruckerPragerFit::PlaneStrain: return "DruckerPrager(plane_strain)";
  }
  return "DruckerPrager";
}
}  // namespace detail

/// Drucker-Prager material F = alpha I1 + sqrt(J2) - k <= 0 (tension positive), elastic (E, nu)
/// inside, with (alpha, k) fitted to Mohr-Coulomb (c, phi) by `Fit` (default: the paper's eq. 39,
/// the triaxial-extension fit).
///
/// Cone (eqs. 40-43): s = H sigma + d in SOC(7), s_0 = -alpha' I1 + k_tilde and s_1..6 =
/// ((sxx - syy)/sqrt6, (syy - szz)/sqrt6, (szz - sxx)/sqrt6, sxy, sxz, syz), whose norm is
/// sqrt(J2). Associated (psi = phi): alpha' = alpha, k_tilde = k. Non-associated (psi < phi, eqs.
/// 45-47, Krabbenhoft et al. 2012): alpha' is the same fit evaluated at psi and k_tilde = k -
/// (alpha - alpha') I1_previous with I1 of NodeContext::sigma_previous, so that the cone's normal
/// is the plastic potential's gradient and the cone agrees with F at the last step's I1.
///
/// Apex (a departure from the paper, which does not treat it): with psi < phi the step cone's
/// mean-stress slope is alpha' < alpha, so a node pulled into tension can end a step with I1
/// beyond the apex k / alpha of F, and the next step's k_tilde = k - (alpha - alpha') I1 is then
/// negative: an empty cone, the whole step infeasible (seen in the soil column at the crest).
/// Nodes whose previous stress is within apex_margin k of the apex (k - alpha I1 <= apex_margin
/// k) therefore use the associated cone (alpha, k) for the step: it contains the apex, so the
/// step is feasible, and its normal there is a pure volumetric expansion (the tensile separation
/// of a cohesive soil), after which the node is back on F.
template <DruckerPragerFit Fit = DruckerPragerFit::Paper>
class DruckerPrager : public detail::FrictionalElasticity {
 public:
  static constexpr int rows = 7;   ///< cone rows per stress node (YieldCone)
  static constexpr int extra = 0;  ///< extra variables per stress node (YieldCone)
  static constexpr DruckerPragerFit fit = Fit;  ///< the fit of (alpha, k) to (c, phi)
  static constexpr const char* name = detail::drucker_prager_name(Fit);  ///< the model in reports
  /// The cones of one stress node, in row order (YieldCone).
  static constexpr std::array<ConeSpec, 1> cone_layout() {
    return {{ConeSpec{ConeKind::SecondOrder, 7}}};
  }

  /// Associated flow (psi = phi). E [Pa], nu, c [Pa], phi [rad]; throws Error on invalid input.
  DruckerPrager(double young, double poisson, double cohesion, double friction)
      : DruckerPrager(young, poisson, cohesion, friction, friction) {}

  /// Non-associated flow with dilation angle psi [rad], 0 <= psi <= phi.
  DruckerPrager(double young, double poisson, double cohesion, double friction, double dilation)
      : FrictionalElasticity(young, poisson, cohesion, friction, dilation) {
    const DruckerPragerParameters yield = drucker_prager_parameters(Fit, cohesion, friction);
    alpha_ = yield.alpha;
    k_ = yield.k;
    alpha_flow_ = strength().associated()
                      ? alpha_
                      : drucker_prager_parameters(Fit, cohesion, dilation).alpha;
  }

  /// Fills the node's cone map (see the class comment); H_extra is empty (no extra variables).
  void node_map(const NodeContext& node, Eigen::Matrix<double, rows, 6>& H_stress,
                Eigen::Matrix<double, rows, extra>& /*H_extra*/,
                Eigen::Matrix<double, rows, 1>& d) const {
    // One apex test per node for both alpha' and k_tilde.
    const bool associated = associated_at(node);
    H_stress.setZero();
    H_stress.template block<1, 3>(0, 0).setConstant(-flow_alpha(associated));
    detail::write_sqrt_j2_rows(H_stress, 1, 1.0);
    d.setZero();
    d[0] = k_tilde(node, associated);
  }

  /// No extra variables, no cost.
  void extra_cost(const NodeContext&, Eigen::Matrix<double, extra, extra>&,
                  Eigen::Matrix<double, extra, 1>&) const {}

  /// The material's yield function alpha I1 + sqrt(J2) - k [Pa] (with phi, also when psi < phi).
  double yield_function(const Eigen::Matrix<double, 6, 1>& sigma) const {
    return alpha_ * stress_i1(sigma) + std::sqrt(stress_j2(sigma)) - k_;
  }

  /// sqrt(J2) / (k - alpha I1): 0 at no shear, 1 on the yield surface, > 1 outside (+infinity
  /// beyond the apex).
  double utilisation(const Eigen::Matrix<double, 6, 1>& sigma) const {
    return detail::cone_utilisation(std::sqrt(stress_j2(sigma)), k_ - alpha_ * stress_i1(sigma));
  }

  /// Relative distance from the apex below which a non-associated node uses the associated
  /// cone (see the class comment). Small enough not to matter away from tension (2% of k), large
  /// enough that the step cone keeps an interior (radius >= apex_margin k at I1_previous).
  static constexpr double apex_margin = 0.02;

  /// Whether the node's previous stress is at (or beyond) the apex of F in the sense above.
  bool near_apex(const NodeContext& node) const {
    return k_ - alpha_ * stress_i1(node.sigma_previous) <= apex_margin * k_;
  }

  /// alpha' of this node's step cone [-]: alpha_flow(), or alpha near the apex.
  double flow_alpha(const NodeContext& node) const { return flow_alpha(associated_at(node)); }

  /// k_tilde of eq. 46 for this node [Pa] (= k when associated or near the apex).
  double k_tilde(const NodeContext& node) const { return k_tilde(node, associated_at(node)); }

  double alpha() const { return alpha_; }            ///< alpha of F [-]
  double k() const { return k_; }                    ///< k of F [Pa]
  double alpha_flow() const { return alpha_flow_; }  ///< alpha' of the plastic potential [-]

 private:
  /// Whether this node's step cone is the associated one (alpha, k): psi = phi, or near the apex.
  bool associated_at(const NodeContext& node) const {
    return strength().associated() || near_apex(node);
  }
  double flow_alpha(bool associated) const { return associated ? alpha_ : alpha_flow_; }
  double k_tilde(const NodeContext& node, bool associated) const {
    if (associated) return k_;
    return k_ - (alpha_ - alpha_flow_) * stress_i1(node.sigma_previous);
  }

  double alpha_ = 0, k_ = 0, alpha_flow_ = 0;
};

}  // namespace coneflow
