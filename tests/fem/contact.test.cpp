// Unilateral contact with rigid planes in the step problem (fem/contact.hpp): a block dropped
// onto a frictionless floor, a block sliding down a frictionless incline against the closed
// form, a block held by a no-slip base, lift-off, and the condensed KKT path on contact blocks.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "coneflow/fem/contact.hpp"
#include "coneflow/fem/incremental_solver.hpp"
#include "coneflow/material/drucker_prager.hpp"
#include "coneflow/material/elastic.hpp"
#include "coneflow/mesh/box.hpp"
#include "support/math_constants.hpp"

using namespace coneflow;

namespace {

// A cube of side 0.5 m (2 x 2 x 2 cells, P2P1: 125 nodes), E = 1e8 Pa, rho = 1000 kg/m^3 under
// g = 10 m/s^2. Its weight is 1250 N; its lowest vertical mode has omega ~ pi c / (2 L) ~ 1e3
// rad/s (c = sqrt(E / rho) = 316 m/s), so dt = 0.02 s gives omega dt ~ 20 and backward Euler
// (theta = 1) takes the elastic vibration down by ~1 / (omega dt) per step: the block comes to
// rest within a few steps of landing.
constexpr double kSide = 0.5, kRho = 1000, kGravity = 10, kYoungWall = 1e8, kDtWall = 0.02;
using WallBody = IncrementalSolver<P2P1, Elastic>;

// The cube [0, L]^3 turned by `angle` about y and then lifted by `lift` along the turned z
// axis: its bottom face lies on the plane through the origin with normal R e_z, `lift` above it.
WallBody wall_block(double angle, double lift, double poisson = 0.3) {
  const TetraMesh mesh =
      box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(kSide, kSide, kSide), 2, 2, 2);
  FeSpace<P2P1> space = make_fe_space<P2P1>(mesh);
  const Eigen::Matrix3d R = Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitY()).toRotationMatrix();
  for (Index a = 0; a < space.num_nodes(); ++a)
    space.nodes.row(a) = (R * (space.nodes.row(a).transpose() + lift * Eigen::Vector3d::UnitZ())).transpose();
  space.mesh.vertices = space.nodes.topRows(space.num_vertices());
  WallBody body(std::move(space), Elastic(kYoungWall, poisson), kRho);
  body.set_body_force(Eigen::Vector3d(0, 0, -kRho * kGravity));
  return body;
}

// Every node a candidate of the plane through the origin with normal n (far ones carry p = 0:
// the condition is on geometry, not on node numbers).
std::vector<NodeContact> plane_candidates(const FeSpace<P2P1>& space, const Eigen::Vector3d& n,
                                          ContactKind kind = ContactKind::Frictionless) {
  std::vector<NodeContact> out;
  for (Index a = 0; a < space.num_nodes(); ++a) {
    NodeContact c;
    c.node = a;
    c.normal = n;
    c.gap = n.dot(space.nodes.row(a).transpose());
    c.kind = kind;
    c.wall = 0;
    out.push_back(c);
  }
  return out;
}

double lowest_gap(const FeSpace<P2P1>& space, const Eigen::Vector3d& n) {
  return (space.nodes * n).minCoeff();
}

double body_volume(const FeSpace<P2P1>& space) {
  double v = 0;
  for (Index e = 0; e < space.num_elements(); ++e) v += space.element_volume(e);
  return v;
}

// Row sums of the consistent mass matrix on the current geometry (per node) [m^3]: the weights
// of the discrete momentum, sum_a w_a v_a.
Vector mass_weights(const FeSpace<P2P1>& space) {
  Vector w = Vector::Zero(space.num_nodes());
  for (Index e = 0; e < space.num_elements(); ++e) {
    const auto M = space.with_geometry(e, [](const auto& g) { return element_scalar_mass<P2P1>(g); });
    const auto& nodes = space.elements[static_cast<std::size_t>(e)];
    for (int a = 0; a < P2P1::displacement_nodes; ++a) w[nodes[a]] += M.row(a).sum();
  }
  return w;
}

Eigen::Vector3d mean_velocity(const Vector& w, const Vector& v) {
  Eigen::Vector3d m = Eigen::Vector3d::Zero();
  for (Index a = 0; a < w.size(); ++a) m += w[a] * v.segment<3>(3 * a);
  return m / w.sum();
}

Settings tight_ipm() {
  Settings ipm;
  ipm.tol_gap_abs = ipm.tol_gap_rel = ipm.tol_feas = 1e-10;
  return ipm;
}

StepSettings backward_euler() {
  StepSettings step;
  step.dt = kDtWall;
  step.theta1 = step.theta2 = 1;
  return step;
}

}  // namespace

TEST_CASE("Contact: a block dropped onto a frictionless floor never penetrates and rests on its weight") {
  // Released 0.05 m above z = 0 at rest: backward Euler's free fall z_k = g dt^2 k (k+1) / 2
  // reaches the floor in step 5 (0.06 m), so steps 1-4 fly and step 5 lands.
  const Eigen::Vector3d n = Eigen::Vector3d::UnitZ();
  WallBody body = wall_block(0, 0.05);
  body.set_contacts(plane_candidates(body.space(), n));
  const StepSettings step = backward_euler();
  const Settings ipm = tight_ipm();
  double worst_gap = 1;
  int iterations = 0;
  Eigen::Vector3d force = Eigen::Vector3d::Zero();
  for (int k = 1; k <= 30; ++k) {
    const StepReport r = body.step(step, 1, ipm);
    INFO("step " << k << ": " << r.info.brief_report());
    REQUIRE(r.advanced);
    CHECK(r.kkt_fallbacks == 0);
    REQUIRE(r.wall_forces.size() == 1);
    force = r.wall_forces[0];
    iterations = std::max(iterations, r.info.iterations);
    worst_gap = std::min(worst_gap, lowest_gap(body.space(), n));
    if (k <= 4) {
      // In flight: no contact force, the scheme's free fall exactly.
      CHECK(force.norm() <= 1e-9 * kRho * kGravity * std::pow(kSide, 3));
      CHECK(lowest_gap(body.space(), n) ==
            doctest::Approx(0.05 - kGravity * kDtWall * kDtWall * k * (k + 1) / 2).epsilon(1e-9));
    }
  }
  // The cone row's multiplier is the end gap: interior-point iterates keep it > 0, the dual
  // residual (1e-10 relative) is what can leave it below. 1e-9 of the block size.
  MESSAGE("lowest end-of-step gap over 30 steps: " << worst_gap << " m; most IPM iterations in a step "
                                                     << iterations);
  CHECK(worst_gap >= -1e-9 * kSide);
  // At rest the floor carries the weight: rho g V with V the current volume (the body force is
  // integrated on the current, compressed geometry). 25 steps after landing the vibration is
  // down by ~20^-25; what is left is the solver's tolerance (1e-10).
  const double weight = kRho * kGravity * body_volume(body.space());
  MESSAGE("floor force at rest " << force.transpose() << " N, weight " << weight << " N");
  CHECK((force - Eigen::Vector3d(0, 0, -weight)).norm() <= 1e-6 * weight);
  // The nodes on the floor really are on it (gap ~0), the block did not bounce away.
  CHECK(std::abs(lowest_gap(body.space(), n)) <= 1e-9 * kSide);
}

TEST_CASE("Contact: a block slides down a frictionless 30 degree incline at g sin(theta)") {
  const double angle = coneflow_test::kPi / 6;
  const Eigen::Vector3d n(std::sin(angle), 0, std::cos(angle));  // R e_z for R about y
  const Eigen::Vector3d g(0, 0, -kGravity);
  const Eigen::Vector3d down = (g - g.dot(n) * n).normalized();
  WallBody body = wall_block(angle, 0);
  body.set_contacts(plane_candidates(body.space(), n));
  const StepSettings step = backward_euler();
  const Settings ipm = tight_ipm();
  Eigen::Vector3d start = Eigen::Vector3d::Zero();
  {
    const Vector w = mass_weights(body.space());
    for (Index a = 0; a < w.size(); ++a) start += w[a] * body.space().nodes.row(a).transpose();
    start /= w.sum();
  }
  const int steps = 25;
  double worst_momentum = 0, worst_gap = 1;
  StepReport last;
  for (int k = 1; k <= steps; ++k) {
    // Discrete momentum: with the mass matrix of the step's start geometry, rho M (v_{n+1} -
    // v_n) / dt = f_ext + the wall forces, and a frictionless wall's force is along n. So the
    // downslope mean velocity gains exactly g sin(theta) dt per step (to the solver's 1e-10).
    const Vector w = mass_weights(body.space());
    const Eigen::Vector3d before = mean_velocity(w, body.state().velocity);
    last = body.step(step, 1, ipm);
    INFO("step " << k << ": " << last.info.brief_report());
    REQUIRE(last.advanced);
    const Eigen::Vector3d after = mean_velocity(w, body.state().velocity);
    worst_momentum = std::max(
        worst_momentum, std::abs((after - before).dot(down) / (kGravity * std::sin(angle) * kDtWall) - 1));
    worst_gap = std::min(worst_gap, lowest_gap(body.space(), n));
    // Every node's force is along n and pushes (the wall takes -p n, p >= 0).
    for (const Eigen::Vector3d& f : last.contact_forces) {
      CHECK((f - f.dot(n) * n).norm() <= 1e-12 * (1 + f.norm()));
      CHECK(f.dot(n) <= 1e-9);
    }
  }
  MESSAGE("downslope momentum gain per step vs g sin(theta) dt: worst relative error " << worst_momentum);
  CHECK(worst_momentum <= 1e-7);
  CHECK(worst_gap >= -1e-9 * kSide);
  // Displacement of the mass centre down the slope: backward Euler's v_k = k a dt gives
  // s_k = a dt^2 k (k + 1) / 2, the closed form a t^2 / 2 times (1 + 1/k): first order in dt.
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  {
    const Vector w = mass_weights(body.space());
    for (Index a = 0; a < w.size(); ++a) centre += w[a] * body.space().nodes.row(a).transpose();
    centre /= w.sum();
  }
  const double a = kGravity * std::sin(angle), t = steps * kDtWall;
  const double s = (centre - start).dot(down);
  MESSAGE("downslope travel " << s << " m; backward Euler " << a * kDtWall * kDtWall * steps * (steps + 1) / 2
                              << " m; closed form a t^2/2 = " << 0.5 * a * t * t << " m");
  // The mass centre moves with the mean velocity only up to the change of the weights with the
  // geometry (elastic strain ~ rho g L / E = 5e-5): 1e-4 relative.
  CHECK(s == doctest::Approx(a * kDtWall * kDtWall * steps * (steps + 1) / 2).epsilon(1e-4));
  CHECK(std::abs(s / (0.5 * a * t * t) - 1) <= 1.5 / steps);
  // Once the normal vibration has died out the wall carries rho g V cos(theta) along -n.
  const double weight = kRho * kGravity * body_volume(body.space());
  MESSAGE("incline force " << last.wall_forces[0].transpose() << " N, rho g V cos = "
                           << weight * std::cos(angle) << " N");
  CHECK((last.wall_forces[0] + weight * std::cos(angle) * n).norm() <= 1e-6 * weight);
}

TEST_CASE("Contact: a block on a no-slip base is held and carries its weight") {
  // The base nodes (z = 0) are held: du = 0 on all three components. With nu = 0.3 the block's
  // own weight spreads its base sideways (Poisson); held, those nodes do not move, and the
  // frictionless floor lets them slide: the difference shows the hold acts.
  const Eigen::Vector3d n = Eigen::Vector3d::UnitZ();
  auto run = [&](bool no_slip, Eigen::Vector3d& force, double& base_slip, double& held_slip) {
    WallBody body = wall_block(0, 0, 0.3);
    const auto x0 = body.space().nodes;
    std::vector<HeldNode> held;
    std::vector<NodeContact> contacts;
    for (Index a = 0; a < body.space().num_nodes(); ++a) {
      const double z = body.space().nodes(a, 2);
      if (no_slip && std::abs(z) <= 1e-12) {
        held.push_back(HeldNode{a, n, 0});
      } else {
        contacts.push_back(NodeContact{a, n, z, no_slip ? ContactKind::NoSlip : ContactKind::Frictionless, 0});
      }
    }
    body.set_contacts(contacts, held);
    const StepSettings step = backward_euler();
    StepReport r;
    std::size_t released = 0;
    for (int k = 1; k <= 20; ++k) {
      r = body.step(step, 1, tight_ipm());
      INFO("step " << k << ": " << r.info.brief_report());
      REQUIRE(r.advanced);
      CHECK(r.kkt_fallbacks == 0);
      released += r.released_nodes.size();
    }
    if (no_slip) MESSAGE("no-slip base: " << released << " releases over 20 steps, "
                         << body.held_nodes().size() << " nodes held at the end");
    force = r.wall_forces[0];
    base_slip = held_slip = 0;
    for (Index a = 0; a < body.space().num_nodes(); ++a)
      if (std::abs(x0(a, 2)) <= 1e-12)
        base_slip = std::max(base_slip, (body.space().nodes.row(a) - x0.row(a)).head<2>().norm());
    for (const HeldNode& h : body.held_nodes())
      held_slip = std::max(held_slip, (body.space().nodes.row(h.node) - x0.row(h.node)).norm());
    if (no_slip) {
      // Independent check of the held reactions: the wall forces sum the held forces.
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      for (const auto& f : r.held_forces) sum += f;
      for (const auto& f : r.contact_forces) sum += f;
      CHECK((sum - force).norm() <= 1e-12 * force.norm());
      // The base shears: individual held forces have tangential parts (the hold is not a
      // frictionless support), which cancel by symmetry.
      double shear = 0;
      for (const auto& f : r.held_forces) shear = std::max(shear, f.head<2>().norm());
      CHECK(shear > 1e-3 * force.norm() / static_cast<double>(r.held_forces.size()));
    }
    return kRho * kGravity * body_volume(body.space());
  };
  Eigen::Vector3d held_force, free_force;
  double base_slip = 0, held_slip = 0, free_slip = 0, unused = 0;
  const double held_weight = run(true, held_force, base_slip, held_slip);
  const double free_weight = run(false, free_force, free_slip, unused);
  MESSAGE("no-slip base force " << held_force.transpose() << " N (weight " << held_weight
                                << "), base slip " << base_slip << " m; frictionless slip "
                                << free_slip << " m");
  // The held nodes do not move at all. One base node, the vertex at the base's centre, is
  // pulled in the first step (a P2 element's vertices take a negative share of a load) and
  // released: it lifts by 1e-7 m and slides 2e-9 m in its frictionless step, 1/2500 of what
  // the frictionless base does.
  CHECK(held_slip == 0);
  CHECK(base_slip <= 1e-3 * free_slip);
  // Poisson spread of the frictionless base: ~nu rho g L / (2 E) * L/2 ~ 2e-6 m (measured 5e-6).
  CHECK(free_slip > 1e-6);
  CHECK((held_force - Eigen::Vector3d(0, 0, -held_weight)).norm() <= 1e-6 * held_weight);
  CHECK((free_force - Eigen::Vector3d(0, 0, -free_weight)).norm() <= 1e-6 * free_weight);
}

TEST_CASE("Contact: a block pulled away from the wall leaves it without adhesion") {
  // Body force +rho g along n: the block accelerates away at g. Frictionless: the contact
  // pressure is zero from the first step, the block translates rigidly (a uniform body force
  // on a free body is exactly the discrete rigid acceleration), gap_k = g dt^2 k (k+1) / 2.
  const Eigen::Vector3d n = Eigen::Vector3d::UnitZ();
  const double weight = kRho * kGravity * kSide * kSide * kSide;
  {
    WallBody body = wall_block(0, 0);
    body.set_body_force(Eigen::Vector3d(0, 0, kRho * kGravity));
    body.set_contacts(plane_candidates(body.space(), n));
    for (int k = 1; k <= 5; ++k) {
      const StepReport r = body.step(backward_euler(), 1, tight_ipm());
      REQUIRE(r.advanced);
      CHECK(r.wall_forces[0].norm() <= 1e-8 * weight);
      CHECK(lowest_gap(body.space(), n) ==
            doctest::Approx(kGravity * kDtWall * kDtWall * k * (k + 1) / 2).epsilon(1e-8));
    }
  }
  // No-slip: the base starts held. The first solve's reactions pull the base down (the wall
  // would hold it by adhesion); IncrementalSolver releases the pulled nodes into NoSlip
  // candidates and solves the step again, until no held node is pulled: here all of them go,
  // the force is zero from the first step and the block translates like the frictionless one.
  auto no_slip_base = [&](bool release) {
    WallBody body = wall_block(0, 0);
    body.set_body_force(Eigen::Vector3d(0, 0, kRho * kGravity));
    body.set_release_pulling(release);
    std::vector<HeldNode> held;
    std::vector<NodeContact> contacts;
    for (Index a = 0; a < body.space().num_nodes(); ++a) {
      const double z = body.space().nodes(a, 2);
      if (std::abs(z) <= 1e-12)
        held.push_back(HeldNode{a, n, 0, z});
      else
        contacts.push_back(NodeContact{a, n, z, ContactKind::NoSlip, 0});
    }
    const std::size_t base = held.size();
    body.set_contacts(contacts, held);
    std::vector<StepReport> reports;
    for (int k = 1; k <= 5; ++k) {
      reports.push_back(body.step(backward_euler(), 1, tight_ipm()));
      REQUIRE(reports.back().advanced);
      if (release) {
        CHECK(reports.back().wall_forces[0].norm() <= 1e-8 * weight);
        CHECK(lowest_gap(body.space(), n) ==
              doctest::Approx(kGravity * kDtWall * kDtWall * k * (k + 1) / 2).epsilon(1e-8));
      }
    }
    if (release) {
      CHECK(reports[0].released_nodes.size() == base);  // 25 base nodes (P2, 2 x 2 cells)
      CHECK(body.held_nodes().empty());
      CHECK(body.contacts().size() == static_cast<std::size_t>(body.space().num_nodes()));
    } else {
      // Glued (no release): the base stays put and the wall takes the pull, ~the body force.
      CHECK(reports.back().wall_forces[0].dot(n) > 0.5 * weight);
      CHECK(lowest_gap(body.space(), n) == 0);
    }
  };
  no_slip_base(true);
  no_slip_base(false);
}

TEST_CASE("Contact: contact blocks keep the step block-separable (condensed == generic)") {
  // A Drucker-Prager block (cones in every element block) landing on an inclined frictionless
  // plane: the step that lands, with some candidates active and others not.
  const double angle = 0.3;
  const Eigen::Vector3d n(std::sin(angle), 0, std::cos(angle));
  const TetraMesh mesh =
      box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(kSide, kSide, kSide), 2, 2, 2);
  FeSpace<P2P1> space = make_fe_space<P2P1>(mesh);
  const Eigen::Matrix3d R = Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitY()).toRotationMatrix();
  for (Index a = 0; a < space.num_nodes(); ++a)
    space.nodes.row(a) = (R * (space.nodes.row(a).transpose() + 0.002 * Eigen::Vector3d::UnitZ())).transpose();
  space.mesh.vertices = space.nodes.topRows(space.num_vertices());
  IncrementalSolver<P2P1, DruckerPrager<>> body(std::move(space),
                                                DruckerPrager<>(kYoungWall, 0.3, 2e4, 0.5), kRho);
  body.set_body_force(Eigen::Vector3d(0, 0, -kRho * kGravity));
  body.state().velocity = Vector::Zero(body.space().num_dofs());
  for (Index a = 0; a < body.space().num_nodes(); ++a) body.state().velocity[3 * a + 2] = -1;
  body.set_contacts(plane_candidates(body.space(), n));
  StepSettings step = backward_euler();
  const StepProblem sp = body.build(step, 1);
  REQUIRE(sp.layout.contact.num_variables() == body.space().num_nodes());
  detail::CondensedKkt<backend::Default>::check_structure(sp.problem.P, sp.problem.A, sp.problem.cones,
                                                  sp.problem.blocks);
  Settings generic = tight_ipm(), condensed = tight_ipm();
  generic.kkt_method = KktMethod::Generic;
  condensed.kkt_method = KktMethod::Condensed;
  const Solution g = solve(sp.problem, generic);
  const Solution c = solve(sp.problem, condensed);
  INFO(g.info.brief_report());
  INFO(c.info.brief_report());
  REQUIRE(g.info.status == Status::Solved);
  REQUIRE(c.info.status == Status::Solved);
  CHECK(c.info.kkt_fallbacks == 0);
  const Vector dug = step_displacement(sp.layout, body.dirichlet(), g.z);
  const Vector duc = step_displacement(sp.layout, body.dirichlet(), c.z);
  MESSAGE("condensed vs generic du: " << (dug - duc).norm() / duc.norm() << " relative");
  // Both stop at residuals and gap <= 1e-10: the increments agree to 1e-8.
  CHECK((dug - duc).norm() <= 1e-8 * duc.norm());
  // Some nodes land (p > 0), the ones above stay free.
  const auto fc = contact_forces(sp.layout.contact, c.x);
  int active = 0;
  for (const auto& f : fc) active += f.norm() > 1e-6 * kRho * kGravity ? 1 : 0;
  CHECK(active > 0);
  CHECK(active < static_cast<int>(fc.size()));
  // The whole step through IncrementalSolver (Automatic) does not fall back.
  const StepReport r = body.step(step, 1, tight_ipm());
  REQUIRE(r.advanced);
  CHECK(r.kkt_fallbacks == 0);
  CHECK((r.displacement_increment - duc).norm() <= 1e-8 * duc.norm());
}

TEST_CASE("Contact: wall forces agree with the support forces and the momentum balance (theta = 1/2)") {
  // theta1 = theta2 = 1/2: the contact force reported is theta1 p n, the step's mean force.
  // Summed over the body the step's balance reads rho M (v_{n+1} - v_n) / dt = f_ext + F_wall,
  // which the test checks with the wall force reported, and the independent support_forces
  // (theta1 (B'sigma + A'r - f~) from the element matrices) gives the same force node by node.
  // Two backward Euler steps first land the block (it hits at 0.5 m/s), so the theta step
  // starts from a stressed, moving state (its (1 - theta1) B'sigma_n and velocity terms count).
  const Eigen::Vector3d n = Eigen::Vector3d::UnitZ();
  WallBody body = wall_block(0, 0.001);
  for (Index a = 0; a < body.space().num_nodes(); ++a) body.state().velocity[3 * a + 2] = -0.5;
  body.set_contacts(plane_candidates(body.space(), n));
  const Settings ipm = tight_ipm();
  for (int k = 0; k < 2; ++k) REQUIRE(body.step(backward_euler(), 1, ipm).advanced);
  REQUIRE(body.state().stress[0].norm() > 1e3);
  StepSettings step = backward_euler();
  step.theta1 = step.theta2 = 0.5;
  const FeSpace<P2P1> start_space = body.space();
  const StepState<P2P1> start_state = body.state();
  const Vector fext = body.external_forces(1);
  const Vector w = mass_weights(body.space());
  const Eigen::Vector3d before = mean_velocity(w, body.state().velocity);
  const StepReport r = body.step(step, 1, ipm);
  REQUIRE(r.advanced);
  const Eigen::Vector3d after = mean_velocity(w, body.state().velocity);
  Eigen::Vector3d total_ext = Eigen::Vector3d::Zero();
  for (Index a = 0; a < body.space().num_nodes(); ++a) total_ext += fext.segment<3>(3 * a);
  // Force on the body = minus the force on the wall.
  const Eigen::Vector3d momentum_rate = kRho * w.sum() * (after - before) / kDtWall;
  const Eigen::Vector3d on_body = -r.wall_forces[0];
  MESSAGE("theta = 1/2 step after landing: wall force " << r.wall_forces[0].transpose() << " N");
  CHECK(on_body.norm() > 0.1 * total_ext.norm());  // the floor pushes
  CHECK((momentum_rate - total_ext - on_body).norm() <= 1e-7 * on_body.norm());
  const Vector support = support_forces(start_space, kRho, start_state, fext, step,
                                        body.last_layout(), body.last_solution().x);
  double worst = 0;
  for (std::size_t c = 0; c < body.contacts().size(); ++c)
    worst = std::max(worst, (support.segment<3>(3 * body.contacts()[c].node) + r.contact_forces[c]).norm());
  CHECK(worst <= 1e-7 * on_body.norm());
}

TEST_CASE("Contact: a prescribed component of a contact node enters its gap") {
  // The block rests on the 30 degree incline (normal (sin, 0, cos)), no body force, and every
  // node's x is prescribed to move by -d = -1 mm, towards the wall: the gap would close by
  // d sin(theta) unless z rises. The x rows do not exist, so the contact acts through z alone,
  // and its cost must hold n_x du_p: then the wall lifts the block by d tan(theta) and the base
  // ends on the plane. (Dropping that term lets the base sink by d sin(theta) = 0.5 mm.)
  const double angle = coneflow_test::kPi / 6, d = 1e-3;
  const Eigen::Vector3d n(std::sin(angle), 0, std::cos(angle));
  WallBody body = wall_block(angle, 0);
  body.set_body_force(Eigen::Vector3d::Zero());
  fix_nodes(body.dirichlet(), body.space(), [](const Eigen::Vector3d&) { return true; },
            {true, false, false}, Eigen::Vector3d(-d, 0, 0));
  body.set_contacts(plane_candidates(body.space(), n));
  const StepReport r = body.step(backward_euler(), 1, tight_ipm());
  REQUIRE(r.advanced);
  const double lowest = lowest_gap(body.space(), n);
  MESSAGE("prescribed push: lowest end gap " << lowest << " m, base lift "
                                             << r.displacement_increment[2] << " m");
  CHECK(lowest >= -1e-9 * kSide);
  CHECK(lowest <= 1e-9 * kSide);  // it touches
  // The force on the wall has no x part (x is the supports'), a z part pushing it down.
  CHECK(r.wall_forces[0][0] == 0);
  CHECK(r.wall_forces[0][2] < 0);
  // Node 0 sits on the base: lifted by d tan(theta) to within the block's elastic give.
  CHECK(r.displacement_increment[2] == doctest::Approx(d * std::tan(angle)).epsilon(1e-3));
}

TEST_CASE("Contact: Midpoint steps land and rest on walls too") {
  // The Midpoint step solves on x_n + du/2, the gaps and the held reactions stay those of the
  // whole step: a block dropped 5 mm onto a frictionless floor, and one on a no-slip base.
  const Eigen::Vector3d n = Eigen::Vector3d::UnitZ();
  StepSettings step = backward_euler();
  step.geometry = StepGeometry::Midpoint;
  for (bool no_slip : {false, true}) {
    WallBody body = wall_block(0, no_slip ? 0.0 : 0.005);
    std::vector<HeldNode> held;
    std::vector<NodeContact> contacts;
    for (const NodeContact& c : plane_candidates(body.space(), n)) {
      if (no_slip && c.gap == 0)
        held.push_back(HeldNode{c.node, n, 0, 0});
      else
        contacts.push_back(c);
    }
    body.set_contacts(contacts, held);
    double worst_gap = 1;
    StepReport r;
    for (int k = 1; k <= 15; ++k) {
      r = body.step(step, 1, tight_ipm());
      INFO("step " << k << ": " << r.info.brief_report());
      REQUIRE(r.advanced);
      worst_gap = std::min(worst_gap, lowest_gap(body.space(), n));
    }
    const double weight = kRho * kGravity * body_volume(body.space());
    MESSAGE("Midpoint, " << std::string(no_slip ? "no-slip" : "frictionless") << ": lowest gap " << worst_gap
                         << " m, force " << r.wall_forces[0].transpose() << " N");
    CHECK(worst_gap >= -1e-9 * kSide);
    CHECK((r.wall_forces[0] - Eigen::Vector3d(0, 0, -weight)).norm() <= 1e-6 * weight);
  }
}

TEST_CASE("Contact: invalid candidates are reported") {
  WallBody body = wall_block(0, 0);
  CHECK_THROWS_WITH_AS(body.set_contacts({NodeContact{-1, Eigen::Vector3d::UnitZ(), 0, ContactKind::Frictionless, 0}}),
                       doctest::Contains("NodeContact[0].node = -1"), Error);
  CHECK_THROWS_WITH_AS(body.set_contacts({NodeContact{0, Eigen::Vector3d(0, 0, 2), 0, ContactKind::Frictionless, 0}}),
                       doctest::Contains("NodeContact[0].normal norm = 2"), Error);
  CHECK_THROWS_WITH_AS(body.set_contacts({NodeContact{0, Eigen::Vector3d::UnitZ(), NAN, ContactKind::Frictionless, 0}}),
                       doctest::Contains("NodeContact[0].gap"), Error);
  CHECK_THROWS_WITH_AS(body.set_contacts({}, {HeldNode{100000, Eigen::Vector3d::UnitZ(), 0}}),
                       doctest::Contains("HeldNode[0].node = 100000"), Error);
}
