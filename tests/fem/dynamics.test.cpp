// Time integration of the Hellinger-Reissner step (paper section 2.2, theta-method): free axial
// vibration of an elastic bar against its closed-form period, energy conservation of the
// trapezoidal rule (theta1 = theta2 = 1/2) and the dissipation of backward Euler (theta = 1).
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "coneflow/fem/incremental_solver.hpp"
#include "coneflow/material/elastic.hpp"
#include "coneflow/mesh/box.hpp"

using namespace coneflow;

namespace {

// Bar along x: L = 1 m, 0.1 m x 0.1 m section, E = 1e7 Pa, nu = 0, rho = 1000 kg/m^3, so
// c = sqrt(E/rho) = 100 m/s and the first (quarter-wave) mode of the clamped-free bar has
// T = 4 L / c = 0.04 s, omega = 2 pi / T = 157.08 rad/s, u = sin(pi x / 2L).
constexpr double kLength = 1, kWidth = 0.1, kYoung = 1e7, kDensity = 1000;
constexpr int kCells = 8;
const double kWave = std::sqrt(kYoung / kDensity);
const double kPeriod = 4 * kLength / kWave;

using Bar = IncrementalSolver<P2P1, Elastic>;

struct Run {
  std::vector<double> time, tip, energy;  // per step, index 0 = initial state
};

// Discrete energy 1/2 v'Mv + 1/2 sum_e sigma_e' C_e sigma_e [J] with the consistent mass rho M
// and the element compliance C_e: the quantity the theta = 1/2 scheme conserves exactly.
double discrete_energy(const Bar& bar) {
  const auto& space = bar.space();
  const auto compliance = bar.material().compliance();
  double kinetic = 0, strain = 0;
  for (Index e = 0; e < space.num_elements(); ++e) {
    const TetGeometry g = tet_geometry(space.element_vertices(e), e);
    const auto M = expand_to_vector<P2P1::displacement_nodes>(element_scalar_mass<P2P1>(g));
    const auto& nodes = space.elements[static_cast<std::size_t>(e)];
    Eigen::Matrix<double, P2P1::displacement_dofs, 1> ve;
    for (int a = 0; a < P2P1::displacement_dofs; ++a)
      ve[a] = bar.state().velocity[3 * nodes[static_cast<std::size_t>(a / 3)] + a % 3];
    kinetic += 0.5 * kDensity * ve.dot(M * ve);
    const auto& s = bar.state().stress[static_cast<std::size_t>(e)];
    strain += 0.5 * s.dot(element_compliance<P2P1>(g, compliance) * s);
  }
  return kinetic + strain;
}

// Starts the bar in its first mode, v_x = v0 sin(pi x / 2L) (v0 = 1e-3 m/s, amplitude
// v0/omega = 6.4 um, strain ~1e-5), and takes `steps` steps of dt with theta1 = theta2 = theta.
//
// The test is of the linear time integration, so the geometry update is undone after every step
// (space().displace(-du): the nodes return to their initial position up to one rounding) and the
// objective stress rotation is off; a kept update would add a relative change ~strain ~1e-5 to
// the element matrices, far above the 1e-6 energy tolerance.
Run vibrate(double theta, double dt, int steps) {
  const TetraMesh mesh = box_mesh(Eigen::Vector3d(0, 0, 0),
                                  Eigen::Vector3d(kLength, kWidth, kWidth), kCells, 1, 1);
  Bar bar(make_fe_space<P2P1>(mesh), Elastic(kYoung, 0.0), kDensity);
  bar.set_objective_stress_update(false);
  add_clamp(bar.dirichlet(), bar.space(), 0, 0.0);
  // Rollers in y and z everywhere: a 1D bar (with nu = 0 they change nothing axially).
  fix_nodes(bar.dirichlet(), bar.space(), [](const Eigen::Vector3d&) { return true; },
            {false, true, true});
  const double v0 = 1e-3;
  std::vector<Index> tip;
  for (Index a = 0; a < bar.space().num_nodes(); ++a) {
    const double x = bar.space().nodes(a, 0);
    bar.state().velocity[3 * a] = v0 * std::sin(M_PI * x / (2 * kLength));
    if (std::abs(x - kLength) < 1e-12) tip.push_back(a);
  }
  StepSettings step;
  step.dt = dt;
  step.theta1 = step.theta2 = theta;
  Settings ipm;
  ipm.tol_gap_abs = ipm.tol_gap_rel = ipm.tol_feas = 1e-12;
  Run run;
  auto record = [&](double t) {
    double u = 0;
    for (Index a : tip) u += bar.displacement()[3 * a];
    run.time.push_back(t);
    run.tip.push_back(u / static_cast<double>(tip.size()));
    run.energy.push_back(discrete_energy(bar));
  };
  record(0);
  for (int k = 1; k <= steps; ++k) {
    const StepReport r = bar.step(step, 1, ipm);
    INFO("step " << k << ": " << r.info.brief_report());
    REQUIRE(r.advanced);
    bar.space().displace(-r.displacement_increment);
    record(k * dt);
  }
  return run;
}

// Times where the tip displacement changes sign (after t = 0), by linear interpolation: near a
// zero of a sampled sine the curvature vanishes, so the interpolation error is third order.
std::vector<double> zero_crossings(const Run& run) {
  std::vector<double> out;
  for (std::size_t k = 1; k + 1 < run.tip.size(); ++k) {
    const double a = run.tip[k], b = run.tip[k + 1];
    if ((a > 0 && b <= 0) || (a < 0 && b >= 0))
      out.push_back(run.time[k] + (run.time[k + 1] - run.time[k]) * a / (a - b));
  }
  return out;
}

}  // namespace

TEST_CASE("Axial vibration of a bar: trapezoidal rule gives the first period and conserves energy") {
  // 40 steps per period: omega dt = 2 pi / 40 = 0.157. The trapezoidal rule's discrete frequency
  // solves tan(omega_h dt / 2) = omega dt / 2, a period elongation of (omega dt)^2 / 12 = 0.21%.
  // The mesh error of the P2 mode (8 quadratic cells, k h = pi/16) is ~(k h)^4 / 1440 ~ 1e-6.
  const double dt = kPeriod / 40;
  const Run run = vibrate(0.5, dt, 100);
  const std::vector<double> zeros = zero_crossings(run);
  REQUIRE(zeros.size() >= 4);  // 100 steps = 2.5 periods: crossings near T/2, T, 3T/2, 2T
  const double measured = zeros[3] - zeros[1];
  const double x = M_PI * dt / kPeriod;  // omega dt / 2
  const double predicted = kPeriod * x / std::atan(x);
  MESSAGE("first period: measured " << measured << " s, exact " << kPeriod
                                    << " s, trapezoidal prediction " << predicted << " s");
  CHECK(std::abs(measured / kPeriod - 1) < 0.01);
  // The measured period is the predicted elongated one: what is left is the mesh error (~1e-6),
  // the higher modes excited by the nodal initial velocity (their share of the tip motion is
  // below 1e-4) and the interpolation of the crossings (~(omega dt)^3 / 100 ~ 4e-5).
  CHECK(std::abs(measured / predicted - 1) < 2e-4);

  // Energy: exact conservation by the scheme; what drifts is the solver's residual (1e-12
  // tolerances) accumulated over 100 steps.
  double worst = 0;
  for (double e : run.energy) worst = std::max(worst, std::abs(e / run.energy[0] - 1));
  MESSAGE("trapezoidal energy drift over 100 steps: " << worst << " (E0 = " << run.energy[0] << " J)");
  // E0 = 1/2 rho A v0^2 int_0^L sin^2 = 1/2 * 1000 * 0.01 * 1e-6 * 0.5 = 2.5e-6 J.
  CHECK(run.energy[0] == doctest::Approx(2.5e-6).epsilon(1e-3));
  CHECK(worst < 1e-6);
}

TEST_CASE("Axial vibration of a bar: backward Euler (theta = 1) dissipates energy") {
  // For one mode, backward Euler multiplies the energy by 1 / (1 + (omega dt)^2) per step, so
  // after n steps E_n / E_0 = (1 + (omega dt)^2)^-n: 0.0874 for omega dt = 0.157, n = 100. The
  // higher modes in the initial field decay faster but hold less than 1e-6 of the energy.
  const double dt = kPeriod / 40;
  const Run run = vibrate(1.0, dt, 100);
  bool monotone = true;
  for (std::size_t k = 1; k < run.energy.size(); ++k)
    monotone = monotone && run.energy[k] < run.energy[k - 1];
  CHECK(monotone);
  const double w = 2 * M_PI / kPeriod * dt;
  const double predicted = std::pow(1 + w * w, -100.0);
  const double ratio = run.energy.back() / run.energy.front();
  MESSAGE("backward Euler energy ratio after 100 steps: " << ratio << " (predicted " << predicted
                                                          << ")");
  CHECK(ratio == doctest::Approx(predicted).epsilon(1e-3));
}

// A step whose displacement would turn an element inside out is refused, not taken: the state
// and the nodes stay as they were and the report names the element (the caller, e.g. the PFEM
// loop, retries with a smaller step). A free elastic cube whose top face moves down at 20 m/s:
// with dt = 1 s it would pass through its base (every element inverted); with dt = 1 ms it
// moves 2 cm and the step is taken.
TEST_CASE("a step that would invert an element is refused and leaves the body as it was") {
  const TetraMesh mesh = box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1), 1, 1, 1);
  Bar cube(make_fe_space<P2P1>(mesh), Elastic(1e3, 0.3), 1000);
  for (Index a = 0; a < cube.space().num_nodes(); ++a)
    cube.state().velocity[3 * a + 2] = -20 * cube.space().nodes(a, 2);  // 0 at the base
  const Eigen::MatrixXd nodes_before = cube.space().nodes;
  const Vector velocity_before = cube.state().velocity;
  StepSettings step;
  step.dt = 1;
  const StepReport refused = cube.step(step);
  CHECK_FALSE(refused.advanced);
  CHECK(refused.info.status == Status::Solved);  // solved, but not a configuration to go on from
  CHECK(refused.invalid_element >= 0);
  CHECK(refused.invalid_element < cube.space().num_elements());
  CHECK(refused.invalid_reason.find("inverted") != std::string::npos);
  CHECK(cube.space().nodes == nodes_before);
  CHECK(cube.state().velocity == velocity_before);
  // The displacement it would have made: the top vertices below the base.
  double lowest_top = 1;
  for (Index a = 0; a < cube.space().num_vertices(); ++a)
    if (nodes_before(a, 2) == 1)
      lowest_top = std::min(lowest_top, 1 + refused.displacement_increment[3 * a + 2]);
  CHECK(lowest_top < 0);

  step.dt = 1e-3;
  const StepReport taken = cube.step(step);
  CHECK(taken.advanced);
  CHECK(taken.invalid_element == -1);
  double top_after = 1;
  for (Index a = 0; a < cube.space().num_vertices(); ++a)
    if (nodes_before(a, 2) == 1) top_after = std::min(top_after, cube.space().nodes(a, 2));
  CHECK(top_after < 1 - 1e-3);
}
