// One conformance suite for every LinearBackend (Eigen's check_sparse_spd_solving habit): the same
// matrices, tolerances and failure cases run against Simplicial, Supernodal and, when SuiteSparse
// was found, Cholmod.
#include <doctest/doctest.h>

#include <Eigen/Dense>
#include <Eigen/OrderingMethods>
#include <Eigen/SparseCholesky>
#include <algorithm>
#include <cmath>
#include <initializer_list>
#include <random>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>
#ifdef _OPENMP
#include <omp.h>
#endif

#include "coneflow/linalg/blas_kernels.hpp"
#include "coneflow/linalg/default_backend.hpp"
#include "coneflow/linalg/nested_dissection.hpp"
#include "coneflow/linalg/simd_gemm.hpp"
#include "coneflow/linalg/simplicial.hpp"
#include "coneflow/linalg/small_dense.hpp"
#include "coneflow/linalg/supernodal.hpp"
#include "support/spd_patterns.hpp"
#ifdef CONEFLOW_HAVE_CHOLMOD
#include "coneflow/backends/cholmod.hpp"
#endif

namespace {

using coneflow::Index;
using coneflow::Matrix;
using coneflow::SparseMatrix;
using coneflow::Triplet;
using coneflow::Vector;

using coneflow::test::dense_pattern;
using coneflow::test::diagonal_pattern;
using coneflow::test::dominant_lower;
using coneflow::test::grid3_pattern;
using coneflow::test::Pattern;
using coneflow::test::random_pattern;
using coneflow::test::random_vector;
using coneflow::test::tridiagonal_pattern;

Pattern arrow_pattern(Index n, unsigned seed) {
  Pattern p = random_pattern(n, 0.01, seed);
  p.name = "sparse with a dense row/column";
  const Index hub = n / 3;
  for (Index i = 0; i < n; ++i) {
    if (i > hub) p.pairs.emplace_back(i, hub);
    if (i < hub) p.pairs.emplace_back(hub, i);
  }
  std::sort(p.pairs.begin(), p.pairs.end());
  p.pairs.erase(std::unique(p.pairs.begin(), p.pairs.end()), p.pairs.end());
  return p;
}

/// Two random sparse blocks, a tridiagonal chain and isolated vertices, interleaved by index.
Pattern disconnected_pattern(unsigned seed) {
  Pattern p{"disconnected components", 0, {}};
  const Index n = 240;
  p.n = n;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  // component of i: i % 4 (0, 1: random sparse; 2: chain; 3: isolated)
  for (Index i = 0; i < n; ++i)
    for (Index j = 0; j < i; ++j) {
      if (i % 4 != j % 4) continue;
      if (i % 4 <= 1 && u(rng) < 0.08) p.pairs.emplace_back(i, j);
      if (i % 4 == 2 && i - j == 4) p.pairs.emplace_back(i, j);
    }
  return p;
}

/// Element-assembled SPD matrix on an m^3 grid of nodes (3 dofs per node): per hexahedral cell
/// K_e = B'B + 1e-2 I with B a random 12x24 matrix (rank-deficient like a stiffness), so the
/// global matrix is ill-conditioned the way FEM matrices are (condition ~1e4..1e6 here).
SparseMatrix assembled_grid_lower(Index m, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  const Index n = 3 * m * m * m;
  std::vector<Triplet> t;
  for (Index z = 0; z + 1 < m; ++z)
    for (Index y = 0; y + 1 < m; ++y)
      for (Index x = 0; x + 1 < m; ++x) {
        Index dofs[24];
        int k = 0;
        for (Index c = 0; c < 8; ++c) {
          const Index node = ((z + (c >> 2)) * m + (y + ((c >> 1) & 1))) * m + x + (c & 1);
          for (Index d = 0; d < 3; ++d) dofs[k++] = 3 * node + d;
        }
        Eigen::Matrix<double, 12, 24> b;
        for (Index i = 0; i < 12; ++i)
          for (Index j = 0; j < 24; ++j) b(i, j) = g(rng);
        const Eigen::Matrix<double, 24, 24> ke =
            b.transpose() * b + 1e-2 * Eigen::Matrix<double, 24, 24>::Identity();
        for (Index j = 0; j < 24; ++j)
          for (Index i = 0; i < 24; ++i)
            if (dofs[i] >= dofs[j]) t.emplace_back(dofs[i], dofs[j], ke(i, j));
      }
  SparseMatrix a(n, n);
  a.setFromTriplets(t.begin(), t.end());
  return a;
}

Vector multiply(const SparseMatrix& lower, const Vector& x) {
  return lower.selfadjointView<Eigen::Lower>() * x;
}

/// ||A x - b|| / ||b|| after factorising `lower` with a fresh backend, with b = A x_true for a
/// random x_true (so ||b|| ~ ||A|| ||x|| and the backward-stable bound c n eps applies).
template <class Backend>
double relative_residual(Backend& backend, const SparseMatrix& lower, unsigned seed) {
  const Vector b = multiply(lower, random_vector(static_cast<Index>(lower.rows()), seed));
  Vector x = b;
  backend.solve_in_place(x);
  return (multiply(lower, x) - b).norm() / b.norm();
}

std::vector<Pattern> conformance_patterns() {
  return {diagonal_pattern(50),    tridiagonal_pattern(300), dense_pattern(60),
          random_pattern(400, 0.02, 11), grid3_pattern(6, 12), arrow_pattern(300, 13),
          disconnected_pattern(14), diagonal_pattern(1)};
}

}  // namespace

#ifdef CONEFLOW_HAVE_CHOLMOD
// CHOLMOD pulls a BLAS/LAPACK into the process, so SupernodalBlas finds its routines there.
#define CONEFLOW_BACKENDS coneflow::backend::Simplicial, coneflow::backend::Supernodal, \
                          coneflow::backend::SupernodalEigen, coneflow::backend::SupernodalBlas, \
                          coneflow::backend::Cholmod
#else
#define CONEFLOW_BACKENDS coneflow::backend::Simplicial, coneflow::backend::Supernodal, \
                          coneflow::backend::SupernodalEigen
#endif

// Tolerance 1e-10: Cholesky is backward stable, ||A x - b|| <= c n eps ||A|| ||x||, and with
// b = A x_true, ||b|| is of the order of ||A|| ||x||; n <= 3000 here gives c n eps ~ 1e-12 even
// for c = 1, so 1e-10 leaves a margin of 100 while an ordering, assembly-map or update bug
// produces residuals of order 1.
TEST_CASE_TEMPLATE("backend solves SPD systems of many patterns", Backend, CONEFLOW_BACKENDS) {
  for (const Pattern& p : conformance_patterns()) {
    CAPTURE(p.name);
    CAPTURE(p.n);
    const SparseMatrix a = dominant_lower(p, 100);
    Backend backend;
    backend.analyze_pattern(a);
    REQUIRE(backend.factorize(a));
    CHECK(backend.ok());
    CHECK(relative_residual(backend, a, 1) <= 1e-10);

    // Same pattern, new values: only the numeric phase runs again.
    const SparseMatrix a2 = dominant_lower(p, 200);
    REQUIRE(backend.factorize(a2));
    CHECK(relative_residual(backend, a2, 2) <= 1e-10);
  }
}

TEST_CASE_TEMPLATE("backend solves element-assembled ill-conditioned 3D matrices", Backend,
                   CONEFLOW_BACKENDS) {
  const SparseMatrix a = assembled_grid_lower(8, 5);  // 1536 dofs
  Backend backend;
  backend.analyze_pattern(a);
  REQUIRE(backend.factorize(a));
  CHECK(relative_residual(backend, a, 3) <= 1e-10);
  const SparseMatrix a2 = assembled_grid_lower(8, 6);  // same pattern, new values
  REQUIRE(backend.factorize(a2));
  CHECK(relative_residual(backend, a2, 4) <= 1e-10);
}

// Cross-check against Eigen's dense LL' on the full matrix. The matrices are diagonally dominant
// (condition < 1e3), so two backward-stable solutions agree to ~cond * eps ~ 1e-13; 1e-10 is safe.
TEST_CASE_TEMPLATE("backend agrees with dense LLT", Backend, CONEFLOW_BACKENDS) {
  for (const Pattern& p : {random_pattern(150, 0.05, 21), arrow_pattern(120, 22), grid3_pattern(4, 23),
                           dense_pattern(30)}) {
    CAPTURE(p.name);
    const SparseMatrix a = dominant_lower(p, 300);
    const Matrix dense = Matrix(SparseMatrix(a.selfadjointView<Eigen::Lower>()));
    const Vector b = random_vector(p.n, 7);
    const Vector x_dense = dense.llt().solve(b);
    Backend backend;
    backend.analyze_pattern(a);
    REQUIRE(backend.factorize(a));
    Vector x = b;
    backend.solve_in_place(x);
    CHECK((x - x_dense).norm() <= 1e-10 * x_dense.norm());
  }
}

TEST_CASE_TEMPLATE("backend reports indefinite matrices and recovers", Backend, CONEFLOW_BACKENDS) {
  for (const Pattern& p : {random_pattern(200, 0.03, 31), grid3_pattern(5, 32), dense_pattern(20),
                           diagonal_pattern(1)}) {
    CAPTURE(p.name);
    const SparseMatrix good = dominant_lower(p, 400);
    SparseMatrix bad = good;
    // e_k' A e_k < 0 makes the matrix indefinite whatever the ordering does.
    bad.coeffRef(p.n / 2, p.n / 2) = -1.0;
    Backend backend;
    backend.analyze_pattern(bad);
    CHECK_FALSE(backend.factorize(bad));
    CHECK_FALSE(backend.ok());
    // A singular (positive semidefinite) matrix must not pass either.
    SparseMatrix zero_row = good;
    zero_row.coeffRef(0, 0) = 0.0;
    for (SparseMatrix::InnerIterator it(zero_row, 0); it; ++it) it.valueRef() = 0.0;
    // (row 0 below the diagonal is only in column 0 of the lower triangle)
    CHECK_FALSE(backend.factorize(zero_row));
    // The same backend factorises an SPD matrix of the same pattern afterwards.
    REQUIRE(backend.factorize(good));
    CHECK(backend.ok());
    CHECK(relative_residual(backend, good, 5) <= 1e-10);
  }
}

TEST_CASE("default backend is a conforming backend") {
  const SparseMatrix a = dominant_lower(grid3_pattern(4, 41), 500);
  coneflow::backend::Default backend;
  backend.analyze_pattern(a);
  REQUIRE(backend.factorize(a));
  CHECK(relative_residual(backend, a, 6) <= 1e-10);
}

TEST_CASE("nested dissection returns a permutation for every conformance pattern") {
  for (const Pattern& p : conformance_patterns()) {
    CAPTURE(p.name);
    const SparseMatrix a = dominant_lower(p, 600);
    coneflow::NestedDissectionOrdering nd;
    nd.leaf_size = 8;  // force dissection even on the small patterns
    const std::vector<Index> perm = nd(a);
    REQUIRE(static_cast<Index>(perm.size()) == p.n);
    std::vector<Index> sorted = perm;
    std::sort(sorted.begin(), sorted.end());
    for (Index k = 0; k < p.n; ++k) CHECK(sorted[static_cast<std::size_t>(k)] == k);
    // and the backend with that ordering still solves
    coneflow::backend::Supernodal backend(nd);
    backend.analyze_pattern(a);
    REQUIRE(backend.factorize(a));
    CHECK(relative_residual(backend, a, 8) <= 1e-10);
  }
}

// The symbolic column counts (Gilbert-Ng-Peyton) must give exactly the nonzeros of Eigen's
// simplicial factor under the same AMD ordering (postordering does not change the fill).
TEST_CASE("supernodal column counts match Eigen's simplicial factor") {
  for (const Pattern& p : {grid3_pattern(7, 51), random_pattern(500, 0.01, 52), arrow_pattern(300, 53),
                           disconnected_pattern(54)}) {
    CAPTURE(p.name);
    const SparseMatrix a = dominant_lower(p, 700);
    Eigen::SimplicialLLT<SparseMatrix, Eigen::Lower, Eigen::AMDOrdering<Index>> eigen;
    eigen.compute(a);
    REQUIRE(eigen.info() == Eigen::Success);
    coneflow::backend::SupernodalAmd amd;
    amd.analyze_pattern(a);
    CHECK(amd.nnz_l() == eigen.matrixL().nestedExpression().nonZeros());
    CHECK(amd.stored_l() >= amd.nnz_l());
    // flops() = sum of squared column counts of that same factor (CHOLMOD's fl convention);
    // integers below 2^53, so exact.
    const SparseMatrix l = eigen.matrixL();
    double flops = 0.0;
    for (Index j = 0; j < l.outerSize(); ++j) {
      const double c = static_cast<double>(l.outerIndexPtr()[j + 1] - l.outerIndexPtr()[j]);
      flops += c * c;
    }
    CHECK(amd.flops() == flops);
  }
}

// Nested dissection is the default because on 3D meshes it beats minimum degree; at worst it
// must stay within 1.5x of AMD's fill (the brief's bound) on a 3D grid with 3 dofs per node.
TEST_CASE("nested dissection fill on a 3D grid is within 1.5x of AMD") {
  const SparseMatrix a = dominant_lower(grid3_pattern(14, 61), 800);  // 8232 dofs
  coneflow::backend::Supernodal nd;
  coneflow::backend::SupernodalAmd amd;
  nd.analyze_pattern(a);
  amd.analyze_pattern(a);
  MESSAGE("nnz(L): nested dissection ", nd.nnz_l(), ", AMD ", amd.nnz_l());
  CHECK(static_cast<double>(nd.nnz_l()) <= 1.5 * static_cast<double>(amd.nnz_l()));
}

// The OpenMP-split dense kernels (blocked diagonal LL', row-blocked triangular solve, column-
// blocked update) only run on large fronts by default; threshold 0 forces them everywhere.
TEST_CASE("supernodal with every dense kernel split over threads") {
  std::vector<Pattern> patterns = conformance_patterns();
  patterns.push_back(dense_pattern(500));  // one 500-column supernode: blocked LL' path
  for (const Pattern& p : patterns) {
    CAPTURE(p.name);
    const SparseMatrix a = dominant_lower(p, 900);
    coneflow::backend::Supernodal backend;
    backend.set_parallel_threshold(0.0);
    backend.analyze_pattern(a);
    REQUIRE(backend.factorize(a));
    CHECK(relative_residual(backend, a, 9) <= 1e-10);
    SparseMatrix bad = a;
    bad.coeffRef(p.n - 1, p.n - 1) = -1.0;
    CHECK_FALSE(backend.factorize(bad));
  }
  const SparseMatrix a = assembled_grid_lower(8, 10);
  coneflow::backend::Supernodal backend;
  backend.set_parallel_threshold(0.0);
  backend.analyze_pattern(a);
  REQUIRE(backend.factorize(a));
  CHECK(relative_residual(backend, a, 11) <= 1e-10);
}

TEST_CASE("supernodal rejects a different pattern and bad input") {
  const SparseMatrix a = dominant_lower(random_pattern(100, 0.05, 71), 1000);
  const SparseMatrix other = dominant_lower(random_pattern(100, 0.05, 72), 1000);
  coneflow::backend::Supernodal backend;
  backend.analyze_pattern(a);
  CHECK_THROWS_AS(backend.factorize(other), coneflow::Error);
  CHECK_THROWS_AS(backend.analyze_pattern(SparseMatrix(3, 4)), coneflow::Error);
  Vector wrong(7);
  REQUIRE(backend.factorize(a));
  CHECK_THROWS_AS(backend.solve_in_place(wrong), coneflow::Error);
  coneflow::backend::Supernodal fresh;
  Vector x = Vector::Ones(100);
  CHECK_THROWS_AS(fresh.solve_in_place(x), coneflow::Error);
}

// The factor is a deterministic function of the matrix whatever the number of threads only up to
// rounding: the split kernels sum the same products in other orders. The solutions then differ
// by a few ulps times the condition number of the (diagonally dominant, cond < ~10) matrices:
// 1e-12 relative leaves a margin of ~1000 while a race or a missed block gives O(1) differences.
TEST_CASE("supernodal gives the same solution with 1 and 2 threads") {
#ifdef _OPENMP
  const int saved = omp_get_max_threads();
  std::vector<Pattern> patterns = {grid3_pattern(8, 81), dense_pattern(500), arrow_pattern(300, 82)};
  for (const Pattern& p : patterns) {
    CAPTURE(p.name);
    const SparseMatrix a = dominant_lower(p, 910);
    const Vector b = multiply(a, random_vector(p.n, 83));
    Vector x[2] = {b, b};
    for (int t = 1; t <= 2; ++t) {
      omp_set_num_threads(t);
      coneflow::backend::Supernodal backend;
      backend.set_parallel_threshold(0.0);  // every kernel split when t = 2
      backend.analyze_pattern(a);
      REQUIRE(backend.factorize(a));
      backend.solve_in_place(x[t - 1]);
    }
    omp_set_num_threads(saved);
    CHECK((x[1] - x[0]).norm() <= 1e-12 * x[0].norm());
    CHECK((multiply(a, x[1]) - b).norm() <= 1e-10 * b.norm());
  }
#else
  MESSAGE("built without OpenMP: one thread only");
#endif
}

#ifdef CONEFLOW_HAVE_CHOLMOD
// BlasKernels changes only the dense kernels: same ordering, supernodes and fill as the Eigen
// kernels, and the same solution to rounding (1e-12 as above: diagonally dominant matrix). 3D grid
// with 3 dofs per node, 3000 dofs: top fronts of hundreds of columns, where the BLAS blocks.
TEST_CASE("supernodal on the BLAS matches the Eigen kernels") {
  REQUIRE(coneflow::detail::blas_api().ok());
  const SparseMatrix a = dominant_lower(grid3_pattern(10, 84), 920);
  coneflow::backend::SupernodalEigen eigen_kernels;
  coneflow::backend::SupernodalBlas blas_kernels;
  eigen_kernels.analyze_pattern(a);
  blas_kernels.analyze_pattern(a);
  CHECK(blas_kernels.nnz_l() == eigen_kernels.nnz_l());
  CHECK(blas_kernels.permutation() == eigen_kernels.permutation());
  REQUIRE(eigen_kernels.factorize(a));
  REQUIRE(blas_kernels.factorize(a));
  const Vector b = multiply(a, random_vector(static_cast<Index>(a.rows()), 85));
  Vector x0 = b, x1 = b;
  eigen_kernels.solve_in_place(x0);
  blas_kernels.solve_in_place(x1);
  CHECK((x1 - x0).norm() <= 1e-12 * x0.norm());
  CHECK(std::string(coneflow::backend::SupernodalBlas::name) == "supernodal-blas");
}
#endif

namespace {

/// P2-like stiffness: 27-node (quadratic) hexahedra on a cells^3 grid, 3 dofs per node, so each
/// node couples to the 5^3 - 1 neighbours of a quadratic element patch like a P2 tetrahedral
/// stiffness does. Per element K_e = B'B + 1e-2 I with B a random 75x81 matrix (rank deficient by
/// 6 like a stiffness without its rigid modes): SPD, ill-conditioned the way FEM matrices are.
SparseMatrix assembled_q2_grid_lower(Index cells, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  const Index m = 2 * cells + 1;  // nodes per direction
  const Index n = 3 * m * m * m;
  std::vector<Triplet> t;
  Eigen::Matrix<double, 75, 81> b;
  for (Index z = 0; z < cells; ++z)
    for (Index y = 0; y < cells; ++y)
      for (Index x = 0; x < cells; ++x) {
        Index dofs[81];
        int k = 0;
        for (Index c = 0; c < 27; ++c) {
          const Index node = ((2 * z + c / 9) * m + (2 * y + (c / 3) % 3)) * m + 2 * x + c % 3;
          for (Index d = 0; d < 3; ++d) dofs[k++] = 3 * node + d;
        }
        for (Index i = 0; i < 75; ++i)
          for (Index j = 0; j < 81; ++j) b(i, j) = g(rng);
        const Eigen::Matrix<double, 81, 81> ke =
            b.transpose() * b + 1e-2 * Eigen::Matrix<double, 81, 81>::Identity();
        for (Index j = 0; j < 81; ++j)
          for (Index i = 0; i < 81; ++i)
            if (dofs[i] >= dofs[j]) t.emplace_back(dofs[i], dofs[j], ke(i, j));
      }
  SparseMatrix a(n, n);
  a.setFromTriplets(t.begin(), t.end());
  return a;
}

/// Block-diagonal lower triangle diag(a, b) (a disconnected pattern: a forest of two trees).
SparseMatrix block_diagonal_lower(const SparseMatrix& a, const SparseMatrix& b) {
  std::vector<Triplet> t;
  for (Index j = 0; j < a.outerSize(); ++j)
    for (SparseMatrix::InnerIterator it(a, j); it; ++it) t.emplace_back(it.row(), j, it.value());
  const Index off = static_cast<Index>(a.rows());
  for (Index j = 0; j < b.outerSize(); ++j)
    for (SparseMatrix::InnerIterator it(b, j); it; ++it)
      t.emplace_back(off + it.row(), off + j, it.value());
  SparseMatrix c(off + b.rows(), off + b.cols());
  c.setFromTriplets(t.begin(), t.end());
  return c;
}

}  // namespace

// Tree-level parallelism (issue 5): analyze_pattern at 2 threads splits the supernodal tree into
// independent subtrees (OpenMP tasks) and top separators; factorize must then give the factor of
// the serial postorder. Each supernode does the same arithmetic in the same order on any thread,
// so the factor differs from the serial one only where a big kernel is split over the threads
// (threshold 0 forces that everywhere: the taskloop path inside the tree tasks), by rounding:
// 1e-12 relative in the Frobenius norm is ~1e4 ulps of margin against an O(1) race or a missing
// update. Residual bound 1e-12: backward stability gives ||A x - b|| <~ c n eps ||A|| ||x||; with
// b = A x_true for a random x_true, ||b|| ~ ||A||_F ||x|| / sqrt(n) on these matrices, so the
// bound is ~1e-13 for n ~ 4e3-6e3 (measured ~1e-15-1e-14), and a wrong entry of L gives O(1).
TEST_CASE("supernodal tree-parallel factorisation equals the serial one") {
#ifdef _OPENMP
  const int saved = omp_get_max_threads();
  struct Case {
    std::string name;
    SparseMatrix a;
    bool expect_split;  // big enough for the schedule to split the tree at 2 threads
  };
  const SparseMatrix q2 = assembled_q2_grid_lower(5, 91);  // 3993 dofs
  std::vector<Case> cases;
  cases.push_back({"P2-like 3D stiffness (Q2 hexahedra, 5^3 cells)", q2, true});
  cases.push_back({"disconnected: two P2-like stiffness blocks",
                   block_diagonal_lower(assembled_q2_grid_lower(4, 92), assembled_q2_grid_lower(3, 93)),
                   true});
  cases.push_back({"disconnected components (random, chain, isolated)",
                   dominant_lower(disconnected_pattern(94), 930), false});
  for (const Case& c : cases) {
    CAPTURE(c.name);
    const Vector b = multiply(c.a, random_vector(static_cast<Index>(c.a.rows()), 95));
    for (double threshold : {5e7, 0.0}) {
      CAPTURE(threshold);
      SparseMatrix l[2];
      for (int t = 1; t <= 2; ++t) {
        CAPTURE(t);
        omp_set_num_threads(t);
        coneflow::backend::Supernodal backend;
        backend.set_parallel_threshold(threshold);
        backend.set_parallel_solve(true);
        backend.analyze_pattern(c.a);
        if (t == 1) CHECK(backend.subtree_tasks() == 1);
        if (t == 2 && c.expect_split) {
          CHECK(backend.subtree_tasks() >= 4);  // at least 2 subtrees per thread
          CHECK(backend.top_supernodes() >= 1);
        }
        REQUIRE(backend.factorize(c.a));
        Vector x = b;
        backend.solve_in_place(x);  // the subtree-parallel solve at 2 threads
        const double residual = (multiply(c.a, x) - b).norm() / b.norm();
        Vector x_serial = b;
        backend.set_parallel_solve(false);
        backend.solve_in_place(x_serial);
        backend.set_parallel_solve(true);
        // the two solves differ only in the order the top columns' updates are summed
        CHECK((x - x_serial).norm() <= 1e-12 * x_serial.norm());
        // Several right-hand sides in one pass, with either schedule: each column is its single
        // solve up to the rounding of the blocked kernels (a misplaced column or top update
        // would be O(1) off).
        const Index n = static_cast<Index>(b.size());
        Matrix B(n, 3);
        B.col(0) = b;
        B.col(1) = random_vector(n, 96);
        B.col(2) = -3.0 * b + B.col(1);
        for (bool parallel : {false, true}) {
          CAPTURE(parallel);
          backend.set_parallel_solve(parallel);
          Matrix X = B;
          backend.solve_in_place(X);
          for (Index col = 0; col < 3; ++col) {
            Vector xc = B.col(col);
            backend.solve_in_place(xc);
            CHECK((X.col(col) - xc).norm() <= 1e-13 * xc.norm());
          }
        }
        backend.set_parallel_solve(true);
        MESSAGE(c.name, ", ", t, " thread(s), threshold ", threshold, ": residual ", residual,
                ", subtrees ", backend.subtree_tasks(), ", top supernodes ", backend.top_supernodes());
        CHECK(residual <= 1e-12);
        l[t - 1] = backend.factor_l();
        // refactorisation with new values on the same schedule (counters reset, stacks reused)
        REQUIRE(backend.factorize(c.a));
        CHECK((backend.factor_l() - l[t - 1]).norm() == 0.0);
      }
      omp_set_num_threads(saved);
      const double diff = (l[1] - l[0]).norm(), ref = l[0].norm();
      MESSAGE(c.name, ", threshold ", threshold, ": |L(2) - L(1)| / |L(1)| = ", diff / ref);
      CHECK(diff <= 1e-12 * ref);
    }
  }
  omp_set_num_threads(saved);
#else
  MESSAGE("built without OpenMP: one thread only");
#endif
}

// A matrix that is not positive definite must be reported from inside the tree tasks too (a
// failing subtree or top separator stops the others), and the backend must recover afterwards.
TEST_CASE("supernodal tree-parallel factorisation reports indefinite matrices") {
#ifdef _OPENMP
  const int saved = omp_get_max_threads();
  omp_set_num_threads(2);
  const SparseMatrix good = assembled_q2_grid_lower(4, 96);
  coneflow::backend::Supernodal backend;
  backend.analyze_pattern(good);
  REQUIRE(backend.subtree_tasks() > 1);
  const std::vector<Index>& perm = backend.permutation();
  // e_k' A e_k < 0 for the first, a middle and the last column of the factor: a leaf subtree,
  // somewhere inside, and the root separator.
  for (Index k : {Index{0}, static_cast<Index>(good.rows() / 2), static_cast<Index>(good.rows() - 1)}) {
    CAPTURE(k);
    SparseMatrix bad = good;
    bad.coeffRef(perm[k], perm[k]) = -1.0;
    CHECK_FALSE(backend.factorize(bad));
    CHECK_FALSE(backend.ok());
  }
  REQUIRE(backend.factorize(good));
  CHECK(relative_residual(backend, good, 97) <= 1e-12);  // as in the test above
  omp_set_num_threads(saved);
#else
  MESSAGE("built without OpenMP: one thread only");
#endif
}

namespace {

// The instruction sets of the SIMD kernels this CPU runs, None (Eigen's kernels) first.
std::vector<coneflow::SimdIsa> runnable_isas() {
  std::vector<coneflow::SimdIsa> isas;
  for (coneflow::SimdIsa isa :
       {coneflow::SimdIsa::None, coneflow::SimdIsa::Avx2, coneflow::SimdIsa::Avx512})
    if (coneflow::detail::simd::supported(isa)) isas.push_back(isa);
  return isas;
}

// A rows x cols matrix of uniform entries in [-1, 1], column by column from rng.
Matrix uniform_matrix(std::mt19937& rng, Index rows, Index cols) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Matrix x(rows, cols);
  for (Index j = 0; j < cols; ++j)
    for (Index i = 0; i < rows; ++i) x(i, j) = u(rng);
  return x;
}

}  // namespace

// The micro-kernels against Eigen's product, on sizes that end inside and on the edges of the
// register tiles (24 x 8, 12 x 4), the row block (96) and the depth panel (256), with leading
// dimensions larger than the rows. A misplaced tile, a lost edge or a wrong panel offset is an
// O(1) error; rounding is ~k eps.
TEST_CASE("SIMD products equal Eigen's C -= A B' on every tile edge") {
  const std::vector<coneflow::SimdIsa> isas = runnable_isas();
  MESSAGE("best instruction set here: ",
          coneflow::detail::simd::to_string(coneflow::detail::simd::best_isa()));
  std::mt19937 rng(31);
  auto random = [&rng](Index rows, Index cols) { return uniform_matrix(rng, rows, cols); };
  int products = 0;
  for (coneflow::SimdIsa isa : isas) {
    if (isa == coneflow::SimdIsa::None) {
      Matrix c = random(3, 3);
      const Matrix c0 = c;
      CHECK_FALSE(coneflow::detail::simd::gemm_nt_sub(isa, 3, 3, 3, c.data(), 3, c.data(), 3,
                                                      c.data(), 3));
      CHECK(c == c0);  // None leaves the product to the caller
      continue;
    }
    CAPTURE(coneflow::detail::simd::to_string(isa));
    for (Index m : {1, 11, 12, 13, 24, 25, 97, 200})
      for (Index n : {1, 4, 7, 8, 9, 33})
        for (Index k : {1, 5, 256, 300}) {
          CAPTURE(m);
          CAPTURE(n);
          CAPTURE(k);
          const Matrix a = random(m + 3, k), b = random(n + 2, k);
          Matrix c = random(m + 5, n);
          Matrix expected = c;
          expected.topRows(m).noalias() -= a.topRows(m) * b.topRows(n).transpose();
          REQUIRE(coneflow::detail::simd::gemm_nt_sub(isa, m, n, k, a.data(), a.rows(), b.data(),
                                                      b.rows(), c.data(), c.rows()));
          CHECK((c - expected).cwiseAbs().maxCoeff() <= 1e-13 * static_cast<double>(k));
          CHECK(c.bottomRows(5) == expected.bottomRows(5));  // rows beyond m untouched
          ++products;
        }
  }
  if (isas.size() == 1) MESSAGE("no AVX2/AVX-512 here: only the portable path was checked");
  MESSAGE(products, " products checked");
}

// The triangular solves' matrix-vector products y += alpha A x (alpha = -1 here: the sign must
// reach every column group and the remainder) and y -= A' x against Eigen's, on
// sizes around the kernels' 4-column groups and 4- and 8-row steps, with a leading dimension
// larger than the rows (as a supernode's panel below its diagonal block).
TEST_CASE("SIMD matrix-vector products equal Eigen's") {
  std::mt19937 rng(37);
  auto random = [&rng](Index rows, Index cols) { return uniform_matrix(rng, rows, cols); };
  int products = 0;
  for (coneflow::SimdIsa isa : runnable_isas()) {
    CAPTURE(coneflow::detail::simd::to_string(isa));
    for (Index m : {1, 3, 4, 7, 8, 9, 17, 250})
      for (Index n : {1, 3, 4, 5, 8, 13}) {
        CAPTURE(m);
        CAPTURE(n);
        const Matrix a = random(m + 6, n);  // rows m.. m+5 are not part of the product
        const Matrix x = random(n, 1), xt = random(m, 1);
        Matrix y = random(m + 2, 1), yt = random(n + 2, 1);
        const Matrix y0 = y, yt0 = yt;
        const bool ran = coneflow::detail::simd::gemv_n_add(isa, m, n, -1.0, a.data(), a.rows(),
                                                            x.data(), y.data());
        const bool ran_t = coneflow::detail::simd::gemv_t_sub(isa, m, n, a.data(), a.rows(),
                                                              xt.data(), yt.data());
        CHECK(ran == (isa != coneflow::SimdIsa::None));
        CHECK(ran_t == ran);
        if (!ran) {
          CHECK(y == y0);  // None leaves the product to the caller
          CHECK(yt == yt0);
          continue;
        }
        const Matrix expected = y0.topRows(m) - a.topRows(m) * x;
        const Matrix expected_t = yt0.topRows(n) - a.topRows(m).transpose() * xt;
        CHECK((y.topRows(m) - expected).cwiseAbs().maxCoeff() <= 1e-14 * static_cast<double>(n));
        CHECK((yt.topRows(n) - expected_t).cwiseAbs().maxCoeff() <=
              1e-14 * static_cast<double>(m + 1));
        CHECK(y.bottomRows(2) == y0.bottomRows(2));  // entries beyond m untouched
        CHECK(yt.bottomRows(2) == yt0.bottomRows(2));
        ++products;
      }
  }
  MESSAGE(products, " matrix-vector product pairs checked");
}

// An SPD test matrix q = b b' + n I (b uniform in [-1, 1], from `rng`), its lower Cholesky factor
// l by Eigen, and l in the small-block kernels' prepare_solves form.
struct SmallFactor {
  Matrix q, l, prepared;
};
SmallFactor small_factor(std::mt19937& rng, Index n) {
  const Matrix b = uniform_matrix(rng, n, n);
  SmallFactor f;
  f.q = b * b.transpose() + static_cast<double>(n) * Matrix::Identity(n, n);
  f.l = f.q.llt().matrixL();
  f.prepared = f.l;  // prepare_solves writes the whole strictly upper triangle (the mirror)
  coneflow::detail::small_dense::prepare_solves(f.prepared.data(), n);
  return f;
}

// The condensed KKT's small-block kernels (linalg/small_dense.hpp), portable and AVX2+FMA forms
// (wide = false, true; true only where the CPU has them), against Eigen on an SPD matrix's
// factor: sizes with and without a compile-time N, around the 4-column panels (n = 1..9, 10,
// 13, 24, 30) and with 1..7 columns of Y. The solves must use the factor in prepare_solves
// form (mirrored L', inverted diagonal): the diagonal holds 1 / L(j, j), so a kernel that read
// it as L(j, j) would miss by O(1).
template <int N>
void check_small_kernels(Index n, bool wide, int& checked) {
  namespace small_dense = coneflow::detail::small_dense;
  std::mt19937 rng(static_cast<unsigned>(41 + n));
  const SmallFactor f = small_factor(rng, n);
  const Matrix& l = f.l;
  const Matrix& prepared = f.prepared;
  const Matrix rhs = uniform_matrix(rng, n, 1);
  Matrix x = rhs;
  small_dense::solve_lower<N>(wide, prepared.data(), n, x.data());
  const Matrix forward = l.triangularView<Eigen::Lower>().solve(rhs);
  CHECK((x - forward).cwiseAbs().maxCoeff() <= 1e-13 * (1 + forward.cwiseAbs().maxCoeff()));
  x = rhs;
  small_dense::solve_lower_transpose<N>(wide, prepared.data(), n, x.data());
  const Matrix backward = l.transpose().triangularView<Eigen::Upper>().solve(rhs);
  CHECK((x - backward).cwiseAbs().maxCoeff() <= 1e-13 * (1 + backward.cwiseAbs().maxCoeff()));
  for (Index ne = 1; ne <= 7; ++ne) {
    const Matrix y = uniform_matrix(rng, n, ne), t = uniform_matrix(rng, n, 1);
    const Matrix yy = uniform_matrix(rng, ne, 1);
    Matrix out = uniform_matrix(rng, ne + 1, 1), tt = t;  // out's last entry must stay
    const Matrix out0 = out;
    small_dense::add_transposed_product<N>(wide, y.data(), n, ne, t.data(), out.data());
    small_dense::subtract_product<N>(wide, y.data(), n, ne, yy.data(), tt.data());
    const Matrix expected = out0.topRows(ne) + y.transpose() * t;
    const Matrix expected_t = t - y * yy;
    CHECK((out.topRows(ne) - expected).cwiseAbs().maxCoeff() <=
          1e-14 * static_cast<double>(n + 1));
    CHECK(out(ne, 0) == out0(ne, 0));
    CHECK((tt - expected_t).cwiseAbs().maxCoeff() <= 1e-14 * static_cast<double>(ne + 1));
    ++checked;
  }
}

// cholesky_prepared and solve_gram (the assembly of S's E Q^{-1} E'), portable and AVX2+FMA:
// the factor in the solves' form, and Y = L^{-1} E' and the lower triangle of Y'Y
// against Eigen's, for ne across the 4-row vectors and the 8-vector chunks (1..9, 16, 29..33,
// 40 = one chunk of 8 vectors and one of 2), and with y_ready (Y given, only its Gram). Y
// starts as 7s and must be written whole; with y_ready it must stay as given.
template <int N>
void check_solve_gram(Index n, bool wide, int& checked) {
  namespace small_dense = coneflow::detail::small_dense;
  std::mt19937 rng(static_cast<unsigned>(43 + n));
  const SmallFactor f = small_factor(rng, n);
  const Matrix &q = f.q, &l = f.l, &prepared = f.prepared;
  // cholesky_prepared gives that form straight from Q's lower triangle (the upper one is 7s,
  // so a kernel that read it would miss by O(1)), and refuses a pivot <= 0 or NaN.
  Matrix own = q;
  own.triangularView<Eigen::StrictlyUpper>().setConstant(7.0);
  REQUIRE(small_dense::cholesky_prepared<N>(wide, own.data(), n));
  CHECK((own - prepared).cwiseAbs().maxCoeff() <= 1e-13 * (1 + prepared.cwiseAbs().maxCoeff()));
  Matrix indefinite = q;
  indefinite(n - 1, n - 1) = -1.0;
  CHECK_FALSE(small_dense::cholesky_prepared<N>(wide, indefinite.data(), n));
  Matrix not_finite = q;
  not_finite(n - 1, 0) = std::nan("");
  CHECK_FALSE(small_dense::cholesky_prepared<N>(wide, not_finite.data(), n));
  for (Index ne : {1, 2, 3, 4, 5, 6, 7, 8, 9, 16, 29, 30, 31, 32, 33, 40}) {
    CAPTURE(ne);
    const Matrix e = uniform_matrix(rng, ne, n);
    const Matrix y_ref = l.triangularView<Eigen::Lower>().solve(e.transpose());
    const Matrix gram_ref = y_ref.transpose() * y_ref;
    const Index ld = small_dense::padded_rows(ne);
    const double scale = 1 + y_ref.cwiseAbs().maxCoeff();
    for (bool y_ready : {false, true}) {
      CAPTURE(y_ready);
      Matrix y = y_ready ? y_ref : Matrix::Constant(n, ne, 7.0);
      std::vector<double> z(static_cast<std::size_t>(ld * n), std::nan("")),
          m(static_cast<std::size_t>(ld * ld), std::nan(""));
      small_dense::solve_gram<N>(wide, prepared.data(), n, e.data(), ne, y.data(), y_ready,
                                 z.data(), m.data());
      if (y_ready)
        CHECK(y == y_ref);
      else
        CHECK((y - y_ref).cwiseAbs().maxCoeff() <= 1e-13 * scale);
      double worst = 0;
      for (Index c = 0; c < ne; ++c)
        for (Index i = c; i < ne; ++i)
          worst = std::max(worst,
                           std::abs(m[static_cast<std::size_t>(i + c * ld)] - gram_ref(i, c)));
      CHECK(worst <= 1e-13 * scale * scale * static_cast<double>(n));
      ++checked;
    }
  }
}

// Runs check(size, n, wide, checked) for the portable and, where the CPU has it, the AVX2 form
// (wide = false, true) of the small-block kernels: n = 1..max_dynamic and `more_dynamic` without
// a compile-time size (size = Eigen::Dynamic), and 10, 24, 30 with one. Returns the forms run.
template <class Check>
int for_each_small_block_size(Index max_dynamic, std::initializer_list<Index> more_dynamic,
                              int& checked, Check&& check) {
  std::vector<bool> forms = {false};
  if (coneflow::detail::small_dense::wide_kernels()) forms.push_back(true);
  for (bool wide : forms) {
    CAPTURE(wide);
    for (Index n = 1; n <= max_dynamic; ++n) {
      CAPTURE(n);
      check(std::integral_constant<int, Eigen::Dynamic>{}, n, wide, checked);
    }
    check(std::integral_constant<int, 10>{}, 10, wide, checked);
    check(std::integral_constant<int, 24>{}, 24, wide, checked);
    check(std::integral_constant<int, 30>{}, 30, wide, checked);
    for (Index n : more_dynamic)
      check(std::integral_constant<int, Eigen::Dynamic>{}, n, wide, checked);
  }
  MESSAGE(checked, " kernel cases checked, wide forms ",
          std::string(forms.size() > 1 ? "run" : "not run (CPU)"));
  return static_cast<int>(forms.size());
}

TEST_CASE("cholesky_prepared and solve_gram equal Eigen's factor, triangular solve and Gram") {
  int checked = 0;
  auto check = [](auto size, Index n, bool wide, int& count) {
    check_solve_gram<decltype(size)::value>(n, wide, count);
  };
  const int forms = for_each_small_block_size(5, {24}, checked, check);
  CHECK(checked == 9 * 16 * 2 * forms);
}

TEST_CASE("small-block kernels equal Eigen's triangular solves and products") {
  int checked = 0;
  auto check = [](auto size, Index n, bool wide, int& count) {
    check_small_kernels<decltype(size)::value>(n, wide, count);
  };
  const int forms = for_each_small_block_size(9, {13, 24}, checked, check);
  CHECK(checked == 7 * 14 * forms);
}

// The whole factorisation with each instruction set against Eigen's kernels: a P2-like
// stiffness (supernodes of all sizes), and a dense 600 x 600 matrix (one supernode: the blocked
// LL' with its halving triangular solve and rank updates), on 1 and 2 threads, with the kernels
// split over the threads (threshold 0) and not. The factors are the same up to the rounding of
// a different summation order.
TEST_CASE("supernodal with the SIMD kernels matches Eigen's kernels") {
#ifdef _OPENMP
  const int saved = omp_get_max_threads();
  const std::vector<int> thread_counts = {1, 2};
#else
  const std::vector<int> thread_counts = {1};
#endif
  const SparseMatrix matrices[2] = {assembled_q2_grid_lower(4, 41),
                                    dominant_lower(dense_pattern(600), 42)};
  for (const SparseMatrix& a : matrices) {
    CAPTURE(a.rows());
    for (int threads : thread_counts) {
      CAPTURE(threads);
#ifdef _OPENMP
      omp_set_num_threads(threads);
#endif
      for (double threshold : {5e7, 0.0}) {
        CAPTURE(threshold);
        coneflow::backend::SupernodalEigen reference;
        reference.set_parallel_threshold(threshold);
        reference.analyze_pattern(a);
        REQUIRE(reference.factorize(a));
        const SparseMatrix l_ref = reference.factor_l();
        CHECK(reference.instruction_set() == coneflow::SimdIsa::None);
        for (coneflow::SimdIsa isa : runnable_isas()) {
          CAPTURE(coneflow::detail::simd::to_string(isa));
          coneflow::backend::Supernodal backend;
          backend.set_instruction_set(isa);
          CHECK(backend.instruction_set() == isa);
          backend.set_parallel_threshold(threshold);
          backend.analyze_pattern(a);
          REQUIRE(backend.factorize(a));
          const double diff = (backend.factor_l() - l_ref).norm() / l_ref.norm();
          CHECK(diff <= 1e-12);  // as the tree-parallel factor against the serial one
          CHECK(relative_residual(backend, a, 43) <= 1e-12);
          // an indefinite matrix is still reported with these kernels
          SparseMatrix bad = a;
          bad.coeffRef(a.rows() - 1, a.rows() - 1) = -1e3 * std::abs(a.coeff(a.rows() - 1, a.rows() - 1));
          CHECK_FALSE(backend.factorize(bad));
        }
      }
    }
  }
#ifdef _OPENMP
  omp_set_num_threads(saved);
#endif
  CHECK(coneflow::backend::Supernodal::name == std::string("supernodal"));
  CHECK(coneflow::backend::SupernodalEigen::name == std::string("supernodal-eigen"));
}

// An instruction set the kernels cannot use is an Error naming the backend, the value and what
// is allowed, never a silent no-op.
TEST_CASE("set_instruction_set refuses what the kernels cannot run") {
  coneflow::backend::SupernodalEigen eigen_kernels;
  eigen_kernels.set_instruction_set(coneflow::SimdIsa::None);  // the only allowed value
  try {
    eigen_kernels.set_instruction_set(coneflow::SimdIsa::Avx2);
    FAIL("no Error for AVX2 on Eigen's kernels");
  } catch (const coneflow::Error& e) {
    const std::string what = e.what();
    CHECK(what.find("supernodal-eigen") != std::string::npos);
    CHECK(what.find("avx2") != std::string::npos);
    CHECK(what.find("allowed: none") != std::string::npos);
  }
  CHECK(eigen_kernels.instruction_set() == coneflow::SimdIsa::None);
  coneflow::backend::Supernodal simd_kernels;
  const coneflow::SimdIsa best = simd_kernels.instruction_set();
  if (best != coneflow::SimdIsa::Avx512) {  // a CPU without AVX-512: asking for it is refused
    CHECK_THROWS_AS(simd_kernels.set_instruction_set(coneflow::SimdIsa::Avx512), coneflow::Error);
    CHECK(simd_kernels.instruction_set() == best);
  }
  simd_kernels.set_instruction_set(coneflow::SimdIsa::None);
  CHECK(simd_kernels.instruction_set() == coneflow::SimdIsa::None);
}
