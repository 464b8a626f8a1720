// cantilever: the paper's two large-deformation beam benchmarks (Wang et al. 2022, section 5.1),
// solved as a sequence of static Hellinger-Reissner steps on the updated geometry.
//
//   cantilever --case point-load|moment [--elements N] [--steps K] [--json FILE] [--vtu DIR]
//              [--no-objective-update] [--verbose]
//
// point-load: L = 10 m, b = 0.2 m (y), h = 1 m (z), E = 1 GPa, nu = 0, clamped at x = 0; a dead
//   shear traction on the end face, total force F up to 600 kN (the paper's P = 3000 kPa on a
//   0.2 m^2 section; F L^2 / EI = 3.6), ramped in K equal static steps. At the paper's load levels
//   (P = 100, 500, ..., 3000 kPa) it reports the mean end-face displacement against the exact
//   elastica, which the program computes itself by shooting (RK4 + bisection).
// moment: L = 20 m, E = 5 GPa, otherwise the same; a follower end couple (FollowerCouple: a
//   normal traction linear about the current face's area centroid, resultant M and no force)
//   ramped to M = 2 pi EI / L, which
//   bends the beam into a closed circle of radius L / (2 pi). Reports the gap between the loaded
//   end's centroid and the clamp's centroid over L, and the error of the fitted axis radius
//   (--load-fraction F stops at F times that moment; the radius is then EI / (F M)).
//
// Both cases constrain u_y everywhere (planar, see keep_planar) and pose stresses in MPa.
//
// --elements N is the target number of tetrahedra (the mesh is nx x 1 x nz Kuhn cells, nz even,
// cells about twice as long as high); --steps K the number of load steps; --no-objective-update
// carries the stresses unrotated (the paper's scheme) instead of the Hughes-Winget rotation;
// --vtu DIR writes a VTU series (cantilever_<case>.pvd). Without --json it prints a table; with
// it, the JSON summary goes to FILE. Exit code 0 on success, 1 if a step fails, 2 on bad usage.
//
// Try: cantilever --case point-load --elements 480 --steps 60

#include <cmath>
#include <cstdlib>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include "coneflow/core/timer.hpp"
#include "coneflow/fem/incremental_solver.hpp"
#include "coneflow/io/atomic_file.hpp"
#include "coneflow/io/pvd_writer.hpp"
#include "coneflow/io/write_solid.hpp"
#include "coneflow/material/elastic.hpp"
#include "coneflow/mesh/box.hpp"
#include "support/cli.hpp"
#include "support/json_object.hpp"

namespace {

using namespace coneflow;
using Body = IncrementalSolver<P2P1, Elastic>;

/// Stresses are posed in MPa and forces in MN (lengths in m). The results are ratios, so the unit
/// only matters to the solver: see the note in docs/examples/cantilever.md.
constexpr double unit = 1e6;

const char* const usage =
    "usage: cantilever --case point-load|moment [--elements N] [--steps K] [--json FILE]\n"
    "                  [--vtu DIR] [--no-objective-update] [--load-fraction F] [--trace]\n"
    "                  [--geometry start|midpoint] [--passes P] [--cells NX NZ] [--verbose]\n"
    "                  [--element-map straight|curved] [--anderson M] [--corrector-tolerance T]";

struct Options {
  std::string which;
  int elements = 480;
  int steps = 0;  // 0: the case's default
  std::string json, vtu;
  bool objective_update = true;
  bool verbose = false, trace = false;
  double load_fraction = 1;  // scales the final load (moderate-rotation runs)
  StepGeometry geometry = StepGeometry::Midpoint;
  int passes = 20;  // midpoint corrector passes (at most; they stop at the tolerance)
  ElementMap element_map = ElementMap::Curved;
  int nx = 0, nz = 0;  // --cells NX NZ: explicit mesh (overrides --elements)
  double corrector_tolerance = 1e-4;  // StepSettings::corrector_tolerance
  int corrector_acceleration = 3;     // StepSettings::corrector_acceleration
};

Options parse(int argc, char** argv) {
  Options o;
  examples::CommandLine args(argc, argv, usage);
  while (args.next()) {
    if (args.is("--case")) o.which = args.value();
    else if (args.is("--elements")) o.elements = args.integer(12);
    else if (args.is("--steps")) o.steps = args.integer(1);
    else if (args.is("--json")) o.json = args.value();
    else if (args.is("--vtu")) o.vtu = args.value();
    else if (args.is("--no-objective-update")) o.objective_update = false;
    else if (args.is("--passes")) o.passes = args.integer(1);
    else if (args.is("--cells")) {
      o.nx = args.integer(1);
      o.nz = args.integer(2, std::numeric_limits<int>::max(), "--cells (nz)");
    }
    else if (args.is("--geometry"))
      o.geometry = args.choice({"start", "midpoint"}) == 0 ? StepGeometry::Start
                                                           : StepGeometry::Midpoint;
    else if (args.is("--element-map"))
      o.element_map = args.choice({"straight", "curved"}) == 0 ? ElementMap::Straight
                                                               : ElementMap::Curved;
    else if (args.is("--verbose")) o.verbose = true;
    else if (args.is("--anderson")) o.corrector_acceleration = args.integer(0, 10);
    else if (args.is("--corrector-tolerance")) o.corrector_tolerance = args.number(0, 0.5);
    else if (args.is("--trace")) o.trace = true;
    else if (args.is("--load-fraction")) {
      o.load_fraction = args.number(0, 1);
      if (!(o.load_fraction > 0))
        detail::throw_invalid("--load-fraction", o.load_fraction, "a number in (0, 1]");
    }
    else args.unknown();
  }
  if (o.which != "point-load" && o.which != "moment")
    detail::throw_invalid("--case", o.which.empty() ? "(missing)" : o.which, "point-load or moment");
  if (o.steps == 0) o.steps = o.which == "point-load" ? 60 : 120;
  return o;
}

/// Cells of the nx x 1 x nz mesh closest to `target` tetrahedra with nz even (so the neutral
/// axis z = h/2 is a node plane) and cells about twice as long as high (bending is then
/// resolved equally well along and across the beam; P2 represents the linear bending strain
/// exactly across the height).
std::pair<int, int> mesh_cells(int target, double length, double height) {
  int best_nx = 1, best_nz = 2;
  double best = 1e300;
  for (int nz = 2; nz <= 16; nz += 2) {
    const int nx = std::max(1, static_cast<int>(std::lround(target / (6.0 * nz))));
    const double aspect = (length / nx) / (height / nz);
    const double score = std::abs(std::log(aspect / 2)) + 0.5 * std::abs(std::log(6.0 * nx * nz / target));
    if (score < best) best = score, best_nx = nx, best_nz = nz;
  }
  return {best_nx, best_nz};
}

/// The exact elastica of a cantilever under a dead tip load normal to the undeformed axis:
/// theta'' = -alpha cos(theta) in s in [0, 1], theta(0) = 0, theta'(1) = 0, alpha = F L^2 / EI.
/// Shoots on theta'(0) in [0, alpha] by bisection (the end moment theta'(1) grows monotonically
/// with it), integrating with RK4 on 2000 steps (error ~1e-13). Returns (uz/L, ux/L) of the tip.
std::pair<double, double> elastica(double alpha) {
  if (alpha <= 0) return {0, 0};
  struct Y {
    double th, k, x, z;
  };
  auto rhs = [alpha](const Y& y) { return Y{y.k, -alpha * std::cos(y.th), std::cos(y.th), std::sin(y.th)}; };
  auto shoot = [&](double k0) {
    const int n = 2000;
    const double h = 1.0 / n;
    Y y{0, k0, 0, 0};
    auto axpy = [](const Y& a, double s, const Y& b) {
      return Y{a.th + s * b.th, a.k + s * b.k, a.x + s * b.x, a.z + s * b.z};
    };
    for (int i = 0; i < n; ++i) {
      const Y k1 = rhs(y), k2 = rhs(axpy(y, h / 2, k1)), k3 = rhs(axpy(y, h / 2, k2)),
              k4 = rhs(axpy(y, h, k3));
      y.th += h / 6 * (k1.th + 2 * k2.th + 2 * k3.th + k4.th);
      y.k += h / 6 * (k1.k + 2 * k2.k + 2 * k3.k + k4.k);
      y.x += h / 6 * (k1.x + 2 * k2.x + 2 * k3.x + k4.x);
      y.z += h / 6 * (k1.z + 2 * k2.z + 2 * k3.z + k4.z);
    }
    return y;
  };
  double lo = 0, hi = alpha;
  for (int it = 0; it < 60; ++it) {
    const double mid = 0.5 * (lo + hi);
    (shoot(mid).k < 0 ? lo : hi) = mid;
  }
  const Y tip = shoot(0.5 * (lo + hi));
  return {tip.z, 1 - tip.x};
}

/// Nodes whose initial coordinate `axis` equals `value`.
std::vector<Index> nodes_on(const Eigen::MatrixX3d& x0, int axis, double value, double tol) {
  std::vector<Index> out;
  for (Index a = 0; a < x0.rows(); ++a)
    if (std::abs(x0(a, axis) - value) <= tol) out.push_back(a);
  return out;
}

Eigen::Vector3d mean_position(const FeSpace<P2P1>& space, const std::vector<Index>& nodes) {
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (Index a : nodes) c += space.nodes.row(a).transpose();
  return c / static_cast<double>(nodes.size());
}

/// Writes VTU files of selected steps and their PVD series (time = load factor).
class Output {
 public:
  Output(const std::string& dir, const std::string& name) : dir_(dir), name_(name) {
    if (dir_.empty()) return;
    std::filesystem::create_directories(dir_);
    pvd_ = std::make_unique<PvdWriter>(dir_ + "/" + name_ + ".pvd", false);
  }
  void write(const Body& body, int step, double load_factor) {
    if (!pvd_) return;
    const std::string file = detail::concat(name_, "_", step, ".vtu");
    write_solid(dir_ + "/" + file, body);
    pvd_->add(load_factor, file);
  }

 private:
  std::string dir_, name_;
  std::unique_ptr<PvdWriter> pvd_;
};

struct Run {
  int tetrahedra = 0, nx = 0, nz = 0, steps = 0, ipm_iterations = 0, corrector_passes = 0;
  double worst_corrector_change = 0;  // the largest last-pass change of du over the steps
  double wall_time_s = 0, ipm_time_s = 0;
  examples::JsonObject json;  // case-specific JSON members
};

/// Fixes u_y at every node: the benchmarks are planar (the elastica and the circle), while the
/// real 0.2 m x 1 m section would buckle sideways (lateral-torsional buckling of the tip-loaded
/// cantilever at P_cr = 4.01 sqrt(E I_y G J) / L^2 ~ 35 kN, 6% of the 600 kN load; under the end
/// moment at M_cr = pi sqrt(E I_y G J) / L ~ 0.7 MN m, 3% of 2 pi EI / L). With nu = 0 the
/// constraint changes nothing in the plane: no in-plane strain makes a stress sigma_yy.
void keep_planar(Body& body) {
  fix_nodes(body.dirichlet(), body.space(), [](const Eigen::Vector3d&) { return true; },
            {false, true, false});
}

Settings ipm_settings(const Options& o) {
  Settings s;
  s.verbose = o.verbose;
  return s;
}

/// Advances one step; throws Error with the solver's report if it fails.
void advance(Body& body, const StepSettings& step, double load_factor, const Settings& ipm, Run& run,
             int k, bool trace) {
  const StepReport r = body.step(step, load_factor, ipm);
  if (trace) std::printf("step %d, load factor %.4f: %s\n", k, load_factor, r.info.brief_report().c_str());
  if (!r.advanced)
    throw Error(detail::concat("load step ", k, " (load factor ", load_factor,
                               ") failed: ", r.info.brief_report()));
  run.ipm_iterations += r.info.iterations;
  run.corrector_passes += r.corrector_passes;
  run.worst_corrector_change = std::max(run.worst_corrector_change, r.corrector_change);
  run.ipm_time_s += r.info.solve_time_s;
}

Run point_load(const Options& o) {
  const double L = 10, b = 0.2, h = 1, E = 1e9 / unit, force = 3000e3 / unit * b * h;  // 600 kN
  const double I = b * h * h * h / 12, EI = E * I;
  Run run;
  std::tie(run.nx, run.nz) = o.nx ? std::make_pair(o.nx, o.nz) : mesh_cells(o.elements, L, h);
  run.steps = o.steps;
  Body body(make_fe_space<P2P1>(box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(L, b, h),
                                         run.nx, 1, run.nz)),
            Elastic(E, 0.0));
  run.tetrahedra = body.space().num_elements();
  body.space().element_map = o.element_map;
  body.set_objective_stress_update(o.objective_update);
  add_clamp(body.dirichlet(), body.space(), 0, 0.0);
  keep_planar(body);
  SurfaceLoad tip;
  tip.tag = kBoxXMax;
  tip.traction = [&](const Eigen::Vector3d&, const Eigen::Vector3d&) {
    return Eigen::Vector3d(0, 0, -force / (b * h));  // dead, downward
  };
  body.add_surface_load(tip);
  const Eigen::MatrixX3d x0 = body.space().nodes;
  const std::vector<Index> end = nodes_on(x0, 0, L, 1e-9 * L);

  StepSettings step;
  step.inertia = false;
  step.geometry = o.geometry;
  step.corrector_passes = o.passes;
  step.corrector_tolerance = o.corrector_tolerance;
  step.corrector_acceleration = o.corrector_acceleration;
  const Settings ipm = ipm_settings(o);
  Output out(o.vtu, "cantilever_point-load");
  // Mean end-face displacement after every step (index 0: unloaded).
  std::vector<double> lambda{0}, uz{0}, ux{0};
  for (int k = 1; k <= run.steps; ++k) {
    const double lf = static_cast<double>(k) / run.steps;
    advance(body, step, lf, ipm, run, k, o.trace);
    Eigen::Vector3d u = Eigen::Vector3d::Zero();
    for (Index a : end) u += body.displacement().segment<3>(3 * a);
    u /= static_cast<double>(end.size());
    lambda.push_back(lf);
    uz.push_back(-u[2] / L);
    ux.push_back(-u[0] / L);
    if (k % std::max(1, run.steps / 20) == 0 || k == run.steps) out.write(body, k, lf);
  }

  // The paper's load levels P [kPa]; the tip values are interpolated linearly in the load factor
  // between steps (exact when K is a multiple of 30).
  const double levels[] = {100, 500, 1000, 1500, 2000, 2500, 3000};
  std::vector<examples::JsonObject> rows;  // one per load step
  if (o.json.empty())
    std::printf("%8s %10s %12s %12s %9s %12s %12s %9s\n", "P [kPa]", "FL^2/EI", "uz/L", "elastica",
                "err", "ux/L", "elastica", "err");
  double worst = 0;
  for (double p : levels) {
    const double lf = p / 3000;
    std::size_t j = 1;
    while (j + 1 < lambda.size() && lambda[j] < lf - 1e-12) ++j;
    const double t = (lf - lambda[j - 1]) / (lambda[j] - lambda[j - 1]);
    const double z = uz[j - 1] + t * (uz[j] - uz[j - 1]);
    const double x = ux[j - 1] + t * (ux[j] - ux[j - 1]);
    const double alpha = lf * force * L * L / EI;
    const auto [ez, ex] = elastica(alpha);
    worst = std::max(worst, std::abs(z / ez - 1));
    if (o.json.empty())
      std::printf("%8.0f %10.4f %12.6f %12.6f %8.2f%% %12.6f %12.6f %8.2f%%\n", p, alpha, z, ez,
                  100 * (z / ez - 1), x, ex, 100 * (x / ex - 1));
    examples::JsonObject row;
    row.add("load_parameter", alpha).add("tip_uz_over_L", z).add("tip_ux_over_L", x);
    row.add("elastica_uz_over_L", ez).add("elastica_ux_over_L", ex);
    rows.push_back(row);
  }
  run.json.add("load_steps", rows).add("max_uz_relative_error", worst);
  if (o.json.empty()) std::printf("largest |uz/L error| %.2f%%\n", 100 * worst);
  return run;
}

/// Algebraic (Kasa) least-squares circle through points (u, v): minimises the sum of
/// (u^2 + v^2 + D u + E v + F)^2; returns the radius.
double fit_radius(const std::vector<Eigen::Vector2d>& p) {
  Eigen::MatrixXd A(static_cast<Index>(p.size()), 3);
  Eigen::VectorXd rhs(static_cast<Index>(p.size()));
  for (std::size_t i = 0; i < p.size(); ++i) {
    A.row(static_cast<Index>(i)) << p[i].x(), p[i].y(), 1;
    rhs[static_cast<Index>(i)] = -p[i].squaredNorm();
  }
  const Eigen::Vector3d c = A.colPivHouseholderQr().solve(rhs);
  return std::sqrt(0.25 * (c[0] * c[0] + c[1] * c[1]) - c[2]);
}


Run end_moment(const Options& o) {
  const double L = 20, b = 0.2, h = 1, E = 5e9 / unit;
  const double I = b * h * h * h / 12, EI = E * I, moment = 2 * M_PI * EI / L * o.load_fraction;
  Run run;
  std::tie(run.nx, run.nz) = o.nx ? std::make_pair(o.nx, o.nz) : mesh_cells(o.elements, L, h);
  run.steps = o.steps;
  Body body(make_fe_space<P2P1>(box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(L, b, h),
                                         run.nx, 1, run.nz)),
            Elastic(E, 0.0));
  run.tetrahedra = body.space().num_elements();
  body.space().element_map = o.element_map;
  body.set_objective_stress_update(o.objective_update);
  add_clamp(body.dirichlet(), body.space(), 0, 0.0);
  keep_planar(body);
  const Eigen::MatrixX3d x0 = body.space().nodes;
  const double tol = 1e-9 * L;
  const std::vector<Index> end = nodes_on(x0, 0, L, tol), clamp = nodes_on(x0, 0, 0, tol);
  std::vector<Index> axis;
  for (Index a = 0; a < x0.rows(); ++a)
    if (std::abs(x0(a, 1) - b / 2) <= tol && std::abs(x0(a, 2) - h / 2) <= tol) axis.push_back(a);
  if (axis.size() < 3) throw Error("moment case: fewer than 3 nodes on the neutral axis");

  // The couple on the current end face (fem/loads.hpp): a normal traction linear about the
  // face's area centroid, whose resultant is M about -y (top fibres compressed: the beam curls
  // up, +z) and no force, rebuilt on every configuration the load is integrated on.
  FollowerCouple couple;
  couple.tag = kBoxXMax;
  couple.moment = Eigen::Vector3d(0, -moment, 0);
  body.add_follower_couple(couple);

  StepSettings step;
  step.inertia = false;
  step.geometry = o.geometry;
  step.corrector_passes = o.passes;
  step.corrector_tolerance = o.corrector_tolerance;
  step.corrector_acceleration = o.corrector_acceleration;
  const Settings ipm = ipm_settings(o);
  Output out(o.vtu, "cantilever_moment");
  for (int k = 1; k <= run.steps; ++k) {
    const double lf = static_cast<double>(k) / run.steps;
    advance(body, step, lf, ipm, run, k, o.trace);
    if (o.trace) {
      const Eigen::Vector3d c = mean_position(body.space(), end);
      const double th = lf * moment * L / EI;
      std::printf("   end centroid (%.4f, %.4f, %.4f) arc (%.4f, %.4f)\n", c[0] / L, c[1],
                  (c[2] - h / 2) / L, std::sin(th) / th, (1 - std::cos(th)) / th);
    }
    if (k % std::max(1, run.steps / 20) == 0 || k == run.steps) out.write(body, k, lf);
  }
  const double gap = (mean_position(body.space(), end) - mean_position(body.space(), clamp)).norm() / L;
  std::vector<Eigen::Vector2d> pts;
  for (Index a : axis) pts.emplace_back(body.space().nodes(a, 0), body.space().nodes(a, 2));
  const double radius = fit_radius(pts), exact = EI / moment;
  const double radius_error = radius / exact - 1;
  if (o.json.empty()) {
    std::printf("end moment M = %g x 2 pi EI / L = %.6g MN m, %d follower steps\n", o.load_fraction,
                moment, run.steps);
    const double th = moment * L / EI;  // exact chord of the arc: 2 R sin(theta/2)
    std::printf("tip gap / L       %.4f%%   (exact arc: %.4f%%)\n", 100 * gap,
                100 * std::abs(2 * std::sin(th / 2) / th));
    std::printf("fitted radius     %.5f m  (exact EI/M = %.5f m, error %+.3f%%)\n", radius,
                exact, 100 * radius_error);
  }
  run.json.add("tip_gap_over_L", gap).add("load_fraction", o.load_fraction);
  run.json.add("radius_error", radius_error);
  return run;
}

}  // namespace

int main(int argc, char** argv) {
  const Options o = examples::parse_or_exit(usage, [&] { return parse(argc, argv); });
  try {
    Timer timer;
    Run run = o.which == "point-load" ? point_load(o) : end_moment(o);
    run.wall_time_s = timer.seconds();
    if (o.json.empty()) {
      std::printf("%s: %d tetrahedra (%d x 1 x %d cells), %d steps, %d IPM iterations, %.2f s "
                  "(IPM %.2f s), objective stress update %s, geometry %s (%d corrector passes "
                  "in all, at most %d per step, largest last change %.2e), %s elements\n",
                  o.which.c_str(), run.tetrahedra, run.nx, run.nz, run.steps, run.ipm_iterations,
                  run.wall_time_s, run.ipm_time_s, o.objective_update ? "on" : "off",
                  o.geometry == StepGeometry::Midpoint ? "midpoint" : "start",
                  run.corrector_passes, o.geometry == StepGeometry::Midpoint ? o.passes : 0,
                  run.worst_corrector_change,
                  o.element_map == ElementMap::Curved ? "curved" : "straight");
    } else {
      examples::JsonObject j;
      j.add("case", o.which).append(run.json).add("elements", run.tetrahedra);
      j.raw("cells", detail::concat("[", run.nx, ", 1, ", run.nz, "]")).add("steps", run.steps);
      j.add("objective_update", o.objective_update);
      j.add("geometry", o.geometry == StepGeometry::Midpoint ? "midpoint" : "start");
      j.add("max_corrector_passes", o.geometry == StepGeometry::Midpoint ? o.passes : 0);
      j.add("corrector_passes", run.corrector_passes);
      j.add("corrector_tolerance", o.corrector_tolerance);
      j.add("worst_corrector_change", run.worst_corrector_change);
      j.add("element_map", o.element_map == ElementMap::Curved ? "curved" : "straight");
      j.add("ipm_iterations", run.ipm_iterations).add("ipm_time_s", run.ipm_time_s);
      j.add("wall_time_s", run.wall_time_s);
      const std::string text = j.str();
      write_file_atomically(o.json, [&](std::ostream& s) { s << text; });
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
}
