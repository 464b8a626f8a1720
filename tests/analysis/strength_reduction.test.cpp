// Strength reduction: the reduced materials, and the factor of safety of a vertical cut in
// undrained (Tresca) clay against its stability number, by both methods.
#include <doctest/doctest.h>

#include <cmath>

#include "coneflow/analysis/strength_reduction.hpp"
#include "coneflow/fem/dirichlet.hpp"
#include "coneflow/material/drucker_prager.hpp"
#include "coneflow/material/mohr_coulomb.hpp"
#include "coneflow/material/tresca.hpp"
#include "coneflow/mesh/slope.hpp"
#include "support/math_constants.hpp"

using namespace coneflow;

namespace {

using coneflow_test::kPi;

// A plane-strain vertical cut (slope_mesh, gradient 0): H = 10 m, foundation 5 m, 10 m in front,
// 15 m behind, width 1 m; clamped base, rollers on the four lateral planes, v_y = 0 everywhere.
struct CutModel {
  FeSpace<P2P1> space;
  DirichletConditions bc;
};

CutModel vertical_cut_model(Index cells_per_height) {
  SlopeGeometry g;
  g.gradient = 0;
  g.foundation_depth = 5;
  g.toe_extent = 10;
  g.crest_extent = 15;
  const TetraMesh mesh = slope_mesh(g, cells_per_height);
  CutModel m{make_fe_space<P2P1>(mesh), DirichletConditions(0)};
  m.bc = DirichletConditions(m.space.num_dofs());
  add_roller(m.bc, m.space, 0, mesh.vertices.col(0).minCoeff());
  add_roller(m.bc, m.space, 0, mesh.vertices.col(0).maxCoeff());
  add_clamp(m.bc, m.space, 2, -g.foundation_depth);
  fix_nodes(m.bc, m.space, [](const Eigen::Vector3d&) { return true; }, {false, true, false});
  return m;
}

}  // namespace

TEST_CASE("reduce_strength: c / RF and tan phi / RF for every frictional cone") {
  const double phi = 30 * kPi / 180, psi = 10 * kPi / 180, rf = 1.7;
  const DruckerPrager<DruckerPragerFit::Extension> dp(1e8, 0.3, 40e3, phi, psi);
  const auto r = reduce_strength(dp, rf);
  CHECK(r.strength().cohesion == doctest::Approx(40e3 / rf).epsilon(1e-14));
  CHECK(std::tan(r.strength().friction) == doctest::Approx(std::tan(phi) / rf).epsilon(1e-14));
  CHECK(std::tan(r.strength().dilation) == doctest::Approx(std::tan(psi) / rf).epsilon(1e-14));
  CHECK(r.young() == 1e8);
  CHECK(r.poisson() == 0.3);
  // The fitted (alpha, k) follow from the reduced (c, phi).
  const auto fit = drucker_prager_parameters(DruckerPragerFit::Extension, 40e3 / rf,
                                             std::atan(std::tan(phi) / rf));
  CHECK(r.k() == doctest::Approx(fit.k).epsilon(1e-12));
  CHECK(r.alpha() == doctest::Approx(fit.alpha).epsilon(1e-12));
  // Associated stays exactly associated; psi = 0 stays 0; `associated` forces psi' = phi'.
  CHECK(reduce_strength(MohrCoulomb(1e8, 0.3, 40e3, phi), rf).strength().associated());
  CHECK(reduce_strength(MohrCoulomb(1e8, 0.3, 40e3, phi, 0.0), rf).strength().dilation == 0);
  CHECK(reduce_strength(dp, rf, true).strength().associated());
  const Tresca tr(1e8, 0.3, 50e3);
  CHECK(reduce_strength(tr, 2.5).undrained_strength() == doctest::Approx(20e3).epsilon(1e-15));
  CHECK_THROWS_WITH_AS(reduce_strength(tr, 0.0), doctest::Contains("reduction factor RF"), Error);
  CHECK_THROWS_WITH_AS(reduce_strength(tr, -1.0), doctest::Contains("reduction factor RF"), Error);
}

// Stability number of a vertical cut in Tresca soil, N = gamma H_c / c: Taylor's (1937) chart
// gives 3.83 for a 90-degree slope (a circular toe mechanism, an upper bound, as Chen's 1975
// log-spiral); finite-element limit-analysis bounds close on 3.77-3.79 (e.g. Pastor et al. 2003).
// FOS = N c / (gamma H). Measured here with c = 100 kPa, gamma = 19620 N/m^3, H = 10 m (FOS ~ 2):
// the limit method gives N = 4.179 (4 cells per height, 180 tetrahedra) and 4.077 (6, 342): the
// mixed elements' multiplier comes down to N from above as the toe is resolved (the footing's
// N_c does the same, tests/analysis/footing.test.cpp), +10.6% at this mesh. The band [N, 1.12 N]
// holds that error with 1.4% margin above and fails a c reduced as c / RF^2 (FOS -> sqrt(2.13):
// N -> 2.9) or an unreduced c (no root: not converged).
TEST_CASE("Vertical cut in Tresca clay: FOS by limit analysis and by feasibility agree, N ~ 3.78") {
  const CutModel m = vertical_cut_model(4);
  const double c = 100e3, gamma = 2000 * 9.81, H = 10, n_ref = 3.78;
  const Tresca clay(1e8, 0.3, c);
  const Eigen::Vector3d body(0, 0, -gamma);

  StrengthReductionSettings s;
  s.tolerance = 1e-3;
  const StrengthReductionResult la = factor_of_safety_limit<P2P1>(m.space, clay, m.bc, body, s);
  INFO("limit: fos ", la.fos, " solves ", la.solves);
  REQUIRE(la.converged);
  const double n_limit = la.fos * gamma * H / c;
  CHECK(n_limit > n_ref);
  CHECK(n_limit < 1.12 * n_ref);
  // Tresca: lambda(RF) = lambda(1) / RF exactly, so the secant on (ln RF, ln lambda) lands on the
  // root with its second solve (one solve to measure lambda(1), one to confirm).
  CHECK(la.solves == 2);
  REQUIRE(la.trials.size() == 2);
  CHECK(la.trials[1].rf == doctest::Approx(la.trials[0].multiplier).epsilon(1e-12));
  CHECK(la.trials[1].multiplier == doctest::Approx(1).epsilon(1e-3));
  CHECK(la.slip.size() == static_cast<std::size_t>(m.space.num_elements()));

  // Feasibility: start near the answer with 5% steps (the test's time budget); the bracket must
  // hold the limit method's FOS: on one mesh the two searches test the same cones (the static
  // problem's constraints are the limit problem's at lambda = 1; only the objective differs).
  s.rf_start = 2.0;
  s.growth = 1.05;
  s.tolerance = 5e-3;
  const StrengthReductionResult fe = factor_of_safety_feasibility<P2P1>(m.space, clay, m.bc, body, s);
  INFO("feasibility: fos ", fe.fos, " bracket [", fe.rf_stable, ", ", fe.rf_unstable, "] solves ",
       fe.solves);
  REQUIRE(fe.converged);
  CHECK(fe.undetermined == 0);
  // The limit FOS is known to 0.1% (its |lambda - 1|): allow that beyond the bracket.
  CHECK(fe.rf_stable <= la.fos * (1 + 1e-3));
  CHECK(fe.rf_unstable >= la.fos * (1 - 1e-3));
  CHECK(fe.rf_unstable / fe.rf_stable - 1 <= 5e-3);
  for (const auto& t : fe.trials) {
    CAPTURE(t.rf);
    // Every verdict is a solution or a certificate, never a stalled solve.
    CHECK((t.status == Status::Solved || t.status == Status::AlmostSolved ||
           t.status == Status::PrimalInfeasible || t.status == Status::AlmostPrimalInfeasible));
    CHECK((t.outcome == TrialOutcome::Stable) == (t.rf <= fe.rf_stable));
  }
  // The slip field: the plastic strain is largest near the toe of the cut (x = 0, z = 0), not at
  // the far boundaries.
  REQUIRE(fe.slip.size() == static_cast<std::size_t>(m.space.num_elements()));
  CHECK(fe.slip_scale > 0);
  Index peak = 0;
  for (std::size_t e = 0; e < fe.slip.size(); ++e)
    if (fe.slip[e] > fe.slip[static_cast<std::size_t>(peak)]) peak = static_cast<Index>(e);
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  for (Index n : m.space.elements[static_cast<std::size_t>(peak)])
    centre += m.space.nodes.row(n).transpose() / 10.0;
  CHECK(std::abs(centre[0]) < 5.0);
  CHECK(centre[2] > -3.0);
  CHECK(centre[2] < 10.0);
}

// A solve that stops on its iteration cap proves nothing: the trial is Undetermined (counted on
// the unstable side), not Unstable, and the retry with more iterations is counted.
TEST_CASE("Strength reduction tells a stalled solve from an infeasibility certificate") {
  const CutModel m = vertical_cut_model(2);
  StrengthReductionSettings s;
  s.solver.max_iterations = 2;
  s.retry_iteration_factor = 1;
  s.max_trials = 2;
  const auto r = factor_of_safety_feasibility<P2P1>(m.space, Tresca(1e8, 0.3, 100e3), m.bc,
                                                    Eigen::Vector3d(0, 0, -2e4), s);
  REQUIRE(r.trials.size() == 2);
  for (const auto& t : r.trials) {
    CHECK(t.outcome == TrialOutcome::Undetermined);
    CHECK(t.status == Status::MaxIterations);
    CHECK(t.solves == 2);
  }
  CHECK(r.undetermined == 2);
  CHECK(r.solves == 4);
  CHECK_FALSE(r.converged);
  CHECK(r.rf_stable == 0);
  StrengthReductionSettings bad;
  bad.tolerance = 0;
  CHECK_THROWS_WITH_AS(factor_of_safety_limit<P2P1>(m.space, Tresca(1e8, 0.3, 1e5), m.bc,
                                                    Eigen::Vector3d(0, 0, -2e4), bad),
                       doctest::Contains("tolerance"), Error);
}
