// One dynamic step of the paper's soil column (section 5.2, Fig. 9): where the time of a PFEM step
// goes, factorisation of the step's Schur complement by every LinearBackend (ratios to CHOLMOD in
// the same run), the time split of an interior-point iteration, the time of a whole step, and the
// same step solved by CVXOPT from its CBF export.
//
//   step [--sizes N,N,...] [--max-elements N] [--backend NAME[,NAME]] [--material dp|mc|elastic]
//        [--initial k0|zero] [--skip-cvxopt] [--cvxopt-sizes N,N] [--cvxopt-timeout S] [--skip-step]
//        [--skip-factor (no part (a): the whole step only)] [--step-max-elements N] [--simplicial-max-dofs N] [--json] [--verbose]
//
// The column: 4 m (x) x 0.5 m (y) x 2 m (z), box_mesh with cells as close to cubes as the element
// target allows (6 tetrahedra per cell, nx:ny:nz ~ 8:1:4), P2P1; rho = 1850 kg/m^3, g = 9.81,
// E = 1.8 MPa, nu = 0.3; Drucker-Prager (paper fit) or exact Mohr-Coulomb (--material mc, two PSD(3)
// cones per stress node), c = 5 kPa, phi = 25 deg, psi = 0, or Elastic;
// dt = 0.02 s, theta1 = theta2 = 1; x = 0 and z = 0 fixed, y = 0 and y = 0.5 rollers, x = 4 and
// z = 2 free. Initial state: at rest, stress K0-geostatic (sigma_zz = -rho g (2 - z),
// sigma_xx = sigma_yy = K0 sigma_zz, K0 = nu/(1 - nu)), i.e. the column the moment its right
// wall is removed (the first step of the collapse); --initial zero starts from zero stress.
//
// Sizes: the targets are the paper's Fig. 9 element counts (1097, 2671, 9448, 22097, 43499) and
// the paper's own 4973; each is replaced by the nearest box_mesh count (printed).
// (a) S is the condensed matrix of the step's first Newton system (identity NT scaling, as the
//     IPM's first factorisation), built by detail::CondensedKkt; each backend analyses and factors
//     that very matrix (best of two numeric factorisations, one when a factorisation takes > 5 s).
// (b), (c) the whole step solved by InteriorPointSolver<Backend> with default Settings.
// (d) write_cbf of the same step, solved by tools/cvxopt_cbf.py (only at --cvxopt-sizes).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "coneflow/conic/cbf.hpp"
#include "coneflow/conic/interior_point.hpp"
#include "coneflow/core/timer.hpp"
#include "coneflow/fem/incremental_solver.hpp"
#include "coneflow/linalg/simplicial.hpp"
#include "coneflow/linalg/supernodal.hpp"
#include "coneflow/material/drucker_prager.hpp"
#include "coneflow/material/elastic.hpp"
#include "coneflow/material/mohr_coulomb.hpp"
#ifdef CONEFLOW_HAVE_CHOLMOD
#include "coneflow/backends/cholmod.hpp"
#endif
#ifdef CONEFLOW_HAVE_MUMPS
// --backend mumps: run as `mpirun -np K step --backend mumps,...`; ranks != 0 serve MUMPS.
#include <optional>

#include "coneflow/backends/mumps.hpp"
#endif
#include "support/cli.hpp"
#include "support/soil_column.hpp"

namespace {

using namespace coneflow;

// The column's geometry, material data and set-up: examples/support/soil_column.hpp (shared with
// examples/column_collapse).
using namespace coneflow::examples::soil_column;
using coneflow::examples::column_cells;
using Cells = coneflow::examples::ColumnCells;
constexpr double kCohesion = 5e3, kPi = 3.14159265358979323846;
constexpr double kFriction = 25 * kPi / 180, kDilation = 0;

struct Options {
  std::vector<long> sizes = {1097, 2671, 4973, 9448, 22097, 43499};
  std::vector<long> cvxopt_sizes = {48, 96};
  long max_elements = 1000000;
  long step_max_elements = 1000000;
  long cvxopt_timeout_s = 900;
  long simplicial_max_dofs = 30000;  // Simplicial: ~21 s at 27.8k dofs (bench/backends); beyond, > 60 s
  std::vector<std::string> backends = {"supernodal"};
  std::string material = "dp";
  std::string initial = "k0";
  bool skip_cvxopt = false, skip_step = false, skip_factor = false, json = false, verbose = false;
};

// A LinearBackend that does nothing: lets detail::CondensedKkt assemble S without factoring it.
struct NullBackend {
  static constexpr const char* name = "none";
  void analyze_pattern(const SparseMatrix&) {}
  bool factorize(const SparseMatrix&) { return true; }
  void solve_in_place(Vector&) const {}
};

// A LinearBackend that forwards to `Inner` and counts the numeric factorisations that fail (S not
// positive definite): tells a retry of the IPM's factor() caused by S from one caused by an
// element block (CondensedKkt retries both with 100x the regularisation).
template <class Inner>
struct CountingBackend {
  static constexpr const char* name = Inner::name;
  Inner inner;
  static inline int calls = 0, failures = 0;
  void analyze_pattern(const SparseMatrix& a) { inner.analyze_pattern(a); }
  bool factorize(const SparseMatrix& a) {
    ++calls;
    const bool ok = inner.factorize(a);
    if (!ok) ++failures;
    return ok;
  }
  void solve_in_place(Vector& x) const { inner.solve_in_place(x); }
  // Forwarded (several right-hand sides in one pass, parallel solve) so that the step is solved as with the bare backend (CondensedKkt times the
  // parallel triangular solve only for a backend that has one).
  template <class B = Inner>
  auto solve_in_place(Matrix& x) const -> decltype(std::declval<const B&>().solve_in_place(x)) {
    inner.solve_in_place(x);
  }
  template <class B = Inner>
  auto set_parallel_solve(bool on) -> decltype(std::declval<B&>().set_parallel_solve(on)) {
    inner.set_parallel_solve(on);
  }
  // Forwarded so that the solver counts the triangular solves' bytes (Info::triangular_bytes).
  template <class B = Inner>
  auto stored_l() const -> decltype(std::declval<const B&>().stored_l()) {
    return inner.stored_l();
  }
};

double load_average() {
  std::ifstream in("/proc/loadavg");
  double l = -1;
  in >> l;
  return l;
}

int threads() {
#ifdef _OPENMP
  return omp_get_max_threads();
#else
  return 1;
#endif
}

// The step's S (lower triangle) as the IPM's first Newton system has it: the problem equilibrated
// as InteriorPointSolver does, identity NT scaling, the default static regularisation.
SparseMatrix step_schur_complement(const ConicProblem& problem, double& assemble_s) {
  Settings settings;
  SparseMatrix P = detail::symmetric_from_upper(problem.P, problem.variables());
  SparseMatrix A = problem.A;
  Vector q = problem.q, b = problem.b;
  detail::Equilibration equil;
  equil.compute(P, q, A, b, problem.cones, settings);
  detail::ConeProduct cones(problem.cones);
  cones.set_identity_scaling();
  detail::CondensedKkt<NullBackend> kkt;
  kkt.setup(P, A, cones, problem.blocks);
  if (!kkt.factor(cones, settings.static_regularization_constant))
    throw Error("step_schur_complement: an element block is not positive definite");
  assemble_s = kkt.assemble_seconds();
  return kkt.schur_complement();
}

struct FactorResult {
  std::string name;
  bool run = false;
  std::string skipped;
  double symbolic_s = 0, factor_s = 0, solve_s = 0, nnz_l = -1, residual = 0;
  double flops = 0;  // of one factorisation, CHOLMOD's count (its ordering)
};

template <class Backend>
FactorResult measure_factor(const char* label, const SparseMatrix& S, Backend& backend) {
  FactorResult r;
  r.name = label;
  r.run = true;
  Timer timer;
  backend.analyze_pattern(S);
  r.symbolic_s = timer.seconds();
  double best = 1e300;
  for (int rep = 0; rep < 2 && (rep == 0 || best < 5.0); ++rep) {
    timer.restart();
    if (!backend.factorize(S)) throw Error(detail::concat(label, ": S is not positive definite"));
    best = std::min(best, timer.seconds());
  }
  r.factor_s = best;
  const Vector x_true = Vector::Ones(S.rows());
  const Vector rhs = S.selfadjointView<Eigen::Lower>() * x_true;
  Vector x = rhs;
  timer.restart();
  backend.solve_in_place(x);
  r.solve_s = timer.seconds();
  r.residual = (Vector(S.selfadjointView<Eigen::Lower>() * x) - rhs).norm() / rhs.norm();
  return r;
}

struct StepResult {
  std::string backend;
  Info info;
  double build_s = 0;
  int s_factorizations = 0, s_failures = 0;  // calls of the backend's factorize, and failures
  double x_norm = 0, z_norm = 0;  // digest of the solution: a changed iterate shows here
};

struct CvxoptResult {
  bool run = false;
  std::string status, error;
  double time_s = 0, objective = 0, tolerance = 0;
  int iterations = 0;
};

// Extracts "key": value (number or string) from one line of flat JSON; false if absent.
bool json_field(const std::string& line, const std::string& key, std::string& value) {
  const std::string k = "\"" + key + "\":";
  const std::size_t p = line.find(k);
  if (p == std::string::npos) return false;
  std::size_t s = p + k.size();
  while (s < line.size() && line[s] == ' ') ++s;
  if (s < line.size() && line[s] == '"') {
    const std::size_t e = line.find('"', s + 1);
    value = line.substr(s + 1, e - s - 1);
  } else {
    std::size_t e = s;
    while (e < line.size() && line[e] != ',' && line[e] != '}') ++e;
    value = line.substr(s, e - s);
  }
  return true;
}

// tools/cvxopt_cbf.py of this source tree: bench programs get no CONEFLOW_SOURCE_DIR (ccache), so
// the path is taken from this file's own (absolute, as CMake passes it), or CONEFLOW_CVXOPT_CBF.
std::string cvxopt_script() {
  if (const char* env = std::getenv("CONEFLOW_CVXOPT_CBF")) return env;
  std::string here = __FILE__;
  const std::size_t p = here.rfind("/bench/");
  return (p == std::string::npos ? std::string(".") : here.substr(0, p)) + "/tools/cvxopt_cbf.py";
}

CvxoptResult run_cvxopt(const ConicProblem& problem, long elements, long timeout_s) {
  CvxoptResult r;
  r.run = true;
  const std::string base = "/tmp/coneflow_bench_step_" + std::to_string(elements);
  const std::string cbf = base + ".cbf", out = base + ".json";
  write_cbf(problem, cbf);
  // coreutils timeout: a CVXOPT run that exceeds the limit is reported as failed, not waited for.
  const std::string cmd = "timeout " + std::to_string(timeout_s) + " /usr/bin/python3 " +
                          cvxopt_script() + " " + cbf + " --json > " + out + " 2>&1";
  const int rc = std::system(cmd.c_str());
  std::ifstream in(out);
  std::string line, all;
  while (std::getline(in, line)) all += line;
  std::string v;
  if (json_field(all, "status", v)) r.status = v;
  if (json_field(all, "time_s", v)) r.time_s = std::atof(v.c_str());
  if (json_field(all, "objective", v)) r.objective = v == "null" ? NAN : std::atof(v.c_str());
  if (json_field(all, "iterations", v)) r.iterations = std::atoi(v.c_str());
  if (json_field(all, "tolerance", v)) r.tolerance = std::atof(v.c_str());
  if (rc != 0 || r.status.empty())
    r.error = all.empty() ? detail::concat("exit status ", rc, ", no output (timeout after ",
                                           timeout_s, " s?)")
                          : all.substr(0, 300);
  std::remove(cbf.c_str());
  std::remove(out.c_str());
  return r;
}

template <class Material>
struct Column {
  IncrementalSolver<P2P1, Material> body;
  Column(const Cells& c, const Material& m, const std::string& initial)
      : body(coneflow::examples::column_space<P2P1>(c), m, kDensity) {
    coneflow::examples::set_up_column(body);
    if (initial == "k0") coneflow::examples::set_geostatic_stress(body, kPoisson / (1 - kPoisson));
  }
  StepSettings step() const {
    StepSettings s;
    s.dt = 0.02;
    s.theta1 = s.theta2 = 1;
    return s;
  }
};

// --refine-tol X: iterative-refinement abstol = reltol = X instead of the defaults (an experiment
// on how many sweeps the step needs; negative = defaults).
double g_refine_tol = -1;
// --refine-fraction X: Settings::iterative_refinement_progress_fraction (negative = default).
double g_refine_fraction = -1;
double g_static_reg = -1;  // --static-reg: Settings::static_regularization_constant
int g_correctors = -1;     // --correctors N: Settings::centrality_correctors (negative = default)
double g_step_increase = -1;  // --step-increase X: Settings::centrality_step_increase
double g_step_fraction = -1;  // --step-fraction X: Settings::max_step_fraction

template <class Backend>
StepResult solve_step(const char* name, const ConicProblem& problem, bool verbose) {
  StepResult r;
  r.backend = name;
  Settings ipm;
  ipm.verbose = verbose;
  if (g_refine_tol > 0) ipm.iterative_refinement_abstol = ipm.iterative_refinement_reltol = g_refine_tol;
  if (g_refine_fraction >= 0) ipm.iterative_refinement_progress_fraction = g_refine_fraction;
  if (g_static_reg >= 0) ipm.static_regularization_constant = g_static_reg;
  if (g_correctors >= 0) ipm.centrality_correctors = g_correctors;
  if (g_step_increase > 0) ipm.centrality_step_increase = g_step_increase;
  if (g_step_fraction > 0) ipm.max_step_fraction = g_step_fraction;
  using Counted = CountingBackend<Backend>;
  Counted::calls = Counted::failures = 0;
  InteriorPointSolver<Counted> solver(problem, ipm);
  const Solution sol = solver.solve();
  r.info = sol.info;
  r.x_norm = sol.x.norm();
  r.z_norm = sol.z.norm();
  r.s_factorizations = Counted::calls;
  r.s_failures = Counted::failures;
  return r;
}

StepResult solve_step_by_name(const std::string& name, const ConicProblem& problem, bool verbose) {
  if (name == "supernodal") return solve_step<backend::Supernodal>("supernodal", problem, verbose);
  if (name == "simplicial") return solve_step<backend::Simplicial>("simplicial", problem, verbose);
#ifdef CONEFLOW_HAVE_CHOLMOD
  if (name == "cholmod") return solve_step<backend::Cholmod>("cholmod", problem, verbose);
#endif
#ifdef CONEFLOW_HAVE_MUMPS
  if (name == "mumps") return solve_step<backend::Mumps>("mumps", problem, verbose);
#endif
  throw Error(detail::concat("--backend ", name, ": allowed supernodal, simplicial",
#ifdef CONEFLOW_HAVE_CHOLMOD
                             ", cholmod"
#else
                             " (cholmod: not built)"
#endif
#ifdef CONEFLOW_HAVE_MUMPS
                             ", mumps"
#else
                             " (mumps: not built)"
#endif
                             ));
}

bool solved(Status s) { return s == Status::Solved || s == Status::AlmostSolved; }

// The machine's memory read rate (GB/s), measured at the start of the run (read_rate_gbs).
double g_read_rate_gbs = 0;

// One step's time split per IPM iteration and per factorisation (the table's and the JSON's).
struct IterationSplit {
  double iteration = 0, assemble = 0, factor = 0, kkt = 0, triangular = 0, blocks = 0;
  double residuals = 0, other = 0;  // other: not assembly, factorisation or KKT solves
  double ratio = 0;                 // iteration / factorisation
  // The passes the solver counts bytes for (Info::*_bytes), in GB per iteration.
  double block_gb = 0, triangular_gb = 0, residual_gb = 0;
  // Iteration / factorisation with those three passes at the read rate and everything else as
  // measured; and from the factorisation and those bytes alone (no assembly, no vector work).
  double ratio_at_read_rate = 0, ratio_bytes_only = 0;
  static double rate(double gb, double s) { return s > 0 ? gb / s : 0.0; }
};

IterationSplit split_of(const Info& in) {
  IterationSplit r;
  const double it = std::max(1, in.iterations), nf = std::max(1, in.factorizations);
  r.iteration = in.solve_time_s / it;
  r.assemble = in.assemble_time_s / nf;
  r.factor = in.factor_time_s / nf;
  r.kkt = in.kkt_solve_time_s / it;
  r.triangular = in.kkt_triangular_time_s / it;
  r.blocks = r.kkt - r.triangular;
  r.residuals = in.residual_time_s / it;
  r.other = (in.solve_time_s - in.assemble_time_s - in.factor_time_s - in.kkt_solve_time_s) / it;
  r.ratio = r.factor > 0 ? r.iteration / r.factor : 0.0;
  r.block_gb = in.block_pass_bytes / 1e9 / it;
  r.triangular_gb = in.triangular_bytes / 1e9 / it;
  r.residual_gb = in.residual_bytes / 1e9 / it;
  if (r.factor > 0 && g_read_rate_gbs > 0) {
    const double streamed = (r.block_gb + r.triangular_gb + r.residual_gb) / g_read_rate_gbs;
    const double measured = r.blocks + (in.triangular_bytes > 0 ? r.triangular : 0.0) + r.residuals;
    r.ratio_at_read_rate = (r.iteration - measured + streamed) / r.factor;
    r.ratio_bytes_only = (r.factor + streamed) / r.factor;
  }
  return r;
}

// Paper, Fig. 9 text: one step takes 10 s at 1097 elements and 465 s at 43,499 (i7-9700).
const char* paper_time(long target) {
  if (target == 1097) return "10";
  if (target == 43499) return "465";
  return "-";
}

template <class Material>
void run_size(long target, const Material& material, const Options& opt, bool cvxopt_only) {
  const Cells cells = column_cells(target);
  const double load0 = load_average();
  Timer build_timer;
  Column<Material> column(cells, material, opt.initial);
  const StepProblem sp = column.body.build(column.step(), 1);
  const double build_s = build_timer.seconds();
  const ConicProblem& problem = sp.problem;
  const long elements = column.body.space().num_elements();
  const Index dofs = column.body.space().num_dofs();
  const Index rows = sp.layout.equilibrium_rows;
  double max_util = 0;
  for (const auto& s : column.body.state().stress)
    for (int v = 0; v < P2P1::stress_nodes; ++v)
      max_util = std::max(max_util, material.utilisation(s.template segment<6>(6 * v)));

  // (a) factorisation of S by every backend.
  std::vector<FactorResult> factors;
  double assemble_s = 0;
  Index s_rows = 0;
  double s_nnz = 0;
  if (!cvxopt_only && !opt.skip_factor) {
    const SparseMatrix S = step_schur_complement(problem, assemble_s);
    s_rows = static_cast<Index>(S.rows());
    s_nnz = static_cast<double>(S.nonZeros());
#ifdef CONEFLOW_HAVE_CHOLMOD
    {
      backend::Cholmod b;
      factors.push_back(measure_factor("cholmod", S, b));
      factors.back().nnz_l = b.nnz_l();
      factors.back().flops = b.flops();
    }
#endif
    {
      backend::Supernodal b;
      factors.push_back(measure_factor("supernodal", S, b));
      factors.back().nnz_l = static_cast<double>(b.nnz_l());
    }
#ifdef CONEFLOW_HAVE_MUMPS
    if (std::find(opt.backends.begin(), opt.backends.end(), "mumps") != opt.backends.end()) {
      backend::Mumps b;
      const std::string label = "mumps@" + std::to_string(b.ranks());
      factors.push_back(measure_factor(label.c_str(), S, b));
      factors.back().nnz_l = b.nnz_l();
      factors.back().flops = b.flops();
      // Memory per rank on stderr (stdout keeps its table/JSON layout).
      std::string line = detail::concat("# ", label, " at ", elements, " elements: ordering ",
                                        b.ordering_used(), " (INFOG(7)), flops ", b.flops());
      int rank = 0;
      for (const auto& m : b.memory_per_rank())
        line += detail::concat("; rank ", rank++, " VmHWM ", m.peak_resident_mb,
                               " MB, factorisation ", m.factor_mb, " MB");
      std::fprintf(stderr, "%s\n", line.c_str());
    }
#endif
    if (S.rows() <= opt.simplicial_max_dofs) {
      backend::Simplicial b;
      factors.push_back(measure_factor("simplicial", S, b));
    } else {
      FactorResult skipped;
      skipped.name = "simplicial";
      skipped.skipped = detail::concat("S has ", S.rows(), " rows > --simplicial-max-dofs ",
                                       opt.simplicial_max_dofs,
                                       " (default 30000: beyond, Simplicial takes > ~60 s)");
      factors.push_back(skipped);
    }
  }
  const double base = !factors.empty() && factors.front().name == "cholmod" && factors.front().run
                          ? factors.front().factor_s
                          : 0.0;

  // (b), (c) the whole step.
  std::vector<StepResult> steps;
  if (!opt.skip_step && (elements <= opt.step_max_elements || cvxopt_only))
    for (const std::string& name : opt.backends) {
      steps.push_back(solve_step_by_name(name, problem, opt.verbose));
      steps.back().build_s = build_s;
      if (cvxopt_only) break;
    }

  // (d) CVXOPT on the exported step.
  CvxoptResult cvx;
  const bool want_cvx =
      !opt.skip_cvxopt && std::find(opt.cvxopt_sizes.begin(), opt.cvxopt_sizes.end(), target) !=
                              opt.cvxopt_sizes.end();
  if (want_cvx) cvx = run_cvxopt(problem, elements, opt.cvxopt_timeout_s);
  const double load1 = load_average();

  if (opt.json) {
    std::printf("{\"target_elements\": %ld, \"elements\": %ld, \"cells\": [%d, %d, %d], "
                "\"dofs\": %d, \"equilibrium_rows\": %d, \"variables\": %d, \"cone_rows\": %d, "
                "\"material\": \"%s\", \"initial\": \"%s\", \"initial_max_utilisation\": %.4f, "
                "\"threads\": %d, \"load_average\": [%.2f, %.2f], \"build_s\": %.4f",
                target, elements, cells.nx, cells.ny, cells.nz, dofs, rows,
                problem.variables(), problem.rows() - rows, Material::name, opt.initial.c_str(),
                max_util, threads(), load0, load1, build_s);
    if (!factors.empty())
      std::printf(", \"schur\": {\"rows\": %d, \"nnz_lower\": %.0f, \"assemble_s\": %.4f, "
                  "\"cholmod_flops\": %.4g}",
                  s_rows, s_nnz, assemble_s, factors.front().flops);
    for (const FactorResult& f : factors) {
      if (!f.run) {
        std::printf(", \"%s\": {\"skipped\": \"%s\"}", f.name.c_str(), f.skipped.c_str());
        continue;
      }
      std::printf(", \"%s\": {\"symbolic_s\": %.4f, \"factor_s\": %.4f, \"solve_s\": %.4f, "
                  "\"nnz_l\": %.0f, \"residual\": %.2e",
                  f.name.c_str(), f.symbolic_s, f.factor_s, f.solve_s, f.nnz_l, f.residual);
      if (base > 0) std::printf(", \"ratio_to_cholmod\": %.3f", f.factor_s / base);
      std::printf("}");
    }
    if (!steps.empty()) {
      std::printf(", \"steps\": [");
      for (std::size_t i = 0; i < steps.size(); ++i) {
        const Info& in = steps[i].info;
        const IterationSplit split = split_of(in);
        std::printf("%s{\"backend\": \"%s\", \"status\": \"%s\", \"ipm_iterations\": %d, "
                    "\"factorizations\": %d, \"s_factorizations\": %d, \"s_failures\": %d, "
                    "\"step_s\": %.4f, \"setup_s\": %.4f, "
                    "\"ipm_iteration_s\": %.4f, \"assemble_per_factorization_s\": %.4f, "
                    "\"factor_per_factorization_s\": %.4f, \"kkt_solve_per_iteration_s\": %.4f, "
                    "\"kkt_triangular_per_iteration_s\": %.4f, \"block_bytes\": %zu, "
                    "\"other_per_iteration_s\": %.4f, \"residual_per_iteration_s\": %.4f, "
                    "\"objective\": %.12g, "
                    "\"primal_residual\": %.3e, \"dual_residual\": %.3e, \"gap\": %.3e, "
                    "\"kkt_solves\": %d, \"refinement_sweeps\": %d, \"corrector_solves\": %d, "
                    "\"correctors_accepted\": %d, "
                    "\"iteration_over_factor\": %.3f, \"block_pass_gb_per_iteration\": %.4f, "
                    "\"triangular_gb_per_iteration\": %.4f, \"residual_gb_per_iteration\": %.4f, "
                    "\"read_rate_gbs\": %.2f, \"iteration_over_factor_at_read_rate\": %.3f, "
                    "\"iteration_over_factor_bytes_only\": %.3f}",
                    i ? ", " : "", steps[i].backend.c_str(), to_string(in.status).c_str(),
                    in.iterations, in.factorizations, steps[i].s_factorizations,
                    steps[i].s_failures, in.setup_time_s + in.solve_time_s,
                    in.setup_time_s, split.iteration, split.assemble, split.factor, split.kkt, split.triangular,
                    in.condensed_block_bytes, split.other, split.residuals, in.primal_objective,
                    in.primal_residual, in.dual_residual, in.gap, in.kkt_solves,
                    in.refinement_sweeps, in.corrector_solves, in.correctors_accepted, split.ratio, split.block_gb, split.triangular_gb, split.residual_gb,
                    g_read_rate_gbs, split.ratio_at_read_rate, split.ratio_bytes_only);
      }
      std::printf("]");
      const Info& in = steps.front().info;
      std::printf(", \"step_s\": %.4f, \"ipm_iteration_s\": %.4f, \"ipm_iterations\": %d",
                  in.setup_time_s + in.solve_time_s,
                  in.solve_time_s / std::max(1, in.iterations), in.iterations);
    }
    if (cvx.run) {
      std::printf(", \"cvxopt\": {\"status\": \"%s\", \"time_s\": %.3f, \"iterations\": %d, "
                  "\"objective\": %.12g, \"tolerance\": %.1e",
                  cvx.status.c_str(), cvx.time_s, cvx.iterations, cvx.objective, cvx.tolerance);
      if (!steps.empty() && steps.front().info.solve_time_s > 0 && cvx.error.empty()) {
        const Info& in = steps.front().info;
        std::printf(", \"ratio_to_coneflow\": %.2f, \"relative_objective_difference\": %.2e",
                    cvx.time_s / (in.setup_time_s + in.solve_time_s),
                    std::abs(cvx.objective - in.primal_objective) /
                        std::max(1.0, std::abs(in.primal_objective)));
      }
      if (!cvx.error.empty()) std::printf(", \"error\": \"see stderr\"");
      std::printf("}");
    }
    std::printf("}\n");
  } else {
    std::printf("\n== %ld elements (target %ld, box %d x %d x %d cells), %d dofs, %d equilibrium "
                "rows, %d variables, %d cone rows; %s, initial %s (max utilisation %.3f); "
                "threads %d, load %.2f -> %.2f; build %.2f s\n",
                elements, target, cells.nx, cells.ny, cells.nz, dofs, rows, problem.variables(),
                problem.rows() - rows, Material::name, opt.initial.c_str(), max_util, threads(),
                load0, load1, build_s);
    if (!factors.empty()) {
      std::printf("  (a) S: %d rows, %.0f nonzeros (lower), assembled in %.3f s; %.3g flops per "
                  "factorisation (CHOLMOD's count)\n",
                  s_rows, s_nnz, assemble_s, factors.front().flops);
      std::printf("      %-11s %10s %10s %9s %12s %9s %9s\n", "backend", "symbolic_s", "factor_s",
                  "solve_s", "nnz(L)", "/cholmod", "residual");
      for (const FactorResult& f : factors) {
        if (!f.run) {
          std::printf("      %-11s skipped: %s\n", f.name.c_str(), f.skipped.c_str());
          continue;
        }
        std::printf("      %-11s %10.3f %10.3f %9.4f %12.0f %9.2f %9.1e\n", f.name.c_str(),
                    f.symbolic_s, f.factor_s, f.solve_s, f.nnz_l,
                    base > 0 ? f.factor_s / base : 0.0, f.residual);
      }
    }
    for (const StepResult& s : steps) {
      const Info& in = s.info;
      const IterationSplit split = split_of(in);
      std::printf("  (b,c) step [%s]: %s, %d iterations, %d factorisations (S reached the backend "
                  "%d times, %d not positive definite), step %.2f s (setup %.2f) [paper: %s s]\n",
                  s.backend.c_str(), to_string(in.status).c_str(), in.iterations,
                  in.factorizations, s.s_factorizations, s.s_failures, in.setup_time_s + in.solve_time_s, in.setup_time_s,
                  paper_time(target));
      std::printf("        per iteration %.3f s: assemble %.3f + factor %.3f (per factorisation), "
                  "kkt solves %.3f (triangular %.3f, blocks %.3f; %.1f MB of blocks), other %.3f "
                  "(residuals %.3f)\n",
                  split.iteration, split.assemble, split.factor, split.kkt, split.triangular, split.blocks,
                  static_cast<double>(in.condensed_block_bytes) / 1e6, split.other, split.residuals);
      std::printf("        %d kkt solves, %d refinement sweeps, %d centrality correctors (%d kept); "
                  "iteration / factorisation %.2f\n",
                  in.kkt_solves, in.refinement_sweeps, in.corrector_solves, in.correctors_accepted,
                  split.ratio);
      std::printf("        bytes per iteration (counted): blocks %.2f GB at %.1f GB/s, triangular "
                  "%.2f GB at %.1f GB/s, residuals %.2f GB at %.1f GB/s; with these at the read "
                  "rate (%.1f GB/s) iteration / factorisation %.2f, from the factorisation and "
                  "these bytes alone %.2f\n",
                  split.block_gb, IterationSplit::rate(split.block_gb, split.blocks), split.triangular_gb,
                  IterationSplit::rate(split.triangular_gb, split.triangular), split.residual_gb,
                  IterationSplit::rate(split.residual_gb, split.residuals), g_read_rate_gbs,
                  split.ratio_at_read_rate, split.ratio_bytes_only);
      std::printf("        %s\n", in.brief_report().c_str());
      std::printf("        digest: objective %.17g, |x| %.17g, |z| %.17g\n", in.primal_objective,
                  s.x_norm, s.z_norm);
    }
    if (cvx.run && !cvx.error.empty()) {
      std::printf("  (d) cvxopt: failed (%s)\n", cvx.error.c_str());
    } else if (cvx.run) {
      std::printf("  (d) cvxopt: %s, %d iterations, %.2f s (tolerance %.0e), objective %.10g",
                  cvx.status.c_str(), cvx.iterations, cvx.time_s, cvx.tolerance, cvx.objective);
      if (!steps.empty() && cvx.error.empty()) {
        const Info& in = steps.front().info;
        std::printf("; cvxopt / coneflow = %.1f, objective difference %.1e (relative)",
                    cvx.time_s / (in.setup_time_s + in.solve_time_s),
                    std::abs(cvx.objective - in.primal_objective) /
                        std::max(1.0, std::abs(in.primal_objective)));
      }
      std::printf("\n");
    }
  }
  if (!cvx.error.empty()) std::fprintf(stderr, "cvxopt failed at %ld elements: %s\n", elements,
                                       cvx.error.c_str());
  for (const StepResult& s : steps)
    if (!solved(s.info.status))
      std::fprintf(stderr, "step NOT solved at %ld elements [%s, %s]: %s\n", elements,
                   s.backend.c_str(), Material::name, s.info.brief_report().c_str());
  std::fflush(stdout);
}

// The rate at which this machine reads memory now (GB/s), over the bench's threads: the baseline
// for the block passes', triangular solves' and residual passes' bytes per second
// (docs/performance.md). A 256 MB buffer, each thread summing its own contiguous part into 16
// independent accumulators (no dependency chain holds the loads back; the compiler vectorises
// it), the best of three reads.
double read_rate_gbs() {
  const std::size_t n = std::size_t{32} << 20;  // doubles, a multiple of 16 per thread
  std::vector<double> buffer(n, 1.0);
  double best = 0, checksum = 0;
  for (int rep = 0; rep < 3; ++rep) {
    Timer timer;
    double total = 0;
#pragma omp parallel reduction(+ : total)
    {
      std::size_t id = 0, count = 1;
#ifdef _OPENMP
      id = static_cast<std::size_t>(omp_get_thread_num());
      count = static_cast<std::size_t>(omp_get_num_threads());
#endif
      const std::size_t begin = n / 16 * id / count * 16, end = n / 16 * (id + 1) / count * 16;
      double acc[16] = {};
      for (std::size_t i = begin; i < end; i += 16)
        for (int k = 0; k < 16; ++k) acc[k] += buffer[i + static_cast<std::size_t>(k)];
      for (double a : acc) total += a;
    }
    best = std::max(best, 8.0 * static_cast<double>(n) / 1e9 / timer.seconds());
    checksum += total;
  }
  if (checksum != 3.0 * static_cast<double>(n)) std::fprintf(stderr, "read_rate_gbs: bad sum\n");
  return best;
}

template <class Material>
void run_all(const Material& material, const Options& opt) {
  g_read_rate_gbs = read_rate_gbs();
  if (!opt.json)
    std::printf("memory read rate: %.1f GB/s on %d threads (256 MB, best of 3)\n",
                g_read_rate_gbs, threads());
  std::vector<long> sizes = opt.sizes;
  for (long c : opt.cvxopt_sizes)
    if (!opt.skip_cvxopt && std::find(sizes.begin(), sizes.end(), c) == sizes.end())
      sizes.push_back(c);
  std::sort(sizes.begin(), sizes.end());
  for (long target : sizes) {
    if (column_cells(target).elements() > opt.max_elements) continue;
    const bool cvxopt_only =
        std::find(opt.sizes.begin(), opt.sizes.end(), target) == opt.sizes.end();
    run_size(target, material, opt, cvxopt_only);
  }
}

}  // namespace

int main(int argc, char** argv) {
  const char* const usage =
      "usage: step [--sizes N,N,...] [--max-elements N] [--backend NAME[,NAME]]\n"
      "            [--material dp|mc|elastic] [--initial k0|zero] [--skip-cvxopt]\n"
      "            [--cvxopt-sizes N,N] [--cvxopt-timeout S] [--skip-step] [--skip-factor]\n"
      "            [--refine-tol X] [--refine-fraction X] [--static-reg X]\n"
      "            [--correctors N] [--step-increase X] [--step-fraction X]\n"
      "            [--step-max-elements N] [--simplicial-max-dofs N] [--json] [--verbose]";
  Options opt = examples::parse_or_exit(usage, [&] {
    Options parsed;
    examples::CommandLine args(argc, argv, usage);
    while (args.next()) {
      if (args.is("--json")) parsed.json = true;
      else if (args.is("--verbose")) parsed.verbose = true;
      else if (args.is("--skip-cvxopt")) parsed.skip_cvxopt = true;
      else if (args.is("--skip-step")) parsed.skip_step = true;
      else if (args.is("--skip-factor")) parsed.skip_factor = true;
      else if (args.is("--refine-tol")) g_refine_tol = args.number(0);
      else if (args.is("--static-reg")) g_static_reg = args.number(0);
      else if (args.is("--correctors")) g_correctors = args.integer(0);
      else if (args.is("--step-increase")) g_step_increase = args.number(0, 1);
      else if (args.is("--step-fraction")) g_step_fraction = args.number(0, 1);
      else if (args.is("--refine-fraction")) g_refine_fraction = args.number(0, 1);
      else if (args.is("--sizes")) {
        const std::vector<int> v = args.integer_list(6);
        parsed.sizes.assign(v.begin(), v.end());
      }
      else if (args.is("--cvxopt-sizes")) {
        const std::vector<int> v = args.integer_list(6);
        parsed.cvxopt_sizes.assign(v.begin(), v.end());
      }
      else if (args.is("--cvxopt-timeout")) parsed.cvxopt_timeout_s = args.integer(1);
      else if (args.is("--max-elements")) parsed.max_elements = args.integer(0);
      else if (args.is("--step-max-elements")) parsed.step_max_elements = args.integer(0);
      else if (args.is("--simplicial-max-dofs")) parsed.simplicial_max_dofs = args.integer(0);
      else if (args.is("--backend")) parsed.backends = args.name_list();
      else if (args.is("--material")) parsed.material = args.value();
      else if (args.is("--initial")) parsed.initial = args.value();
      else args.unknown();
    }
    if (parsed.initial != "k0" && parsed.initial != "zero")
      detail::throw_invalid("--initial", parsed.initial, "k0 or zero");
    if (parsed.material != "dp" && parsed.material != "mc" && parsed.material != "elastic")
      detail::throw_invalid("--material", parsed.material, "dp, mc or elastic");
    return parsed;
  });
#ifdef CONEFLOW_HAVE_MUMPS
  std::optional<backend::MumpsSession> mpi;
  if (std::find(opt.backends.begin(), opt.backends.end(), "mumps") != opt.backends.end()) {
    mpi.emplace(argc, argv);
    if (!mpi->is_root()) return mpi->serve();
  }
#endif
  try {
    if (opt.material == "dp") {
      run_all(DruckerPrager<>(kYoung, kPoisson, kCohesion, kFriction, kDilation), opt);
    } else if (opt.material == "mc") {
      run_all(MohrCoulomb(kYoung, kPoisson, kCohesion, kFriction, kDilation), opt);
    } else if (opt.material == "elastic") {
      run_all(Elastic(kYoung, kPoisson), opt);
    } else {
      detail::throw_invalid("--material", opt.material, "dp, mc or elastic");
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "step: %s\n", e.what());
    return 1;
  }
  return 0;
}
