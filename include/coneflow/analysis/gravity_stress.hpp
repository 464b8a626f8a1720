// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// The in-situ stress of a body under its own weight: one static elastoplastic step under
/// gravity on the body's mesh, the start of a dynamic (PFEM) run from equilibrium.

#include <vector>

#include <Eigen/Core>

#include "coneflow/conic/settings.hpp"
#include "coneflow/core/error.hpp"
#include "coneflow/core/timer.hpp"
#include "coneflow/fem/dirichlet.hpp"
#include "coneflow/fem/fe_space.hpp"
#include "coneflow/fem/incremental_solver.hpp"

namespace coneflow {

/// The outcome of gravity_stress().
template <class Order>
struct GravityStress {
  /// Per element of the space, in its order: Order::stress_dofs values (node-major Voigt xx,
  /// yy, zz, xy, xz, yz, tension positive) [Pa].
  std::vector<Eigen::Matrix<double, Order::stress_dofs, 1>> stress;
  Vector displacement;        ///< the static step's displacement, per dof [m]
  Status status = Status::Unsolved;  ///< the conic solve's status
  int iterations = 0;         ///< interior-point iterations
  double seconds = 0;         ///< wall time [s]
};

/// The stress that carries the body force `body_force` [N/m^3] (e.g. (0, 0, -rho g)) on `space`
/// with the supports `bc` (their increments ignored: the supports are fixed): one static step of
/// the elastoplastic problem of `material` (IncrementalSolver, inertia off, elasticity on) from a
/// stress-free body, so the field is in discrete equilibrium with gravity on this mesh (the
/// equilibrium rows of the step problem hold to the solver's tolerance) and, where the material
/// stays elastic, the linear-elastic geostatic state. The space is not moved (the step's
/// displacement is returned apart). Throws Error when the step is not solved (Solved or
/// AlmostSolved): the body cannot carry its weight with this material.
template <class Order, class Yield, class Backend = backend::Default>
GravityStress<Order> gravity_stress(const FeSpace<Order>& space, const Yield& material,
                                    const DirichletConditions& bc,
                                    const Eigen::Vector3d& body_force, const Settings& ipm = {}) {
  if (!body_force.allFinite())
    throw Error(detail::concat("gravity_stress: body_force = (", body_force.transpose(),
                               ") is invalid: finite [N/m^3]"));
  Timer timer;
  IncrementalSolver<Order, Yield, Backend> solver(space, material);
  solver.dirichlet() = bc;
  solver.dirichlet().increment.setZero();
  // One small-strain step from a stress-free body: nothing to rotate.
  solver.set_objective_stress_update(false);
  solver.set_body_force(body_force);
  StepSettings step;
  step.inertia = false;
  step.elastic = true;
  const StepReport report = solver.step(step, 1.0, ipm);
  if (!report.advanced)
    throw Error(detail::concat("gravity_stress: the static gravity step ended ",
                               to_string(report.info.status), " after ", report.info.iterations,
                               " iterations: the body cannot carry its weight with this material"));
  GravityStress<Order> out;
  out.stress = solver.state().stress;
  out.displacement = solver.displacement();
  out.status = report.info.status;
  out.iterations = report.info.iterations;
  out.seconds = timer.seconds();
  return out;
}

}  // namespace coneflow
