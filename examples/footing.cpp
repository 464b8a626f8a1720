// footing: lower-bound limit analysis of a strip footing of width B = 1 m on a cohesive-frictional
// half-space in plane strain (Prandtl's problem; for a weightless undrained soil N_c = 2 + pi).
//
//   footing --criterion von-mises|tresca|mohr-coulomb|drucker-prager-FIT --phi DEG --cohesion PA
//           [--weight N_PER_M3] [--rough|--smooth] [--elements N] [--json FILE] [--verbose]
//
// FIT is extension, compression, inscribed or plane-strain (material/drucker_prager_fit.hpp).
// von Mises is sqrt(J2) <= c, Tresca s_u = c; both ignore --phi (it must be 0 or absent).
//
// Model: half the footing by symmetry, x in [0, 5B] (symmetry roller at x = 0, roller at x = 5B),
// z in [-3B, 0] (bottom clamped), one element layer 0.1B thick in y with v_y = 0 at every node
// (plane strain). The footing is a uniform pressure c (the reference load) on the top strip
// 0 <= x <= B/2; the multiplier is therefore q_limit / c. --smooth (default) leaves the top nodes
// free in x (zero shear traction under the footing); --rough fixes their x velocity (the footing
// supplies any shear traction). --weight gamma adds the body force (0, 0, -gamma) as the dead load.
// The mesh is nx x 1 x nz Kuhn cells graded (power 2) towards the footing edge x = B/2 and the top
// surface, so the cells at the edge singularity are ~16-25 times smaller than the coarsest ones.
// --elements N is the target number of tetrahedra (the mesh closest to it is used).
//
// Without --json it prints a summary; with it the JSON (N_c, multiplier, iterations, wall time,
// elements, the solver status and residuals) goes to FILE. Exit code 0 on success, 1 if the limit
// analysis fails (status not Solved / AlmostSolved) or on an error, 2 on bad usage.
//
// Try: footing --criterion von-mises --cohesion 10e3 --elements 3000

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>

#include "coneflow/analysis/limit_analysis.hpp"
#include "coneflow/core/timer.hpp"
#include "coneflow/fem/dirichlet.hpp"
#include "coneflow/fem/loads.hpp"
#include "coneflow/io/atomic_file.hpp"
#include "coneflow/material/drucker_prager.hpp"
#include "coneflow/material/mohr_coulomb.hpp"
#include "coneflow/material/tresca.hpp"
#include "coneflow/material/von_mises.hpp"
#include "coneflow/mesh/box.hpp"
#include "support/cli.hpp"
#include "support/json_object.hpp"

namespace {

using namespace coneflow;

constexpr double kPi = 3.14159265358979323846;
constexpr double kWidth = 1.0;             // B [m]
constexpr double kHalf = 0.5 * kWidth;     // footing edge x = B/2
constexpr double kLength = 5.0 * kWidth;   // half-width of the model
constexpr double kDepth = 3.0 * kWidth;    // depth of the model
constexpr double kLayer = 0.1 * kWidth;    // thickness in y
constexpr double kGrading = 2.0;           // power of the grading maps
// Only the elastic constants' existence matters to the material classes: limit analysis is
// rigid-plastic (C = 0), so E and nu do not enter the result.
constexpr double kYoung = 1e7, kPoisson = 0.3;

const char* const usage =
    "usage: footing --criterion von-mises|tresca|mohr-coulomb|drucker-prager-FIT --phi DEG\n"
    "               --cohesion PA [--weight N_PER_M3] [--rough|--smooth] [--elements N]\n"
    "               [--json FILE] [--verbose]\n"
    "       FIT = extension | compression | inscribed | plane-strain";

struct Options {
  std::string criterion;
  double phi_deg = 0;
  double cohesion = -1;
  double weight = 0;
  bool rough = false;
  int elements = 1536;
  std::string json;
  bool verbose = false;
};

Options parse(int argc, char** argv) {
  Options o;
  examples::CommandLine args(argc, argv, usage);
  while (args.next()) {
    if (args.is("--criterion")) o.criterion = args.value();
    else if (args.is("--phi")) o.phi_deg = args.number(0);
    else if (args.is("--cohesion")) o.cohesion = args.number(0);
    else if (args.is("--weight")) o.weight = args.number(0);
    else if (args.is("--rough")) o.rough = true;
    else if (args.is("--smooth")) o.rough = false;
    else if (args.is("--elements")) o.elements = args.integer(48);
    else if (args.is("--json")) o.json = args.value();
    else if (args.is("--verbose")) o.verbose = true;
    else args.unknown();
  }
  const char* allowed =
      "von-mises, tresca, mohr-coulomb, drucker-prager-extension, drucker-prager-compression, "
      "drucker-prager-inscribed or drucker-prager-plane-strain";
  const std::string c = o.criterion;
  if (c != "von-mises" && c != "tresca" && c != "mohr-coulomb" &&
      c != "drucker-prager-extension" && c != "drucker-prager-compression" &&
      c != "drucker-prager-inscribed" && c != "drucker-prager-plane-strain")
    detail::throw_invalid("--criterion", c.empty() ? "(missing)" : c, allowed);
  if (!(o.cohesion > 0)) detail::throw_invalid("--cohesion", o.cohesion, "a cohesion > 0 [Pa]");
  if (o.phi_deg >= 60) detail::throw_invalid("--phi", o.phi_deg, "0 <= phi < 60 [deg]");
  if ((c == "von-mises" || c == "tresca") && o.phi_deg != 0)
    detail::throw_invalid("--phi", o.phi_deg, detail::concat("0 for ", c, " (no friction)"));
  return o;
}

/// Graded coordinate of node i of n on [0, 1]: t^p, dense towards 0.
double graded(Index i, Index n) {
  return std::pow(static_cast<double>(i) / static_cast<double>(n), kGrading);
}

/// Cells of the mesh: m under the half footing, 3m beside it (the power-2 maps then give equal
/// cells on both sides of the edge: B/2 / m^2 = 4.5 B / (3m)^2), 2m in depth (top cell 3B/(2m)^2,
/// about the edge cells' size).
struct Cells {
  Index under = 0, beside = 0, depth = 0;
  Index tetrahedra() const { return 6 * (under + beside) * depth; }
};

Cells mesh_cells(int target) {
  Index m = std::max<Index>(1, static_cast<Index>(std::lround(std::sqrt(target / 48.0))));
  return Cells{m, 3 * m, 2 * m};
}

/// The footing mesh: a box mesh of (under + beside) x 1 x depth cells whose vertex coordinates
/// are mapped (monotonically per axis, so the Kuhn tetrahedra stay positively oriented and the
/// box's boundary tags stay valid) to the graded slab [0, 5B] x [0, 0.1B] x [-3B, 0]. Vertex
/// column `under` lies exactly on the footing edge x = B/2.
TetraMesh footing_mesh(const Cells& c) {
  const Index nx = c.under + c.beside;
  TetraMesh mesh = box_mesh(Eigen::Vector3d::Zero(),
                            Eigen::Vector3d(static_cast<double>(nx), 1.0,
                                            static_cast<double>(c.depth)),
                            nx, 1, c.depth);
  for (Index v = 0; v < mesh.num_vertices(); ++v) {
    const Index i = static_cast<Index>(std::lround(mesh.vertices(v, 0)));
    const Index k = static_cast<Index>(std::lround(mesh.vertices(v, 2)));
    const double x = i <= c.under ? kHalf * (1 - graded(c.under - i, c.under))
                                  : kHalf + (kLength - kHalf) * graded(i - c.under, c.beside);
    mesh.vertices(v, 0) = i == c.under ? kHalf : x;
    mesh.vertices(v, 1) *= kLayer;
    mesh.vertices(v, 2) = -kDepth * graded(c.depth - k, c.depth);
  }
  return mesh;
}

struct Run {
  Info info;
  double multiplier = 0;
  Index tetrahedra = 0, nodes = 0, dofs = 0;
  Cells cells;
};

template <class Yield>
Run solve(const Options& o, const Yield& material) {
  Run run;
  run.cells = mesh_cells(o.elements);
  const FeSpace<P2P1> space = make_fe_space<P2P1>(footing_mesh(run.cells));
  run.tetrahedra = space.num_elements();
  run.nodes = space.num_nodes();
  run.dofs = space.num_dofs();
  const double tol = 1e-9;
  DirichletConditions bc(space.num_dofs());
  add_roller(bc, space, 0, 0.0);      // symmetry plane
  add_roller(bc, space, 0, kLength);  // far side
  add_clamp(bc, space, 2, -kDepth);   // bottom
  // Plane strain: v_y = 0 at every node (not only on the two y faces: the P2 mid-edge nodes
  // inside the layer would otherwise add an out-of-plane velocity).
  fix_nodes(bc, space, [](const Eigen::Vector3d&) { return true; }, {false, true, false});
  if (o.rough)
    fix_nodes(bc, space,
              [&](const Eigen::Vector3d& x) { return std::abs(x[2]) <= tol && x[0] <= kHalf + tol; },
              {true, false, false});
  SurfaceLoad footing;
  footing.tag = kBoxZMax;
  // No top face straddles x = B/2 (a vertex column lies on it), so the indicator is exact at the
  // quadrature points of every face.
  const double p = o.cohesion;
  footing.traction = [p, tol](const Eigen::Vector3d& x, const Eigen::Vector3d& n) -> Eigen::Vector3d {
    return x[0] <= kHalf + tol ? Eigen::Vector3d(-p * n) : Eigen::Vector3d::Zero();
  };
  const Vector reference = assemble_surface_load(space, footing);
  const Vector dead = o.weight > 0 ? assemble_body_force(space, Eigen::Vector3d(0, 0, -o.weight))
                                   : Vector(Vector::Zero(space.num_dofs()));
  Settings settings;
  settings.verbose = o.verbose;
  const auto result = limit_analysis<P2P1>(space, material, bc, dead, reference, settings);
  run.info = result.info;
  run.multiplier = result.multiplier;
  return run;
}

Run dispatch(const Options& o) {
  const double c = o.cohesion, phi = o.phi_deg * kPi / 180;
  const std::string& k = o.criterion;
  if (k == "von-mises") return solve(o, VonMises(kYoung, kPoisson, c));
  if (k == "tresca") return solve(o, Tresca(kYoung, kPoisson, c));
  if (k == "mohr-coulomb") return solve(o, MohrCoulomb(kYoung, kPoisson, c, phi));
  if (k == "drucker-prager-extension")
    return solve(o, DruckerPrager<DruckerPragerFit::Extension>(kYoung, kPoisson, c, phi));
  if (k == "drucker-prager-compression")
    return solve(o, DruckerPrager<DruckerPragerFit::Compression>(kYoung, kPoisson, c, phi));
  if (k == "drucker-prager-inscribed")
    return solve(o, DruckerPrager<DruckerPragerFit::Inscribed>(kYoung, kPoisson, c, phi));
  return solve(o, DruckerPrager<DruckerPragerFit::PlaneStrain>(kYoung, kPoisson, c, phi));
}

/// Prandtl's N_c for a weightless Mohr-Coulomb soil: (N_q - 1) cot phi, N_q = e^(pi tan phi)
/// tan^2(45 + phi/2); 2 + pi at phi = 0.
double prandtl_nc(double phi) {
  if (phi == 0) return 2 + kPi;
  const double nq = std::exp(kPi * std::tan(phi)) * std::pow(std::tan(kPi / 4 + phi / 2), 2);
  return (nq - 1) / std::tan(phi);
}

}  // namespace

int main(int argc, char** argv) {
  const Options o = examples::parse_or_exit(usage, [&] { return parse(argc, argv); });
  try {
    Timer timer;
    const Run run = dispatch(o);
    const double wall = timer.seconds();
    const bool ok = run.info.status == Status::Solved || run.info.status == Status::AlmostSolved;
    const double exact = prandtl_nc(o.phi_deg * kPi / 180);
    if (o.json.empty()) {
      std::printf("footing (%s, %s, phi = %g deg, c = %g Pa, gamma = %g N/m^3): %d tetrahedra "
                  "(%d+%d x 1 x %d cells), %d dofs\n",
                  o.criterion.c_str(), o.rough ? "rough" : "smooth", o.phi_deg, o.cohesion,
                  o.weight, run.tetrahedra, run.cells.under, run.cells.beside, run.cells.depth,
                  run.dofs);
      std::printf("  %s\n", run.info.brief_report().c_str());
      if (ok) {
        std::printf("  q_limit / c = %.6f  (Prandtl, weightless Mohr-Coulomb: %.6f; ratio %.5f)\n",
                    run.multiplier, exact, run.multiplier / exact);
        std::printf("  q_limit = %.6g Pa, wall time %.2f s\n", run.multiplier * o.cohesion, wall);
      }
    } else {
      // null (json_number of NaN) for the limit load of a run that did not converge.
      const double multiplier = ok ? run.multiplier : std::nan("");
      examples::JsonObject j;
      j.add("criterion", o.criterion).add("footing", o.rough ? "rough" : "smooth");
      j.add("phi_deg", o.phi_deg).add("cohesion_pa", o.cohesion).add("weight_n_per_m3", o.weight);
      j.add("status", to_string(run.info.status)).add("N_c", multiplier);
      j.add("multiplier", multiplier).add("limit_pressure_pa", multiplier * o.cohesion);
      j.add("prandtl_N_c", exact).add("iterations", run.info.iterations);
      j.add("primal_residual", run.info.primal_residual);
      j.add("dual_residual", run.info.dual_residual).add("gap", run.info.gap);
      j.add("solve_time_s", run.info.solve_time_s).add("wall_time_s", wall);
      j.add("elements", run.tetrahedra);
      j.raw("cells", detail::concat("[", run.cells.under + run.cells.beside, ", 1, ",
                                    run.cells.depth, "]"));
      j.add("dofs", run.dofs);
      const std::string text = j.str();
      write_file_atomically(o.json, [&](std::ostream& s) { s << text; });
    }
    if (!ok) {
      std::fprintf(stderr, "error: limit analysis did not converge: %s\n",
                   run.info.brief_report().c_str());
      return 1;
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
}
