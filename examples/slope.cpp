// slope: factor of safety of a soil slope by shear strength reduction (c' = c/RF, tan phi' =
// tan phi/RF), plane strain or a 3D slope with a turning corner.
//
//   slope --geometry plane|corner --fos [--method feasibility|limit] [--corner convex|concave]
//         [--elements N | --cells-per-height N] [--criterion drucker-prager-FIT|mohr-coulomb]
//         [--height M] [--gradient H_PER_V] [--foundation-depth M] [--toe-extent M]
//         [--crest-extent M] [--arm-length M] [--width M] [--cohesion PA] [--phi DEG]
//         [--dilation DEG] [--density KG_M3] [--young PA] [--poisson NU] [--tolerance T]
//         [--rf-start R] [--growth G] [--load-steps N] [--hold-steps N] [--json FILE]
//         [--slip-csv FILE] [--verbose]
//   slope --geometry plane|corner --rf R --t-end S [--dt S] [--initial-rf R0] [--remesh-every N]
//         [--output DIR]
//         [--output-every N] [the geometry, mesh, soil and --json/--slip-csv options above]
//
// --criterion also takes tresca (--cohesion is then s_u; it needs --phi 0). FIT is extension
// (the paper's eq. 39), compression, inscribed or plane-strain (material/drucker_prager_fit.hpp).
//
// Model (mesh/slope.hpp): the slope of height H and gradient 1:g (g horizontal per vertical)
// over a foundation of depth D; the base is clamped, the four lateral planes are rollers (normal
// velocity zero), the ground is free. Plane: one cell layer in y with v_y = 0 at every node
// (plane strain). Corner: the two faces meet at 90 deg in plan, convex (a nose) or concave (a
// bay). The body force is (0, 0, -rho g), g = 9.81 m/s^2. Soil defaults: the paper's (rho =
// 2000 kg/m^3, E = 100 MPa, nu = 0.3, c = 40 kPa, phi = 20 deg, psi = 0).
//
// --method feasibility (default, the paper's): bisection on RF, each trial a static
// elastoplastic solve under gravity, unstable when the interior-point method returns an
// infeasibility certificate (analysis/strength_reduction.hpp). With psi < phi the cones are the
// non-associated ones and gravity is applied in --load-steps steps (default 3) followed by
// --hold-steps at full gravity (default 1); with psi = phi in one step.
// --method limit: the RF at which the limit-analysis multiplier of gravity is 1 (associated cones
// whatever --dilation is: limit analysis has no flow rule).
//
// Without --json it prints a summary; --json FILE writes fos, rf_stable, rf_unstable, converged,
// bracket ([rf, outcome, multiplier] per trial), solves, wall_time_s and the mesh. --slip-csv
// writes one line per element: centroid x, y, z and the slip field (equivalent plastic strain or
// mechanism speed, unit maximum). Exit code 0 on success, 1 if the search did not converge or on
// an error, 2 on bad usage.
//
// --rf R --t-end S: the run-out. The PFEM (pfem/simulation.hpp) with the strength reduced by R
// (c/R, tan phi/R, tan psi/R) from t = 0 to S, step --dt (default 0.05 s), remeshing before every
// --remesh-every-th step (default 1). It starts at rest from the in-situ stress of the unreduced
// soil (--initial-rf R0: of the soil reduced by R0, default 1): one static gravity step on the
// same mesh and supports (analysis/gravity_stress.hpp) with the associated cone (psi = phi: a non-associated cone takes its friction from the previous
// stress, which a stress-free body lacks), so at R below the factor of safety the slope stays.
// The base is a no-slip wall, the four lateral planes rollers (plane: the y planes too).
// --output DIR writes the ParaView series (slope.pvd), history.csv and summary.json there. The
// JSON has runout_m (the largest horizontal displacement of a mesh particle), max_velocity_m_s
// (per step), steps, wall_time_s, and volume change, IPM iterations and seconds per step;
// --slip-csv the elements' centroids, mean equivalent plastic strain and mean displacement
// (of the vertices, ux, uy, uz) at the end.
//
// Try: slope --geometry plane --fos --method limit --elements 400
//      slope --geometry corner --rf 5 --t-end 5 --cells-per-height 1 --output /tmp/slope5

#include "coneflow/mesh/slope.hpp"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <fstream>
#include <string>

#include "coneflow/analysis/gravity_stress.hpp"
#include "coneflow/analysis/strength_reduction.hpp"
#include "coneflow/core/timer.hpp"
#include "coneflow/fem/dirichlet.hpp"
#include "coneflow/io/atomic_file.hpp"
#include "coneflow/io/json_writer.hpp"
#include "coneflow/material/drucker_prager.hpp"
#include "coneflow/material/mohr_coulomb.hpp"
#include "coneflow/material/tresca.hpp"
#include "coneflow/mesh/mesh_quality.hpp"
#include "coneflow/pfem/simulation.hpp"
#include "support/cli.hpp"
#include "support/json_object.hpp"

namespace {

using namespace coneflow;
using coneflow::examples::CommandLine;
using coneflow::examples::JsonObject;

constexpr double kPi = 3.14159265358979323846;
constexpr double kGravity = 9.81;  // [m/s^2]

const char* const usage =
    "usage: slope --geometry plane|corner --fos [--method feasibility|limit]\n"
    "             [--corner convex|concave] [--elements N | --cells-per-height N]\n"
    "             [--criterion drucker-prager-FIT|mohr-coulomb|tresca] [--height M]\n"
    "             [--gradient H_PER_V] [--foundation-depth M] [--toe-extent M] [--crest-extent M]\n"
    "             [--arm-length M] [--width M] [--cohesion PA] [--phi DEG] [--dilation DEG]\n"
    "             [--density KG_M3] [--young PA] [--poisson NU] [--tolerance T] [--rf-start R]\n"
    "             [--growth G] [--load-steps N] [--hold-steps N] [--json FILE]\n"
    "             [--slip-csv FILE] [--verbose]\n"
    "       slope --geometry plane|corner --rf R --t-end S [--dt S] [--initial-rf R0]\n"
    "             [--remesh-every N]\n"
    "             [--output DIR] [--output-every N] [geometry, mesh, soil, --json, --slip-csv]\n"
    "       FIT = extension | compression | inscribed | plane-strain";

struct Options {
  std::string geometry, method = "feasibility", corner = "convex";
  std::string criterion = "drucker-prager-extension";
  bool fos = false;
  int elements = 0, cells_per_height = 0;
  SlopeGeometry slope;
  double cohesion = 40e3, phi_deg = 20, dilation_deg = 0, density = 2000, young = 100e6,
         poisson = 0.3, tolerance = 5e-3, rf_start = 1.0, growth = 2.0;
  int load_steps = -1, hold_steps = -1;
  double rf = 0, t_end = 0, dt = 0.05;  // the run-out (rf > 0)
  double initial_rf = 1;                // strength reduction of the in-situ stress's static step
  int remesh_every = 1, output_every = 1;
  std::string output;
  std::string json, slip_csv;
  bool verbose = false;
};

Options parse(int argc, char** argv) {
  Options o;
  CommandLine args(argc, argv, usage);
  const double big = 1e6;
  while (args.next()) {
    if (args.is("--geometry")) o.geometry = args.choice({"plane", "corner"}) == 0 ? "plane" : "corner";
    else if (args.is("--fos")) o.fos = true;
    else if (args.is("--method")) o.method = args.choice({"feasibility", "limit"}) == 0 ? "feasibility" : "limit";
    else if (args.is("--corner")) o.corner = args.choice({"convex", "concave"}) == 0 ? "convex" : "concave";
    else if (args.is("--criterion")) {
      static const char* const names[] = {"mohr-coulomb", "tresca", "drucker-prager-extension",
                                          "drucker-prager-compression", "drucker-prager-inscribed",
                                          "drucker-prager-plane-strain"};
      o.criterion = names[args.choice({names[0], names[1], names[2], names[3], names[4], names[5]})];
    } else if (args.is("--elements")) o.elements = args.integer(12, 2000000);
    else if (args.is("--cells-per-height")) o.cells_per_height = args.integer(1, 200);
    else if (args.is("--height")) o.slope.height = args.number(1e-3, big);
    else if (args.is("--gradient")) o.slope.gradient = args.number(0, 20);
    else if (args.is("--foundation-depth")) o.slope.foundation_depth = args.number(1e-3, big);
    else if (args.is("--toe-extent")) o.slope.toe_extent = args.number(1e-3, big);
    else if (args.is("--crest-extent")) o.slope.crest_extent = args.number(1e-3, big);
    else if (args.is("--arm-length")) o.slope.arm_length = args.number(1e-3, big);
    else if (args.is("--width")) o.slope.width = args.number(1e-3, big);
    else if (args.is("--cohesion")) o.cohesion = args.number(0, 1e12);
    else if (args.is("--phi")) o.phi_deg = args.number(0, 60);
    else if (args.is("--dilation")) o.dilation_deg = args.number(0, 60);
    else if (args.is("--density")) o.density = args.number(1e-3, 1e5);
    else if (args.is("--young")) o.young = args.number(1, 1e14);
    else if (args.is("--poisson")) o.poisson = args.number(0, 0.49);
    else if (args.is("--tolerance")) o.tolerance = args.number(1e-5, 0.2);
    else if (args.is("--rf-start")) o.rf_start = args.number(0.05, 50);
    else if (args.is("--growth")) o.growth = args.number(1.01, 10);
    else if (args.is("--load-steps")) o.load_steps = args.integer(1, 100);
    else if (args.is("--hold-steps")) o.hold_steps = args.integer(0, 100);
    else if (args.is("--json")) o.json = args.value();
    else if (args.is("--slip-csv")) o.slip_csv = args.value();
    else if (args.is("--verbose")) o.verbose = true;
    else if (args.is("--rf")) o.rf = args.number(0.05, 50);
    else if (args.is("--t-end")) o.t_end = args.number(1e-6, 1e4);
    else if (args.is("--initial-rf")) o.initial_rf = args.number(0.05, 50);
    else if (args.is("--dt")) o.dt = args.number(1e-6, 10);
    else if (args.is("--remesh-every")) o.remesh_every = args.integer(0, 1000000);
    else if (args.is("--output")) o.output = args.value();
    else if (args.is("--output-every")) o.output_every = args.integer(0, 1000000);
    else args.unknown();
  }
  if (o.geometry.empty()) detail::throw_invalid("--geometry", "(missing)", "plane or corner");
  if (o.fos && o.rf > 0) throw Error("--fos and --rf are alternatives: give one");
  if (!o.fos && !(o.rf > 0))
    throw Error("--fos (the factor-of-safety search) or --rf (the run-out) is required");
  if (o.rf > 0 && !(o.t_end > 0)) throw Error("--rf needs --t-end S (the run's end time)");
  if (o.elements > 0 && o.cells_per_height > 0)
    throw Error("--elements and --cells-per-height are alternatives: give one");
  if (o.criterion == "tresca") {
    if (o.phi_deg != 0) detail::throw_invalid("--phi", o.phi_deg, "0 for tresca (no friction)");
    o.dilation_deg = 0;
  }
  if (o.dilation_deg > o.phi_deg)
    detail::throw_invalid("--dilation", o.dilation_deg,
                          detail::concat("0 <= psi <= phi = ", o.phi_deg));
  if (!(o.cohesion > 0) && o.phi_deg == 0)
    throw Error("--cohesion 0 with --phi 0: the soil has no strength");
  o.slope.kind = o.geometry == "plane"  ? SlopeKind::Plane
                 : o.corner == "convex" ? SlopeKind::ConvexCorner
                                        : SlopeKind::ConcaveCorner;
  o.slope.validate();
  return o;
}

/// cells_per_height whose mesh has the number of tetrahedra closest to `target`.
Index pick_cells(const SlopeGeometry& g, int target) {
  Index best = 1;
  double best_gap = 1e300;
  for (Index n = 1; n <= 200; ++n) {
    const double tets = static_cast<double>(slope_mesh(g, n).num_tetrahedra());
    const double gap = std::abs(std::log(tets / target));
    if (gap < best_gap) {
      best_gap = gap;
      best = n;
    }
    if (tets > 2.0 * target) break;
  }
  return best;
}

/// The supports of the static problems: base clamped, the four lateral planes rollers; plane
/// strain also v_y = 0 everywhere.
DirichletConditions slope_supports(const FeSpace<P2P1>& space, const SlopeGeometry& g) {
  const auto& x = space.mesh.vertices;
  DirichletConditions bc(space.num_dofs());
  add_roller(bc, space, 0, x.col(0).minCoeff());
  add_roller(bc, space, 0, x.col(0).maxCoeff());
  add_roller(bc, space, 1, x.col(1).minCoeff());
  add_roller(bc, space, 1, x.col(1).maxCoeff());
  add_clamp(bc, space, 2, -g.foundation_depth);
  if (g.kind == SlopeKind::Plane)
    fix_nodes(bc, space, [](const Eigen::Vector3d&) { return true; }, {false, true, false});
  return bc;
}

Index cells_for(const Options& o) {
  return o.cells_per_height > 0 ? o.cells_per_height
                                : (o.elements > 0 ? pick_cells(o.slope, o.elements) : 4);
}

struct Run {
  StrengthReductionResult result;
  Index tetrahedra = 0, dofs = 0, cells_per_height = 0;
  MeshQuality quality;
  int load_steps = 1, hold_steps = 0;
  std::vector<Eigen::Vector3d> centroids;
};

template <class Yield>
Run solve(const Options& o, const Yield& material) {
  Run run;
  const SlopeGeometry& g = o.slope;
  run.cells_per_height = cells_for(o);
  const TetraMesh mesh = slope_mesh(g, run.cells_per_height);
  run.quality = mesh_quality(mesh);
  const FeSpace<P2P1> space = make_fe_space<P2P1>(mesh);
  run.tetrahedra = space.num_elements();
  run.dofs = space.num_dofs();
  const DirichletConditions bc = slope_supports(space, g);
  StrengthReductionSettings s;
  s.tolerance = o.tolerance;
  s.rf_start = o.rf_start;
  s.growth = o.growth;
  s.solver.verbose = o.verbose;
  const bool associated = material.strength().associated();
  run.load_steps = s.load_steps = o.load_steps > 0 ? o.load_steps : (associated ? 1 : 3);
  run.hold_steps = s.hold_steps = o.hold_steps >= 0 ? o.hold_steps : (associated ? 0 : 1);
  const Eigen::Vector3d body(0, 0, -o.density * kGravity);
  run.result = o.method == "limit"
                   ? factor_of_safety_limit<P2P1>(space, material, bc, body, s)
                   : factor_of_safety_feasibility<P2P1>(space, material, bc, body, s);
  for (Index e = 0; e < space.num_elements(); ++e) {
    Eigen::Vector3d x = Eigen::Vector3d::Zero();
    for (int k = 0; k < 4; ++k)
      x += space.nodes.row(space.elements[static_cast<std::size_t>(e)][k]).transpose() / 4;
    run.centroids.push_back(x);
  }
  return run;
}

/// The run-out: the PFEM from the unreduced soil's gravity stress with the strength reduced by
/// o.rf. Writes the JSON / summary; returns the exit code.
template <class Yield>
int runout(const Options& o, const Yield& material) {
  Timer total;
  const SlopeGeometry& g = o.slope;
  const Index cells = cells_for(o);
  const TetraMesh mesh = slope_mesh(g, cells);
  const FeSpace<P2P1> space = make_fe_space<P2P1>(mesh);
  const Eigen::Vector3d body(0, 0, -o.density * kGravity);
  Settings ipm;
  ipm.verbose = o.verbose;
  const GravityStress<P2P1> initial = gravity_stress<P2P1>(
      space, reduce_strength(material, o.initial_rf, true), slope_supports(space, g), body, ipm);
  double settlement = 0;
  for (Index a = 0; a < space.num_nodes(); ++a)
    settlement = std::max(settlement, initial.displacement.segment<3>(3 * a).norm());

  const auto& x = mesh.vertices;
  std::vector<RigidWall> walls = {
      plane_wall("base", {0, 0, -g.foundation_depth}, {0, 0, 1}, WallKind::NoSlip),
      plane_wall("x-", {x.col(0).minCoeff(), 0, 0}, {1, 0, 0}, WallKind::Roller),
      plane_wall("x+", {x.col(0).maxCoeff(), 0, 0}, {-1, 0, 0}, WallKind::Roller),
      plane_wall("y-", {0, x.col(1).minCoeff(), 0}, {0, 1, 0}, WallKind::Roller),
      plane_wall("y+", {0, x.col(1).maxCoeff(), 0}, {0, -1, 0}, WallKind::Roller)};
  SimulationSettings settings;
  settings.dt = o.dt;
  settings.remesh_interval = o.remesh_every;
  settings.output_dir = o.output;
  settings.name = "slope";
  settings.output_interval = o.output_every;
  settings.checkpoint_interval = o.output.empty() ? 0 : 10;
  settings.quiet = !o.verbose && !o.json.empty();
  settings.ipm.verbose = o.verbose;
  Simulation<P2P1, Yield> sim(mesh, reduce_strength(material, o.rf), o.density,
                              Eigen::Vector3d(0, 0, -kGravity), std::move(walls), settings);
  sim.set_initial_element_stress(initial.stress);
  const std::string shape = g.kind == SlopeKind::Plane ? "plane" : to_string(g.kind);
  std::printf("slope run-out (%s, H = %g m, 1:%g, D = %g m; %s, c = %g Pa, phi = %g deg, psi = %g "
              "deg, RF = %g): %d tetrahedra (%d cells per height), dt = %g s, t_end = %g s; "
              "gravity stress: %s in %d iterations, %.1f s, largest displacement %.4g m\n",
              shape.c_str(), g.height, g.gradient, g.foundation_depth, o.criterion.c_str(),
              o.cohesion, o.phi_deg, o.dilation_deg, o.rf, static_cast<int>(mesh.num_tetrahedra()),
              static_cast<int>(cells), o.dt, o.t_end, to_string(initial.status).c_str(),
              initial.iterations, initial.seconds, settlement);
  std::fflush(stdout);
  RunSummary summary;
  int code = 0;
  try {
    summary = sim.run(o.t_end);
  } catch (const Error& e) {
    summary.stopped = detail::concat("failed: ", e.what());
    code = 1;
  }
  // Run-out: the largest horizontal displacement of a mesh particle (vertex).
  const auto& bs = sim.body().space();
  const Vector& u = sim.body().displacement();
  double runout_m = 0;
  for (Index a = 0; a < bs.num_vertices(); ++a)
    runout_m = std::max(runout_m, std::hypot(u[3 * a], u[3 * a + 1]));
  long iterations = 0;
  double worst_volume = 0, vmax = 0, step_s = 0;
  std::vector<double> speeds;
  for (const StepRecord& r : sim.history()) {
    iterations += r.ipm_iterations;
    if (std::abs(r.volume_change) > std::abs(worst_volume)) worst_volume = r.volume_change;
    vmax = std::max(vmax, r.max_velocity);
    step_s += r.alpha_shape_s + r.remesh_s + r.map_s + r.build_s + r.solve_s;
    speeds.push_back(r.max_velocity);
  }
  const long steps = static_cast<long>(sim.history().size());
  const double wall_s = total.seconds();
  const double last_volume = steps ? sim.history().back().volume_change : 0.0;
  std::printf("%s after %ld steps (t = %g s): runout %.4f m, largest speed %.4g m/s, volume "
              "change %+.3e (largest %+.3e), %ld IPM iterations (%.1f a step), %.2f s a step, "
              "%.1f s in all\n",
              summary.stopped.c_str(), steps, sim.time(), runout_m, vmax, last_volume,
              worst_volume, iterations, steps ? double(iterations) / steps : 0.0,
              steps ? step_s / steps : 0.0, wall_s);
  if (!o.json.empty()) {
    JsonObject gravity;
    gravity.add("status", to_string(initial.status))
        .add("iterations", initial.iterations)
        .add("seconds", initial.seconds)
        .add("largest_displacement_m", settlement);
    JsonObject j;
    j.add("program", "slope")
        .add("geometry", shape)
        .add("criterion", o.criterion)
        .add("rf", o.rf)
        .add("cohesion_pa", o.cohesion)
        .add("phi_deg", o.phi_deg)
        .add("dilation_deg", o.dilation_deg)
        .add("elements", static_cast<long>(mesh.num_tetrahedra()))
        .add("cells_per_height", static_cast<long>(cells))
        .add("dt_s", o.dt)
        .add("t_end_s", o.t_end)
        .add("remesh_every", o.remesh_every)
        .add("initial_rf", o.initial_rf)
        .raw("gravity_stress", gravity.line())
        .add("stopped", summary.stopped)
        .add("t_s", sim.time())
        .add("steps", steps)
        .add("runout_m", runout_m)
        .add("largest_velocity_m_s", vmax)
        .add("max_velocity_m_s", speeds)
        .add("volume_change", last_volume)
        .add("largest_volume_change", worst_volume)
        .add("ipm_iterations", iterations)
        .add("seconds_per_step", steps ? step_s / steps : 0.0)
        .add("wall_time_s", wall_s)
        .add("series", o.output.empty() ? std::string() : o.output + "/slope.pvd");
    write_file_atomically(o.json, [&](std::ostream& f) { f << j.str(); });
  }
  if (!o.slip_csv.empty()) {
    const auto& eq = sim.body().equivalent_plastic_strain();
    write_file_atomically(o.slip_csv, [&](std::ostream& f) {
      f << "x,y,z,equivalent_plastic_strain,ux,uy,uz\n";
      for (Index e = 0; e < bs.num_elements(); ++e) {
        const Eigen::Vector3d c = bs.element_vertices(e).colwise().mean().transpose();
        Eigen::Vector3d ue = Eigen::Vector3d::Zero();
        for (int v = 0; v < 4; ++v)
          ue += u.segment<3>(3 * bs.elements[static_cast<std::size_t>(e)][v]) / 4;
        const auto k = static_cast<std::size_t>(e);
        f << c[0] << ',' << c[1] << ',' << c[2] << ',' << (k < eq.size() ? eq[k].mean() : 0.0)
          << ',' << ue[0] << ',' << ue[1] << ',' << ue[2] << '\n';
      }
    });
  }
  return code;
}

template <class F>
int dispatch_runout(const Options& o) {
  const double c = o.cohesion, phi = o.phi_deg * kPi / 180, psi = o.dilation_deg * kPi / 180;
  const double E = o.young, nu = o.poisson;
  const std::string& k = o.criterion;
  if (k == "tresca") return runout(o, Tresca(E, nu, c));
  if (k == "mohr-coulomb") return runout(o, MohrCoulomb(E, nu, c, phi, psi));
  if (k == "drucker-prager-extension")
    return runout(o, DruckerPrager<DruckerPragerFit::Extension>(E, nu, c, phi, psi));
  if (k == "drucker-prager-compression")
    return runout(o, DruckerPrager<DruckerPragerFit::Compression>(E, nu, c, phi, psi));
  if (k == "drucker-prager-inscribed")
    return runout(o, DruckerPrager<DruckerPragerFit::Inscribed>(E, nu, c, phi, psi));
  return runout(o, DruckerPrager<DruckerPragerFit::PlaneStrain>(E, nu, c, phi, psi));
}

Run dispatch(const Options& o) {
  const double c = o.cohesion, phi = o.phi_deg * kPi / 180, psi = o.dilation_deg * kPi / 180;
  const double E = o.young, nu = o.poisson;
  const std::string& k = o.criterion;
  if (k == "tresca") return solve(o, Tresca(E, nu, c));
  if (k == "mohr-coulomb") return solve(o, MohrCoulomb(E, nu, c, phi, psi));
  if (k == "drucker-prager-extension")
    return solve(o, DruckerPrager<DruckerPragerFit::Extension>(E, nu, c, phi, psi));
  if (k == "drucker-prager-compression")
    return solve(o, DruckerPrager<DruckerPragerFit::Compression>(E, nu, c, phi, psi));
  if (k == "drucker-prager-inscribed")
    return solve(o, DruckerPrager<DruckerPragerFit::Inscribed>(E, nu, c, phi, psi));
  return solve(o, DruckerPrager<DruckerPragerFit::PlaneStrain>(E, nu, c, phi, psi));
}

}  // namespace

int main(int argc, char** argv) {
  const Options o = coneflow::examples::parse_or_exit(usage, [&] { return parse(argc, argv); });
  if (o.rf > 0) {
    try {
      return dispatch_runout<void>(o);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "error: %s\n", e.what());
      return 1;
    }
  }
  try {
    Timer timer;
    const Run run = dispatch(o);
    const double wall = timer.seconds();
    const StrengthReductionResult& r = run.result;
    const SlopeGeometry& g = o.slope;
    const std::string shape = g.kind == SlopeKind::Plane ? "plane" : to_string(g.kind);
    if (o.json.empty()) {
      std::printf(
          "slope (%s, H = %g m, 1:%g, D = %g m; %s, c = %g Pa, phi = %g deg, psi = %g "
          "deg, rho = %g kg/m^3): %d tetrahedra (%d cells per height), %d dofs; "
          "dihedral angles %.1f-%.1f deg\n",
          shape.c_str(), g.height, g.gradient, g.foundation_depth, o.criterion.c_str(), o.cohesion,
          o.phi_deg, o.dilation_deg, o.density, run.tetrahedra, run.cells_per_height, run.dofs,
          run.quality.min_dihedral, run.quality.max_dihedral);
      for (const StrengthReductionTrial& t : r.trials)
        std::printf("  RF %.5f  %-12s  %-16s lambda %.5f  %d solves, %d iterations, %.2f s\n", t.rf,
                    to_string(t.outcome), to_string(t.status).c_str(), t.multiplier, t.solves,
                    t.iterations, t.seconds);
      std::printf(
          "  FOS (%s) = %.4f  bracket [%.4f, %.4f]  %s, %d solves, %d undetermined, "
          "wall time %.1f s\n",
          o.method.c_str(), r.fos, r.rf_stable, r.rf_unstable,
          r.converged ? "converged" : "NOT converged", r.solves, r.undetermined, wall);
    } else {
      std::string bracket = "[";
      for (std::size_t i = 0; i < r.trials.size(); ++i)
        bracket += detail::concat(i ? ", " : "", "[", json_number(r.trials[i].rf), ", ",
                                  json_string(to_string(r.trials[i].outcome)), ", ",
                                  json_number(r.trials[i].multiplier), "]");
      JsonObject j;
      j.add("geometry", shape)
          .add("method", o.method)
          .add("criterion", o.criterion)
          .add("height_m", g.height)
          .add("gradient", g.gradient)
          .add("foundation_depth_m", g.foundation_depth)
          .add("cohesion_pa", o.cohesion)
          .add("phi_deg", o.phi_deg)
          .add("dilation_deg", o.dilation_deg)
          .add("density_kg_m3", o.density)
          .add("fos", r.fos)
          .add("rf_stable", r.rf_stable)
          .add("rf_unstable", r.rf_unstable)
          .add("converged", r.converged)
          .raw("bracket", bracket + "]")
          .add("solves", r.solves)
          .add("undetermined", r.undetermined)
          .add("load_steps", run.load_steps)
          .add("hold_steps", run.hold_steps)
          .add("wall_time_s", wall)
          .add("elements", static_cast<long>(run.tetrahedra))
          .add("cells_per_height", static_cast<long>(run.cells_per_height))
          .add("dofs", static_cast<long>(run.dofs))
          .add("min_dihedral_deg", run.quality.min_dihedral)
          .add("max_dihedral_deg", run.quality.max_dihedral);
      write_file_atomically(o.json, [&](std::ostream& s) { s << j.str(); });
    }
    if (!o.slip_csv.empty()) {
      write_file_atomically(o.slip_csv, [&](std::ostream& s) {
        s << "x,y,z,slip\n";
        for (std::size_t e = 0; e < run.centroids.size(); ++e)
          s << run.centroids[e][0] << ',' << run.centroids[e][1] << ',' << run.centroids[e][2]
            << ',' << (e < r.slip.size() ? r.slip[e] : 0.0) << '\n';
      });
    }
    if (!r.converged) {
      std::fprintf(stderr, "error: the strength-reduction search did not converge\n");
      return 1;
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
}
