// Coulomb friction on rigid walls (fem/contact.hpp, fem/contact_blocks.hpp): a block on an
// incline that sticks or slides at g (sin theta - mu cos theta), a block pushed along a rough
// base (sticking: the wall takes the push; sliding: mu times the normal force), the Coulomb
// block's condensed path, and walls that move.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include <Eigen/Geometry>

#include "coneflow/fem/contact.hpp"
#include "coneflow/fem/contact_blocks.hpp"
#include "coneflow/fem/incremental_solver.hpp"
#include "coneflow/material/elastic.hpp"
#include "coneflow/mesh/box.hpp"
#include "support/math_constants.hpp"

using namespace coneflow;

namespace {

// The cube of tests/fem/contact.test.cpp: side 0.5 m, 2 x 2 x 2 cells P2P1 (125 nodes),
// E = 1e8 Pa, rho = 1000 kg/m^3, g = 10 m/s^2, backward Euler with dt = 0.02 s (omega dt ~ 20
// for its lowest elastic mode: an elastic transient is taken down ~20x per step).
constexpr double kFrSide = 0.5, kFrRho = 1000, kFrG = 10, kFrYoung = 1e8, kFrDt = 0.02;
using FrBody = IncrementalSolver<P2P1, Elastic>;

// The cube [0, L]^3 turned by `angle` about y: its base lies on the plane through the origin
// with normal R e_z. Gravity stays vertical (-z).
FrBody friction_block(double angle, double poisson = 0.3) {
  const TetraMesh mesh =
      box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(kFrSide, kFrSide, kFrSide), 2, 2, 2);
  FeSpace<P2P1> space = make_fe_space<P2P1>(mesh);
  const Eigen::Matrix3d R = Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitY()).toRotationMatrix();
  for (Index a = 0; a < space.num_nodes(); ++a)
    space.nodes.row(a) = (R * space.nodes.row(a).transpose()).transpose();
  space.mesh.vertices = space.nodes.topRows(space.num_vertices());
  FrBody body(std::move(space), Elastic(kFrYoung, poisson), kFrRho);
  body.set_body_force(Eigen::Vector3d(0, 0, -kFrRho * kFrG));
  return body;
}

// Every node a candidate of the plane through the origin with normal n, of `kind` with
// friction `mu` (far nodes carry no force: the condition is geometric).
std::vector<NodeContact> friction_candidates(const FeSpace<P2P1>& space, const Eigen::Vector3d& n,
                                             ContactKind kind, double mu,
                                             const Eigen::Vector3d& wall_step = Eigen::Vector3d::Zero()) {
  std::vector<NodeContact> out;
  for (Index a = 0; a < space.num_nodes(); ++a) {
    NodeContact c;
    c.node = a;
    c.normal = n;
    c.gap = n.dot(space.nodes.row(a).transpose());
    c.kind = kind;
    c.friction = mu;
    c.wall_displacement = wall_step;
    out.push_back(c);
  }
  return out;
}

// Row sums of the consistent mass matrix (per node) [m^3].
Vector friction_mass_weights(const FeSpace<P2P1>& space) {
  Vector w = Vector::Zero(space.num_nodes());
  for (Index e = 0; e < space.num_elements(); ++e) {
    const auto M = space.with_geometry(e, [](const auto& g) { return element_scalar_mass<P2P1>(g); });
    const auto& nodes = space.elements[static_cast<std::size_t>(e)];
    for (int a = 0; a < P2P1::displacement_nodes; ++a) w[nodes[a]] += M.row(a).sum();
  }
  return w;
}

Eigen::Vector3d friction_mean(const Vector& w, const Vector& v) {
  Eigen::Vector3d m = Eigen::Vector3d::Zero();
  for (Index a = 0; a < w.size(); ++a) m += w[a] * v.segment<3>(3 * a);
  return m / w.sum();
}

// The default tolerances (1e-8): at 1e-10 the condensed path's refined residual stalls above
// its 1e-6 switch in some Coulomb solves and Automatic finishes them on the generic path.
Settings friction_ipm() { return Settings{}; }

StepSettings friction_step() {
  StepSettings step;
  step.dt = kFrDt;
  return step;
}

struct InclineRun {
  double velocity = 0;         // mean downslope velocity after the steps [m/s]
  double normal_velocity = 0;  // largest |mean velocity along n| over the steps [m/s]
  double lowest_gap = 1, highest_base_gap = 0;  // over the steps, of the nodes / base nodes [m]
  double worst_ratio = 0;      // largest | |F_t| / (mu F_n) - 1 | over steps 2.. (sliding)
  int passes = 0, most_passes = 0, iterations = 0, fallbacks = 0;
  Eigen::Vector3d force = Eigen::Vector3d::Zero();  // the last step's wall force [N]
};

InclineRun run_incline(double angle, ContactKind kind, double mu, int steps) {
  const Eigen::Vector3d n(std::sin(angle), 0, std::cos(angle));
  const Eigen::Vector3d g(0, 0, -kFrG);
  const Eigen::Vector3d down = (g - g.dot(n) * n).normalized();
  FrBody body = friction_block(angle);
  body.set_contacts(friction_candidates(body.space(), n, kind, mu));
  std::vector<Index> base;
  for (Index a = 0; a < body.space().num_nodes(); ++a)
    if (std::abs(n.dot(body.space().nodes.row(a).transpose())) <= 1e-12) base.push_back(a);
  InclineRun out;
  for (int k = 1; k <= steps; ++k) {
    const StepReport r = body.step(friction_step(), 1, friction_ipm());
    INFO("step " << k << ": " << r.info.brief_report());
    REQUIRE(r.advanced);
    out.passes += r.friction_passes;
    out.most_passes = std::max(out.most_passes, r.friction_passes);
    out.iterations += r.info.iterations;
    out.fallbacks += r.kkt_fallbacks;
    out.force = r.wall_forces[0];
    const double fn = -out.force.dot(n);
    const double ft = (out.force + fn * n).norm();
    if (k >= 2 && mu > 0) out.worst_ratio = std::max(out.worst_ratio, std::abs(ft / (mu * fn) - 1));
    const Eigen::VectorXd gaps = body.space().nodes * n;
    out.lowest_gap = std::min(out.lowest_gap, gaps.minCoeff());
    for (Index a : base) out.highest_base_gap = std::max(out.highest_base_gap, gaps[a]);
    const Eigen::Vector3d v = friction_mean(friction_mass_weights(body.space()), body.state().velocity);
    out.normal_velocity = std::max(out.normal_velocity, std::abs(v.dot(n)));
    out.velocity = v.dot(down);
  }
  return out;
}

}  // namespace

TEST_CASE("Friction: a block on a 30 degree incline slides at g (sin - mu cos), or sticks when tan < mu") {
  const double angle = coneflow_test::kPi / 6;
  const int steps = 20;
  const double t = steps * kFrDt;
  // Backward Euler: v_k = k a dt exactly for a constant acceleration a, so v_20 / t = a.
  // Sliding, every loaded base node slides downslope: its |t| = mu p, so the wall's tangential
  // force is mu times its normal force exactly (sums over nodes, whatever the P2 nodal
  // pressure distribution); the normal force is m g cos(theta) up to the elastic transient of
  // the first steps (~1e-3 of one step's momentum). Measured below; the bound is the brief's 1%.
  for (double mu : {0.0, 0.1, 0.3}) {
    const double a = kFrG * (std::sin(angle) - mu * std::cos(angle));
    const InclineRun r = run_incline(angle, mu > 0 ? ContactKind::Coulomb : ContactKind::Frictionless, mu, steps);
    MESSAGE("mu = " << mu << ": acceleration " << r.velocity / t << " m/s^2, closed form " << a
                    << "; |T|/(mu N) - 1 worst " << r.worst_ratio << "; lowest gap " << r.lowest_gap
                    << " m, highest base gap " << r.highest_base_gap << " m; friction passes "
                    << r.passes << " (most " << r.most_passes << " in a step), IPM iterations " << r.iterations);
    CHECK(r.velocity / t == doctest::Approx(a).epsilon(0.01));
    CHECK(r.fallbacks == 0);
    CHECK(r.lowest_gap >= -1e-8 * kFrSide);
    // No lift-off: the base stays on the incline to within the elastic give of P2 vertices
    // (~rho g L^2 / E = 2.5e-5 m). The associated cone (no slip estimate in the cost) lifts it
    // by mu * slip: measured 3.3 mm (mu = 0.1) and 5.7 mm (mu = 0.3) with that mutant, whose
    // acceleration stays within 0.5% (the 1% check alone would not see it).
    CHECK(r.highest_base_gap <= 2e-5);
    CHECK(r.normal_velocity <= 1e-3);
    if (mu > 0) CHECK(r.worst_ratio <= 1e-6);
  }
  // Sticking: tan(30 deg) = 0.577 < mu = 0.8. The block settles elastically within a few steps
  // (backward Euler takes the transient down ~20x per step) and is then at rest to the solver's
  // tolerance; frictionless it would be at 0.4 * 5 = 2 m/s.
  {
    const InclineRun r = run_incline(angle, ContactKind::Coulomb, 0.8, steps);
    MESSAGE("mu = 0.8: mean velocity after 20 steps " << r.velocity << " m/s; friction passes " << r.passes);
    CHECK(std::abs(r.velocity) <= 1e-7);
    CHECK(r.fallbacks == 0);
    // The wall carries the whole weight rho g V (its force is vertical).
    const double weight = kFrRho * kFrG * std::pow(kFrSide, 3);
    CHECK((r.force - Eigen::Vector3d(0, 0, -weight)).norm() <= 1e-3 * weight);
  }
}

namespace {

struct PushRun {
  Eigen::Vector3d force = Eigen::Vector3d::Zero();  // the base's force from the body, last step [N]
  double velocity = 0;          // mean x velocity after the steps [m/s]
  double worst_ratio = 0;       // sliding: largest | |F_t| / (mu F_n) - 1 | over steps 2..
  double volume = 0;            // the body's volume at the end [m^3]
  int fallbacks = 0;
};

// The cube on the rough horizontal base z = 0 (mu), pushed along +x by the body force
// `push` [N/m^3] on top of its weight (a uniform push: the base's resultant is what the
// test reads, exact whatever the P2 nodal distribution).
PushRun run_push(double mu, double push, int steps) {
  const Eigen::Vector3d n = Eigen::Vector3d::UnitZ();
  FrBody body = friction_block(0);
  body.set_body_force(Eigen::Vector3d(push, 0, -kFrRho * kFrG));
  body.set_contacts(friction_candidates(body.space(), n, ContactKind::Coulomb, mu));
  PushRun out;
  for (int k = 1; k <= steps; ++k) {
    const StepReport r = body.step(friction_step(), 1, friction_ipm());
    INFO("step " << k << ": " << r.info.brief_report());
    REQUIRE(r.advanced);
    out.fallbacks += r.kkt_fallbacks;
    out.force = r.wall_forces[0];
    if (k >= 2)
      out.worst_ratio = std::max(out.worst_ratio,
                                 std::abs(out.force.head<2>().norm() / (-mu * out.force[2]) - 1));
  }
  out.velocity = friction_mean(friction_mass_weights(body.space()), body.state().velocity)[0];
  for (Index e = 0; e < body.space().num_elements(); ++e) out.volume += body.space().element_volume(e);
  return out;
}

}  // namespace

TEST_CASE("Friction: a block pushed along a rough base: the base takes the push in stick, mu N in slip") {
  const double mu = 0.5, weight = kFrRho * kFrG * std::pow(kFrSide, 3);
  const int steps = 20;
  // Stick: push 0.9 mu W < mu W. At rest (the elastic transient is gone after 20 backward
  // Euler steps) the base's tangential force is the push, its normal force the weight, both
  // integrated on the current volume (the body force is, on the compressed block: -1.6e-5).
  // The velocity is the solver's tolerance (1e-8); sliding, it would be 0.4 mu g = 1 m/s.
  {
    const PushRun r = run_push(mu, 0.9 * mu * kFrRho * kFrG, steps);
    MESSAGE("stick: base force " << r.force.transpose() << " N (push " << 0.9 * mu * weight
                                 << " N, weight " << weight << " N), velocity " << r.velocity << " m/s");
    CHECK(r.fallbacks == 0);
    CHECK(std::abs(r.velocity) <= 1e-7);
    CHECK(r.force[0] == doctest::Approx(0.9 * mu * kFrRho * kFrG * r.volume).epsilon(1e-7));
    CHECK(r.force[2] == doctest::Approx(-kFrRho * kFrG * r.volume).epsilon(1e-7));
  }
  // Slip: push 2 mu W. Every loaded node slides along +x: the base takes mu N (exact, sums of
  // |t| = mu p) and N = W after the first step's transient; a = (2 mu W - mu W) / m = mu g.
  {
    const PushRun r = run_push(mu, 2 * mu * kFrRho * kFrG, steps);
    MESSAGE("slip: base force " << r.force.transpose() << " N (mu W = " << mu * weight
                                << " N); |T|/(mu N) - 1 worst " << r.worst_ratio << "; acceleration "
                                << r.velocity / (steps * kFrDt) << " m/s^2 (mu g = " << mu * kFrG << ")");
    CHECK(r.fallbacks == 0);
    CHECK(r.worst_ratio <= 1e-6);
    CHECK(r.force[0] == doctest::Approx(mu * weight).epsilon(1e-4));
    CHECK(r.velocity / (steps * kFrDt) == doctest::Approx(mu * kFrG).epsilon(1e-3));
  }
}

TEST_CASE("Friction: the Coulomb block keeps the step block-separable (condensed == generic)") {
  // A sliding step: the incline block after 3 steps at mu = 0.3, its next step's problem
  // solved by both Newton-system paths.
  const double angle = coneflow_test::kPi / 6;
  const Eigen::Vector3d n(std::sin(angle), 0, std::cos(angle));
  FrBody body = friction_block(angle);
  body.set_contacts(friction_candidates(body.space(), n, ContactKind::Coulomb, 0.3));
  for (int k = 0; k < 3; ++k) REQUIRE(body.step(friction_step(), 1, friction_ipm()).advanced);
  const StepProblem sp = body.build(friction_step(), 1);
  REQUIRE(sp.layout.contact.num_variables() == 3 * body.space().num_nodes());
  detail::CondensedKkt<backend::Default>::check_structure(sp.problem.P, sp.problem.A,
                                                          sp.problem.cones, sp.problem.blocks);
  // The generic path ends AlmostSolved here (dual residual 2e-7 > 1e-8): both are accepted by
  // IncrementalSolver, and du agrees to what the looser of the two residuals allows.
  Settings generic = friction_ipm(), condensed = friction_ipm();
  generic.kkt_method = KktMethod::Generic;
  condensed.kkt_method = KktMethod::Condensed;
  const Solution g = solve(sp.problem, generic);
  const Solution c = solve(sp.problem, condensed);
  INFO(g.info.brief_report());
  INFO(c.info.brief_report());
  REQUIRE((g.info.status == Status::Solved || g.info.status == Status::AlmostSolved));
  REQUIRE(c.info.status == Status::Solved);
  MESSAGE("Coulomb step: generic " << g.info.iterations << " iterations, condensed " << c.info.iterations);
  const Vector dug = step_displacement(sp.layout, body.dirichlet(), g.z);
  const Vector duc = step_displacement(sp.layout, body.dirichlet(), c.z);
  MESSAGE("condensed vs generic du: " << (dug - duc).norm() / duc.norm() << " relative");
  CHECK((dug - duc).norm() <= 1e-5 * duc.norm());
  // The cone rows' multipliers: z_k = e_k.du (the slip), checked on a base node that slides.
  const ContactLayout& CL = sp.layout.contact;
  const auto basis = tangent_basis(n);
  int checked = 0;
  for (Index k = 0; k < CL.num_contacts(); ++k) {
    const Index node = body.contacts()[static_cast<std::size_t>(k)].node;
    const Eigen::Vector3d du = duc.segment<3>(3 * node);
    if (du.norm() < 1e-6) continue;
    const Index row = CL.row[static_cast<std::size_t>(k)];
    CHECK(c.z[row + 1] == doctest::Approx(basis.first.dot(du)).epsilon(1e-6));
    CHECK(c.z[row + 2] == doctest::Approx(basis.second.dot(du)).epsilon(1e-6));
    ++checked;
  }
  CHECK(checked > 0);
}

TEST_CASE("Friction: a block pushed by a moving wall at constant speed moves with it") {
  // The cube on the floor z = 0; a wall with normal +x 5 mm behind its face x = 0 moves at
  // V = 0.5 m/s (10 mm per step: it reaches the block within the first step). On a Coulomb
  // floor the block then moves at V exactly and the pusher takes mu N, N the floor's force. On
  // a frictionless one nothing resists a constant speed: the pusher's force dies out, and the
  // block keeps the little extra speed its elastic rebound from the impact gave it (measured
  // +1.2e-3 V): it is never slower than the wall (which cannot pass it), and the wall touches
  // it again only if it is.
  const double V = 0.5, gap0 = 0.005;
  const Eigen::Vector3d step_move(V * kFrDt, 0, 0);
  const double weight = kFrRho * kFrG * std::pow(kFrSide, 3);
  for (double mu : {0.0, 0.4}) {
    FrBody body = friction_block(0);
    std::vector<NodeContact> contacts = friction_candidates(
        body.space(), Eigen::Vector3d::UnitZ(), mu > 0 ? ContactKind::Coulomb : ContactKind::Frictionless, mu);
    for (NodeContact c : friction_candidates(body.space(), Eigen::Vector3d::UnitX(),
                                             ContactKind::Frictionless, 0, step_move)) {
      c.gap += gap0;
      c.wall = 1;
      contacts.push_back(c);
    }
    body.set_contacts(contacts);
    StepReport r;
    double lowest = 1;
    const auto x0 = body.space().nodes;
    for (int k = 1; k <= 15; ++k) {
      r = body.step(friction_step(), 1, friction_ipm());
      INFO("step " << k << ": " << r.info.brief_report());
      REQUIRE(r.advanced);
      // The pusher's plane at the step's end: x = -gap0 + k V dt.
      lowest = std::min(lowest, body.space().nodes.col(0).minCoeff() - (-gap0 + k * V * kFrDt));
    }
    const double vx = friction_mean(friction_mass_weights(body.space()), body.state().velocity)[0];
    MESSAGE("mu = " << mu << ": block velocity " << vx << " m/s (wall " << V << "), pusher force "
                    << r.wall_forces[1].transpose() << " N, floor force " << r.wall_forces[0].transpose()
                    << " N, lowest gap to the pusher " << lowest << " m");
    CHECK(lowest >= -1e-8 * kFrSide);
    if (mu > 0) {
      CHECK(vx == doctest::Approx(V).epsilon(1e-6));
      CHECK(lowest <= 1e-6);  // it touches (the elastic give of the pushed face)
    } else {
      CHECK(vx >= V * (1 - 1e-9));
      CHECK(vx <= V * (1 + 2e-3));
    }
    CHECK(r.wall_forces[0][2] == doctest::Approx(-weight).epsilon(1e-4));
    if (mu == 0) {
      CHECK(std::abs(r.wall_forces[1][0]) <= 1e-6 * weight);
    } else {
      CHECK(-r.wall_forces[1][0] == doctest::Approx(mu * -r.wall_forces[0][2]).epsilon(1e-6));
    }
    // The block moved with the wall: 15 steps less the gap it closed, to the elastic give.
    const double travel = (body.space().nodes.col(0) - x0.col(0)).mean();
    CHECK(travel == doctest::Approx(15 * V * kFrDt - gap0).epsilon(1e-3));
  }
}

TEST_CASE("Friction: nodes held by a moving no-slip wall move with it") {
  // The cube's base held on a no-slip base that moves at V along x: the held nodes' increment
  // is the wall's (HeldNode::displacement), the block follows at V.
  const double V = 0.3;
  FrBody body = friction_block(0);
  std::vector<HeldNode> held;
  std::vector<NodeContact> contacts;
  for (Index a = 0; a < body.space().num_nodes(); ++a) {
    const double z = body.space().nodes(a, 2);
    if (std::abs(z) <= 1e-12) {
      HeldNode h{a, Eigen::Vector3d::UnitZ(), 0, 0};
      h.displacement = Eigen::Vector3d(V * kFrDt, 0, 0);
      held.push_back(h);
    } else {
      NodeContact c{a, Eigen::Vector3d::UnitZ(), z, ContactKind::NoSlip, 0};
      c.wall_displacement = Eigen::Vector3d(V * kFrDt, 0, 0);
      contacts.push_back(c);
    }
  }
  body.set_release_pulling(false);
  body.set_contacts(contacts, held);
  const auto x0 = body.space().nodes;
  for (int k = 1; k <= 10; ++k) REQUIRE(body.step(friction_step(), 1, friction_ipm()).advanced);
  for (const HeldNode& h : body.held_nodes())
    CHECK((body.space().nodes.row(h.node) - x0.row(h.node)).norm() ==
          doctest::Approx(10 * V * kFrDt).epsilon(1e-12));
  const double vx = friction_mean(friction_mass_weights(body.space()), body.state().velocity)[0];
  CHECK(vx == doctest::Approx(V).epsilon(1e-6));
}
