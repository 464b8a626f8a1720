// Prandtl's strip footing by limit analysis: a weightless undrained soil (von Mises sqrt(J2) <= c
// and Tresca s_u = c) under a smooth flexible footing of width B in plane strain has
// q_limit / c = N_c = 2 + pi. The model is the one of examples/footing.cpp (half footing by
// symmetry, slab [0, 5B] x [0, 0.1B] x [-3B, 0], v_y = 0 everywhere, clamped bottom, rollers on
// x = 0 and x = 5B, mesh graded towards the footing edge), on its coarsest graded mesh.
#include <doctest/doctest.h>

#include <cmath>

#include "coneflow/analysis/limit_analysis.hpp"
#include "coneflow/fem/dirichlet.hpp"
#include "coneflow/fem/loads.hpp"
#include "coneflow/material/tresca.hpp"
#include "coneflow/material/von_mises.hpp"
#include "coneflow/mesh/box.hpp"
#include "support/math_constants.hpp"

using namespace coneflow;

namespace {

using coneflow_test::kPi;

// m cells under the half footing, 3m beside it, 2m in depth; power-2 grading towards x = B/2
// and the top (B = 1): equal cells of size 1/(2 m^2) on both sides of the edge.
FeSpace<P2P1> footing_space(Index m) {
  const Index under = m, beside = 3 * m, depth = 2 * m, nx = under + beside;
  TetraMesh mesh = box_mesh(Eigen::Vector3d::Zero(),
                            Eigen::Vector3d(static_cast<double>(nx), 1.0, static_cast<double>(depth)),
                            nx, 1, depth);
  auto sq = [](double t) { return t * t; };
  for (Index v = 0; v < mesh.num_vertices(); ++v) {
    const double i = std::round(mesh.vertices(v, 0)), k = std::round(mesh.vertices(v, 2));
    mesh.vertices(v, 0) = i <= under ? 0.5 * (1 - sq((under - i) / under))
                                     : 0.5 + 4.5 * sq((i - under) / beside);
    mesh.vertices(v, 1) *= 0.1;
    mesh.vertices(v, 2) = -3.0 * sq((depth - k) / depth);
  }
  return make_fe_space<P2P1>(mesh);
}

template <class Yield>
LimitAnalysisResult<P2P1> smooth_footing(const Yield& material, double c, Index m) {
  const FeSpace<P2P1> space = footing_space(m);
  DirichletConditions bc(space.num_dofs());
  add_roller(bc, space, 0, 0.0);
  add_roller(bc, space, 0, 5.0);
  add_clamp(bc, space, 2, -3.0);
  fix_nodes(bc, space, [](const Eigen::Vector3d&) { return true; }, {false, true, false});
  SurfaceLoad footing;
  footing.tag = kBoxZMax;
  footing.traction = [c](const Eigen::Vector3d& x, const Eigen::Vector3d& n) -> Eigen::Vector3d {
    return x[0] <= 0.5 + 1e-9 ? Eigen::Vector3d(-c * n) : Eigen::Vector3d::Zero();
  };
  const Vector reference = assemble_surface_load(space, footing);
  return limit_analysis<P2P1>(space, material, bc, Vector::Zero(space.num_dofs()), reference);
}

}  // namespace

// Measured (docs/examples/footing.md): q/c = 5.1748 (m = 3), 5.1515 (m = 4), 5.1417 (m = 6) for
// von Mises; 5.1763, 5.1528 for Tresca: the error 0.65-0.68% at m = 3 falls about 3x per step.
// The mixed elements satisfy equilibrium only weakly, so the multiplier is not a strict lower
// bound and approaches 2 + pi from above. The 2% tolerance is the target and leaves 3x
// margin over the measured error; the 0.3% lower margin would catch a footing load or support
// that lost capacity (a wrong mechanism drops N_c far more).
TEST_CASE("Strip footing, weightless undrained soil: N_c within 2% of 2 + pi (von Mises, Tresca)") {
  const double c = 10e3, exact = 2 + kPi;
  const auto vm = smooth_footing(VonMises(1e7, 0.3, c), c, 3);
  INFO("von Mises: ", vm.info.brief_report());
  REQUIRE((vm.info.status == Status::Solved || vm.info.status == Status::AlmostSolved));
  CHECK(vm.multiplier == doctest::Approx(exact).epsilon(0.02));
  CHECK(vm.multiplier > exact * (1 - 0.003));

  const auto tr = smooth_footing(Tresca(1e7, 0.3, c), c, 3);
  INFO("Tresca: ", tr.info.brief_report());
  REQUIRE((tr.info.status == Status::Solved || tr.info.status == Status::AlmostSolved));
  CHECK(tr.multiplier == doctest::Approx(exact).epsilon(0.02));
  CHECK(tr.multiplier > exact * (1 - 0.003));
  // The mechanism is normalised to a unit peak (the footing's settlement).
  CHECK(tr.mechanism.cwiseAbs().maxCoeff() == doctest::Approx(1));
}
