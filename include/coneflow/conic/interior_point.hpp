// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// The primal-dual interior-point method: homogeneous embedding, Nesterov-Todd scaling, Mehrotra
/// predictor-corrector, quadratic objective native.

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "coneflow/conic/centrality_correction.hpp"
#include "coneflow/conic/cone_product.hpp"
#include "coneflow/conic/equilibration.hpp"
#include "coneflow/conic/info.hpp"
#include "coneflow/conic/kkt_condensed.hpp"
#include "coneflow/conic/kkt_generic.hpp"
#include "coneflow/conic/product_pass.hpp"
#include "coneflow/conic/problem.hpp"
#include "coneflow/conic/settings.hpp"
#include "coneflow/core/error.hpp"
#include "coneflow/core/timer.hpp"
#include "coneflow/linalg/default_backend.hpp"
#include "coneflow/linalg/page_buffer.hpp"
#include "coneflow/linalg/parallel_vector.hpp"

namespace coneflow {

/// Primal-dual solution of a ConicProblem: x (size n), slacks s and duals z (size m, in the
/// problem's own cones, rotated cones included), and the report. For a PrimalInfeasible status z
/// is the certificate (A'z = 0, b'z < 0); for DualInfeasible x is (Px = 0, -Ax in K, q'x < 0).
struct Solution {
  /// @var x
  /// The primal variables, size n = problem.variables() (the last iterate; the infeasibility
  /// certificate for DualInfeasible).
  /// @var s
  /// The slacks, size m = problem.rows(): A x + s = b with s in the cones.
  /// @var z
  /// The duals of A x + s = b, size m, in the dual cones (the problem's own: all are self-dual),
  /// the certificate for PrimalInfeasible.
  Vector x, s, z;
  Info info;  ///< the solver's report
};

namespace detail {

/// Huge-page advice (advise_huge_pages) for the index and value arrays of a compressed matrix
/// just sized and not yet written.
inline void advise_fresh_arrays(SparseMatrix& M) {
  const std::size_t nnz = static_cast<std::size_t>(M.nonZeros());
  advise_huge_pages(M.valuePtr(), nnz * sizeof(double));
  advise_huge_pages(M.innerIndexPtr(), nnz * sizeof(Index));
}

/// A copy of the compressed matrix A whose arrays are advised for huge pages before they are
/// written (A's operator= would allocate and copy in one go).
inline SparseMatrix fresh_copy(const SparseMatrix& A) {
  SparseMatrix C(A.rows(), A.cols());
  C.makeCompressed();
  C.resizeNonZeros(static_cast<Index>(A.nonZeros()));
  advise_fresh_arrays(C);
  std::copy(A.outerIndexPtr(), A.outerIndexPtr() + A.outerSize() + 1, C.outerIndexPtr());
  std::copy(A.innerIndexPtr(), A.innerIndexPtr() + A.nonZeros(), C.innerIndexPtr());
  std::copy(A.valuePtr(), A.valuePtr() + A.nonZeros(), C.valuePtr());
  return C;
}

/// Orthogonal, symmetric map taking a rotated second-order cone {2 t v >= ||u||^2} onto the
/// second-order cone: (t, v, u) -> ((t + v)/sqrt2, (t - v)/sqrt2, u). Applied to the rows of A and
/// b before solving, and to s and z after.
inline void rotate_cone_rows(const std::vector<ConeSpec>& cones, Vector& v) {
  Index offset = 0;
  const double r = 1 / std::sqrt(2.0);
  for (const ConeSpec& c : cones) {
    if (c.kind == ConeKind::RotatedSecondOrder) {
      const double a = v[offset], b = v[offset + 1];
      v[offset] = r * (a + b);
      v[offset + 1] = r * (a - b);
    }
    offset += c.rows();
  }
}

inline SparseMatrix rotate_cone_rows(const std::vector<ConeSpec>& cones, const SparseMatrix& A) {
  bool any = false;
  for (const ConeSpec& c : cones) any = any || c.kind == ConeKind::RotatedSecondOrder;
  if (!any) return A.isCompressed() ? fresh_copy(A) : SparseMatrix(A);
  std::vector<Triplet> t;
  Index offset = 0;
  const double r = 1 / std::sqrt(2.0);
  std::vector<char> rotated(static_cast<std::size_t>(A.rows()), 0);
  for (const ConeSpec& c : cones) {
    if (c.kind == ConeKind::RotatedSecondOrder) rotated[static_cast<std::size_t>(offset)] = 1;
    offset += c.rows();
  }
  for (Index i = 0; i < A.rows(); ++i) {
    if (rotated[static_cast<std::size_t>(i)]) {
      t.emplace_back(i, i, r);
      t.emplace_back(i, i + 1, r);
      t.emplace_back(i + 1, i, r);
      t.emplace_back(i + 1, i + 1, -r);
      ++i;
    } else {
      t.emplace_back(i, i, 1.0);
    }
  }
  SparseMatrix T(A.rows(), A.rows());
  T.setFromTriplets(t.begin(), t.end());
  SparseMatrix TA = T * A;
  TA.prune(0.0);
  return TA;
}

inline std::vector<ConeSpec> without_rotated_cones(std::vector<ConeSpec> cones) {
  for (ConeSpec& c : cones)
    if (c.kind == ConeKind::RotatedSecondOrder) c.kind = ConeKind::SecondOrder;
  return cones;
}

/// Full symmetric matrix from its upper triangle (entries below the diagonal of U are ignored,
/// explicit zeros dropped). One counting pass and one filling pass straight into the compressed
/// arrays: the expression form (upper + strict') built three temporaries of P's size, and fresh
/// memory is what setup pays for (docs/performance.md).
inline SparseMatrix symmetric_from_upper(const SparseMatrix& U, Index n) {
  SparseMatrix full(n, n);
  if (U.size() == 0) return full;
  full.makeCompressed();
  std::vector<Index> count(static_cast<std::size_t>(n) + 1, 0);
  for (Index j = 0; j < n; ++j)
    for (SparseMatrix::InnerIterator e(U, j); e; ++e) {
      if (e.row() > j || e.value() == 0) continue;
      ++count[static_cast<std::size_t>(j) + 1];
      if (e.row() < j) ++count[static_cast<std::size_t>(e.row()) + 1];
    }
  for (Index j = 0; j < n; ++j) count[static_cast<std::size_t>(j) + 1] += count[static_cast<std::size_t>(j)];
  full.resizeNonZeros(count[static_cast<std::size_t>(n)]);
  advise_fresh_arrays(full);
  std::copy(count.begin(), count.end(), full.outerIndexPtr());
  // Column j receives its upper entries (rows <= j, in order) while column j is visited, and its
  // mirrored lower entries (rows i > j) from the later columns i, in increasing i: sorted.
  Index* inner = full.innerIndexPtr();
  double* value = full.valuePtr();
  for (Index j = 0; j < n; ++j)
    for (SparseMatrix::InnerIterator e(U, j); e; ++e) {
      if (e.row() > j || e.value() == 0) continue;
      Index& pj = count[static_cast<std::size_t>(j)];
      inner[pj] = e.row();
      value[pj++] = e.value();
      if (e.row() < j) {
        Index& pi = count[static_cast<std::size_t>(e.row())];
        inner[pi] = j;
        value[pi++] = e.value();
      }
    }
  return full;
}

/// max |v_i| (NaN if any entry is NaN), over the threads on long vectors.
inline double inf_norm(const Vector& v) { return parallel_inf_norm(v); }

}  // namespace detail

/// The interior-point solver for one ConicProblem. Construction validates the data, maps rotated
/// cones, equilibrates and performs the symbolic analysis of the KKT system once; solve() runs
/// the iterations. The condensed KKT path factors its Schur complement with `Backend`
/// (docs/concepts/linear_backend.md); the generic path needs no backend.
///
/// The method is the homogeneous embedding of Clarabel (Goulart & Chen): iterates (x, s, z, tau,
/// kappa) with s, z in K, tau, kappa > 0 follow the central path of
///   P x + A'z + q tau = 0,   A x + s - b tau = 0,   q'x + b'z + kappa + x'Px/tau = 0,
/// so that tau -> 0 with kappa > 0 yields an infeasibility certificate instead of a breakdown.
template <class Backend = backend::Default>
class InteriorPointSolver {
 public:
  /// A solver of `problem` (copied and scaled; both it and `settings` are validated).
  InteriorPointSolver(const ConicProblem& problem, const Settings& settings = {})
      : settings_(settings) {
    Timer timer, phase;
    settings_.validate();
    problem.validate();
    setup_phase_s_[0] = phase.seconds();
    phase.restart();
    n_ = problem.variables();
    m_ = problem.rows();
    user_cones_ = problem.cones;
    cones_spec_ = detail::without_rotated_cones(problem.cones);
    // The matrices are kept once, scaled: the residuals and certificates of the original
    // problem are computed from them and the scalings (check_termination). Original q and b
    // (rotated cones mapped) are kept as well.
    // (Swapped in: Eigen 3.4's SparseMatrix has no move assignment, `Ps_ = f()` would copy.)
    {
      SparseMatrix full = detail::symmetric_from_upper(problem.P, n_);
      Ps_.swap(full);
      SparseMatrix rotated = detail::rotate_cone_rows(user_cones_, problem.A);
      As_.swap(rotated);
    }
    q_ = problem.q;
    b_ = problem.b;
    detail::rotate_cone_rows(user_cones_, b_);
    constant_ = problem.objective_constant;
    qs_ = q_;
    bs_ = b_;
    setup_phase_s_[1] = phase.seconds();
    phase.restart();
    use_condensed_ = settings_.kkt_method == KktMethod::Condensed ||
                     (settings_.kkt_method == KktMethod::Automatic && !problem.blocks.empty());
    if (use_condensed_) {
      if (problem.blocks.empty())
        throw Error(
            "Settings.kkt_method = Condensed needs ConicProblem.blocks (a BlockStructure); "
            "use Generic or Automatic for problems without one");
      detail::CondensedKkt<Backend>::check_structure(Ps_, As_, cones_spec_, problem.blocks);
    }
    setup_phase_s_[2] = phase.seconds();
    phase.restart();
    equil_.compute(Ps_, qs_, As_, bs_, cones_spec_, settings_);
    inv_d_ = equil_.D.cwiseInverse();
    inv_e_ = equil_.E.cwiseInverse();
    mq_ = -qs_;
    norm_qs_ = detail::inf_norm(qs_);
    norm_bs_ = detail::inf_norm(bs_);
    cones_ = detail::ConeProduct(cones_spec_);
    setup_phase_s_[3] = phase.seconds();
    phase.restart();

    if (use_condensed_) {
      condensed_ = std::make_unique<detail::CondensedKkt<Backend>>();
      condensed_->setup(Ps_, As_, cones_, problem.blocks);
      condensed_->set_triangular_solve(settings_.triangular_solve);
      // Automatic may leave the condensed path mid-solve (switch_to_generic); Condensed may not.
      may_fall_back_ = settings_.kkt_method == KktMethod::Automatic;
    } else {
      generic_ = std::make_unique<detail::GenericKkt>();
      generic_->setup(Ps_, As_, cones_);
    }
    setup_phase_s_[4] = phase.seconds();
    double max_diag = 0;
    for (Index j = 0; j < n_; ++j) max_diag = std::max(max_diag, std::abs(Ps_.coeff(j, j)));
    delta_ = settings_.static_regularization_constant +
             settings_.static_regularization_proportional * max_diag;
    setup_s_ = timer.seconds();
    if (settings_.verbose) {
      auto range = [](const Vector& v) {
        return v.size() ? std::make_pair(v.minCoeff(), v.maxCoeff()) : std::make_pair(1.0, 1.0);
      };
      const auto [d0, d1] = range(equil_.D);
      const auto [e0, e1] = range(equil_.E);
      std::printf("coneflow ipm: n = %d, m = %d, nnz(A) = %d, nnz(P) = %d, kkt %s\n"
                  "equilibration: D in [%.2e, %.2e], E in [%.2e, %.2e], c = %.2e, beta = %.2e, "
                  "delta = %.2e\n",
                  n_, m_, static_cast<int>(As_.nonZeros()), static_cast<int>(Ps_.nonZeros()),
                  use_condensed_ ? "condensed" : "generic", d0, d1, e0, e1, equil_.c, equil_.beta, delta_);
      std::printf("setup %.3f s: validate %.3f, copies %.3f, structure check %.3f, equilibrate %.3f, "
                  "kkt setup %.3f\n",
                  setup_s_, setup_phase_s_[0], setup_phase_s_[1], setup_phase_s_[2],
                  setup_phase_s_[3], setup_phase_s_[4]);
      if (condensed_) {
        const double* k = condensed_->setup_phase_seconds();
        std::printf("kkt setup: block structure %.3f, block matrices %.3f (%.1f MB), pattern of S "
                    "%.3f, symbolic analysis %.3f\n",
                    k[0], k[1], static_cast<double>(condensed_->block_bytes()) / 1e6, k[2], k[3]);
      }
    }
  }

  /// Runs the interior-point iterations and returns the unscaled solution and its report.
  Solution solve() {
    Timer timer;
    Solution sol;
    Info& info = sol.info;
    const double nu = cones_.degree();

    Vector x(n_), z(m_), s(m_);
    double tau = 1, kappa = 1;
    Vector rx(n_), rz(m_), dx(n_), dz(m_), ds(m_), x2, z2;
    Vector lam, lam2, tmp(m_), tmp2(m_), e, ws(m_), wz(m_), dsa(m_), dza(m_), dxa(n_);
    // Loop work vectors, allocated once (no allocation inside the iterations).
    Vector xi(n_), q2(n_), target_s(m_);
    if (settings_.centrality_correctors > 0) {  // the correctors' work, sized before the loop too
      for (Vector* v : {&cc_u_, &cc_t_, &cc_target_, &cc_dz_, &cc_ds_}) v->resize(m_);
      cc_dx_.resize(n_);
    }
    cones_.identity(e);

    bool started = initialize(x, s, z);
    if (!started && switch_to_generic("the starting point's KKT system failed", 0))
      started = initialize(x, s, z);
    if (!started) return fail(sol, Status::NumericalError, timer);

    struct Iterate {
      double merit = std::numeric_limits<double>::infinity();
      int iteration = -1;
      Vector x, s, z;
      double tau = 1, kappa = 1;
    } best;
    Status status = Status::Unsolved;
    double last_step = 1;
    int iter = 0;
    for (;; ++iter) {
      status = check_termination(x, s, z, tau, kappa, info, false);
      if (status != Status::Unsolved) break;
      // Residuals of the embedding at the current iterate (scaled space), from the products
      // check_termination just formed of this iterate (Ps x, As x, As'z: one pass over As, Ps).
      // The loop's vector arithmetic runs over the threads (parallel_assign: each entry as the
      // serial expression computes it); dot products stay with Eigen.
      const Vector& Px = prod_px_;
      const double xPx = x.dot(Px);
      detail::parallel_assign(rx, prod_atz_ + Px + qs_ * tau);
      detail::parallel_assign(rz, prod_ax_ + s - bs_ * tau);
      const double rtau = qs_.dot(x) + bs_.dot(z) + kappa + xPx / tau;
      // Keep the best iterate: near the optimum an ill-conditioned KKT system can make later
      // iterates worse, and the best one may still meet the reduced tolerances.
      const double merit = std::max({info.primal_residual, info.dual_residual, info.gap});
      if (merit < best.merit) {
        best.merit = merit;
        best.iteration = iter;
        detail::parallel_assign(best.x, x);
        detail::parallel_assign(best.s, s);
        detail::parallel_assign(best.z, z);
        best.tau = tau;
        best.kappa = kappa;
      } else if (iter - best.iteration > 10 && best.merit <= settings_.reduced_tol_feas) {
        break;  // near an optimum, no progress for 10 iterations: decided from the best below
      }
      if (iter >= settings_.max_iterations) {
        status = Status::MaxIterations;
        break;
      }
      if (timer.seconds() > settings_.time_limit_s) {
        status = Status::MaxTime;
        break;
      }
      if (last_step < settings_.min_step_length) {
        status = check_termination(x, s, z, tau, kappa, info, true);
        if (status == Status::Unsolved) status = Status::InsufficientProgress;
        break;
      }

      if (use_condensed_ && stalled_iterations_ >= kStallIterations)
        switch_to_generic("the refined KKT residual stayed above the stall threshold", iter);
      const bool scaled = cones_.update_scaling(s, z);
      bool factored = scaled && factor();
      if (scaled && !factored && switch_to_generic("the condensed factorisation failed", iter))
        factored = factor();
      if (!factored) {
        status = check_termination(x, s, z, tau, kappa, info, true);
        if (status == Status::Unsolved) status = Status::NumericalError;
        break;
      }
      cones_.lambda(lam);
      const double mu = (s.dot(z) + tau * kappa) / (nu + 1);
      // An error e in a Newton solve enters the next residuals as alpha e, and the embedding
      // drives residuals and mu down together: a solve accurate to a small fraction of
      // max(mu, residuals) is as good as an exact one for this iteration (inexact Newton).
      // Late iterations fall back to the absolute floor (iterative_refinement_abstol/reltol).
      refine_progress_tol_ = settings_.iterative_refinement_progress_fraction *
                             std::max({mu, detail::inf_norm(rx), detail::inf_norm(rz)});

      iteration_residual_ = 0;
      // The predictor's right-hand side does not depend on x2: its first solve with the factor
      // and the constant system's are one two-column solve (raw_solve_pair), each column with
      // the operations of a single solve.
      cones_.circ(lam, lam, lam2);
      direction_rhs(1.0, lam2, rx, rz, tmp, tmp2);
      raw_solve_pair(mq_, bs_, x2, z2, dir_bx_, dir_bz_, dir_x1_, dir_z1_);
      kkt_solves_ += 2;
      // Constant system: K [x2; z2] = [-q; b], refined only to kPartReltol: it enters the step
      // through the combined directions below, which are refined against the full embedded
      // system; x2 only has to be good enough for that refinement to converge.
      if (!kkt_solve(mq_, bs_, x2, z2, kPartReltol, true)) {
        if (switch_to_generic("a condensed KKT solve was not finite", iter)) continue;
        status = Status::NumericalError;
        break;
      }
      detail::parallel_assign(xi, x / tau);
      // The tau row of the embedding's Newton system, eliminated through (x2, z2):
      //   q2'dx + b'dz + c_tau dtau = rhs_tau,  q2 = q + 2 P x / tau,  c_tau = -kappa/tau - xi'P xi,
      // and the stable form of its Schur complement, -(xi - x2)'P(xi - x2) - z2'H z2 - kappa/tau
      // (< 0; equal to q2'x2 + b'z2 + c_tau for an exact x2).
      detail::parallel_assign(q2, qs_ + 2 * (Px / tau));
      tau_row_.kappa_over_tau = kappa / tau;
      tau_row_.c_tau = -kappa / tau - xPx / (tau * tau);
      tau_row_.x2_refined = false;
      update_tau_row(xi, q2, x2, z2);

      // One Newton direction for targets (eta, d_s, d_kappa); returns dtau. With `have_raw`,
      // direction_rhs and the first solve (dir_x1_, dir_z1_) were done already.
      auto direction = [&](double eta, const Vector& d_s, double d_kappa, Vector& ddx, Vector& ddz,
                           Vector& dds, double& dtau, double& dkappa, bool have_raw,
                           double part_rel) -> bool {
        if (!have_raw) direction_rhs(eta, d_s, rx, rz, tmp, tmp2);
        if (!embedded_solve(dir_bx_, dir_bz_, -eta * rtau + d_kappa / tau, xi, q2, x2, z2, ddx,
                            ddz, dtau, have_raw, part_rel))
          return false;
        // ds = -W'(lambda \ d_s + W dz)
        cones_.mul_w(ddz, ws);
        detail::parallel_assign(tmp, tmp + ws);
        cones_.mul_wt(tmp, dds);
        detail::parallel_assign(dds, -dds);
        dkappa = -(d_kappa + kappa * dtau) / tau;
        return std::isfinite(dtau) && std::isfinite(dkappa);
      };
      auto max_step = [&](const Vector& dds, const Vector& ddz, double dtau, double dkappa) {
        double a = std::min(cones_.step_length(s, dds), cones_.step_length(z, ddz));
        if (dtau < 0) a = std::min(a, -tau / dtau);
        if (dkappa < 0) a = std::min(a, -kappa / dkappa);
        return a;
      };

      // Predictor (affine scaling); its right-hand side and first solve are above.
      double dtau_a = 0, dkappa_a = 0;
      if (!direction(1.0, lam2, kappa * tau, dxa, dza, dsa, dtau_a, dkappa_a, true,
                     kPredictorReltol)) {
        if (switch_to_generic("the condensed predictor was not finite", iter)) continue;
        status = Status::NumericalError;
        break;
      }
      const double alpha_a = std::min(1.0, max_step(dsa, dza, dtau_a, dkappa_a));
      const double sigma = std::pow(1 - alpha_a, 3);

      // Corrector: d_s = lambda o lambda + (W^{-T} ds_a) o (W dz_a) - sigma mu e.
      cones_.mul_winvt(dsa, ws);
      cones_.mul_w(dza, wz);
      cones_.circ(ws, wz, target_s);
      detail::parallel_assign(target_s, target_s + (lam2 - sigma * mu * e));
      double d_kappa = kappa * tau + dkappa_a * dtau_a - sigma * mu;
      double dtau = 0, dkappa = 0;
      if (!direction(1 - sigma, target_s, d_kappa, dx, dz, ds, dtau, dkappa, false, 0.0)) {
        if (switch_to_generic("the condensed corrector was not finite", iter)) continue;
        status = Status::NumericalError;
        break;
      }
      // Gondzio's multiple centrality correctors (Settings::centrality_correctors): each one more
      // solve with this iteration's factor. Aim at a step longer by centrality_step_increase:
      // at the trial point (s, z, tau, kappa) + alpha_t (ds, dz, dtau, dkappa) the scaled
      // complementarity (W^-T s_t) o (W z_t) and tau_t kappa_t are pulled into
      // [beta_min, beta_max] sigma mu (eigenvalues, centrality_correction), the direction is
      // recomputed with that added to its complementarity target (the Newton system is linear
      // in the targets, so this is the corrector plus the correction's own direction), and kept
      // only if its step grows by at least kCorrectorAcceptance x the increase.
      // Not clamped at 1: with no corrector, alpha = min(1, fraction x the largest step) as
      // before the correctors came in (a largest step beyond 1 / fraction gives a full step).
      double alpha_max = max_step(ds, dz, dtau, dkappa);
      for (int k = 0; k < settings_.centrality_correctors && alpha_max < 1.0; ++k) {
        const double alpha_t = std::min(1.0, alpha_max + settings_.centrality_step_increase);
        const double mu_t = sigma * mu;
        cones_.mul_winvt(ds, ws);
        cones_.mul_w(dz, wz);
        detail::parallel_assign(ws, lam + alpha_t * ws);
        detail::parallel_assign(wz, lam + alpha_t * wz);
        cones_.circ(ws, wz, cc_u_);
        const double lo = kCorrectorBetaMin * mu_t, hi = kCorrectorBetaMax * mu_t;
        const double worst = detail::centrality_correction(cones_, cc_u_, lo, hi, cc_t_);
        const double tk = detail::centrality_clip(
            (tau + alpha_t * dtau) * (kappa + alpha_t * dkappa), lo, hi);
        if (worst == 0 && tk == 0) break;  // the trial point is already in the band
        detail::parallel_assign(cc_target_, target_s - cc_t_);
        const double d_kappa_c = d_kappa - tk;
        double dtau_c = 0, dkappa_c = 0;
        ++corrector_solves_;
        if (!direction(1 - sigma, cc_target_, d_kappa_c, cc_dx_, cc_dz_, cc_ds_, dtau_c, dkappa_c,
                       false, 0.0))
          break;  // keep the Mehrotra direction
        const double alpha_c = max_step(cc_ds_, cc_dz_, dtau_c, dkappa_c);
        if (!(alpha_c >= alpha_max + kCorrectorAcceptance * (alpha_t - alpha_max))) break;
        ++correctors_accepted_;
        dx.swap(cc_dx_);
        dz.swap(cc_dz_);
        ds.swap(cc_ds_);
        target_s.swap(cc_target_);
        dtau = dtau_c;
        dkappa = dkappa_c;
        d_kappa = d_kappa_c;
        alpha_max = alpha_c;
      }
      const double alpha = std::min(1.0, settings_.max_step_fraction * alpha_max);
      last_step = alpha;
      // Stall detector of the condensed path (Automatic only): refined solves that stay
      // inaccurate for kStallIterations iterations in a row switch to the generic path.
      stalled_iterations_ = iteration_residual_ > kStallResidual ? stalled_iterations_ + 1 : 0;
      if (settings_.verbose)
        std::printf("%3d  pobj %+.8e  dobj %+.8e  pres %.2e  dres %.2e  gap %.2e  mu %.2e  "
                    "sigma %.2e  step %.3f\n",
                    iter, info.primal_objective, info.dual_objective, info.primal_residual,
                    info.dual_residual, info.gap, mu, sigma, alpha);
      detail::parallel_assign(x, x + alpha * dx);
      detail::parallel_assign(z, z + alpha * dz);
      detail::parallel_assign(s, s + alpha * ds);
      tau += alpha * dtau;
      kappa += alpha * dkappa;
      if (!(detail::parallel_all_finite(x) && detail::parallel_all_finite(z) &&
            detail::parallel_all_finite(s) && std::isfinite(tau) &&
            std::isfinite(kappa))) {
        status = Status::NumericalError;
        break;
      }
    }
    if (status == Status::Unsolved || status == Status::MaxIterations ||
        status == Status::NumericalError || status == Status::InsufficientProgress ||
        status == Status::MaxTime) {
      if (best.iteration >= 0) {
        const Status reduced = check_termination(best.x, best.s, best.z, best.tau, best.kappa,
                                                 info, true);
        if (reduced == Status::AlmostSolved || status == Status::Unsolved) {
          x = best.x;
          s = best.s;
          z = best.z;
          tau = best.tau;
          kappa = best.kappa;
          status = reduced == Status::Unsolved ? Status::InsufficientProgress : reduced;
        }
      }
      if (status == Status::Unsolved) status = Status::InsufficientProgress;
    }
    info.iterations = iter;
    info.status = status;
    unscale(x, s, z, tau, status, sol);
    record_times(info, timer);
    return sol;
  }

  const Settings& settings() const { return settings_; }  ///< as given

 private:
  // H = I on cone rows, 0 on zero-cone rows: solve [P A'; A -H][x; z] = [-q; b], then
  // s = -z on cone rows, both shifted into the interior (Clarabel-like start).
  bool initialize(Vector& x, Vector& s, Vector& z) {
    cones_.set_identity_scaling();
    // The start is shifted into the interior afterwards; the iterations compute their residuals
    // exactly, so the starting solve needs no more accuracy than an early iteration (mu ~ 1).
    // Without a cone of positive degree (only equality rows: an elastic step) this solve is the
    // answer itself, so it is refined to the absolute floor.
    refine_progress_tol_ =
        cones_.degree() > 0 ? settings_.iterative_refinement_progress_fraction : 0.0;
    if (!factor()) return false;
    if (!kkt_solve(-qs_, bs_, x, z)) return false;
    s = -z;
    cones_.shift_to_interior(s, true);
    cones_.shift_to_interior(z, false);
    return s.allFinite() && z.allFinite();
  }

  // Refined relative KKT residual above which an iteration counts as stalled, and how many such
  // iterations in a row make Automatic leave the condensed path. 1e-6: the refined residual of a
  // healthy condensed solve is 1e-9 or better relative to its right-hand side (docs/performance.md);
  // above 1e-6 the directions cannot reach the default 1e-8 tolerances.
  static constexpr double kStallResidual = 1e-6;
  static constexpr int kStallIterations = 3;
  // Relative KKT residual to which the constant system's (x2, z2) is refined. Unrefined, late
  // condensed solves can be 10% off (tests/conic/condensed.test.cpp, P_e = 0), and x2 is the
  // bordered refinement's preconditioner: it then stalls. 1e-2 sufficed on the tests and the
  // PFEM step (same iterates as refining x2 fully); 1e-4 keeps a margin and costs no sweep there.
  static constexpr double kPartReltol = 1e-4;
  // Relative bordered residual to which the predictor (affine) direction is refined. It only
  // sets the centring sigma (through its step length) and the corrector's second-order term;
  // the step itself is the corrector, refined to the full tolerance against its own right-hand
  // side. An error of 1e-8 changes sigma = (1 - alpha_a)^3 by far less than its own
  // heuristic slack, and saves the late predictors' sweeps (their raw residual is 1e-12 - 1e-9).
  static constexpr double kPredictorReltol = 1e-8;
  // Relative bordered residual above which a direction that missed its refinement tolerance is
  // also computed from separately refined parts (embedded_solve). Below 1e-8 (the default
  // tolerances) the direction is as good as the stopping test can tell; the PFEM step's late
  // directions stall at 1e-11 - 1e-9 and need no second pass, an inaccurate backend (tests:
  // HalvingBackend, 1e-1) or the generic factor near the optimum does.
  static constexpr double kDirectionFallbackResidual = 1e-8;
  // Gondzio's band and acceptance test (Colombo & Gondzio 2008's values): products within
  // [0.1, 10] x the target sigma mu are left alone; a corrected direction is kept if its step
  // grows by at least a tenth of the increase aimed at.
  static constexpr double kCorrectorBetaMin = 0.1;
  static constexpr double kCorrectorBetaMax = 10.0;
  static constexpr double kCorrectorAcceptance = 0.1;

  std::string kkt_method_name() const {
    const std::string condensed = std::string("condensed/") + Backend::name;
    if (kkt_fallbacks_ > 0) return condensed + " -> generic";
    return use_condensed_ ? condensed : "generic";
  }

  // KktMethod::Automatic only: continue the solve from the current iterate with the generic KKT
  // path (any problem, no backend). The generic pattern and symbolic analysis are built here, once.
  // Returns false when no switch is possible (already generic, or Condensed was asked for).
  bool switch_to_generic(const char* why, int iteration) {
    if (!use_condensed_ || !may_fall_back_) return false;
    if (settings_.verbose)
      std::printf("coneflow ipm: %s at iteration %d: switching to the generic KKT path\n", why,
                  iteration);
    generic_ = std::make_unique<detail::GenericKkt>();
    generic_->setup(Ps_, As_, cones_);
    use_condensed_ = false;
    ++kkt_fallbacks_;
    fallback_iteration_ = iteration;
    stalled_iterations_ = 0;
    return true;
  }

  bool factor() {
    Timer t;
    bool ok = false;
    double delta = delta_;
    for (int attempt = 0; attempt < 4 && !ok; ++attempt, delta *= 100) {
      ok = use_condensed_ ? condensed_->factor(cones_, delta) : generic_->factor(cones_, delta);
      ++factorizations_;
    }
    current_delta_ = delta / 100;
    if (!use_condensed_) generic_factor_s_ += t.seconds();
    return ok;
  }

  // Solves the unregularised K [x; z] = [bx; bz] with the regularised factor plus refinement
  // (tolerance at least part_rel |rhs|: the constant system's looser one).
  // A sweep is made only while it pays: the residual is above tolerance and the last sweep cut
  // it by at least iterative_refinement_stop_ratio. Work vectors are members (no allocation).
  // With `have_solve`, x and z already hold the factor's solve (refinement only).
  bool kkt_solve(const Vector& bx, const Vector& bz, Vector& x, Vector& z, double part_rel = 0,
                 bool have_solve = false) {
    if (!have_solve) {
      raw_solve(bx, bz, x, z);
      ++kkt_solves_;
    }
    if (settings_.iterative_refinement_enable) {
      const double norm_b = std::max(detail::inf_norm(bx), detail::inf_norm(bz));
      const double tol = std::max({settings_.iterative_refinement_abstol +
                                      settings_.iterative_refinement_reltol * norm_b,
                                  refine_progress_tol_, part_rel * norm_b});
      double err = kkt_residual(bx, bz, x, z, ref_ex_, ref_ez_);
      const double err0 = err;
      const long sweeps0 = refinement_sweeps_;
      err = refinement_sweeps(x, z, err, tol, [&] {
        detail::parallel_assign(ref_x_, x + ref_cx_);
        detail::parallel_assign(ref_z_, z + ref_cz_);
        return kkt_residual(bx, bz, ref_x_, ref_z_, ref_ex2_, ref_ez2_);
      }, [] {});
      if (settings_.verbose)
        std::printf("    kkt solve: |rhs| %.2e, |residual| %.2e -> %.2e in %ld sweeps\n", norm_b,
                    err0, err, refinement_sweeps_ - sweeps0);
      // Only a solve that missed its own tolerance can stall (early tolerances exceed 1e-6).
      if (!(err <= tol)) {
        const double relative = std::isfinite(err) ? err / std::max(1.0, norm_b) : 1.0;
        iteration_residual_ = std::max(iteration_residual_, relative);
      }
    }
    return detail::parallel_all_finite(x) && detail::parallel_all_finite(z);
  }

  // The refinement loop of kkt_solve and embedded_solve (D19). Starts from (x, z) with residual
  // (ref_ex_, ref_ez_) of size err; each sweep solves for the correction (ref_cx_, ref_cz_),
  // `candidate` forms the corrected iterate in (ref_x_, ref_z_) with its residual in
  // (ref_ex2_, ref_ez2_) and returns its size. A candidate is taken (swapped in, `accept` run for
  // the caller's scalars) only if it is better; the loop ends at the tolerance, after a worse
  // sweep, or once a sweep cut the residual by less than iterative_refinement_stop_ratio.
  // Returns the final residual size.
  template <class Candidate, class Accept>
  double refinement_sweeps(Vector& x, Vector& z, double err, double tol, Candidate&& candidate,
                           Accept&& accept) {
    for (int it = 0; it < settings_.iterative_refinement_max_iter; ++it) {
      if (!std::isfinite(err) || err <= tol) break;
      raw_solve(ref_ex_, ref_ez_, ref_cx_, ref_cz_);
      ++refinement_sweeps_;
      const double next = candidate();
      if (!(next < err)) break;  // the sweep made it worse: keep the previous solution
      x.swap(ref_x_);
      z.swap(ref_z_);
      accept();
      ref_ex_.swap(ref_ex2_);
      ref_ez_.swap(ref_ez2_);
      const bool stalled = next * settings_.iterative_refinement_stop_ratio > err;
      err = next;
      if (stalled) break;
    }
    return err;
  }

  // The Newton system of the embedding with ds, dkappa eliminated (K = [P A'; A -H], unregularised):
  //   K [dx; dz] + dtau [q; -b] = [bx; bz],   q2'dx + b'dz + c_tau dtau = rhs_tau.
  // One solve with the regularised factor gives (x1, z1) = K^{-1}[bx; bz], then dtau from the
  // tau row and d = x1 + dtau x2. Iterative refinement runs on this whole bordered system, with
  // the same elimination as its approximate inverse: one KKT solve per sweep, for the direction
  // the step takes, instead of one refinement per part (x1 and x2). Tolerance and stopping rule
  // as in kkt_solve. Work vectors are members (no allocation).
  // With `have_raw`, dir_x1_, dir_z1_ already hold the factor's solve of [bx; bz].
  bool embedded_solve(const Vector& bx, const Vector& bz, double rhs_tau, const Vector& xi,
                      const Vector& q2, Vector& x2, Vector& z2, Vector& dx, Vector& dz,
                      double& dtau, bool have_raw = false, double part_rel = 0) {
    const double denom = tau_row_.denom;
    if (!have_raw) {
      raw_solve(bx, bz, dir_x1_, dir_z1_);
      ++kkt_solves_;
    }
    dtau = (rhs_tau - q2.dot(dir_x1_) - bs_.dot(dir_z1_)) / denom;
    detail::parallel_assign(dx, dir_x1_ + dtau * x2);
    detail::parallel_assign(dz, dir_z1_ + dtau * z2);
    if (settings_.iterative_refinement_enable) {
      const double norm_b = std::max({detail::inf_norm(bx), detail::inf_norm(bz), std::abs(rhs_tau),
                                      std::abs(dtau) * std::max(norm_qs_, norm_bs_)});
      const double tol = std::max({settings_.iterative_refinement_abstol +
                                       settings_.iterative_refinement_reltol * norm_b,
                                   refine_progress_tol_, part_rel * norm_b});
      double et = 0;
      double err = embedded_residual(bx, bz, rhs_tau, q2, dx, dz, dtau, ref_ex_, ref_ez_, et);
      const double err0 = err;
      const long sweeps0 = refinement_sweeps_;
      double next_tau = 0, next_et = 0;
      err = refinement_sweeps(dx, dz, err, tol, [&] {
        const double ctau = (et - q2.dot(ref_cx_) - bs_.dot(ref_cz_)) / tau_row_.denom_factor;
        detail::parallel_assign(ref_x_, dx + ref_cx_ + ctau * x2);
        detail::parallel_assign(ref_z_, dz + ref_cz_ + ctau * z2);
        next_tau = dtau + ctau;
        return embedded_residual(bx, bz, rhs_tau, q2, ref_x_, ref_z_, next_tau, ref_ex2_,
                                 ref_ez2_, next_et);
      }, [&] {
        dtau = next_tau;
        et = next_et;
      });
      if (settings_.verbose)
        std::printf("    direction: |rhs| %.2e, |residual| %.2e -> %.2e in %ld sweeps\n", norm_b,
                    err0, err, refinement_sweeps_ - sweeps0);
      if (!(err <= tol) &&
          !(err <= kDirectionFallbackResidual * std::max(1.0, norm_b))) {
        // The bordered refinement converges at the factor's accuracy times the amplification
        // |x2| |(q2, b)| / |denom| of the tau row, which grows as the complement shrinks late in
        // a solve or when the factor is poor (generic path near the optimum, an inaccurate
        // backend). When it misses its tolerance: the parts refined on their own as well (x2
        // fully, once per iteration; the KKT rows' refinement does not see the amplification),
        // combined, and the better of the two directions (bordered residual) is kept.
        if (!tau_row_.x2_refined) {
          if (!kkt_solve(mq_, bs_, x2, z2, 0.0, true)) return false;
          tau_row_.x2_refined = true;
          update_tau_row(xi, q2, x2, z2);
        }
        if (!kkt_solve(bx, bz, dir_x1_, dir_z1_, 0.0, true)) return false;
        const double t2 = (rhs_tau - q2.dot(dir_x1_) - bs_.dot(dir_z1_)) / tau_row_.denom;
        detail::parallel_assign(ref_x_, dir_x1_ + t2 * x2);
        detail::parallel_assign(ref_z_, dir_z1_ + t2 * z2);
        double et2 = 0;
        const double err2 = embedded_residual(bx, bz, rhs_tau, q2, ref_x_, ref_z_, t2, ref_ex2_,
                                              ref_ez2_, et2);
        if (!(err2 >= err)) {
          dx.swap(ref_x_);
          dz.swap(ref_z_);
          dtau = t2;
        }
        ++direction_fallbacks_;
      }
    }
    return detail::parallel_all_finite(dx) && detail::parallel_all_finite(dz) &&
           std::isfinite(dtau);
  }

  // The tau row's Schur complement, stable form (denom) and the factor's (denom_factor), from
  // the current x2. denom_factor: a sweep must apply the inverse of the regularised bordered
  // matrix, else the mismatch (large relative to a small complement late in the solve) stalls
  // the refinement.
  void update_tau_row(const Vector& xi, const Vector& q2, const Vector& x2, const Vector& z2) {
    detail::parallel_assign(tr_xi_x2_, xi - x2);
    tr_p_.noalias() = Ps_.transpose() * tr_xi_x2_;
    cones_.mul_w(z2, tr_w_);
    tau_row_.denom = -tr_xi_x2_.dot(tr_p_) - tr_w_.squaredNorm() - tau_row_.kappa_over_tau;
    tau_row_.denom_factor = tau_row_.c_tau + q2.dot(x2) + bs_.dot(z2);
    if (!(tau_row_.denom_factor < 0)) tau_row_.denom_factor = tau_row_.denom;
  }

  // Residual of the bordered system of embedded_solve: (ex, ez) on the K rows, et on the tau
  // row; returns max(|ex|, |ez|, |et|).
  double embedded_residual(const Vector& bx, const Vector& bz, double rhs_tau, const Vector& q2,
                           const Vector& dx, const Vector& dz, double dtau, Vector& ex, Vector& ez,
                           double& et) {
    const double err = kkt_rows_residual(bx, bz, dx, dz, ex, ez, dtau);
    et = rhs_tau - q2.dot(dx) - bs_.dot(dz) - tau_row_.c_tau * dtau;
    if (std::isnan(et)) return et;  // std::max would drop it
    return std::isnan(err) ? err : std::max(err, std::abs(et));
  }

  // One solve with the current (regularised) factor; the generic path's time is counted here,
  // the condensed path counts its own (Info::kkt_solve_time_s: these solves only).
  void raw_solve(const Vector& bx, const Vector& bz, Vector& x, Vector& z) {
    if (use_condensed_) {
      condensed_->solve(bx, bz, x, z);
    } else {
      Timer t;
      generic_->solve(bx, bz, x, z);
      generic_solve_s_ += t.seconds();
    }
  }

  // Two independent solves with the current factor: one pass of the condensed path over its
  // blocks (CondensedKkt's two-column solve), two solves on the generic path.
  void raw_solve_pair(const Vector& bx0, const Vector& bz0, Vector& x0, Vector& z0,
                      const Vector& bx1, const Vector& bz1, Vector& x1, Vector& z1) {
    if (use_condensed_) {
      condensed_->solve(bx0, bz0, x0, z0, bx1, bz1, x1, z1);
    } else {
      raw_solve(bx0, bz0, x0, z0);
      raw_solve(bx1, bz1, x1, z1);
    }
  }

  // A direction's K-row right-hand side for targets (eta, d_s): t = lambda \ d_s, t2 = W't,
  // dir_bx_ = -eta rx, dir_bz_ = t2 - eta rz.
  void direction_rhs(double eta, const Vector& d_s, const Vector& rx, const Vector& rz, Vector& t,
                     Vector& t2) {
    cones_.lambda_inv_circ(d_s, t);   // lambda \ d_s
    cones_.mul_wt(t, t2);             // W'(lambda \ d_s)
    detail::parallel_assign(dir_bx_, -eta * rx);
    detail::parallel_assign(dir_bz_, t2 - eta * rz);
  }

  // e = b - K [x; z] with K = [P A'; A -H] unregularised; returns max(|ex|, |ez|).
  double kkt_residual(const Vector& bx, const Vector& bz, const Vector& x, const Vector& z,
                      Vector& ex, Vector& ez) {
    return kkt_rows_residual(bx, bz, x, z, ex, ez, 0.0);
  }

  // The K rows of the residuals above, with the tau column's terms when dtau != 0:
  //   ex = bx - dtau q - P x - A'z,   ez = bz + dtau b + H z - A x,
  // in one product_pass over A and P (H z before it, cone by cone); returns max(|ex|, |ez|),
  // NaN if either has a NaN. Each entry is formed in the order of the vector expressions it
  // replaces ((bx - dtau q) - P x) - A'z, so the residuals are those of separate Eigen passes.
  double kkt_rows_residual(const Vector& bx, const Vector& bz, const Vector& x, const Vector& z,
                           Vector& ex, Vector& ez, double dtau) {
    const Timer timer;
    cones_.mul_h(z, res_wz_, res_hz_);
    ex.resize(n_);
    ez.resize(m_);
    std::array<detail::MaxAbs, detail::kMaxPassThreads> max_x{}, max_z{};
    const bool border = dtau != 0;
    detail::product_pass<false>(
        As_, &Ps_, x, z, spmv_scratch_,
        [&](int t, Index j, const detail::ColumnProducts& c) {
          const double b = border ? bx[j] - dtau * qs_[j] : bx[j];
          ex[j] = (b - c.px) - c.atz;
          max_x[static_cast<std::size_t>(t)].add(ex[j]);
        },
        [&](int t, Index i, double ax, double) {
          const double b = border ? bz[i] + dtau * bs_[i] : bz[i];
          ez[i] = (b + res_hz_[i]) - ax;
          max_z[static_cast<std::size_t>(t)].add(ez[i]);
        });
    // x, bx, ex and z, bz, H z, ez; mul_h's pass over the cones before it: z in, W z and H z out.
    count_residual_pass(3.0 * n_ + 7.0 * m_);
    detail::MaxAbs all;
    for (std::size_t t = 0; t < max_x.size(); ++t) {
      all.merge(max_x[t]);
      all.merge(max_z[t]);
    }
    residual_s_ += timer.seconds();
    return all.result();
  }

  // Termination tests on the unscaled iterate. With `reduced`, the looser tolerances apply and
  // the 'Almost' statuses are returned.
  Status check_termination(const Vector& xs, const Vector& ss, const Vector& zs, double tau,
                           double kappa, Info& info, bool reduced) {
    const Timer timer;
    // The products of the scaled iterate, kept (prod_*) for the iteration's residuals: Ps xs,
    // As xs, As'zs. Products with the unscaled P and A come from the scaled ones (P = D^-1 Ps
    // D^-1 / c, A = E^-1 As D^-1) on the scaled iterate: P xb = beta/(c tau) D^-1 Ps xs,
    // A xb = beta/tau E^-1 As xs, A'zb = beta/(c tau) D^-1 As'zs; the same for |P|, |A|. All of
    // it, and the sums and norms below, in one product_pass over As and Ps: this runs every
    // iteration, on vectors of the problem's size.
    //
    // Residuals relative to the size of the terms they balance, |A||x| rather than |Ax|: the
    // variables of a finite-element step mix units (stresses in Pa, multipliers in m), so a norm
    // that adds |x| to |q| (Clarabel's) would hide a residual that is large against the physics,
    // and |A||x| keeps rows whose terms cancel exactly (b = 0) from reading as relative noise.
    const double bt = equil_.beta / tau, bct = equil_.beta / (equil_.c * tau);
    const double beta = equil_.beta, beta_c = equil_.beta / equil_.c;
    struct alignas(64) Partial {
      double xPx = 0, qx = 0, bz = 0;  // xb'P xb, q'xb, b'zb
      detail::MaxAbs res_d, norm_d, res_p, norm_p;
    };
    std::array<Partial, detail::kMaxPassThreads> part{};
    prod_px_.resize(n_);
    prod_atz_.resize(n_);
    prod_ax_.resize(m_);
    detail::product_pass<true>(
        As_, &Ps_, xs, zs, spmv_scratch_,
        [&](int t, Index j, const detail::ColumnProducts& c) {
          Partial& p = part[static_cast<std::size_t>(t)];
          prod_px_[j] = c.px;
          prod_atz_[j] = c.atz;
          const double scale = bct * inv_d_[j];
          const double xb = beta * (equil_.D[j] * xs[j]) / tau;
          const double pxb = c.px * scale;
          p.xPx += xb * pxb;
          p.qx += q_[j] * xb;
          p.res_d.add((pxb + c.atz * scale) + q_[j]);
          p.norm_d.add(q_[j]);
          p.norm_d.add(c.abs_px * scale);
          p.norm_d.add(c.abs_atz * scale);
        },
        [&](int t, Index i, double ax, double abs_ax) {
          Partial& p = part[static_cast<std::size_t>(t)];
          prod_ax_[i] = ax;
          const double scale = bt * inv_e_[i];
          const double sb = beta * (ss[i] / equil_.E[i]) / tau;
          const double zb = beta_c * (equil_.E[i] * zs[i]) / tau;
          p.bz += b_[i] * zb;
          p.res_p.add((ax * scale + sb) - b_[i]);
          p.norm_p.add(b_[i]);
          p.norm_p.add(abs_ax * scale);
          p.norm_p.add(sb);
        });
    // xs, D, 1/D, q and the kept P xs, A'zs; zs, ss, E, 1/E, b and the kept A xs.
    count_residual_pass(6.0 * n_ + 6.0 * m_);
    double xPx = 0, qx = 0, bz = 0;
    detail::MaxAbs res_d_max, norm_d_max, res_p_max, norm_p_max;
    for (const Partial& p : part) {  // in thread order: the same sums for the same thread count
      xPx += p.xPx;
      qx += p.qx;
      bz += p.bz;
      res_d_max.merge(p.res_d);
      norm_d_max.merge(p.norm_d);
      res_p_max.merge(p.res_p);
      norm_p_max.merge(p.norm_p);
    }
    const double pobj = 0.5 * xPx + qx;
    const double dobj = -0.5 * xPx - bz;
    const double res_p = res_p_max.result(), res_d = res_d_max.result();
    const double norm_p = std::max(norm_p_max.result(), 1e-300);
    const double norm_d = std::max(norm_d_max.result(), 1e-300);
    residual_s_ += timer.seconds();
    const double gap_abs = std::abs(pobj - dobj);
    const double gap_rel = gap_abs / std::max(1e-300, std::min(std::abs(pobj), std::abs(dobj)));
    info.primal_objective = pobj + constant_;
    info.dual_objective = dobj + constant_;
    info.primal_residual = res_p / norm_p;
    info.dual_residual = res_d / norm_d;
    info.gap = gap_abs / std::max(1.0, std::min(std::abs(pobj), std::abs(dobj)));

    const double tol_feas = reduced ? settings_.reduced_tol_feas : settings_.tol_feas;
    const double tol_gap_abs = reduced ? settings_.reduced_tol_gap_abs : settings_.tol_gap_abs;
    const double tol_gap_rel = reduced ? settings_.reduced_tol_gap_rel : settings_.tol_gap_rel;
    const double tol_inf_abs = reduced ? settings_.reduced_tol_infeas_abs : settings_.tol_infeas_abs;
    const double tol_inf_rel = reduced ? settings_.reduced_tol_infeas_rel : settings_.tol_infeas_rel;
    const double tol_kt = reduced ? settings_.reduced_tol_ktratio : settings_.tol_ktratio;

    if (info.primal_residual <= tol_feas && info.dual_residual <= tol_feas &&
        (gap_abs <= tol_gap_abs || gap_rel <= tol_gap_rel) && kappa / tau <= std::max(1.0, tol_kt))
      return reduced ? Status::AlmostSolved : Status::Solved;

    // Certificates only once tau is small against kappa (the embedding's sign of infeasibility):
    // at the start (tau = kappa = 1) a solvable step in SI units can pass the ratio tests below.
    if (kappa > tau) {
      // The unscaled iterate (not divided by tau): a certificate's scale is its own.
      Vector& x = ct_x_;
      Vector& s = ct_s_;
      Vector& z = ct_z_;
      x = beta * equil_.D.cwiseProduct(xs);
      s = beta * ss.cwiseQuotient(equil_.E);
      z = beta_c * equil_.E.cwiseProduct(zs);
      auto max_abs = [](const auto& expr) { return expr.size() ? expr.abs().maxCoeff() : 0.0; };
      // Primal infeasibility: A'z = 0, b'z < 0.
      const double b_z = b_.dot(z);
      const double z_norm = detail::inf_norm(z);
      if (b_z < 0 && -b_z > tol_inf_abs * std::max(1e-300, z_norm) &&
          max_abs(beta_c * inv_d_.array() * prod_atz_.array()) <= -tol_inf_rel * b_z)
        return reduced ? Status::AlmostPrimalInfeasible : Status::PrimalInfeasible;
      // Dual infeasibility: Px = 0, Ax + s = 0, q'x < 0.
      const double q_x = q_.dot(x);
      const double x_norm = detail::inf_norm(x);
      if (q_x < 0 && -q_x > tol_inf_abs * std::max(1e-300, x_norm) &&
          max_abs(beta_c * inv_d_.array() * prod_px_.array()) <= -tol_inf_rel * q_x &&
          max_abs(beta * inv_e_.array() * prod_ax_.array() + s.array()) <= -tol_inf_rel * q_x)
        return reduced ? Status::AlmostDualInfeasible : Status::DualInfeasible;
    }
    return Status::Unsolved;
  }

  void unscale(const Vector& xs, const Vector& ss, const Vector& zs, double tau, Status status,
               Solution& sol) {
    const bool certificate = status == Status::PrimalInfeasible ||
                             status == Status::DualInfeasible ||
                             status == Status::AlmostPrimalInfeasible ||
                             status == Status::AlmostDualInfeasible;
    const double scale = certificate ? 1.0 : 1.0 / tau;
    sol.x = equil_.unscale_x(xs) * scale;
    sol.s = equil_.unscale_s(ss) * scale;
    sol.z = equil_.unscale_z(zs) * scale;
    if (certificate) {
      // Normalise certificates so that the decisive inner product is -1.
      if (status == Status::PrimalInfeasible || status == Status::AlmostPrimalInfeasible) {
        const double bz = -b_.dot(sol.z);
        if (bz > 0) sol.z /= bz;
      } else {
        const double qx = -q_.dot(sol.x);
        if (qx > 0) {
          sol.x /= qx;
          sol.s /= qx;
        }
      }
    }
    detail::rotate_cone_rows(user_cones_, sol.s);
    detail::rotate_cone_rows(user_cones_, sol.z);
  }

  Solution& fail(Solution& sol, Status status, const Timer& timer) {
    sol.info.status = status;
    sol.x = Vector::Zero(n_);
    sol.s = Vector::Zero(m_);
    sol.z = Vector::Zero(m_);
    record_times(sol.info, timer);
    return sol;
  }

  // Adds one product_pass's bytes to residual_bytes_: A and P (values, row indices, column
  // starts) and `vectors` doubles of vectors (Info::residual_bytes).
  void count_residual_pass(double vectors) {
    auto matrix = [](const SparseMatrix& M) {
      return static_cast<double>(M.nonZeros()) * (sizeof(double) + sizeof(Index)) +
             static_cast<double>(M.outerSize() + 1) * sizeof(Index);
    };
    residual_bytes_ += matrix(As_) + matrix(Ps_) + vectors * sizeof(double);
  }

  void record_times(Info& info, const Timer& timer) {
    info.solve_time_s = timer.seconds();
    info.setup_time_s = setup_s_;
    info.factorizations = factorizations_;
    info.kkt_solves = static_cast<int>(kkt_solves_);
    info.refinement_sweeps = static_cast<int>(refinement_sweeps_);
    info.corrector_solves = corrector_solves_;
    info.correctors_accepted = correctors_accepted_;
    info.kkt_fallbacks = kkt_fallbacks_;
    info.kkt_fallback_iteration = fallback_iteration_;
    info.kkt_method = kkt_method_name();
    info.triangular_solve = condensed_ ? condensed_->triangular_solve_report() : std::string();
    info.condensed_block_bytes = condensed_ ? condensed_->block_bytes() : 0;
    // After a fall-back both paths have run: their times add up.
    info.assemble_time_s = condensed_ ? condensed_->assemble_seconds() : 0.0;
    info.factor_time_s = (condensed_ ? condensed_->factor_seconds() : 0.0) + generic_factor_s_;
    info.kkt_solve_time_s = (condensed_ ? condensed_->solve_seconds() : 0.0) + generic_solve_s_;
    info.kkt_triangular_time_s = condensed_ ? condensed_->triangular_seconds() : 0.0;
    info.residual_time_s = residual_s_;
    info.residual_bytes = residual_bytes_;
    if (condensed_) {
      info.block_pass_bytes = condensed_->traffic().blocks;
      info.triangular_bytes = condensed_->traffic().triangular;
    }
  }

  Settings settings_;
  Index n_ = 0, m_ = 0;
  std::vector<ConeSpec> user_cones_, cones_spec_;
  SparseMatrix Ps_, As_;  // the equilibrated P (full symmetric) and A; no unscaled copies
  Vector inv_d_, inv_e_;  // 1 / equil_.D, 1 / equil_.E (check_termination)
  Vector spmv_scratch_;  // product_pass's per-thread slices of A x (grown once)
  // Products of the iterate of the last check_termination (scaled space), reused by the loop.
  Vector prod_px_, prod_ax_, prod_atz_;

  Vector q_, b_, qs_, bs_;
  double constant_ = 0;
  detail::Equilibration equil_;
  detail::ConeProduct cones_;
  bool use_condensed_ = false;
  bool may_fall_back_ = false;      // Automatic with a BlockStructure: condensed, generic if it stalls
  int kkt_fallbacks_ = 0, fallback_iteration_ = -1, stalled_iterations_ = 0;
  double iteration_residual_ = 0;   // worst refined relative KKT residual of this iteration
  std::unique_ptr<detail::CondensedKkt<Backend>> condensed_;
  std::unique_ptr<detail::GenericKkt> generic_;
  double delta_ = 1e-8, current_delta_ = 1e-8;
  double refine_progress_tol_ = 0;  // this iteration's refinement tolerance from mu, residuals
  double setup_s_ = 0, generic_factor_s_ = 0, generic_solve_s_ = 0;
  double residual_s_ = 0;  // kkt_rows_residual and check_termination (Info::residual_time_s)
  double residual_bytes_ = 0;  // their passes' bytes (Info::residual_bytes)
  // Constructor phases in order (validate, copies, structure check, equilibrate, kkt setup),
  // for the verbose report.
  double setup_phase_s_[5] = {0, 0, 0, 0, 0};
  int factorizations_ = 0;
  long kkt_solves_ = 0, refinement_sweeps_ = 0;
  int corrector_solves_ = 0, correctors_accepted_ = 0;  // Info::corrector_solves, correctors_accepted
  Vector cc_u_, cc_t_, cc_target_, cc_dx_, cc_dz_, cc_ds_;  // the centrality correctors' work
  Vector ct_x_, ct_s_, ct_z_;  // check_termination: the unscaled iterate (certificates only)
  Vector ref_ex_, ref_ez_, ref_ex2_, ref_ez2_, ref_cx_, ref_cz_, ref_x_, ref_z_, res_wz_, res_hz_;
  Vector mq_, dir_bx_, dir_bz_;  // -q (scaled) and a direction's K-row right-hand side
  double norm_qs_ = 0, norm_bs_ = 0;  // |qs|_inf, |bs|_inf (embedded_solve's tolerance)
  Vector dir_x1_, dir_z1_;       // a direction's part K^{-1} [bx; bz]
  Vector tr_xi_x2_, tr_p_, tr_w_;
  long direction_fallbacks_ = 0; // directions whose bordered refinement missed its tolerance
  struct TauRow {
    double c_tau = 0, denom = -1, denom_factor = -1;  // see solve(): the tau row's coefficient,
                                                      // its Schur complement, stable and regularised
    double kappa_over_tau = 1;
    bool x2_refined = false;  // x2 refined to the absolute floor this iteration (a fall-back)
  } tau_row_;
};

/// Solves `problem` with the interior-point method; see InteriorPointSolver.
template <class Backend = backend::Default>
Solution solve(const ConicProblem& problem, const Settings& settings = {}) {
  InteriorPointSolver<Backend> solver(problem, settings);
  return solver.solve();
}

}  // namespace coneflow
