// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Interior-point settings: each default stands next to its field.

#include <cmath>
#include <limits>

#include "coneflow/core/error.hpp"

namespace coneflow {

/// Which Newton-system solver the interior-point method uses.
enum class KktMethod {
  Automatic,  ///< Condensed when the problem carries a BlockStructure, Generic otherwise
  Generic,    ///< quasi-definite LDL' of the full sparse KKT matrix: any problem
  Condensed   ///< per-block condensation onto an SPD Schur complement factored by a LinearBackend
};

/// How the condensed path's backend runs its triangular solves (backends with a parallel solve,
/// e.g. backend::Supernodal::set_parallel_solve; others always solve serially).
enum class TriangularSolve {
  Automatic,  ///< time 3 serial and 3 parallel solves of the first factor, keep the faster
  Serial,     ///< always serial
  Parallel    ///< always the subtree-parallel solve (serial on one thread)
};

/// Settings of the interior-point method. Tolerances are relative to the problem's data norms
/// after equilibration, as in Clarabel.
struct Settings {
  int max_iterations = 200;                                      ///< iteration cap
  double time_limit_s = std::numeric_limits<double>::infinity();  ///< wall-clock cap, seconds
  bool verbose = false;                                          ///< print one line per iteration

  double tol_gap_abs = 1e-8;      ///< absolute duality gap |x's + ...| for Solved
  double tol_gap_rel = 1e-8;      ///< duality gap relative to the objective's magnitude
  double tol_feas = 1e-8;         ///< relative primal and dual residuals for Solved
  double tol_infeas_abs = 1e-8;   ///< absolute threshold of infeasibility certificates
  double tol_infeas_rel = 1e-8;   ///< relative threshold of infeasibility certificates
  double tol_ktratio = 1e-6;      ///< kappa/tau below which a solution (not a certificate) is near
  double reduced_tol_gap_abs = 5e-5;     ///< 'Almost' statuses: gap
  double reduced_tol_gap_rel = 5e-5;     ///< 'Almost' statuses: relative gap
  double reduced_tol_feas = 1e-4;        ///< 'Almost' statuses: residuals
  double reduced_tol_infeas_abs = 5e-5;  ///< 'Almost' statuses: certificates
  double reduced_tol_infeas_rel = 5e-5;  ///< 'Almost' statuses: certificates
  double reduced_tol_ktratio = 1e-4;     ///< 'Almost' statuses: kappa/tau

  double max_step_fraction = 0.99;  ///< fraction of the step to the cone boundary taken
  /// Gondzio's multiple centrality correctors per iteration: each is one more KKT solve with the
  /// iteration's factor (refined like the corrector), tried while the step is below 1 and kept
  /// only if it lengthens the step. Pays where a factorisation costs many solves (see
  /// docs/performance.md for the measured trade-off); 0 = Mehrotra's predictor-corrector only.
  int centrality_correctors = 0;
  /// How much longer a step a centrality corrector aims at (Gondzio's delta): the trial point is
  /// at min(1, alpha + this) along the current direction.
  double centrality_step_increase = 0.1;
  double min_step_length = 1e-8;    ///< below this the method stops with InsufficientProgress

  bool equilibrate_enable = true;        ///< Ruiz equilibration of [P A'; A 0]
  int equilibrate_max_iter = 10;         ///< Ruiz passes
  double equilibrate_min_scaling = 1e-4; ///< clamp of a single pass's scaling
  double equilibrate_max_scaling = 1e4;  ///< clamp of a single pass's scaling

  double static_regularization_constant = 1e-8;       ///< delta added to the KKT diagonal
  double static_regularization_proportional = 4.9e-32; ///< extra delta as a multiple of max|diag|^2 (eps^2)
  bool iterative_refinement_enable = true;             ///< refine every KKT solve
  double iterative_refinement_reltol = 1e-13;          ///< stop when |r| <= abstol + reltol |rhs|
  double iterative_refinement_abstol = 1e-12;          ///< stop when |r| <= abstol + reltol |rhs|
  /// Also stop refining when |r| <= this x max(mu, |rx|, |rz|) of the current iterate (scaled
  /// space): early iterations need no more accuracy than that. 0 = the absolute floor only.
  double iterative_refinement_progress_fraction = 1e-4;
  int iterative_refinement_max_iter = 10;              ///< refinement sweeps per solve
  double iterative_refinement_stop_ratio = 5.0;        ///< stop when a sweep gains less than this

  KktMethod kkt_method = KktMethod::Automatic;  ///< Newton-system solver
  /// Triangular solves of the condensed path's backend; Info::triangular_solve says what ran.
  TriangularSolve triangular_solve = TriangularSolve::Automatic;

  /// Throws Error naming the first field outside its allowed range.
  void validate() const {
    auto positive = [](const char* field, double v) {
      if (!(v > 0) || !std::isfinite(v))
        detail::throw_invalid(std::string("Settings.") + field, v, "a finite number > 0");
    };
    if (max_iterations < 1)
      detail::throw_invalid("Settings.max_iterations", max_iterations, "an integer >= 1");
    if (!(time_limit_s > 0))
      detail::throw_invalid("Settings.time_limit_s", time_limit_s, "> 0 (infinity for none)");
    positive("tol_gap_abs", tol_gap_abs);
    positive("tol_gap_rel", tol_gap_rel);
    positive("tol_feas", tol_feas);
    positive("tol_infeas_abs", tol_infeas_abs);
    positive("tol_infeas_rel", tol_infeas_rel);
    positive("tol_ktratio", tol_ktratio);
    positive("reduced_tol_gap_abs", reduced_tol_gap_abs);
    positive("reduced_tol_gap_rel", reduced_tol_gap_rel);
    positive("reduced_tol_feas", reduced_tol_feas);
    positive("reduced_tol_infeas_abs", reduced_tol_infeas_abs);
    positive("reduced_tol_infeas_rel", reduced_tol_infeas_rel);
    positive("reduced_tol_ktratio", reduced_tol_ktratio);
    if (!(max_step_fraction > 0 && max_step_fraction < 1))
      detail::throw_invalid("Settings.max_step_fraction", max_step_fraction, "in (0, 1)");
    positive("min_step_length", min_step_length);
    if (centrality_correctors < 0 || centrality_correctors > 10)
      detail::throw_invalid("Settings.centrality_correctors", centrality_correctors,
                            "an integer in [0, 10]");
    if (!(centrality_step_increase > 0 && centrality_step_increase <= 1))
      detail::throw_invalid("Settings.centrality_step_increase", centrality_step_increase,
                            "in (0, 1]");
    if (equilibrate_max_iter < 0)
      detail::throw_invalid("Settings.equilibrate_max_iter", equilibrate_max_iter, ">= 0");
    positive("equilibrate_min_scaling", equilibrate_min_scaling);
    if (!(equilibrate_max_scaling >= equilibrate_min_scaling) || !std::isfinite(equilibrate_max_scaling))
      detail::throw_invalid("Settings.equilibrate_max_scaling", equilibrate_max_scaling,
                            "finite and >= equilibrate_min_scaling");
    if (!(static_regularization_constant >= 0) || !std::isfinite(static_regularization_constant))
      detail::throw_invalid("Settings.static_regularization_constant",
                            static_regularization_constant, "finite and >= 0");
    if (!(static_regularization_proportional >= 0))
      detail::throw_invalid("Settings.static_regularization_proportional",
                            static_regularization_proportional, ">= 0");
    positive("iterative_refinement_reltol", iterative_refinement_reltol);
    positive("iterative_refinement_abstol", iterative_refinement_abstol);
    if (!(iterative_refinement_progress_fraction >= 0 && iterative_refinement_progress_fraction < 1))
      detail::throw_invalid("Settings.iterative_refinement_progress_fraction",
                            iterative_refinement_progress_fraction, "in [0, 1)");
    if (iterative_refinement_max_iter < 0)
      detail::throw_invalid("Settings.iterative_refinement_max_iter", iterative_refinement_max_iter,
                            ">= 0");
    positive("iterative_refinement_stop_ratio", iterative_refinement_stop_ratio);
  }
};

}  // namespace coneflow
