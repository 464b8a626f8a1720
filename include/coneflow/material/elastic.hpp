// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Linear elasticity as a (trivial) yield cone: no cone rows, for elastic analyses.

#include <array>
#include <limits>

#include <Eigen/Core>

#include "coneflow/conic/cone.hpp"
#include "coneflow/material/isotropic_compliance.hpp"
#include "coneflow/material/node_context.hpp"

namespace coneflow {

/// Isotropic linear elastic material (E [Pa], nu): rows = extra = 0, so the step builder adds no
/// cone at its stress nodes; only compliance() matters.
class Elastic {
 public:
  static constexpr int rows = 0;   ///< cone rows per stress node (YieldCone)
  static constexpr int extra = 0;  ///< extra variables per stress node (YieldCone)
  static constexpr const char* name = "Elastic";  ///< the model in reports
  /// The cones of one stress node, in row order (YieldCone).
  static constexpr std::array<ConeSpec, 0> cone_layout() { return {}; }

  /// E [Pa] > 0, -1 < nu < 0.5; throws Error otherwise.
  Elastic(double young, double poisson)
      : compliance_(isotropic_compliance(young, poisson)), young_(young), poisson_(poisson) {}

  Eigen::Matrix<double, 6, 6> compliance() const { return compliance_; }  ///< [1/Pa]

  /// The node's cone map s = H_stress sigma + H_extra xi + d (YieldCone).
  void node_map(const NodeContext&, Eigen::Matrix<double, rows, 6>&,
                Eigen::Matrix<double, rows, extra>&, Eigen::Matrix<double, rows, 1>&) const {}
  /// The extra variables' quadratic cost (YieldCone): none here.
  void extra_cost(const NodeContext&, Eigen::Matrix<double, extra, extra>&,
                  Eigen::Matrix<double, extra, 1>&) const {}

  /// No yield surface: -infinity (every stress is admissible).
  double yield_function(const Eigen::Matrix<double, 6, 1>&) const {
    return -std::numeric_limits<double>::infinity();
  }
  /// Always 0: an elastic material is never at yield.
  double utilisation(const Eigen::Matrix<double, 6, 1>&) const { return 0; }

  double young() const { return young_; }      ///< E [Pa]
  double poisson() const { return poisson_; }  ///< nu [-]

 private:
  Eigen::Matrix<double, 6, 6> compliance_;
  double young_, poisson_;
};

}  // namespace coneflow
