// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Dirichlet conditions per dof: fixed, rollers on axis-aligned planes, prescribed increments.

#include <array>
#include <cmath>
#include <vector>

#include "coneflow/core/error.hpp"
#include "coneflow/core/types.hpp"
#include "coneflow/fem/fe_space.hpp"

namespace coneflow {

/// Which dofs (3 node + component) are prescribed and by how much they move in the coming step.
/// Prescribed dofs carry no equilibrium row; their increment enters the step's objective.
struct DirichletConditions {
  std::vector<char> fixed;  ///< 1 if prescribed
  Vector increment;         ///< prescribed displacement increment of the coming step [m]

  DirichletConditions() = default;
  /// `dofs` dofs, none prescribed.
  explicit DirichletConditions(Index dofs)
      : fixed(static_cast<std::size_t>(dofs), 0), increment(Vector::Zero(dofs)) {}

  Index num_dofs() const { return static_cast<Index>(fixed.size()); }  ///< all dofs
  /// Prescribed dofs.
  Index num_fixed() const {
    Index n = 0;
    for (char f : fixed) n += f;
    return n;
  }

  /// Prescribes dof 3 node + component with the given increment per step [m].
  void fix(Index node, int component, double step_increment = 0) {
    if (component < 0 || component > 2) detail::throw_invalid("component", component, "0, 1 or 2");
    // The node is checked before 3 node + component is formed: a huge node number overflowed it.
    if (node < 0 || node >= num_dofs() / 3)
      detail::throw_invalid("node", node, detail::concat("0..", num_dofs() / 3 - 1));
    const Index dof = 3 * node + component;
    if (!std::isfinite(step_increment))
      detail::throw_invalid("prescribed increment", step_increment, "finite [m]");
    fixed[static_cast<std::size_t>(dof)] = 1;
    increment[dof] = step_increment;
  }
};

/// Prescribes the given components of every node for which `where(x)` is true; returns how many
/// nodes matched. `increment` is the per-step displacement of those components [m].
template <class Order, class Predicate>
Index fix_nodes(DirichletConditions& bc, const FeSpace<Order>& space, Predicate where,
                std::array<bool, 3> components = {true, true, true},
                const Eigen::Vector3d& increment = Eigen::Vector3d::Zero()) {
  Index matched = 0;
  for (Index a = 0; a < space.num_nodes(); ++a) {
    const Eigen::Vector3d x = space.nodes.row(a).transpose();
    if (!where(x)) continue;
    ++matched;
    for (int k = 0; k < 3; ++k)
      if (components[static_cast<std::size_t>(k)]) bc.fix(a, k, increment[k]);
  }
  return matched;
}

/// Roller on the plane x_axis = value: fixes the normal component `axis` of the nodes within
/// `tolerance` of the plane. Throws Error if no node lies on it (a misplaced plane).
template <class Order>
Index add_roller(DirichletConditions& bc, const FeSpace<Order>& space, int axis, double value,
                 double tolerance = 1e-9) {
  if (axis < 0 || axis > 2) detail::throw_invalid("roller axis", axis, "0 (x), 1 (y) or 2 (z)");
  std::array<bool, 3> comp{false, false, false};
  comp[static_cast<std::size_t>(axis)] = true;
  const Index n = fix_nodes(
      bc, space, [&](const Eigen::Vector3d& x) { return std::abs(x[axis] - value) <= tolerance; },
      comp);
  if (n == 0)
    throw Error(detail::concat("roller plane x_", axis, " = ", value,
                               " contains no node (tolerance ", tolerance, ")"));
  return n;
}

/// Clamp on the plane x_axis = value: all three components of the nodes on it are fixed.
template <class Order>
Index add_clamp(DirichletConditions& bc, const FeSpace<Order>& space, int axis, double value,
                double tolerance = 1e-9) {
  if (axis < 0 || axis > 2) detail::throw_invalid("clamp axis", axis, "0 (x), 1 (y) or 2 (z)");
  const Index n = fix_nodes(bc, space, [&](const Eigen::Vector3d& x) {
    return std::abs(x[axis] - value) <= tolerance;
  });
  if (n == 0)
    throw Error(detail::concat("clamp plane x_", axis, " = ", value,
                               " contains no node (tolerance ", tolerance, ")"));
  return n;
}

}  // namespace coneflow
