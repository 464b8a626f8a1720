// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// One time step of the generalised Hellinger-Reissner principle (paper eqs. 26-35) as a
/// block-separable conic problem, and the extraction of its solution.

#include <array>
#include <cmath>
#include <vector>

#include "coneflow/conic/problem.hpp"
#include "coneflow/core/error.hpp"
#include "coneflow/fem/contact.hpp"
#include "coneflow/fem/dirichlet.hpp"
#include "coneflow/fem/element_matrices.hpp"
#include "coneflow/fem/fe_space.hpp"
#include "coneflow/material/node_context.hpp"

namespace coneflow {

/// The configuration on which IncrementalSolver builds a step (B, element volumes, loads).
///
/// `Start`: the geometry x_n at the start of the step (the paper's scheme). A rigid rotation by
/// dtheta then shows a strain sym(grad_{x_n} du) = (cos dtheta - 1) ~ -dtheta^2/2, so every
/// step creates a spurious stretch (K steps to an angle theta: ~theta^2 / (2K), first order in
/// the step size).
/// `Midpoint`: a predictor on x_n, then correctors on x_n + du/2 with du from the previous pass
/// (Hughes-Winget): the gradient of a rigid rotation on the midpoint configuration is exactly
/// skew (Cayley transform), so it gives no strain, and equilibrium on the midpoint lags the
/// load by half a step instead of a whole one. Costs 1 + corrector_passes solves per step.
enum class StepGeometry { Start, Midpoint };

/// Time-integration settings of a step (paper section 2.2).
struct StepSettings {
  double dt = 1;          ///< time step [s]
  double theta1 = 1;      ///< stress weight in the theta-method, in [0.5, 1] for stability
  double theta2 = 1;      ///< velocity weight, in [0.5, 1]
  bool inertia = true;    ///< false: static step (no r, no velocity), theta1 = theta2 = 1 implied
  bool elastic = true;    ///< false: rigid-plastic (no compliance term), as in limit analysis
  /// Configuration of the step (IncrementalSolver::step; build_step_problem uses the geometry
  /// it is given).
  StepGeometry geometry = StepGeometry::Start;
  /// Midpoint only: the most solves on the midpoint after the predictor, 1..50.
  int corrector_passes = 1;
  /// Midpoint only: the passes stop once the largest change of du between two passes is at
  /// most this fraction of du's largest entry; 0: always run all corrector_passes. The passes
  /// solve a fixed point (du places the midpoint and turns sigma_n); a pass short of it leaves
  /// each step the change of the internal forces with the geometry one pass late, an explicit
  /// initial-stress (geometric) stiffness whose gain does not shrink with the step: a bar
  /// pulled by a follower traction to 15% strain inverts an element after 100 one-pass steps
  /// (tests/fem/step.test.cpp). Converged passes are the implicit midpoint rule.
  double corrector_tolerance = 1e-4;
  /// Midpoint only: Anderson acceleration of the passes over the last m of them (0: plain
  /// passes, each guess the previous output), 0..10. Plain passes stall or alternate between
  /// two iterates when the stress that turns is large (a slender beam bent to a circle, a
  /// stretched bar); remembering 2-3 passes makes them converge in a few.
  int corrector_acceleration = 3;

  /// Throws Error naming the first field outside its allowed range.
  void validate() const {
    if (!(dt > 0) || !std::isfinite(dt)) detail::throw_invalid("StepSettings.dt", dt, "> 0 [s]");
    if (!(theta1 > 0 && theta1 <= 1))
      detail::throw_invalid("StepSettings.theta1", theta1, "in (0, 1]; >= 0.5 for stability");
    if (!(theta2 > 0 && theta2 <= 1))
      detail::throw_invalid("StepSettings.theta2", theta2, "in (0, 1]; >= 0.5 for stability");
    if (corrector_passes < 1 || corrector_passes > 50)
      detail::throw_invalid("StepSettings.corrector_passes", corrector_passes, "1..50");
    if (!(corrector_tolerance >= 0 && corrector_tolerance < 1))
      detail::throw_invalid("StepSettings.corrector_tolerance", corrector_tolerance, "in [0, 1)");
    if (corrector_acceleration < 0 || corrector_acceleration > 10)
      detail::throw_invalid("StepSettings.corrector_acceleration", corrector_acceleration, "0..10");
  }
};

/// The state a step starts from: stresses at the stress nodes of every element (discontinuous,
/// node-major Voigt, 6 * stress_nodes per element) [Pa] and nodal velocities (num_dofs) [m/s].
template <class Order>
struct StepState {
  /// One element's stresses: 6 per stress node, node-major Voigt [Pa].
  using ElementStress = Eigen::Matrix<double, Order::stress_dofs, 1>;
  std::vector<ElementStress> stress;  ///< per element
  Vector velocity;                    ///< per dof [m/s]

  /// At rest and stress-free, for `elements` elements and `dofs` dofs.
  static StepState zero(Index elements, Index dofs) {
    StepState s;
    s.stress.assign(static_cast<std::size_t>(elements), ElementStress::Zero());
    s.velocity = Vector::Zero(dofs);
    return s;
  }
};

/// Where each unknown of the step lives in the conic problem. Per element block e, variables are
/// [sigma_e (stress_dofs) | r_e (inertia_dofs, dynamic only) | xi_e (Yield::extra per stress
/// node)], cone rows are Yield::rows per stress node; the leading rows are equilibrium, one per
/// free dof, whose multipliers are -du. Contact candidates (fem/contact.hpp) follow the element
/// blocks, one block each: `contact`.
struct StepLayout {
  std::vector<Index> dof_row;  ///< equilibrium row of each dof, -1 for prescribed dofs
  /// Per element block: stress variables, inertia variables (0 in a static step), the yield
  /// cone's extra variables per stress node, and cone rows per stress node.
  /// @{
  Index stress_dofs = 0, inertia_dofs = 0, extra_per_node = 0, rows_per_node = 0;
  /// @}
  Index block_variables = 0;   ///< variables of one element block (all of the above)
  Index equilibrium_rows = 0;  ///< leading rows of the problem: one per free dof
  bool inertia = false;        ///< whether the step is dynamic (r_e in the blocks)
  ContactLayout contact;  ///< the contact candidates' variables and rows (none by default)
};

/// The step's conic problem and its layout.
struct StepProblem {
  ConicProblem problem;  ///< minimise 1/2 x'Px + q'x s.t. Ax + s = b, s in K
  StepLayout layout;     ///< where each unknown lives in it
};

/// Builds the step problem (35) as a minimisation:
///
///   min  sum_e 1/2 (sigma_e - sigma_n,e)' C_e (sigma_e - sigma_n,e) + (dt^2/2) r_e' D_e r_e
///          - (B_p du_p)' sigma - (A_p du_p)' r + extra costs
///   s.t. sum_e L_e' (B_e' sigma_e + A_e' r_e) = f~     (free dofs; multiplier -du)
///        H sigma_e(v) + H_x xi_e(v) + d in K           (every stress node v: the yield cone)
///
/// with D_e = M_e / rho~, rho~ = rho/(theta1 theta2), f~ from (31):
///   f~ = f_ext/theta1 + M_rho~ v_n/dt - (1 - theta1)/theta1 B' sigma_n,
/// f_ext the external nodal forces (body forces and tractions) [N]. Prescribed increments du_p
/// enter through the linear terms (their virtual work). The compliance is the material's unless
/// `settings.elastic` is false. The constant 1/2 sigma_n'C sigma_n is kept in objective_constant
/// so the objective is the step's complementary energy.
///
/// Rigid-wall contact candidates are added to the result by append_contact_blocks
/// (fem/contact_blocks.hpp), one block each after the element blocks.
template <class Order, class Yield>
StepProblem build_step_problem(const FeSpace<Order>& space, const Yield& material, double density,
                               const StepState<Order>& state, const DirichletConditions& bc,
                               const Vector& external_forces, const StepSettings& settings) {
  settings.validate();
  constexpr int SD = Order::stress_dofs, UD = Order::displacement_dofs, SN = Order::stress_nodes;
  constexpr int NR = Yield::rows, NX = Yield::extra;
  const Index ne = space.num_elements(), nd = space.num_dofs();
  if (bc.num_dofs() != nd)
    throw Error(detail::concat("DirichletConditions cover ", bc.num_dofs(),
                               " dofs: the space has ", nd));
  if (external_forces.size() != nd || !external_forces.allFinite())
    throw Error(detail::concat("external_forces has ", external_forces.size(),
                               " entries (or a non-finite one): it needs ", nd, " finite values"));
  if (static_cast<Index>(state.stress.size()) != ne)
    throw Error(detail::concat("StepState.stress has ", state.stress.size(), " elements: the space has ", ne));
  const bool inertia = settings.inertia;
  if (inertia && !(density > 0 && std::isfinite(density)))
    detail::throw_invalid("density", density, "finite and > 0 [kg/m^3] for a dynamic step");
  if (inertia && state.velocity.size() != nd)
    throw Error(detail::concat("StepState.velocity has ", state.velocity.size(),
                               " entries: it needs ", nd));
  const double theta1 = inertia ? settings.theta1 : 1.0;
  const double theta2 = inertia ? settings.theta2 : 1.0;
  const double dt = settings.dt;
  const double rho_tilde = inertia ? density / (theta1 * theta2) : 0;

  StepProblem out;
  StepLayout& L = out.layout;
  L.inertia = inertia;
  L.stress_dofs = SD;
  L.inertia_dofs = inertia ? UD : 0;
  L.extra_per_node = NX;
  L.rows_per_node = NR;
  L.block_variables = SD + L.inertia_dofs + SN * NX;
  L.dof_row.assign(static_cast<std::size_t>(nd), -1);
  Index rows = 0;
  for (Index d = 0; d < nd; ++d)
    if (!bc.fixed[static_cast<std::size_t>(d)]) L.dof_row[static_cast<std::size_t>(d)] = rows++;
  L.equilibrium_rows = rows;

  ConicProblem& p = out.problem;
  const Index nv = ne * L.block_variables;
  const Index nrows = rows + ne * SN * NR;
  p.q = Vector::Zero(nv);
  p.b = Vector::Zero(nrows);
  p.cones.clear();
  p.cones.push_back(zero_cone(rows));
  const auto layout = Yield::cone_layout();
  for (Index e = 0; e < ne * SN; ++e)
    for (const ConeSpec& c : layout) p.cones.push_back(c);
  if (rows == 0) p.cones.erase(p.cones.begin());

  // Right-hand side f~ on the free dofs: external forces and the theta-terms.
  Vector rhs = external_forces / theta1;
  std::vector<Triplet> a_trip, p_trip;
  a_trip.reserve(static_cast<std::size_t>(ne) * (SD + L.inertia_dofs) * UD / 2 +
                 static_cast<std::size_t>(ne * SN * NR * (6 + NX)));
  p_trip.reserve(static_cast<std::size_t>(ne) * (SD * SD + L.inertia_dofs * L.inertia_dofs) / 2);
  const Eigen::Matrix<double, 6, 6> compliance =
      settings.elastic ? Eigen::Matrix<double, 6, 6>(material.compliance())
                       : Eigen::Matrix<double, 6, 6>::Zero();
  double constant = 0;

  Eigen::Matrix<double, NR, 6> Hs;
  Eigen::Matrix<double, NR, NX> Hx;
  Eigen::Matrix<double, NR, 1> dv;
  Eigen::Matrix<double, NX, NX> Px;
  Eigen::Matrix<double, NX, 1> qx;

  for (Index e = 0; e < ne; ++e) {
    // B_e, C_e, M_e on the element's map (straight or curved: FeSpace::element_map).
    const ElementMatrices<Order> em = space.with_geometry(e, [&](const auto& g) {
      return element_matrices_on<Order>(g, compliance, settings.elastic, inertia);
    });
    const auto& nodes = space.elements[static_cast<std::size_t>(e)];
    const Index v0 = e * L.block_variables;
    const Index sigma0 = v0, r0 = v0 + SD, xi0 = v0 + SD + L.inertia_dofs;
    const auto& Be = em.coupling;  // SD x UD
    const auto& sn = state.stress[static_cast<std::size_t>(e)];
    if (!sn.allFinite())
      throw Error(detail::concat("StepState.stress of element ", e, " is not finite"));

    // Compliance term.
    if (settings.elastic) {
      const auto& Ce = em.compliance;
      const Eigen::Matrix<double, SD, 1> Csn = Ce * sn;
      p.q.segment<SD>(sigma0) -= Csn;
      constant += 0.5 * sn.dot(Csn);
      for (int j = 0; j < SD; ++j)
        for (int i = 0; i <= j; ++i)
          if (Ce(i, j) != 0) p_trip.emplace_back(sigma0 + i, sigma0 + j, Ce(i, j));
    }
    // Equilibrium columns of sigma_e: B_e' (UD x SD); prescribed dofs go to the objective.
    Eigen::Matrix<double, UD, 1> du_p;
    for (int a = 0; a < UD; ++a)
      du_p[a] = bc.increment[3 * nodes[a / 3] + a % 3] *
                (bc.fixed[static_cast<std::size_t>(3 * nodes[a / 3] + a % 3)] ? 1.0 : 0.0);
    for (int a = 0; a < UD; ++a) {
      const Index row = L.dof_row[static_cast<std::size_t>(3 * nodes[a / 3] + a % 3)];
      if (row < 0) continue;
      for (int i = 0; i < SD; ++i)
        if (Be(i, a) != 0) a_trip.emplace_back(row, sigma0 + i, Be(i, a));
    }
    p.q.segment<SD>(sigma0) -= Be * du_p;
    if (theta1 != 1) {
      const Eigen::Matrix<double, UD, 1> Bsn = Be.transpose() * sn;
      for (int a = 0; a < UD; ++a)
        rhs[3 * nodes[a / 3] + a % 3] -= (1 - theta1) / theta1 * Bsn[a];
    }
    // Inertia: r_e (discontinuous, N_u interpolation), A_e = M_e, D_e = M_e / rho~.
    if (inertia) {
      const auto Me = expand_to_vector<Order::displacement_nodes>(em.mass);
      const double dscale = dt * dt / rho_tilde;
      for (int j = 0; j < UD; ++j)
        for (int i = 0; i <= j; ++i)
          if (Me(i, j) != 0) p_trip.emplace_back(r0 + i, r0 + j, dscale * Me(i, j));
      for (int a = 0; a < UD; ++a) {
        const Index row = L.dof_row[static_cast<std::size_t>(3 * nodes[a / 3] + a % 3)];
        if (row < 0) continue;
        for (int i = 0; i < UD; ++i)
          if (Me(i, a) != 0) a_trip.emplace_back(row, r0 + i, Me(i, a));
      }
      p.q.segment<UD>(r0) -= Me * du_p;
      Eigen::Matrix<double, UD, 1> ve;
      for (int a = 0; a < UD; ++a) ve[a] = state.velocity[3 * nodes[a / 3] + a % 3];
      const Eigen::Matrix<double, UD, 1> mv = (rho_tilde / dt) * (Me * ve);
      for (int a = 0; a < UD; ++a) rhs[3 * nodes[a / 3] + a % 3] += mv[a];
    }
    // Yield cones at the stress nodes: s = Hs sigma_v + Hx xi_v + d in K.
    if constexpr (NR > 0) {
      NodeContext ctx;
      ctx.weight = em.volume / SN;
      ctx.dt = dt;
      for (int v = 0; v < SN; ++v) {
        ctx.sigma_previous = sn.template segment<6>(6 * v);
        material.node_map(ctx, Hs, Hx, dv);
        const Index row0 = rows + (e * SN + v) * NR;
        for (int r = 0; r < NR; ++r) {
          p.b[row0 + r] = dv[r];
          for (int c = 0; c < 6; ++c)
            if (Hs(r, c) != 0) a_trip.emplace_back(row0 + r, sigma0 + 6 * v + c, -Hs(r, c));
          for (int c = 0; c < NX; ++c)
            if (Hx(r, c) != 0) a_trip.emplace_back(row0 + r, xi0 + NX * v + c, -Hx(r, c));
        }
        if constexpr (NX > 0) {
          material.extra_cost(ctx, Px, qx);
          p.q.segment<NX>(xi0 + NX * v) += qx;
          for (int j = 0; j < NX; ++j)
            for (int i = 0; i <= j; ++i)
              if (Px(i, j) != 0) p_trip.emplace_back(xi0 + NX * v + i, xi0 + NX * v + j, Px(i, j));
        }
      }
    }
  }
  for (Index d = 0; d < nd; ++d) {
    const Index row = L.dof_row[static_cast<std::size_t>(d)];
    if (row >= 0) p.b[row] = rhs[d];
  }
  p.A.resize(nrows, nv);
  p.A.setFromTriplets(a_trip.begin(), a_trip.end());
  p.A.makeCompressed();
  p.P.resize(nv, nv);
  p.P.setFromTriplets(p_trip.begin(), p_trip.end());
  p.P.makeCompressed();
  p.objective_constant = constant;
  p.blocks.global_rows = rows;
  p.blocks.variable_offsets.resize(static_cast<std::size_t>(ne + 1));
  p.blocks.row_offsets.resize(static_cast<std::size_t>(ne + 1));
  for (Index e = 0; e <= ne; ++e) {
    p.blocks.variable_offsets[static_cast<std::size_t>(e)] = e * L.block_variables;
    p.blocks.row_offsets[static_cast<std::size_t>(e)] = rows + e * SN * NR;
  }
  return out;
}

/// The displacement increment of every dof from the step's solution: -z on free dofs, the
/// prescribed increment on the others [m].
inline Vector step_displacement(const StepLayout& layout, const DirichletConditions& bc,
                                const Vector& z) {
  const Index nd = static_cast<Index>(layout.dof_row.size());
  Vector du(nd);
  for (Index d = 0; d < nd; ++d) {
    const Index row = layout.dof_row[static_cast<std::size_t>(d)];
    du[d] = row >= 0 ? -z[row] : bc.increment[d];
  }
  return du;
}

}  // namespace coneflow
