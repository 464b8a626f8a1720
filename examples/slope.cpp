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
// Try: slope --geometry plane --fos --method limit --elements 400

#include "coneflow/mesh/slope.hpp"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <fstream>
#include <string>

#include "coneflow/analysis/strength_reduction.hpp"
#include "coneflow/core/timer.hpp"
#include "coneflow/fem/dirichlet.hpp"
#include "coneflow/io/atomic_file.hpp"
#include "coneflow/io/json_writer.hpp"
#include "coneflow/material/drucker_prager.hpp"
#include "coneflow/material/mohr_coulomb.hpp"
#include "coneflow/material/tresca.hpp"
#include "coneflow/mesh/mesh_quality.hpp"
#include "support/cli.hpp"

namespace {

using namespace coneflow;
using coneflow::examples::parse_double;
using coneflow::examples::parse_int;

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
  std::string json, slip_csv;
  bool verbose = false;
};

Options parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    auto value = [&]() -> const char* {
      if (i + 1 == argc) throw Error(detail::concat(arg, " needs a value"));
      return argv[++i];
    };
    const double big = 1e6;
    if (arg == "--geometry")
      o.geometry = value();
    else if (arg == "--fos")
      o.fos = true;
    else if (arg == "--method")
      o.method = value();
    else if (arg == "--corner")
      o.corner = value();
    else if (arg == "--criterion")
      o.criterion = value();
    else if (arg == "--elements")
      o.elements = parse_int(arg, value(), 12, 2000000);
    else if (arg == "--cells-per-height")
      o.cells_per_height = parse_int(arg, value(), 1, 200);
    else if (arg == "--height")
      o.slope.height = parse_double(arg, value(), 1e-3, big);
    else if (arg == "--gradient")
      o.slope.gradient = parse_double(arg, value(), 0, 20);
    else if (arg == "--foundation-depth")
      o.slope.foundation_depth = parse_double(arg, value(), 1e-3, big);
    else if (arg == "--toe-extent")
      o.slope.toe_extent = parse_double(arg, value(), 1e-3, big);
    else if (arg == "--crest-extent")
      o.slope.crest_extent = parse_double(arg, value(), 1e-3, big);
    else if (arg == "--arm-length")
      o.slope.arm_length = parse_double(arg, value(), 1e-3, big);
    else if (arg == "--width")
      o.slope.width = parse_double(arg, value(), 1e-3, big);
    else if (arg == "--cohesion")
      o.cohesion = parse_double(arg, value(), 0, 1e12);
    else if (arg == "--phi")
      o.phi_deg = parse_double(arg, value(), 0, 60);
    else if (arg == "--dilation")
      o.dilation_deg = parse_double(arg, value(), 0, 60);
    else if (arg == "--density")
      o.density = parse_double(arg, value(), 1e-3, 1e5);
    else if (arg == "--young")
      o.young = parse_double(arg, value(), 1, 1e14);
    else if (arg == "--poisson")
      o.poisson = parse_double(arg, value(), 0, 0.49);
    else if (arg == "--tolerance")
      o.tolerance = parse_double(arg, value(), 1e-5, 0.2);
    else if (arg == "--rf-start")
      o.rf_start = parse_double(arg, value(), 0.05, 50);
    else if (arg == "--growth")
      o.growth = parse_double(arg, value(), 1.01, 10);
    else if (arg == "--load-steps")
      o.load_steps = parse_int(arg, value(), 1, 100);
    else if (arg == "--hold-steps")
      o.hold_steps = parse_int(arg, value(), 0, 100);
    else if (arg == "--json")
      o.json = value();
    else if (arg == "--slip-csv")
      o.slip_csv = value();
    else if (arg == "--verbose")
      o.verbose = true;
    else if (arg == "--rf" || arg == "--t-end")
      throw Error(detail::concat(arg,
                                 " (the PFEM run-out with reduced strength) is not "
                                 "implemented yet: use --fos"));
    else if (arg == "--help" || arg == "-h") {
      std::puts(usage);
      std::exit(0);
    } else {
      detail::throw_invalid("argument", arg, "one of the options in the usage line");
    }
  }
  if (o.geometry != "plane" && o.geometry != "corner")
    detail::throw_invalid("--geometry", o.geometry.empty() ? "(missing)" : o.geometry,
                          "plane or corner");
  if (!o.fos) throw Error("--fos is required (the factor-of-safety search)");
  if (o.method != "feasibility" && o.method != "limit")
    detail::throw_invalid("--method", o.method, "feasibility or limit");
  if (o.corner != "convex" && o.corner != "concave")
    detail::throw_invalid("--corner", o.corner, "convex or concave");
  const std::string& c = o.criterion;
  if (c != "mohr-coulomb" && c != "tresca" && c != "drucker-prager-extension" &&
      c != "drucker-prager-compression" && c != "drucker-prager-inscribed" &&
      c != "drucker-prager-plane-strain")
    detail::throw_invalid("--criterion", c,
                          "mohr-coulomb, tresca, drucker-prager-extension, "
                          "drucker-prager-compression, drucker-prager-inscribed or "
                          "drucker-prager-plane-strain");
  if (o.elements > 0 && o.cells_per_height > 0)
    throw Error("--elements and --cells-per-height are alternatives: give one");
  if (c == "tresca") {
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
  run.cells_per_height = o.cells_per_height > 0 ? o.cells_per_height
                                                : (o.elements > 0 ? pick_cells(g, o.elements) : 4);
  const TetraMesh mesh = slope_mesh(g, run.cells_per_height);
  run.quality = mesh_quality(mesh);
  const FeSpace<P2P1> space = make_fe_space<P2P1>(mesh);
  run.tetrahedra = space.num_elements();
  run.dofs = space.num_dofs();
  DirichletConditions bc(space.num_dofs());
  add_roller(bc, space, 0, mesh.vertices.col(0).minCoeff());
  add_roller(bc, space, 0, mesh.vertices.col(0).maxCoeff());
  add_roller(bc, space, 1, mesh.vertices.col(1).minCoeff());
  add_roller(bc, space, 1, mesh.vertices.col(1).maxCoeff());
  add_clamp(bc, space, 2, -g.foundation_depth);
  if (g.kind == SlopeKind::Plane)
    fix_nodes(bc, space, [](const Eigen::Vector3d&) { return true; }, {false, true, false});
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
  Options o;
  try {
    o = parse(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n%s\n", e.what(), usage);
    return 2;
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
      std::string bracket;
      for (std::size_t i = 0; i < r.trials.size(); ++i)
        bracket += detail::concat(i ? ", " : "", "[", json_number(r.trials[i].rf), ", \"",
                                  to_string(r.trials[i].outcome), "\", ",
                                  json_number(r.trials[i].multiplier), "]");
      const std::string text = detail::concat(
          "{\n  \"geometry\": \"", shape, "\",\n  \"method\": \"", o.method,
          "\",\n  \"criterion\": \"", o.criterion, "\",\n  \"height_m\": ", json_number(g.height),
          ",\n  \"gradient\": ", json_number(g.gradient),
          ",\n  \"foundation_depth_m\": ", json_number(g.foundation_depth),
          ",\n  \"cohesion_pa\": ", json_number(o.cohesion),
          ",\n  \"phi_deg\": ", json_number(o.phi_deg),
          ",\n  \"dilation_deg\": ", json_number(o.dilation_deg),
          ",\n  \"density_kg_m3\": ", json_number(o.density), ",\n  \"fos\": ", json_number(r.fos),
          ",\n  \"rf_stable\": ", json_number(r.rf_stable),
          ",\n  \"rf_unstable\": ", json_number(r.rf_unstable),
          ",\n  \"converged\": ", r.converged ? "true" : "false", ",\n  \"bracket\": [", bracket,
          "],\n  \"solves\": ", r.solves, ",\n  \"undetermined\": ", r.undetermined,
          ",\n  \"load_steps\": ", run.load_steps, ",\n  \"hold_steps\": ", run.hold_steps,
          ",\n  \"wall_time_s\": ", json_number(wall), ",\n  \"elements\": ", run.tetrahedra,
          ",\n  \"cells_per_height\": ", run.cells_per_height, ",\n  \"dofs\": ", run.dofs,
          ",\n  \"min_dihedral_deg\": ", json_number(run.quality.min_dihedral),
          ",\n  \"max_dihedral_deg\": ", json_number(run.quality.max_dihedral), "\n}\n");
      write_file_atomically(o.json, [&](std::ostream& s) { s << text; });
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
