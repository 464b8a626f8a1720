// Moving and frictional walls in the PFEM loop (pfem/rigid_wall.hpp, pfem/simulation.hpp): a
// block pushed along a floor by a wall at constant speed moves with it, the recorded forces
// and moments balance the weight, and the motion helpers.

#include <doctest/doctest.h>

#include <cmath>
#include <vector>

#include "coneflow/material/elastic.hpp"
#include "coneflow/mesh/box.hpp"
#include "coneflow/pfem/simulation.hpp"

using namespace coneflow;

namespace {

constexpr double kMwG = 9.81;

template <class Sim>
Eigen::Vector3d moving_test_centroid(const Sim& sim) {
  const TetraMesh& m = sim.body().space().mesh;
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  double volume = 0;
  for (Index t = 0; t < m.num_tetrahedra(); ++t) {
    const double v = tetra_volume(m, t);
    c += v * m.tet_vertices(t).colwise().mean().transpose();
    volume += v;
  }
  return c / volume;
}

}  // namespace

TEST_CASE("Moving wall: a block pushed along a floor at constant speed moves with it") {
  // The cube [0, 0.5]^3 on the floor z = 0; a pusher with normal +x starts 5 mm behind its
  // face x = 0 and moves at V = 0.5 m/s (RigidWall::motion), remeshing every step. Coulomb
  // floor (mu = 0.3): once the pusher has reached it the block moves at V and the pusher takes
  // mu N. Frictionless floor: nothing resists, the pusher's force dies out, and the block keeps
  // the little extra speed of its elastic rebound from the impact (it is never slower than
  // the wall, which cannot pass it).
  const double rho = 1000, side = 0.5, V = 0.5, gap0 = 0.005, dt = 0.02;
  const TetraMesh mesh = box_mesh({0, 0, 0}, {side, side, side}, 2, 2, 2);
  for (double mu : {0.0, 0.3}) {
    std::vector<RigidWall> walls = {
        plane_wall("floor", {0, 0, 0}, {0, 0, 1},
                         mu > 0 ? WallKind::Coulomb : WallKind::Frictionless, mu),
        plane_wall("pusher", {-gap0, 0, 0}, {1, 0, 0}, WallKind::Frictionless)};
    walls[1].motion = constant_velocity({V, 0, 0});
    SimulationSettings s;
    s.dt = dt;
    s.quiet = true;
    Simulation<P2P1, Elastic> sim(mesh, Elastic(1e8, 0.3), rho, {0, 0, -kMwG}, walls, s);
    double lowest_pusher = 1, lowest_floor = 1;
    sim.run(0.4, [&](const StepRecord& r) {
      const auto& x = sim.body().space().nodes;
      lowest_pusher = std::min(lowest_pusher, x.col(0).minCoeff() - (-gap0 + V * r.time));
      lowest_floor = std::min(lowest_floor, x.col(2).minCoeff());
    });
    const StepRecord& last = sim.history().back();
    const auto& v = sim.body().state().velocity;
    double worst_v = 0, mean_v = 0;
    for (Index a = 0; a < sim.body().space().num_nodes(); ++a) {
      worst_v = std::max(worst_v, std::abs(v[3 * a] - V));
      mean_v += v[3 * a] / static_cast<double>(sim.body().space().num_nodes());
    }
    const double weight = rho * kMwG * last.volume;
    MESSAGE("mu = " << mu << ": " << last.step << " steps, mean v_x " << mean_v << ", worst |v_x - V| " << worst_v
                    << " m/s; pusher force " << last.wall_forces[1].transpose() << " N, floor force "
                    << last.wall_forces[0].transpose() << " N (weight " << weight << " N); contact nodes "
                    << last.wall_contact_nodes[0] << " / " << last.wall_contact_nodes[1]
                    << "; lowest gaps " << lowest_floor << ", " << lowest_pusher << " m");
    // Tolerances: backward Euler takes the impact's elastic vibration down ~(omega dt)^-1 ~
    // 1/20 per step, but every step's remesh and mapping (a new interior, velocities and
    // stresses interpolated) starts a little of it again: the measured residue is ~1e-4.
    CHECK(lowest_floor >= -1e-7 * side);
    CHECK(lowest_pusher >= -1e-7 * side);
    CHECK(last.wall_forces[0][2] == doctest::Approx(-weight).epsilon(1e-3));
    CHECK(last.wall_contact_nodes[1] > 0);
    if (mu == 0) {
      CHECK(mean_v >= V * (1 - 1e-6));
      CHECK(mean_v <= V * (1 + 3e-3));
      CHECK(std::abs(last.wall_forces[1][0]) <= 1e-4 * weight);
    } else {
      CHECK(worst_v <= 1e-3 * V);
      CHECK(-last.wall_forces[1][0] == doctest::Approx(mu * -last.wall_forces[0][2]).epsilon(1e-3));
    }
    // Moments: at constant velocity the body's angular momentum does not change, so the
    // moments about the origin of the walls' forces on it balance its weight's:
    // sum_w (M_w + p_w x F_w) = x_c x (rho V g), p_w the wall's point at the step's end.
    Eigen::Vector3d walls_moment = Eigen::Vector3d::Zero();
    for (std::size_t w = 0; w < walls.size(); ++w)
      walls_moment += last.wall_moments[w] + walls[w].point_at(last.time).cross(last.wall_forces[w]);
    const Eigen::Vector3d gravity_moment =
        moving_test_centroid(sim).cross(Eigen::Vector3d(0, 0, -weight));
    MESSAGE("moments about the origin: walls " << walls_moment.transpose() << " N m, weight "
                                               << gravity_moment.transpose() << " N m");
    // The same residue of vibration (and the centroid of the remeshed volume vs the mass's).
    CHECK((walls_moment - gravity_moment).norm() <= 1e-3 * weight * side);
  }
}

TEST_CASE("Moving wall: motion helpers and invalid walls") {
  const auto lin = piecewise_linear_motion({0, 1, 3}, {Eigen::Vector3d::Zero(), Eigen::Vector3d(0, 0, 1),
                                                       Eigen::Vector3d(0, 0, 2)});
  CHECK(lin(-1)[2] == 0);
  CHECK(lin(0.5)[2] == doctest::Approx(0.5));
  CHECK(lin(2)[2] == doctest::Approx(1.5));
  CHECK(lin(5)[2] == 2);
  RigidWall w = plane_wall("lid", {0, 0, 1}, {0, 0, -1}, WallKind::NoSlip);
  w.motion = constant_velocity({0, 0, -0.1});
  CHECK(w.point_at(2)[2] == doctest::Approx(0.8));
  CHECK(w.step_displacement(1, 0.5)[2] == doctest::Approx(-0.05));
  CHECK(w.gap(Eigen::Vector3d(0, 0, 0.5), 2) == doctest::Approx(0.3));
  CHECK_THROWS_WITH_AS(piecewise_linear_motion({0, 0}, {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()}),
                       doctest::Contains("times[1]"), Error);
  RigidWall c = plane_wall("rough", {0, 0, 0}, {0, 0, 1}, WallKind::Coulomb, 0);
  CHECK_THROWS_WITH_AS(c.validate(), doctest::Contains("friction"), Error);
  RigidWall r = plane_wall("roller", {0, 0, 0}, {0, 1, 0}, WallKind::Roller);
  r.motion = constant_velocity({0, 1, 0});
  CHECK_THROWS_WITH_AS(r.validate(), doctest::Contains("Roller with a motion"), Error);
}
