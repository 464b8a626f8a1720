// Rigid walls of the PFEM layer (pfem/rigid_wall.hpp): the candidate rule against its
// thresholds, held no-slip nodes, penetration checks, the projection of free particles, and a
// block dropped onto walls with the candidates rebuilt from geometry every step.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "coneflow/fem/incremental_solver.hpp"
#include "coneflow/material/elastic.hpp"
#include "coneflow/mesh/box.hpp"
#include "coneflow/pfem/rigid_wall.hpp"

using namespace coneflow;

namespace {

// The cube [0, 1]^3 (2 x 2 x 2 cells, P2: 125 nodes, 25 on each face) lifted by `lift`.
FeSpace<P2P1> lifted_cube(double lift) {
  FeSpace<P2P1> space = make_fe_space<P2P1>(
      box_mesh(Eigen::Vector3d(0, 0, lift), Eigen::Vector3d(1, 1, 1 + lift), 2, 2, 2));
  return space;
}

RigidWall floor_wall(WallKind kind = WallKind::Frictionless) {
  RigidWall w;
  w.point = Eigen::Vector3d::Zero();
  w.normal = Eigen::Vector3d::UnitZ();
  w.kind = kind;
  w.name = "floor";
  return w;
}

Vector uniform_velocity(const FeSpace<P2P1>& space, const Eigen::Vector3d& v) {
  Vector out(space.num_dofs());
  for (Index a = 0; a < space.num_nodes(); ++a) out.segment<3>(3 * a) = v;
  return out;
}

}  // namespace

TEST_CASE("Rigid wall: a node is a candidate when its motion in the step can reach the wall") {
  // Motion only (no size floor, safety 1): speed v = 2 m/s, dt = 0.05 s, v dt = 0.1 m. The
  // bottom face (25 nodes) at gap 0.09 is within reach, at 0.11 it is not; the next P2 layer is
  // 0.25 m higher.
  WallContactSettings motion;
  motion.safety = 1;
  motion.size_fraction = 0;
  const std::vector<RigidWall> walls{floor_wall()};
  for (double lift : {0.09, 0.11}) {
    const FeSpace<P2P1> space = lifted_cube(lift);
    const WallContacts c =
        wall_contacts(space, uniform_velocity(space, {0, 0, -2}), 0.05, walls, motion);
    CHECK(c.held.empty());
    CHECK(c.contacts.size() == (lift < 0.1 ? 25u : 0u));
    for (const NodeContact& k : c.contacts) {
      CHECK(k.gap == doctest::Approx(lift).epsilon(1e-12));
      CHECK(k.normal == Eigen::Vector3d::UnitZ());
      CHECK(k.wall == 0);
      CHECK(k.kind == ContactKind::Frictionless);
    }
  }
  // The acceleration term: at rest, a = 10 m/s^2 falls 1/2 a dt^2 = 0.0125 m in dt = 0.05 s; with
  // safety 2 the reach is 0.025 m.
  motion.safety = 2;
  motion.acceleration = 10;
  CHECK(wall_contacts(lifted_cube(0.024), Vector(), 0.05, walls, motion).contacts.size() == 25);
  CHECK(wall_contacts(lifted_cube(0.026), Vector(), 0.05, walls, motion).contacts.empty());
  // The size floor: the longest edge of the Kuhn cells is the cell diagonal, sqrt(3)/2 = 0.866 m,
  // so at rest the default floor reaches 0.433 m: the bottom face at 0.4 m is in, the layer
  // above (0.65 m) is out; a cube 10 m up is out whatever the default settings.
  {
    const FeSpace<P2P1> space = lifted_cube(0.4);
    CHECK(node_element_sizes(space).maxCoeff() == doctest::Approx(std::sqrt(3.0) / 2));
    CHECK(wall_contacts(space, Vector(), 0.05, walls).contacts.size() == 25);
    CHECK(wall_contacts(lifted_cube(0.45), Vector(), 0.05, walls).contacts.empty());
    CHECK(wall_contacts(lifted_cube(10), uniform_velocity(space, {0, 0, -2}), 0.05, walls)
              .contacts.empty());
  }
  // A node below the wall (crossed) is a candidate: the step puts it back.
  {
    const FeSpace<P2P1> space = lifted_cube(-0.01);
    motion.acceleration = 0;
    const WallContacts c = wall_contacts(space, Vector(), 0.05, walls, motion);
    REQUIRE(c.contacts.size() == 25);
    CHECK(c.contacts[0].gap == doctest::Approx(-0.01));
  }
  // A tilted wall through (0.5, 0.5, 0) with normal (0, 1, 1)/sqrt(2), cutting the cube: the
  // gap is (y + z - 0.5)/sqrt(2), lowest, -0.4/sqrt(2), on the edge y = 0, z = 0.1.
  {
    RigidWall tilted = floor_wall();
    tilted.point = Eigen::Vector3d(0.5, 0.5, 0);
    tilted.normal = Eigen::Vector3d(0, 1, 1).normalized();
    const FeSpace<P2P1> space = lifted_cube(0.1);
    const WallContacts c = wall_contacts(space, Vector(), 1, {tilted}, motion);
    double nearest = 1e300;
    for (Index a = 0; a < space.num_nodes(); ++a)
      nearest = std::min(nearest, tilted.gap(space.nodes.row(a).transpose()));
    CHECK(nearest == doctest::Approx(0.1 / std::sqrt(2.0) - 0.5 / std::sqrt(2.0)));
    // gap <= 0 for the nodes on the far side of the tilted plane: all of them are candidates
    // (at rest, no floor), the rest not.
    Index expected = 0;
    for (Index a = 0; a < space.num_nodes(); ++a)
      expected += tilted.gap(space.nodes.row(a).transpose()) <= 0 ? 1 : 0;
    CHECK(static_cast<Index>(c.contacts.size()) == expected);
    CHECK(expected > 0);
  }
}

TEST_CASE("Rigid wall: a no-slip wall holds the nodes on it and lists the approaching ones") {
  const FeSpace<P2P1> space = lifted_cube(0);
  const std::vector<RigidWall> walls{floor_wall(WallKind::NoSlip), floor_wall()};
  // Both walls are the floor: the no-slip one (index 0) holds the 25 base nodes, which then take
  // no entry of the frictionless one; the nodes up to 0.533 m (the 0.433 m floor plus 2 x 0.05 m
  // of motion: the P2 layers at 0.25 and 0.5 m) are listed for both, as NoSlip and
  // Frictionless candidates.
  const WallContacts c = wall_contacts(space, uniform_velocity(space, {0, 0, -1}), 0.05, walls);
  CHECK(c.held.size() == 25);
  for (const HeldNode& h : c.held) {
    CHECK(h.wall == 0);
    CHECK(space.nodes(h.node, 2) == 0);
    CHECK(std::none_of(c.contacts.begin(), c.contacts.end(),
                       [&](const NodeContact& k) { return k.node == h.node; }));
  }
  std::size_t near = 0;
  for (Index a = 0; a < space.num_nodes(); ++a)
    near += space.nodes(a, 2) > 0 && space.nodes(a, 2) <= 0.6 ? 1 : 0;
  CHECK(near > 25);
  CHECK(c.contacts.size() == 2 * near);
  for (const NodeContact& k : c.contacts) {
    CHECK(k.gap == doctest::Approx(space.nodes(k.node, 2)).epsilon(1e-14));
    CHECK(k.gap <= 0.5 + 1e-12);
    CHECK(k.kind == (k.wall == 0 ? ContactKind::NoSlip : ContactKind::Frictionless));
  }
}

TEST_CASE("Rigid wall: invalid walls and settings are reported") {
  RigidWall w = floor_wall();
  w.normal = Eigen::Vector3d::Zero();
  CHECK_THROWS_WITH_AS(w.validate(), doctest::Contains("RigidWall 'floor'.normal"), Error);
  w.normal = Eigen::Vector3d(0, 0, 2);
  CHECK_THROWS_WITH_AS(w.validate(), doctest::Contains("normal norm = 2"), Error);
  w.normal = Eigen::Vector3d::UnitZ();
  w.point = Eigen::Vector3d(0, std::numeric_limits<double>::quiet_NaN(), 0);
  CHECK_THROWS_WITH_AS(w.validate(), doctest::Contains("RigidWall 'floor'.point"), Error);
  const FeSpace<P2P1> space = lifted_cube(0);
  CHECK_THROWS_WITH_AS(wall_contacts(space, Vector(), 0.1, {w}), doctest::Contains(".point"), Error);
  WallContactSettings s;
  s.safety = 0;
  CHECK_THROWS_WITH_AS(wall_contacts(space, Vector(), 0.1, {floor_wall()}, s),
                       doctest::Contains("WallContactSettings.safety = 0"), Error);
  CHECK_THROWS_WITH_AS(wall_contacts(space, Vector(), 0.0, {floor_wall()}),
                       doctest::Contains("dt = 0"), Error);
  CHECK_THROWS_WITH_AS(wall_contacts(space, Vector::Zero(5), 0.1, {floor_wall()}),
                       doctest::Contains("velocity has 5 entries"), Error);
}

TEST_CASE("Rigid wall: penetration checks and the projection of free particles") {
  const std::vector<RigidWall> walls{floor_wall(), [] {
                                       RigidWall side;
                                       side.point = Eigen::Vector3d(2, 0, 0);
                                       side.normal = Eigen::Vector3d(-1, 0, 1).normalized();
                                       side.kind = WallKind::NoSlip;
                                       side.name = "slope";
                                       return side;
                                     }()};
  Eigen::Matrix<double, Eigen::Dynamic, 3> x(4, 3), v(4, 3);
  x << 1, 0, 0.5,    // admissible
      1, 1, -0.25,   // 0.25 below the floor
      3, 0, 0.5,     // (3 - 2 - 0.5)/sqrt(2) = 0.354 below the slope
      3, 0, -0.1;    // below both
  v << 0, 0, -1, 1, 0, -2, 1, 0, 0, 0, 0, 1;
  const WallPenetration worst = max_penetration(x, walls);
  CHECK(worst.point == 3);
  CHECK(worst.wall == 1);
  CHECK(worst.depth == doctest::Approx(1.1 / std::sqrt(2.0)));
  CHECK(penetrations(x, walls).size() == 4);  // rows 1, 2 and both walls of row 3
  CHECK(penetrations(x, walls, 0.3).size() == 2);  // 0.354 (row 2) and 0.778 (row 3, slope)
  CHECK(max_penetration(x.topRows(1), walls).point == -1);

  const Index moved = project_onto_walls(x, v, walls);
  CHECK(moved == 3);
  // Untouched point keeps its (falling) velocity.
  CHECK(x.row(0) == Eigen::RowVector3d(1, 0, 0.5));
  CHECK(v.row(0) == Eigen::RowVector3d(0, 0, -1));
  // Frictionless floor: back on z = 0, the normal velocity into the wall removed, the tangential kept.
  CHECK(x.row(1).isApprox(Eigen::RowVector3d(1, 1, 0)));
  CHECK(v.row(1).isApprox(Eigen::RowVector3d(1, 0, 0)));
  // No-slip slope: onto the plane along its normal, velocity gone.
  CHECK(walls[1].gap(x.row(2).transpose()) == doctest::Approx(0).scale(1));
  CHECK((x.row(2) - Eigen::RowVector3d(3, 0, 0.5)).normalized().isApprox(walls[1].normal.transpose()));
  CHECK(v.row(2).isZero(0));
  // The corner: admissible for both walls afterwards.
  for (const RigidWall& w : walls) CHECK(w.gap(x.row(3).transpose()) >= -1e-12);
  CHECK(v.row(3).isZero(0));  // it touched the no-slip slope
  CHECK(max_penetration(x, walls).depth <= 1e-12);
}

namespace {

using DropBody = IncrementalSolver<P2P1, Elastic>;

// A 0.5 m cube of E = 1e8 Pa, rho = 1000 kg/m^3 under g = 10 m/s^2 (weight 1250 N), released at
// rest 0.05 m above the floor with a sideways velocity vx. Each step: candidates from the walls
// (wall_contacts), the step, then max_penetration of the nodes; a node that crossed redoes the
// step from the saved body with the crossing nodes added (add_candidates).
struct DropRun {
  double worst_gap = 1;      // lowest end-of-step gap [m]
  int redos = 0;             // steps redone for a crossing
  double held_motion = 0;    // largest |du| of a node held (and not released) in its step [m]
  double mean_vx = 0;        // the mean sideways velocity at the end [m/s]
  Eigen::Vector3d force = Eigen::Vector3d::Zero();  // the floor's force at the end [N]
  double weight = 0;         // rho g V at the end [N]
};

DropRun drop(WallKind kind, double vx, const WallContactSettings& settings, int steps) {
  const double side = 0.5, rho = 1000, g = 10, dt = 0.02;
  DropBody body(make_fe_space<P2P1>(box_mesh(Eigen::Vector3d(0, 0, 0.05),
                                             Eigen::Vector3d(side, side, side + 0.05), 2, 2, 2)),
                Elastic(1e8, 0.3), rho);
  body.set_body_force(Eigen::Vector3d(0, 0, -rho * g));
  for (Index a = 0; a < body.space().num_nodes(); ++a) body.state().velocity[3 * a] = vx;
  const std::vector<RigidWall> walls{floor_wall(kind)};
  StepSettings step;
  step.dt = dt;
  Settings ipm;
  ipm.tol_gap_abs = ipm.tol_gap_rel = ipm.tol_feas = 1e-10;
  DropRun run;
  for (int k = 1; k <= steps; ++k) {
    WallContacts contacts = wall_contacts(body.space(), body.state().velocity, dt, walls, settings);
    const DropBody saved = body;
    StepReport r;
    for (int attempt = 0;; ++attempt) {
      REQUIRE(attempt < 20);
      body.set_contacts(contacts.contacts, contacts.held);
      r = body.step(step, 1, ipm);
      INFO("step " << k << ": " << r.info.brief_report());
      REQUIRE(r.advanced);
      const auto crossed = penetrations(body.space().nodes, walls, 1e-9 * side);
      if (crossed.empty()) break;
      body = saved;
      REQUIRE(add_candidates(contacts, body.space(), walls, crossed) > 0);
      ++run.redos;
    }
    run.worst_gap = std::min(run.worst_gap, -max_penetration(body.space(), walls).depth);
    for (const HeldNode& h : contacts.held)
      if (std::find(r.released_nodes.begin(), r.released_nodes.end(), h.node) == r.released_nodes.end())
        run.held_motion = std::max(run.held_motion, r.displacement_increment.segment<3>(3 * h.node).norm());
    run.force = r.wall_forces.empty() ? Eigen::Vector3d::Zero() : r.wall_forces[0];
  }
  double volume = 0, mass = 0;
  for (Index e = 0; e < body.space().num_elements(); ++e) volume += body.space().element_volume(e);
  run.weight = rho * g * volume;
  // Mean sideways velocity, lumped by the mass matrix row sums.
  for (Index e = 0; e < body.space().num_elements(); ++e) {
    const auto M = body.space().with_geometry(e, [](const auto& geo) { return element_scalar_mass<P2P1>(geo); });
    const auto& nodes = body.space().elements[static_cast<std::size_t>(e)];
    for (int a = 0; a < P2P1::displacement_nodes; ++a) {
      run.mean_vx += M.row(a).sum() * body.state().velocity[3 * nodes[a]];
      mass += M.row(a).sum();
    }
  }
  run.mean_vx /= mass;
  return run;
}

}  // namespace

TEST_CASE("Rigid wall: a block dropped sideways onto a no-slip floor stops; on a frictionless one it slides on") {
  // Falls for 4 steps (backward Euler: 0.04 m), lands in step 5. Sideways vx = 0.05 m/s.
  const WallContactSettings settings;
  const DropRun held = drop(WallKind::NoSlip, 0.05, settings, 30);
  const DropRun slid = drop(WallKind::Frictionless, 0.05, settings, 30);
  MESSAGE("no-slip: lowest gap " << held.worst_gap << " m, redos " << held.redos
                                 << ", held nodes' largest |du| " << held.held_motion
                                 << " m, final vx " << held.mean_vx << " m/s, floor force "
                                 << held.force.transpose() << " N (weight " << held.weight << ")");
  MESSAGE("frictionless: lowest gap " << slid.worst_gap << " m, redos " << slid.redos
                                      << ", final vx " << slid.mean_vx << " m/s, floor force "
                                      << slid.force.transpose() << " N");
  for (const DropRun* r : {&held, &slid}) {
    CHECK(r->worst_gap >= -1e-9 * 0.5);
    CHECK(r->redos == 0);  // the default window sees every landing node coming
    // At rest (vertically) the floor carries the weight, to the solver's tolerance.
    CHECK(std::abs(r->force[2] + r->weight) <= 1e-6 * r->weight);
  }
  // No-slip: held nodes do not move, the block has stopped and the floor's sideways force is 0
  // at rest. Frictionless: the floor takes no sideways force, the momentum is kept: vx stays.
  CHECK(held.held_motion == 0);
  CHECK(std::abs(held.mean_vx) <= 1e-6);
  CHECK(held.force.head<2>().norm() <= 1e-6 * held.weight);
  CHECK(slid.mean_vx == doctest::Approx(0.05).epsilon(1e-9));
  CHECK(slid.force.head<2>().norm() <= 1e-9 * slid.weight);
}

TEST_CASE("Rigid wall: a node the candidates missed is caught by the penetration check and the step redone") {
  // A window far too small (1e-6 of the motion, no size floor): the landing nodes are not
  // candidates, cross the floor, and the step is redone with them added; the block still never
  // ends below the floor and rests on its weight.
  WallContactSettings blind;
  blind.safety = 1e-6;
  blind.size_fraction = 0;
  const DropRun r = drop(WallKind::Frictionless, 0, blind, 25);
  MESSAGE("blind window: " << r.redos << " redos, lowest gap " << r.worst_gap << " m, force "
                           << r.force.transpose() << " N (weight " << r.weight << ")");
  CHECK(r.redos > 0);
  CHECK(r.worst_gap >= -1e-9 * 0.5);
  CHECK((r.force - Eigen::Vector3d(0, 0, -r.weight)).norm() <= 1e-6 * r.weight);
}
