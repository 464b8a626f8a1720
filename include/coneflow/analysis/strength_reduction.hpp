// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Shear strength reduction: the reduced material (c/RF, tan phi/RF) of any frictional yield
/// cone, and the factor of safety of a body under gravity found two ways, by the feasibility of
/// the static elastoplastic problem and by the limit-analysis multiplier of gravity.

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <type_traits>
#include <vector>

#include "coneflow/analysis/limit_analysis.hpp"
#include "coneflow/core/timer.hpp"
#include "coneflow/fem/incremental_solver.hpp"
#include "coneflow/fem/loads.hpp"
#include "coneflow/material/frictional_strength.hpp"

namespace coneflow {

/// The material `material` with its strength reduced by the factor rf > 0 (paper eq. 48):
/// c' = c / rf, tan phi' = tan phi / rf, and the dilation likewise, tan psi' = tan psi / rf (so
/// psi' <= phi' still holds and psi = 0 stays 0; psi = phi stays associated). Elasticity (E, nu)
/// is kept. Works for every cone built on FrictionalStrength: DruckerPrager<Fit> and MohrCoulomb
/// (constructor (E, nu, c, phi, psi)) and Tresca (constructor (E, nu, s_u): s_u / rf). rf < 1
/// strengthens. `associated`: return the associated cone (psi' = phi') whatever psi is (what limit
/// analysis needs: it has no flow rule, its cones are the yield surface). Throws Error for rf not
/// finite and > 0.
template <class Yield>
Yield reduce_strength(const Yield& material, double rf, bool associated = false) {
  static_assert(
      std::is_base_of<detail::FrictionalElasticity, Yield>::value,
      "reduce_strength needs a frictional yield cone (DruckerPrager, MohrCoulomb, Tresca)");
  if (!(std::isfinite(rf) && rf > 0))
    detail::throw_invalid("strength reduction factor RF", rf, "finite and > 0");
  const FrictionalStrength& s = material.strength();
  const double c = s.cohesion / rf;
  if constexpr (std::is_constructible<Yield, double, double, double, double, double>::value) {
    const double phi = std::atan(std::tan(s.friction) / rf);
    // Associated stays exactly associated (no rounding of atan(tan(x)) between phi and psi).
    const double psi = associated || s.associated() ? phi : std::atan(std::tan(s.dilation) / rf);
    return Yield(material.young(), material.poisson(), c, phi, psi);
  } else {
    static_assert(
        std::is_constructible<Yield, double, double, double>::value,
        "reduce_strength: the cone needs a constructor (E, nu, c, phi, psi) or (E, nu, c)");
    return Yield(material.young(), material.poisson(), c);
  }
}

/// How a trial reduction factor turned out.
enum class TrialOutcome {
  Stable,       ///< the body carries gravity (feasible static problem; multiplier >= 1)
  Unstable,     ///< it does not (an infeasibility certificate; multiplier < 1)
  Undetermined  ///< the solver gave no verdict (iteration/time cap, stalled, numerical error)
};

/// Stable lowercase name of an outcome, for reports and JSON ("stable", "unstable",
/// "undetermined").
inline const char* to_string(TrialOutcome o) {
  switch (o) {
    case TrialOutcome::Stable:
      return "stable";
    case TrialOutcome::Unstable:
      return "unstable";
    case TrialOutcome::Undetermined:
      return "undetermined";
  }
  return "unknown";
}

/// One trial of a strength-reduction search.
struct StrengthReductionTrial {
  double rf = 0;  ///< reduction factor tried [-]
  TrialOutcome outcome = TrialOutcome::Undetermined;  ///< what the trial decided
  Status status = Status::Unsolved;  ///< the (last) conic solve's status
  double multiplier = 0;             ///< limit method: lambda(rf) [-]; 0 otherwise
  int solves = 0;                    ///< conic solves of this trial (retries, load steps)
  int iterations = 0;                ///< interior-point iterations, summed
  double seconds = 0;                ///< wall time of the trial [s]
};

/// Settings of factor_of_safety_feasibility() and factor_of_safety_limit().
struct StrengthReductionSettings {
  double rf_start = 1.0;  ///< first trial [-]
  double rf_min = 0.05;   ///< the search never goes below ... [-]
  double rf_max = 50.0;   ///< ... or above (a FOS outside is reported not converged) [-]
  /// The search stops when the bracket [stable, unstable] has rf_unstable / rf_stable - 1 <=
  /// tolerance (both methods), or (limit method) when |lambda - 1| <= tolerance.
  double tolerance = 2e-3;
  int max_trials = 40;  ///< at most this many trials
  /// Feasibility method: gravity applied in this many static load steps (1: at once). With
  /// associated flow the answer does not depend on the path (feasibility is a property of the
  /// yield cones alone), so 1 is exact; non-associated cones follow the previous stress
  /// (Krabbenhoft et al. 2012, as DruckerPrager does), so their result depends on the steps.
  int load_steps = 1;
  /// Feasibility method: static steps at full gravity after the ramp (0: none). Each re-solves
  /// equilibrium with the cones of a non-associated material rebuilt at the last stress, so the
  /// friction carried is that of the stress gravity produces, not of the ramp's last step
  /// (fixed-point iterations of the non-associated cone). No effect on associated cones.
  int hold_steps = 0;
  /// Growth factor of RF while no bracket is found (the search multiplies or divides by it).
  double growth = 2.0;
  /// A solve without a verdict is retried once with max_iterations times this factor; a
  /// second failure records the trial Undetermined and counts it as unstable (the search then
  /// errs on the safe side: the FOS reported can only be lower).
  int retry_iteration_factor = 4;
  Settings solver;  ///< interior-point settings of every solve

  /// Throws Error naming the first field out of range.
  void validate() const {
    if (!(rf_min > 0 && rf_min < rf_max && std::isfinite(rf_max)))
      throw Error(detail::concat("StrengthReductionSettings rf_min = ", rf_min,
                                 ", rf_max = ", rf_max, ": need 0 < rf_min < rf_max < infinity"));
    if (!(rf_start >= rf_min && rf_start <= rf_max))
      detail::throw_invalid("StrengthReductionSettings.rf_start", rf_start,
                            detail::concat("in [rf_min, rf_max] = [", rf_min, ", ", rf_max, "]"));
    if (!(tolerance > 0 && tolerance < 0.5))
      detail::throw_invalid("StrengthReductionSettings.tolerance", tolerance, "in (0, 0.5)");
    if (max_trials < 2 || max_trials > 1000)
      detail::throw_invalid("StrengthReductionSettings.max_trials", max_trials, "2..1000");
    if (load_steps < 1 || load_steps > 1000)
      detail::throw_invalid("StrengthReductionSettings.load_steps", load_steps, "1..1000");
    if (hold_steps < 0 || hold_steps > 1000)
      detail::throw_invalid("StrengthReductionSettings.hold_steps", hold_steps, "0..1000");
    if (!(growth > 1.001 && growth <= 100))
      detail::throw_invalid("StrengthReductionSettings.growth", growth, "in (1.001, 100]");
    if (retry_iteration_factor < 1 || retry_iteration_factor > 100)
      detail::throw_invalid("StrengthReductionSettings.retry_iteration_factor",
                            retry_iteration_factor, "1..100");
  }
};

/// The factor of safety found by a strength-reduction search.
struct StrengthReductionResult {
  double fos = 0;          ///< factor of safety [-] (see the functions for how it is placed)
  double rf_stable = 0;    ///< largest RF found stable (0: none) [-]
  double rf_unstable = 0;  ///< smallest RF found unstable (0: none) [-]
  bool converged = false;  ///< the stopping test of StrengthReductionSettings::tolerance was met
  int solves = 0;          ///< conic solves in all (retries and load steps included)
  int undetermined = 0;    ///< trials without a verdict (counted as unstable)
  std::vector<StrengthReductionTrial> trials;  ///< the bracket history, in order
  /// The slip surface, one value per element, normalised to a unit maximum: the feasibility
  /// method's equivalent plastic strain (mean over the element's stress nodes) at rf_stable,
  /// the limit method's mechanism speed (mean of |v| over the element's nodes) at the trial
  /// nearest lambda = 1. Empty if no trial gave one.
  std::vector<double> slip;
  double slip_scale = 0;   ///< the maximum the slip field was divided by (strain [-] or 1)
  double wall_time_s = 0;  ///< the whole search [s]
};

namespace detail {

inline bool solved_status(Status s) { return s == Status::Solved || s == Status::AlmostSolved; }

/// The verdict of a static step's status. Only a certificate counts as "unstable": the IPM's
/// homogeneous embedding returns PrimalInfeasible when it found z with A'z = 0, b'z < 0 (to the
/// certificate tolerances), i.e. a velocity field compatible with the supports on which
/// gravity's work beats anything the cones can dissipate: a collapse mechanism, a proof. An
/// iteration or time cap, a stall or a numerical failure proves nothing and is Undetermined.
inline TrialOutcome feasibility_outcome(Status s) {
  if (solved_status(s)) return TrialOutcome::Stable;
  if (s == Status::PrimalInfeasible || s == Status::AlmostPrimalInfeasible)
    return TrialOutcome::Unstable;
  return TrialOutcome::Undetermined;
}

/// Bookkeeping shared by both searches: the bracket and the stopping test.
struct RfBracket {
  double stable = 0, unstable = 0;  // 0: not found yet
  void add(double rf, TrialOutcome o) {
    if (o == TrialOutcome::Stable) {
      stable = std::max(stable, rf);
    } else if (unstable == 0 || rf < unstable) {
      unstable = rf;  // Undetermined counts as unstable (the safe side)
    }
  }
  bool closed() const { return stable > 0 && unstable > 0; }
  bool narrow(double tol) const { return closed() && unstable / stable - 1 <= tol; }
  /// Whether the search has left [lo, hi] without closing: stable at hi or unstable at lo.
  bool out_of_range(double lo, double hi) const {
    return !closed() && (stable >= hi || (unstable > 0 && unstable <= lo));
  }
  /// Next RF while not closed: double or halve, within [lo, hi]; bisection once closed.
  double next(double lo, double hi, double growth) const {
    if (closed()) return 0.5 * (stable + unstable);
    if (stable > 0) return std::min(hi, growth * stable);
    return std::max(lo, unstable / growth);
  }
};

/// Mean of a per-node value over each element's nodes, normalised to a unit maximum.
template <class Order>
std::vector<double> element_mean_speed(const FeSpace<Order>& space, const Vector& v,
                                       double& scale) {
  std::vector<double> out(static_cast<std::size_t>(space.num_elements()), 0.0);
  double peak = 0;
  for (Index e = 0; e < space.num_elements(); ++e) {
    const auto& nodes = space.elements[static_cast<std::size_t>(e)];
    double s = 0;
    for (Index n : nodes) s += v.segment<3>(3 * n).norm();
    out[static_cast<std::size_t>(e)] = s / static_cast<double>(nodes.size());
    peak = std::max(peak, out[static_cast<std::size_t>(e)]);
  }
  scale = peak;
  if (peak > 0)
    for (double& x : out) x /= peak;
  return out;
}

}  // namespace detail

/// Factor of safety by bisection on RF with the feasibility of the static elastoplastic problem
/// under gravity as the test (the paper's method, section 5.3): for each trial RF the body,
/// stress-free, with the reduced material reduce_strength(material, RF), takes the body force
/// `body_force` [N/m^3] (e.g. (0, 0, -rho g)) in StrengthReductionSettings::load_steps static
/// steps (IncrementalSolver, inertia off, elastic on, small strain: every step on the initial
/// geometry; then hold_steps at full gravity) with the supports `bc` (increments ignored).
/// Non-associated flow (psi < phi) is the material's: each step's cone has the plastic potential's
/// slope and the yield surface's strength at the previous step's mean stress (DruckerPrager's class
/// comment), so use load_steps > 1 and hold_steps > 0 (the first step from a stress-free body has
/// no friction to draw on). Solved -> Stable; an infeasibility certificate -> Unstable; anything
/// else is retried once with more iterations, then Undetermined (see feasibility_outcome above and
/// StrengthReductionSettings::retry_iteration_factor). The search doubles or halves RF from
/// rf_start until a stable and an unstable RF bracket the FOS, then bisects; fos is the
/// bracket's midpoint. The slip field is the equivalent plastic strain of the stable trial
/// with the largest RF.
template <class Order, class Yield, class Backend = backend::Default>
StrengthReductionResult factor_of_safety_feasibility(
    const FeSpace<Order>& space, const Yield& material, const DirichletConditions& bc,
    const Eigen::Vector3d& body_force, const StrengthReductionSettings& settings = {}) {
  settings.validate();
  if (!body_force.allFinite() || body_force.isZero(0))
    throw Error("factor_of_safety_feasibility: body_force must be finite and non-zero [N/m^3]");
  Timer timer;
  StrengthReductionResult result;
  detail::RfBracket bracket;
  DirichletConditions fixed = bc;
  fixed.increment.setZero();
  StepSettings step;
  step.inertia = false;
  step.elastic = true;
  double rf = settings.rf_start;
  for (int trial = 0; trial < settings.max_trials; ++trial) {
    Timer trial_timer;
    StrengthReductionTrial t;
    t.rf = rf;
    std::vector<double> slip;
    double slip_scale = 0;
    for (int attempt = 0; attempt < 2; ++attempt) {
      Settings ipm = settings.solver;
      if (attempt == 1) ipm.max_iterations *= settings.retry_iteration_factor;
      IncrementalSolver<Order, Yield, Backend> solver(space, reduce_strength(material, rf));
      solver.dirichlet() = fixed;
      solver.set_objective_stress_update(false);  // small strain: no rotation of the stress
      t.outcome = TrialOutcome::Stable;
      const int steps = settings.load_steps + settings.hold_steps;
      for (int k = 1; k <= steps && t.outcome == TrialOutcome::Stable; ++k) {
        const int applied = std::min(k, settings.load_steps);
        solver.set_body_force(body_force * (static_cast<double>(applied) / settings.load_steps));
        const StepReport report = solver.step(step, 1.0, ipm);
        ++t.solves;
        t.iterations += report.info.iterations;
        t.status = report.info.status;
        t.outcome = report.advanced ? TrialOutcome::Stable
                                    : detail::feasibility_outcome(report.info.status);
        // Small-strain analysis: every step is solved on the initial geometry. IncrementalSolver
        // moves the nodes by the step's displacement, and with non-associated cones a step near
        // collapse can return plastic displacements of the order of the slope (a solution, not a
        // proof of collapse), which would fold the mesh for the next step.
        solver.space() = space;
      }
      if (t.outcome == TrialOutcome::Stable) {
        const auto& eps = solver.equivalent_plastic_strain();
        slip.assign(eps.size(), 0.0);
        for (std::size_t e = 0; e < eps.size(); ++e) {
          slip[e] = eps[e].mean();
          slip_scale = std::max(slip_scale, slip[e]);
        }
      }
      if (t.outcome != TrialOutcome::Undetermined) break;
    }
    t.seconds = trial_timer.seconds();
    result.solves += t.solves;
    if (t.outcome == TrialOutcome::Undetermined) ++result.undetermined;
    if (t.outcome == TrialOutcome::Stable && rf >= bracket.stable) {
      if (slip_scale > 0)
        for (double& x : slip) x /= slip_scale;
      result.slip = std::move(slip);
      result.slip_scale = slip_scale;
    }
    bracket.add(rf, t.outcome);
    result.trials.push_back(t);
    if (bracket.narrow(settings.tolerance)) {
      result.converged = true;
      break;
    }
    if (bracket.out_of_range(settings.rf_min, settings.rf_max)) break;
    rf = bracket.next(settings.rf_min, settings.rf_max, settings.growth);
  }
  result.rf_stable = bracket.stable;
  result.rf_unstable = bracket.unstable;
  result.fos = bracket.closed() ? 0.5 * (bracket.stable + bracket.unstable)
                                : (bracket.stable > 0 ? bracket.stable : bracket.unstable);
  result.wall_time_s = timer.seconds();
  return result;
}

/// Factor of safety as the RF at which the limit-analysis multiplier of gravity is 1:
/// lambda(RF) = limit_analysis(space, reduce_strength(material, RF), bc, 0, gravity) with the
/// nodal forces of `body_force` [N/m^3] as the reference load. lambda falls with RF; for a
/// cohesive (Tresca) soil exactly as 1/RF, so the search is a secant on (ln RF, ln lambda),
/// whose first step from rf_start is exact there, safeguarded by the bracket [stable (lambda
/// >= 1), unstable (lambda < 1)] (a guess outside it is replaced by its midpoint). It stops
/// when |lambda - 1| <= tolerance (fos is then that trial's RF corrected by the local log-log
/// slope, RF lambda^(-1/s)) or when the bracket is narrower than tolerance (fos: the log-log
/// interpolation between its ends). The slip field is the mechanism's speed at the trial nearest
/// lambda = 1. The cones are always the associated ones (reduce_strength(material, RF, true)):
/// limit analysis has no flow rule.
template <class Order, class Yield, class Backend = backend::Default>
StrengthReductionResult factor_of_safety_limit(const FeSpace<Order>& space, const Yield& material,
                                               const DirichletConditions& bc,
                                               const Eigen::Vector3d& body_force,
                                               const StrengthReductionSettings& settings = {}) {
  settings.validate();
  if (!body_force.allFinite() || body_force.isZero(0))
    throw Error("factor_of_safety_limit: body_force must be finite and non-zero [N/m^3]");
  Timer timer;
  StrengthReductionResult result;
  detail::RfBracket bracket;
  const Vector gravity = assemble_body_force(space, body_force);
  const Vector none = Vector::Zero(space.num_dofs());
  // (ln rf, ln lambda) of the solved trials nearest each side, for the secant.
  double best_gap = std::numeric_limits<double>::infinity();
  double lo_x = 0, lo_y = 0, hi_x = 0, hi_y = 0;  // ln rf, ln lambda at the bracket ends
  double prev_x = 0, prev_y = 0;
  bool have_prev = false;
  double slope = -1;  // d ln lambda / d ln rf (Tresca: -1)
  double rf = settings.rf_start;
  for (int trial = 0; trial < settings.max_trials; ++trial) {
    Timer trial_timer;
    StrengthReductionTrial t;
    t.rf = rf;
    LimitAnalysisResult<Order> la;
    for (int attempt = 0; attempt < 2; ++attempt) {
      Settings ipm = settings.solver;
      if (attempt == 1) ipm.max_iterations *= settings.retry_iteration_factor;
      la = limit_analysis<Order, Yield, Backend>(space, reduce_strength(material, rf, true), bc,
                                                 none, gravity, ipm);
      ++t.solves;
      t.iterations += la.info.iterations;
      t.status = la.info.status;
      if (detail::solved_status(la.info.status)) break;
    }
    t.seconds = trial_timer.seconds();
    result.solves += t.solves;
    const bool solved = detail::solved_status(t.status) && la.multiplier > 0;
    if (solved) {
      t.multiplier = la.multiplier;
      t.outcome = la.multiplier >= 1 ? TrialOutcome::Stable : TrialOutcome::Unstable;
    } else {
      t.outcome = TrialOutcome::Undetermined;
      ++result.undetermined;
    }
    bracket.add(rf, t.outcome);
    result.trials.push_back(t);
    const double x = std::log(rf);
    if (solved) {
      const double y = std::log(la.multiplier);
      if (std::abs(y) < best_gap) {
        best_gap = std::abs(y);
        result.slip = detail::element_mean_speed(space, la.mechanism, result.slip_scale);
      }
      if (t.outcome == TrialOutcome::Stable && rf == bracket.stable) {
        lo_x = x;
        lo_y = y;
      }
      if (t.outcome == TrialOutcome::Unstable && rf == bracket.unstable) {
        hi_x = x;
        hi_y = y;
      }
      if (have_prev && x != prev_x) {
        const double s = (y - prev_y) / (x - prev_x);
        if (s < 0 && std::isfinite(s)) slope = s;
      }
      prev_x = x;
      prev_y = y;
      have_prev = true;
      if (std::abs(la.multiplier - 1) <= settings.tolerance) {
        result.converged = true;
        result.fos = std::exp(x - y / slope);
        break;
      }
    }
    if (bracket.narrow(settings.tolerance)) {
      result.converged = true;
      break;
    }
    if (bracket.out_of_range(settings.rf_min, settings.rf_max)) break;
    // Secant step on ln lambda = 0 from the last solved trial, kept inside the bracket.
    double guess = have_prev ? std::exp(prev_x - prev_y / slope)
                             : bracket.next(settings.rf_min, settings.rf_max, settings.growth);
    guess = std::min(std::max(guess, settings.rf_min), settings.rf_max);
    if (bracket.closed()) {
      // Inside the bracket, else bisect (a secant that leaves it has lost the local slope).
      if (!(guess > bracket.stable && guess < bracket.unstable))
        guess = 0.5 * (bracket.stable + bracket.unstable);
    } else if (!have_prev) {
      guess = bracket.next(settings.rf_min, settings.rf_max, settings.growth);
    }
    rf = guess;
  }
  result.rf_stable = bracket.stable;
  result.rf_unstable = bracket.unstable;
  if (result.fos == 0) {
    if (bracket.closed() && hi_x != lo_x && lo_y != hi_y) {
      // Root of the straight line through the ends in (ln rf, ln lambda).
      result.fos = std::exp(lo_x - lo_y * (hi_x - lo_x) / (hi_y - lo_y));
    } else if (bracket.closed()) {
      result.fos = 0.5 * (bracket.stable + bracket.unstable);
    } else {
      result.fos = bracket.stable > 0 ? bracket.stable : bracket.unstable;
    }
  }
  result.wall_time_s = timer.seconds();
  return result;
}

}  // namespace coneflow
