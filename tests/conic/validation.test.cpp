// Validation of the solver's inputs: every field of Settings::validate() and each of the twelve
// checks of a BlockStructure (CondensedKkt::check_structure, reached through solve() with the
// condensed method), each refused with a message that names the field.
#include <doctest/doctest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "coneflow/conic/interior_point.hpp"

using namespace coneflow;

namespace {

struct SettingsCase {
  const char* field;
  std::function<void(Settings&, double)> set;
  std::vector<double> bad;  ///< values the field must refuse
  double good;              ///< a value it accepts (so the table cannot refuse everything)
};

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

// The fields that must be finite and > 0.
std::vector<SettingsCase> settings_cases() {
  std::vector<SettingsCase> cases;
  auto positive = [&](const char* field, double Settings::*member) {
    cases.push_back({field, [member](Settings& s, double v) { s.*member = v; },
                     {0, -1, kNan, kInf}, 1e-3});
  };
  cases.push_back({"max_iterations", [](Settings& s, double v) { s.max_iterations = static_cast<int>(v); },
                   {0, -5}, 1});
  cases.push_back({"time_limit_s", [](Settings& s, double v) { s.time_limit_s = v; },
                   {0, -1, kNan}, kInf});
  positive("tol_gap_abs", &Settings::tol_gap_abs);
  positive("tol_gap_rel", &Settings::tol_gap_rel);
  positive("tol_feas", &Settings::tol_feas);
  positive("tol_infeas_abs", &Settings::tol_infeas_abs);
  positive("tol_infeas_rel", &Settings::tol_infeas_rel);
  positive("tol_ktratio", &Settings::tol_ktratio);
  positive("reduced_tol_gap_abs", &Settings::reduced_tol_gap_abs);
  positive("reduced_tol_gap_rel", &Settings::reduced_tol_gap_rel);
  positive("reduced_tol_feas", &Settings::reduced_tol_feas);
  positive("reduced_tol_infeas_abs", &Settings::reduced_tol_infeas_abs);
  positive("reduced_tol_infeas_rel", &Settings::reduced_tol_infeas_rel);
  positive("reduced_tol_ktratio", &Settings::reduced_tol_ktratio);
  cases.push_back({"max_step_fraction", [](Settings& s, double v) { s.max_step_fraction = v; },
                   {0, 1, -0.5, 1.5, kNan}, 0.5});
  positive("min_step_length", &Settings::min_step_length);
  cases.push_back({"centrality_correctors",
                   [](Settings& s, double v) { s.centrality_correctors = static_cast<int>(v); },
                   {-1, 11}, 2});
  cases.push_back({"centrality_step_increase",
                   [](Settings& s, double v) { s.centrality_step_increase = v; },
                   {0, -0.1, 1.5, kNan}, 1});
  cases.push_back({"equilibrate_max_iter",
                   [](Settings& s, double v) { s.equilibrate_max_iter = static_cast<int>(v); }, {-1}, 0});
  positive("equilibrate_min_scaling", &Settings::equilibrate_min_scaling);
  // Must be finite and >= equilibrate_min_scaling (1e-4 by default).
  cases.push_back({"equilibrate_max_scaling",
                   [](Settings& s, double v) { s.equilibrate_max_scaling = v; },
                   {1e-5, kInf, kNan}, 1e-4});
  cases.push_back({"static_regularization_constant",
                   [](Settings& s, double v) { s.static_regularization_constant = v; },
                   {-1e-8, kInf, kNan}, 0});
  cases.push_back({"static_regularization_proportional",
                   [](Settings& s, double v) { s.static_regularization_proportional = v; },
                   {-1e-30, kNan}, 0});
  positive("iterative_refinement_reltol", &Settings::iterative_refinement_reltol);
  positive("iterative_refinement_abstol", &Settings::iterative_refinement_abstol);
  cases.push_back({"iterative_refinement_progress_fraction",
                   [](Settings& s, double v) { s.iterative_refinement_progress_fraction = v; },
                   {-0.1, 1, kNan}, 0});
  cases.push_back({"iterative_refinement_max_iter",
                   [](Settings& s, double v) { s.iterative_refinement_max_iter = static_cast<int>(v); },
                   {-1}, 0});
  positive("iterative_refinement_stop_ratio", &Settings::iterative_refinement_stop_ratio);
  return cases;
}

// min 1/2 |x|^2 s.t. x0 + x2 = 1 (the global row), x0, x1 >= 0 (block 0), x2, x3 >= 0
// (block 1); optimum x = (1/2, 0, 1/2, 0). `global` adds a fifth, free variable outside the
// blocks that touches only the global row (like limit analysis' load multiplier), with cost 1:
// x0 + x2 + x4 = 1.
ConicProblem two_block_problem(bool global = false) {
  const Index n = global ? 5 : 4;
  ConicProblem p;
  std::vector<Triplet> a = {{0, 0, 1.0}, {0, 2, 1.0}, {1, 0, -1.0}, {2, 1, -1.0},
                            {3, 2, -1.0}, {4, 3, -1.0}};
  if (global) a.emplace_back(0, 4, 1.0);
  p.A.resize(5, n);
  p.A.setFromTriplets(a.begin(), a.end());
  p.b = Vector::Zero(5);
  p.b[0] = 1;
  p.q = Vector::Zero(n);
  if (global) p.q[4] = 1;
  std::vector<Triplet> pt;
  for (Index j = 0; j < 4; ++j) pt.emplace_back(j, j, 1.0);
  p.P.resize(n, n);
  p.P.setFromTriplets(pt.begin(), pt.end());
  p.cones = {zero_cone(1), nonnegative_cone(2), nonnegative_cone(2)};
  p.blocks.global_rows = 1;
  p.blocks.global_variables = global ? 1 : 0;
  p.blocks.variable_offsets = {0, 2, 4};
  p.blocks.row_offsets = {1, 3, 5};
  return p;
}

Settings condensed_settings() {
  Settings s;
  s.kkt_method = KktMethod::Condensed;
  return s;
}

// The message of solve() on `p` with the condensed method, or "" if it solved.
std::string structure_error(const ConicProblem& p) {
  try {
    solve(p, condensed_settings());
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST_CASE("validation: every Settings field refuses a bad value and names itself") {
  CHECK_NOTHROW(Settings{}.validate());
  int refused = 0;
  for (const SettingsCase& c : settings_cases()) {
    const std::string expected = std::string("Settings.") + c.field + " = ";
    for (double v : c.bad) {
      Settings s;
      c.set(s, v);
      std::string message;
      try {
        s.validate();
      } catch (const Error& e) {
        message = e.what();
      }
      INFO(c.field, " = ", v, ": '", message, "'");
      CHECK(message.find(expected) != std::string::npos);
      refused += message.find(expected) != std::string::npos;
    }
    Settings s;
    c.set(s, c.good);
    INFO(c.field, " = ", c.good, " must be accepted");
    CHECK_NOTHROW(s.validate());
  }
  // Every field validate() checks is in the table (the other five are bools and enums), and
  // every bad value of it was refused: 97 in all (17 fields > 0 with 4 each, 29 others).
  CHECK(settings_cases().size() == 28);
  CHECK(refused == 97);
  // solve() validates before it does anything.
  ConicProblem p = two_block_problem();
  Settings s;
  s.tol_gap_rel = kNan;
  CHECK_THROWS_WITH_AS(solve(p, s), doctest::Contains("Settings.tol_gap_rel = nan"), Error);
}

TEST_CASE("validation: the two-block problem solves with the condensed method") {
  // The base of the structure checks below is itself valid, so each refusal is that check's.
  const Solution solution = solve(two_block_problem(), condensed_settings());
  REQUIRE(solution.info.status == Status::Solved);
  CHECK(solution.x[0] == doctest::Approx(0.5).epsilon(1e-7));
  CHECK(solution.x[2] == doctest::Approx(0.5).epsilon(1e-7));
  // With the bordered global variable (free, cost 1): stationarity gives x0 = x2 = lambda and
  // 1 = lambda, so x = (1, 0, 1, 0, -1) and the objective 1/2 (1 + 1) - 1 = 0.
  const Solution bordered = solve(two_block_problem(true), condensed_settings());
  REQUIRE(bordered.info.status == Status::Solved);
  CHECK(bordered.x[0] == doctest::Approx(1).epsilon(1e-7));
  CHECK(bordered.x[4] == doctest::Approx(-1).epsilon(1e-7));
  CHECK(std::abs(bordered.info.primal_objective) < 1e-7);
}

TEST_CASE("validation: each BlockStructure check refuses its inconsistency and says which") {
  auto refused = [](const ConicProblem& p, const char* needle) {
    const std::string message = structure_error(p);
    INFO("message: '", message, "'");
    CHECK(message.find(needle) != std::string::npos);
  };
  SUBCASE("1. offset arrays: fewer than one block, or sizes that differ") {
    ConicProblem p = two_block_problem();
    p.blocks.variable_offsets = {0};
    p.blocks.row_offsets = {1};
    refused(p, "BlockStructure: variable_offsets has 1 entries and row_offsets 1");
    p = two_block_problem();
    p.blocks.row_offsets = {1, 5};
    refused(p, "BlockStructure: variable_offsets has 3 entries and row_offsets 2");
  }
  SUBCASE("2. global_variables out of 0..n") {
    ConicProblem p = two_block_problem();
    p.blocks.global_variables = 5;
    refused(p, "BlockStructure.global_variables = 5: it must be in 0..4");
    p.blocks.global_variables = -1;
    refused(p, "BlockStructure.global_variables = -1");
  }
  SUBCASE("3. variable_offsets not from 0 to n - global_variables") {
    ConicProblem p = two_block_problem();
    p.blocks.variable_offsets = {0, 2, 3};
    refused(p, "BlockStructure.variable_offsets runs from 0 to 3: it must run from 0 to 4");
    p.blocks.variable_offsets = {1, 2, 4};
    refused(p, "BlockStructure.variable_offsets runs from 1 to 4");
  }
  SUBCASE("4. row_offsets not from global_rows to m, or global_rows < 0") {
    ConicProblem p = two_block_problem();
    p.blocks.row_offsets = {0, 3, 5};
    refused(p, "BlockStructure.row_offsets runs from 0 to 5: it must run from global_rows = 1");
    p.blocks.row_offsets = {1, 3, 4};
    refused(p, "BlockStructure.row_offsets runs from 1 to 4: it must run from global_rows = 1 to "
               "the row count 5");
    p = two_block_problem();
    p.blocks.global_rows = -1;
    refused(p, "it must run from global_rows = -1");
  }
  SUBCASE("5. a block without variables or with decreasing rows") {
    ConicProblem p = two_block_problem();
    p.blocks.variable_offsets = {0, 0, 4};
    refused(p, "BlockStructure: block 0 has a non-increasing offset");
    p = two_block_problem();
    p.blocks.row_offsets = {1, 6, 5};
    refused(p, "BlockStructure: block 1 has a non-increasing offset");
  }
  SUBCASE("6. a cone that is not a zero cone among the global rows") {
    ConicProblem p = two_block_problem();
    p.blocks.global_rows = 2;
    p.blocks.row_offsets = {2, 3, 5};
    refused(p, "BlockStructure: cone 1 (nonnegative, rows 1..2) overlaps the global rows 0..1");
  }
  SUBCASE("7. a zero cone inside a block") {
    ConicProblem p = two_block_problem();
    p.cones = {zero_cone(1), zero_cone(2), nonnegative_cone(2)};
    refused(p, "BlockStructure: cone 1 is a zero cone inside block 0");
  }
  SUBCASE("8. a cone across two blocks") {
    ConicProblem p = two_block_problem();
    p.cones = {zero_cone(1), nonnegative_cone(1), nonnegative_cone(3)};
    refused(p, "BlockStructure: cone 2 (rows 2..4) straddles two blocks");
  }
  SUBCASE("9. a global variable in a block's rows") {
    ConicProblem p = two_block_problem(true);
    p.A.coeffRef(1, 4) = 1;
    refused(p, "BlockStructure: global variable 4 has A(1, 4) outside the global rows");
  }
  SUBCASE("10. P on a global variable") {
    ConicProblem p = two_block_problem(true);
    p.P.coeffRef(4, 4) = 1;
    refused(p, "BlockStructure: P(4, 4) touches global variable 4");
  }
  SUBCASE("11. A coupling a block's rows with another block's variables") {
    ConicProblem p = two_block_problem();
    p.A.coeffRef(1, 2) = 1;
    refused(p, "BlockStructure: A(1, 2) couples row block 0 with variable block 1");
  }
  SUBCASE("12. P coupling two blocks") {
    ConicProblem p = two_block_problem();
    p.P.coeffRef(0, 2) = 0.5;
    refused(p, "couples two blocks: P must be block diagonal");
  }
}
