// backend::Mumps (MUMPS over MPI, centralised) against the LinearBackend contract and against the
// in-header Supernodal backend, run under `mpirun -np 2` (and -np 1) by CTest. Rank 0 runs doctest;
// the other ranks serve MUMPS's calls until rank 0's MumpsSession ends. One translation unit with
// its own main (the shared doctest main knows nothing of MPI).
#define DOCTEST_CONFIG_IMPLEMENT
#include <doctest/doctest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "coneflow/backends/mumps.hpp"
#include "coneflow/conic/interior_point.hpp"
#include "coneflow/fem/incremental_solver.hpp"
#include "coneflow/linalg/supernodal.hpp"
#include "coneflow/material/drucker_prager.hpp"
#include "coneflow/mesh/box.hpp"
#include "support/random_conic.hpp"
#include "support/spd_patterns.hpp"

namespace {

using coneflow::Index;
using coneflow::SparseMatrix;
using coneflow::Triplet;
using coneflow::Vector;
using coneflow::backend::Mumps;

using MumpsPattern = coneflow::test::Pattern;
using coneflow::test::dominant_lower;
using coneflow::test::random_vector;

// The conformance patterns (tests/support/spd_patterns.hpp); the 3D grid numbered
// lexicographically, so that its top separator's front is large enough for MUMPS to split it
// over the ranks.
std::vector<MumpsPattern> mumps_patterns() {
  namespace t = coneflow::test;
  return {{"1x1", 1, {}},           t::diagonal_pattern(50),         t::tridiagonal_pattern(300),
          t::dense_pattern(60),     t::random_pattern(400, 0.02, 7), t::grid3_pattern(7, 0, false)};
}

int world_size() {
  int size = 1;
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  return size;
}

}  // namespace

TEST_CASE("backend::Mumps solves random SPD matrices as Eigen's dense LLT does") {
  unsigned seed = 1;
  for (const MumpsPattern& p : mumps_patterns()) {
    CAPTURE(p.name);
    const SparseMatrix a = dominant_lower(p, seed++);
    const SparseMatrix full = a.selfadjointView<Eigen::Lower>();
    const Eigen::MatrixXd dense = Eigen::MatrixXd(full);
    const Eigen::LLT<Eigen::MatrixXd> llt(dense);
    REQUIRE(llt.info() == Eigen::Success);
    const Vector b = random_vector(p.n, seed++);
    const Vector reference = llt.solve(b);
    Mumps m;
    CHECK(m.ranks() == world_size());
    m.analyze_pattern(a);
    REQUIRE(m.factorize(a));
    CHECK(m.ok());
    Vector x = b;
    m.solve_in_place(x);
    // cond(A) < 1e3 and both solvers are backward stable: the solutions agree to ~1e-13;
    // 1e-10 leaves room while a wrong entry (or a lost upper/lower entry) gives O(1e-1).
    CHECK((x - reference).norm() <= 1e-10 * reference.norm());
    CHECK((dense * x - b).norm() <= 1e-12 * b.norm());
    // The factor holds at least the lower triangle's entries (fill only adds); MUMPS counts
    // the flops of the updates, none for a diagonal matrix (measured 0), some otherwise.
    CHECK(m.nnz_l() >= static_cast<double>(a.nonZeros()));
    if (p.pairs.empty())
      CHECK(m.flops() >= 0);
    else
      CHECK(m.flops() > 0);
  }
}

TEST_CASE("backend::Mumps counts the factor of a dense matrix exactly") {
  // A dense n x n SPD matrix has n(n+1)/2 factor entries whatever the ordering.
  const MumpsPattern dense = mumps_patterns()[3];
  const SparseMatrix a = dominant_lower(dense, 3);
  Mumps m;
  m.analyze_pattern(a);
  REQUIRE(m.factorize(a));
  const double n = static_cast<double>(dense.n);
  CHECK(m.nnz_l() == doctest::Approx(n * (n + 1) / 2).epsilon(1e-12));
  CHECK(m.factor_entries() == doctest::Approx(n * (n + 1) / 2).epsilon(1e-12));
}

TEST_CASE("backend::Mumps reports indefinite matrices and refactors on the same pattern") {
  const MumpsPattern grid = mumps_patterns()[5];
  const SparseMatrix a = dominant_lower(grid, 11);
  Mumps m;
  m.analyze_pattern(a);
  REQUIRE(m.factorize(a));
  const Vector b = random_vector(grid.n, 12);
  const SparseMatrix full = a.selfadjointView<Eigen::Lower>();
    const Eigen::MatrixXd dense = Eigen::MatrixXd(full);
  SUBCASE("a negative diagonal entry in the middle of the elimination") {
    SparseMatrix c = a;
    c.coeffRef(grid.n / 2, grid.n / 2) *= -1.0;
    CHECK_FALSE(m.factorize(c));
    CHECK_FALSE(m.ok());
    Vector x = b;
    CHECK_THROWS_AS(m.solve_in_place(x), coneflow::Error);
  }
  SUBCASE("negative definite") {
    SparseMatrix c = -a;
    CHECK_FALSE(m.factorize(c));
  }
  SUBCASE("singular (a zero row and column)") {
    SparseMatrix c = a;
    for (Index j = 0; j < c.outerSize(); ++j)
      for (SparseMatrix::InnerIterator it(c, j); it; ++it)
        if (it.row() == 5 || it.col() == 5) it.valueRef() = 0.0;
    CHECK_FALSE(m.factorize(c));
  }
  // Back on an SPD matrix of the same pattern (2A: the solution halves) without a new analysis.
  const SparseMatrix twice = 2.0 * a;
  REQUIRE(m.factorize(twice));
  Vector x = b;
  m.solve_in_place(x);
  CHECK((2.0 * dense * x - b).norm() <= 1e-12 * b.norm());
}

TEST_CASE("backend::Mumps rejects misuse with an Error") {
  const MumpsPattern tri = mumps_patterns()[2];
  const SparseMatrix a = dominant_lower(tri, 21);
  Mumps m;
  Vector x = Vector::Ones(tri.n);
  CHECK_THROWS_AS(m.solve_in_place(x), coneflow::Error);  // before any factorisation
  m.analyze_pattern(a);
  CHECK_THROWS_AS(m.solve_in_place(x), coneflow::Error);  // analysed, not factored
  REQUIRE(m.factorize(a));
  Vector wrong_size = Vector::Ones(tri.n + 1);
  CHECK_THROWS_AS(m.solve_in_place(wrong_size), coneflow::Error);
  // Another pattern (one more off-diagonal) without a new analysis.
  SparseMatrix other = a;
  other.coeffRef(tri.n - 1, 0) = 0.1;
  CHECK_THROWS_AS(m.factorize(other), coneflow::Error);
  SparseMatrix rectangular(3, 4);
  CHECK_THROWS_AS(m.analyze_pattern(rectangular), coneflow::Error);
  // After the errors, the instance (and the serving ranks) still work.
  m.analyze_pattern(a);
  REQUIRE(m.factorize(a));
  m.solve_in_place(x);
  CHECK((Vector(a.selfadjointView<Eigen::Lower>() * x) - Vector::Ones(tri.n)).norm() <=
        1e-12 * std::sqrt(static_cast<double>(tri.n)));
}

TEST_CASE("backend::Mumps analyses with coneflow's nested dissection or with its own ordering") {
  // 3 dofs per node on a 12^3 grid, 27-point coupling, diagonally dominant.
  const coneflow::test::Pattern grid = coneflow::test::grid3_pattern(12, 0, false);
  const Index n = grid.n;
  std::vector<Triplet> t;
  for (auto [i, j] : grid.pairs) t.emplace_back(i, j, -0.01);
  for (Index i = 0; i < n; ++i) t.emplace_back(i, i, 10.0);
  SparseMatrix a(n, n);
  a.setFromTriplets(t.begin(), t.end());
  coneflow::backend::Supernodal reference;
  reference.analyze_pattern(a);
  const Vector b = random_vector(n, 41);
  for (auto ordering : {coneflow::backend::MumpsOrdering::NestedDissection,
                        coneflow::backend::MumpsOrdering::Automatic}) {
    Mumps mu;
    mu.set_ordering(ordering);
    mu.analyze_pattern(a);
    REQUIRE(mu.factorize(a));
    Vector x = b;
    mu.solve_in_place(x);
    CHECK((Vector(a.selfadjointView<Eigen::Lower>() * x) - b).norm() <= 1e-12 * b.norm());
    if (ordering == coneflow::backend::MumpsOrdering::NestedDissection) {
      CHECK(mu.ordering_used() == 1);  // INFOG(7) = 1: the given order
      // The same order as Supernodal's: MUMPS's factor holds 1.16x Supernodal's entries
      // (measured; its amalgamation stores some zeros). A PERM_IN written the wrong way round
      // (the inverse permutation) measured 2.6x.
      CHECK(mu.nnz_l() <= 1.3 * static_cast<double>(reference.nnz_l()));
    } else {
      CHECK(mu.ordering_used() != 1);
    }
  }
}

TEST_CASE("A MUMPS failure is an Error on rank 0 and leaves the serving ranks working") {
  const MumpsPattern grid = mumps_patterns()[5];
  const SparseMatrix a = dominant_lower(grid, 51);
  {
    Mumps m;
    m.set_memory_limit_mb(1);  // ICNTL(23): 1 MB per rank, below what this factor needs (~2 MB)
    bool threw = false;
    try {
      m.analyze_pattern(a);
      m.factorize(a);
    } catch (const coneflow::Error& e) {
      threw = true;
      const std::string what = e.what();
      INFO(what);
      CHECK(what.find("MUMPS INFOG(1) = -") != std::string::npos);
    }
    CHECK(threw);
    CHECK_FALSE(m.ok());
    CHECK_THROWS_AS(m.set_memory_limit_mb(-1), coneflow::Error);
  }
  // The other ranks got the same INFOG and wait for the next command: a new instance works.
  Mumps fresh;
  fresh.analyze_pattern(a);
  REQUIRE(fresh.factorize(a));
  Vector x = Vector::Ones(grid.n);
  fresh.solve_in_place(x);
  CHECK((Vector(a.selfadjointView<Eigen::Lower>() * x) - Vector::Ones(grid.n)).norm() <=
        1e-12 * std::sqrt(static_cast<double>(grid.n)));
}

TEST_CASE("backend::Mumps gathers every rank's memory") {
  const MumpsPattern grid = mumps_patterns()[5];
  const SparseMatrix a = dominant_lower(grid, 31);
  Mumps m;
  m.analyze_pattern(a);
  REQUIRE(m.factorize(a));
  const auto mem = m.memory_per_rank();
  REQUIRE(static_cast<int>(mem.size()) == world_size());
  double sum = 0, largest = 0;
  for (const auto& r : mem) {
    // A process that loaded MPI and MUMPS has resident pages (measured ~17 MB each).
    CHECK(r.peak_resident_mb > 1.0);
    sum += r.factor_mb;
    largest = std::max(largest, r.factor_mb);
  }
  // The per-rank INFO(22) add up to INFOG(22) and their maximum is INFOG(21) (MUMPS's own sums;
  // whole MB, so exact).
  CHECK(sum == m.factor_memory_total_mb());
  CHECK(largest == m.factor_memory_max_mb());
  CHECK(sum > 0);
}

TEST_CASE("InteriorPointSolver<Mumps> reaches Supernodal's optimum on block-separable problems") {
  for (std::uint64_t seed : {11u, 13u}) {
    coneflow::test::BlockProblemOptions options;  // 40 blocks, SOC/PSD(3)/nonnegative rows
    if (seed == 13) {
      options.grid[0] = 4;
      options.grid[1] = 5;
      options.grid[2] = 2;
    }
    const coneflow::ConicProblem problem = coneflow::test::random_block_problem(seed, options);
    CAPTURE(seed);
    coneflow::Settings condensed;
    condensed.kkt_method = coneflow::KktMethod::Condensed;
    const coneflow::Solution ref =
        coneflow::solve<coneflow::backend::Supernodal>(problem, condensed);
    const coneflow::Solution got = coneflow::solve<Mumps>(problem, condensed);
    INFO("supernodal: ", ref.info.brief_report());
    INFO("mumps: ", got.info.brief_report());
    REQUIRE(ref.info.status == coneflow::Status::Solved);
    CHECK(got.info.status == ref.info.status);
    CHECK(std::string(got.info.kkt_method).find("mumps") != std::string::npos);
    // Both solve the same Newton systems to iterative-refinement accuracy and stop at a relative
    // gap <= 1e-8: the objectives differ by at most that slack; the optimum is unique and its
    // error is of the order of the gap, 1e-6 allowing for mild degeneracy.
    CHECK(std::abs(got.info.primal_objective - ref.info.primal_objective) <=
          1e-8 * std::max(1.0, std::abs(ref.info.primal_objective)));
    CHECK((got.x - ref.x).lpNorm<Eigen::Infinity>() <=
          1e-6 * std::max(1.0, ref.x.lpNorm<Eigen::Infinity>()));
  }
}

TEST_CASE("A Drucker-Prager step with Mumps equals the step with Supernodal") {
  // A PFEM-like conic step: a P2P1 block of soil (4 x 1 x 2 cells, 48 tetrahedra) clamped at its
  // base, loaded by its weight and a lateral body force large enough to yield it (c = 2 kPa):
  // one SOC per stress node, as every step of the particle method.
  using namespace coneflow;
  TetraMesh mesh = box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(2, 0.5, 1), 4, 1, 2);
  const double pi = 3.14159265358979323846;
  IncrementalSolver<P2P1, DruckerPrager<>> body(
      make_fe_space<P2P1>(mesh), DruckerPrager<>(1.8e6, 0.3, 2e3, 25 * pi / 180, 0), 1850);
  add_clamp(body.dirichlet(), body.space(), 2, 0.0);
  body.set_body_force(Eigen::Vector3d(0.5 * 1850 * 9.81, 0, -1850 * 9.81));
  StepSettings step;
  step.dt = 0.02;
  step.theta1 = step.theta2 = 1;
  const StepProblem sp = body.build(step, 1);
  Settings condensed;
  condensed.kkt_method = KktMethod::Condensed;
  const Solution ref = solve<backend::Supernodal>(sp.problem, condensed);
  const Solution got = solve<Mumps>(sp.problem, condensed);
  INFO("supernodal: ", ref.info.brief_report());
  INFO("mumps: ", got.info.brief_report());
  REQUIRE(ref.info.status == Status::Solved);
  REQUIRE(got.info.status == Status::Solved);
  // Same Newton systems, gap <= 1e-8 at the stop: objectives to 1e-8 relative, and the
  // displacement increments (equality duals) to 1e-6 of their size.
  CHECK(std::abs(got.info.primal_objective - ref.info.primal_objective) <=
        1e-8 * std::abs(ref.info.primal_objective));
  const Vector du_ref = step_displacement(sp.layout, body.dirichlet(), ref.z);
  const Vector du = step_displacement(sp.layout, body.dirichlet(), got.z);
  REQUIRE(du_ref.norm() > 0);
  CHECK((du - du_ref).norm() <= 1e-6 * du_ref.norm());
}

int main(int argc, char** argv) {
  coneflow::backend::MumpsSession mpi(argc, argv);
  if (!mpi.is_root()) return mpi.serve();
  doctest::Context context(argc, argv);
  const int failed = context.run();
  // The session's destructor stops the serving ranks after the last Mumps object is gone.
  return failed;
}
