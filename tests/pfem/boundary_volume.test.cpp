// conserve_boundary_volume (pfem/boundary_volume.hpp): the free boundary vertices take the volume
// a step's quadratic displacement swept between them, which straight elements would drop.
#include <doctest/doctest.h>

#include <cmath>
#include <vector>

#include "coneflow/material/bingham.hpp"
#include "coneflow/mesh/box.hpp"
#include "coneflow/pfem/boundary_volume.hpp"
#include "coneflow/pfem/simulation.hpp"

using namespace coneflow;

namespace {

template <class Order>
double space_volume(FeSpace<Order> space, ElementMap map) {
  space.element_map = map;
  double v = 0;
  for (Index e = 0; e < space.num_elements(); ++e) v += space.element_volume(e);
  return v;
}

// A smooth displacement of the unit cube with a quadratic part on every face (amplitude a [m]).
Vector bulging_field(const FeSpace<P2P1>& space, double a) {
  Vector du(space.num_dofs());
  for (Index n = 0; n < space.num_nodes(); ++n) {
    const Eigen::Vector3d x = space.nodes.row(n).transpose();
    // Each component bulges one pair of opposite faces, one face more than the other (a field
    // whose quadratic part is the same on both faces of a pair would sweep no net volume).
    du[3 * n + 0] = a * x[0] * x[1] * (1 - x[1]);
    du[3 * n + 1] = a * (0.5 + x[1]) * x[2] * (1 - x[2]);
    du[3 * n + 2] = a * x[2] * x[0] * (1 - x[0]) + 0.2 * a * x[1];
  }
  return du;
}

}  // namespace

TEST_CASE("conserve_boundary_volume: the straight body gets the curved body's volume back") {
  FeSpace<P2P1> space = make_fe_space<P2P1>(box_mesh({0, 0, 0}, {1, 1, 1}, 3, 3, 3));
  const double a = 1e-3;
  const Vector du = bulging_field(space, a);
  space.displace(du);
  const double curved = space_volume(space, ElementMap::Curved);
  const double straight = space_volume(space, ElementMap::Straight);
  // The field's quadratic part moves the curved boundary out of the straight one by O(a).
  REQUIRE(std::abs(curved - straight) > 1e-4 * a);

  FeSpace<P2P1> corrected = space;
  const std::vector<bool> all(static_cast<std::size_t>(space.num_vertices()), true);
  const BoundaryVolumeCorrection c = conserve_boundary_volume(corrected, du, all);
  // The swept volume is the exact integral of the quadratic part over the straight faces: the
  // curved-minus-straight volume to first order in a (the rest is O(a^2) = 1e-6 relative).
  CHECK(c.swept_volume == doctest::Approx(curved - straight).epsilon(2e-3));
  // A cube's corner normal projects 1/sqrt3 of its faces' area, an edge's 1/sqrt2, above the
  // half that marks a fold: every vertex with a share moves and the whole swept volume is added.
  // (Vertices whose faces swept nothing, e.g. inside the face x = 0 where du_x = 0, stay.)
  CHECK(c.moved_vertices > 0);
  CHECK(c.moved_vertices <= 56);  // the 4^3 - 2^3 boundary vertices of the 3 x 3 x 3 cube
  CHECK(c.added_volume == doctest::Approx(c.swept_volume).epsilon(1e-12));
  const double after = space_volume(corrected, ElementMap::Straight);
  MESSAGE("curved - straight " << curved - straight << " m^3, swept " << c.swept_volume
                               << ", added " << c.added_volume << ", after - curved "
                               << after - curved << ", largest move " << c.largest_move);
  CHECK(after - straight == doctest::Approx(c.added_volume).epsilon(2e-3));
  CHECK(std::abs(after - curved) < 0.5 * std::abs(curved - straight));
  CHECK(corrected.mesh.vertices == corrected.nodes.topRows(corrected.num_vertices()));

  // An affine displacement has no quadratic part: nothing to give back, nothing moves.
  FeSpace<P2P1> affine = make_fe_space<P2P1>(box_mesh({0, 0, 0}, {1, 1, 1}, 2, 2, 2));
  Vector lin(affine.num_dofs());
  for (Index n = 0; n < affine.num_nodes(); ++n)
    lin.segment<3>(3 * n) = Eigen::Vector3d(0.01 * affine.nodes(n, 1), 0.002, -0.003 * affine.nodes(n, 0));
  affine.displace(lin);
  const Eigen::MatrixXd before = affine.nodes;
  const std::vector<bool> every(static_cast<std::size_t>(affine.num_vertices()), true);
  const BoundaryVolumeCorrection none = conserve_boundary_volume(affine, lin, every);
  CHECK(std::abs(none.swept_volume) < 1e-15);
  CHECK((affine.nodes - before).norm() < 1e-15);

  // No movable vertex: nothing moves, and the swept volume is still reported.
  FeSpace<P2P1> held = space;
  const BoundaryVolumeCorrection kept =
      conserve_boundary_volume(held, du, std::vector<bool>(all.size(), false));
  CHECK(kept.moved_vertices == 0);
  CHECK(kept.added_volume == 0);
  CHECK(held.nodes == space.nodes);
  CHECK(kept.swept_volume == doctest::Approx(c.swept_volume).epsilon(1e-14));

  CHECK_THROWS_AS(conserve_boundary_volume(held, du, std::vector<bool>(3, true)), Error);
}

// The coarse Bingham slump of examples/slump (a quarter of a 0.1 m high, 0.05 m radius column
// is about a 2 x 2 x 4 box here, with rollers on its two symmetry planes and a no-slip base),
// tau_y / (rho g H) = 0.1: without the correction it loses about 0.3% of its volume a step (the
// slump measured 3.2% in 12 steps), with it the step's own error is left.
TEST_CASE("Simulation keeps a slumping Bingham block's volume with conserve_boundary_volume") {
  const TetraMesh mesh = box_mesh({0, 0, 0}, {0.05, 0.05, 0.1}, 2, 2, 4);
  const Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  const std::vector<RigidWall> walls = {
      plane_wall("base", origin, Eigen::Vector3d::UnitZ(), WallKind::NoSlip),
      plane_wall("x = 0", origin, Eigen::Vector3d::UnitX(), WallKind::Roller),
      plane_wall("y = 0", origin, Eigen::Vector3d::UnitY(), WallKind::Roller)};
  auto run = [&](bool conserve) {
    SimulationSettings s;
    s.dt = 0.02;
    s.quiet = true;
    s.checkpoint_interval = 0;
    s.conserve_boundary_volume = conserve;
    Simulation<P2P1, Bingham> sim(mesh, Bingham(150, 200, 1e6), 1500, {0, 0, -9.81}, walls, s);
    sim.run(0.2);
    double worst = 0;
    for (const StepRecord& r : sim.history()) worst = std::max(worst, std::abs(r.volume_change));
    return worst;
  };
  const double with = run(true), without = run(false);
  MESSAGE("largest |volume change| over 10 steps: " << with << " with the correction, "
                                                    << without << " without");
  CHECK(without > 5e-3);  // the straight geometry's loss is real at this size
  CHECK(with < 0.3 * without);  // measured 0.0049 against 0.025
}
