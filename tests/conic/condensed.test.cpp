// The condensed KKT path (per-block condensation onto the Schur complement of the global
// equalities, factored by a LinearBackend) must solve the very same problem as the generic sparse
// LDL' path: same status, same optimum, nearly the same iteration count.

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include "coneflow/conic/interior_point.hpp"
#include "coneflow/linalg/simplicial.hpp"
#include "coneflow/linalg/supernodal.hpp"
#include "support/failing_backend.hpp"
#include "support/random_conic.hpp"
#ifdef CONEFLOW_HAVE_CHOLMOD
#include "coneflow/backends/cholmod.hpp"
#endif
#ifdef _OPENMP
#include <omp.h>
#endif

namespace {

using coneflow::ConicProblem;
using coneflow::KktMethod;
using coneflow::Settings;
using coneflow::Solution;
using coneflow::Status;

struct Run {
  std::string name;
  Solution solution;
};

/// Generic, condensed/Simplicial and (when available) condensed/Cholmod solves of one problem.
std::vector<Run> solve_all_ways(const ConicProblem& problem) {
  std::vector<Run> runs;
  Settings generic;
  generic.kkt_method = KktMethod::Generic;
  runs.push_back({"generic", coneflow::solve(problem, generic)});
  Settings condensed;
  condensed.kkt_method = KktMethod::Condensed;
  runs.push_back(
      {"condensed/simplicial", coneflow::solve<coneflow::backend::Simplicial>(problem, condensed)});
#ifdef CONEFLOW_HAVE_CHOLMOD
  runs.push_back(
      {"condensed/cholmod", coneflow::solve<coneflow::backend::Cholmod>(problem, condensed)});
#endif
  return runs;
}

double relative_difference(const coneflow::Vector& a, const coneflow::Vector& b) {
  return (a - b).lpNorm<Eigen::Infinity>() / std::max(1.0, b.lpNorm<Eigen::Infinity>());
}

/// Every run against the generic one (runs[0]).
void check_same_optimum(const std::vector<Run>& runs) {
  const Solution& ref = runs[0].solution;
  INFO("generic: ", ref.info.brief_report());
  REQUIRE(ref.info.status == Status::Solved);
  std::string summary = "iterations:";
  for (const Run& run : runs)
    summary += " " + run.name + " " + std::to_string(run.solution.info.iterations);
  MESSAGE(summary, "; objective ", ref.info.primal_objective);
  for (std::size_t k = 1; k < runs.size(); ++k) {
    const Solution& sol = runs[k].solution;
    INFO(runs[k].name, ": ", sol.info.brief_report());
    CHECK(sol.info.status == ref.info.status);
    // Both paths solve the same Newton systems (to iterative-refinement accuracy ~1e-12) and stop
    // at a relative gap <= 1e-8: their objectives differ at most by that stopping slack.
    CHECK(std::abs(sol.info.primal_objective - ref.info.primal_objective) /
              std::max(1.0, std::abs(ref.info.primal_objective)) <=
          1e-8);
    // The optimum is unique (strictly convex blocks, or a generic linear objective on a
    // strictly convex cone intersection), and its error is of the order of the gap at a
    // nondegenerate optimum; 1e-6 allows for mild degeneracy while catching a wrong solve.
    CHECK(relative_difference(sol.x, ref.x) <= 1e-6);
    // Same iterates up to round-off: the counts may differ only where a stopping test is
    // borderline, by one or two iterations.
    CHECK(std::abs(sol.info.iterations - ref.info.iterations) <= 2);
  }
}

/// The cones, right-hand side and block structure shared by the block problems below: ng
/// equality rows (b = A x0 on them) and, per block of nv variables, five cone rows, SOC(3) with
/// b = (1, 0, 0) and nonnegative(2) with b = (1, 1). P and A must be set.
void finish_cone_blocks(ConicProblem& problem, const coneflow::Vector& x0, coneflow::Index ng,
                        coneflow::Index nb, coneflow::Index nv) {
  using coneflow::Index;
  constexpr Index nr = 5;
  problem.b = coneflow::Vector::Zero(ng + nb * nr);
  problem.b.head(ng) = problem.A.topRows(ng) * x0;
  problem.cones.push_back(coneflow::zero_cone(ng));
  for (Index e = 0; e < nb; ++e) {
    problem.b[ng + e * nr] = 1.0;
    problem.b[ng + e * nr + 3] = problem.b[ng + e * nr + 4] = 1.0;
    problem.cones.push_back(coneflow::second_order_cone(3));
    problem.cones.push_back(coneflow::nonnegative_cone(2));
  }
  problem.blocks.global_rows = ng;
  for (Index e = 0; e <= nb; ++e) {
    problem.blocks.variable_offsets.push_back(e * nv);
    problem.blocks.row_offsets.push_back(ng + e * nr);
  }
}

}  // namespace

TEST_CASE("condensed and generic KKT paths agree on random block-separable problems") {
  for (std::uint64_t seed : {11u, 12u, 13u}) {
    coneflow::test::BlockProblemOptions options;  // 40 blocks, SOC/PSD(3)/nonnegative rows
    if (seed == 13) {
      options.grid[0] = 4;  // couplings between lattice neighbours instead of a chain
      options.grid[1] = 5;
      options.grid[2] = 2;
    }
    const ConicProblem problem = coneflow::test::random_block_problem(seed, options);
    CAPTURE(seed);
    REQUIRE(problem.blocks.blocks() >= 40);
    REQUIRE(problem.blocks.global_rows > 0);
    check_same_optimum(solve_all_ways(problem));
  }
}

// The condensed path stores per block only each cone's columns and, for the variables no cone
// touches, one small matrix per connected component of P (the P2 mass matrix: one per
// displacement component). Blocks built so that both splits matter and stored zeros are present
// where a dense block would have its structural zeros: interleaved coupled and free variables,
// two free groups, explicit zeros in P between the groups and between the coupled and free
// sets, and an explicit zero in a cone row on a free column (before a123f1a that zero was
// written into G at the free column's local index, over coupled variable 0's -1: the SOC
// lost x0). Against the generic path.
TEST_CASE("condensed path with cone-column and P-group sub-blocks and stored zeros agrees with the generic path") {
  using coneflow::Index;
  using coneflow::Triplet;
  constexpr Index nb = 30, nv = 10, nr = 5;  // per block: 10 variables, SOC(3) + nonnegative(2)
  const Index coupled[4] = {0, 3, 5, 7};     // cone-coupled local variables
  const Index group_a[3] = {1, 4, 8}, group_b[3] = {2, 6, 9};  // two P-components of the free ones
  std::mt19937 rng(2026);
  std::normal_distribution<double> normal;
  ConicProblem problem;
  const Index n = nb * nv, ng = nb;
  std::vector<Triplet> p, a;
  problem.q.resize(n);
  for (Index j = 0; j < n; ++j) problem.q[j] = normal(rng);
  coneflow::Vector x0 = coneflow::Vector::Zero(n);  // feasible: coupled part 0, free part random
  for (Index e = 0; e < nb; ++e) {
    const Index v0 = e * nv;
    for (const Index* g : {group_a, group_b}) {
      Eigen::Matrix3d B;
      for (int i = 0; i < 9; ++i) B(i / 3, i % 3) = normal(rng);
      const Eigen::Matrix3d M = B * B.transpose() + Eigen::Matrix3d::Identity();
      for (int j = 0; j < 3; ++j) {
        x0[v0 + g[j]] = normal(rng);
        for (int i = 0; i < 3; ++i)
          if (g[i] <= g[j]) p.emplace_back(v0 + g[i], v0 + g[j], M(i, j));
      }
    }
    for (Index c : coupled) p.emplace_back(v0 + c, v0 + c, 1.0);
    p.emplace_back(v0 + 0, v0 + 3, 0.1);
    p.emplace_back(v0 + 1, v0 + 2, 0.0);  // stored zero between the two free groups
    p.emplace_back(v0 + 0, v0 + 1, 0.0);  // stored zero between a coupled and a free variable
    // Cone rows: ||(x0, x3)|| <= 1 and x5 <= 1, x7 <= 1 (A x + s = b, s in K).
    const Index r0 = ng + e * nr;
    a.emplace_back(r0 + 1, v0 + 0, -1.0);
    a.emplace_back(r0 + 2, v0 + 3, -1.0);
    a.emplace_back(r0 + 1, v0 + 1, 0.0);  // stored zero: a cone row on a free column
    a.emplace_back(r0 + 3, v0 + 5, 1.0);
    a.emplace_back(r0 + 4, v0 + 7, 1.0);
    // Global equality e: free and coupled variables of blocks e, e + 1, e + 2.
    a.emplace_back(e, v0 + 1, 1.0);
    a.emplace_back(e, v0 + 5, 0.3);
    if (e + 1 < nb) a.emplace_back(e, v0 + nv + 0, 0.5);
    if (e + 2 < nb) a.emplace_back(e, v0 + 2 * nv + 2, -0.7);
  }
  problem.P.resize(n, n);
  problem.P.setFromTriplets(p.begin(), p.end());
  problem.A.resize(ng + nb * nr, n);
  problem.A.setFromTriplets(a.begin(), a.end());
  REQUIRE(problem.P.nonZeros() == static_cast<Index>(p.size()));  // the zeros are stored
  REQUIRE(problem.A.nonZeros() == static_cast<Index>(a.size()));
  finish_cone_blocks(problem, x0, ng, nb, nv);
  const std::vector<Run> runs = solve_all_ways(problem);
  check_same_optimum(runs);
  // Some cone must be active, or the cone columns would not be tested.
  const coneflow::Vector& x = runs[0].solution.x;
  double largest = 0;
  for (Index e = 0; e < nb; ++e) largest = std::max(largest, std::hypot(x[e * nv + 0], x[e * nv + 3]));
  MESSAGE("largest ||(x0, x3)|| over the blocks: ", largest);
  CHECK(largest >= 1 - 1e-6);
}

namespace {

/// Blocks of 10 variables: 4 cone-coupled ones (SOC(3) + nonnegative(2) rows) and two free
/// P-groups of 3, {1, 4, 8} and {2, 6, 9}, on the same two equality rows of their block with
/// the same coefficients. With `equal_groups` the two groups' P blocks are equal too (as the
/// displacement components of a mass matrix are); otherwise group b's diagonal is shifted.
ConicProblem twin_group_problem(bool equal_groups) {
  using coneflow::Index;
  using coneflow::Triplet;
  constexpr Index nb = 20, nv = 10, nr = 5;
  const Index coupled[4] = {0, 3, 5, 7};
  const Index groups[2][3] = {{1, 4, 8}, {2, 6, 9}};
  const double coefficient[3] = {1.0, 0.5, -0.3};
  const Index eq_row[3] = {0, 1, 0};  // the group members' equality rows (2e + this)
  std::mt19937 rng(77);
  std::normal_distribution<double> normal;
  ConicProblem problem;
  const Index n = nb * nv, ng = 2 * nb;
  std::vector<Triplet> p, a;
  problem.q.resize(n);
  for (Index j = 0; j < n; ++j) problem.q[j] = normal(rng);
  coneflow::Vector x0 = coneflow::Vector::Zero(n);
  for (Index e = 0; e < nb; ++e) {
    const Index v0 = e * nv;
    Eigen::Matrix3d B;
    for (int i = 0; i < 9; ++i) B(i / 3, i % 3) = normal(rng);
    const Eigen::Matrix3d M = B * B.transpose() + Eigen::Matrix3d::Identity();
    for (int gi = 0; gi < 2; ++gi) {
      const Index* g = groups[gi];
      for (int j = 0; j < 3; ++j) {
        x0[v0 + g[j]] = normal(rng);
        for (int i = 0; i <= j; ++i)  // upper triangle (g is increasing)
          p.emplace_back(v0 + g[i], v0 + g[j],
                         M(i, j) + (gi == 1 && i == j && !equal_groups ? 0.25 : 0.0));
        a.emplace_back(2 * e + eq_row[j], v0 + g[j], coefficient[j]);
      }
    }
    for (Index c : coupled) p.emplace_back(v0 + c, v0 + c, 1.0);
    const Index r0 = ng + e * nr;
    a.emplace_back(r0 + 1, v0 + 0, -1.0);
    a.emplace_back(r0 + 2, v0 + 3, -1.0);
    a.emplace_back(r0 + 3, v0 + 5, 1.0);
    a.emplace_back(r0 + 4, v0 + 7, 1.0);
    a.emplace_back(2 * e, v0 + 5, 0.3);
    if (e + 1 < nb) a.emplace_back(2 * e + 1, v0 + nv + 0, 0.5);  // couples the blocks
  }
  problem.P.resize(n, n);
  problem.P.setFromTriplets(p.begin(), p.end());
  problem.A.resize(ng + nb * nr, n);
  problem.A.setFromTriplets(a.begin(), a.end());
  finish_cone_blocks(problem, x0, ng, nb, nv);
  return problem;
}

}  // namespace

TEST_CASE("free groups with equal P and E values share one copy of their matrices, same optimum") {
  const ConicProblem twins = twin_group_problem(true), distinct = twin_group_problem(false);
  const std::vector<Run> twin_runs = solve_all_ways(twins), distinct_runs = solve_all_ways(distinct);
  check_same_optimum(twin_runs);
  check_same_optimum(distinct_runs);
  // A shared group saves its P, L (3 x 3 each), E and Y (2 x 3 and 3 x 2): 30 doubles per block.
  const std::size_t twin_bytes = twin_runs[1].solution.info.condensed_block_bytes;
  const std::size_t distinct_bytes = distinct_runs[1].solution.info.condensed_block_bytes;
  INFO("block bytes: twins ", twin_bytes, ", distinct ", distinct_bytes);
  CHECK(twin_bytes > 0);
  CHECK(distinct_bytes - twin_bytes == 20 * 30 * sizeof(double));
  CHECK(twin_runs[0].solution.info.condensed_block_bytes == 0);  // the generic path has no blocks
  // The triangular solves with S are part of the KKT solve time; the generic path has none.
  const coneflow::Info& info = twin_runs[1].solution.info;
  CHECK(info.kkt_triangular_time_s > 0);
  CHECK(info.kkt_triangular_time_s < info.kkt_solve_time_s);
  CHECK(twin_runs[0].solution.info.kkt_triangular_time_s == 0);
}

TEST_CASE("condensed path agrees when P_e = 0 in every block (cone rows alone make Q_e definite)") {
  coneflow::test::BlockProblemOptions options;
  options.zero_p_fraction = 1.0;
  const ConicProblem problem = coneflow::test::random_block_problem(21, options);
  REQUIRE(problem.P.nonZeros() == 0);
  check_same_optimum(solve_all_ways(problem));
}

TEST_CASE("condensed and generic paths agree that a block-separable problem is primal infeasible") {
  // One equilibrium row demands ten times what the blocks' norm bounds can carry: a limit-load
  // situation, as strength reduction produces.
  coneflow::test::BlockProblemOptions options;
  options.infeasibility = coneflow::test::Infeasibility::Capacity;
  const ConicProblem problem = coneflow::test::random_block_problem(31, options);
  const std::vector<Run> runs = solve_all_ways(problem);
  const Solution& ref = runs[0].solution;
  INFO("generic: ", ref.info.brief_report());
  CHECK(ref.info.status == Status::PrimalInfeasible);
  for (const Run& run : runs) {
    const Solution& sol = run.solution;
    INFO(run.name, ": ", sol.info.brief_report());
    CHECK(sol.info.status == Status::PrimalInfeasible);
    // The two paths regularise differently (delta relative to each condensed diagonal entry and
    // none on H = W'W, applied through W^{-1}, vs. delta on the whole KKT diagonal); along the
    // certificate ray, where tau -> 0, that difference shows as a few iterations (measured: 15
    // generic, 10 condensed; 18 condensed when H was regularised and factored). A detour of
    // more than 4 iterations beyond the generic path would mean the condensed solves lost
    // accuracy; needing fewer is not an error.
    CHECK(sol.info.iterations <= ref.info.iterations + 4);
    // The certificate: b'z < 0 with A'z ~ 0 relative to |b'z| (the Solution doc's convention).
    REQUIRE(sol.z.size() == problem.rows());
    const double bz = problem.b.dot(sol.z);
    CHECK(bz < 0);
    const coneflow::Vector atz = problem.A.transpose() * sol.z;
    // Certificate tolerance of the solver is 1e-8 relative (tol_infeas_rel); 1e-6 |b'z| margin.
    CHECK(atz.lpNorm<Eigen::Infinity>() <= 1e-6 * std::abs(bz));
  }
}

namespace {

using coneflow::test::FailingBackend;

/// A LinearBackend that factors but returns half of S^{-1} b: iterative refinement only halves
/// the error per sweep, stops as stalled (gain < 5), and the refined residual stays ~1e-1
/// relative, as in the cohesionless column's apex-cone stall (docs/examples/column_collapse.md).
struct HalvingBackend {
  static constexpr const char* name = "halving";
  coneflow::backend::Simplicial exact;
  void analyze_pattern(const coneflow::SparseMatrix& S) { exact.analyze_pattern(S); }
  bool factorize(const coneflow::SparseMatrix& S) { return exact.factorize(S); }
  void solve_in_place(coneflow::Vector& b) const {
    exact.solve_in_place(b);
    b *= 0.5;
  }
};

}  // namespace

TEST_CASE("Automatic leaves a failing condensed path for the generic one mid-solve") {
  const ConicProblem problem = coneflow::test::random_block_problem(12, {});
  Settings generic;
  generic.kkt_method = KktMethod::Generic;
  const Solution ref = coneflow::solve(problem, generic);
  REQUIRE(ref.info.status == Status::Solved);
  CHECK(ref.info.kkt_fallbacks == 0);

  // A healthy backend: no switch (the detector must not fire on a good solve).
  const Solution good = coneflow::solve<coneflow::backend::Simplicial>(problem, Settings{});
  INFO("simplicial: ", good.info.brief_report());
  CHECK(good.info.status == Status::Solved);
  CHECK(good.info.kkt_fallbacks == 0);
  CHECK(good.info.kkt_fallback_iteration == -1);

  // The factorisation fails at the start: generic from iteration 0, the same optimum as the
  // generic solve (same systems; tolerance as in check_same_optimum: the 1e-8 stopping slack).
  const Solution failing = coneflow::solve<FailingBackend>(problem, Settings{});
  INFO("failing: ", failing.info.brief_report());
  CHECK(failing.info.status == Status::Solved);
  CHECK(failing.info.kkt_fallbacks == 1);
  CHECK(failing.info.kkt_fallback_iteration == 0);
  CHECK(failing.info.kkt_method == "condensed/failing -> generic");
  CHECK(std::abs(failing.info.primal_objective - ref.info.primal_objective) /
            std::max(1.0, std::abs(ref.info.primal_objective)) <=
        1e-8);
  CHECK(relative_difference(failing.x, ref.x) <= 1e-6);

  // Inaccurate solves: the stall detector switches after 3 stalled iterations (so at iteration
  // >= 3), and the generic path finishes from that iterate.
  const Solution halving = coneflow::solve<HalvingBackend>(problem, Settings{});
  INFO("halving: ", halving.info.brief_report());
  CHECK(halving.info.status == Status::Solved);
  CHECK(halving.info.kkt_fallbacks == 1);
  CHECK(halving.info.kkt_fallback_iteration >= 3);
  CHECK(std::abs(halving.info.primal_objective - ref.info.primal_objective) /
            std::max(1.0, std::abs(ref.info.primal_objective)) <=
        1e-8);
  CHECK(relative_difference(halving.x, ref.x) <= 1e-6);

  // KktMethod::Condensed is a promise not to switch: the failing backend ends the solve.
  Settings condensed;
  condensed.kkt_method = KktMethod::Condensed;
  const Solution forced = coneflow::solve<FailingBackend>(problem, condensed);
  CHECK(forced.info.status == Status::NumericalError);
  CHECK(forced.info.kkt_fallbacks == 0);
}

TEST_CASE("Settings.triangular_solve forces the backend's serial or parallel solve, and Info says so") {
  const ConicProblem problem = coneflow::test::random_block_problem(12, {});
  Settings serial, parallel, automatic;
  serial.kkt_method = parallel.kkt_method = automatic.kkt_method = KktMethod::Condensed;
  serial.triangular_solve = coneflow::TriangularSolve::Serial;
  parallel.triangular_solve = coneflow::TriangularSolve::Parallel;
  const Solution s = coneflow::solve<coneflow::backend::Supernodal>(problem, serial);
  const Solution p = coneflow::solve<coneflow::backend::Supernodal>(problem, parallel);
  const Solution a = coneflow::solve<coneflow::backend::Supernodal>(problem, automatic);
  INFO("serial: ", s.info.brief_report());
  INFO("parallel: ", p.info.brief_report());
  INFO("automatic: ", a.info.brief_report());
  REQUIRE(s.info.status == Status::Solved);
  CHECK(s.info.triangular_solve == "serial (set)");
  CHECK(p.info.triangular_solve == "parallel (set)");
  // Automatic: with several threads the trial (3 + 3 solves) ends within the start and the first
  // iteration (>= 4 solves each), so the kept mode is a timed one.
  int threads = 1;
#ifdef _OPENMP
  threads = omp_get_max_threads();
#endif
  REQUIRE(a.info.kkt_solves + a.info.refinement_sweeps >= 6);
  if (threads > 1)
    CHECK((a.info.triangular_solve == "serial (timed)" ||
           a.info.triangular_solve == "parallel (timed)"));
  else
    CHECK(a.info.triangular_solve == "serial (one thread)");
  // The two modes compute the same triangular solves up to the rounding of the split kernels,
  // so the iterates agree to round-off: same status, and the optimum within the stopping slack
  // of check_same_optimum (gap 1e-8 on the objective, 1e-6 on x).
  for (const Solution* other : {&p, &a}) {
    CHECK(other->info.status == s.info.status);
    CHECK(std::abs(other->info.primal_objective - s.info.primal_objective) /
              std::max(1.0, std::abs(s.info.primal_objective)) <=
          1e-8);
    CHECK(relative_difference(other->x, s.x) <= 1e-6);
    CHECK(std::abs(other->info.iterations - s.info.iterations) <= 2);
  }
  // A backend without a parallel solve says so, whatever the setting.
  const Solution q = coneflow::solve<coneflow::backend::Simplicial>(problem, parallel);
  CHECK(q.info.triangular_solve == "serial (backend has no parallel solve)");
  Settings generic;
  generic.kkt_method = KktMethod::Generic;
  CHECK(coneflow::solve(problem, generic).info.triangular_solve.empty());
}

// CondensedKkt keeps one scratch per thread, made in setup for OpenMP's count then. A caller
// that raises the count before solve() must not get threads without scratch: the parallel
// regions that use it take at most that many threads.
TEST_CASE("a condensed solver set up on one thread solves with three") {
#ifdef _OPENMP
  const ConicProblem problem = coneflow::test::random_block_problem(12, {});
  Settings condensed;
  condensed.kkt_method = KktMethod::Condensed;
  const Solution reference = coneflow::solve<coneflow::backend::Supernodal>(problem, condensed);
  REQUIRE(reference.info.status == Status::Solved);
  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);
  coneflow::InteriorPointSolver<coneflow::backend::Supernodal> solver(problem, condensed);
  omp_set_num_threads(3);
  const Solution sol = solver.solve();
  omp_set_num_threads(saved);
  CHECK(sol.info.status == Status::Solved);
  CHECK(std::abs(sol.info.primal_objective - reference.info.primal_objective) /
            std::max(1.0, std::abs(reference.info.primal_objective)) <=
        1e-8);
  CHECK(relative_difference(sol.x, reference.x) <= 1e-6);
#endif
}
