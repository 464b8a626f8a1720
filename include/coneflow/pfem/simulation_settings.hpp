// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// The settings of a PFEM Simulation: time stepping, boundary recognition and remeshing, output,
/// checkpoints, failure handling and the stop at rest. Every field is checked by validate().

#include <cmath>
#include <string>

#include "coneflow/conic/settings.hpp"
#include "coneflow/core/error.hpp"
#include "coneflow/fem/step_problem.hpp"
#include "coneflow/pfem/alpha_shape.hpp"
#include "coneflow/pfem/remesh.hpp"

namespace coneflow {

/// Settings of Simulation (pfem/simulation.hpp). Defaults are the paper's column collapse:
/// dt = 0.02 s, theta1 = theta2 = 1, alpha = 1.4, a remesh before every step.
struct SimulationSettings {
  double dt = 0.02;      ///< time step [s], > 0
  double theta1 = 1;     ///< stress weight of the theta-method, in [0.5, 1]
  double theta2 = 1;     ///< velocity weight of the theta-method, in [0.5, 1]
  /// Configuration each step is built on (fem/step_problem.hpp): Start is the paper's scheme;
  /// Midpoint removes the spurious stretch of rotations at 1 + corrector_passes solves a step.
  StepGeometry geometry = StepGeometry::Start;
  int corrector_passes = 1;  ///< Midpoint only: corrector solves per step, 1..50

  /// Alpha of the boundary recognition (pfem/alpha_shape.hpp): tetrahedra whose circumdiameter
  /// exceeds alpha h_e are removed. The paper quotes 1.2-1.6.
  double alpha = 1.4;
  /// h_e [m]. 0 (default): the mean circumdiameter of the initial mesh's tetrahedra, kept fixed
  /// for the whole run, so that the criterion does not drift as the body spreads (the mean of
  /// each step's own Delaunay cells grows with the hull's long cells and would stop separating
  /// the body from its voids).
  double characteristic_length = 0;
  /// Remesh before every remesh_interval-th step (1: every step, the paper's loop; 0: never,
  /// a Lagrangian run on the initial mesh). Counted from the first step, which always runs on
  /// the mesh it was given.
  int remesh_interval = 1;
  /// The remeshing of the recognised domain. Its target edge length 0 means the initial mesh's
  /// mean edge length (fixed for the run, as h_e).
  RemeshSettings remesh;

  /// Output directory (created if missing). Empty: no files at all (no VTU, CSV, JSON or
  /// checkpoint), e.g. for tests.
  std::string output_dir;
  /// Base name of the output files: `<name>.pvd`, `<name>_NNNN.vtu`.
  std::string name = "simulation";
  int output_interval = 1;      ///< a VTU file every N steps (0: none; the last step always)
  int checkpoint_interval = 1;  ///< a checkpoint every N steps (0: none; before a failure stop always)

  /// The interior-point method's settings for each step.
  Settings ipm;
  /// Whether a step whose conic problem ends AlmostSolved (optimal only within the IPM's
  /// reduced tolerances: its progress stalled) is accepted. true (default): accepted, counted
  /// in the summary (RunSummary::almost_solved_steps, summary.json) and marked in its record's
  /// status; false: treated as a failed solve, so the step is retried with half the step.
  bool accept_almost_solved = true;
  /// Whether the free boundary vertices take, after each step, the volume its quadratic
  /// displacement swept between them (pfem/boundary_volume.hpp): the straight elements each
  /// step goes on with drop it otherwise, 0.3% of the volume a step on a coarse Bingham slump.
  bool conserve_boundary_volume = true;
  /// A step whose solve fails is retried with half the step, at most this many times (0..20);
  /// after that many halvings the run stops with an Error and the last good checkpoint.
  int max_step_halvings = 4;
  /// After a halving, this many successful steps at the reduced dt before it is doubled again
  /// (towards dt).
  int steps_before_growth = 3;
  /// Re-solves of one step for nodes that crossed a wall without having been contact
  /// candidates (each adds them), 0..20.
  int max_contact_passes = 5;

  /// Stop at rest: once the kinetic energy has stayed below rest_fraction times its peak for
  /// rest_steps consecutive steps (0 steps: never stop at rest). rest_fraction in (0, 1).
  double rest_fraction = 1e-4;
  int rest_steps = 0;  ///< see rest_fraction

  /// No progress line on the terminal.
  bool quiet = false;

  /// Throws Error naming the first field outside its allowed range.
  void validate() const {
    if (!(dt > 0) || !std::isfinite(dt)) detail::throw_invalid("SimulationSettings.dt", dt, "> 0 [s]");
    if (!(theta1 >= 0.5 && theta1 <= 1))
      detail::throw_invalid("SimulationSettings.theta1", theta1, "in [0.5, 1]");
    if (!(theta2 >= 0.5 && theta2 <= 1))
      detail::throw_invalid("SimulationSettings.theta2", theta2, "in [0.5, 1]");
    if (corrector_passes < 1 || corrector_passes > 50)
      detail::throw_invalid("SimulationSettings.corrector_passes", corrector_passes, "1..50");
    if (!(alpha > 0) || !std::isfinite(alpha))
      detail::throw_invalid("SimulationSettings.alpha", alpha, "a finite number > 0 (1.2-1.6 usual)");
    if (!(characteristic_length >= 0) || !std::isfinite(characteristic_length))
      detail::throw_invalid("SimulationSettings.characteristic_length", characteristic_length,
                            ">= 0 [m] (0: from the initial mesh)");
    if (remesh_interval < 0)
      detail::throw_invalid("SimulationSettings.remesh_interval", remesh_interval,
                            ">= 0 (0: never remesh)");
    remesh.validate();
    if (name.empty() || name.find('/') != std::string::npos)
      detail::throw_invalid("SimulationSettings.name", name, "a non-empty file name without '/'");
    if (output_interval < 0)
      detail::throw_invalid("SimulationSettings.output_interval", output_interval, ">= 0");
    if (checkpoint_interval < 0)
      detail::throw_invalid("SimulationSettings.checkpoint_interval", checkpoint_interval, ">= 0");
    ipm.validate();
    if (max_step_halvings < 0 || max_step_halvings > 20)
      detail::throw_invalid("SimulationSettings.max_step_halvings", max_step_halvings, "0..20");
    if (steps_before_growth < 1)
      detail::throw_invalid("SimulationSettings.steps_before_growth", steps_before_growth, ">= 1");
    if (max_contact_passes < 0 || max_contact_passes > 20)
      detail::throw_invalid("SimulationSettings.max_contact_passes", max_contact_passes, "0..20");
    if (!(rest_fraction > 0 && rest_fraction < 1))
      detail::throw_invalid("SimulationSettings.rest_fraction", rest_fraction, "in (0, 1)");
    if (rest_steps < 0)
      detail::throw_invalid("SimulationSettings.rest_steps", rest_steps, ">= 0 (0: never stop at rest)");
  }

  /// The step settings of one step of length `step_dt`.
  StepSettings step_settings(double step_dt) const {
    StepSettings s;
    s.dt = step_dt;
    s.theta1 = theta1;
    s.theta2 = theta2;
    s.inertia = true;
    s.geometry = geometry;
    s.corrector_passes = corrector_passes;
    return s;
  }
};

}  // namespace coneflow
