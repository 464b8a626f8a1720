// Rigid bodies of any shape as walls (pfem/rigid_wall.hpp with RigidWall::shape): the block on
// a 30 degree incline given as a triangulated surface slides at g (sin - mu cos) like the
// plane wall and sticks when tan < mu; a box body's candidates, crossings and projections.

#include <doctest/doctest.h>

#include <cmath>
#include <memory>
#include <vector>

#include <Eigen/Geometry>

#include "coneflow/fem/incremental_solver.hpp"
#include "coneflow/material/elastic.hpp"
#include "coneflow/mesh/box.hpp"
#include "coneflow/mesh/box_shape.hpp"
#include "coneflow/mesh/surface_shape.hpp"
#include "coneflow/pfem/rigid_wall.hpp"
#include "support/math_constants.hpp"

using namespace coneflow;

namespace {

// The block of tests/fem/contact_friction.test.cpp: the cube [0, 0.5]^3, 2 x 2 x 2 cells P2P1,
// E = 1e8 Pa, nu = 0.3, rho = 1000 kg/m^3, g = 10 m/s^2, dt = 0.02 s, turned by the incline's
// angle about y so its base lies on the plane through the origin with normal R e_z.
constexpr double kRbSide = 0.5, kRbRho = 1000, kRbG = 10, kRbDt = 0.02;
using RbBody = IncrementalSolver<P2P1, Elastic>;

RbBody rb_block(double angle) {
  const TetraMesh mesh = box_mesh(Eigen::Vector3d::Zero(), Eigen::Vector3d::Constant(kRbSide), 2, 2, 2);
  FeSpace<P2P1> space = make_fe_space<P2P1>(mesh);
  const Eigen::Matrix3d R = Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitY()).toRotationMatrix();
  for (Index a = 0; a < space.num_nodes(); ++a)
    space.nodes.row(a) = (R * space.nodes.row(a).transpose()).transpose();
  space.mesh.vertices = space.nodes.topRows(space.num_vertices());
  RbBody body(std::move(space), Elastic(1e8, 0.3), kRbRho);
  body.set_body_force(Eigen::Vector3d(0, 0, -kRbRho * kRbG));
  return body;
}

// The incline plane through the origin with unit normal n = (sin, 0, cos), as two triangles
// covering +-5 m along its in-plane axes e1 = (cos, 0, -sin), e2 = y (e1 x e2 = n: the
// right-hand rule points the triangles' normals to the material).
std::shared_ptr<const RigidShape> rb_incline_surface(double angle) {
  const Eigen::Vector3d e1(std::cos(angle), 0, -std::sin(angle)), e2 = Eigen::Vector3d::UnitY();
  SurfaceMesh m;
  m.vertices.resize(4, 3);
  m.vertices.row(0) = (-5 * e1 - 5 * e2).transpose();
  m.vertices.row(1) = (5 * e1 - 5 * e2).transpose();
  m.vertices.row(2) = (5 * e1 + 5 * e2).transpose();
  m.vertices.row(3) = (-5 * e1 + 5 * e2).transpose();
  m.triangles.resize(2, 3);
  m.triangles << 0, 1, 2, 0, 2, 3;
  return std::make_shared<SurfaceShape>(m, "incline");
}

struct RbRun {
  double velocity = 0;    // mean downslope velocity after the steps [m/s]
  double lowest_gap = 1;  // over the steps and nodes, the wall's exact gap [m]
  int passes = 0;         // friction passes over the steps
  Eigen::Vector3d force = Eigen::Vector3d::Zero();  // last step's wall force [N]
};

// `steps` steps with the candidates chosen by wall_contacts each step from the wall's geometry
// (as the Simulation does), the lowest exact gap recorded after each.
RbRun rb_run_incline(double angle, const RigidWall& wall, int steps) {
  const Eigen::Vector3d n(std::sin(angle), 0, std::cos(angle));
  const Eigen::Vector3d g(0, 0, -kRbG);
  const Eigen::Vector3d down = (g - g.dot(n) * n).normalized();
  RbBody body = rb_block(angle);
  WallContactSettings cs;
  cs.acceleration = kRbG;
  StepSettings ss;
  ss.dt = kRbDt;
  RbRun out;
  for (int k = 1; k <= steps; ++k) {
    const double t = (k - 1) * kRbDt;
    WallContacts wc = wall_contacts(body.space(), body.state().velocity, kRbDt, {wall}, cs, t);
    body.set_contacts(wc.contacts, wc.held);
    const StepReport r = body.step(ss, 1, Settings{});
    INFO("step " << k << ": " << r.info.brief_report());
    REQUIRE(r.advanced);
    out.passes += r.friction_passes;
    out.force = r.wall_forces[0];
    for (Index a = 0; a < body.space().num_nodes(); ++a)
      out.lowest_gap = std::min(out.lowest_gap, wall.gap(body.space().nodes.row(a).transpose(), t + kRbDt));
  }
  // Mass-weighted mean velocity: every node of this uniform-density block weighs alike in the
  // mean of P2 nodal velocities only up to the P2 mass lumping, so use the momentum of the
  // consistent mass instead: the row sums of the mass matrix.
  Vector w = Vector::Zero(body.space().num_nodes());
  for (Index e = 0; e < body.space().num_elements(); ++e) {
    const auto M = body.space().with_geometry(e, [](const auto& geo) { return element_scalar_mass<P2P1>(geo); });
    const auto& nodes = body.space().elements[static_cast<std::size_t>(e)];
    for (int a = 0; a < P2P1::displacement_nodes; ++a) w[nodes[a]] += M.row(a).sum();
  }
  Eigen::Vector3d v = Eigen::Vector3d::Zero();
  for (Index a = 0; a < w.size(); ++a) v += w[a] * body.state().velocity.segment<3>(3 * a);
  out.velocity = (v / w.sum()).dot(down);
  return out;
}

RigidWall rb_wall(WallKind kind, double mu, std::shared_ptr<const RigidShape> shape, double angle) {
  RigidWall w;
  w.name = shape ? "incline surface" : "incline plane";
  w.normal = Eigen::Vector3d(std::sin(angle), 0, std::cos(angle));
  w.kind = kind;
  w.friction = mu;
  w.shape = std::move(shape);
  return w;
}

}  // namespace

TEST_CASE("Rigid bodies: the incline as a triangulated surface slides at g (sin - mu cos) like the plane") {
  const double angle = coneflow_test::kPi / 6;
  const int steps = 20;
  const double t = steps * kRbDt;
  const auto surface = rb_incline_surface(angle);
  // Backward Euler: v_20 = 20 a dt for a constant acceleration a. The brief's 1%; the surface
  // must give what the plane gives: its gaps and normals differ from the plane's by rounding
  // (the nearest point of a face is a barycentric combination), measured below.
  for (double mu : {0.0, 0.3}) {
    const WallKind kind = mu > 0 ? WallKind::Coulomb : WallKind::Frictionless;
    const double a = kRbG * (std::sin(angle) - mu * std::cos(angle));
    const RbRun on_surface = rb_run_incline(angle, rb_wall(kind, mu, surface, angle), steps);
    MESSAGE("mu = " << mu << ": surface " << on_surface.velocity / t << " m/s^2, closed form "
                    << a << "; lowest gap " << on_surface.lowest_gap << " m; friction passes "
                    << on_surface.passes);
    CHECK(on_surface.velocity / t == doctest::Approx(a).epsilon(0.01));
    if (mu == 0) {  // the plane wall (tests/fem/contact_friction.test.cpp does mu > 0 on planes)
      const RbRun on_plane = rb_run_incline(angle, rb_wall(kind, mu, nullptr, angle), steps);
      MESSAGE("the plane: " << on_plane.velocity / t << " m/s^2");
      CHECK(on_surface.velocity == doctest::Approx(on_plane.velocity).epsilon(1e-6));  // IPM tolerance 1e-8
    }
    // No node on the wrong side beyond the IPM's tolerance on the gap (~1e-8 of the size).
    CHECK(on_surface.lowest_gap >= -1e-8 * kRbSide);
  }
  // Sticking: tan(30 deg) = 0.577 < mu = 0.8: at rest to the solver's tolerance (frictionless it
  // would move at 2 m/s), the wall carrying the weight.
  const RbRun stuck = rb_run_incline(angle, rb_wall(WallKind::Coulomb, 0.8, surface, angle), steps);
  MESSAGE("mu = 0.8 on the surface: velocity after 20 steps " << stuck.velocity << " m/s");
  CHECK(std::abs(stuck.velocity) <= 1e-7);
  const double weight = kRbRho * kRbG * std::pow(kRbSide, 3);
  CHECK((stuck.force - Eigen::Vector3d(0, 0, -weight)).norm() <= 1e-3 * weight);
}

TEST_CASE("Rigid bodies: a moving box's candidates, crossings and projections use its nearest faces") {
  // A box [-1, 1] x [-1, 1] x [0, 1] moving at (0, 0, -0.5) m/s (a footing going down).
  RigidWall footing;
  footing.name = "footing";
  footing.kind = WallKind::Frictionless;
  footing.shape = std::make_shared<BoxShape>(Eigen::Vector3d(0, 0, 0.5), Eigen::Vector3d(1, 1, 0.5));
  footing.motion = constant_velocity(Eigen::Vector3d(0, 0, -0.5));
  // At t = 1 the box is [-1, 1]^2 x [-0.5, 0.5]. Points: below its base, beside it, inside
  // near the base and inside near the side.
  Eigen::Matrix<double, Eigen::Dynamic, 3> x(4, 3);
  x << 0.2, 0.1, -0.6, 1.3, 0, 0, 0.2, 0.1, -0.45, 0.95, 0, 0.1;
  const double t = 1;
  CHECK(footing.gap(x.row(0).transpose(), t) == doctest::Approx(0.1));
  CHECK(footing.gap(x.row(1).transpose(), t) == doctest::Approx(0.3));
  const SurfacePoint base = footing.contact_point(x.row(2).transpose(), t);
  CHECK(base.gap == doctest::Approx(-0.05));
  CHECK(base.normal == Eigen::Vector3d(0, 0, -1));
  CHECK(base.point.isApprox(Eigen::Vector3d(0.2, 0.1, -0.5)));
  const std::vector<WallPenetration> in = penetrations(x, {footing}, 0, t);
  REQUIRE(in.size() == 2);
  CHECK(in[0].point == 2);
  CHECK(in[0].depth == doctest::Approx(0.05));
  CHECK(in[1].point == 3);
  CHECK(in[1].depth == doctest::Approx(0.05));
  // Free particles inside go to the nearest face, their velocity into the box removed relative
  // to its own (-0.5 m/s down, from motion(t) - motion(t - dt) over dt).
  Eigen::Matrix<double, Eigen::Dynamic, 3> v = Eigen::Matrix<double, Eigen::Dynamic, 3>::Zero(4, 3);
  v.row(2) << 0, 0, 1;   // moving up into the base
  v.row(3) << -1, 0, 0;  // moving in through the side
  CHECK(project_onto_walls(x, v, {footing}, t, 0.1) == 2);
  CHECK(x.row(2).isApprox(Eigen::RowVector3d(0.2, 0.1, -0.5)));
  CHECK(x.row(3).isApprox(Eigen::RowVector3d(1, 0, 0.1)));
  CHECK(v.row(2).isApprox(Eigen::RowVector3d(0, 0, -0.5)));
  CHECK(v.row(3).norm() <= 1e-15);
  CHECK(max_penetration(x, {footing}, t).depth <= 1e-15);
  // A body cannot be a roller.
  RigidWall bad = footing;
  bad.kind = WallKind::Roller;
  bad.motion = nullptr;
  CHECK_THROWS_WITH_AS(bad.validate(), doctest::Contains("Roller with a shape"), Error);
}
