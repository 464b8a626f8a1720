// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Limit analysis on the step machinery: rigid-plastic stresses, maximise the multiplier of a
/// load pattern (one bordered global unknown).

#include <cmath>

#include "coneflow/conic/interior_point.hpp"
#include "coneflow/fem/step_problem.hpp"

namespace coneflow {

/// Result of a limit analysis: the collapse multiplier, the mechanism (velocity field of the
/// collapse, num_dofs, normalised to unit maximum component; zero on prescribed dofs), the
/// stresses at collapse (per element, node-major Voigt) and the solver report.
template <class Order>
struct LimitAnalysisResult {
  double multiplier = 0;  ///< the collapse load multiplier lambda
  Vector mechanism;  ///< collapse velocity field, num_dofs, unit maximum component
  std::vector<Eigen::Matrix<double, Order::stress_dofs, 1>> stress;  ///< per element [Pa]
  Info info;  ///< the solver's report
};

/// Lower-bound limit analysis with the mixed elements: find the largest lambda such that a stress
/// field in the yield cones (at every stress node) equilibrates dead_load + lambda * reference_load
/// (nodal forces [N], num_dofs each), with the prescribed dofs of `bc` (their increments ignored).
/// The conic problem is the step problem with C = 0 (rigid-plastic, StepSettings::elastic = false)
/// and no inertia, bordered by the single global unknown lambda:
///   min -lambda  s.t.  B'sigma - lambda f_ref = f_dead,  sigma(v) in K_yield.
/// Its equality duals are the collapse velocities (the mechanism). A status other than Solved /
/// AlmostSolved is reported in `info`: PrimalInfeasible means even lambda alone cannot be carried
/// (the dead load exceeds the capacity), DualInfeasible an unbounded multiplier (a load pattern
/// the supports carry without stressing the material).
template <class Order, class Yield, class Backend = backend::Default>
LimitAnalysisResult<Order> limit_analysis(const FeSpace<Order>& space, const Yield& material,
                                          const DirichletConditions& bc, const Vector& dead_load,
                                          const Vector& reference_load,
                                          const Settings& settings = Settings{}) {
  static_assert(Yield::rows > 0, "limit analysis needs a yield cone (an elastic material has none)");
  if (reference_load.size() != space.num_dofs() || !reference_load.allFinite())
    throw Error(detail::concat("reference_load has ", reference_load.size(),
                               " entries (or a non-finite one): it needs ", space.num_dofs()));
  StepSettings step;
  step.inertia = false;
  step.elastic = false;
  const auto state = StepState<Order>::zero(space.num_elements(), space.num_dofs());
  DirichletConditions fixed = bc;
  fixed.increment.setZero();
  StepProblem sp = build_step_problem(space, material, 0.0, state, fixed, dead_load, step);
  ConicProblem& p = sp.problem;
  const Index n = p.variables();
  // Append lambda as the last variable: column -f_ref on the equilibrium rows, cost -1.
  std::vector<Triplet> t;
  t.reserve(static_cast<std::size_t>(p.A.nonZeros() + space.num_dofs()));
  for (Index j = 0; j < n; ++j)
    for (SparseMatrix::InnerIterator e(p.A, j); e; ++e) t.emplace_back(e.row(), j, e.value());
  double ref_norm = 0;
  for (Index d = 0; d < space.num_dofs(); ++d) {
    const Index row = sp.layout.dof_row[static_cast<std::size_t>(d)];
    if (row >= 0 && reference_load[d] != 0) {
      t.emplace_back(row, n, -reference_load[d]);
      ref_norm = std::max(ref_norm, std::abs(reference_load[d]));
    }
  }
  if (ref_norm == 0)
    throw Error("reference_load is zero on every free dof: there is no load pattern to scale");
  SparseMatrix A(p.rows(), n + 1);
  A.setFromTriplets(t.begin(), t.end());
  p.A = std::move(A);
  p.P.conservativeResize(n + 1, n + 1);
  p.q.conservativeResize(n + 1);
  p.q[n] = -1;
  p.blocks.global_variables = 1;

  InteriorPointSolver<Backend> solver(p, settings);
  const Solution sol = solver.solve();
  LimitAnalysisResult<Order> result;
  result.info = sol.info;
  if (sol.info.status != Status::Solved && sol.info.status != Status::AlmostSolved) return result;
  result.multiplier = sol.x[n];
  result.mechanism = step_displacement(sp.layout, fixed, sol.z);
  const double peak = result.mechanism.cwiseAbs().maxCoeff();
  if (peak > 0) result.mechanism /= peak;
  result.stress.resize(static_cast<std::size_t>(space.num_elements()));
  for (Index e = 0; e < space.num_elements(); ++e)
    result.stress[static_cast<std::size_t>(e)] =
        sol.x.template segment<Order::stress_dofs>(e * sp.layout.block_variables);
  return result;
}

}  // namespace coneflow
