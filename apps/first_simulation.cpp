// SPDX-License-Identifier: GPL-3.0-or-later
// A first PFEM simulation of your own (docs/getting-started.md walks through it; built with
// -DCONEFLOW_BUILD_APPS=ON): a 1 m cube of
// cohesive-frictional soil standing on a no-slip floor, its four sides free, released at t = 0
// and followed for a few steps. Writes first_out/block.pvd (open it in ParaView), history.csv
// and summary.json.
//
//   first_simulation [STEPS [OUT]]      (default 10 steps of 0.02 s into first_out/)
#include <coneflow/coneflow.hpp>

#include <cstdio>
#include <cstdlib>

int main(int argc, char** argv) {
  using namespace coneflow;
  // STEPS: a whole number >= 1 (0 would mean "no limit" to Simulation::run: 10 s of flow).
  long steps = 10;
  if (argc > 1) {
    char* end = nullptr;
    steps = std::strtol(argv[1], &end, 10);
    if (end == argv[1] || *end != '\0' || steps < 1) {
      std::fprintf(stderr, "error: STEPS = '%s' is invalid: a whole number >= 1\n"
                           "usage: first_simulation [STEPS [OUT]]\n", argv[1]);
      return 2;
    }
  }

  // The body: a box mesh of 2 x 2 x 2 cells (6 tetrahedra each) of [0, 1]^3 m.
  const TetraMesh mesh = box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1), 2, 2, 2);

  // The material: Drucker-Prager, E = 1 MPa, nu = 0.3, c = 1 kPa, phi = 30 deg, psi = 0.
  const double pi = 3.14159265358979323846;
  const DruckerPrager<> soil(1e6, 0.3, 1e3, 30 * pi / 180, 0.0);

  // The floor z = 0 holds what reaches it.
  const RigidWall floor = plane_wall("floor", {0, 0, 0}, {0, 0, 1}, WallKind::NoSlip);

  SimulationSettings settings;  // dt = 0.02 s, alpha = 1.4, a remesh before every step
  settings.output_dir = argc > 2 ? argv[2] : "first_out";
  settings.name = "block";
  settings.checkpoint_interval = 0;

  Simulation<P2P1, DruckerPrager<>> sim(mesh, soil, 1800.0, Eigen::Vector3d(0, 0, -9.81), {floor},
                                        settings);
  const RunSummary summary = sim.run(/*t_end [s]*/ 10.0, /*observer*/ {}, steps);
  std::printf("%s after %ld steps, t = %g s; the last step: %d IPM iterations, kinetic energy "
              "%.4g J\n",
              summary.stopped.c_str(), summary.steps, summary.time,
              sim.history().back().ipm_iterations, sim.history().back().kinetic_energy);
  return 0;
}
