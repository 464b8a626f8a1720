// Free particles: particles the alpha shape isolates fly ballistically with their own state and
// rejoin the body when the alpha shape takes them back in (Simulation::rebuild).

#include <doctest/doctest.h>

#include <cmath>
#include <vector>

#include "coneflow/material/drucker_prager.hpp"
#include "coneflow/mesh/box.hpp"
#include "coneflow/pfem/simulation.hpp"

using namespace coneflow;

namespace {

constexpr double kFreeG = 9.81;

/// `mesh` with one more tetrahedron, detached from it: vertices `corners` (4 x 3).
TetraMesh with_detached_tetrahedron(TetraMesh mesh, const Eigen::Matrix<double, 4, 3>& corners) {
  const Index n = mesh.num_vertices();
  mesh.vertices.conservativeResize(n + 4, 3);
  mesh.vertices.bottomRows(4) = corners;
  mesh.tetrahedra.push_back({n, n + 1, n + 2, n + 3});
  if (!mesh.tetrahedron_tags.empty()) mesh.tetrahedron_tags.push_back(mesh.tetrahedron_tags.back());
  return mesh;
}

}  // namespace

TEST_CASE("Simulation: particles isolated by the alpha shape fly ballistically") {
  // A falling block and, 10 m away, a large tetrahedron (circumdiameter 4.9 m against the
  // block's 0.87 m: above alpha h_e = 1.4 x 0.95 m, so the alpha shape drops it and its four
  // vertices become free particles at the first remesh). Everything falls freely from rest:
  // the block's nodes under the trapezoidal rule (exact for a constant acceleration), the free
  // particles ballistically; both must follow x0 - g t^2 / 2 e_z.
  Eigen::Matrix<double, 4, 3> corners;
  corners << 10, 0, 0, 14, 0, 0, 12, 3.4641016151377544, 0, 12, 1.1547005383792515, 3.2659863237109041;
  const TetraMesh mesh = with_detached_tetrahedron(box_mesh({0, 0, 0}, {1, 1, 1}, 2, 2, 2), corners);
  SimulationSettings s;
  s.dt = 0.05;
  s.quiet = true;
  s.theta1 = s.theta2 = 0.5;
  s.ipm.tol_feas = s.ipm.tol_gap_abs = s.ipm.tol_gap_rel = 1e-11;  // as the free-fall test
  Simulation<P2P1, DruckerPrager<>> sim(mesh, DruckerPrager<>(1e7, 0.3, 1e4, 0.5), 2000,
                                        {0, 0, -kFreeG}, {}, s);
  std::vector<Index> free_counts;
  sim.run(0.5, [&](const StepRecord& r) { free_counts.push_back(r.free_particles); });
  REQUIRE(sim.steps() == 10);
  CHECK(free_counts.front() == 0);  // the first step runs on the initial mesh
  for (std::size_t k = 1; k < free_counts.size(); ++k) CHECK(free_counts[k] == 4);
  REQUIRE(sim.free_positions().rows() == 4);
  const double t = sim.time(), drop = 0.5 * kFreeG * t * t;
  for (Index i = 0; i < 4; ++i) {
    // Which corner: the free particles keep their order of the old mesh.
    const Eigen::RowVector3d expected = corners.row(i) - Eigen::RowVector3d(0, 0, drop);
    CHECK((sim.free_positions().row(i) - expected).norm() < 1e-9 * drop);
    CHECK(sim.free_velocities()(i, 2) == doctest::Approx(-kFreeG * t).epsilon(1e-12));
    // Horizontally: what the first step (on the mesh, by the IPM) left, round-off of g t.
    CHECK(std::abs(sim.free_velocities()(i, 0)) + std::abs(sim.free_velocities()(i, 1)) <
          1e-12 * kFreeG * t);
  }
  // Everything moves at g t: the kinetic energy is that of the block's mass (rho x 1 m^3, the
  // consistent mass of a uniform velocity) and of the four free particles' masses.
  const double mass = 2000 * 1.0 + 4 * sim.free_particle_mass();
  CHECK(sim.kinetic_energy() == doctest::Approx(0.5 * mass * std::pow(kFreeG * t, 2)).epsilon(1e-9));
}

TEST_CASE("Simulation: free particles that fall onto a resting block rejoin it") {
  // A block at rest on a no-slip base (rollers on its sides, geostatic stress) and above it a
  // detached tetrahedron larger than alpha h_e: its four vertices fly free from the first
  // remesh, fall ballistically (each step adds g dt to their velocity exactly) and, coming
  // close to the block's top, are taken back in by the alpha shape; none flies off again and
  // no particle ever crosses the base.
  const double rho = 2000, nu = 0.3, k0 = nu / (1 - nu), H = 0.5;
  Eigen::Matrix<double, 4, 3> corners;
  corners << 0.15, 0.15, 1.3, 0.85, 0.15, 1.3, 0.5, 0.8, 1.3, 0.5, 0.4, 1.9;
  const TetraMesh mesh = with_detached_tetrahedron(box_mesh({0, 0, 0}, {1, 1, H}, 4, 4, 2), corners);
  const std::vector<RigidWall> walls = {
      plane_wall("base", {0, 0, 0}, {0, 0, 1}, WallKind::NoSlip),
      plane_wall("x0", {0, 0, 0}, {1, 0, 0}, WallKind::Roller),
      plane_wall("x1", {1, 0, 0}, {-1, 0, 0}, WallKind::Roller),
      plane_wall("y0", {0, 0, 0}, {0, 1, 0}, WallKind::Roller),
      plane_wall("y1", {0, 1, 0}, {0, -1, 0}, WallKind::Roller)};
  SimulationSettings s;
  s.dt = 0.02;
  s.quiet = true;
  Simulation<P2P1, DruckerPrager<>> sim(mesh, DruckerPrager<>(1e7, nu, 2e4, 0.5), rho,
                                        {0, 0, -kFreeG}, walls, s);
  sim.set_initial_stress([&](const Eigen::Vector3d& x) {
    Eigen::Matrix<double, 6, 1> st = Eigen::Matrix<double, 6, 1>::Zero();
    if (x[2] <= H + 1e-12) {
      st[2] = -rho * kFreeG * (H - x[2]);
      st[0] = st[1] = k0 * st[2];
    }
    return st;
  });
  std::vector<Index> free_counts;
  Eigen::Matrix<double, Eigen::Dynamic, 3> last_v;
  int ballistic_checks = 0;
  double lowest = 0;
  sim.run(1.0, [&](const StepRecord& r) {
    free_counts.push_back(r.free_particles);
    const auto& v = sim.free_velocities();
    // A step without a change in the free set: every free particle gained g dt exactly.
    if (v.rows() == 4 && last_v.rows() == 4) {
      for (Index i = 0; i < 4; ++i)
        CHECK(v(i, 2) - last_v(i, 2) == doctest::Approx(-kFreeG * r.dt).epsilon(1e-12));
      ++ballistic_checks;
    }
    last_v = v;
    lowest = std::min(lowest, sim.body().space().mesh.vertices.col(2).minCoeff());
    if (v.rows() > 0) lowest = std::min(lowest, sim.free_positions().col(2).minCoeff());
  });
  REQUIRE(free_counts.size() > 10);
  CHECK(free_counts[1] == 4);
  CHECK(ballistic_checks >= 5);  // a fall of about 0.8 m: 0.4 s, 20 steps at most
  CHECK(free_counts.back() == 0);  // all rejoined
  // Once rejoined, none flies off again.
  std::size_t first_zero = 1;
  while (first_zero < free_counts.size() && free_counts[first_zero] != 0) ++first_zero;
  REQUIRE(first_zero < free_counts.size());
  for (std::size_t k = first_zero; k < free_counts.size(); ++k) CHECK(free_counts[k] == 0);
  CHECK(lowest > -1e-9);
  // The alpha shape takes a particle back in once it is within about alpha h_e of the surface
  // (a tall tetrahedron on a surface triangle of the block then has a circumdiameter below
  // alpha h_e): the rejoined particles hang on such elements, no higher than that above the
  // block's top (measured: 0.52 m above it, alpha h_e = 0.61 m), and the body comes to rest.
  const double reach = s.alpha * sim.characteristic_length();
  const double top = sim.body().space().mesh.vertices.col(2).maxCoeff();
  CHECK(top > H + 0.1);  // they joined from the air, not after landing
  CHECK(top < H + reach);
  CHECK(sim.history().back().max_velocity < 1e-6);
}
