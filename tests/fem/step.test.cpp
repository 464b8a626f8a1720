// The Hellinger-Reissner step (paper eqs. 26-35) on elastic problems with closed-form answers:
// the patch test, a cantilever against Timoshenko beam theory, the condensed vs generic KKT
// path, the objectivity of the midpoint step (rigid rotation) and a bent beam against the arc.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <utility>
#include <vector>

#include <Eigen/Geometry>

#include "coneflow/fem/incremental_solver.hpp"
#include "coneflow/material/elastic.hpp"
#include "coneflow/mesh/box.hpp"
#include "support/distorted_box.hpp"
#include "support/failing_backend.hpp"

using namespace coneflow;

namespace {

// The patch test must hold on distorted elements, not only on the regular split.
TetraMesh distorted_box(int n) {
  return test::distorted_box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1), n, n, n);
}

template <class Order>
void patch_test() {
  const double E = 2e7, nu = 0.3;
  IncrementalSolver<Order, Elastic> body(make_fe_space<Order>(distorted_box(3)), Elastic(E, nu));
  Eigen::Matrix3d G;
  G << 1e-3, 2e-4, -3e-4, 5e-4, -2e-3, 1e-4, -1e-4, 3e-4, 1.5e-3;
  const auto& space = body.space();
  for (Index a = 0; a < space.num_nodes(); ++a) {
    const Eigen::Vector3d x = space.nodes.row(a).transpose();
    const bool boundary = (x.array() < 1e-9).any() || (x.array() > 1 - 1e-9).any();
    if (!boundary) continue;
    const Eigen::Vector3d u = G * x;
    for (int k = 0; k < 3; ++k) body.dirichlet().fix(a, k, u[k]);
  }
  const auto nodes0 = space.nodes;
  StepSettings step;
  step.inertia = false;
  body.set_objective_stress_update(false);
  Settings ipm;
  ipm.verbose = std::getenv("CONEFLOW_VERBOSE") != nullptr;
  const StepReport r = body.step(step, 1, ipm);
  INFO(r.info.brief_report());
  REQUIRE(r.advanced);
  // Exact strain of u = G x (engineering shear) and the stress it gives.
  const Eigen::Matrix3d eps = 0.5 * (G + G.transpose());
  Eigen::Matrix<double, 6, 1> e6;
  e6 << eps(0, 0), eps(1, 1), eps(2, 2), 2 * eps(0, 1), 2 * eps(0, 2), 2 * eps(1, 2);
  const Eigen::Matrix<double, 6, 1> sigma = elasticity_matrix(E, nu) * e6;
  // Round-off level: an elastic step has no cone, so the interior-point method reduces to one
  // exact equality-constrained solve; 1e-9 relative leaves room for the KKT conditioning.
  double worst_u = 0, worst_s = 0;
  for (Index a = 0; a < space.num_nodes(); ++a) {
    const Eigen::Vector3d x0 = nodes0.row(a).transpose();
    worst_u = std::max(worst_u, (r.displacement_increment.segment<3>(3 * a) - G * x0).norm());
  }
  for (const auto& s : body.state().stress)
    for (int v = 0; v < Order::stress_nodes; ++v)
      worst_s = std::max(worst_s, (s.template segment<6>(6 * v) - sigma).norm());
  CHECK(worst_u <= 1e-9 * G.norm());
  CHECK(worst_s <= 1e-9 * sigma.norm());
}

}  // namespace

TEST_CASE("Patch test: a constant-strain field is reproduced on a distorted mesh (P2P1)") {
  patch_test<P2P1>();
}
TEST_CASE("Patch test: a constant-strain field is reproduced on a distorted mesh (P1P0)") {
  patch_test<P1P0>();
}

namespace {

// Cantilever of the paper (5.1.1): L = 10 m, b = 0.2 m (y), h = 1 m (z), E = 1 GPa, nu = 0, clamped
// at x = 0, a small tip shear load (linear regime). Returns the mean tip deflection over the end
// face nodes divided by Timoshenko's  P L^3/(3EI) + P L/(kappa G A), kappa = 5/6.
template <class Order>
double cantilever_ratio(int nx, int ny, int nz) {
  const double L = 10, b = 0.2, h = 1, E = 1e9, force = 1e3;
  TetraMesh mesh = box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(L, b, h), nx, ny, nz);
  IncrementalSolver<Order, Elastic> body(make_fe_space<Order>(mesh), Elastic(E, 0.0));
  add_clamp(body.dirichlet(), body.space(), 0, 0.0);
  SurfaceLoad tip;
  tip.tag = 2;  // x = L face of box_mesh
  tip.traction = [&](const Eigen::Vector3d&, const Eigen::Vector3d&) {
    return Eigen::Vector3d(0, 0, -force / (b * h));
  };
  body.add_surface_load(tip);
  StepSettings step;
  step.inertia = false;
  const StepReport r = body.step(step);
  REQUIRE(r.advanced);
  double uz = 0;
  int count = 0;
  const auto& space = body.space();
  for (Index a = 0; a < space.num_nodes(); ++a)
    if (std::abs(space.nodes(a, 0) - r.displacement_increment[3 * a] - L) < 1e-9) {
      uz += r.displacement_increment[3 * a + 2];
      ++count;
    }
  uz /= count;
  const double I = b * h * h * h / 12, G = E / 2, A = b * h;
  const double timoshenko = force * L * L * L / (3 * E * I) + force * L / (5.0 / 6.0 * G * A);
  return -uz / timoshenko;
}

}  // namespace

TEST_CASE("Cantilever under a tip load matches Timoshenko beam theory within 1% (P2P1)") {
  const double ratio = cantilever_ratio<P2P1>(20, 1, 4);
  MESSAGE("P2P1 cantilever 20x1x4 cells (480 tets): tip deflection / Timoshenko = " << ratio);
  CHECK(ratio == doctest::Approx(1).epsilon(0.01));
}

TEST_CASE("P1P0 cantilever locks in bending: far too stiff on the same mesh") {
  const double ratio = cantilever_ratio<P1P0>(20, 1, 4);
  MESSAGE("P1P0 cantilever 20x1x4 cells: tip deflection / Timoshenko = " << ratio);
  // Constant-stress tetrahedra cannot bend through a 4-cell depth: the deflection is well below
  // the beam value (shear locking), which is why the paper uses P2/P1.
  CHECK(ratio < 0.7);
}

TEST_CASE("The condensed and the generic KKT paths give the same step solution") {
  // The generic sparse path (quasi-definite LDL' of the full KKT) must give the
  // condensed path's optimum on the same step. A small dynamic step of a clamped bar under gravity.
  TetraMesh mesh = box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(2, 0.5, 0.5), 4, 1, 1);
  IncrementalSolver<P2P1, Elastic> body(make_fe_space<P2P1>(mesh), Elastic(1e7, 0.3), 2000);
  add_clamp(body.dirichlet(), body.space(), 0, 0.0);
  body.set_body_force(Eigen::Vector3d(0, 0, -2000 * 9.81));
  StepSettings step;
  step.dt = 0.01;
  step.theta1 = step.theta2 = 0.5;
  const StepProblem sp = body.build(step, 1);
  Settings generic, condensed;
  generic.kkt_method = KktMethod::Generic;
  condensed.kkt_method = KktMethod::Condensed;
  const Solution g = solve(sp.problem, generic);
  const Solution c = solve(sp.problem, condensed);
  INFO(g.info.brief_report());
  INFO(c.info.brief_report());
  REQUIRE(g.info.status == Status::Solved);
  REQUIRE(c.info.status == Status::Solved);
  // Both stop at relative residuals and gap <= 1e-8: objectives agree to 1e-7 relative, the
  // displacement increments (equality duals) to 1e-6.
  CHECK(g.info.primal_objective == doctest::Approx(c.info.primal_objective).epsilon(1e-7));
  const Vector dug = step_displacement(sp.layout, body.dirichlet(), g.z);
  const Vector duc = step_displacement(sp.layout, body.dirichlet(), c.z);
  CHECK((dug - duc).norm() <= 1e-6 * duc.norm());
  CHECK(duc.norm() > 0);
}

namespace {

// A unit cube (2x2x2 cells, P2P1) turned rigidly about a skew axis through its centre by theta
// in K steps, every boundary node prescribed on the exact rotation; starts from the uniform
// stress s0. Returns the largest |sigma - Q s0 Q'| over the stress nodes (Voigt norm) [Pa].
double rigid_rotation_stress_error(StepGeometry geometry, const Eigen::Matrix<double, 6, 1>& s0,
                                   double theta, int K) {
  const double E = 1e3, nu = 0.3;
  IncrementalSolver<P2P1, Elastic> body(
      make_fe_space<P2P1>(box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1), 2, 2, 2)),
      Elastic(E, nu));
  for (auto& s : body.state().stress)
    for (int v = 0; v < P2P1::stress_nodes; ++v) s.segment<6>(6 * v) = s0;
  const Eigen::Vector3d c(0.5, 0.5, 0.5), axis = Eigen::Vector3d(1, 2, 3).normalized();
  const Eigen::MatrixX3d X = body.space().nodes;
  std::vector<Index> boundary;
  for (Index a = 0; a < X.rows(); ++a)
    if ((X.row(a).array() < 1e-9).any() || (X.row(a).array() > 1 - 1e-9).any())
      boundary.push_back(a);
  StepSettings step;
  step.inertia = false;
  step.geometry = geometry;
  for (int k = 0; k < K; ++k) {
    const Eigen::Matrix3d Q0 = Eigen::AngleAxisd(theta * k / K, axis).toRotationMatrix();
    const Eigen::Matrix3d Q1 = Eigen::AngleAxisd(theta * (k + 1) / K, axis).toRotationMatrix();
    for (Index a : boundary) {
      const Eigen::Vector3d du = (Q1 - Q0) * (X.row(a).transpose() - c);
      for (int i = 0; i < 3; ++i) body.dirichlet().fix(a, i, du[i]);
    }
    const StepReport r = body.step(step);
    INFO(r.info.brief_report());
    REQUIRE(r.advanced);
  }
  const Eigen::Matrix3d Q = Eigen::AngleAxisd(theta, axis).toRotationMatrix();
  const Eigen::Matrix<double, 6, 1> expected =
      detail::tensor_to_voigt(Q * detail::voigt_to_tensor(s0) * Q.transpose());
  double worst = 0;
  for (const auto& s : body.state().stress)
    for (int v = 0; v < P2P1::stress_nodes; ++v)
      worst = std::max(worst, (s.segment<6>(6 * v) - expected).norm());
  return worst;
}

}  // namespace

TEST_CASE("Objectivity: a rigid rotation strains nothing with the midpoint geometry") {
  // theta = 1 rad in K steps. With the gradient on x_n a rotation by dtheta shows the strain
  // cos(dtheta) - 1 ~ -dtheta^2/2 every step: over K steps ~ theta^2 / (2K), i.e. a stress of
  // order E theta^2 / (2K) = 50 Pa for K = 10 (first order: halving the step halves it). On the
  // midpoint x_n + du/2 the gradient of a rotation is exactly skew (Cayley transform) and the
  // two half rotations compose to the exact one, so only round-off remains (the elastic step is
  // one linear solve; 1e-9 of E theta leaves room for the conditioning).
  const double E = 1e3, theta = 1;
  const Eigen::Matrix<double, 6, 1> zero = Eigen::Matrix<double, 6, 1>::Zero();
  Eigen::Matrix<double, 6, 1> s0;
  s0 << 10, -4, 2, 3, -1, 5;  // a general prestress [Pa]
  const double free_mid = rigid_rotation_stress_error(StepGeometry::Midpoint, zero, theta, 10);
  const double pre_mid = rigid_rotation_stress_error(StepGeometry::Midpoint, s0, theta, 10);
  const double free_10 = rigid_rotation_stress_error(StepGeometry::Start, zero, theta, 10);
  const double free_20 = rigid_rotation_stress_error(StepGeometry::Start, zero, theta, 20);
  const double pre_start = rigid_rotation_stress_error(StepGeometry::Start, s0, theta, 10);
  // Measured: midpoint 1.9e-12 / 2.2e-12 Pa; start 146 Pa (K = 10), 73 Pa (K = 20).
  MESSAGE("rigid rotation by 1 rad, stress error [Pa]: midpoint " << free_mid << " (free), "
          << pre_mid << " (prestressed); start " << free_10 << " (K = 10), " << free_20
          << " (K = 20), " << pre_start << " (prestressed, K = 10)");
  CHECK(free_mid <= 1e-9 * E * theta);
  CHECK(pre_mid <= 1e-9 * E * theta);
  // The start-geometry error: E theta^2/(2K) up to the Poisson factor, and first order in 1/K.
  CHECK(free_10 >= 0.5 * E * theta * theta / 20);
  CHECK(free_10 / free_20 == doctest::Approx(2).epsilon(0.1));
  CHECK(pre_start >= 0.5 * E * theta * theta / 20);
}

namespace {

struct ArcRun {
  double end_error = 0;           // loaded end's centroid from the exact arc's end, over L
  double worst_change = 0;        // largest last-pass change of du over the steps (Midpoint)
  int corrector_passes = 0;       // corrector passes solved over the steps
  double curvature_spread = 0;    // max / min - 1 of the axis curvature away from the ends
};

// The paper's end-moment cantilever (L = 20 m, b = 0.2 m, h = 1 m, E = 5 GPa posed in MPa,
// nu = 0, u_y fixed: planar) on nx x 1 x 2 cells under a FollowerCouple ramped in K steps to
// M = EI theta / L, which bends the elastica into an arc of angle theta: on the current end
// face its resultant is the couple M and no force, however the face warps.
ArcRun bend_to_arc(StepSettings step, double theta, int K, ElementMap map = ElementMap::Straight,
                   int nx = 20) {
  const double L = 20, b = 0.2, h = 1, E = 5e3, I = b * h * h * h / 12;
  const double moment = E * I * theta / L;
  IncrementalSolver<P2P1, Elastic> body(
      make_fe_space<P2P1>(box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(L, b, h), nx, 1, 2)),
      Elastic(E, 0.0));
  body.space().element_map = map;
  add_clamp(body.dirichlet(), body.space(), 0, 0.0);
  fix_nodes(body.dirichlet(), body.space(), [](const Eigen::Vector3d&) { return true; },
            {false, true, false});
  const Eigen::MatrixX3d X = body.space().nodes;
  std::vector<Index> end;
  std::vector<std::pair<double, Index>> axis;  // (X, node) on the mid-line, sorted
  for (Index a = 0; a < X.rows(); ++a) {
    if (std::abs(X(a, 0) - L) < 1e-9) end.push_back(a);
    if (std::abs(X(a, 1) - b / 2) < 1e-9 && std::abs(X(a, 2) - h / 2) < 1e-9)
      axis.emplace_back(X(a, 0), a);
  }
  std::sort(axis.begin(), axis.end());
  FollowerCouple couple;
  couple.tag = kBoxXMax;
  couple.moment = Eigen::Vector3d(0, -moment, 0);  // top fibres compressed: curls up, +z
  body.add_follower_couple(couple);
  step.inertia = false;
  ArcRun run;
  for (int k = 1; k <= K; ++k) {
    const StepReport r = body.step(step, static_cast<double>(k) / K);
    INFO(r.info.brief_report());
    REQUIRE(r.advanced);
    run.worst_change = std::max(run.worst_change, r.corrector_change);
    run.corrector_passes += r.corrector_passes;
  }
  auto mean = [](const FeSpace<P2P1>& s, const std::vector<Index>& nodes) {
    Eigen::Vector3d m = Eigen::Vector3d::Zero();
    for (Index a : nodes) m += s.nodes.row(a).transpose();
    return Eigen::Vector3d(m / static_cast<double>(nodes.size()));
  };
  const double R = L / theta;
  const Eigen::Vector3d exact(R * std::sin(theta), b / 2, h / 2 + R * (1 - std::cos(theta)));
  run.end_error = (mean(body.space(), end) - exact).norm() / L;
  // Curvature of the circle through three mid-line vertices 1 m (= h) apart (closer ones turn
  // rounding into curvature), clear of the end zones (2 h plus the stencil) at either end.
  const double cell = L / nx;
  const std::size_t half = 2 * static_cast<std::size_t>(std::lround(std::max(1.0, cell) / cell));
  double lo = 1e300, hi = 0;
  for (std::size_t i = half; i + half < axis.size(); i += 2) {
    if (axis[i].first < 2 * h + half * cell / 2 - 1e-9 ||
        axis[i].first > L - 2 * h - half * cell / 2 + 1e-9)
      continue;
    const Eigen::Vector3d p0 = body.space().nodes.row(axis[i - half].second);
    const Eigen::Vector3d p1 = body.space().nodes.row(axis[i].second);
    const Eigen::Vector3d p2 = body.space().nodes.row(axis[i + half].second);
    const double kappa =
        2 * (p1 - p0).cross(p2 - p0).norm() / ((p1 - p0).norm() * (p2 - p1).norm() * (p2 - p0).norm());
    lo = std::min(lo, kappa);
    hi = std::max(hi, kappa);
  }
  run.curvature_spread = hi / lo - 1;
  return run;
}

StepSettings with_geometry(StepGeometry geometry, int passes = 1) {
  StepSettings s;
  s.inertia = false;
  s.geometry = geometry;
  s.corrector_passes = passes;
  return s;
}

double arc_end_error(StepGeometry geometry, double theta, int K,
                     ElementMap map = ElementMap::Straight) {
  return bend_to_arc(with_geometry(geometry), theta, K, map).end_error;
}

}  // namespace

TEST_CASE("A follower couple is a pure couple on warped faces, and -M zeta / I on a flat one") {
  // A 1 x 0.4 x 0.6 m box (2 x 2 x 3 cells); the couple acts on its x = 1 face.
  const double b = 0.4, h = 0.6, M = 2.0;
  FeSpace<P2P1> space = make_fe_space<P2P1>(
      box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, b, h), 2, 2, 3));
  FollowerCouple couple;
  couple.tag = kBoxXMax;
  couple.moment = Eigen::Vector3d(0, -M, 0);
  // Flat rectangular face: the traction is the beam formula sigma_xx = -M (z - h/2) / I, I =
  // b h^3 / 12, on the vertices' straight faces (quadrature exact: degree 4 >= 2 + 1).
  SurfaceLoad beam;
  beam.tag = kBoxXMax;
  beam.traction = [&](const Eigen::Vector3d& x, const Eigen::Vector3d&) {
    return Eigen::Vector3d(-M * (x[2] - h / 2) / (b * h * h * h / 12), 0, 0);
  };
  const Vector flat = assemble_follower_couple(space, couple);
  CHECK((flat - assemble_surface_load(space, beam)).cwiseAbs().maxCoeff() <=
        1e-12 * flat.cwiseAbs().maxCoeff());
  // Warped, sheared and thinned by a smooth quadratic map, curved elements (the map is exact
  // for them): the couple still has no resultant force and exactly the moment's in-plane part.
  space.element_map = ElementMap::Curved;
  for (Index a = 0; a < space.num_nodes(); ++a) {
    const Eigen::Vector3d x = space.nodes.row(a).transpose();
    space.nodes.row(a) << x[0] + 0.1 * x[1] * x[1] - 0.05 * x[2] + 0.03 * x[1] * x[2],
        0.9 * x[1] + 0.02 * x[0] * x[2], 0.95 * x[2] + 0.1 * x[0] * x[0];
  }
  // A moment in the warped faces' plane plus 0.3% along their normal, which is dropped.
  const FaceSection section = face_section(space, kBoxXMax);
  const Eigen::Vector3d in_plane =
      -M * section.normal.cross(Eigen::Vector3d(0.1, 0.2, 1)).normalized();
  couple.moment = in_plane + 0.003 * M * section.normal;
  const Vector f = assemble_follower_couple(space, couple);
  Eigen::Vector3d force = Eigen::Vector3d::Zero(), moment = Eigen::Vector3d::Zero();
  for (Index a = 0; a < space.num_nodes(); ++a) {
    force += f.segment<3>(3 * a);
    moment += space.nodes.row(a).transpose().cross(f.segment<3>(3 * a));
  }
  // Rounding: the nodal forces are ~M / (I / h) ~ 100 N; sums of ~100 of them.
  CHECK(force.norm() <= 1e-12 * M);
  CHECK((moment - in_plane).norm() <= 1e-12 * M);
  // A torque along the face normal cannot be made by a normal traction; a tag without faces.
  couple.moment = Eigen::Vector3d(M, 0, 0);
  CHECK_THROWS_WITH_AS(assemble_follower_couple(space, couple),
                       doctest::Contains("FollowerCouple.moment"), Error);
  couple.tag = 99;
  CHECK_THROWS_WITH_AS(assemble_follower_couple(space, couple),
                       doctest::Contains("no boundary face carries this tag"), Error);
}

TEST_CASE("A full circle under a follower couple converges to the continuum's pure bending") {
  // The circle (M = 2 pi EI / L) on 20 and 40 x 1 x 2 curved cells, K = 40, corrector
  // passes converged (Anderson over 3, tolerance 1e-4). The reference is the exact pure-bending
  // state of this continuum (tools/curved_beam_bending.py: nu = 0, sigma = E ln(lambda) with
  // the radial stress of a curved bar): the end overshoots the clamp by 0.02452 L; the
  // elastica's 0 needs an inextensible line of constant EI. Measured: gap 0.02774 L (20 cells)
  // and 0.02578 L (40): the error to the continuum, 0.0032 and 0.0013 L, falls with the cell
  // length; the curvature away from the ends is uniform to 6.0e-4 and 5.4e-4 (a couple with a
  // net force, from the nodes' mean instead of the area centroid, bent the beam by 0.8% more at
  // mid-span than near its ends). Bounds: 1.4x the measured errors, spread 1e-3.
  StepSettings step = with_geometry(StepGeometry::Midpoint, 20);
  step.corrector_acceleration = 3;
  const double continuum = 0.02452;
  const ArcRun coarse = bend_to_arc(step, 2 * M_PI, 40, ElementMap::Curved, 20);
  const ArcRun fine = bend_to_arc(step, 2 * M_PI, 40, ElementMap::Curved, 40);
  MESSAGE("full circle, K = 40: gap " << coarse.end_error << " L (20 cells), " << fine.end_error
          << " L (40); curvature spread " << coarse.curvature_spread << ", "
          << fine.curvature_spread << "; passes " << coarse.corrector_passes << ", "
          << fine.corrector_passes);
  CHECK(coarse.worst_change <= step.corrector_tolerance);
  CHECK(fine.worst_change <= step.corrector_tolerance);
  CHECK(std::abs(coarse.end_error - continuum) <= 0.0045);
  CHECK(std::abs(fine.end_error - continuum) <= 0.0018);
  CHECK(std::abs(fine.end_error - continuum) < std::abs(coarse.end_error - continuum));
  CHECK(coarse.curvature_spread <= 1e-3);
  CHECK(fine.curvature_spread <= 1e-3);
}

TEST_CASE("End-moment cantilever bent to a quarter circle follows the arc (midpoint geometry)") {
  // theta = pi/2 in 10 or 20 steps (0.16 or 0.08 rad per step at the end), one corrector pass,
  // straight elements. Measured: midpoint 0.00284 L (K = 10) and 0.00242 L (K = 20): the step
  // error is gone, what is left is the straight-sided mesh (and the continuum's own 0.0011 L
  // off the elastica here: tools/curved_beam_bending.py); start 0.0491 L at K = 10 (the
  // spurious stretch of every step, first order in the step). Bounds: 1.25x the measured
  // midpoint errors; the start error at least 5x the midpoint's (measured 17x).
  const double theta = M_PI / 2;
  const double mid_10 = arc_end_error(StepGeometry::Midpoint, theta, 10);
  const double mid_20 = arc_end_error(StepGeometry::Midpoint, theta, 20);
  const double start_10 = arc_end_error(StepGeometry::Start, theta, 10);
  MESSAGE("quarter circle, end error / L: midpoint " << mid_10 << " (K = 10), " << mid_20
          << " (K = 20); start " << start_10 << " (K = 10)");
  CHECK(mid_10 <= 0.0036);
  CHECK(mid_20 <= 0.0031);
  CHECK(std::abs(mid_10 - mid_20) <= 0.001);
  CHECK(start_10 >= 5 * mid_10);
}

TEST_CASE("Curved elements follow the arc closer than straight ones (end moment)") {
  // The same beam and mesh (20 x 1 x 2 cells), midpoint geometry, one pass. Straight elements
  // drop each step the curvature the P2 field gave them (first order in the cell length);
  // curved ones keep it. Measured (MESSAGE): quarter circle K = 10: straight 0.00284 L, curved
  // 0.00203 L; half circle K = 20: straight 0.0152 L, curved 0.00936 L (the continuum itself is
  // 0.0011 L and 0.0068 L off the elastica there: tools/curved_beam_bending.py). Bounds: 1.25x
  // the curved errors; curved at most 0.85 (quarter) / 0.75 (half circle) of straight (measured
  // 0.72 and 0.62).
  const double quarter_straight = arc_end_error(StepGeometry::Midpoint, M_PI / 2, 10);
  const double quarter_curved =
      arc_end_error(StepGeometry::Midpoint, M_PI / 2, 10, ElementMap::Curved);
  const double half_straight = arc_end_error(StepGeometry::Midpoint, M_PI, 20);
  const double half_curved = arc_end_error(StepGeometry::Midpoint, M_PI, 20, ElementMap::Curved);
  MESSAGE("end error / L: quarter circle straight " << quarter_straight << ", curved "
          << quarter_curved << "; half circle straight " << half_straight << ", curved "
          << half_curved);
  CHECK(quarter_curved <= 0.0025);
  CHECK(quarter_curved <= 0.85 * quarter_straight);
  CHECK(half_curved <= 0.0117);
  CHECK(half_curved <= 0.75 * half_straight);
}

TEST_CASE("Accelerated corrector passes reach the same midpoint fixed point in fewer passes") {
  // Full circle on 20 x 1 x 2 curved cells in K = 5 steps (72 degrees each at the end), at most
  // 20 passes per step, stopping at a change of 1e-4. Measured (the example, --steps 5
  // --anderson 0|3): plain 65 passes, worst last change 9.0e-5; Anderson over 3 passes 50
  // passes, 7.7e-5; tip gaps 0.03244 and 0.03249 L. Bounds: both converged, at most 0.9x the
  // plain passes, gaps within 5e-4 L (what a 1e-4 change per step allows).
  StepSettings plain = with_geometry(StepGeometry::Midpoint, 20);
  plain.corrector_acceleration = 0;
  StepSettings accelerated = with_geometry(StepGeometry::Midpoint, 20);
  accelerated.corrector_acceleration = 3;
  const ArcRun p = bend_to_arc(plain, 2 * M_PI, 5, ElementMap::Curved);
  const ArcRun a = bend_to_arc(accelerated, 2 * M_PI, 5, ElementMap::Curved);
  MESSAGE("full circle, K = 5: plain passes " << p.corrector_passes << ", worst last change "
          << p.worst_change << ", tip gap " << p.end_error << " L; accelerated "
          << a.corrector_passes << ", " << a.worst_change << ", " << a.end_error << " L");
  CHECK(a.worst_change <= accelerated.corrector_tolerance);
  CHECK(p.worst_change <= plain.corrector_tolerance);
  CHECK(a.corrector_passes <= 0.9 * p.corrector_passes);
  CHECK(std::abs(a.end_error - p.end_error) <= 5e-4);
}

namespace {

// A bar (1 x 0.2 x 0.2 m, 4 x 1 x 1 cells, E = 1 kPa, nu = 0) on a roller at x = 0, pulled by a
// follower traction sigma_0 n on its end face ramped in K midpoint steps. Returns the mean end
// displacement's stretch 1 + u_x / L, or NaN when a step failed or an element inverted.
double pulled_bar_stretch(double sigma0, int K, const StepSettings& step) {
  const double L = 1, E = 1e3;
  IncrementalSolver<P2P1, Elastic> body(
      make_fe_space<P2P1>(box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(L, 0.2, 0.2), 4, 1, 1)),
      Elastic(E, 0.0));
  body.space().element_map = ElementMap::Curved;
  add_roller(body.dirichlet(), body.space(), 0, 0.0);
  fix_nodes(body.dirichlet(), body.space(),
            [](const Eigen::Vector3d& x) { return std::abs(x[0]) < 1e-9 && std::abs(x[2]) < 1e-9; },
            {false, false, true});
  fix_nodes(body.dirichlet(), body.space(), [](const Eigen::Vector3d&) { return true; },
            {false, true, false});
  SurfaceLoad load;
  load.tag = kBoxXMax;
  load.follower = true;
  load.traction = [&](const Eigen::Vector3d&, const Eigen::Vector3d& n) {
    return Eigen::Vector3d(sigma0 * n);
  };
  body.add_surface_load(load);
  try {
    for (int k = 1; k <= K; ++k)
      if (!body.step(step, static_cast<double>(k) / K).advanced) return std::nan("");
  } catch (const Error&) {
    return std::nan("");  // an inverted element: the state ran away
  }
  double u = 0;
  int n = 0;
  for (Index a = 0; a < body.space().num_nodes(); ++a) {
    const double x0 = body.space().nodes(a, 0) - body.displacement()[3 * a];
    if (std::abs(x0 - L) < 1e-9) u += body.displacement()[3 * a], ++n;
  }
  return 1 + u / n / L;
}

}  // namespace

TEST_CASE("A bar pulled to 15% strain: one-pass steps run away, converged passes give exp(s/E)") {
  // Cauchy traction sigma_0 = 0.15 E on the current end face, 100 steps. The hypoelastic
  // (Jaumann, Hughes-Winget) law integrates to the logarithmic one in uniaxial stretch, so the
  // stretch must be exp(0.15) = 1.161834 (with nu = 0 the section keeps its area). One corrector
  // pass treats the growth of the internal forces with the geometry explicitly: its gain does
  // not shrink with the step, and the bar's bending modes, stiffened by the tension, are
  // amplified every step until an element inverts (measured: K = 30 passes, K = 100 inverts).
  // Passes converged to 1e-8 (Anderson, 3 deep) are the implicit midpoint rule: stable, and the
  // stretch is logarithmic to the step error (measured 2.8e-8 relative at K = 100).
  StepSettings one_pass = with_geometry(StepGeometry::Midpoint, 1);
  StepSettings converged = with_geometry(StepGeometry::Midpoint, 20);
  converged.corrector_tolerance = 1e-8;
  const double runaway = pulled_bar_stretch(150, 100, one_pass);
  const double stretch = pulled_bar_stretch(150, 100, converged);
  MESSAGE("bar at sigma_0 = 0.15 E, K = 100: one pass " << runaway << ", converged passes "
          << stretch << ", relative to exp(0.15) " << stretch / std::exp(0.15) - 1);
  CHECK(!(std::abs(runaway - std::exp(0.15)) < 1e-3));
  CHECK(stretch == doctest::Approx(std::exp(0.15)).epsilon(1e-6));
}

namespace {

using coneflow::test::FailingBackend;

// The gravity-loaded bar of the generic-path test, on backend `Backend` (FailingBackend: the
// condensed path cannot finish any solve, so the interior-point method must switch).
template <class Backend>
IncrementalSolver<P2P1, Elastic, Backend> gravity_bar() {
  IncrementalSolver<P2P1, Elastic, Backend> body(
      make_fe_space<P2P1>(box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(2, 0.5, 0.5), 4, 1, 1)),
      Elastic(1e7, 0.3), 2000);
  add_clamp(body.dirichlet(), body.space(), 0, 0.0);
  body.set_body_force(Eigen::Vector3d(0, 0, -2000 * 9.81));
  return body;
}

}  // namespace

TEST_CASE("A step whose condensed solves fail is finished on the generic path") {
  StepSettings step;
  step.dt = 0.01;
  auto reference = gravity_bar<backend::Default>();
  auto failing = gravity_bar<FailingBackend>();
  const StepReport r = reference.step(step);
  const StepReport f = failing.step(step);
  INFO(r.info.brief_report());
  INFO(f.info.brief_report());
  REQUIRE(r.advanced);
  CHECK(r.kkt_fallbacks == 0);
  REQUIRE(f.advanced);
  CHECK(f.kkt_fallbacks == 1);
  CHECK(f.info.kkt_fallback_iteration == 0);  // the very first factorisation fails
  CHECK(f.info.status == Status::Solved);
  // Two interior-point solves of the same problem to relative residuals <= 1e-8.
  CHECK((f.displacement_increment - r.displacement_increment).norm() <=
        1e-6 * r.displacement_increment.norm());
  CHECK(r.displacement_increment.norm() > 0);
  // Asking for the generic path directly: no switch (and the same answer).
  Settings generic;
  generic.kkt_method = KktMethod::Generic;
  auto direct = gravity_bar<FailingBackend>();
  const StepReport d = direct.step(step, 1, generic);
  CHECK(d.kkt_fallbacks == 0);
  CHECK((d.displacement_increment - f.displacement_increment).norm() <=
        1e-12 * f.displacement_increment.norm());
}
