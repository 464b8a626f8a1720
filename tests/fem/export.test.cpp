// Export of a step: the step problem written as CBF (write_cbf turns the quadratic objective into
// the paper's epigraph form with a rotated cone, eq. 37) and solved by an independent solver,
// CVXOPT through tools/cvxopt_cbf.py, must give coneflow's optimum; and the VTU output of a
// solid's state (io/write_solid.hpp) holds the fields it promises.
#include <doctest/doctest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <unistd.h>

#include "coneflow/conic/cbf_writer.hpp"
#include "coneflow/conic/interior_point.hpp"
#include "coneflow/fem/incremental_solver.hpp"
#include "coneflow/io/write_solid.hpp"
#include "coneflow/material/drucker_prager.hpp"
#include "coneflow/material/elastic.hpp"
#include "coneflow/mesh/box.hpp"
#include "support/run_cvxopt.hpp"

using namespace coneflow;

namespace {

namespace fs = std::filesystem;

Settings tight() {
  Settings s;
  s.tol_gap_abs = s.tol_gap_rel = 1e-10;
  s.tol_feas = 1e-10;
  return s;
}

// CVXOPT stops at 1e-9 (tools/cvxopt_cbf.py), ours at 1e-10 (elastic) or the default 1e-8
// (Drucker-Prager): the objectives agree to 1e-6 relative. The constant term must matter at that
// tolerance, or the check would not see a writer that drops it.
void compare(const ConicProblem& problem, const std::string& name, const Settings& settings) {
  const Solution ours = solve(problem, settings);
  INFO(ours.info.brief_report());
  REQUIRE(ours.info.status == Status::Solved);
  const test::CvxoptResult cvx = test::run_cvxopt(problem, name);
  INFO(cvx.raw);
  REQUIRE(cvx.status == "optimal");
  const double p = ours.info.primal_objective;
  MESSAGE(name << ": coneflow " << p << ", CVXOPT " << cvx.objective << ", relative difference "
               << std::abs(cvx.objective - p) / std::abs(p) << ", constant "
               << problem.objective_constant);
  CHECK(std::abs(cvx.objective - p) <= 1e-6 * std::abs(p));
  if (problem.objective_constant != 0) CHECK(std::abs(problem.objective_constant) > 1e-4 * std::abs(p));
}

// A clamped 1 m x 0.5 m x 0.5 m block of one cell (6 P2P1 tetrahedra) under gravity: CVXOPT
// treats the epigraph's rotated cone (one per block of P, 54 variables per element) densely, so
// the size is kept small.
template <class Material>
IncrementalSolver<P2P1, Material> block(const Material& material) {
  const TetraMesh mesh = box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 0.5, 0.5), 1, 1, 1);
  IncrementalSolver<P2P1, Material> body(make_fe_space<P2P1>(mesh), material, 2000);
  add_clamp(body.dirichlet(), body.space(), 0, 0.0);
  body.set_body_force(Eigen::Vector3d(0, 0, -2000 * 9.81));
  return body;
}

StepSettings dynamic_step() {
  StepSettings step;
  step.dt = 0.01;
  step.theta1 = step.theta2 = 0.5;
  return step;
}

}  // namespace

TEST_CASE("An elastic dynamic step exported as CBF: CVXOPT finds coneflow's objective") {
  auto body = block(Elastic(1e7, 0.3));
  // First step from rest (no constant), then the second one, which starts from stresses and
  // velocities (constant 1/2 sigma_n' C sigma_n, theta terms in the right-hand side).
  compare(body.build(dynamic_step(), 1).problem, "elastic_step1", tight());
  REQUIRE(body.step(dynamic_step(), 1, tight()).advanced);
  const StepProblem second = body.build(dynamic_step(), 1);
  REQUIRE(second.problem.objective_constant > 0);
  compare(second.problem, "elastic_step2", tight());
}

TEST_CASE("A Drucker-Prager dynamic step near yield exported as CBF: CVXOPT agrees") {
  const DruckerPrager<> dp(1e7, 0.3, 10e3, 30 * M_PI / 180);
  auto body = block(dp);
  // Every stress node at 95% of its strength: mean stress -20 kPa and a deviator in the xz plane
  // (sqrt(J2) = tau), so the step's cones are active or nearly so.
  const double p = -20e3, tau = 0.95 * (dp.k() - dp.alpha() * 3 * p);
  Eigen::Matrix<double, 6, 1> sigma;
  sigma << p, p, p, 0, tau, 0;
  REQUIRE(dp.utilisation(sigma) == doctest::Approx(0.95).epsilon(1e-9));
  for (auto& s : body.state().stress)
    for (int v = 0; v < P2P1::stress_nodes; ++v) s.segment<6>(6 * v) = sigma;
  const StepProblem sp = body.build(dynamic_step(), 1);
  REQUIRE(sp.problem.objective_constant > 0);
  compare(sp.problem, "drucker_prager_step", Settings{});
}

TEST_CASE("write_solid writes displacement, velocity, stress, mean stress and sqrt(J2)") {
  auto body = block(Elastic(1e7, 0.3));
  REQUIRE(body.step(dynamic_step(), 1, tight()).advanced);
  const fs::path path = fs::temp_directory_path() / ("coneflow_solid_" + std::to_string(::getpid()) + ".vtu");
  write_solid(path.string(), body, VtuEncoding::Ascii);
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  fs::remove(path);
  const std::string vtu = text.str();
  // Quadratic tetrahedra on every P2 node; the names are the documented ones.
  CHECK(vtu.find("NumberOfPoints=\"" + std::to_string(body.space().num_nodes()) + "\"") != std::string::npos);
  CHECK(vtu.find("NumberOfCells=\"6\"") != std::string::npos);
  for (const char* name : {"displacement [m]", "velocity [m/s]", "stress [Pa]", "mean stress [Pa]", "sqrt(J2) [Pa]"})
    CHECK_MESSAGE(vtu.find(std::string("Name=\"") + name + "\"") != std::string::npos, name);

  // The first cell's mean stress is I1/3 of its element-mean stress (read back from the file).
  auto values_of = [&](const std::string& name, std::size_t after) {
    const std::size_t at = vtu.find("Name=\"" + name + "\"", after);
    const std::size_t start = vtu.find('>', at) + 1;
    std::istringstream numbers(vtu.substr(start, vtu.find('<', start) - start));
    std::vector<double> v;
    for (double x; numbers >> x;) v.push_back(x);
    return v;
  };
  const std::size_t cells = vtu.find("<CellData");
  REQUIRE(cells != std::string::npos);
  const std::vector<double> mean = values_of("mean stress [Pa]", cells);
  const auto& s0 = body.state().stress[0];
  double i1 = 0;
  for (int v = 0; v < 4; ++v) i1 += (s0[6 * v] + s0[6 * v + 1] + s0[6 * v + 2]) / 4;
  REQUIRE(mean.size() == 6);
  // ASCII output carries 17 significant digits: exact up to the last rounding.
  CHECK(mean[0] == doctest::Approx(i1 / 3).epsilon(1e-14));
  CHECK(std::abs(i1) > 0);
}
