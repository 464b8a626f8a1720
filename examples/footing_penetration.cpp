// footing_penetration: a rigid strip footing of width B = 1 m pushed into a weightless soil layer
// at constant speed by coneflow's PFEM (Simulation: the footing a moving BoxShape body, the soil
// remeshed as it flows), with the load-penetration curve and the limit analysis of the same mesh.
//
//   footing_penetration [--criterion tresca|von-mises|mohr-coulomb] [--roughness smooth|rough]
//                       [--depth M] [--layer M] [--cells-under M] [--cohesion PA] [--phi DEG] [--dt S]
//                       [--speed M_S] [--remesh keep|isotropic|automatic] [--remesh-every N]
//                       [--json FILE] [--quiet]
//
// Model: half the footing by symmetry, soil x in [0, 2.5B], z in [-1.5B, 0], one layer 0.1B
// (--layer) thick in y (plane strain: rollers on both y faces), rollers on x = 0 (symmetry) and
// x = 2.5B, no-slip base; cells of B / (2 M) (--cells-under M cells under the half footing,
// default 1: at 2 the particle-keeping remesh leaves a flat element that a step inverts), six
// P2P1 tetrahedra each. The footing is the box |x| <= B/2, z in [0, B/2] (infinite in y), at rest
// on the surface at t = 0 and moving down at --speed (default 0.1 m/s) until --depth (default
// 0.1 m); smooth: frictionless contact, rough: no-slip (nodes that reach it move with it).
// Remeshing: --remesh keep (default; the particles stay, see remesh_method()), every
// --remesh-every steps (default 1; 0: never).
// Material: E = 1000 c, nu = 0.3, density 100 kg/m^3 (the start's impact and the flow's inertia
// below 1% of c), c = 10 kPa, weightless. Tresca s_u = c; von Mises sqrt(J2) <= c; Mohr-Coulomb
// c, --phi (default 0).
//
// The limit analysis (analysis/limit_analysis.hpp) runs first on the initial mesh with a
// uniform pressure under the footing (smooth: no shear there; rough: the surface nodes under it
// fixed in x), so its q/c compares with the penetration's plateau on the same discretisation.
//
// JSON (--json FILE): load_displacement ([penetration_m, force_N] per step, the full footing's
// vertical force on the modelled layer), plateau_over_cB (the force at a penetration of
// 0.1 B over c B times the thickness; null if --depth stops short of 0.1 B), limit_analysis_over_cB,
// prandtl (2 + pi for phi = 0), elements, cell_m, layer_m, remesh, wall_time_s, stopped. Exit code 0 on success, 1 on a
// failed run or an error, 2 on bad usage.

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <exception>
#include <memory>
#include <string>
#include <vector>

#include "coneflow/analysis/limit_analysis.hpp"
#include "coneflow/core/timer.hpp"
#include "coneflow/fem/dirichlet.hpp"
#include "coneflow/fem/loads.hpp"
#include "coneflow/io/atomic_file.hpp"
#include "coneflow/io/json_writer.hpp"
#include "coneflow/material/mohr_coulomb.hpp"
#include "coneflow/material/tresca.hpp"
#include "coneflow/material/von_mises.hpp"
#include "coneflow/mesh/box.hpp"
#include "coneflow/mesh/box_shape.hpp"
#include "coneflow/pfem/simulation.hpp"
#include "support/cli.hpp"
#include "support/json_object.hpp"

namespace {

using namespace coneflow;
using coneflow::examples::CommandLine;
using coneflow::examples::JsonObject;

constexpr double kPi = 3.14159265358979323846;
constexpr double kB = 1.0;              // footing width [m]
constexpr double kHalf = 0.5 * kB;      // footing edge x = B/2
constexpr double kLength = 2.5 * kB;    // half-width of the model (Prandtl's mechanism: 1.5 B)
constexpr double kDepth = 1.5 * kB;     // depth of the model (the mechanism: 0.71 B)
constexpr double kPoisson = 0.3, kDensity = 100;

const char* const usage =
    "usage: footing_penetration [--criterion tresca|von-mises|mohr-coulomb]\n"
    "                           [--roughness smooth|rough] [--depth M] [--layer M] [--cells-under M]\n"
    "                           [--cohesion PA] [--phi DEG] [--dt S] [--speed M_S]\n"
    "                           [--remesh keep|isotropic|automatic] [--remesh-every N]\n"
    "                           [--json FILE] [--quiet]";

struct Options {
  std::string criterion = "tresca", roughness = "smooth", remesh = "keep", json;
  double depth = 0.1, layer = 0, cohesion = 1e4, phi_deg = 0, dt = 0.05, speed = 0.1;
  int cells_under = 1, remesh_every = 1;
  bool quiet = false;
};

Options parse(int argc, char** argv) {
  Options o;
  CommandLine args(argc, argv, usage);
  while (args.next()) {
    if (args.is("--criterion")) {
      static const char* const names[] = {"tresca", "von-mises", "mohr-coulomb"};
      o.criterion = names[args.choice({names[0], names[1], names[2]})];
    } else if (args.is("--roughness")) {
      o.roughness = args.choice({"smooth", "rough"}) == 0 ? "smooth" : "rough";
    } else if (args.is("--depth")) o.depth = args.number(1e-6, 0.5 * kB);
    else if (args.is("--layer")) o.layer = args.number(1e-3, kB);
    else if (args.is("--cells-under")) o.cells_under = args.integer(1, 16);
    else if (args.is("--cohesion")) o.cohesion = args.number(1, 1e9);
    else if (args.is("--phi")) o.phi_deg = args.number(0, 45);
    else if (args.is("--dt")) o.dt = args.number(1e-6, 10);
    else if (args.is("--speed")) o.speed = args.number(1e-6, 100);
    else if (args.is("--remesh")) {
      static const char* const names[] = {"keep", "isotropic", "automatic"};
      o.remesh = names[args.choice({names[0], names[1], names[2]})];
    } else if (args.is("--remesh-every")) o.remesh_every = args.integer(0, 1000000);
    else if (args.is("--json")) o.json = args.value();
    else if (args.is("--quiet")) o.quiet = true;
    else args.unknown();
  }
  if (o.phi_deg != 0 && o.criterion != "mohr-coulomb")
    detail::throw_invalid("--phi", o.phi_deg, "0 unless --criterion mohr-coulomb");
  return o;
}

/// The remeshing method: keep (the default) keeps every particle where it is. The layer is one
/// cell thick, so every particle lies on one of its two y faces; the isotropic remeshing inserts
/// vertices between them, and the next alpha shape then holds flat Delaunay tetrahedra (three
/// vertices on a face, the fourth just inside) whose circumspheres are far larger than alpha h_e:
/// it removed a third of the body at the second remesh (0.375 -> 0.250 m^3, 90 tetrahedra).
RemeshMethod remesh_method(const std::string& name) {
  if (name == "isotropic") return RemeshMethod::isotropic;
  if (name == "automatic") return RemeshMethod::automatic;
  return RemeshMethod::keep_particles;
}

/// The limit analysis of the initial mesh: q_limit / c under a uniform footing pressure.
template <class Yield>
double limit_over_c(const TetraMesh& mesh, const Yield& material, double c, double layer, bool rough) {
  const FeSpace<P2P1> space = make_fe_space<P2P1>(mesh);
  const double tol = 1e-9;
  DirichletConditions bc(space.num_dofs());
  add_roller(bc, space, 0, 0.0);
  add_roller(bc, space, 0, kLength);
  add_clamp(bc, space, 2, -kDepth);
  // Plane strain as the PFEM run has it: rollers on both y faces only (a mid-layer P2 node of an
  // edge across the layer is free in y there, and fixing it here too would stiffen this mesh).
  add_roller(bc, space, 1, 0.0);
  add_roller(bc, space, 1, layer);
  if (rough)
    fix_nodes(bc, space,
              [&](const Eigen::Vector3d& x) { return std::abs(x[2]) <= tol && x[0] <= kHalf + tol; },
              {true, false, false});
  SurfaceLoad footing;
  footing.tag = kBoxZMax;
  footing.traction = [c, tol](const Eigen::Vector3d& x, const Eigen::Vector3d& n) -> Eigen::Vector3d {
    return x[0] <= kHalf + tol ? Eigen::Vector3d(-c * n) : Eigen::Vector3d::Zero();
  };
  const Vector reference = assemble_surface_load(space, footing);
  const auto r = limit_analysis<P2P1>(space, material, bc, Vector(Vector::Zero(space.num_dofs())),
                                      reference, Settings{});
  if (r.info.status != Status::Solved && r.info.status != Status::AlmostSolved)
    throw Error(detail::concat("limit analysis: ", r.info.brief_report()));
  return r.multiplier;
}

template <class Yield>
int run(const Options& o, const Yield& material) {
  Timer total;
  const bool rough = o.roughness == "rough";
  const int m = o.cells_under;
  const double h = kHalf / m;
  // One cell thick in y, 0.1 B by default. Cubic cells (--layer equal to the cell) did worse:
  // their eight corners are cospherical, the moved particles' Delaunay tetrahedra include flat
  // ones that no flip clears (every particle is on a y face, so none can be moved), and at
  // --cells-under 1 the load at 0.1 B came out 5.82 c, 10% above the limit analysis, with
  // halved steps.
  const double layer = o.layer > 0 ? o.layer : 0.1 * kB;
  const Index nx = static_cast<Index>(std::lround(kLength / h)), nz = static_cast<Index>(std::lround(kDepth / h));
  const TetraMesh mesh = box_mesh(Eigen::Vector3d(0, 0, -kDepth), Eigen::Vector3d(kLength, layer, 0), nx, 1, nz);
  const double la = limit_over_c(mesh, material, o.cohesion, layer, rough);

  std::vector<RigidWall> walls = {plane_wall("symmetry", {0, 0, 0}, {1, 0, 0}, WallKind::Roller),
                                  plane_wall("far", {kLength, 0, 0}, {-1, 0, 0}, WallKind::Roller),
                                  plane_wall("front", {0, 0, 0}, {0, 1, 0}, WallKind::Roller),
                                  plane_wall("rear", {0, layer, 0}, {0, -1, 0}, WallKind::Roller),
                                  plane_wall("base", {0, 0, -kDepth}, {0, 0, 1}, WallKind::NoSlip)};
  RigidWall footing;
  footing.name = "footing";
  footing.kind = rough ? WallKind::NoSlip : WallKind::Frictionless;
  footing.point = Eigen::Vector3d(0, 0.5 * layer, 0);
  footing.shape = std::make_shared<BoxShape>(Eigen::Vector3d(0, 0.5 * layer, 0.25 * kB),
                                             Eigen::Vector3d(kHalf, INFINITY, 0.25 * kB));
  footing.motion = constant_velocity(Eigen::Vector3d(0, 0, -o.speed));
  walls.push_back(footing);
  const std::size_t fw = walls.size() - 1;

  SimulationSettings settings;
  settings.dt = o.dt;
  settings.remesh_interval = o.remesh_every;
  settings.remesh.method = remesh_method(o.remesh);
  settings.output_interval = 0;
  settings.checkpoint_interval = 0;
  settings.quiet = o.quiet;
  settings.name = "footing";
  Simulation<P2P1, Yield> sim(mesh, material, kDensity, Eigen::Vector3d::Zero(), walls, settings);
  std::printf("footing_penetration: %s, %s, c = %g Pa, phi = %g deg; %d tetrahedra (%d x 1 x %d "
              "cells of %g m), speed %g m/s, dt %g s, remesh every %d step(s)\n"
              "  limit analysis of the initial mesh: q/c = %.6f (Prandtl 2 + pi = %.6f)\n",
              o.criterion.c_str(), o.roughness.c_str(), o.cohesion, o.phi_deg,
              static_cast<int>(mesh.num_tetrahedra()), static_cast<int>(nx), static_cast<int>(nz),
              h, o.speed, o.dt, o.remesh_every, la, 2 + kPi);
  std::fflush(stdout);

  RunSummary summary;
  int exit_code = 0;
  try {
    summary = sim.run(o.depth / o.speed);
  } catch (const Error& e) {
    summary.stopped = detail::concat("failed: ", e.what());
    exit_code = 1;
  }
  // Force of the soil on the footing, doubled for the half model [N] (on the modelled layer).
  std::vector<std::pair<double, double>> curve = {{0.0, 0.0}};
  for (const StepRecord& r : sim.history())
    if (fw < r.wall_forces.size()) curve.emplace_back(o.speed * r.time, 2 * r.wall_forces[fw].z());
  double plateau = NAN;
  const double at = 0.1 * kB;
  for (std::size_t i = 1; i < curve.size(); ++i)
    if (curve[i].first >= at - 1e-12) {
      const auto [p0, f0] = curve[i - 1];
      const auto [p1, f1] = curve[i];
      plateau = (f0 + (f1 - f0) * (at - p0) / (p1 - p0)) / (o.cohesion * kB * layer);
      break;
    }
  const double wall = total.seconds();
  for (const auto& [p, f] : curve)
    if (!o.quiet) std::printf("  penetration %.4f m: force %.6g N, q/c = %.5f\n", p, f, f / (o.cohesion * kB * layer));
  std::printf("%s after %ld steps: plateau q/c at 0.1 B = %.6f (limit analysis %.6f, 2 + pi %.6f), "
              "%.1f s\n", summary.stopped.c_str(), sim.steps(), plateau, la, 2 + kPi, wall);
  if (!o.json.empty()) {
    std::string ld;
    for (const auto& [p, f] : curve)
      ld += detail::concat(ld.empty() ? "" : ", ", "[", json_number(p), ", ", json_number(f), "]");
    JsonObject j;
    j.add("program", "footing_penetration").add("criterion", o.criterion);
    j.add("roughness", o.roughness).add("cohesion_pa", o.cohesion).add("phi_deg", o.phi_deg);
    j.add("elements", mesh.num_tetrahedra()).add("cell_m", h).add("layer_m", layer).add("speed_m_s", o.speed);
    j.add("dt_s", o.dt).add("remesh", o.remesh).add("remesh_every", o.remesh_every);
    j.raw("load_displacement", "[" + ld + "]");
    j.add("plateau_over_cB", plateau).add("limit_analysis_over_cB", la).add("prandtl", 2 + kPi);
    j.add("wall_time_s", wall).add("stopped", summary.stopped);
    const std::string json = j.str();
    write_file_atomically(o.json, [&](std::ostream& out) { out << json; });
  }
  return exit_code;
}

}  // namespace

int main(int argc, char** argv) {
  const Options o = coneflow::examples::parse_or_exit(usage, [&] { return parse(argc, argv); });
  try {
    const double c = o.cohesion, E = 1000 * c;
    if (o.criterion == "tresca") return run(o, Tresca(E, kPoisson, c));
    if (o.criterion == "von-mises") return run(o, VonMises(E, kPoisson, c));
    return run(o, MohrCoulomb(E, kPoisson, c, o.phi_deg * kPi / 180));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "footing_penetration: %s\n", e.what());
    return 1;
  }
}
