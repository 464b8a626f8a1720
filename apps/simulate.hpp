// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
// The definition of coneflow::apps::simulate<Yield>() (declared in scenario.hpp), included only
// by the apps/run_*.cpp files that instantiate it.

#include <algorithm>
#include <cstdio>

#include "scenario.hpp"

namespace coneflow::apps {

template <class Yield>
int simulate(const Scenario& s, Yield material, const std::string& description) {
  Simulation<P2P1, Yield> sim(s.mesh, std::move(material), s.density, s.gravity, s.walls,
                              s.settings);
  if (s.geostatic) {
    // sigma_zz = rho g_z (surface - z) below the surface (compression negative), sigma_xx =
    // sigma_yy = k0 sigma_zz: a body at rest under gravity along -z.
    const double rho_g = s.density * s.gravity.z();
    const double k0 = s.k0, top = s.surface_z;
    sim.set_initial_stress([rho_g, k0, top](const Eigen::Vector3d& x) {
      Eigen::Matrix<double, 6, 1> sigma = Eigen::Matrix<double, 6, 1>::Zero();
      sigma[2] = rho_g * std::max(0.0, top - x[2]);
      sigma[0] = sigma[1] = k0 * sigma[2];
      return sigma;
    });
  }
  std::printf("coneflow-run: %s: %s, %d tetrahedra (P2P1), %zu walls, dt = %g s, to t = %g s%s\n",
              description.c_str(), Yield::name, static_cast<int>(s.mesh.num_tetrahedra()),
              s.walls.size(), s.settings.dt, s.t_end,
              s.max_steps ? detail::concat(" or ", s.max_steps, " steps").c_str() : "");
  std::fflush(stdout);
  const RunSummary summary = sim.run(s.t_end, {}, s.max_steps);
  std::printf("coneflow-run: %s after %ld steps (t = %g s, %.1f s wall)\n", summary.stopped.c_str(),
              summary.steps, summary.time, summary.wall_time_s);
  if (!s.settings.output_dir.empty())
    std::printf("coneflow-run: wrote %s/%s.pvd, history.csv, summary.json\n",
                s.settings.output_dir.c_str(), s.settings.name.c_str());
  return 0;
}

}  // namespace coneflow::apps
