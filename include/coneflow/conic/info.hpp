// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// What an interior-point solve reports: status, iterations, residuals, gap, objective, times.

#include <cstddef>
#include <cstdio>
#include <string>

#include "coneflow/conic/status.hpp"

namespace coneflow {

/// Report of one solve, measured on the unscaled problem. Residuals are relative to the terms
/// they balance: primal |Ax + s - b| / max(|A||x|, |s|, |b|), dual |Px + A'z + q| /
/// max(|P||x|, |A'||z|, |q|) (infinity norms, |.| entrywise); the gap is |primal - dual| /
/// max(1, min(|primal|, |dual|)).
struct Info {
  Status status = Status::Unsolved;  ///< how the solve ended
  int iterations = 0;                ///< interior-point iterations
  double primal_objective = 0;   ///< 1/2 x'Px + q'x + c (constant included)
  double dual_objective = 0;     ///< -1/2 x'Px - b'z + c
  double primal_residual = 0;    ///< relative primal residual (see above)
  double dual_residual = 0;      ///< relative dual residual (see above)
  double gap = 0;                ///< |primal - dual| / max(1, min(|primal|, |dual|))
  double solve_time_s = 0;       ///< everything inside solve()
  double setup_time_s = 0;       ///< equilibration, pattern and symbolic analysis
  double assemble_time_s = 0;    ///< KKT values (condensation, Schur assembly)
  double factor_time_s = 0;      ///< numeric factorisations
  double kkt_solve_time_s = 0;   ///< the KKT solves with the factor (incl. refinement sweeps), not residuals
  /// Of kkt_solve_time_s, the condensed path's solves with the factor of S (the LinearBackend's
  /// triangular solves); the rest of it is the two passes over the blocks. 0 on the generic path.
  double kkt_triangular_time_s = 0;
  /// KKT residuals (of the solves and their refinement) and termination tests: the passes over
  /// A and P and the arithmetic done in them (conic/product_pass.hpp). Outside the four times
  /// above; the rest of solve_time_s is the cones' operations and the loop's vector arithmetic.
  double residual_time_s = 0;
  int factorizations = 0;        ///< numeric factorisations performed
  /// Newton-system solves with the factor before refinement: 3 per iteration (constant system,
  /// predictor, corrector) + the start. Refinement runs on the start and on the two combined
  /// directions (the constant system only to 1e-4 relative); each sweep is one more solve with
  /// the factor.
  int kkt_solves = 0;
  int refinement_sweeps = 0;     ///< iterative-refinement sweeps (one factor solve each)
  /// Centrality-corrector directions computed (Settings::centrality_correctors), each one more
  /// refined KKT solve with the iteration's factor (also counted in kkt_solves).
  int corrector_solves = 0;
  int correctors_accepted = 0;  ///< of corrector_solves, those whose longer step was kept
  /// Switches from the condensed to the generic KKT path during this solve (0 or 1; only with
  /// KktMethod::Automatic): the condensed factorisation failed, or its refined KKT residual stayed
  /// above 1e-6 relative for 3 iterations. The solve continued from the current iterate.
  int kkt_fallbacks = 0;
  int kkt_fallback_iteration = -1;  ///< iteration at which it switched (-1: none; 0: the start)
  std::string kkt_method;        ///< "generic", "condensed/<backend>" or "condensed/<b> -> generic"
  /// The condensed path's triangular-solve mode (Settings::triangular_solve): "serial (set)",
  /// "parallel (set)", "serial (timed)" / "parallel (timed)" (Automatic: the faster of the
  /// trial solves was kept), "serial (one thread)", "trial unfinished" (fewer than 6 solves),
  /// "serial (backend has no parallel solve)", or "" on the generic path.
  std::string triangular_solve;
  /// Bytes of the condensed path's per-block dense matrices (KktMethod::Condensed or Automatic;
  /// 0 on the generic path). Each of a KKT solve's two passes over the blocks reads about half
  /// of them (the factors, not the copies of P and A); free groups with equal P and E values (a
  /// mass matrix's displacement components) are stored once.
  std::size_t condensed_block_bytes = 0;
  /// Memory traffic in bytes, counted from the sizes of what each pass reads and writes (not
  /// measured): the condensed KKT solves' two passes over the blocks per solve
  /// (`kkt_block_time` = kkt_solve_time_s - kkt_triangular_time_s); the backend's triangular
  /// solves (stored factor, forward and backward; 0 on the generic path and for a backend that
  /// does not report its factor's size); the residual passes over A and P with their vectors
  /// (residual_time_s). Divided by the matching times they give each pass's rate, to set against
  /// the machine's memory read rate (bench/step, docs/performance.md).
  double block_pass_bytes = 0;
  double triangular_bytes = 0;  ///< see block_pass_bytes
  double residual_bytes = 0;    ///< see block_pass_bytes

  /// One line: status, iterations, objective, residuals, gap and the time split.
  std::string brief_report() const {
    char line[512];
    std::snprintf(line, sizeof line,
                  "%s in %d iterations: objective %.10g, primal residual %.2e, dual residual "
                  "%.2e, gap %.2e; %.3f s (setup %.3f, assemble %.3f, factor %.3f, solve %.3f) "
                  "[%s%s%s]",
                  to_string(status).c_str(), iterations, primal_objective, primal_residual,
                  dual_residual, gap, solve_time_s, setup_time_s, assemble_time_s, factor_time_s,
                  kkt_solve_time_s, kkt_method.c_str(), triangular_solve.empty() ? "" : ", ",
                  triangular_solve.c_str());
    return line;
  }
};

}  // namespace coneflow
