// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Unilateral contact of displacement nodes with rigid planes in the step problem: the contact
/// candidates a step receives (NodeContact), where their variables and cone rows sit in the
/// conic problem (ContactLayout), the forces read back from the solution, and the nodes a
/// no-slip wall holds (HeldNode, as Dirichlet conditions).
///
/// How a wall enters the step. The step problem minimises the complementary energy over the
/// stresses; its equilibrium rows' multipliers are -du. A candidate node a with the wall's unit
/// normal n (pointing from the wall into the body) and gap g_a = n.(x_a - p0) >= 0 at the start
/// of the step gets one variable, the contact pressure p_a >= 0 (a one-row nonnegative cone),
/// its force on the body p_a n in the node's equilibrium rows and the cost g_a p_a:
///
///     B'sigma + A'r - n p_a = f~     (the node's rows)
///
/// Stationarity in p_a reads g_a + n.du_a = z_a, z_a the multiplier of the cone row: z_a is the
/// gap at the end of the step, z_a >= 0 and p_a z_a = 0. Non-penetration and no adhesion hold
/// exactly, without penalty or regularisation; tangential motion is free (frictionless). Each
/// candidate is its own block of the BlockStructure (one variable, one cone row, Q = P + w^-2 =
/// w^-2 > 0), appended after the element blocks, so the condensed Newton-system path applies
/// unchanged.
///
/// No-slip walls. A node in contact with a no-slip wall (gap within a contact tolerance) is
/// held: its three displacement components are prescribed (du = 0 for a wall at rest, a
/// HeldNode turned into Dirichlet conditions by hold_nodes), and the wall's force on it is the
/// support reaction, internal minus external forces at its dofs (support_forces.hpp). No slip
/// and no penetration are then exact. Lift-off: a reaction that pulls the node towards the wall
/// would be adhesion; IncrementalSolver releases such a node within the step (it becomes a
/// unilateral candidate) and solves the step again. Nodes approaching a no-slip wall are
/// unilateral candidates within the step they arrive in and are held from the next step on.
/// Why not the convex law with a free tangential force (|t| unbounded, the mu -> infinity
/// Coulomb cone): a free variable without a cone or a quadratic cost makes the contact block's
/// Q singular, which the condensed path cannot factor; the held set keeps every block SPD.

#include <cmath>
#include <vector>

#include <Eigen/Core>

#include "coneflow/core/error.hpp"
#include "coneflow/core/types.hpp"
#include "coneflow/fem/dirichlet.hpp"

namespace coneflow {

/// What a wall does to a node in contact with it.
///
/// `Frictionless`: unilateral normal contact, tangential motion free.
/// `NoSlip`: a node in contact is held (no slip, no penetration). In the step problem a
/// NodeContact of this kind is a node approaching the wall: within the step it is unilateral and
/// frictionless like a Frictionless one (it reaches the wall during the step), and it is held
/// from the next step on, by a HeldNode (Dirichlet du = 0 on its three components), or a held
/// node released because its wall pulled it.
///
/// Coulomb friction |t| <= mu p comes later as a third kind: its block is [p, t1, t2] with the
/// second-order cone (mu p, t) and the two tangential force components in the equilibrium rows.
/// ContactLayout already gives each contact its own variable and row offsets for that.
enum class ContactKind { Frictionless, NoSlip };

/// One contact candidate of a step: displacement node `node`, the wall's unit normal `normal`
/// (from the wall into the body), the gap `gap` = normal.(x_node - wall point) at the start of
/// the step [m] and the index `wall` of the wall it belongs to (for the per-wall force sums).
///
/// A gap slightly below zero (a node that crossed within round-off or a tolerance) is allowed:
/// the step then moves the node back onto the wall (end gap >= 0). A moving wall (later) enters
/// as a change of this number: its normal advance in the step is subtracted from the gap.
struct NodeContact {
  Index node = 0;                                     ///< displacement node
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();  ///< wall's unit normal, into the body
  double gap = 0;                                     ///< at the start of the step [m]
  ContactKind kind = ContactKind::Frictionless;       ///< what the wall does to the node
  Index wall = 0;                                     ///< index of the wall it belongs to
};

/// A node held by a no-slip wall during the coming step: all three displacement components
/// prescribed to zero (the wall's increment once walls move), the wall's force on it being the
/// support reaction. `normal` is the wall's unit normal (from the wall into the body), used to
/// tell a pressing reaction from a pulling one (IncrementalSolver::set_release_pulling); `gap`
/// its gap [m] (within the contact tolerance of zero), kept for the node's release into a
/// NoSlip candidate.
struct HeldNode {
  Index node = 0;                                     ///< displacement node
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();  ///< wall's unit normal, into the body
  Index wall = 0;                                     ///< index of the wall holding it
  double gap = 0;                                     ///< its gap [m], within the tolerance of 0
};

/// Where the contact candidates sit in the step's conic problem. Contact c owns the variables
/// [variable[c], variable[c] + variables(c)) and the cone rows [row[c], row[c] + rows(c)): for
/// the kinds of now one variable (p) and one nonnegative row each. A candidate whose node has
/// every component of the normal on Dirichlet-fixed dofs has no equilibrium entry and is
/// skipped (variable = row = -1): the supports carry its wall's force.
struct ContactLayout {
  Index first_variable = 0;       ///< first contact variable (after the element blocks)
  Index first_row = 0;            ///< first contact cone row (after the element cone rows)
  std::vector<Index> variable;    ///< per candidate: its first variable, -1 if skipped
  std::vector<Index> row;         ///< per candidate: its first cone row, -1 if skipped
  /// Per candidate: the direction of p in the node's equilibrium rows, the normal with its
  /// components on fixed dofs removed (on those the support reaction takes the force).
  std::vector<Eigen::Vector3d> direction;
  /// The step's theta1: the force of p on the body over the step is theta1 p direction.
  double theta1 = 1;

  /// Candidates, skipped ones included.
  Index num_contacts() const { return static_cast<Index>(variable.size()); }
  /// Variables of the candidates that are not skipped.
  Index num_variables() const {
    Index n = 0;
    for (Index v : variable) n += v >= 0 ? 1 : 0;
    return n;
  }
};

/// Checks a candidate list against a space of `num_nodes` displacement nodes: node in range,
/// finite gap, finite unit normal (|n| = 1 to 1e-9), wall >= 0. Throws Error naming the entry.
inline void validate_contacts(const std::vector<NodeContact>& contacts, Index num_nodes) {
  for (std::size_t c = 0; c < contacts.size(); ++c) {
    const NodeContact& k = contacts[c];
    const std::string at = detail::concat("NodeContact[", c, "]");
    if (k.node < 0 || k.node >= num_nodes)
      detail::throw_invalid(at + ".node", k.node, detail::concat("0..", num_nodes - 1));
    if (!std::isfinite(k.gap)) detail::throw_invalid(at + ".gap", k.gap, "finite [m]");
    if (!k.normal.allFinite() || !(std::abs(k.normal.norm() - 1) <= 1e-9))
      detail::throw_invalid(at + ".normal norm", k.normal.norm(), "1 (a finite unit vector)");
    if (k.wall < 0) detail::throw_invalid(at + ".wall", k.wall, ">= 0");
  }
}

/// Checks a held-node list like validate_contacts (node in range, unit normal, wall >= 0).
inline void validate_held_nodes(const std::vector<HeldNode>& held, Index num_nodes) {
  for (std::size_t c = 0; c < held.size(); ++c) {
    const HeldNode& k = held[c];
    const std::string at = detail::concat("HeldNode[", c, "]");
    if (k.node < 0 || k.node >= num_nodes)
      detail::throw_invalid(at + ".node", k.node, detail::concat("0..", num_nodes - 1));
    if (!k.normal.allFinite() || !(std::abs(k.normal.norm() - 1) <= 1e-9))
      detail::throw_invalid(at + ".normal norm", k.normal.norm(), "1 (a finite unit vector)");
    if (k.wall < 0) detail::throw_invalid(at + ".wall", k.wall, ">= 0");
    if (!std::isfinite(k.gap)) detail::throw_invalid(at + ".gap", k.gap, "finite [m]");
  }
}

/// Prescribes du = 0 on the three components of every held node (a no-slip wall at rest).
inline void hold_nodes(DirichletConditions& bc, const std::vector<HeldNode>& held) {
  validate_held_nodes(held, bc.num_dofs() / 3);
  for (const HeldNode& h : held)
    for (int k = 0; k < 3; ++k) bc.fix(h.node, k, 0.0);
}

/// The force each candidate's wall takes from the body over the solved step, -theta1 p
/// direction [N] (one 3-vector per candidate, zero for skipped ones and for p = 0), from the
/// solution's x.
///
/// Why theta1: the equilibrium rows are the theta-method's balance divided by theta1 (f~ holds
/// f_ext / theta1), so p n stands for a force / theta1. Summing the rows over a body gives
/// rho M (v_{n+1} - v_n) / dt = f_ext + theta1 p n: theta1 p n is the step's mean contact force
/// (its impulse over dt) for every theta1; for theta1 = 1 it is p n itself.
inline std::vector<Eigen::Vector3d> contact_forces(const ContactLayout& layout, const Vector& x) {
  std::vector<Eigen::Vector3d> out(static_cast<std::size_t>(layout.num_contacts()),
                                   Eigen::Vector3d::Zero());
  for (Index c = 0; c < layout.num_contacts(); ++c) {
    const Index v = layout.variable[static_cast<std::size_t>(c)];
    if (v < 0) continue;
    if (v >= x.size())
      throw Error(detail::concat("contact_forces: the solution has ", x.size(),
                                 " variables, contact ", c, " is variable ", v));
    out[static_cast<std::size_t>(c)] =
        -layout.theta1 * x[v] * layout.direction[static_cast<std::size_t>(c)];
  }
  return out;
}

/// Sums per-candidate forces (forces[c] belongs to wall walls_of[c]) into one 3-vector per wall
/// index 0..num_walls-1 [N]; num_walls is raised to cover the largest index seen.
inline std::vector<Eigen::Vector3d> sum_per_wall(const std::vector<Eigen::Vector3d>& forces,
                                                 const std::vector<Index>& walls_of,
                                                 Index num_walls = 0) {
  if (forces.size() != walls_of.size())
    throw Error(detail::concat("sum_per_wall: ", forces.size(), " forces for ", walls_of.size(),
                               " wall indices"));
  for (Index w : walls_of) num_walls = std::max(num_walls, w + 1);
  std::vector<Eigen::Vector3d> out(static_cast<std::size_t>(num_walls), Eigen::Vector3d::Zero());
  for (std::size_t c = 0; c < forces.size(); ++c) {
    if (walls_of[c] < 0) detail::throw_invalid("sum_per_wall: wall index", walls_of[c], ">= 0");
    out[static_cast<std::size_t>(walls_of[c])] += forces[c];
  }
  return out;
}

}  // namespace coneflow
