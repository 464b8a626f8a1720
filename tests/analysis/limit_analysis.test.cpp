// Limit analysis of homogeneous triaxial tests on a small mesh: the collapse deviator stress of
// each yield model against its closed form (tension positive; confining pressure p0 > 0 acts as
// sigma = -p0 on the lateral faces). A homogeneous stress field is exactly representable by the
// linear stress elements and the mesh's equilibrium, so the lower bound is the closed form.
#include <doctest/doctest.h>

#include <cmath>

#include "coneflow/analysis/limit_analysis.hpp"
#include "coneflow/fem/dirichlet.hpp"
#include "coneflow/fem/loads.hpp"
#include "coneflow/material/drucker_prager.hpp"
#include "coneflow/material/mohr_coulomb.hpp"
#include "coneflow/mesh/box.hpp"
#include "support/math_constants.hpp"

using namespace coneflow;

namespace {

using coneflow_test::kPi;

// Unit cube, rollers on x = 0, y = 0, z = 0; pressure p0 on x = 1, y = 1 (dead) and on z = 1 the
// dead p0 plus lambda times a unit axial traction: compression pushes (-z), extension pulls (+z).
template <class Yield>
LimitAnalysisResult<P2P1> triaxial(const Yield& material, double p0, bool compression,
                                   KktMethod method = KktMethod::Automatic) {
  const FeSpace<P2P1> space =
      make_fe_space<P2P1>(box_mesh(Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones(), 2, 2, 2));
  DirichletConditions bc(space.num_dofs());
  add_roller(bc, space, 0, 0.0);
  add_roller(bc, space, 1, 0.0);
  add_roller(bc, space, 2, 0.0);
  auto pressure = [&](Index tag, double p) {
    SurfaceLoad load;
    load.tag = tag;
    load.traction = [p](const Eigen::Vector3d&, const Eigen::Vector3d& n) -> Eigen::Vector3d {
      return -p * n;
    };
    return assemble_surface_load(space, load);
  };
  const Vector dead = pressure(2, p0) + pressure(4, p0) + pressure(6, p0);
  const Vector reference = pressure(6, compression ? 1.0 : -1.0);
  Settings settings;
  settings.kkt_method = method;
  return limit_analysis(space, material, bc, dead, reference, settings);
}

}  // namespace

TEST_CASE("Triaxial limit of Drucker-Prager, every fit, equals the closed form") {
  const double c = 10e3, p0 = 100e3;
  for (double phi_deg : {0.0, 20.0, 35.0}) {
    const double phi = phi_deg * kPi / 180;
    auto check = [&](auto material) {
      const double a = material.alpha(), k = material.k();
      // sigma = (-p0, -p0, -p0 -+ q): I1 = -3 p0 -+ q, sqrt(J2) = q / sqrt3.
      const double qc = (k + 3 * a * p0) / (1 / std::sqrt(3.0) - a);
      const double qe = (k + 3 * a * p0) / (1 / std::sqrt(3.0) + a);
      const auto rc = triaxial(material, p0, true);
      const auto re = triaxial(material, p0, false);
      INFO("phi = ", phi_deg, " ", rc.info.brief_report());
      REQUIRE(rc.info.status == Status::Solved);
      REQUIRE(re.info.status == Status::Solved);
      // 1e-6 relative: the solver's tolerances are 1e-8, the representation is exact.
      CHECK(rc.multiplier == doctest::Approx(qc).epsilon(1e-6));
      CHECK(re.multiplier == doctest::Approx(qe).epsilon(1e-6));
    };
    check(DruckerPrager<DruckerPragerFit::Extension>(1e7, 0.3, c, phi));
    check(DruckerPrager<DruckerPragerFit::Compression>(1e7, 0.3, c, phi));
    check(DruckerPrager<DruckerPragerFit::Inscribed>(1e7, 0.3, c, phi));
    check(DruckerPrager<DruckerPragerFit::PlaneStrain>(1e7, 0.3, c, phi));
  }
}

TEST_CASE("Triaxial limit of exact Mohr-Coulomb equals the closed form at phi = 0, 20, 35") {
  const double c = 10e3, p0 = 100e3;
  for (double phi_deg : {0.0, 20.0, 35.0}) {
    const double phi = phi_deg * kPi / 180, sp = std::sin(phi), cp = std::cos(phi);
    // (s1 - s3) = 2c cos(phi) - (s1 + s3) sin(phi); compression s1 = -p0, s3 = -p0 - q.
    const double qc = (2 * c * cp + 2 * p0 * sp) / (1 - sp);
    const double qe = (2 * c * cp + 2 * p0 * sp) / (1 + sp);
    const MohrCoulomb mc(1e7, 0.3, c, phi);
    const auto rc = triaxial(mc, p0, true);
    const auto re = triaxial(mc, p0, false);
    INFO("phi = ", phi_deg, " ", rc.info.brief_report(), " | ", re.info.brief_report());
    REQUIRE(rc.info.status == Status::Solved);
    REQUIRE(re.info.status == Status::Solved);
    CHECK(rc.multiplier == doctest::Approx(qc).epsilon(1e-6));
    CHECK(re.multiplier == doctest::Approx(qe).epsilon(1e-6));
  }
}

TEST_CASE("Limit analysis: the bordered condensed path equals the generic path") {
  const DruckerPrager<> dp(1e7, 0.3, 10e3, 25 * kPi / 180);
  const auto c = triaxial(dp, 50e3, true, KktMethod::Condensed);
  const auto g = triaxial(dp, 50e3, true, KktMethod::Generic);
  REQUIRE(c.info.status == Status::Solved);
  REQUIRE(g.info.status == Status::Solved);
  CHECK(c.multiplier == doctest::Approx(g.multiplier).epsilon(1e-7));
  // The mechanism of homogeneous compression: the top face moves down, the cube bulges.
  CHECK(c.mechanism.cwiseAbs().maxCoeff() == doctest::Approx(1));
}
