// SPDX-License-Identifier: GPL-3.0-or-later
// coneflow-run: a PFEM Simulation described in a JSON file, run without writing C++.
//
//   coneflow-run SCENARIO.json [--out DIR] [--max-steps N] [--t-end S] [--quiet]
//
// The scenario (examples/scenarios/*.json; every key is documented in docs/outputs.md's
// "coneflow-run scenarios" section and in docs/getting-started.md):
//   geometry   {"box": {"min": [x,y,z], "max": [x,y,z], "cells": [nx,ny,nz]}},
//              {"slope": {"kind": "plane" | "convex" | "concave", "height_m", "gradient",
//                         "foundation_depth_m", "toe_extent_m", "crest_extent_m", "arm_length_m",
//                         "width_m", "cells_per_height"}} (mesh/slope.hpp) or {"gmsh": "file.msh"}
//   material   {"model": "drucker_prager" | "mohr_coulomb" | "von_mises" | "tresca" | "bingham" |
//               "newtonian" | "elastic", its parameters in SI units}
//   density_kg_m3, gravity_m_s2 [gx, gy, gz]
//   initial_stress (optional) {"geostatic": {"k0": K, "surface_z_m": Z}}
//   walls      [{"name", "point": [..], "normal": [..], "kind": "no_slip" | "frictionless" | "roller"}]
//   time       {"dt_s", "t_end_s", "max_steps", "rest_steps", "theta1", "theta2"}
//   pfem       (optional) {"alpha", "remesh_interval", "remesh_method": "automatic" | "keep" |
//              "isotropic", "characteristic_length_m"}
//   output     {"dir", "name", "every", "checkpoint_every"}
// Unknown keys are errors (a typo must not be silently ignored); every error names the key's path
// in the file, e.g. "material.cohesion_pa = -1 is invalid: a finite number >= 0 [Pa]".
// Exit codes: 0 done, 1 the scenario is invalid or the run failed, 2 command-line misuse.
// nlohmann::json is used here only, never in the library's headers.

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <limits>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

#include "coneflow/coneflow.hpp"
#include "scenario.hpp"
#include "support/cli.hpp"

namespace {

using namespace coneflow;
using namespace coneflow::apps;
using nlohmann::json;
constexpr double kInf = std::numeric_limits<double>::max();
constexpr double kPi = 3.14159265358979323846;

/// A JSON value with its path in the scenario ("material.cohesion_pa", "walls[2].normal"), so
/// that every error can name the key it is about.
class Node {
 public:
  Node(const json& value, std::string path) : value_(value), path_(std::move(path)) {}

  const json& value() const { return value_; }
  const std::string& path() const { return path_; }

  [[noreturn]] void fail(const std::string& allowed) const {
    detail::throw_invalid(path_, value_.dump(), allowed);
  }

  /// This object, with `known` its allowed keys: any other key is an error naming it.
  void expect_object(std::initializer_list<const char*> known) const {
    if (!value_.is_object()) fail(detail::concat("an object with keys ", list(known)));
    const std::set<std::string> allowed(known.begin(), known.end());
    for (auto it = value_.begin(); it != value_.end(); ++it)
      if (!allowed.count(it.key()))
        throw Error(detail::concat(child_path(it.key()), " is not a known key: allowed are ",
                                   list(known)));
  }
  bool has(const char* key) const { return value_.is_object() && value_.contains(key); }
  Node at(const char* key) const {
    if (!has(key)) throw Error(detail::concat(child_path(key), " is missing"));
    return Node(value_.at(key), child_path(key));
  }
  Node at(std::size_t k) const { return Node(value_.at(k), detail::concat(path_, "[", k, "]")); }

  double number(double lo = -kInf, double hi = kInf, const char* unit = "") const {
    if (!value_.is_number() || !std::isfinite(value_.get<double>()) || value_.get<double>() < lo ||
        value_.get<double>() > hi)
      fail(examples::cli_allowed_range("a finite number", lo, hi) + unit);
    return value_.get<double>();
  }
  long integer(long lo, long hi) const {
    if (!value_.is_number_integer() || value_.get<long>() < lo || value_.get<long>() > hi)
      fail(examples::cli_allowed_range("an integer", static_cast<double>(lo),
                                       hi == std::numeric_limits<long>::max() ? kInf
                                                                             : static_cast<double>(hi)));
    return value_.get<long>();
  }
  std::string string(std::initializer_list<const char*> choices = {}) const {
    if (!value_.is_string()) fail(choices.size() ? list(choices) : std::string("a string"));
    const std::string s = value_.get<std::string>();
    if (choices.size()) {
      for (const char* c : choices)
        if (s == c) return s;
      fail(list(choices));
    }
    if (s.empty()) fail("a non-empty string");
    return s;
  }
  Eigen::Vector3d vector3(const char* unit) const {
    if (!value_.is_array() || value_.size() != 3) fail(detail::concat("an array of 3 numbers ", unit));
    Eigen::Vector3d v;
    for (std::size_t k = 0; k < 3; ++k)
      v[static_cast<int>(k)] = at(k).number(-kInf, kInf, detail::concat(" ", unit).c_str());
    return v;
  }

  double number_or(const char* key, double fallback, double lo, double hi, const char* unit) const {
    return has(key) ? at(key).number(lo, hi, unit) : fallback;
  }
  long integer_or(const char* key, long fallback, long lo, long hi) const {
    return has(key) ? at(key).integer(lo, hi) : fallback;
  }

 private:
  std::string child_path(const std::string& key) const {
    return path_.empty() ? key : detail::concat(path_, ".", key);
  }
  static std::string list(std::initializer_list<const char*> items) {
    std::string s;
    for (const char* i : items) s += detail::concat(s.empty() ? "" : ", ", "'", i, "'");
    return s;
  }

  const json& value_;
  std::string path_;
};

TetraMesh read_geometry(const Node& g, const std::string& scenario_dir) {
  g.expect_object({"box", "slope", "gmsh"});
  if (int(g.has("box")) + int(g.has("slope")) + int(g.has("gmsh")) != 1)
    g.fail("an object with exactly one of 'box', 'slope', 'gmsh'");
  if (g.has("slope")) {
    // mesh/slope.hpp's builder: x from -toe_extent_m to the crest's end, y from 0 (width_m for a
    // plane slope), z from -foundation_depth_m to height_m; the toe at x = 0, z = 0.
    const Node sl = g.at("slope");
    sl.expect_object({"kind", "height_m", "gradient", "foundation_depth_m", "toe_extent_m",
                      "crest_extent_m", "arm_length_m", "width_m", "cells_per_height"});
    SlopeGeometry geometry;
    const std::string kind =
        sl.has("kind") ? sl.at("kind").string({"plane", "convex", "concave"}) : "plane";
    geometry.kind = kind == "plane"    ? SlopeKind::Plane
                    : kind == "convex" ? SlopeKind::ConvexCorner
                                       : SlopeKind::ConcaveCorner;
    geometry.height = sl.number_or("height_m", geometry.height, 1e-9, kInf, " [m]");
    geometry.gradient = sl.number_or("gradient", geometry.gradient, 0, 20, " [horizontal per vertical]");
    geometry.foundation_depth =
        sl.number_or("foundation_depth_m", geometry.foundation_depth, 1e-9, kInf, " [m]");
    geometry.toe_extent = sl.number_or("toe_extent_m", geometry.toe_extent, 1e-9, kInf, " [m]");
    geometry.crest_extent = sl.number_or("crest_extent_m", geometry.crest_extent, 1e-9, kInf, " [m]");
    geometry.arm_length = sl.number_or("arm_length_m", geometry.arm_length, 1e-9, kInf, " [m]");
    geometry.width = sl.number_or("width_m", geometry.width, 1e-9, kInf, " [m]");
    if (geometry.kind != SlopeKind::Plane && !(geometry.gradient > 0))
      sl.at("gradient").fail("> 0 for a corner slope [horizontal per vertical]");
    const Index cells = static_cast<Index>(sl.integer_or("cells_per_height", 2, 1, 200));
    return slope_mesh(geometry, cells);
  }
  if (g.has("gmsh")) {
    std::string file = g.at("gmsh").string();
    if (!file.empty() && file[0] != '/') file = scenario_dir + file;  // relative to the scenario
    return read_gmsh(file).mesh;
  }
  const Node box = g.at("box");
  box.expect_object({"min", "max", "cells"});
  const Eigen::Vector3d lo = box.at("min").vector3("[m]"), hi = box.at("max").vector3("[m]");
  const Node cells = box.at("cells");
  if (!cells.value().is_array() || cells.value().size() != 3) cells.fail("an array of 3 integers >= 1");
  Index n[3];
  for (std::size_t k = 0; k < 3; ++k) n[k] = static_cast<Index>(cells.at(k).integer(1, 200));
  for (int d = 0; d < 3; ++d)
    if (!(hi[d] > lo[d])) box.at("max").fail("each coordinate above the one of 'min' [m]");
  return box_mesh(lo, hi, n[0], n[1], n[2]);
}

std::vector<RigidWall> read_walls(const Node& w) {
  if (!w.value().is_array()) w.fail("an array of walls");
  std::vector<RigidWall> walls;
  for (std::size_t k = 0; k < w.value().size(); ++k) {
    const Node one = w.at(k);
    one.expect_object({"name", "point", "normal", "kind"});
    RigidWall wall;
    wall.name = one.has("name") ? one.at("name").string() : detail::concat("wall", k);
    wall.point = one.at("point").vector3("[m]");
    wall.normal = one.at("normal").vector3("[-]");
    if (wall.normal.norm() == 0) one.at("normal").fail("a non-zero vector");
    wall.normal.normalize();  // the gaps are distances: RigidWall wants a unit normal
    const std::string kind = one.at("kind").string({"no_slip", "frictionless", "roller"});
    wall.kind = kind == "no_slip" ? WallKind::NoSlip
                : kind == "roller" ? WallKind::Roller
                                   : WallKind::Frictionless;
    walls.push_back(wall);
  }
  return walls;
}

Scenario read_scenario(const Node& root, const std::string& scenario_dir) {
  root.expect_object({"description", "geometry", "material", "density_kg_m3", "gravity_m_s2",
                      "initial_stress", "walls", "time", "pfem", "output"});
  Scenario s;
  s.mesh = read_geometry(root.at("geometry"), scenario_dir);
  s.density = root.at("density_kg_m3").number(1e-12, kInf, " [kg/m^3]");
  s.gravity = root.has("gravity_m_s2") ? root.at("gravity_m_s2").vector3("[m/s^2]")
                                       : Eigen::Vector3d(0, 0, -9.81);
  if (root.has("walls")) s.walls = read_walls(root.at("walls"));
  if (root.has("initial_stress")) {
    const Node init = root.at("initial_stress");
    init.expect_object({"geostatic"});
    const Node geo = init.at("geostatic");
    geo.expect_object({"k0", "surface_z_m"});
    s.geostatic = true;
    s.k0 = geo.at("k0").number(0, 10, " [-]");
    s.surface_z = geo.has("surface_z_m") ? geo.at("surface_z_m").number(-kInf, kInf, " [m]")
                                         : s.mesh.vertices.col(2).maxCoeff();
  }
  const Node time = root.at("time");
  time.expect_object({"dt_s", "t_end_s", "max_steps", "rest_steps", "theta1", "theta2"});
  s.settings.dt = time.at("dt_s").number(1e-12, kInf, " [s]");
  s.t_end = time.at("t_end_s").number(0, kInf, " [s]");
  s.max_steps = time.integer_or("max_steps", 0, 0, std::numeric_limits<long>::max());
  s.settings.rest_steps = static_cast<int>(time.integer_or("rest_steps", 0, 0, 1000000));
  s.settings.theta1 = time.number_or("theta1", 1, 0.5, 1, " [-]");
  s.settings.theta2 = time.number_or("theta2", 1, 0.5, 1, " [-]");
  if (root.has("pfem")) {
    const Node p = root.at("pfem");
    p.expect_object({"alpha", "remesh_interval", "remesh_method", "characteristic_length_m"});
    s.settings.alpha = p.number_or("alpha", s.settings.alpha, 1e-12, kInf, " [-]");
    s.settings.remesh_interval = static_cast<int>(p.integer_or("remesh_interval", 1, 0, 1000000));
    if (p.has("remesh_method")) {
      // keep: flips only, every particle stays where it is (a one-cell layer, whose particles
      // all lie on its two faces, keeps its volume; the isotropic remesh inserts particles
      // between the faces, and the next alpha shape removes the flat elements they make).
      const std::string m = p.at("remesh_method").string({"automatic", "keep", "isotropic"});
      s.settings.remesh.method = m == "keep"        ? RemeshMethod::keep_particles
                                 : m == "isotropic" ? RemeshMethod::isotropic
                                                    : RemeshMethod::automatic;
    }
    s.settings.characteristic_length =
        p.number_or("characteristic_length_m", 0, 0, kInf, " [m] (0: from the initial mesh)");
  }
  if (root.has("output")) {
    const Node o = root.at("output");
    o.expect_object({"dir", "name", "every", "checkpoint_every"});
    s.settings.output_dir = o.has("dir") ? o.at("dir").string() : "coneflow_out";
    s.settings.name = o.has("name") ? o.at("name").string() : "simulation";
    if (s.settings.name.find('/') != std::string::npos) o.at("name").fail("a file name without '/'");
    s.settings.output_interval = static_cast<int>(o.integer_or("every", 1, 0, 1000000));
    s.settings.checkpoint_interval = static_cast<int>(o.integer_or("checkpoint_every", 0, 0, 1000000));
  } else {
    s.settings.output_dir = "coneflow_out";
    s.settings.checkpoint_interval = 0;
  }
  return s;
}

struct Options {
  std::string scenario, out;
  long max_steps = -1;
  double t_end = -1;
  bool quiet = false;
};

const char* const usage =
    "usage: coneflow-run SCENARIO.json [--out DIR] [--max-steps N] [--t-end S] [--quiet]";

Options parse_args(int argc, char** argv) {
  Options o;
  examples::CommandLine args(argc, argv, usage);
  while (args.next()) {
    if (args.is("--out")) o.out = args.value();
    else if (args.is("--max-steps")) o.max_steps = args.integer(0);
    else if (args.is("--t-end")) o.t_end = args.number(0);
    else if (args.is("--quiet")) o.quiet = true;
    else if (!args.positional()) args.unknown();
    else if (o.scenario.empty()) o.scenario = args.arg();
    else
      detail::throw_invalid("scenario", args.arg(),
                            detail::concat("one scenario file only (", o.scenario, " given first)"));
  }
  if (o.scenario.empty()) detail::throw_invalid("SCENARIO.json", "(missing)", "a scenario file");
  return o;
}

int run_material(const Node& m, const Scenario& s, const std::string& description) {
  m.expect_object({"model", "young_pa", "poisson", "cohesion_pa", "friction_deg", "dilation_deg",
                   "fit", "yield_stress_pa", "shear_strength_pa", "undrained_strength_pa", "viscosity_pa_s",
                   "bulk_modulus_pa"});
  const std::string model = m.at("model").string(
      {"drucker_prager", "mohr_coulomb", "von_mises", "tresca", "bingham", "newtonian", "elastic"});
  // Each model takes only its own parameters: a key of another model is a mistake.
  auto only = [&](std::initializer_list<const char*> keys) {
    const std::set<std::string> own(keys.begin(), keys.end());
    for (auto it = m.value().begin(); it != m.value().end(); ++it)
      if (it.key() != "model" && !own.count(it.key()))
        throw Error(detail::concat(m.path(), ".", it.key(), " is not a parameter of '", model,
                                   "'"));
  };
  auto young = [&] { return m.at("young_pa").number(1e-12, kInf, " [Pa]"); };
  auto poisson = [&] { return m.at("poisson").number(-0.999, 0.499, " [-]"); };
  auto angle = [&](const char* key, double fallback) {
    return (m.has(key) ? m.at(key).number(0, 89.9, " [degrees]") : fallback) * kPi / 180;
  };
  if (model == "drucker_prager" || model == "mohr_coulomb") {
    only({"young_pa", "poisson", "cohesion_pa", "friction_deg", "dilation_deg", "fit"});
    const double E = young(), nu = poisson();
    const double c = m.at("cohesion_pa").number(0, kInf, " [Pa]");
    const double phi = m.at("friction_deg").number(0, 89.9, " [degrees]") * kPi / 180;
    const double psi = m.has("dilation_deg") ? angle("dilation_deg", 0) : phi;
    if (psi > phi) m.at("dilation_deg").fail("at most friction_deg [degrees]");
    if (model == "mohr_coulomb") {
      if (m.has("fit")) throw Error(detail::concat(m.path(), ".fit is not a parameter of 'mohr_coulomb'"));
      return simulate(s, MohrCoulomb(E, nu, c, phi, psi), description);
    }
    const std::string fit = m.has("fit") ? m.at("fit").string({"paper", "compression", "inscribed",
                                                               "plane_strain"})
                                         : "paper";
    if (fit == "paper") return simulate(s, DruckerPrager<DruckerPragerFit::Paper>(E, nu, c, phi, psi), description);
    if (fit == "compression")
      return simulate(s, DruckerPrager<DruckerPragerFit::Compression>(E, nu, c, phi, psi), description);
    if (fit == "inscribed")
      return simulate(s, DruckerPrager<DruckerPragerFit::Inscribed>(E, nu, c, phi, psi), description);
    return simulate(s, DruckerPrager<DruckerPragerFit::PlaneStrain>(E, nu, c, phi, psi), description);
  }
  if (model == "von_mises") {
    only({"young_pa", "poisson", "shear_strength_pa"});
    // k, the strength in pure shear: sqrt(J2) <= k (the uniaxial yield stress is sqrt(3) k).
    return simulate(s, VonMises(young(), poisson(), m.at("shear_strength_pa").number(1e-12, kInf, " [Pa]")),
                    description);
  }
  if (model == "tresca") {
    only({"young_pa", "poisson", "undrained_strength_pa"});
    return simulate(s, Tresca(young(), poisson(), m.at("undrained_strength_pa").number(1e-12, kInf, " [Pa]")),
                    description);
  }
  if (model == "bingham") {
    only({"yield_stress_pa", "viscosity_pa_s", "bulk_modulus_pa"});
    return simulate(s, Bingham(m.at("yield_stress_pa").number(0, kInf, " [Pa]"),
                               m.at("viscosity_pa_s").number(1e-12, kInf, " [Pa s]"),
                               m.at("bulk_modulus_pa").number(1e-12, kInf, " [Pa]")),
                    description);
  }
  if (model == "newtonian") {
    only({"viscosity_pa_s", "bulk_modulus_pa"});
    return simulate(s, Newtonian(m.at("viscosity_pa_s").number(1e-12, kInf, " [Pa s]"),
                                 m.at("bulk_modulus_pa").number(1e-12, kInf, " [Pa]")),
                    description);
  }
  only({"young_pa", "poisson"});
  return simulate(s, Elastic(young(), poisson()), description);
}

}  // namespace

int main(int argc, char** argv) {
  const Options o = examples::parse_or_exit(usage, [&] { return parse_args(argc, argv); });
  const std::string& scenario_name = o.scenario;
  try {
    std::ifstream in(o.scenario);
    if (!in) throw Error(detail::concat("cannot open scenario '", o.scenario, "'"));
    json doc;
    try {
      doc = json::parse(in);
    } catch (const json::parse_error& e) {
      throw Error(detail::concat("not JSON: ", e.what()));
    }
    const Node root(doc, "");
    const auto slash = o.scenario.find_last_of('/');
    const std::string dir = slash == std::string::npos ? "" : o.scenario.substr(0, slash + 1);
    Scenario s = read_scenario(root, dir);
    if (!o.out.empty()) s.settings.output_dir = o.out;
    if (o.max_steps >= 0) s.max_steps = o.max_steps;
    if (o.t_end >= 0) s.t_end = o.t_end;
    s.settings.quiet = o.quiet;
    const std::string description =
        root.has("description") ? root.at("description").string() : o.scenario;
    return run_material(root.at("material"), s, description);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "coneflow-run: %s: %s\n", scenario_name.c_str(), e.what());
    return 1;
  }
}
