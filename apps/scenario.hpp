// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
// coneflow-run's scenario as C++ (what apps/coneflow_run.cpp reads from the JSON file) and the
// run of one Simulation per yield model. simulate<Yield>() is defined in simulate.hpp and
// instantiated once per model in apps/run_*.cpp: ten Simulation types compiled in five
// translation units instead of one, so the build runs in parallel (and needs less memory).

#include <string>
#include <vector>

#include "coneflow/coneflow.hpp"

namespace coneflow::apps {

/// Everything of the scenario but the material, which picks the Simulation's type.
struct Scenario {
  TetraMesh mesh;
  double density = 0;
  Eigen::Vector3d gravity = Eigen::Vector3d::Zero();
  std::vector<RigidWall> walls;
  SimulationSettings settings;
  double t_end = 0;
  long max_steps = 0;
  bool geostatic = false;
  double k0 = 0, surface_z = 0;
};

/// Builds and runs the Simulation of `s` with `material`; prints a first and a last line and
/// returns the exit code (0). Throws Error if the run fails.
template <class Yield>
int simulate(const Scenario& s, Yield material, const std::string& description);

}  // namespace coneflow::apps
