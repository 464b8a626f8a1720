#pragma once
/// @file
/// The static compression step of a unit cube, shared by tests whose exact answer is homogeneous
/// uniaxial (or oedometric) strain. Test helper, not library.

#include "coneflow/conic/settings.hpp"
#include "coneflow/core/types.hpp"
#include "coneflow/fem/dirichlet.hpp"
#include "coneflow/fem/incremental_solver.hpp"

namespace coneflow::test {

/// One static step (no inertia) of `body`, a mesh of the unit cube [0, 1]^3: rollers on x = 0,
/// y = 0 and z = 0 (u_x, u_y, u_z = 0 there), the top face z = 1 pushed down by `delta` [m], the
/// sides free, or with `confined` also u_x = 0 on x = 1 and u_y = 0 on y = 1 (oedometer). The
/// faces are found on the reference geometry (node position minus displacement), so the helper
/// also serves a body that has already stepped; earlier conditions are replaced. The IPM stops at
/// 1e-10 (gap and residuals) so that the answer is exact to ~1e-9 relative; `max_iterations` as
/// in Settings.
template <class Order, class Yield, class Backend>
StepReport compress_unit_cube(IncrementalSolver<Order, Yield, Backend>& body, double delta,
                              bool confined = false,
                              int max_iterations = Settings().max_iterations) {
  body.dirichlet() = DirichletConditions(body.space().num_dofs());
  const auto& nodes = body.space().nodes;
  for (Index a = 0; a < body.space().num_nodes(); ++a) {
    const Eigen::Vector3d ref =
        nodes.row(a).transpose() - body.displacement().template segment<3>(3 * a);
    if (ref.x() < 1e-9 || (confined && ref.x() > 1 - 1e-9)) body.dirichlet().fix(a, 0, 0);
    if (ref.y() < 1e-9 || (confined && ref.y() > 1 - 1e-9)) body.dirichlet().fix(a, 1, 0);
    if (ref.z() < 1e-9) body.dirichlet().fix(a, 2, 0);
    if (ref.z() > 1 - 1e-9) body.dirichlet().fix(a, 2, -delta);
  }
  StepSettings step;
  step.inertia = false;
  Settings ipm;
  ipm.tol_gap_abs = ipm.tol_gap_rel = 1e-10;
  ipm.tol_feas = 1e-10;
  ipm.max_iterations = max_iterations;
  return body.step(step, 1, ipm);
}

}  // namespace coneflow::test
