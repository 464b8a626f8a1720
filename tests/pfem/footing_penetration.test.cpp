// The smooth rigid strip footing pushed into weightless Tresca soil by the PFEM (the model of
// examples/footing_penetration.cpp at its coarsest mesh, 90 tetrahedra): the load at a
// penetration of 0.1 B against the limit analysis of the same mesh and against Prandtl's 2 + pi.

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <vector>

#include "coneflow/analysis/limit_analysis.hpp"
#include "coneflow/fem/dirichlet.hpp"
#include "coneflow/fem/loads.hpp"
#include "coneflow/material/tresca.hpp"
#include "coneflow/mesh/box.hpp"
#include "coneflow/mesh/box_shape.hpp"
#include "coneflow/pfem/simulation.hpp"
#include "support/math_constants.hpp"

using namespace coneflow;

namespace {

// Half the footing (B = 1 m) by symmetry: soil x in [0, 2.5], z in [-1.5, 0], one layer 0.1 m
// thick in y with rollers on both y faces (plane strain), rollers on x = 0 and x = 2.5, no-slip
// base; 5 x 1 x 3 cells of 0.5 m, six P2P1 tetrahedra each. c = 10 kPa, E = 1000 c, nu = 0.3,
// rho = 100 kg/m^3: at 0.1 m/s the inertia is below 1e-3 of c.
constexpr double kFpLength = 2.5, kFpDepth = 1.5, kFpLayer = 0.1, kFpHalf = 0.5, kFpC = 1e4;

TetraMesh fp_mesh() {
  return box_mesh(Eigen::Vector3d(0, 0, -kFpDepth), Eigen::Vector3d(kFpLength, kFpLayer, 0), 5, 1, 3);
}

Tresca fp_soil() { return Tresca(1000 * kFpC, 0.3, kFpC); }

// The limit analysis of the initial mesh: q / c under a uniform pressure on the surface under
// the footing (smooth: no shear), with the PFEM run's supports.
double fp_limit_over_c(const TetraMesh& mesh) {
  const FeSpace<P2P1> space = make_fe_space<P2P1>(mesh);
  DirichletConditions bc(space.num_dofs());
  add_roller(bc, space, 0, 0.0);
  add_roller(bc, space, 0, kFpLength);
  add_roller(bc, space, 1, 0.0);
  add_roller(bc, space, 1, kFpLayer);
  add_clamp(bc, space, 2, -kFpDepth);
  SurfaceLoad footing;
  footing.tag = kBoxZMax;
  footing.traction = [](const Eigen::Vector3d& x, const Eigen::Vector3d& n) -> Eigen::Vector3d {
    return x[0] <= kFpHalf + 1e-9 ? Eigen::Vector3d(-kFpC * n) : Eigen::Vector3d::Zero();
  };
  const Vector reference = assemble_surface_load(space, footing);
  const auto r = limit_analysis<P2P1>(space, fp_soil(), bc, Vector(Vector::Zero(space.num_dofs())),
                                      reference, Settings{});
  REQUIRE((r.info.status == Status::Solved || r.info.status == Status::AlmostSolved));
  return r.multiplier;
}

}  // namespace

TEST_CASE("pfem footing penetration: the smooth strip's load at 0.1 B is the limit load") {
  const TetraMesh mesh = fp_mesh();
  const double limit = fp_limit_over_c(mesh);
  // Measured 5.2883: 2 + pi + 2.9% on this coarsest mesh. 1% brackets the solver tolerance.
  CHECK(limit == doctest::Approx(5.2883).epsilon(0.01));

  std::vector<RigidWall> walls = {
      plane_wall("symmetry", {0, 0, 0}, {1, 0, 0}, WallKind::Roller),
      plane_wall("far", {kFpLength, 0, 0}, {-1, 0, 0}, WallKind::Roller),
      plane_wall("front", {0, 0, 0}, {0, 1, 0}, WallKind::Roller),
      plane_wall("rear", {0, kFpLayer, 0}, {0, -1, 0}, WallKind::Roller),
      plane_wall("base", {0, 0, -kFpDepth}, {0, 0, 1}, WallKind::NoSlip)};
  RigidWall footing;
  footing.name = "footing";
  footing.kind = WallKind::Frictionless;
  footing.point = Eigen::Vector3d(0, 0.5 * kFpLayer, 0);
  footing.shape = std::make_shared<BoxShape>(Eigen::Vector3d(0, 0.5 * kFpLayer, 0.25),
                                             Eigen::Vector3d(kFpHalf, INFINITY, 0.25));
  const double speed = 0.1;
  footing.motion = constant_velocity(Eigen::Vector3d(0, 0, -speed));
  walls.push_back(footing);

  SimulationSettings settings;
  settings.dt = 0.05;
  settings.output_interval = 0;
  settings.checkpoint_interval = 0;
  settings.quiet = true;
  // Every particle lies on one of the layer's two y faces; the isotropic remeshing (which
  // automatic falls back to) inserts vertices between them, and the next alpha shape drops
  // the flat tetrahedra they make against the faces: with it the body lost a third of its
  // volume at the second remesh and the load fell to 1.95 c at 0.1 B (the mutant this fails).
  settings.remesh.method = RemeshMethod::keep_particles;
  Simulation<P2P1, Tresca> sim(mesh, fp_soil(), 100, Eigen::Vector3d::Zero(), walls, settings);
  sim.run(0.1 / speed);
  REQUIRE(sim.steps() == 20);

  // q / c of the full footing per step (the half model's force doubled, over c B times the
  // layer).
  std::vector<double> q;
  for (const StepRecord& r : sim.history()) q.push_back(2 * r.wall_forces[5].z() / (kFpC * kFpLayer));
  const double plateau = q.back();
  MESSAGE("q/c at 0.1 B = ", plateau, ", limit analysis ", limit, ", volume change ",
          sim.history().back().volume_change);
  // Measured 5.196: -1.7% from the same mesh's limit analysis, +1.1% from 2 + pi. The issue's
  // bound is 5% of both; the mesh is remeshed 19 times and the footing has sunk 0.1 B, so the
  // same-mesh number is a reference, not an identity.
  CHECK(plateau == doctest::Approx(limit).epsilon(0.05));
  CHECK(plateau == doctest::Approx(2 + coneflow_test::kPi).epsilon(0.05));
  // It stays there: the last four steps (0.085 to 0.1 B) within 1% of each other (measured
  // 5.221 to 5.196, 0.5%).
  const auto [lo, hi] = std::minmax_element(q.end() - 4, q.end());
  CHECK(*hi / *lo - 1 < 0.01);
  // The remeshing keeps the body: volume within 5% of the initial (measured +3.4%).
  CHECK(std::abs(sim.history().back().volume_change) < 0.05);
}
