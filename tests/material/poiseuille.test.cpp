// Bingham plane Poiseuille flow (a closed form of Bingham flow): a viscoplastic fluid
// between no-slip plates at z = +-h, driven by a body force G along x (the pressure gradient),
// started from rest with dynamic backward-Euler steps until the velocity stops changing. The
// steady profile is compared with the closed form: plug half-width y0 = tau_y / G and
//   u(z) = (G / (2 eta)) [(h - y0)^2 - (|z| - y0)^2]  for y0 <= |z| <= h,
//   u(z) = (G / (2 eta)) (h - y0)^2                   in the plug |z| <= y0.
// Bingham's tau_y is in sqrt(J2), which in simple shear is |tau_xz|, so the classical formula
// applies unchanged.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <vector>

#include <Eigen/Dense>

#include "coneflow/fem/dirichlet.hpp"
#include "coneflow/fem/incremental_solver.hpp"
#include "coneflow/material/bingham.hpp"
#include "coneflow/mesh/box.hpp"

using namespace coneflow;

namespace {

// h = 1 m, G = 1 N/m^3, eta = 1 Pa s, rho = 1 kg/m^3: the viscous time rho h^2 / eta = 1 s.
constexpr double kHalfGap = 1, kGradient = 1, kViscosity = 1, kDensity = 1;
// dt = the viscous time: backward Euler damps the slowest Newtonian mode (lambda = (pi/2)^2
// eta / (rho h^2) = 2.47 1/s) by 1 / (1 + lambda dt) = 0.29 per step, so a relative change of
// 1e-6 is reached in about 11 steps. The remaining transient is then below
// change / (1 - 0.29) ~ 1.4e-6 of the velocity, far below the 2% and 1% bounds.
constexpr double kDt = 1;
// Nearly incompressible: K dt / eta = 1e3. The 1D shear flow has no divergence, so K only
// keeps the volumetric stress well defined.
constexpr double kBulk = 1e3 * kViscosity / kDt;
constexpr int kMaxSteps = 40;
constexpr double kSteadyTol = 1e-6;

struct Profile {
  std::vector<double> z, u;  // one entry per distinct node height, u averaged over x and y
  double spread = 0;         // largest |u_node - u_layer| over the layers [m/s]: 0 for 1D flow
  int steps = 0;             // steps taken until the relative velocity change fell below tol
  double last_change = 0;    // relative change of the last step
};

// Channel [0, 0.1] x [0, 0.1] x [-h, h] with one cell along x and y and `cells` across the gap.
// The transverse velocity components are fixed everywhere, so the only unknown is u_x, and the
// x and y faces are free in x: their x traction sigma_xx, sigma_xy vanishes for the 1D shear
// flow, while the shear traction sigma_xz on the x faces is taken by the fixed u_z. The plates
// z = +-h are no-slip.
//
// The test is of the steady state in the initial coordinates: the geometry update is undone
// after every step (space().displace(-du), as in tests/fem/dynamics) and the objective stress
// rotation is off, so the mesh does not shear along with the flow (u dt ~ 0.25 m per step would
// otherwise shear the 0.1 m cells by several element sizes).
Profile run_channel(double tau_y, int cells) {
  const TetraMesh mesh = box_mesh(Eigen::Vector3d(0, 0, -kHalfGap),
                                  Eigen::Vector3d(0.1, 0.1, kHalfGap), 1, 1, cells);
  IncrementalSolver<P2P1, Bingham> body(make_fe_space<P2P1>(mesh),
                                        Bingham(tau_y, kViscosity, kBulk), kDensity);
  body.set_objective_stress_update(false);
  body.set_body_force(Eigen::Vector3d(kGradient, 0, 0));
  fix_nodes(body.dirichlet(), body.space(), [](const Eigen::Vector3d&) { return true; },
            {false, true, true});
  add_clamp(body.dirichlet(), body.space(), 2, -kHalfGap);
  add_clamp(body.dirichlet(), body.space(), 2, kHalfGap);

  StepSettings step;
  step.dt = kDt;
  step.theta1 = step.theta2 = 1;
  step.inertia = true;
  const Settings ipm;  // default 1e-8 tolerances: ample for a 1e-6 steady-state stop

  Profile p;
  Vector previous = body.state().velocity;
  for (int k = 1; k <= kMaxSteps; ++k) {
    const StepReport r = body.step(step, 1, ipm);
    INFO("step " << k << ": " << r.info.brief_report());
    REQUIRE(r.advanced);
    body.space().displace(-r.displacement_increment);
    const Vector& v = body.state().velocity;
    p.last_change = (v - previous).norm() / std::max(v.norm(), 1e-300);
    p.steps = k;
    previous = v;
    if (p.last_change < kSteadyTol) break;
  }

  std::map<long long, std::vector<double>> layers;  // key: z in units of 1e-9 m
  for (Index a = 0; a < body.space().num_nodes(); ++a) {
    const double z = body.space().nodes(a, 2);
    layers[std::llround(z * 1e9)].push_back(body.state().velocity[3 * a]);
  }
  for (const auto& [key, us] : layers) {
    double mean = 0;
    for (double u : us) mean += u / static_cast<double>(us.size());
    for (double u : us) p.spread = std::max(p.spread, std::abs(u - mean));
    p.z.push_back(static_cast<double>(key) * 1e-9);
    p.u.push_back(mean);
  }
  return p;
}

double exact_velocity(double z, double y0) {
  const double s = std::max(std::abs(z), y0);
  return kGradient / (2 * kViscosity) * ((kHalfGap - y0) * (kHalfGap - y0) - (s - y0) * (s - y0));
}

// Plug half-width from the sheared zone: least-squares parabola u = a + b s + c s^2 (s = |z|)
// through the nodes with u <= 0.99 u_max, i.e. at least sqrt(0.02 u_max eta / G) ~ 0.07 h away
// from the plug edge, where the element containing the kink does not pollute the fit. The exact
// sheared profile is such a parabola with its vertex at s = y0, so -b / (2c) estimates y0.
double fitted_plug_half_width(const Profile& p) {
  const double u_max = *std::max_element(p.u.begin(), p.u.end());
  std::vector<int> use;
  for (int i = 0; i < static_cast<int>(p.u.size()); ++i)
    if (p.u[i] <= 0.99 * u_max) use.push_back(i);
  Eigen::MatrixXd A(use.size(), 3);
  Eigen::VectorXd b(use.size());
  for (std::size_t r = 0; r < use.size(); ++r) {
    const double s = std::abs(p.z[use[r]]);
    A.row(static_cast<Index>(r)) << 1, s, s * s;
    b[static_cast<Index>(r)] = p.u[use[r]];
  }
  const Eigen::Vector3d c = A.colPivHouseholderQr().solve(b);
  return -c[1] / (2 * c[2]);
}

double worst_profile_error(const Profile& p, double y0) {
  double worst = 0;
  for (std::size_t i = 0; i < p.z.size(); ++i)
    worst = std::max(worst, std::abs(p.u[i] - exact_velocity(p.z[i], y0)));
  return worst;
}

}  // namespace

TEST_CASE("Bingham plane Poiseuille flow: steady plug and profile match the closed form") {
  // tau_y = 0.3 Pa, so y0 = 0.3 m and the plug speed (G / 2 eta)(h - y0)^2 = 0.245 m/s.
  const double tau_y = 0.3, y0 = tau_y / kGradient;
  const double u_plug = kGradient / (2 * kViscosity) * (kHalfGap - y0) * (kHalfGap - y0);

  SUBCASE("plug edge on an element boundary (20 cells, y0 = 3.5 cells from the centre)") {
    // With the yield surface on element faces the exact u is piecewise quadratic and the exact
    // shear stress G z linear, both in the P2 / discontinuous-P1 spaces. The discrete steady
    // state is nevertheless not exact (measured 0.37% worst nodal error, as for the Newtonian
    // parabola below, 0.29%): the bound is the brief's 2%.
    const Profile p = run_channel(tau_y, 20);
    const double u_max = *std::max_element(p.u.begin(), p.u.end());
    const double err = worst_profile_error(p, y0);
    const double plug = fitted_plug_half_width(p);
    MESSAGE("aligned: " << p.steps << " steps (last change " << p.last_change << "), u_max "
                        << u_max << " vs " << u_plug << ", worst |u - exact| / u_plug "
                        << err / u_plug << ", plug half-width " << plug << " vs " << y0
                        << ", x/y spread " << p.spread);
    CHECK(p.last_change < kSteadyTol);
    CHECK(std::abs(u_max / u_plug - 1) < 0.02);
    CHECK(err < 0.02 * u_plug);
    CHECK(std::abs(plug / y0 - 1) < 0.02);
    // Nearly 1D: the nodes of one layer differ by 0.12% of u_plug (measured 2.9e-4 m/s, a
    // discretisation effect of the Kuhn tetrahedra, not of the x/y boundaries alone); 0.5%
    // bounds it so that a genuinely 2D/3D flow (an unfixed transverse dof) would fail.
    CHECK(p.spread < 5e-3 * u_plug);
  }

  SUBCASE("plug edge inside an element (16 cells, y0 = 2.4 cells from the centre)") {
    // Element size 0.125 m: the kink at |z| = 0.3 lies inside [0.25, 0.375], where P2 cannot
    // follow it, so the error concentrates there. The velocity still is an L2-type projection
    // of a C1 profile with a jump in u'' (size G / eta) over one element of size d, so the
    // local error is ~ (G / eta) d^2 / 8 ~ 2e-3 m/s ~ 0.8% of u_plug: within 2%. The fit uses
    // only nodes outside that element, so y0 is recovered well within 2% too.
    const Profile p = run_channel(tau_y, 16);
    const double u_max = *std::max_element(p.u.begin(), p.u.end());
    const double err = worst_profile_error(p, y0);
    const double plug = fitted_plug_half_width(p);
    MESSAGE("non-aligned: " << p.steps << " steps (last change " << p.last_change << "), u_max "
                            << u_max << " vs " << u_plug << ", worst |u - exact| / u_plug "
                            << err / u_plug << ", plug half-width " << plug << " vs " << y0);
    CHECK(p.last_change < kSteadyTol);
    CHECK(std::abs(u_max / u_plug - 1) < 0.02);
    CHECK(err < 0.02 * u_plug);
    CHECK(std::abs(plug / y0 - 1) < 0.02);
  }
}

TEST_CASE("Newtonian plane Poiseuille flow (tau_y = 0): the parabola within 1%") {
  // u = (G / 2 eta)(h^2 - z^2), peak 0.5 m/s. The parabola is in the P2 space, yet the discrete
  // steady state misses it by 0.29% of the peak (measured; not the solver's 1e-8 tolerance nor
  // the 1e-6 stop): a discretisation effect of the mixed step problem, within the 1% bound.
  const Profile p = run_channel(0.0, 16);
  const double u_peak = kGradient * kHalfGap * kHalfGap / (2 * kViscosity);
  const double err = worst_profile_error(p, 0.0);
  MESSAGE("Newtonian: " << p.steps << " steps (last change " << p.last_change
                        << "), worst |u - exact| / u_peak " << err / u_peak);
  CHECK(p.last_change < kSteadyTol);
  CHECK(err < 0.01 * u_peak);
}
