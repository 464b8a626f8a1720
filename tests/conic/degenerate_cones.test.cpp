// Cones of the smallest dimensions the CBF format allows, read from CBF text and solved, against
// closed-form optima (objective, primal point, multipliers) and certificates: the 1-dimensional
// second-order cone {x0 >= 0}, the 2-dimensional rotated cone {2 x1 x2 >= 0, x1, x2 >= 0} (the
// quadrant), the 1x1 PSD cone {X >= 0} as a variable and as a constraint, problems with no
// variables or no rows; and the clear Errors for what CBF does not allow (cones of dimension 0,
// QR of dimension 1, PSD order 0).
#include <doctest/doctest.h>

#include <cmath>
#include <sstream>
#include <string>
#include <vector>

#include "coneflow/conic/cbf.hpp"
#include "coneflow/conic/interior_point.hpp"

using namespace coneflow;

namespace {

struct DegenerateRun {
  CbfModel model;
  Solution solution;
  double objective = 0;  ///< in the file's sense
};

DegenerateRun solve_cbf_text(const std::string& body, KktMethod method = KktMethod::Automatic) {
  std::istringstream in("VER\n3\n" + body);
  DegenerateRun run;
  run.model = parse_cbf_model(in, "degenerate.cbf");
  Settings settings;
  settings.kkt_method = method;
  run.solution = solve(run.model.problem, settings);
  run.objective = run.model.file_objective(run.solution.info.primal_objective);
  return run;
}

std::string degenerate_parse_error(const std::string& body) {
  std::istringstream in("VER\n3\n" + body);
  try {
    parse_cbf_model(in, "degenerate.cbf");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

// Default tolerances are 1e-8 on the relative gap and residuals; the objective of a problem of
// unit data is then right to a few 1e-8 (observed: 2e-10), the point to about the square root
// of the gap where the optimum is on a face of the cone (x2 of the quadrant case: 7e-10).
constexpr double kObjectiveTol = 1e-7;
constexpr double kPointTol = 1e-6;

void check_optimum(const DegenerateRun& run, double objective, const std::vector<double>& x) {
  INFO(run.solution.info.brief_report());
  REQUIRE(run.solution.info.status == Status::Solved);
  CHECK(run.objective == doctest::Approx(objective).epsilon(kObjectiveTol));
  REQUIRE(run.solution.x.size() == static_cast<Index>(x.size()));
  for (std::size_t j = 0; j < x.size(); ++j)
    CHECK(std::abs(run.solution.x[static_cast<Index>(j)] - x[j]) < kPointTol);
}

}  // namespace

TEST_CASE("degenerate cones: the 1-dimensional second-order cone is x0 >= 0") {
  for (KktMethod method : {KktMethod::Automatic, KktMethod::Generic}) {
    // min x  s.t. x - 2 in Q^1: optimum x = 2, the multiplier of the row is 1 (d/db of 2).
    const DegenerateRun bound = solve_cbf_text(
        "VAR\n1 1\nF 1\nCON\n1 1\nQ 1\nOBJACOORD\n1\n0 1\nACOORD\n1\n0 0 1\nBCOORD\n1\n0 -2\n",
        method);
    check_optimum(bound, 2, {2});
    CHECK(bound.solution.z[0] == doctest::Approx(1).epsilon(kObjectiveTol));
    CHECK(bound.solution.s[0] == doctest::Approx(0).epsilon(kPointTol));
  }
  // Next to a 3-dimensional cone (offsets): x0 = 1.5 from Q^1 with an equality, and
  // min x1 s.t. (x1, x2, x3) in Q^3, x2 = x3 = 1: x1 = sqrt(2). Objective 1.5 + sqrt(2).
  check_optimum(solve_cbf_text("VAR\n4 2\nQ 1\nQ 3\nCON\n3 1\nL= 3\nOBJACOORD\n2\n0 1\n1 1\n"
                               "ACOORD\n3\n0 0 1\n1 2 1\n2 3 1\nBCOORD\n3\n0 -1.5\n1 -1\n2 -1\n"),
                1.5 + std::sqrt(2.0), {1.5, std::sqrt(2.0), 1, 1});
  // x in Q^1 and x <= -1: infeasible; min -x over Q^1: unbounded.
  const DegenerateRun infeasible = solve_cbf_text(
      "VAR\n1 1\nQ 1\nCON\n1 1\nL- 1\nACOORD\n1\n0 0 1\nBCOORD\n1\n0 1\n");
  CHECK(infeasible.solution.info.status == Status::PrimalInfeasible);
  const DegenerateRun unbounded = solve_cbf_text("VAR\n1 1\nQ 1\nOBJACOORD\n1\n0 -1\n");
  CHECK(unbounded.solution.info.status == Status::DualInfeasible);
}

TEST_CASE("degenerate cones: the 2-dimensional rotated cone is the quadrant x1, x2 >= 0") {
  for (KktMethod method : {KktMethod::Automatic, KktMethod::Generic}) {
    // min x1 + 2 x2  s.t. (x1, x2) in QR^2, x1 + x2 >= 1: the cheaper x1 takes all, optimum 1.
    check_optimum(solve_cbf_text("VAR\n2 1\nQR 2\nCON\n1 1\nL+ 1\nOBJACOORD\n2\n0 1\n1 2\n"
                                 "ACOORD\n2\n0 0 1\n0 1 1\nBCOORD\n1\n0 -1\n",
                                 method),
                  1, {1, 0});
  }
  // max x1 s.t. x1 <= 3, x2 <= 5 over QR^2: 3 (x2 anywhere in [0, 5]: only x1 is checked).
  const DegenerateRun max = solve_cbf_text(
      "OBJSENSE\nMAX\nVAR\n2 1\nQR 2\nCON\n2 1\nL- 2\nOBJACOORD\n1\n0 1\n"
      "ACOORD\n2\n0 0 1\n1 1 1\nBCOORD\n2\n0 -3\n1 -5\n");
  REQUIRE(max.solution.info.status == Status::Solved);
  CHECK(max.objective == doctest::Approx(3).epsilon(kObjectiveTol));
  CHECK(max.solution.x[1] > -kPointTol);
  CHECK(max.solution.x[1] < 5 + kPointTol);
  // x1 <= -1 leaves the quadrant: infeasible.
  CHECK(solve_cbf_text("VAR\n2 1\nQR 2\nCON\n1 1\nL- 1\nACOORD\n1\n0 0 1\nBCOORD\n1\n0 1\n")
            .solution.info.status == Status::PrimalInfeasible);
  // The first dimension with a square: 2 x1 x2 >= x3^2 = 1, min x1 + x2 = sqrt(2) at 1/sqrt(2).
  check_optimum(solve_cbf_text("VAR\n3 1\nQR 3\nCON\n1 1\nL= 1\nOBJACOORD\n2\n0 1\n1 1\n"
                               "ACOORD\n1\n0 2 1\nBCOORD\n1\n0 -1\n"),
                std::sqrt(2.0), {1 / std::sqrt(2.0), 1 / std::sqrt(2.0), 1});
}

TEST_CASE("degenerate cones: the 1x1 PSD cone is X >= 0, as a variable and as a constraint") {
  for (KktMethod method : {KktMethod::Automatic, KktMethod::Generic}) {
    // PSD variable X (order 1): min X s.t. X >= 3. The row's multiplier is 1, the cone's 0.
    const DegenerateRun var = solve_cbf_text(
        "PSDVAR\n1\n1\nCON\n1 1\nL+ 1\nOBJFCOORD\n1\n0 0 0 1\nFCOORD\n1\n0 0 0 0 1\n"
        "BCOORD\n1\n0 -3\n",
        method);
    check_optimum(var, 3, {3});
    CHECK(var.solution.z[0] == doctest::Approx(1).epsilon(kObjectiveTol));
    CHECK(std::abs(var.solution.z[1]) < kPointTol);
  }
  // PSDCON of order 1: x - 5 >= 0, min x = 5; 4 - x >= 0, max x = 4.
  check_optimum(solve_cbf_text("VAR\n1 1\nF 1\nPSDCON\n1\n1\nOBJACOORD\n1\n0 1\n"
                               "HCOORD\n1\n0 0 0 0 1\nDCOORD\n1\n0 0 0 -5\n"),
                5, {5});
  check_optimum(solve_cbf_text("OBJSENSE\nMAX\nVAR\n1 1\nF 1\nPSDCON\n1\n1\nOBJACOORD\n1\n0 1\n"
                               "HCOORD\n1\n0 0 0 0 -1\nDCOORD\n1\n0 0 0 4\n"),
                4, {4});
  CHECK(solve_cbf_text("PSDVAR\n1\n1\nOBJFCOORD\n1\n0 0 0 -1\n").solution.info.status ==
        Status::DualInfeasible);
  CHECK(solve_cbf_text("PSDVAR\n1\n1\nCON\n1 1\nL- 1\nFCOORD\n1\n0 0 0 0 1\nBCOORD\n1\n0 1\n")
            .solution.info.status == Status::PrimalInfeasible);
}

TEST_CASE("degenerate cones: no variables, no rows, and the dimensions CBF does not allow") {
  // Empty sections are allowed: the optimum is the objective constant, or a certificate when a
  // row without variables is violated (-1 >= 0).
  const DegenerateRun empty = solve_cbf_text("VAR\n0 0\nCON\n0 0\nPSDVAR\n0\nOBJBCOORD\n2.5\n");
  REQUIRE(empty.solution.info.status == Status::Solved);
  CHECK(empty.objective == 2.5);
  CHECK(empty.model.problem.variables() == 0);
  CHECK(empty.model.problem.rows() == 0);
  const DegenerateRun trivially = solve_cbf_text("VAR\n0 0\nCON\n1 1\nL+ 1\nBCOORD\n1\n0 1\n"
                                                 "OBJBCOORD\n2.5\n");
  REQUIRE(trivially.solution.info.status == Status::Solved);
  CHECK(trivially.objective == doctest::Approx(2.5).epsilon(kObjectiveTol));
  CHECK(solve_cbf_text("VAR\n0 0\nCON\n1 1\nL+ 1\nBCOORD\n1\n0 -1\n").solution.info.status ==
        Status::PrimalInfeasible);
  // A free variable and nothing else: optimum 0; with a cost, unbounded.
  CHECK(solve_cbf_text("VAR\n1 1\nF 1\n").solution.info.status == Status::Solved);
  CHECK(solve_cbf_text("VAR\n1 1\nF 1\nOBJACOORD\n1\n0 1\n").solution.info.status ==
        Status::DualInfeasible);

  // Every cone takes at least one scalar, a rotated cone two, a PSD matrix order >= 1.
  for (const char* cone : {"F", "L+", "L-", "L=", "Q"})
    CHECK_MESSAGE(degenerate_parse_error(std::string("VAR\n2 2\n") + cone + " 0\nF 2\n")
                          .find(std::string("cone ") + cone + " of dimension 0: it must be >= 1") !=
                      std::string::npos,
                  cone);
  CHECK(degenerate_parse_error("VAR\n1 1\nQR 1\n").find("cone QR of dimension 1: it must be >= 2") !=
        std::string::npos);
  CHECK(degenerate_parse_error("CON\n3 3\nQR 1\nL+ 1\nL+ 1\n")
            .find("cone QR of dimension 1: it must be >= 2") != std::string::npos);
  CHECK(degenerate_parse_error("PSDVAR\n1\n0\n").find("PSDVAR: matrix order 0 must be >= 1") !=
        std::string::npos);
  CHECK(degenerate_parse_error("PSDCON\n1\n0\n").find("PSDCON: matrix order 0 must be >= 1") !=
        std::string::npos);
  // The same limits hold for a problem built in code.
  ConicProblem p;
  p.q = Vector::Zero(1);
  p.b = Vector::Zero(1);
  p.A = SparseMatrix(1, 1);
  p.cones = {rotated_second_order_cone(1)};
  CHECK_THROWS_WITH_AS(p.validate(),
                       doctest::Contains("cones[0].dim = 1 for a rotated second-order cone"), Error);
  p.cones = {second_order_cone(0), nonnegative_cone(1)};
  CHECK_THROWS_WITH_AS(p.validate(), doctest::Contains("cones[0].dim = 0 for a second-order cone"),
                       Error);
}
