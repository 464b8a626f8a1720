// slump: the slump test of a viscoplastic (Bingham) material. A column of height H and radius R
// (a cylinder, or a square prism of half-side R) is released at t = 0 on a no-slip base and
// followed by coneflow's PFEM until it comes to rest; the slump H - h_final measures the yield
// stress (Pashias et al. 1996; Roussel & Coussot 2005).
//
//   slump [--yield-stress PA] [--viscosity PA_S] [--density KG_M3] [--height M] [--radius M]
//         [--shape cylinder|square] [--elements N] [--dt S] [--t-end S] [--bulk-modulus PA]
//         [--rest-steps N] [--steps K] [--out DIR] [--json FILE] [--quiet]
//
// Model: Bingham (material/bingham.hpp): sqrt(J2) of the plastic part of the deviator at most
// tau_y (--yield-stress), the rest viscous with viscosity eta, the volume elastic with bulk
// modulus K; density rho, gravity 9.81 m/s^2. Only a quarter of the column is meshed: the planes
// x = 0 and y = 0 are symmetry planes (rollers), the base z = 0 is no-slip (a node that reaches
// it is held), the rest of the surface is free. The column starts at rest in the hydrostatic
// state of a fluid held by a mould, sigma = -rho g (H - z) I (no shear, so below yield), and
// the mould is gone at t = 0.
//
// Mesh: the box generator's [0, R]^2 x [0, H] (6 tetrahedra per cell, cells as close to cubes as
// --elements allows) for the square prism; for the cylinder every point (x, y) of that square is
// moved along its ray from the axis by max(x, y) / |(x, y)|, which maps the square's outer sides
// onto the quarter circle of radius R and keeps the axes (the map is continuous, one-to-one and
// keeps orientation, so the tetrahedra stay valid; the cells along the diagonal are sheared, the
// first remesh evens them out).
//
// Defaults (see docs/examples/slump.md for how they were chosen): tau_y = 150 Pa,
// eta = 200 Pa s, rho = 1500 kg/m^3, H = 0.1 m, R = 0.05 m (H = 2R: as tall as wide),
// cylinder, 800 tetrahedra (768: 4 x 4 x 8 cells), dt = 0.02 s,
// K = 1 MPa, stop at rest (kinetic energy below 1e-4 of its peak for 5 steps) or at t_end = 5 s.
//
// Output: the run's progress line per step; with --out DIR a VTU series, history.csv,
// summary.json; with --json FILE: final_height_m (highest point of the free surface),
// spread_radius_m (mean distance of the base contact line from the axis, over 9 sectors of
// 10 degrees), slump_m (H - final_height_m), profile ([r, surface height], averaged over the
// directions 15, 45 and 75 degrees), steps (the step records), wall_time_s, stopped. Exit code
// 0 on success, 1 on a failed run, 2 on bad usage.

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <exception>
#include <string>
#include <vector>

#include "coneflow/core/timer.hpp"
#include "coneflow/io/atomic_file.hpp"
#include "coneflow/io/json_writer.hpp"
#include "coneflow/material/bingham.hpp"
#include "coneflow/mesh/box.hpp"
#include "coneflow/pfem/simulation.hpp"
#include "support/cli.hpp"
#include "support/json_object.hpp"

namespace {

using namespace coneflow;
using namespace coneflow::examples;

constexpr double kPi = 3.14159265358979323846;
constexpr double kGravity = 9.81;  // [m/s^2]

const char* const usage =
    "usage: slump [--yield-stress PA] [--viscosity PA_S] [--density KG_M3] [--height M]\n"
    "             [--radius M] [--shape cylinder|square] [--elements N] [--dt S] [--t-end S]\n"
    "             [--bulk-modulus PA] [--rest-steps N] [--steps K] [--out DIR] [--json FILE]\n"
    "             [--quiet]";

struct Options {
  double yield_stress = 150, viscosity = 200, density = 1500;
  double height = 0.1, radius = 0.05;
  std::string shape = "cylinder";
  int elements = 800;
  double dt = 0.02, t_end = 5, bulk = 1e6;
  int rest_steps = 5;
  long steps = 0;
  std::string out, json;
  bool quiet = false;
};

Options parse(int argc, char** argv) {
  Options o;
  CommandLine args(argc, argv, usage);
  while (args.next()) {
    if (args.is("--yield-stress")) o.yield_stress = args.number(0, 1e9);
    else if (args.is("--viscosity")) o.viscosity = args.number(1e-6, 1e12);
    else if (args.is("--density")) o.density = args.number(1e-3, 1e5);
    else if (args.is("--height")) o.height = args.number(1e-4, 1e4);
    else if (args.is("--radius")) o.radius = args.number(1e-4, 1e4);
    else if (args.is("--shape"))
      o.shape = args.choice({"cylinder", "square"}) == 0 ? "cylinder" : "square";
    else if (args.is("--elements")) o.elements = args.integer(6, 2000000);
    else if (args.is("--dt")) o.dt = args.number(1e-9, 10);
    else if (args.is("--t-end")) o.t_end = args.number(0, 1e6);
    else if (args.is("--bulk-modulus")) o.bulk = args.number(1, 1e15);
    else if (args.is("--rest-steps")) o.rest_steps = args.integer(0, 1000000);
    else if (args.is("--steps")) o.steps = args.integer(0, 100000000);
    else if (args.is("--out")) o.out = args.value();
    else if (args.is("--json")) o.json = args.value();
    else if (args.is("--quiet")) o.quiet = true;
    else args.unknown();
  }
  return o;
}

/// The quarter column's cells: n x n across (the quarter's side R) and m up, 6 n^2 m tetrahedra
/// nearest to `target` with cells as close to cubes as the integers allow.
std::array<Index, 2> quarter_cells(long target, double radius, double height) {
  std::array<Index, 2> best{1, 1};
  double best_err = 1e300;
  for (Index n = 1; n <= 64; ++n) {
    const Index m = std::max<Index>(1, static_cast<Index>(std::lround(n * height / radius)));
    const double err = std::abs(static_cast<double>(6 * n * n * m - target));
    if (err < best_err) best = {n, m}, best_err = err;
  }
  return best;
}

/// The quarter column's mesh (see the file comment).
TetraMesh quarter_column(const Options& o) {
  const auto [n, m] = quarter_cells(o.elements, o.radius, o.height);
  TetraMesh mesh =
      box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(o.radius, o.radius, o.height), n, n, m);
  if (o.shape == "cylinder") {
    for (Index v = 0; v < mesh.num_vertices(); ++v) {
      const double x = mesh.vertices(v, 0), y = mesh.vertices(v, 1), r = std::hypot(x, y);
      if (r == 0) continue;
      const double f = std::max(x, y) / r;
      mesh.vertices(v, 0) = f * x;
      mesh.vertices(v, 1) = f * y;
    }
    // The lattice's outer sides now lie on the cylinder exactly where the vertices are; put
    // them there to round-off (the factor is exact on the axes and the diagonal only).
    for (Index v = 0; v < mesh.num_vertices(); ++v) {
      const double r = std::hypot(mesh.vertices(v, 0), mesh.vertices(v, 1));
      if (std::abs(r - o.radius) < 1e-9 * o.radius) {
        mesh.vertices(v, 0) *= o.radius / r;
        mesh.vertices(v, 1) *= o.radius / r;
      }
    }
  }
  mesh.validate();
  return mesh;
}

std::vector<RigidWall> slump_walls() {
  return {plane_wall("base", Eigen::Vector3d::Zero(), {0, 0, 1}, WallKind::NoSlip),
          plane_wall("symmetry_x", Eigen::Vector3d::Zero(), {1, 0, 0}, WallKind::Roller),
          plane_wall("symmetry_y", Eigen::Vector3d::Zero(), {0, 1, 0}, WallKind::Roller)};
}

/// The deposit: highest point, spread radius and radial profile (see the file comment).
struct Deposit {
  double height = 0, spread = 0;
  std::vector<std::pair<double, double>> profile;
};

template <class Sim>
Deposit measure_deposit(const Sim& sim, const Options& o) {
  const auto& space = sim.body().space();
  const auto& x = space.mesh.vertices;
  const double tol = 1e-6 * o.height;
  Deposit d;
  for (Index i = 0; i < x.rows(); ++i) d.height = std::max(d.height, x(i, 2));
  // Contact line: base vertices of boundary faces that are neither on the base nor on a
  // symmetry plane (the free surface meets the base there).
  std::array<double, 9> sector{};
  sector.fill(-1);
  double rmax = 0;
  for (const BoundaryFace& f : space.boundary) {
    bool all_base = true, all_x0 = true, all_y0 = true;
    for (Index v : f.vertices) {
      all_base = all_base && x(v, 2) <= tol;
      all_x0 = all_x0 && x(v, 0) <= tol;
      all_y0 = all_y0 && x(v, 1) <= tol;
    }
    if (all_base || all_x0 || all_y0) continue;
    for (Index v : f.vertices) {
      if (x(v, 2) > tol) continue;
      const double r = std::hypot(x(v, 0), x(v, 1));
      const double theta = std::atan2(std::max(0.0, x(v, 1)), std::max(0.0, x(v, 0)));
      const int k = std::min(8, static_cast<int>(theta / (kPi / 18)));
      sector[static_cast<std::size_t>(k)] = std::max(sector[static_cast<std::size_t>(k)], r);
      rmax = std::max(rmax, r);
    }
  }
  double sum = 0;
  int n = 0;
  for (double r : sector)
    if (r >= 0) sum += r, ++n;
  d.spread = n ? sum / n : 0;
  // Highest z of the boundary surface on the vertical line through (px, py), -1 if none.
  auto surface = [&](double px, double py) {
    double top = -1;
    for (const BoundaryFace& f : space.boundary) {
      const Eigen::Vector3d a = x.row(f.vertices[0]).transpose(),
                            b = x.row(f.vertices[1]).transpose(),
                            c = x.row(f.vertices[2]).transpose();
      const double det = (b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1]);
      if (std::abs(det) < 1e-18) continue;  // a vertical face
      const double l1 = ((px - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (py - a[1])) / det;
      const double l2 = ((b[0] - a[0]) * (py - a[1]) - (px - a[0]) * (b[1] - a[1])) / det;
      if (l1 < -1e-12 || l2 < -1e-12 || l1 + l2 > 1 + 1e-12) continue;
      top = std::max(top, a[2] + l1 * (b[2] - a[2]) + l2 * (c[2] - a[2]));
    }
    return top;
  };
  const double step = o.radius / 20;
  for (double r = 0.5 * step; r < rmax + step; r += step) {
    double s = 0;
    int k = 0;
    for (double deg : {15.0, 45.0, 75.0}) {
      const double z = surface(r * std::cos(deg * kPi / 180), r * std::sin(deg * kPi / 180));
      if (z >= 0) s += z, ++k;
    }
    if (k) d.profile.emplace_back(r, s / k);
  }
  return d;
}

int run(const Options& o) {
  Timer total;
  const TetraMesh mesh = quarter_column(o);
  SimulationSettings settings;
  settings.dt = o.dt;
  settings.output_dir = o.out;
  settings.name = "slump";
  settings.checkpoint_interval = o.out.empty() ? 0 : 10;
  settings.rest_steps = o.rest_steps;
  settings.quiet = o.quiet;
  using Sim = Simulation<P2P1, Bingham>;
  Sim sim(mesh, Bingham(o.yield_stress, o.viscosity, o.bulk), o.density,
          Eigen::Vector3d(0, 0, -kGravity), slump_walls(), settings);
  const double rho_g = o.density * kGravity;
  sim.set_initial_stress([&](const Eigen::Vector3d& p) {
    Eigen::Matrix<double, 6, 1> s = Eigen::Matrix<double, 6, 1>::Zero();
    s.head<3>().setConstant(-rho_g * (o.height - p[2]));
    return s;
  });
  const MeshQuality q = mesh_quality(mesh);
  std::printf(
      "Bingham slump: %s H = %g m, R = %g m (quarter, %d tetrahedra, min dihedral %.1f "
      "deg), tau_y = %g Pa, eta = %g Pa s, rho = %g kg/m^3, K = %g Pa, dt = %g s; "
      "tau_y/(rho g H) = %.4f\n",
      o.shape.c_str(), o.height, o.radius, static_cast<int>(mesh.num_tetrahedra()), q.min_dihedral,
      o.yield_stress, o.viscosity, o.density, o.bulk, o.dt, o.yield_stress / (rho_g * o.height));
  std::fflush(stdout);

  RunSummary summary;
  int exit_code = 0;
  try {
    summary = sim.run(o.t_end, {}, o.steps);
  } catch (const Error& e) {
    summary.stopped = detail::concat("failed: ", e.what());
    exit_code = 1;
  }
  const Deposit d = measure_deposit(sim, o);
  long iterations = 0;
  double solve = 0, worst_volume = 0, worst_dihedral = 180;
  long below5 = 0;
  for (const StepRecord& r : sim.history()) {
    iterations += r.ipm_iterations;
    solve += r.solve_s;
    worst_dihedral = std::min(worst_dihedral, r.min_dihedral_deg);
    below5 = std::max<long>(below5, static_cast<long>(r.below_5_deg));
    if (std::abs(r.volume_change) > std::abs(worst_volume)) worst_volume = r.volume_change;
  }
  const double wall = total.seconds();
  std::printf(
      "%s after %ld steps (t = %g s): final height %.5f m, slump %.5f m (slump/H = "
      "%.4f), spread radius %.5f m; volume change %+.2e (largest %+.2e), worst dihedral "
      "%.2f deg (at most %ld elements below 5 deg); %ld IPM iterations, %.1f s solving, "
      "%.1f s total\n",
      summary.stopped.c_str(), sim.steps(), sim.time(), d.height, o.height - d.height,
      (o.height - d.height) / o.height, d.spread,
      sim.history().empty() ? 0.0 : sim.history().back().volume_change, worst_volume,
      worst_dihedral, below5, iterations, solve, wall);
  if (!o.json.empty()) {
    std::string profile, steps;
    for (const auto& [r, z] : d.profile)
      profile += detail::concat(profile.empty() ? "" : ", ", "[", json_number(r), ", ",
                                json_number(z), "]");
    for (const StepRecord& r : sim.history())
      steps += detail::concat(steps.empty() ? "\n    " : ",\n    ", r.to_json());
    JsonObject j;
    j.add("program", "slump").add("shape", o.shape).add("yield_stress_pa", o.yield_stress);
    j.add("viscosity_pa_s", o.viscosity).add("density_kg_m3", o.density);
    j.add("bulk_modulus_pa", o.bulk).add("height_m", o.height).add("radius_m", o.radius);
    j.add("initial_elements", mesh.num_tetrahedra()).add("dt_s", o.dt);
    j.add("final_height_m", d.height).add("spread_radius_m", d.spread);
    j.add("slump_m", o.height - d.height);
    j.add("volume_change", sim.history().empty() ? 0.0 : sim.history().back().volume_change);
    j.add("min_dihedral_deg", worst_dihedral).add("ipm_iterations", iterations);
    j.add("solve_s", solve).raw("profile", "[" + profile + "]").add("t_s", sim.time());
    j.add("wall_time_s", wall).add("stopped", summary.stopped);
    j.raw("steps", "[" + steps + "\n  ]");  // StepRecord::to_json, one step a line
    const std::string json = j.str();
    write_file_atomically(o.json, [&](std::ostream& out) { out << json; });
  }
  return exit_code;
}

}  // namespace

int main(int argc, char** argv) {
  const Options o = parse_or_exit(usage, [&] { return parse(argc, argv); });
  try {
    return run(o);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "slump: %s\n", e.what());
    return 1;
  }
}
