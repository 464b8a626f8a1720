// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// What a yield cone may know about the stress node it is applied to.

#include <Eigen/Core>

namespace coneflow {

/// Per-node data the step builder hands to a YieldCone: the state of the last step and the node's
/// share of the element. Stress in Voigt order (xx, yy, zz, xy, xz, yz), tension positive.
struct NodeContext {
  /// Stress at this node at the end of the last step [Pa]; non-associated cones read I1 from it.
  Eigen::Matrix<double, 6, 1> sigma_previous = Eigen::Matrix<double, 6, 1>::Zero();
  double weight = 1;  ///< integration weight of the node [m^3]: element volume / stress nodes
  double dt = 1;      ///< time step [s]
};

}  // namespace coneflow
