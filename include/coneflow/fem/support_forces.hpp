// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// The force the supports (Dirichlet conditions, held no-slip nodes) and the walls exert on the
/// body over a solved step, at every dof, from the step's solution.

#include <vector>

#include "coneflow/core/error.hpp"
#include "coneflow/fem/step_problem.hpp"

namespace coneflow {

/// theta1 (B'sigma + A'r - f~) at every dof (size num_dofs) [N]: internal minus external forces
/// of the solved step, in the theta-method's balance. At a prescribed dof this is the support's
/// reaction on the body, at a contact candidate's free dofs its wall's force theta1 p n, at
/// every other dof the equilibrium residual (zero to the solver's tolerance). As for the contact
/// forces (contact_forces), it is the step's mean force (impulse over dt) for every theta1:
/// summed over a body, rho M (v_{n+1} - v_n) / dt = f_ext + these forces.
///
/// The arguments are those the step problem was built with (geometry `space`, the start state,
/// the external forces on that geometry, the settings) and its solution's x with the layout.
template <class Order>
Vector support_forces(const FeSpace<Order>& space, double density, const StepState<Order>& state,
                      const Vector& external_forces, const StepSettings& settings,
                      const StepLayout& layout, const Vector& x) {
  constexpr int SD = Order::stress_dofs, UD = Order::displacement_dofs;
  const Index ne = space.num_elements(), nd = space.num_dofs();
  if (external_forces.size() != nd)
    throw Error(detail::concat("support_forces: external_forces has ", external_forces.size(),
                               " entries, the space ", nd, " dofs"));
  if (x.size() < ne * layout.block_variables)
    throw Error(detail::concat("support_forces: the solution has ", x.size(),
                               " variables, the elements need ", ne * layout.block_variables));
  if (static_cast<Index>(state.stress.size()) != ne)
    throw Error(detail::concat("support_forces: StepState.stress has ", state.stress.size(),
                               " elements: the space has ", ne));
  const bool inertia = settings.inertia;
  if (inertia && state.velocity.size() != nd)
    throw Error(detail::concat("support_forces: StepState.velocity has ", state.velocity.size(),
                               " entries: it needs ", nd));
  const double theta1 = inertia ? settings.theta1 : 1.0;
  const double theta2 = inertia ? settings.theta2 : 1.0;
  const double rho_tilde = inertia ? density / (theta1 * theta2) : 0;
  // residual = B'sigma + A'r - f~, f~ = f_ext / theta1 + rho~ M v_n / dt - (1 - theta1) /
  // theta1 B'sigma_n, as build_step_problem assembles it.
  Vector residual = -external_forces / theta1;
  const Eigen::Matrix<double, 6, 6> no_compliance = Eigen::Matrix<double, 6, 6>::Zero();
  for (Index e = 0; e < ne; ++e) {
    const ElementMatrices<Order> em = space.with_geometry(e, [&](const auto& g) {
      return element_matrices_on<Order>(g, no_compliance, false, inertia);
    });
    const auto& nodes = space.elements[static_cast<std::size_t>(e)];
    const Index v0 = e * layout.block_variables;
    Eigen::Matrix<double, SD, 1> sigma = x.segment<SD>(v0);
    if (theta1 != 1) sigma += (1 - theta1) / theta1 * state.stress[static_cast<std::size_t>(e)];
    Eigen::Matrix<double, UD, 1> fe = em.coupling.transpose() * sigma;
    if (inertia) {
      const auto Me = expand_to_vector<Order::displacement_nodes>(em.mass);
      Eigen::Matrix<double, UD, 1> ve;
      for (int a = 0; a < UD; ++a) ve[a] = state.velocity[3 * nodes[a / 3] + a % 3];
      fe += Me * (x.segment<UD>(v0 + SD) - (rho_tilde / settings.dt) * ve);
    }
    for (int a = 0; a < UD; ++a) residual[3 * nodes[a / 3] + a % 3] += fe[a];
  }
  return theta1 * residual;
}

/// The force each held node's wall takes from the body over the solved step [N]: minus the
/// support force (support_forces) at its three dofs.
inline std::vector<Eigen::Vector3d> held_node_forces(const std::vector<HeldNode>& held,
                                                     const Vector& support) {
  std::vector<Eigen::Vector3d> out;
  out.reserve(held.size());
  for (const HeldNode& h : held) {
    if (3 * h.node + 2 >= support.size())
      detail::throw_invalid("held_node_forces: HeldNode.node", h.node,
                            detail::concat("0..", support.size() / 3 - 1));
    out.push_back(-support.segment<3>(3 * h.node));
  }
  return out;
}

}  // namespace coneflow
