// column_collapse: the soil column of the paper's section 5.2 released at t = 0 and followed by
// coneflow's PFEM (Simulation: alpha shape, remesh, mapping, walls, one conic problem per step)
// until it comes to rest or t_end.
//
//   column_collapse [--cohesion PA] [--elements N] [--t-end S] [--dt S] [--out DIR] [--json FILE]
//                   [--phi DEG] [--psi DEG] [--yield dp|mc] [--fit paper|plane-strain]
//                   [--k0 jaky|elastic] [--remesh-every N] [--output-every N]
//                   [--checkpoint-every N] [--rest-steps N] [--steps K] [--resume] [--quiet]
//                   [--verbose] [--kkt automatic|condensed|generic] [--gate SPEED_M_S]
//
// Model (paper 5.2): 4 m (x) x 0.5 m (y) x 2 m (z), P2P1 tetrahedra on a box mesh (6 per cell,
// cells as close to cubes as N allows); rho = 1850 kg/m^3, g = 9.81 m/s^2, E = 1.8 MPa,
// nu = 0.3, c = 5 kPa, phi = 25 deg, psi = 0 (Drucker-Prager, the paper's fit, non-associated by
// the paper's eq. 46; --yield mc: the exact Mohr-Coulomb cone instead, two 3 x 3 PSD cones per
// stress node, material/mohr_coulomb.hpp); dt = 0.02 s, theta1 = theta2 = 1. Walls: the base
// z = 0 and the back x = 0 no-slip, the faces y = 0 and y = 0.5 m rollers (bilateral,
// frictionless); x = 4 m and the top free. The column starts at rest with the geostatic stress
// sigma_zz = -rho g (H - z), sigma_xx = sigma_yy = K0 sigma_zz, K0 = 1 - sin(phi) (Jaky) or
// nu/(1 - nu) (--k0 elastic). --gate V: instead of a free face at t = 0, a rigid frictionless
// plate 0.1 m thick against x = 4 m (a BoxShape body, infinite in y, 6 m tall from the base)
// pulled up at V m/s: the soil touches it only below its moving lower edge, z < V t.
//
// Output in DIR (default column_out): column.pvd + column_NNNN.vtu (ParaView series, each file
// with its own mesh; step 0 is the initial state), history.csv (one row per step),
// summary.json, column.checkpoint. --resume continues from the checkpoint (the physics must be
// the same; dt, output and solver options may change). --json FILE writes the run's summary:
// deposit_length_m (x of the furthest particle on the base), runout_m (deposit_length_m - 4),
// final_height_m (highest particle), profile ([x, surface height] at the end, y-averaged),
// steps (the step records), wall_time_s, stopped. Exit code 0 on success, 1 on a failed run or
// an error, 2 on bad usage.

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "coneflow/core/timer.hpp"
#include "coneflow/io/atomic_file.hpp"
#include "coneflow/io/json_writer.hpp"
#include "coneflow/material/drucker_prager.hpp"
#include "coneflow/material/mohr_coulomb.hpp"
#include "coneflow/mesh/box_shape.hpp"
#include "coneflow/pfem/simulation.hpp"
#include "support/cli.hpp"
#include "support/json_object.hpp"
#include "support/soil_column.hpp"

namespace {

using namespace coneflow;
using namespace coneflow::examples;
using namespace coneflow::examples::soil_column;

constexpr double kPi = 3.14159265358979323846;

const char* const usage =
    "usage: column_collapse [--cohesion PA] [--elements N] [--t-end S] [--dt S] [--out DIR]\n"
    "                       [--json FILE] [--phi DEG] [--psi DEG] [--yield dp|mc]\n"
    "                       [--fit paper|plane-strain] [--k0 jaky|elastic] [--remesh-every N]\n"
    "                       [--output-every N] [--checkpoint-every N] [--rest-steps N]\n"
    "                       [--steps K] [--resume] [--quiet] [--verbose]\n"
    "                       [--kkt automatic|condensed|generic] [--gate SPEED_M_S]";

struct Options {
  int elements = 864;
  double t_end = 4.0;
  double dt = 0.02;
  double cohesion = 5e3;
  double phi_deg = 25, psi_deg = 0;
  std::string yield = "dp";
  std::string fit = "paper";
  std::string k0 = "jaky";
  std::string out = "column_out";
  std::string json;
  int remesh_every = 1, output_every = 1, checkpoint_every = 1, rest_steps = 10;
  long steps = 0;  // 0: no limit
  bool resume = false, quiet = false, verbose = false;
  std::string kkt = "automatic";
  double gate_speed = 0;  // > 0: a gate at x = 4 m lifted at this speed [m/s]; 0: free face
};

Options parse(int argc, char** argv) {
  Options o;
  CommandLine args(argc, argv, usage);
  while (args.next()) {
    if (args.is("--elements")) o.elements = args.integer(6, 2000000);
    else if (args.is("--t-end")) o.t_end = args.number(0, 1e6);
    else if (args.is("--dt")) o.dt = args.number(1e-9, 10);
    else if (args.is("--cohesion")) o.cohesion = args.number(0, 1e12);
    else if (args.is("--phi")) o.phi_deg = args.number(0, 89);
    else if (args.is("--psi")) o.psi_deg = args.number(0, 89);
    else if (args.is("--fit")) o.fit = args.choice({"paper", "plane-strain"}) == 0 ? "paper" : "plane-strain";
    else if (args.is("--yield")) o.yield = args.choice({"dp", "mc"}) == 0 ? "dp" : "mc";
    else if (args.is("--k0")) o.k0 = args.choice({"jaky", "elastic"}) == 0 ? "jaky" : "elastic";
    else if (args.is("--out")) o.out = args.value();
    else if (args.is("--json")) o.json = args.value();
    else if (args.is("--remesh-every")) o.remesh_every = args.integer(0, 1000000);
    else if (args.is("--output-every")) o.output_every = args.integer(0, 1000000);
    else if (args.is("--checkpoint-every")) o.checkpoint_every = args.integer(0, 1000000);
    else if (args.is("--rest-steps")) o.rest_steps = args.integer(0, 1000000);
    else if (args.is("--steps")) o.steps = args.integer(0, 100000000);
    else if (args.is("--resume")) o.resume = true;
    else if (args.is("--quiet")) o.quiet = true;
    else if (args.is("--verbose")) o.verbose = true;
    else if (args.is("--kkt")) {
      static const char* const kkt[] = {"automatic", "condensed", "generic"};
      o.kkt = kkt[args.choice({"automatic", "condensed", "generic"})];
    } else if (args.is("--gate")) o.gate_speed = args.number(1e-6, 1e3);
    else args.unknown();
  }
  if (o.psi_deg > o.phi_deg)
    detail::throw_invalid("--psi", o.psi_deg,
                          detail::concat("the dilation angle must not exceed --phi = ", o.phi_deg));
  if (o.cohesion == 0 && o.phi_deg == 0)
    throw Error("--cohesion 0 with --phi 0 is a material without strength");
  return o;
}

/// What the deposit looks like: the furthest particle on the base, the highest particle and the
/// free surface's profile: at stations 0.05 m apart along x, the highest point of the body's
/// boundary surface above (x, y) (a vertical line cast through the boundary triangles),
/// averaged over y = 1/4, 1/2 and 3/4 of the width; stations with no body above them are left
/// out.
struct Deposit {
  double length = 0, height = 0;
  std::vector<std::pair<double, double>> profile;
};

template <class Sim>
Deposit measure_deposit(const Sim& sim) {
  const auto& space = sim.body().space();
  const auto& x = space.mesh.vertices;
  const double on_base = 1e-6 * kHeight;  // walls hold base particles on z = 0 to round-off
  Deposit d;
  for (Index i = 0; i < x.rows(); ++i) {
    if (x(i, 2) <= on_base) d.length = std::max(d.length, x(i, 0));
    d.height = std::max(d.height, x(i, 2));
  }
  // Highest z of the boundary surface on the vertical line through (px, py), -1 if none.
  auto surface = [&](double px, double py) {
    double top = -1;
    for (const BoundaryFace& f : space.boundary) {
      const Eigen::Vector3d a = x.row(f.vertices[0]).transpose(), b = x.row(f.vertices[1]).transpose(),
                            c = x.row(f.vertices[2]).transpose();
      const double det = (b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1]);
      if (std::abs(det) < 1e-14) continue;  // a vertical face
      const double l1 = ((px - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (py - a[1])) / det;
      const double l2 = ((b[0] - a[0]) * (py - a[1]) - (px - a[0]) * (b[1] - a[1])) / det;
      if (l1 < -1e-12 || l2 < -1e-12 || l1 + l2 > 1 + 1e-12) continue;
      top = std::max(top, a[2] + l1 * (b[2] - a[2]) + l2 * (c[2] - a[2]));
    }
    return top;
  };
  const double step = 0.05;
  for (double px = 0.5 * step; px < d.length + step; px += step) {
    double sum = 0;
    int n = 0;
    for (double fy : {0.25, 0.5, 0.75}) {
      const double z = surface(px, fy * kWidth);
      if (z >= 0) sum += z, ++n;
    }
    if (n) d.profile.emplace_back(px, sum / n);
  }
  return d;
}

template <class Yield>
int run(const Options& o) {
  namespace fs = std::filesystem;
  Timer total;
  const auto cells = column_cells(o.elements);
  const double phi = o.phi_deg * kPi / 180, psi = o.psi_deg * kPi / 180;
  const double k0 = o.k0 == "jaky" ? 1 - std::sin(phi) : kPoisson / (1 - kPoisson);
  const TetraMesh mesh = box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(kLength, kWidth, kHeight),
                                  cells.nx, cells.ny, cells.nz);

  SimulationSettings settings;
  settings.dt = o.dt;
  settings.remesh_interval = o.remesh_every;
  settings.output_dir = o.out;
  settings.name = "column";
  settings.output_interval = o.output_every;
  settings.checkpoint_interval = o.checkpoint_every;
  settings.rest_steps = o.rest_steps;
  settings.quiet = o.quiet;
  settings.ipm.verbose = o.verbose;
  settings.ipm.kkt_method = o.kkt == "generic"     ? KktMethod::Generic
                            : o.kkt == "condensed" ? KktMethod::Condensed
                                                   : KktMethod::Automatic;
  std::vector<RigidWall> walls = column_walls();
  if (o.gate_speed > 0) {
    // The plate's face x = 4 m touches the column's front at t = 0; its lower edge starts on
    // the base and rises at the gate speed, so the soil below it is free to run out.
    RigidWall gate;
    gate.name = "gate";
    gate.kind = WallKind::Frictionless;
    gate.point = Eigen::Vector3d(kLength, 0.5 * kWidth, 0);  // moments about its lower edge
    gate.shape = std::make_shared<BoxShape>(Eigen::Vector3d(kLength + 0.05, 0.5 * kWidth, 1.5 * kHeight),
                                            Eigen::Vector3d(0.05, INFINITY, 1.5 * kHeight));
    gate.motion = constant_velocity(Eigen::Vector3d(0, 0, o.gate_speed));
    walls.push_back(gate);
  }
  using Sim = Simulation<P2P1, Yield>;
  Sim sim(mesh, Yield(kYoung, kPoisson, o.cohesion, phi, psi), kDensity,
          Eigen::Vector3d(0, 0, -kGravity), walls, settings);
  sim.set_initial_stress(
      [&](const Eigen::Vector3d& x) { return column_geostatic_stress(x, k0); });

  const std::string checkpoint = sim.checkpoint_path();
  if (o.resume && fs::exists(checkpoint)) {
    sim.resume(checkpoint);
    std::printf("resumed from %s: step %ld, t = %g s\n", checkpoint.c_str(), sim.steps(), sim.time());
  } else if (o.resume) {
    std::printf("no checkpoint in %s: starting from t = 0\n", o.out.c_str());
  }
  std::printf("soil column 4 x 0.5 x 2 m, %d tetrahedra (%d x %d x %d cells, P2P1), %s "
              "c = %g Pa, phi = %g, psi = %g, dt = %g s, K0 = %.4f, remesh every %d step(s), "
              "h_e = %.4f m, target edge %.4f m\n",
              static_cast<int>(mesh.num_tetrahedra()), static_cast<int>(cells.nx),
              static_cast<int>(cells.ny), static_cast<int>(cells.nz), Yield::name, o.cohesion,
              o.phi_deg, o.psi_deg, o.dt, k0, o.remesh_every, sim.characteristic_length(),
              sim.target_edge_length());
  std::fflush(stdout);

  RunSummary summary;
  int exit_code = 0;
  try {
    summary = sim.run(o.t_end, {}, o.steps);
  } catch (const Error& e) {
    summary.stopped = detail::concat("failed: ", e.what());
    summary.steps = sim.steps();
    summary.time = sim.time();
    exit_code = 1;
  }
  const Deposit d = measure_deposit(sim);
  long iterations = 0;
  double solve = 0, remesh = 0, map = 0, worst_dihedral = 180, worst_volume = 0;
  for (const StepRecord& r : sim.history()) {
    iterations += r.ipm_iterations;
    solve += r.solve_s;
    remesh += r.alpha_shape_s + r.remesh_s;
    map += r.map_s;
    worst_dihedral = std::min(worst_dihedral, r.min_dihedral_deg);
    if (std::abs(r.volume_change) > std::abs(worst_volume)) worst_volume = r.volume_change;
  }
  const double wall = total.seconds();
  std::printf("%s after %ld steps (t = %g s): deposit length %.4f m (runout %.4f m), final "
              "height %.4f m, volume change %+.3e (largest %+.3e), worst dihedral %.2f deg; "
              "%ld IPM iterations, %.1f s solving, %.1f s remeshing, %.1f s mapping, %.1f s total\n",
              summary.stopped.c_str(), sim.steps(), sim.time(), d.length, d.length - kLength,
              d.height, sim.history().empty() ? 0.0 : sim.history().back().volume_change,
              worst_volume, worst_dihedral, iterations, solve, remesh, map, wall);
  if (!o.out.empty())
    std::printf("wrote %s/column.pvd, history.csv, summary.json, column.checkpoint\n", o.out.c_str());

  if (!o.json.empty()) {
    std::string profile = "[", steps = "[";
    for (const auto& [x, z] : d.profile)
      profile += detail::concat(profile.size() > 1 ? ", " : "", "[", json_number(x), ", ",
                                json_number(z), "]");
    for (const StepRecord& r : sim.history())
      steps += detail::concat(steps.size() > 1 ? ",\n    " : "\n    ", r.to_json());
    JsonObject j;
    j.add("program", "column_collapse")
        .add("cohesion_pa", o.cohesion)
        .add("phi_deg", o.phi_deg)
        .add("psi_deg", o.psi_deg)
        .add("yield", Yield::name)
        .add("fit", o.yield == "mc" ? "exact" : o.fit)
        .add("initial_elements", static_cast<long>(mesh.num_tetrahedra()))
        .add("dt_s", o.dt)
        .add("gate_speed_m_s", o.gate_speed)
        .add("remesh_every", o.remesh_every)
        .add("deposit_length_m", d.length)
        .add("runout_m", d.length - kLength)
        .add("final_height_m", d.height)
        .raw("profile", profile + "]")
        .add("t_s", sim.time())
        .add("ipm_iterations", iterations)
        .add("solve_s", solve)
        .add("remesh_s", remesh)
        .add("map_s", map)
        .add("min_dihedral_deg", worst_dihedral)
        .add("wall_time_s", wall)
        .add("stopped", summary.stopped)
        .raw("steps", steps + "\n  ]");
    write_file_atomically(o.json, [&](std::ostream& out) { out << j.str(); });
  }
  return exit_code;
}

}  // namespace

int main(int argc, char** argv) {
  const Options o = parse_or_exit(usage, [&] { return parse(argc, argv); });
  try {
    if (o.yield == "mc") return run<MohrCoulomb>(o);
    if (o.fit == "paper") return run<DruckerPrager<DruckerPragerFit::Paper>>(o);
    return run<DruckerPrager<DruckerPragerFit::PlaneStrain>>(o);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "column_collapse: %s\n", e.what());
    return 1;
  }
}
