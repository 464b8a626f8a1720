// The incompressible limit nu = 0.5 (material/isotropic_compliance.hpp, the one isotropic
// compliance; fem's compliance_matrix forwards to it): the compliance is singular on the mean
// stress but finite, and the mixed step solves an incompressible body with it, the mean stress
// acting as the multiplier of zero volume change.
#include <doctest/doctest.h>

#include <cmath>

#include "coneflow/fem/elasticity.hpp"
#include "coneflow/fem/incremental_solver.hpp"
#include "coneflow/material/elastic.hpp"
#include "coneflow/material/isotropic_compliance.hpp"
#include "coneflow/mesh/box.hpp"
#include "support/compress_unit_cube.hpp"

using namespace coneflow;

namespace {

constexpr double kE = 1e7;

using Body = IncrementalSolver<P2P1, Elastic>;

// Unit cube on rollers (u_x = 0 on x = 0, u_y = 0 on y = 0, u_z = 0 on z = 0), top pushed down
// by delta; `confined` also holds x = 1 and y = 1 (oedometer).
StepReport compress(Body& body, double delta, bool confined) {
  return test::compress_unit_cube(body, delta, confined, 60);
}

Body cube() {
  return Body(make_fe_space<P2P1>(box_mesh(Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones(), 1, 1, 1)),
              Elastic(kE, 0.5));
}

}  // namespace

TEST_CASE("nu = 0.5: one compliance, singular on the mean stress, finite; D is refused") {
  const Eigen::Matrix<double, 6, 6> C = isotropic_compliance(kE, 0.5);
  CHECK(C.allFinite());
  CHECK((compliance_matrix(kE, 0.5) - C).norm() == 0);  // fem forwards to material
  CHECK((compliance_matrix(2e5, 0.2) - isotropic_compliance(2e5, 0.2)).norm() == 0);
  const Eigen::Matrix<double, 6, 1> mean = (Eigen::Matrix<double, 6, 1>() << 1, 1, 1, 0, 0, 0).finished();
  CHECK((C * mean).norm() == 0);  // 1/E - 2 * 0.5/E is exactly 0 in floating point
  CHECK(C(3, 3) == doctest::Approx(3 / kE).epsilon(1e-15));  // 1/G = 2 (1 + nu) / E
  CHECK(Elastic(kE, 0.5).compliance() == C);
  CHECK_THROWS_AS(elasticity_matrix(kE, 0.5), Error);
  CHECK_THROWS_AS(isotropic_compliance(kE, 0.5000001), Error);
}

TEST_CASE("nu = 0.5 through the mixed step: uniaxial compression keeps the volume") {
  Body body = cube();
  const double delta = 1e-3;
  const StepReport r = compress(body, delta, false);
  INFO(r.info.brief_report());
  REQUIRE(r.advanced);
  // Homogeneous uniaxial stress, exact in P2P1: sigma_zz = -E delta whatever nu, the sides move
  // out by nu delta = delta / 2, and the (small-strain) volume change is 0. The step is solved to
  // 1e-10 relative: 1e-8 on the stress and displacements.
  for (const auto& s : body.state().stress)
    for (int v = 0; v < P2P1::stress_nodes; ++v) {
      CHECK(s[6 * v + 2] == doctest::Approx(-kE * delta).epsilon(1e-8));
      CHECK(std::abs(s[6 * v + 0]) < 1e-8 * kE * delta);
      CHECK(std::abs(s[6 * v + 1]) < 1e-8 * kE * delta);
    }
  const auto& nodes = body.space().nodes;
  for (Index a = 0; a < body.space().num_nodes(); ++a) {
    const Eigen::Vector3d ref = nodes.row(a).transpose() - body.displacement().segment<3>(3 * a);
    const Eigen::Vector3d u = body.displacement().segment<3>(3 * a);
    CHECK(u.x() == doctest::Approx(0.5 * delta * ref.x()).scale(1e-8 * delta));
    CHECK(u.y() == doctest::Approx(0.5 * delta * ref.y()).scale(1e-8 * delta));
    CHECK(u.z() == doctest::Approx(-delta * ref.z()).scale(1e-8 * delta));
  }
}

TEST_CASE("nu = 0.5: a confined (oedometric) compression has no solution and does not advance") {
  // The kinematics demand a volume change the compliance cannot give: the mean stress would have
  // to be -infinity, so the step's objective is unbounded below. The state must stay as it was.
  Body body = cube();
  const StepReport r = compress(body, 1e-3, true);
  MESSAGE("confined incompressible step: " << r.info.brief_report());
  CHECK_FALSE(r.advanced);
  CHECK(r.info.status != Status::Solved);
  CHECK(body.displacement().norm() == 0);
}
