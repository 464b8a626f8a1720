// Gondzio's centrality correctors: the cone-wise correction against its closed form, and the
// interior-point method with correctors on against the same problems without them.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "coneflow/conic/centrality_correction.hpp"
#include "coneflow/conic/interior_point.hpp"
#include "support/random_conic.hpp"

namespace {

using coneflow::Index;
using coneflow::Vector;

// The two eigenvalues u0 -+ |u1| of a second-order-cone element stored at v[o .. o + d).
std::pair<double, double> centrality_test_soc_eigenvalues(const Vector& v, Index o, Index d) {
  const double n1 = v.segment(o + 1, d - 1).norm();
  return {v[o] - n1, v[o] + n1};
}

}  // namespace

TEST_CASE("centrality_correction moves each eigenvalue into [lo, hi], at most -hi down") {
  using namespace coneflow;
  // Rows: zero cone (1), nonnegative (3), SOC(3) with eigenvalues 0.5 and 3.5, SOC(4) inside
  // the band, SOC(3) with u1 = 0 (one double eigenvalue), SOC(3) with eigenvalue 50.
  const detail::ConeProduct cones({zero_cone(1), nonnegative_cone(3), second_order_cone(3),
                                   second_order_cone(4), second_order_cone(3),
                                   second_order_cone(3)});
  Vector u(1 + 3 + 3 + 4 + 3 + 3);
  u << 7,                  // zero cone: never corrected
      0.01, 2, 50,         // nonnegative: below, inside, far above
      2, 0.9, 1.2,         // |u1| = 1.5: eigenvalues 0.5, 3.5
      2, 0.3, 0.4, 0,      // |u1| = 0.5: eigenvalues 1.5, 2.5 (inside [1, 3])
      0.2, 0, 0,           // double eigenvalue 0.2
      26, 24, 0;           // eigenvalues 2, 50
  const double lo = 1, hi = 3;
  Vector t;
  const double worst = detail::centrality_correction(cones, u, lo, hi, t);
  REQUIRE(t.size() == u.size());
  CHECK(t[0] == 0);
  // Nonnegative entries: lo - u below, 0 inside, hi - u = -47 clamped at -hi = -3 above.
  CHECK(t[1] == doctest::Approx(0.99).epsilon(1e-14));
  CHECK(t[2] == 0);
  CHECK(t[3] == doctest::Approx(-3).epsilon(1e-14));
  // Second-order cones: u + t has u's eigenvectors (t lies in u's spectral frame) and the
  // clipped eigenvalues. Checked on u + t independently of the formula used: its eigenvalues
  // u0 -+ |u1| (exact up to a few ulps of the entries, ~1e-15) and the direction of its tail.
  const Vector ut = u + t;
  auto [a1, a2] = centrality_test_soc_eigenvalues(ut, 4, 3);
  CHECK(a1 == doctest::Approx(1.0).epsilon(1e-13));  // 0.5 raised to lo
  CHECK(a2 == doctest::Approx(3.0).epsilon(1e-13));  // 3.5 lowered to hi
  CHECK(ut[5] * u[6] == doctest::Approx(ut[6] * u[5]).epsilon(1e-13));  // tail parallel to u1
  for (Index i = 7; i < 11; ++i) CHECK(t[i] == 0);  // inside the band
  CHECK(t[11] == doctest::Approx(0.8).epsilon(1e-14));  // double eigenvalue 0.2 -> 1 along e
  CHECK(t[12] == 0);
  CHECK(t[13] == 0);
  auto [b1, b2] = centrality_test_soc_eigenvalues(ut, 14, 3);
  CHECK(b1 == doctest::Approx(2.0).epsilon(1e-13));   // inside: unchanged
  CHECK(b2 == doctest::Approx(47.0).epsilon(1e-13));  // 50 pulled down by hi only
  CHECK(worst == doctest::Approx(3.0).epsilon(1e-14));
}

TEST_CASE("centrality correctors: same optimum, fewer or as many iterations, counted in Info") {
  using namespace coneflow;
  int plain_iterations = 0, corrected_iterations = 0, accepted = 0;
  for (std::uint64_t seed : {21u, 22u, 23u, 24u}) {
    CAPTURE(seed);
    const ConicProblem problem = test::random_block_problem(seed);
    Settings plain;
    Settings corrected;
    corrected.centrality_correctors = 2;
    const Solution a = solve(problem, plain);
    const Solution b = solve(problem, corrected);
    INFO(a.info.brief_report());
    INFO(b.info.brief_report());
    REQUIRE(a.info.status == Status::Solved);
    REQUIRE(b.info.status == Status::Solved);
    CHECK(a.info.corrector_solves == 0);
    CHECK(b.info.correctors_accepted <= b.info.corrector_solves);
    CHECK(b.info.corrector_solves <= 2 * b.info.iterations);
    // Both stop at relative residuals and gap <= 1e-8 (Settings defaults): the objectives may
    // differ by that stopping slack, not more (a wrong corrected direction cannot reach it).
    CHECK(std::abs(a.info.primal_objective - b.info.primal_objective) /
              std::max(1.0, std::abs(a.info.primal_objective)) <=
          1e-8);
    // The optima are unique (the norm-bounded blocks, see random_conic.hpp), but the two runs
    // take different iterates and stop at gaps ~1e-9 - 5e-9 relative: at a mildly degenerate
    // optimum x is only determined to ~sqrt(gap) ~ 7e-5 (measured: 2e-6 - 1.4e-5 on these seeds).
    // 1e-4 still catches a direction that converges to another point.
    CHECK((a.x - b.x).lpNorm<Eigen::Infinity>() / std::max(1.0, a.x.lpNorm<Eigen::Infinity>()) <=
          1e-4);
    plain_iterations += a.info.iterations;
    corrected_iterations += b.info.iterations;
    accepted += b.info.correctors_accepted;
  }
  MESSAGE("iterations without / with correctors: ", plain_iterations, " / ",
          corrected_iterations, ", correctors kept ", accepted);
  CHECK(accepted > 0);
  CHECK(corrected_iterations <= plain_iterations);
}
