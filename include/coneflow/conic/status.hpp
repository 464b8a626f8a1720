// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// The outcome of an interior-point solve.

#include <string>

namespace coneflow {

/// Why the interior-point method stopped.
enum class Status {
  Unsolved,                ///< solve() has not run
  Solved,                  ///< optimal within Settings' tolerances
  AlmostSolved,            ///< optimal within the reduced tolerances only (progress stalled)
  PrimalInfeasible,        ///< a certificate z: A'z = 0, b'z < 0, z in K* was found
  DualInfeasible,          ///< a certificate x: Px = 0, q'x < 0, -Ax in K was found (unbounded)
  AlmostPrimalInfeasible,  ///< the primal certificate holds to the reduced tolerances only
  AlmostDualInfeasible,    ///< the dual certificate holds to the reduced tolerances only
  MaxIterations,           ///< Settings::max_iterations reached
  MaxTime,                 ///< Settings::time_limit_s reached
  NumericalError,          ///< the KKT system could not be factored or solved accurately
  InsufficientProgress     ///< steps became too short to make progress
};

/// Stable lowercase name of a status, as printed in JSON reports (`optimal` for Solved).
inline std::string to_string(Status status) {
  switch (status) {
    case Status::Unsolved: return "unsolved";
    case Status::Solved: return "optimal";
    case Status::AlmostSolved: return "almost_optimal";
    case Status::PrimalInfeasible: return "primal_infeasible";
    case Status::DualInfeasible: return "dual_infeasible";
    case Status::AlmostPrimalInfeasible: return "almost_primal_infeasible";
    case Status::AlmostDualInfeasible: return "almost_dual_infeasible";
    case Status::MaxIterations: return "max_iterations";
    case Status::MaxTime: return "max_time";
    case Status::NumericalError: return "numerical_error";
    case Status::InsufficientProgress: return "insufficient_progress";
  }
  return "unknown";
}

}  // namespace coneflow
