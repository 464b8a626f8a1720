// The slope run-out's start: the static gravity stress of a slope (analysis/gravity_stress.hpp)
// against the oedometric column far from the face, and the PFEM run from it
// (Simulation::set_initial_element_stress) with the strength reduced well below and well above
// the factor of safety.

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "coneflow/analysis/gravity_stress.hpp"
#include "coneflow/analysis/strength_reduction.hpp"
#include "coneflow/fem/dirichlet.hpp"
#include "coneflow/material/drucker_prager.hpp"
#include "coneflow/mesh/slope.hpp"
#include "coneflow/pfem/simulation.hpp"

using namespace coneflow;

namespace {

constexpr double kRunoutG = 9.81, kRunoutRho = 2000, kRunoutE = 100e6, kRunoutNu = 0.3;
constexpr double kRunoutPi = 3.14159265358979323846;
using RunoutSoil = DruckerPrager<DruckerPragerFit::Extension>;

/// The paper's soil (c = 40 kPa, phi = 20 deg, psi = 0).
RunoutSoil runout_soil() { return RunoutSoil(kRunoutE, kRunoutNu, 40e3, 20 * kRunoutPi / 180, 0); }

/// The convex corner slope of the paper's size (H = 10 m, 1:2, 10 m of foundation, 20 m of
/// ground around it), one cell per height: 432 tetrahedra. Its FOS on this mesh is 3.23 (limit
/// analysis; the notes): RF = 1 is far below it, RF = 8 far above. (The plane-strain
/// slope is one cell thick and its remeshing makes flat cells across the layer.)
SlopeGeometry runout_geometry() {
  SlopeGeometry g;
  g.kind = SlopeKind::ConvexCorner;
  return g;
}

/// The associated cone of the soil, for the static step: the non-associated one takes its
/// friction from the previous stress, which a stress-free body does not have.
RunoutSoil runout_static_soil() { return reduce_strength(runout_soil(), 1.0, true); }

/// The supports of the slope: base clamped, the four lateral planes rollers.
DirichletConditions runout_supports(const FeSpace<P2P1>& space, const SlopeGeometry& g) {
  const auto& x = space.mesh.vertices;
  DirichletConditions bc(space.num_dofs());
  add_roller(bc, space, 0, x.col(0).minCoeff());
  add_roller(bc, space, 0, x.col(0).maxCoeff());
  add_roller(bc, space, 1, x.col(1).minCoeff());
  add_roller(bc, space, 1, x.col(1).maxCoeff());
  add_clamp(bc, space, 2, -g.foundation_depth);
  return bc;
}

/// The same supports as PFEM walls: a no-slip base and rollers.
std::vector<RigidWall> runout_walls(const TetraMesh& mesh, const SlopeGeometry& g) {
  const auto& x = mesh.vertices;
  return {plane_wall("base", {0, 0, -g.foundation_depth}, {0, 0, 1}, WallKind::NoSlip),
          plane_wall("x-", {x.col(0).minCoeff(), 0, 0}, {1, 0, 0}, WallKind::Roller),
          plane_wall("x+", {x.col(0).maxCoeff(), 0, 0}, {-1, 0, 0}, WallKind::Roller),
          plane_wall("y-", {0, x.col(1).minCoeff(), 0}, {0, 1, 0}, WallKind::Roller),
          plane_wall("y+", {0, x.col(1).maxCoeff(), 0}, {0, -1, 0}, WallKind::Roller)};
}

/// Largest nodal speed over the steps of a PFEM run of `steps` steps of `dt` with the strength
/// reduced by rf, from the gravity stress (geostatic) or stress-free; per step in `per_step`.
double runout_speeds(double rf, bool geostatic, int steps, double dt, std::vector<double>& per_step) {
  const SlopeGeometry g = runout_geometry();
  const TetraMesh mesh = slope_mesh(g, 1);
  const FeSpace<P2P1> space = make_fe_space<P2P1>(mesh);
  const Eigen::Vector3d body(0, 0, -kRunoutRho * kRunoutG);
  SimulationSettings s;
  s.dt = dt;
  s.quiet = true;
  Simulation<P2P1, RunoutSoil> sim(mesh, reduce_strength(runout_soil(), rf), kRunoutRho,
                                   Eigen::Vector3d(0, 0, -kRunoutG), runout_walls(mesh, g), s);
  if (geostatic)
    sim.set_initial_element_stress(
        gravity_stress<P2P1>(space, runout_static_soil(), runout_supports(space, g), body).stress);
  double peak = 0;
  per_step.clear();
  for (int k = 0; k < steps; ++k) {
    per_step.push_back(sim.step().max_velocity);
    peak = std::max(peak, per_step.back());
  }
  return peak;
}

}  // namespace

TEST_CASE("slope runout: the gravity stress is the oedometric column far from the face") {
  const SlopeGeometry g = runout_geometry();
  const FeSpace<P2P1> space = make_fe_space<P2P1>(slope_mesh(g, 1));
  const GravityStress<P2P1> gs = gravity_stress<P2P1>(
      space, runout_static_soil(), runout_supports(space, g), Eigen::Vector3d(0, 0, -kRunoutRho * kRunoutG));
  CHECK(gs.status == Status::Solved);
  const double xmax = space.mesh.vertices.col(0).maxCoeff();
  const double ymax = space.mesh.vertices.col(1).maxCoeff();
  const double run = g.gradient * g.height;
  // Laterally confined elastic column of height L: sigma_zz = -rho g (top - z) (exact: statics
  // alone), u_z(top) = -rho g L^2 / (2 M), M the oedometric modulus.
  const double M = kRunoutE * (1 - kRunoutNu) / ((1 + kRunoutNu) * (1 - 2 * kRunoutNu));
  // Element means (the mean of a P1 stress field is its centroid value): the stress nodes' own
  // values carry the discontinuous field's element-to-element jumps as well.
  double worst_crest = 0, worst_toe = 0, worst_node = 0;
  const double scale = kRunoutRho * kRunoutG * (g.height + g.foundation_depth);
  for (Index e = 0; e < space.num_elements(); ++e) {
    const auto x = space.element_vertices(e);
    const double cx = x.col(0).mean(), cy = x.col(1).mean();
    // Far from the faces: 10 m (one H) and more behind the crest or in front of the toe.
    const bool crest = cx > run + 10 && cy > run + 10, toe = cx < -10 || cy < -10;
    if (!crest && !toe) continue;
    const double top = crest ? g.height : 0;
    const auto& sig = gs.stress[static_cast<std::size_t>(e)];
    double mean = 0;
    for (int v = 0; v < 4; ++v) {
      mean += sig[6 * v + 2] / 4;
      worst_node = std::max(
          worst_node, std::abs(sig[6 * v + 2] + kRunoutRho * kRunoutG * (top - x(v, 2))) / scale);
    }
    const double err = std::abs(mean + kRunoutRho * kRunoutG * (top - x.col(2).mean())) / scale;
    (crest ? worst_crest : worst_toe) = std::max(crest ? worst_crest : worst_toe, err);
  }
  MESSAGE("element-mean sigma_zz + rho g (top - z), worst / rho g (H + D): crest ", worst_crest,
          ", toe ", worst_toe, "; at the stress nodes ", worst_node);
  // The element means are within 0.81% (crest) and 0.77% (toe) of the column's rho g (top - z)
  // here (the slope's shear reaches about one H from the face; the coarse mesh's error): 2%
  // leaves room and still fails for a wrong unit weight (50%), sign or stress-free start (100%).
  // The stress nodes' values carry the discontinuous field's jumps, 6.8% at worst: not checked.
  CHECK(worst_crest < 0.02);
  CHECK(worst_toe < 0.02);
  // Settlement at the crest's far end against the oedometer: L = H + D.
  double uz_top = 0;
  for (Index a = 0; a < space.num_nodes(); ++a)
    if (std::abs(space.nodes(a, 0) - xmax) < 1e-9 && std::abs(space.nodes(a, 1) - ymax) < 1e-9 &&
        std::abs(space.nodes(a, 2) - g.height) < 1e-9)
      uz_top = gs.displacement[3 * a + 2];
  const double L = g.height + g.foundation_depth;
  const double oedometer = -kRunoutRho * kRunoutG * L * L / (2 * M);
  MESSAGE("crest settlement ", uz_top, " m, oedometer ", oedometer, " m");
  // The oedometer is the column held on every side, the stiffest it can be: the corner 2 H
  // behind both crests settles at least that much, and a little more as the high ground spreads
  // towards the faces (a column free to spread sideways settles M / E = 1.35 times as much;
  // measured here 1.052).
  CHECK(-uz_top >= -oedometer * (1 - 1e-6));
  CHECK(-uz_top <= -oedometer * 1.10);
}

TEST_CASE("slope runout: from the gravity stress, RF = 1 stays and RF = 8 moves") {
  // FOS 3.23 on this mesh. Three steps of 0.05 s, remeshed before the second and third.
  std::vector<double> geo, free, fail;
  const double v_geo = runout_speeds(1.0, true, 3, 0.05, geo);
  const double v_free = runout_speeds(1.0, false, 3, 0.05, free);
  const double v_fail = runout_speeds(8.0, true, 3, 0.05, fail);
  MESSAGE("max speed RF 1 geostatic ", geo[0], " ", geo[1], " ", geo[2], "; stress-free ", free[0],
          " ", free[1], " ", free[2], "; RF 8 ", fail[0], " ", fail[1], " ", fail[2]);
  // Released stress-free, the slope falls elastically: speed ~ g dt in the first step, of the
  // order of the elastic wave's rho g H / E * c_p = 0.44 m/s. From the gravity stress the first
  // step is the static equilibrium again (the same mesh and supports: du = 0 up to the solver's
  // tolerance); the remeshed steps map the stress onto other elements, a small unbalance.
  // Measured: 1.4e-5 m/s after the first step (5e-5 of the stress-free 0.31 m/s), 0.013 and
  // 0.010 m/s after the remeshed ones (4% of the stress-free run's).
  CHECK(v_free > 0.2);
  CHECK(geo[0] < 1e-4);
  CHECK(v_geo < 0.1 * v_free);
  // RF = 8: the reduced soil cannot hold the slope, it accelerates (no equilibrium to ring about).
  CHECK(fail[2] > fail[1]);
  CHECK(fail[1] > fail[0]);
  CHECK(v_fail > 3 * v_geo);
}
