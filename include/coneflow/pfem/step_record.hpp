// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// What a PFEM Simulation reports after each step (StepRecord), and its text forms: a CSV row
/// (history.csv, and the history a checkpoint carries: 17 significant digits, so a resumed run
/// reads back exactly what it wrote) and a JSON object.

#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "coneflow/core/error.hpp"
#include "coneflow/core/types.hpp"
#include "coneflow/io/json_writer.hpp"

namespace coneflow {

/// One step of a Simulation. Times are wall-clock seconds of this step's phases; geometry is
/// measured on the mesh the step was solved on (after the remesh) unless said otherwise.
struct StepRecord {
  long step = 0;               ///< 1, 2, ... (0: the initial state)
  double time = 0;             ///< simulated time at the end of the step [s]
  double dt = 0;               ///< the step's length [s] (smaller than the set dt after halvings)
  std::string status;          ///< the interior-point method's final status ("optimal", ...)
  int ipm_iterations = 0;      ///< of the accepted solve (all passes)
  /// Times dt was halved in this step: after a failed solve, or a solve whose displacement
  /// inverts an element.
  int halvings = 0;
  int contact_passes = 1;      ///< solves of the accepted dt (more when nodes crossed a wall)
  int kkt_fallbacks = 0;       ///< condensed -> generic switches of the IPM in this step
  bool remeshed = false;       ///< whether the step began with a remesh
  /// @var alpha_shape_s
  /// Wall time of the alpha-shape boundary detection of this step's remesh [s] (0 without one).
  /// @var remesh_s
  /// Wall time of building the new mesh from the alpha shape (the remesh and the new mesh's
  /// finite-element space) [s].
  /// @var map_s
  /// Wall time of mapping the fields (velocity, stress, plastic strain) to the new mesh [s].
  double alpha_shape_s = 0, remesh_s = 0, map_s = 0;
  double build_s = 0;          ///< building the step problem and everything around the solve [s]
  double solve_s = 0;          ///< the interior-point solves of this step, failed ones included [s]
  double output_s = 0;         ///< VTU, CSV, JSON, checkpoint [s]
  double volume = 0;           ///< body volume after the step (its mesh, displaced) [m^3]
  double volume_change = 0;    ///< volume / initial volume - 1 [-]
  /// @var min_dihedral_deg
  /// The smallest dihedral angle of the step's mesh [deg] (its worst sliver).
  /// @var max_dihedral_deg
  /// The largest dihedral angle of the step's mesh [deg].
  double min_dihedral_deg = 0, max_dihedral_deg = 0;
  Index below_5_deg = 0;       ///< elements of the step's mesh with a dihedral angle below 5 deg
  Index elements = 0;          ///< elements of the step's mesh
  Index particles = 0;         ///< all particles: mesh vertices + free particles
  Index free_particles = 0;    ///< particles no element holds (flying ballistically)
  double max_velocity = 0;     ///< largest nodal speed after the step (free particles included) [m/s]
  double kinetic_energy = 0;   ///< 1/2 v'Mv of the body (P2 consistent mass) + free particles [J]
  double mapping_mass_change = 0;      ///< mass after / before the remesh's mapping - 1 [-]
  double mapping_momentum_change = 0;  ///< |p_after - p_before| / max(|p_before|, mass * 1e-12 m/s) [-]
  std::vector<Eigen::Vector3d> wall_forces;  ///< per wall: force of the body on it [N]
  /// Per wall: the moment of that force about the wall's point at the step's end [N m].
  std::vector<Eigen::Vector3d> wall_moments;
  /// Per wall: nodes pressing on it at the step's end (a force above 1e-12 of the largest).
  std::vector<Index> wall_contact_nodes;
  /// Solves of the accepted step for Coulomb friction's slip estimate (StepReport).
  int friction_passes = 1;

  /// The CSV header for `walls` walls (wall k's force in columns wall<k>_fx, _fy, _fz, after
  /// all walls' forces their moments wall<k>_mx.._mz, then their contact nodes wall<k>_nodes),
  /// then friction_passes.
  static std::string csv_header(std::size_t walls) {
    std::string h =
        "step,time_s,dt_s,status,ipm_iterations,halvings,contact_passes,kkt_fallbacks,remeshed,"
        "alpha_shape_s,remesh_s,map_s,build_s,solve_s,output_s,volume_m3,volume_change,"
        "min_dihedral_deg,max_dihedral_deg,below_5_deg,elements,particles,free_particles,"
        "max_velocity_m_s,kinetic_energy_j,mapping_mass_change,mapping_momentum_change";
    for (std::size_t k = 0; k < walls; ++k)
      for (const char* c : {"fx", "fy", "fz"}) h += detail::concat(",wall", k, "_", c, "_n");
    for (std::size_t k = 0; k < walls; ++k)
      for (const char* c : {"mx", "my", "mz"}) h += detail::concat(",wall", k, "_", c, "_nm");
    for (std::size_t k = 0; k < walls; ++k) h += detail::concat(",wall", k, "_nodes");
    return h + ",friction_passes\n";
  }

  /// The record as one CSV line (newline included), doubles with 17 significant digits.
  std::string to_csv() const {
    auto num = [](double v) {
      char t[40];
      std::snprintf(t, sizeof t, "%.17g", v);
      return std::string(t);
    };
    std::string s = detail::concat(step, ",", num(time), ",", num(dt), ",", status, ",",
                                   ipm_iterations, ",", halvings, ",", contact_passes, ",",
                                   kkt_fallbacks, ",", remeshed ? 1 : 0);
    for (double v : {alpha_shape_s, remesh_s, map_s, build_s, solve_s, output_s, volume,
                     volume_change, min_dihedral_deg, max_dihedral_deg})
      s += "," + num(v);
    s += detail::concat(",", below_5_deg, ",", elements, ",", particles, ",", free_particles);
    for (double v : {max_velocity, kinetic_energy, mapping_mass_change, mapping_momentum_change})
      s += "," + num(v);
    for (const Eigen::Vector3d& f : wall_forces)
      for (int c = 0; c < 3; ++c) s += "," + num(f[c]);
    for (std::size_t w = 0; w < wall_forces.size(); ++w)
      for (int c = 0; c < 3; ++c) s += "," + num(w < wall_moments.size() ? wall_moments[w][c] : 0.0);
    for (std::size_t w = 0; w < wall_forces.size(); ++w)
      s += detail::concat(",", w < wall_contact_nodes.size() ? wall_contact_nodes[w] : 0);
    return s + detail::concat(",", friction_passes, "\n");
  }

  /// Parses a line written by to_csv() for `walls` walls; throws Error naming `where` on a
  /// malformed line.
  static StepRecord from_csv(const std::string& line, std::size_t walls, const std::string& where) {
    std::vector<std::string> f;
    std::stringstream in(line);
    std::string cell;
    while (std::getline(in, cell, ',')) f.push_back(cell);
    const std::size_t expected = 28 + 7 * walls;
    if (f.size() != expected)
      throw Error(detail::concat(where, ": history row has ", f.size(), " fields, expected ",
                                 expected, ": '", line, "'"));
    std::size_t k = 0;
    auto real = [&]() {
      const std::string& t = f[k++];
      char* end = nullptr;
      const double v = std::strtod(t.c_str(), &end);
      if (t.empty() || *end != '\0')
        throw Error(detail::concat(where, ": history field ", k, " = '", t, "' is not a number"));
      return v;
    };
    auto integer = [&]() { return static_cast<long>(real()); };
    StepRecord r;
    r.step = integer();
    r.time = real();
    r.dt = real();
    r.status = f[k++];
    r.ipm_iterations = static_cast<int>(integer());
    r.halvings = static_cast<int>(integer());
    r.contact_passes = static_cast<int>(integer());
    r.kkt_fallbacks = static_cast<int>(integer());
    r.remeshed = integer() != 0;
    for (double* v : {&r.alpha_shape_s, &r.remesh_s, &r.map_s, &r.build_s, &r.solve_s,
                      &r.output_s, &r.volume, &r.volume_change, &r.min_dihedral_deg,
                      &r.max_dihedral_deg})
      *v = real();
    r.below_5_deg = integer();
    r.elements = integer();
    r.particles = integer();
    r.free_particles = integer();
    for (double* v : {&r.max_velocity, &r.kinetic_energy, &r.mapping_mass_change,
                      &r.mapping_momentum_change})
      *v = real();
    r.wall_forces.assign(walls, Eigen::Vector3d::Zero());
    for (std::size_t w = 0; w < walls; ++w)
      for (int c = 0; c < 3; ++c) r.wall_forces[w][c] = real();
    r.wall_moments.assign(walls, Eigen::Vector3d::Zero());
    for (std::size_t w = 0; w < walls; ++w)
      for (int c = 0; c < 3; ++c) r.wall_moments[w][c] = real();
    r.wall_contact_nodes.assign(walls, 0);
    for (std::size_t w = 0; w < walls; ++w) r.wall_contact_nodes[w] = integer();
    r.friction_passes = static_cast<int>(integer());
    return r;
  }

  /// The record as a JSON object (one line); non-finite numbers as null.
  std::string to_json() const {
    std::string walls = "[";
    for (std::size_t w = 0; w < wall_forces.size(); ++w)
      walls += detail::concat(w ? ", " : "", "[", json_number(wall_forces[w][0]), ", ",
                              json_number(wall_forces[w][1]), ", ", json_number(wall_forces[w][2]),
                              "]");
    walls += "]";
    std::string moments = "[", nodes = "[";
    for (std::size_t w = 0; w < wall_moments.size(); ++w)
      moments += detail::concat(w ? ", " : "", "[", json_number(wall_moments[w][0]), ", ",
                                json_number(wall_moments[w][1]), ", ",
                                json_number(wall_moments[w][2]), "]");
    for (std::size_t w = 0; w < wall_contact_nodes.size(); ++w)
      nodes += detail::concat(w ? ", " : "", wall_contact_nodes[w]);
    moments += "]";
    nodes += "]";
    return detail::concat(
        "{\"step\": ", step, ", \"t\": ", json_number(time), ", \"dt\": ", json_number(dt),
        ", \"status\": ", json_string(status), ", \"ipm_iterations\": ", ipm_iterations,
        ", \"halvings\": ", halvings, ", \"contact_passes\": ", contact_passes,
        ", \"kkt_fallbacks\": ", kkt_fallbacks, ", \"remeshed\": ", remeshed ? "true" : "false",
        ", \"alpha_shape_s\": ", json_number(alpha_shape_s), ", \"remesh_s\": ",
        json_number(remesh_s), ", \"map_s\": ", json_number(map_s), ", \"build_s\": ",
        json_number(build_s), ", \"solve_s\": ", json_number(solve_s), ", \"output_s\": ",
        json_number(output_s), ", \"volume_m3\": ", json_number(volume), ", \"volume_change\": ",
        json_number(volume_change), ", \"min_dihedral_deg\": ", json_number(min_dihedral_deg),
        ", \"max_dihedral_deg\": ", json_number(max_dihedral_deg), ", \"below_5_deg\": ",
        below_5_deg, ", \"elements\": ", elements, ", \"particles\": ", particles,
        ", \"free_particles\": ", free_particles, ", \"max_velocity_m_s\": ",
        json_number(max_velocity), ", \"kinetic_energy_j\": ", json_number(kinetic_energy),
        ", \"mapping_mass_change\": ", json_number(mapping_mass_change),
        ", \"mapping_momentum_change\": ", json_number(mapping_momentum_change),
        ", \"wall_forces_n\": ", walls, ", \"wall_moments_nm\": ", moments,
        ", \"wall_contact_nodes\": ", nodes, ", \"friction_passes\": ", friction_passes, "}");
  }

  /// The progress line printed after each step.
  std::string progress_line() const {
    char line[400];
    std::snprintf(line, sizeof line,
                  "step %5ld  t = %8.4f s  dt = %.3g  %-14s %3d it  solve %6.2f s  remesh %5.2f s"
                  "  map %5.2f s  elems %6lld  free %4lld  dV %+.2e  min dih %5.1f  v_max %.3g"
                  "  KE %.3g J",
                  step, time, dt, status.c_str(), ipm_iterations, solve_s,
                  alpha_shape_s + remesh_s, map_s, static_cast<long long>(elements),
                  static_cast<long long>(free_particles), volume_change, min_dihedral_deg,
                  max_velocity, kinetic_energy);
    return line;
  }
};

}  // namespace coneflow
