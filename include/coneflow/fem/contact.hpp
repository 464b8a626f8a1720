// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Contact of displacement nodes with rigid walls in the step problem: the contact candidates a
/// step receives (NodeContact: unilateral, no-slip approach, Coulomb friction; walls at rest or
/// moving), where their variables and cone rows sit in the conic problem (ContactLayout), the
/// forces read back from the solution, and the nodes a no-slip wall holds (HeldNode, as
/// Dirichlet conditions). The blocks themselves are appended by append_contact_blocks
/// (fem/contact_blocks.hpp).
///
/// How a wall enters the step. The step problem minimises the complementary energy over the
/// stresses; its equilibrium rows' multipliers are -du. A candidate node a with the wall's unit
/// normal n (pointing from the wall into the body), gap g_a = n.(x_a - p0) at the start of the
/// step and the wall's displacement w over the step gets one variable, the contact pressure
/// p_a >= 0 (a one-row nonnegative cone), its force on the body p_a n in the node's equilibrium
/// rows and the cost (g_a - n.w) p_a:
///
///     B'sigma + A'r - n p_a = f~     (the node's rows)
///
/// Stationarity in p_a reads g_a - n.w + n.du_a = z_a, z_a the multiplier of the cone row: z_a
/// is the gap at the end of the step, z_a >= 0 and p_a z_a = 0. Non-penetration and no adhesion
/// hold exactly, without penalty or regularisation; tangential motion is free (frictionless).
/// Each candidate is its own block of the BlockStructure (one variable, one cone row, Q = P +
/// w^-2 = w^-2 > 0), appended after the element blocks, so the condensed Newton-system path
/// applies unchanged.
///
/// Coulomb friction (ContactKind::Coulomb, friction coefficient mu = tan(delta) > 0). The
/// candidate's block is [p, t1, t2]: the force on the body is p n + t1 e1 + t2 e2 (e1, e2 unit
/// tangents of the wall, tangent_basis), and the three cone rows are the second-order cone
///
///     s = (mu p, t1, t2) in SOC3,   i.e. |t| <= mu p (p >= 0 implied).
///
/// With costs q_p = g - n.w + mu s^, q_tk = -e_k.w (s^ >= 0 a slip estimate, below), the
/// stationarity of the Lagrangian in p and t_k gives the cone rows' multipliers z = (z0, z1, z2):
///
///     mu z0 = (g - n.w + n.du) + mu s^ = g_end + mu s^,      z_k = e_k.(du - w) = slip_k,
///
/// i.e. the dual of the friction cone is (end gap / mu + s^, relative tangential slip), and
/// z in SOC3 (the cone is self-dual) reads g_end >= mu (|slip| - s^). Complementarity s'z = 0
/// with s, z in SOC3: either s is inside (|t| < mu p, stick: z = 0, so slip = 0 and g_end =
/// -mu s^), or z = 0 (no force: s = 0, separation g_end = mu(z0 - s^) >= mu(|slip| - s^)), or
/// both on the boundary: slip, |t| = mu p, t = -mu p slip / |slip| (the force opposes the slip,
/// maximal dissipation) and z0 = |slip|, so g_end = mu (|slip| - s^).
/// With s^ = |slip| (and s^ = 0 in stick) every case is Coulomb's law exactly: g_end >= 0,
/// p g_end = 0, |t| <= mu p, stick or slip against the force. Why the estimate: with s^ = 0 the
/// cone alone is the associated law, whose slip lifts the node off the wall by mu |slip| (a
/// dilatant contact: a sliding block would fly off its incline); Coulomb's law is not
/// associated and not convex, so no single conic problem has it as optimality conditions.
/// IncrementalSolver solves the step again with s^ = |slip| of the last solve until the slips
/// change by less than a tolerance (a fixed point of convex problems, contracting like ~mu^2
/// for a rigid block; a few solves per sliding step, one in stick and separation). Q of the
/// block is diag(mu, 1, 1) W^-2 diag(mu, 1, 1), W the cone's scaling: SPD for mu > 0, so the
/// condensed path applies.
///
/// Moving walls. A wall translated by w over the step enters through the costs (g - n.w) and
/// -e_k.w: the end gap and the slip are relative to the wall. Held no-slip nodes move with it
/// (their Dirichlet increment is w: HeldNode::displacement).
///
/// No-slip walls. A node in contact with a no-slip wall (gap within a contact tolerance) is
/// held: its three displacement components are prescribed (du = w, the wall's displacement,
/// zero at rest; a HeldNode turned into Dirichlet conditions by hold_nodes), and the wall's
/// force on it is the support reaction, internal minus external forces at its dofs
/// (support_forces.hpp). No slip and no penetration are then exact. Lift-off: a reaction that
/// pulls the node towards the wall would be adhesion; IncrementalSolver releases such a node
/// within the step (it becomes a unilateral candidate) and solves the step again. Nodes
/// approaching a no-slip wall are unilateral candidates within the step they arrive in and are
/// held from the next step on.
/// Why not the convex law with a free tangential force (|t| unbounded, the mu -> infinity
/// Coulomb cone): a free variable without a cone or a quadratic cost makes the contact block's
/// Q singular, which the condensed path cannot factor; the held set keeps every block SPD.
///
/// P2 nodal contact: the condition is imposed node by node, and the consistent nodal forces of
/// a pressure on a quadratic triangle are zero at its vertices for a uniform pressure and
/// negative at some vertex for a varying one, which a nodal p >= 0 cannot supply: those
/// vertices lift by a fraction of the elastic displacement. Sums over the nodes (the wall's
/// resultant, and |T| = mu N when every loaded node slides the same way) are exact regardless.

#include <cmath>
#include <utility>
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
/// `Coulomb`: unilateral contact with Coulomb friction |t| <= mu p, mu = NodeContact::friction
/// > 0: block [p, t1, t2] with the second-order cone (mu p, t1, t2) (see the file comment).
enum class ContactKind { Frictionless, NoSlip, Coulomb };

/// The readable name of a contact kind ("frictionless", "no-slip", "coulomb").
inline const char* to_string(ContactKind kind) {
  switch (kind) {
    case ContactKind::Frictionless: return "frictionless";
    case ContactKind::NoSlip: return "no-slip";
    case ContactKind::Coulomb: return "coulomb";
  }
  return "?";
}

/// Two unit tangents (e1, e2) of the plane with unit normal n, (e1, e2, n) right-handed. e1 is
/// n x a normalised, a the coordinate axis least aligned with n: a pure function of n, so every
/// node of one wall gets the same basis.
inline std::pair<Eigen::Vector3d, Eigen::Vector3d> tangent_basis(const Eigen::Vector3d& n) {
  Eigen::Index axis = 0;
  n.cwiseAbs().minCoeff(&axis);
  const Eigen::Vector3d e1 = n.cross(Eigen::Vector3d::Unit(axis)).normalized();
  return {e1, n.cross(e1)};
}

/// One contact candidate of a step: displacement node `node`, the wall's unit normal `normal`
/// (from the wall into the body), the gap `gap` = normal.(x_node - wall point) at the start of
/// the step [m] and the index `wall` of the wall it belongs to (for the per-wall force sums).
///
/// A gap slightly below zero (a node that crossed within round-off or a tolerance) is allowed:
/// the step then moves the node back onto the wall (end gap >= 0). A moving wall's translation
/// over the step is `wall_displacement` [m]: its normal advance is subtracted from the gap and
/// the slip is measured relative to it.
struct NodeContact {
  Index node = 0;                                     ///< displacement node
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();  ///< wall's unit normal, into the body
  double gap = 0;                                     ///< at the start of the step [m]
  ContactKind kind = ContactKind::Frictionless;       ///< what the wall does to the node
  Index wall = 0;                                     ///< index of the wall it belongs to
  /// Coulomb only: the friction coefficient mu = tan(delta), > 0 [-].
  double friction = 0;
  /// The wall's displacement over the coming step [m] (zero for a wall at rest).
  Eigen::Vector3d wall_displacement = Eigen::Vector3d::Zero();
  /// Coulomb only: the estimate s^ >= 0 of the node's tangential slip over the step [m] (the
  /// cost term mu s^ of the file comment); IncrementalSolver iterates it to the slip solved.
  double slip = 0;
};

/// A node held by a no-slip wall during the coming step: all three displacement components
/// prescribed to `displacement`, the wall's displacement over the step (zero at rest), the
/// wall's force on it being the support reaction. `normal` is the wall's unit normal (from the wall into the body), used to
/// tell a pressing reaction from a pulling one (IncrementalSolver::set_release_pulling); `gap`
/// its gap [m] (within the contact tolerance of zero), kept for the node's release into a
/// NoSlip candidate.
struct HeldNode {
  Index node = 0;                                     ///< displacement node
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();  ///< wall's unit normal, into the body
  Index wall = 0;                                     ///< index of the wall holding it
  double gap = 0;                                     ///< its gap [m], within the tolerance of 0
  Eigen::Vector3d displacement = Eigen::Vector3d::Zero();  ///< the wall's over the step [m]
};

/// Where the contact candidates sit in the step's conic problem. Contact c owns the variables
/// [variable[c], variable[c] + size[c]) and the cone rows [row[c], row[c] + size[c]): one
/// variable (p) and one nonnegative row for Frictionless and NoSlip, three variables (p, t1,
/// t2) and a 3-row second-order cone for Coulomb. A candidate whose node has every component of
/// the normal on Dirichlet-fixed dofs has no equilibrium entry and is skipped (variable = row =
/// -1, size 0): the supports carry its wall's force.
struct ContactLayout {
  Index first_variable = 0;       ///< first contact variable (after the element blocks)
  Index first_row = 0;            ///< first contact cone row (after the element cone rows)
  std::vector<Index> variable;    ///< per candidate: its first variable, -1 if skipped
  std::vector<Index> row;         ///< per candidate: its first cone row, -1 if skipped
  /// Per candidate: the direction of p in the node's equilibrium rows, the normal with its
  /// components on fixed dofs removed (on those the support reaction takes the force).
  std::vector<Eigen::Vector3d> direction;
  /// Per candidate: its variables (and cone rows): 0 skipped, 1 unilateral, 3 Coulomb.
  std::vector<int> size;
  /// Per Coulomb candidate: the directions of t1 and t2 in the node's equilibrium rows (the wall
  /// tangents with components on fixed dofs removed); zero for the other kinds.
  /// @{
  std::vector<Eigen::Vector3d> tangent1, tangent2;
  /// @}
  /// The step's theta1: the force of p on the body over the step is theta1 p direction.
  double theta1 = 1;

  /// Candidates, skipped ones included.
  Index num_contacts() const { return static_cast<Index>(variable.size()); }
  /// Variables of the candidates that are not skipped.
  Index num_variables() const {
    Index n = 0;
    if (size.empty()) {  // a layout without sizes: one variable per candidate kept
      for (Index v : variable) n += v >= 0 ? 1 : 0;
    } else {
      for (int k : size) n += k;
    }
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
    if (!k.wall_displacement.allFinite())
      throw Error(detail::concat(at, ".wall_displacement = (", k.wall_displacement.transpose(),
                                 ") is invalid: finite [m]"));
    if (k.kind == ContactKind::Coulomb && !(k.friction > 0 && std::isfinite(k.friction)))
      detail::throw_invalid(at + ".friction", k.friction,
                            "finite and > 0 for a Coulomb contact (mu = 0: Frictionless)");
    if (!(k.slip >= 0 && std::isfinite(k.slip)))
      detail::throw_invalid(at + ".slip", k.slip, "finite and >= 0 [m]");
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
    if (!k.displacement.allFinite())
      throw Error(detail::concat(at, ".displacement = (", k.displacement.transpose(),
                                 ") is invalid: finite [m]"));
  }
}

/// Prescribes du = the wall's displacement (HeldNode::displacement, zero at rest) on the three
/// components of every held node.
inline void hold_nodes(DirichletConditions& bc, const std::vector<HeldNode>& held) {
  validate_held_nodes(held, bc.num_dofs() / 3);
  for (const HeldNode& h : held)
    for (int k = 0; k < 3; ++k) bc.fix(h.node, k, h.displacement[k]);
}

/// The force each candidate's wall takes from the body over the solved step, -theta1 (p
/// direction + t1 tangent1 + t2 tangent2) [N] (one 3-vector per candidate, zero for skipped
/// ones and for p = 0), from the solution's x.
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
    const auto k = static_cast<std::size_t>(c);
    const int size = layout.size.empty() ? 1 : layout.size[k];
    if (v + size > x.size())
      throw Error(detail::concat("contact_forces: the solution has ", x.size(),
                                 " variables, contact ", c, " is variables ", v, "..", v + size - 1));
    Eigen::Vector3d f = x[v] * layout.direction[k];
    if (size == 3) f += x[v + 1] * layout.tangent1[k] + x[v + 2] * layout.tangent2[k];
    out[k] = -layout.theta1 * f;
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
