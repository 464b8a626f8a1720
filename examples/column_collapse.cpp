// column_collapse: the soil column of the paper's section 5.2 released at t = 0, followed by
// implicit dynamic Hellinger-Reissner steps (Drucker-Prager, exact plasticity, one conic problem
// per step) on the updated geometry of its initial mesh.
//
//   column_collapse [--elements N] [--steps K] [--dt S] [--cohesion PA] [--phi DEG] [--psi DEG]
//                   [--fit paper|plane-strain] [--k0 jaky|elastic]
//                   [--out DIR] [--checkpoint-every N] [--resume] [--min-dihedral DEG] [--quiet]
//                   [--verbose] [--kkt condensed|generic]
//
// What it is and is not: the paper's PFEM re-identifies the domain (alpha shape) and remeshes
// every step, so it can follow the flow to its final runout. The remeshing layer (pfem/) is not
// in coneflow yet: this program runs the Lagrangian part on the initial mesh and stops, saying so,
// when an element becomes too distorted (--min-dihedral, default 3 degrees) or after K steps.
// With c = 5 kPa (the default) only a wedge near the free face fails (the critical height of a
// vertical cut, ~1.7 m, is below the 2 m column), which a fixed mesh follows for a good while.
//
// Model (shared/reference/README.md, paper 5.2): 4 m (x) x 0.5 m (y) x 2 m (z), P2P1 tetrahedra on
// a box mesh (6 per cell, cells as close to cubes as N allows); rho = 1850 kg/m^3, g = 9.81,
// E = 1.8 MPa, nu = 0.3, c = 5 kPa, phi = 25 deg, psi = 0; x = 0 and z = 0 fixed, y = 0 and
// y = 0.5 m rollers, x = 4 m and the top free; dt = 0.02 s, theta1 = theta2 = 1. Initial state at
// rest with the geostatic stress sigma_zz = -rho g (H - z), sigma_xx = sigma_yy = K0 sigma_zz,
// K0 = 1 - sin(phi) (Jaky, as in the published SPH inputs) or nu/(1 - nu) (--k0 elastic).
//
// Output in DIR (default column_out): column.pvd + column_NNNN.vtu (ParaView series; step 0 is the
// initial state), history.csv (one row per step), summary.json, checkpoint.bin (every N steps and
// at the end). --resume continues from checkpoint.bin: the series, history and summary are
// rewritten from the checkpoint on, so a killed run loses nothing it had checkpointed and gives
// the same result as an uninterrupted one. Exit code 0 on success (including a stop on mesh
// quality), 1 if a step fails or on an error, 2 on bad usage.
//
// Try: column_collapse --elements 864 --steps 40

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "coneflow/core/timer.hpp"
#include "coneflow/fem/incremental_solver.hpp"
#include "coneflow/io/atomic_file.hpp"
#include "coneflow/io/checkpoint.hpp"
#include "coneflow/io/pvd_writer.hpp"
#include "coneflow/io/write_solid.hpp"
#include "coneflow/material/drucker_prager.hpp"
#include "coneflow/mesh/mesh_quality.hpp"
#include "support/cli.hpp"
#include "support/soil_column.hpp"

namespace {

using namespace coneflow;

using namespace coneflow::examples;
using namespace coneflow::examples::soil_column;

constexpr double kPi = 3.14159265358979323846;

const char* const usage =
    "usage: column_collapse [--elements N] [--steps K] [--dt S] [--cohesion PA] [--phi DEG]\n"
    "                       [--psi DEG] [--fit paper|plane-strain]\n"
    "                       [--k0 jaky|elastic] [--out DIR] [--checkpoint-every N] [--resume]\n"
    "                       [--min-dihedral DEG] [--quiet] [--verbose] [--kkt condensed|generic]";

struct Options {
  int elements = 864;
  int steps = 40;
  double dt = 0.02;
  double cohesion = 5e3;
  double phi_deg = 25, psi_deg = 0;
  std::string fit = "paper";
  std::string k0 = "jaky";
  std::string out = "column_out";
  int checkpoint_every = 1;
  bool resume = false;
  double min_dihedral = 3;
  bool quiet = false;
  bool verbose = false;  // the interior-point method's iteration log
  std::string kkt = "condensed";  // Newton-system solver: condensed (default) or generic

  /// The physics of the run: a checkpoint is only resumed by a run with the same fingerprint
  /// (the step count, output directory and checkpoint interval may differ).
  std::string fingerprint() const {
    return detail::concat("column_collapse elements=", elements, " dt=", dt, " cohesion=", cohesion,
                          " phi=", phi_deg, " psi=", psi_deg, " fit=", fit, " k0=", k0);
  }
};

struct UsageError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// A bad number (cli.hpp's Error) is a usage error too: exit code 2 and the usage line.
Options parse(int argc, char** argv) try {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    auto value = [&]() -> const char* {
      if (i + 1 >= argc) throw UsageError(detail::concat(arg, " needs a value"));
      return argv[++i];
    };
    if (arg == "--elements") o.elements = parse_int(arg, value(), 6, 2000000);
    else if (arg == "--steps") o.steps = parse_int(arg, value(), 0, 1000000);
    else if (arg == "--dt") o.dt = parse_double(arg, value(), 1e-9, 10);
    else if (arg == "--cohesion") o.cohesion = parse_double(arg, value(), 0, 1e12);
    else if (arg == "--phi") o.phi_deg = parse_double(arg, value(), 0, 89);
    else if (arg == "--psi") o.psi_deg = parse_double(arg, value(), 0, 89);
    else if (arg == "--fit") o.fit = value();
    else if (arg == "--k0") o.k0 = value();
    else if (arg == "--out") o.out = value();
    else if (arg == "--checkpoint-every") o.checkpoint_every = parse_int(arg, value(), 1, 1000000);
    else if (arg == "--resume") o.resume = true;
    else if (arg == "--min-dihedral") o.min_dihedral = parse_double(arg, value(), 0, 60);
    else if (arg == "--quiet") o.quiet = true;
    else if (arg == "--verbose") o.verbose = true;
    else if (arg == "--kkt") o.kkt = value();
    else if (arg == "--help" || arg == "-h") throw UsageError("");
    else throw UsageError(detail::concat("unknown argument '", arg, "'"));
  }
  // Two fits only: each is a separate instantiation of the whole solver (compile time).
  if (o.fit != "paper" && o.fit != "plane-strain")
    throw UsageError(detail::concat("--fit = '", o.fit, "': expected paper or plane-strain"));
  if (o.kkt != "condensed" && o.kkt != "generic")
    throw UsageError(detail::concat("--kkt = '", o.kkt, "': expected condensed or generic"));
  if (o.k0 != "jaky" && o.k0 != "elastic")
    throw UsageError(detail::concat("--k0 = '", o.k0, "': expected jaky or elastic"));
  if (o.psi_deg > o.phi_deg)
    throw UsageError(detail::concat("--psi = ", o.psi_deg, ": the dilation angle must not exceed --phi = ",
                                    o.phi_deg));
  if (o.cohesion == 0 && o.phi_deg == 0)
    throw UsageError("--cohesion 0 with --phi 0 is a material without strength");
  return o;
} catch (const Error& e) {
  throw UsageError(e.what());
}

/// One row of the run's history (history.csv and the checkpoint's payload).
struct StepRecord {
  long step = 0;
  double time = 0;           // [s]
  std::string status;
  int iterations = 0;
  double wall_s = 0;         // solve + update of this step
  double front_x = 0;        // largest x of any node [m] (the toe; 4 m initially)
  double top_z = 0;          // largest z of any node [m]
  double crest_drop = 0;     // settlement of the top free corner (x = 4 m, z = 2 m initially) [m]
  double max_eq_plastic = 0; // largest accumulated equivalent plastic strain [-]
  double min_dihedral = 0;   // [degrees]
};

const char* const csv_header =
    "step,time_s,status,ipm_iterations,wall_s,front_x_m,top_z_m,crest_drop_m,max_eq_plastic,"
    "min_dihedral_deg\n";

std::string to_csv(const StepRecord& r) {
  char line[512];
  std::snprintf(line, sizeof line, "%ld,%.17g,%s,%d,%.6g,%.17g,%.17g,%.17g,%.17g,%.17g\n", r.step,
                r.time, r.status.c_str(), r.iterations, r.wall_s, r.front_x, r.top_z, r.crest_drop,
                r.max_eq_plastic, r.min_dihedral);
  return line;
}

std::vector<StepRecord> from_csv(const std::string& text, const std::string& where) {
  std::vector<StepRecord> rows;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    StepRecord r;
    char status[64] = {};
    const int got = std::sscanf(line.c_str(), "%ld,%lf,%63[^,],%d,%lf,%lf,%lf,%lf,%lf,%lf", &r.step,
                                &r.time, status, &r.iterations, &r.wall_s, &r.front_x, &r.top_z,
                                &r.crest_drop, &r.max_eq_plastic, &r.min_dihedral);
    if (got != 10) throw Error(detail::concat(where, ": malformed history row '", line, "'"));
    r.status = status;
    rows.push_back(r);
  }
  return rows;
}

template <class Body>
StepRecord measure(const Body& body, Index crest_node) {
  StepRecord r;
  const auto& x = body.space().nodes;
  r.front_x = x.col(0).maxCoeff();
  r.top_z = x.col(2).maxCoeff();
  r.crest_drop = -body.displacement()[3 * crest_node + 2];
  for (const auto& e : body.equivalent_plastic_strain())
    r.max_eq_plastic = std::max(r.max_eq_plastic, e.maxCoeff());
  r.min_dihedral = mesh_quality(body.space().mesh).min_dihedral;
  return r;
}

template <DruckerPragerFit Fit>
int run(const Options& o) {
  namespace fs = std::filesystem;
  Timer total;
  const auto cells = column_cells(o.elements);
  const double phi = o.phi_deg * kPi / 180, psi = o.psi_deg * kPi / 180;
  using Body = IncrementalSolver<P2P1, DruckerPrager<Fit>>;
  Body body(column_space<P2P1>(cells), DruckerPrager<Fit>(kYoung, kPoisson, o.cohesion, phi, psi),
            kDensity);
  set_up_column(body);
  const double k0 = o.k0 == "jaky" ? 1 - std::sin(phi) : kPoisson / (1 - kPoisson);
  set_geostatic_stress(body, k0);
  // The free top corner of the face on y = 0 (x = 4, z = 2): its settlement tells how much of
  // the column has failed.
  Index crest = 0;
  {
    const auto& x = body.space().nodes;
    double best = 1e300;
    for (Index a = 0; a < body.space().num_nodes(); ++a) {
      const double d = (x.row(a) - Eigen::RowVector3d(kLength, 0, kHeight)).norm();
      if (d < best) best = d, crest = a;
    }
  }

  const auto mesh0 = mesh_quality(body.space().mesh);  // before a checkpoint moves the nodes
  fs::create_directories(o.out);
  const std::string checkpoint = (fs::path(o.out) / "checkpoint.bin").string();
  const std::string pvd_path = (fs::path(o.out) / "column.pvd").string();
  std::vector<StepRecord> history;
  long first = 1;
  PvdWriter pvd(pvd_path, o.resume);
  auto vtu_name = [](long k) {
    char name[32];
    std::snprintf(name, sizeof name, "column_%04ld.vtu", k);
    return std::string(name);
  };
  if (o.resume && fs::exists(checkpoint)) {
    const CheckpointInfo info = read_checkpoint(checkpoint, o.fingerprint(), body);
    history = from_csv(info.payload, checkpoint);
    first = info.step + 1;
    pvd.truncate_after(info.time);
    std::printf("resumed from %s: step %lld, t = %g s\n", checkpoint.c_str(),
                static_cast<long long>(info.step), info.time);
  } else {
    if (o.resume) std::printf("no checkpoint in %s: starting from t = 0\n", o.out.c_str());
    pvd = PvdWriter(pvd_path, false);
    write_solid((fs::path(o.out) / vtu_name(0)).string(), body);
    pvd.add(0, vtu_name(0));
  }

  std::printf("soil column 4 x 0.5 x 2 m, %d tetrahedra (%d x %d x %d cells, P2P1, %d dofs), "
              "DP %s c = %g Pa, phi = %g, psi = %g, dt = %g s, K0 = %.4f\n",
              static_cast<int>(body.space().num_elements()), cells.nx, cells.ny, cells.nz,
              static_cast<int>(body.space().num_dofs()), o.fit.c_str(), o.cohesion, o.phi_deg,
              o.psi_deg, o.dt, k0);

  StepSettings settings;
  settings.dt = o.dt;
  settings.theta1 = settings.theta2 = 1;
  std::string stop = history.empty() || history.back().step < o.steps ? "" : "steps done";
  int exit_code = 0;
  auto save = [&](long step) {
    std::string payload;
    for (const StepRecord& r : history) payload += to_csv(r);
    write_checkpoint(checkpoint, body, CheckpointInfo{o.fingerprint(), step, step * o.dt, payload});
  };
  // history.csv and summary.json after every step (atomically): a killed run leaves both
  // describing the steps it completed.
  auto report = [&](const std::string& state) {
    std::string csv = csv_header;
    long iterations = 0;
    double solve_s = 0;
    for (const StepRecord& r : history) {
      csv += to_csv(r);
      iterations += r.iterations;
      solve_s += r.wall_s;
    }
    write_file_atomically((fs::path(o.out) / "history.csv").string(),
                          [&](std::ostream& out) { out << csv; });
    const StepRecord last = history.empty() ? measure(body, crest) : history.back();
    const std::string json = detail::concat(
        "{\n  \"program\": \"column_collapse\",\n  \"setup\": \"", o.fingerprint(),
        "\",\n  \"elements\": ", body.space().num_elements(), ",\n  \"dofs\": ", body.space().num_dofs(),
        ",\n  \"steps\": ", history.size(), ",\n  \"time_s\": ", history.size() * o.dt,
        ",\n  \"stop\": \"", state, "\",\n  \"front_x_m\": ", last.front_x,
        ",\n  \"runout_m\": ", last.front_x - kLength, ",\n  \"top_z_m\": ", last.top_z,
        ",\n  \"crest_drop_m\": ", last.crest_drop, ",\n  \"max_eq_plastic\": ", last.max_eq_plastic,
        ",\n  \"min_dihedral_deg\": ", last.min_dihedral,
        ",\n  \"initial_min_dihedral_deg\": ", mesh0.min_dihedral,
        ",\n  \"ipm_iterations\": ", iterations, ",\n  \"solve_wall_s\": ", solve_s,
        ",\n  \"series\": \"column.pvd\",\n  \"history\": \"history.csv\"\n}\n");
    write_file_atomically((fs::path(o.out) / "summary.json").string(),
                          [&](std::ostream& out) { out << json; });
    return std::make_pair(iterations, solve_s);
  };
  for (long k = first; k <= o.steps && stop.empty(); ++k) {
    Timer t;
    Settings ipm;
    ipm.verbose = o.verbose;
    ipm.kkt_method = o.kkt == "generic" ? KktMethod::Generic : KktMethod::Condensed;
    const StepReport rep = body.step(settings, 1, ipm);
    StepRecord r = measure(body, crest);
    r.step = k;
    r.time = k * o.dt;
    r.status = to_string(rep.info.status);
    r.iterations = rep.info.iterations;
    r.wall_s = t.seconds();
    if (!rep.advanced) {
      stop = detail::concat("step ", k, " failed: ", r.status);
      exit_code = 1;
      break;
    }
    history.push_back(r);
    write_solid((fs::path(o.out) / vtu_name(k)).string(), body);
    pvd.add(r.time, vtu_name(k));
    if (k % o.checkpoint_every == 0 || k == o.steps) save(k);
    report(detail::concat("running: step ", k, " of ", o.steps));
    if (!o.quiet)
      std::printf("step %4ld  t = %.3f s  %-14s %2d it  %6.2f s  front x = %.4f m  crest drop = "
                  "%.4f m  max eq. plastic = %.4f  min dihedral = %.1f deg%s\n",
                  k, r.time, r.status.c_str(), r.iterations, r.wall_s, r.front_x, r.crest_drop,
                  r.max_eq_plastic, r.min_dihedral,
                  rep.kkt_fallbacks ? "  (condensed KKT stalled: finished on the generic path)" : "");
    std::fflush(stdout);
    if (r.min_dihedral < o.min_dihedral) {
      if (k % o.checkpoint_every != 0 && k != o.steps) save(k);
      stop = detail::concat("mesh too distorted for a fixed-mesh run (min dihedral ", r.min_dihedral,
                            " deg < ", o.min_dihedral, "): remeshing (pfem/) is not in coneflow yet");
    }
  }
  if (stop.empty()) stop = "steps done";

  const auto [iterations, solve_s] = report(stop);
  const StepRecord last = history.empty() ? measure(body, crest) : history.back();
  std::printf("%s after %zu steps (t = %g s): front x = %.4f m (runout %.4f m), crest drop %.4f m, "
              "max eq. plastic strain %.4f; %ld IPM iterations, %.1f s solving, %.1f s total\n"
              "wrote %s/column.pvd (+ %zu VTU), history.csv, summary.json, checkpoint.bin\n",
              stop.c_str(), history.size(), history.empty() ? 0.0 : last.time, last.front_x,
              last.front_x - kLength, last.crest_drop, last.max_eq_plastic, iterations, solve_s,
              total.seconds(), o.out.c_str(), pvd.entries().size());
  return exit_code;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    const Options o = parse(argc, argv);
    if (o.fit == "paper") return run<DruckerPragerFit::Paper>(o);
    return run<DruckerPragerFit::PlaneStrain>(o);
  } catch (const UsageError& e) {
    if (*e.what()) std::fprintf(stderr, "column_collapse: %s\n", e.what());
    std::fprintf(stderr, "%s\n", usage);
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "column_collapse: %s\n", e.what());
    return 1;
  }
}
