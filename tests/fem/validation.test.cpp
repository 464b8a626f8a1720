// Validation of the step's inputs, each refused with a message naming the field: every branch
// of StepSettings::validate(), the density and the sizes checked by build_step_problem, and
// DirichletConditions::fix (component, node, increment).
#include <doctest/doctest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "coneflow/fem/dirichlet.hpp"
#include "coneflow/fem/step_problem.hpp"
#include "coneflow/material/elastic.hpp"
#include "coneflow/mesh/box.hpp"

using namespace coneflow;

namespace {

constexpr double kValNan = std::numeric_limits<double>::quiet_NaN();
constexpr double kValInf = std::numeric_limits<double>::infinity();

struct StepSettingsCase {
  const char* field;
  std::function<void(StepSettings&, double)> set;
  std::vector<double> bad;
  double good;
};

std::vector<StepSettingsCase> step_settings_cases() {
  return {
      {"dt", [](StepSettings& s, double v) { s.dt = v; }, {0, -0.1, kValNan, kValInf}, 1e-3},
      {"theta1", [](StepSettings& s, double v) { s.theta1 = v; }, {0, -0.5, 1.01, kValNan}, 0.5},
      {"theta2", [](StepSettings& s, double v) { s.theta2 = v; }, {0, -0.5, 1.01, kValNan}, 1},
      {"corrector_passes",
       [](StepSettings& s, double v) { s.corrector_passes = static_cast<int>(v); }, {0, -1, 51}, 50},
      {"corrector_tolerance", [](StepSettings& s, double v) { s.corrector_tolerance = v; },
       {-1e-9, 1, kValNan, kValInf}, 0},
      {"corrector_acceleration",
       [](StepSettings& s, double v) { s.corrector_acceleration = static_cast<int>(v); }, {-1, 11}, 10},
  };
}

// One P2 cube of 6 tetrahedra, elastic, with its fixed base: the smallest valid step.
struct SmallStep {
  FeSpace<P2P1> space = make_fe_space<P2P1>(
      box_mesh(Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones(), 1, 1, 1));
  Elastic material{1e6, 0.3};
  StepState<P2P1> state = StepState<P2P1>::zero(space.num_elements(), space.num_dofs());
  DirichletConditions bc{space.num_dofs()};
  Vector forces = Vector::Zero(space.num_dofs());
  StepSettings settings;

  SmallStep() { add_clamp(bc, space, 2, 0.0); }
  StepProblem build(double density = 2000) const {
    return build_step_problem(space, material, density, state, bc, forces, settings);
  }
};

}  // namespace

TEST_CASE("validation: every StepSettings branch refuses its bad values and names the field") {
  CHECK_NOTHROW(StepSettings{}.validate());
  int refused = 0;
  for (const StepSettingsCase& c : step_settings_cases()) {
    const std::string expected = std::string("StepSettings.") + c.field + " = ";
    for (double v : c.bad) {
      StepSettings s;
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
    StepSettings s;
    c.set(s, c.good);
    INFO(c.field, " = ", c.good, " must be accepted");
    CHECK_NOTHROW(s.validate());
  }
  CHECK(refused == 21);
  // build_step_problem validates its settings first.
  SmallStep step;
  step.settings.dt = -1;
  CHECK_THROWS_WITH_AS(step.build(), doctest::Contains("StepSettings.dt = -1"), Error);
}

TEST_CASE("validation: build_step_problem refuses a bad density and mismatched inputs") {
  SmallStep step;
  CHECK_NOTHROW(step.build());
  for (double rho : {0.0, -2000.0, kValNan, kValInf}) {
    INFO("density ", rho);
    CHECK_THROWS_WITH_AS(step.build(rho), doctest::Contains("density = "), Error);
    CHECK_THROWS_WITH_AS(step.build(rho), doctest::Contains("for a dynamic step"), Error);
  }
  // A static step has no inertia: the density is not used and not checked.
  step.settings.inertia = false;
  CHECK_NOTHROW(step.build(0.0));
  step.settings.inertia = true;

  SUBCASE("Dirichlet conditions of another space") {
    step.bc = DirichletConditions(step.space.num_dofs() - 3);
    CHECK_THROWS_WITH_AS(step.build(), doctest::Contains("DirichletConditions cover"), Error);
  }
  SUBCASE("external forces of the wrong size or not finite") {
    step.forces = Vector::Zero(step.space.num_dofs() + 1);
    CHECK_THROWS_WITH_AS(step.build(), doctest::Contains("external_forces has"), Error);
    step.forces = Vector::Zero(step.space.num_dofs());
    step.forces[4] = kValNan;
    CHECK_THROWS_WITH_AS(step.build(), doctest::Contains("external_forces has"), Error);
  }
  SUBCASE("a stress state of another mesh, or a non-finite one") {
    step.state.stress.pop_back();
    CHECK_THROWS_WITH_AS(step.build(), doctest::Contains("StepState.stress has 5 elements"), Error);
    step.state = StepState<P2P1>::zero(step.space.num_elements(), step.space.num_dofs());
    step.state.stress[3][7] = kValInf;
    CHECK_THROWS_WITH_AS(step.build(), doctest::Contains("StepState.stress of element 3"), Error);
  }
  SUBCASE("a velocity of the wrong size (dynamic steps only)") {
    step.state.velocity = Vector::Zero(5);
    CHECK_THROWS_WITH_AS(step.build(), doctest::Contains("StepState.velocity has 5 entries"), Error);
    step.settings.inertia = false;
    CHECK_NOTHROW(step.build());
  }
}

TEST_CASE("validation: DirichletConditions::fix refuses a bad component, node or increment") {
  DirichletConditions bc(30);  // 10 nodes
  bc.fix(9, 2, 0.25);
  CHECK(bc.fixed[29] == 1);
  CHECK(bc.increment[29] == 0.25);
  CHECK_THROWS_WITH_AS(bc.fix(0, 3), doctest::Contains("component = 3 is invalid: 0, 1 or 2"), Error);
  CHECK_THROWS_WITH_AS(bc.fix(0, -1), doctest::Contains("component = -1"), Error);
  CHECK_THROWS_WITH_AS(bc.fix(10, 0), doctest::Contains("node = 10 is invalid: 0..9"), Error);
  CHECK_THROWS_WITH_AS(bc.fix(-1, 2), doctest::Contains("node = -1"), Error);
  // A node number whose dof 3 node + component does not fit in Index is refused too (computing
  // the dof first overflowed: undefined behaviour, caught by UBSan).
  CHECK_THROWS_WITH_AS(bc.fix(std::numeric_limits<Index>::max(), 1),
                       doctest::Contains("node = 2147483647"), Error);
  CHECK_THROWS_WITH_AS(bc.fix(1, 1, kValNan), doctest::Contains("prescribed increment = nan"), Error);
  CHECK_THROWS_WITH_AS(bc.fix(1, 1, -kValInf), doctest::Contains("prescribed increment = -inf"),
                       Error);
  // Refused calls changed nothing.
  CHECK(bc.num_fixed() == 1);
}
