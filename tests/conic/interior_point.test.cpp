// Interior-point method on problems with known optima, and on infeasible / unbounded problems.
// Tolerances: the solver stops at relative residuals and gap <= 1e-8 (Settings defaults), so an
// optimum of magnitude ~1 is asserted to 1e-6, which a wrong cone, scaling or sign cannot meet.
#include <doctest/doctest.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <vector>

#include "coneflow/conic/interior_point.hpp"
#include "support/thread_counts.hpp"
#ifdef _OPENMP
#include <omp.h>
#endif

using namespace coneflow;

namespace {

SparseMatrix dense_to_sparse(const Matrix& M) {
  SparseMatrix S = M.sparseView();
  S.makeCompressed();
  return S;
}

ConicProblem make(const Matrix& A, const Vector& b, const Vector& q, std::vector<ConeSpec> cones,
                  const Matrix& P = Matrix()) {
  ConicProblem p;
  p.A = dense_to_sparse(A);
  p.b = b;
  p.q = q;
  p.cones = std::move(cones);
  if (P.size()) {
    Matrix U = P.triangularView<Eigen::Upper>();
    p.P = dense_to_sparse(U);
  } else {
    p.P = SparseMatrix(q.size(), q.size());
  }
  return p;
}

}  // namespace

TEST_CASE("LP: two-variable polytope, optimum -14/5 at (8/5, 6/5)") {
  Matrix A(4, 2);
  A << 1, 2, 3, 1, -1, 0, 0, -1;
  Vector b(4);
  b << 4, 6, 0, 0;
  Vector q(2);
  q << -1, -1;
  const Solution sol = solve(make(A, b, q, {nonnegative_cone(4)}));
  REQUIRE(sol.info.status == Status::Solved);
  CHECK(sol.info.primal_objective == doctest::Approx(-2.8).epsilon(1e-7));
  CHECK(sol.x[0] == doctest::Approx(1.6).epsilon(1e-6));
  CHECK(sol.x[1] == doctest::Approx(1.2).epsilon(1e-6));
  // Duals of the two active rows: 2/5 and 1/5 (solve y1 + 3 y2 = 1, 2 y1 + y2 = 1).
  CHECK(sol.z[0] == doctest::Approx(0.4).epsilon(1e-6));
  CHECK(sol.z[1] == doctest::Approx(0.2).epsilon(1e-6));
  CHECK(sol.info.iterations <= 25);
}

TEST_CASE("LP with equalities and an objective constant") {
  // min x0 + 2 x1 + 3 x2 + 10 s.t. x0 + x1 + x2 = 1, x >= 0  ->  11 at x = e0.
  Matrix A(4, 3);
  A << 1, 1, 1, -1, 0, 0, 0, -1, 0, 0, 0, -1;
  Vector b(4);
  b << 1, 0, 0, 0;
  Vector q(3);
  q << 1, 2, 3;
  ConicProblem p = make(A, b, q, {zero_cone(1), nonnegative_cone(3)});
  p.objective_constant = 10;
  const Solution sol = solve(p);
  REQUIRE(sol.info.status == Status::Solved);
  CHECK(sol.info.primal_objective == doctest::Approx(11).epsilon(1e-8));
  CHECK(sol.x[0] == doctest::Approx(1).epsilon(1e-6));
}

TEST_CASE("SOCP: max y + z on the unit disc is sqrt(2)") {
  Matrix A(3, 2);
  A << 0, 0, -1, 0, 0, -1;
  Vector b(3);
  b << 1, 0, 0;
  Vector q(2);
  q << -1, -1;
  const Solution sol = solve(make(A, b, q, {second_order_cone(3)}));
  REQUIRE(sol.info.status == Status::Solved);
  CHECK(sol.info.primal_objective == doctest::Approx(-std::sqrt(2.0)).epsilon(1e-8));
  CHECK(sol.x[0] == doctest::Approx(1 / std::sqrt(2.0)).epsilon(1e-6));
  // The dual is the cone's normal at the optimum, z = (sqrt2, -1, -1) up to the sign convention.
  CHECK(sol.z[0] == doctest::Approx(std::sqrt(2.0)).epsilon(1e-6));
}

TEST_CASE("Rotated SOCP: min t s.t. 2 t * 1 >= x^2, x = 3 gives 4.5") {
  Matrix A(4, 2);
  A << 0, 1, -1, 0, 0, 0, 0, -1;
  Vector b(4);
  b << 3, 0, 1, 0;
  Vector q(2);
  q << 1, 0;
  const Solution sol = solve(make(A, b, q, {zero_cone(1), rotated_second_order_cone(3)}));
  REQUIRE(sol.info.status == Status::Solved);
  CHECK(sol.info.primal_objective == doctest::Approx(4.5).epsilon(1e-8));
  // The returned slack (after the zero row) lies in the rotated cone itself: s = (t, 1, x), on
  // its boundary 2 t v = x^2.
  CHECK(sol.s[1] == doctest::Approx(4.5).epsilon(1e-6));
  CHECK(sol.s[2] == doctest::Approx(1).epsilon(1e-7));
  CHECK(sol.s[3] == doctest::Approx(3).epsilon(1e-7));
  CHECK(2 * sol.s[1] * sol.s[2] == doctest::Approx(sol.s[3] * sol.s[3]).epsilon(1e-6));
}

TEST_CASE("QP: min 1/2|x|^2 - x0 - x1 s.t. x0 + x1 <= 1 gives -3/4") {
  Matrix A(1, 2);
  A << 1, 1;
  Vector b(1);
  b << 1;
  Vector q(2);
  q << -1, -1;
  const Matrix P = Matrix::Identity(2, 2);
  const Solution sol = solve(make(A, b, q, {nonnegative_cone(1)}, P));
  REQUIRE(sol.info.status == Status::Solved);
  CHECK(sol.info.primal_objective == doctest::Approx(-0.75).epsilon(1e-8));
  CHECK(sol.x[0] == doctest::Approx(0.5).epsilon(1e-6));
  CHECK(sol.z[0] == doctest::Approx(0.5).epsilon(1e-6));
}

TEST_CASE("QP with a dense coupling P and an equality, against the KKT solution") {
  // min 1/2 x'Px + q'x s.t. 1'x = 1: x = P^{-1}(1 y - q) with y from 1'x = 1.
  Matrix P(3, 3);
  P << 4, 1, 0.5, 1, 3, 0.2, 0.5, 0.2, 2;
  Vector q(3);
  q << 1, -2, 0.5;
  Matrix A = Matrix::Ones(1, 3);
  Vector b = Vector::Ones(1);
  const Solution sol = solve(make(A, b, q, {zero_cone(1)}, P));
  REQUIRE(sol.info.status == Status::Solved);
  const Eigen::LDLT<Matrix> f(P);
  const Vector Pi1 = f.solve(Vector::Ones(3)), Piq = f.solve(q);
  const double y = (1 + Vector::Ones(3).dot(Piq)) / Vector::Ones(3).dot(Pi1);
  const Vector x = Pi1 * y - Piq;
  CHECK((sol.x - x).norm() <= 1e-7 * x.norm());
  CHECK(sol.info.primal_objective == doctest::Approx(0.5 * x.dot(P * x) + q.dot(x)).epsilon(1e-8));
}

TEST_CASE("SDP: min trace(CX) s.t. trace(X) = 1 is the smallest eigenvalue of C") {
  Matrix C(3, 3);
  C << 2, 1, 0.3, 1, 2, -0.4, 0.3, -0.4, 3;
  const double lmin = Eigen::SelfAdjointEigenSolver<Matrix>(C).eigenvalues()(0);
  const Index nv = 6;
  Vector q(nv);
  Matrix A = Matrix::Zero(1 + nv, nv);
  for (Index j = 0; j < 3; ++j)
    for (Index i = j; i < 3; ++i) {
      const Index k = svec_index(3, i, j);
      q[k] = i == j ? C(i, j) : std::sqrt(2.0) * C(i, j);
      if (i == j) A(0, k) = 1;
    }
  A.block(1, 0, nv, nv) = -Matrix::Identity(nv, nv);
  Vector b = Vector::Zero(1 + nv);
  b[0] = 1;
  const Solution sol = solve(make(A, b, q, {zero_cone(1), psd_cone(3)}));
  REQUIRE(sol.info.status == Status::Solved);
  CHECK(sol.info.primal_objective == doctest::Approx(lmin).epsilon(1e-7));
}

TEST_CASE("SDP: min t s.t. t I - M >= 0 is the largest eigenvalue (the Mohr-Coulomb building block)") {
  Matrix M(3, 3);
  M << -1.5, 0.7, 0.2, 0.7, -3, 0.4, 0.2, 0.4, -0.5;
  const double lmax = Eigen::SelfAdjointEigenSolver<Matrix>(M).eigenvalues()(2);
  Matrix A = Matrix::Zero(6, 1);
  Vector b = Vector::Zero(6);
  for (Index j = 0; j < 3; ++j)
    for (Index i = j; i < 3; ++i) {
      const Index k = svec_index(3, i, j);
      if (i == j) A(k, 0) = -1;  // s = t I - M
      b[k] = -(i == j ? M(i, j) : std::sqrt(2.0) * M(i, j));
    }
  Vector q(1);
  q << 1;
  const Solution sol = solve(make(A, b, q, {psd_cone(3)}));
  REQUIRE(sol.info.status == Status::Solved);
  CHECK(sol.x[0] == doctest::Approx(lmax).epsilon(1e-7));
}

TEST_CASE("Primal infeasible LP: x >= 1 and x <= -1") {
  Matrix A(2, 1);
  A << -1, 1;
  Vector b(2);
  b << -1, -1;
  Vector q(1);
  q << 1;
  const Solution sol = solve(make(A, b, q, {nonnegative_cone(2)}));
  REQUIRE(sol.info.status == Status::PrimalInfeasible);
  // Certificate: A'z = 0, b'z < 0 (normalised to -1), z >= 0.
  CHECK(std::abs((make(A, b, q, {}).A.transpose() * sol.z)[0]) <= 1e-8);
  CHECK(b.dot(sol.z) == doctest::Approx(-1));
  CHECK(sol.z.minCoeff() >= -1e-12);
}

TEST_CASE("Primal infeasible SOCP: ||y|| <= x and x <= -1") {
  Matrix A(3, 2);
  A << -1, 0, 0, -1, 1, 0;  // s0 = x, s1 = y (cone); s2 = -1 - x >= 0
  Vector b(3);
  b << 0, 0, -1;
  Vector q(2);
  q << 0, 1;
  const Solution sol = solve(make(A, b, q, {second_order_cone(2), nonnegative_cone(1)}));
  CHECK(sol.info.status == Status::PrimalInfeasible);
}

TEST_CASE("Dual infeasible (unbounded) LP: min -x s.t. x >= 0") {
  Matrix A(1, 1);
  A << -1;
  Vector b = Vector::Zero(1);
  Vector q(1);
  q << -1;
  const Solution sol = solve(make(A, b, q, {nonnegative_cone(1)}));
  REQUIRE(sol.info.status == Status::DualInfeasible);
  CHECK(q.dot(sol.x) == doctest::Approx(-1));
  CHECK(sol.x[0] > 0);
}

TEST_CASE("Dual infeasible SOCP: min -x s.t. ||y|| <= x, y = 1") {
  Matrix A(3, 2);
  A << 0, 1, -1, 0, 0, -1;
  Vector b(3);
  b << 1, 0, 0;
  Vector q(2);
  q << -1, 0;
  const Solution sol = solve(make(A, b, q, {zero_cone(1), second_order_cone(2)}));
  CHECK(sol.info.status == Status::DualInfeasible);
}

TEST_CASE("The condensed path on a two-block problem equals the generic path") {
  // Two blocks (x0, x1) and (x2, x3); each: ||x_k|| <= 2 + x_k0 style SOC rows; equality
  // x0 + x2 = 1 couples them. Quadratic cost in each block.
  Matrix A = Matrix::Zero(1 + 3 + 3, 4);
  Vector b = Vector::Zero(7);
  A(0, 0) = 1;
  A(0, 2) = 1;
  b[0] = 1;
  // block 0 rows 1..3: s = (2, x0, x1) in SOC
  A(2, 0) = -1;
  A(3, 1) = -1;
  b[1] = 2;
  // block 1 rows 4..6: s = (2, x2, x3)
  A(5, 2) = -1;
  A(6, 3) = -1;
  b[4] = 2;
  Vector q(4);
  q << -1, -2, 0.5, -1;
  Matrix P = Matrix::Identity(4, 4) * 0.5;
  ConicProblem p = make(A, b, q, {zero_cone(1), second_order_cone(3), second_order_cone(3)}, P);
  p.blocks.global_rows = 1;
  p.blocks.variable_offsets = {0, 2, 4};
  p.blocks.row_offsets = {1, 4, 7};
  Settings generic;
  generic.kkt_method = KktMethod::Generic;
  Settings condensed;
  condensed.kkt_method = KktMethod::Condensed;
  const Solution g = solve(p, generic);
  const Solution c = solve(p, condensed);
  REQUIRE(g.info.status == Status::Solved);
  REQUIRE(c.info.status == Status::Solved);
  CHECK(c.info.kkt_method == "condensed/" + std::string(backend::Default::name));
  CHECK((g.x - c.x).norm() <= 1e-7 * (1 + g.x.norm()));
  CHECK(g.info.primal_objective == doctest::Approx(c.info.primal_objective).epsilon(1e-9));
}

namespace {
// |M| |x| and |M|' |x| (entrywise absolute values), serial references for product_pass.
Vector abs_product(const SparseMatrix& M, const Vector& x) {
  Vector out = Vector::Zero(M.rows());
  for (Index j = 0; j < M.outerSize(); ++j)
    for (SparseMatrix::InnerIterator e(M, j); e; ++e) out[e.row()] += std::abs(e.value()) * std::abs(x[j]);
  return out;
}
Vector abs_transpose_product(const SparseMatrix& M, const Vector& x) {
  Vector out(M.cols());
  for (Index j = 0; j < M.outerSize(); ++j) {
    double sum = 0;
    for (SparseMatrix::InnerIterator e(M, j); e; ++e) sum += std::abs(e.value()) * std::abs(x[e.row()]);
    out[j] = sum;
  }
  return out;
}
}  // namespace

// The pass the residuals and the termination test are built on (conic/product_pass.hpp), on a
// matrix large enough for the threaded path (>= 200k nonzeros), with empty leading and trailing
// columns and a thread count (3) that does not divide the columns: each column's and each row's
// callback runs exactly once, every column before any row, from a thread numbered below
// product_pass_threads. A'z, P x (symmetric P) and |P||x| equal Eigen's products
// (A.transpose() * z, P.transpose() * x) and the serial reference to the last bit on any thread
// count, A x does on one thread; A x, |A||x| and |A|'|z| match to rounding (order of the
// per-thread slices' sums), which a lost or doubled column range misses by O(1). The same on
// the uncompressed matrices (the pass reads their columns' nonzero counts).
TEST_CASE("product_pass hands each column and row to its callback once, with Eigen's sums") {
  using coneflow::Index;
  const Index rows = 2300, cols = 3001;
  std::vector<coneflow::Triplet> t, tp;
  unsigned state = 11;
  auto next = [&state] {
    state = state * 1664525u + 1013904223u;
    return state;
  };
  auto value = [&] { return static_cast<double>(next() % 2001) / 1000.0 - 1.0; };
  for (Index j = 2; j < cols - 3; ++j)
    for (int k = 0; k < 70; ++k) t.emplace_back(static_cast<Index>(next() % rows), j, value());
  for (Index j = 0; j < cols; ++j) {  // symmetric P: a diagonal and pairs (j, j + d)
    tp.emplace_back(j, j, 1 + std::abs(value()));
    for (Index d : {1, 7, 40})
      if (j + d < cols) {
        const double v = value();
        tp.emplace_back(j, j + d, v);
        tp.emplace_back(j + d, j, v);
      }
  }
  coneflow::SparseMatrix A(rows, cols), P(cols, cols);
  A.setFromTriplets(t.begin(), t.end());
  P.setFromTriplets(tp.begin(), tp.end());
  A.makeCompressed();
  P.makeCompressed();
  REQUIRE(A.nonZeros() > 200000);
  coneflow::Vector x(cols), z(rows);
  for (Index j = 0; j < cols; ++j) x[j] = value();
  for (Index i = 0; i < rows; ++i) z[i] = value();
  x[5] = -0.0;
  const coneflow::Vector ax_ref = A * x;
  const coneflow::Vector atz_ref = A.transpose() * z;
  const coneflow::Vector px_ref = P.transpose() * x;
  const coneflow::Vector abs_px_ref = abs_transpose_product(P, x);
  const coneflow::Vector abs_ax_ref = abs_product(A, x);
  const coneflow::Vector abs_atz_ref = abs_transpose_product(A, z);
  auto close = [](const coneflow::Vector& a, const coneflow::Vector& b) {
    return a.size() == b.size() &&
           (a - b).lpNorm<Eigen::Infinity>() <= 1e-13 * b.lpNorm<Eigen::Infinity>();
  };
  coneflow::SparseMatrix loose_a = A, loose_p = P;
  loose_a.uncompress();
  loose_p.uncompress();
  coneflow::test::for_each_thread_count({1, 2, 3}, [&](int threads) {
    CAPTURE(threads);
    coneflow::Vector scratch;
    for (int variant = 0; variant < 3; ++variant) {  // compressed twice (scratch reused), loose
      CAPTURE(variant);
      const coneflow::SparseMatrix& AA = variant < 2 ? A : loose_a;
      const coneflow::SparseMatrix& PP = variant < 2 ? P : loose_p;
      const int pass_threads = coneflow::detail::product_pass_threads(AA);
      coneflow::Vector atz(cols), abs_atz(cols), px(cols), abs_px(cols), ax(rows), abs_ax(rows);
      std::vector<int> column_calls(static_cast<std::size_t>(cols), 0);
      std::vector<int> row_calls(static_cast<std::size_t>(rows), 0);
      std::atomic<long> rows_seen{0};
      std::atomic<bool> column_after_row{false}, bad_thread{false};
      coneflow::detail::product_pass<true>(
          AA, &PP, x, z, scratch,
          [&](int thread, Index j, const coneflow::detail::ColumnProducts& c) {
            if (thread < 0 || thread >= pass_threads) bad_thread = true;
            if (rows_seen.load() > 0) column_after_row = true;
            ++column_calls[static_cast<std::size_t>(j)];
            atz[j] = c.atz;
            abs_atz[j] = c.abs_atz;
            px[j] = c.px;
            abs_px[j] = c.abs_px;
          },
          [&](int thread, Index i, double a, double abs_a) {
            if (thread < 0 || thread >= pass_threads) bad_thread = true;
            ++rows_seen;
            ++row_calls[static_cast<std::size_t>(i)];
            ax[i] = a;
            abs_ax[i] = abs_a;
          });
      CHECK(std::count(column_calls.begin(), column_calls.end(), 1) == cols);
      CHECK(std::count(row_calls.begin(), row_calls.end(), 1) == rows);
      CHECK_FALSE(column_after_row.load());
      CHECK_FALSE(bad_thread.load());
      CHECK((atz.array() == atz_ref.array()).all());
      CHECK((px.array() == px_ref.array()).all());
      CHECK((abs_px.array() == abs_px_ref.array()).all());
      if (threads == 1) CHECK((ax.array() == ax_ref.array()).all());
      CHECK(close(ax, ax_ref));
      CHECK(close(abs_ax, abs_ax_ref));
      CHECK(close(abs_atz, abs_atz_ref));
    }
  });
}

// The residuals' norm: a NaN anywhere in the stream survives any later value, so a residual
// with a NaN never passes a tolerance; infinities and signed values count by magnitude.
TEST_CASE("MaxAbs is NaN-sticky and takes magnitudes") {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  coneflow::detail::MaxAbs m;
  CHECK(m.result() == 0.0);
  m.add(-3.0);
  m.add(2.0);
  CHECK(m.result() == 3.0);
  m.add(nan);
  m.add(5.0);
  CHECK(std::isnan(m.result()));
  coneflow::detail::MaxAbs first_nan, merged;
  first_nan.add(nan);
  first_nan.add(1.0);
  CHECK(std::isnan(first_nan.result()));
  merged.add(-std::numeric_limits<double>::infinity());
  CHECK(merged.result() == std::numeric_limits<double>::infinity());
  merged.merge(first_nan);
  CHECK(std::isnan(merged.result()));
}

TEST_CASE("Bad input names the field and value") {
  ConicProblem p;
  p.q = Vector::Ones(2);
  p.A = SparseMatrix(1, 2);
  p.b = Vector::Ones(1);
  p.cones = {nonnegative_cone(2)};
  CHECK_THROWS_WITH_AS(solve(p), doctest::Contains("ConicProblem.cones take 2 rows"), Error);
  p.cones = {nonnegative_cone(1)};
  p.q[1] = std::nan("");
  CHECK_THROWS_WITH_AS(solve(p), doctest::Contains("ConicProblem.q entry 1"), Error);
  p.q[1] = 1;
  Settings s;
  s.tol_feas = -1;
  CHECK_THROWS_WITH_AS(solve(p, s), doctest::Contains("Settings.tol_feas = -1"), Error);
  s = Settings{};
  s.kkt_method = KktMethod::Condensed;
  CHECK_THROWS_WITH_AS(solve(p, s), doctest::Contains("BlockStructure"), Error);
}
