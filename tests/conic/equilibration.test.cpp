// Ruiz equilibration (conic/equilibration.hpp). Its passes over P and A are fused (each scales
// by the last factors and measures for the next) and run on the threads; the reference here is
// the plain form, a norm pass then a scaling pass per iteration on one thread, and the two must
// agree to the last bit for every thread count. The scaled data must also be what the
// documented maps say: Ps = c D P D, qs = c D q / beta, As = E A D, bs = E b / beta, E constant
// on each second-order cone, and Ruiz's aim, unit row and column maxima, nearly reached.

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "coneflow/conic/equilibration.hpp"
#include "support/thread_counts.hpp"

namespace {

using coneflow::ConeKind;
using coneflow::ConeSpec;
using coneflow::Index;
using coneflow::SparseMatrix;
using coneflow::Vector;

struct Data {
  SparseMatrix P, A;
  Vector q, b;
  std::vector<ConeSpec> cones;
};

// n variables in independent 3 x 3 blocks of P (SPD), A with 3 entries per column over m rows
// of magnitudes across 1e-3..1e3; rows: 200 equalities, then second-order cones of 4 rows,
// nonnegative rows for the rest.
Data make_data(Index n, Index m, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> unit(-1.0, 1.0), exponent(-3.0, 3.0);
  std::uniform_int_distribution<Index> row(0, m - 1);
  auto magnitude = [&] { return std::pow(10.0, exponent(rng)) * (unit(rng) < 0 ? -1 : 1); };
  Data d;
  std::vector<Eigen::Triplet<double>> p, a;
  for (Index j0 = 0; j0 + 3 <= n; j0 += 3) {
    const double s = std::pow(10.0, exponent(rng));
    for (Index i = 0; i < 3; ++i)
      for (Index j = 0; j < 3; ++j) p.emplace_back(j0 + i, j0 + j, s * (i == j ? 4.0 : 1.0));
  }
  for (Index j = 0; j < n; ++j)
    for (int k = 0; k < 3; ++k) a.emplace_back(row(rng), j, magnitude());
  d.P.resize(n, n);
  d.P.setFromTriplets(p.begin(), p.end());
  d.A.resize(m, n);
  d.A.setFromTriplets(a.begin(), a.end());
  d.q = Vector::NullaryExpr(n, [&] { return magnitude(); });
  d.b = Vector::NullaryExpr(m, [&] { return magnitude(); });
  d.cones.push_back(ConeSpec{ConeKind::Zero, 200});
  Index rows = 200;
  for (; rows + 4 <= m / 2; rows += 4) d.cones.push_back(ConeSpec{ConeKind::SecondOrder, 4});
  d.cones.push_back(ConeSpec{ConeKind::Nonnegative, m - rows});
  return d;
}

// The plain form: per iteration, the column and row maxima of [P; A] as they are, their
// clamped inverse square roots (the rows averaged over each second-order cone), then P and A
// scaled; b's and the cost's scaling as documented.
struct Reference {
  Vector D, E;
  double c = 1, beta = 1;
};

Reference reference_equilibration(Data& d, const coneflow::Settings& settings) {
  const Index n = d.P.cols(), m = d.A.rows();
  Reference r;
  r.D.setOnes(n);
  r.E.setOnes(m);
  const double lo = settings.equilibrate_min_scaling, hi = settings.equilibrate_max_scaling;
  auto factor = [&](double v) { return v > 0 ? std::clamp(1 / std::sqrt(v), lo, hi) : 1.0; };
  for (int it = 0; it < settings.equilibrate_max_iter; ++it) {
    Vector dx = Vector::Zero(n), dz = Vector::Zero(m);
    for (Index j = 0; j < n; ++j) {
      for (SparseMatrix::InnerIterator e(d.P, j); e; ++e)
        dx[j] = std::max(dx[j], std::abs(e.value()));
      for (SparseMatrix::InnerIterator e(d.A, j); e; ++e) {
        dx[j] = std::max(dx[j], std::abs(e.value()));
        dz[e.row()] = std::max(dz[e.row()], std::abs(e.value()));
      }
    }
    for (Index j = 0; j < n; ++j) dx[j] = factor(dx[j]);
    for (Index i = 0; i < m; ++i) dz[i] = factor(dz[i]);
    Index offset = 0;
    for (const ConeSpec& cone : d.cones) {
      if (cone.kind == ConeKind::SecondOrder)
        dz.segment(offset, cone.rows()).setConstant(dz.segment(offset, cone.rows()).mean());
      offset += cone.rows();
    }
    for (Index j = 0; j < n; ++j) {
      for (SparseMatrix::InnerIterator e(d.P, j); e; ++e) e.valueRef() *= dx[e.row()] * dx[j];
      for (SparseMatrix::InnerIterator e(d.A, j); e; ++e) e.valueRef() *= dz[e.row()] * dx[j];
    }
    r.D.array() *= dx.array();
    r.E.array() *= dz.array();
  }
  d.q.array() *= r.D.array();
  d.b.array() *= r.E.array();
  r.beta = d.b.cwiseAbs().maxCoeff();
  d.b /= r.beta;
  d.q /= r.beta;
  double p_mean = 0;
  for (Index j = 0; j < n; ++j) {
    double col = 0;
    for (SparseMatrix::InnerIterator e(d.P, j); e; ++e) col = std::max(col, std::abs(e.value()));
    p_mean += col;
  }
  p_mean /= static_cast<double>(n);
  r.c = std::clamp(1 / std::max(p_mean, d.q.cwiseAbs().maxCoeff()), lo, hi);
  d.P *= r.c;
  d.q *= r.c;
  return r;
}

bool same_values(const SparseMatrix& x, const SparseMatrix& y) {
  return x.nonZeros() == y.nonZeros() &&
         std::equal(x.valuePtr(), x.valuePtr() + x.nonZeros(), y.valuePtr());
}

}  // namespace

TEST_CASE("Ruiz equilibration equals the pass-by-pass form bit for bit on any thread count") {
  // 90,000 columns: above the threading threshold (kParallelVectorSize), as a 4k-element step.
  const Data original = make_data(90000, 100000, 5);
  coneflow::Settings settings;
  Data expected = original;
  const Reference ref = reference_equilibration(expected, settings);
  coneflow::test::for_each_thread_count({1, 2, 3}, [&](int threads) {
    CAPTURE(threads);
    Data d = original;
    coneflow::detail::Equilibration eq;
    eq.compute(d.P, d.q, d.A, d.b, d.cones, settings);
    CHECK(eq.D == ref.D);
    CHECK(eq.E == ref.E);
    CHECK(eq.c == ref.c);
    CHECK(eq.beta == ref.beta);
    CHECK(same_values(d.P, expected.P));
    CHECK(same_values(d.A, expected.A));
    CHECK(d.q == expected.q);
    CHECK(d.b == expected.b);
  });
}

TEST_CASE("Ruiz equilibration scales by its documented maps and brings the norms near 1") {
  const Data original = make_data(1200, 1500, 9);
  for (int passes : {0, 1, 10}) {
    CAPTURE(passes);
    coneflow::Settings settings;
    settings.equilibrate_max_iter = passes;
    Data d = original;
    coneflow::detail::Equilibration eq;
    eq.compute(d.P, d.q, d.A, d.b, d.cones, settings);
    const auto D = eq.D.asDiagonal();
    const auto E = eq.E.asDiagonal();
    SparseMatrix ps = D * original.P * D;
    ps *= eq.c;
    const SparseMatrix as = E * original.A * D;
    CHECK((Eigen::MatrixXd(d.P) - Eigen::MatrixXd(ps)).cwiseAbs().maxCoeff() <=
          1e-13 * Eigen::MatrixXd(ps).cwiseAbs().maxCoeff());
    CHECK((Eigen::MatrixXd(d.A) - Eigen::MatrixXd(as)).cwiseAbs().maxCoeff() <=
          1e-13 * Eigen::MatrixXd(as).cwiseAbs().maxCoeff());
    CHECK((d.q - eq.c * eq.D.cwiseProduct(original.q) / eq.beta).cwiseAbs().maxCoeff() <=
          1e-13 * d.q.cwiseAbs().maxCoeff());
    CHECK((d.b - eq.E.cwiseProduct(original.b) / eq.beta).cwiseAbs().maxCoeff() <= 1e-15);
    CHECK(d.b.cwiseAbs().maxCoeff() == doctest::Approx(1.0).epsilon(1e-15));
    Index offset = 0;
    for (const ConeSpec& cone : d.cones) {
      if (cone.kind == ConeKind::SecondOrder)
        CHECK(eq.E.segment(offset, cone.rows()).maxCoeff() ==
              eq.E.segment(offset, cone.rows()).minCoeff());
      offset += cone.rows();
    }
    // Before the cost scale c, the columns of [P; A] and the nonnegative rows of A: their
    // maxima spread over six decades in the data (0.011..3577 and 0.0011..995); 10 passes
    // bring them within a factor 6 of 1 (the cones' averaged rows keep them off the fixed
    // point of plain Ruiz).
    const Eigen::MatrixXd pa = Eigen::MatrixXd(d.P) / eq.c, a = Eigen::MatrixXd(d.A);
    Vector col(original.P.cols()), row = a.cwiseAbs().rowwise().maxCoeff();
    for (Index j = 0; j < col.size(); ++j)
      col[j] = std::max(pa.col(j).cwiseAbs().maxCoeff(), a.col(j).cwiseAbs().maxCoeff());
    const Index nonneg = d.cones.back().rows(), first = a.rows() - nonneg;
    double lo_row = 1e300, hi_row = 0;
    for (Index i = first; i < a.rows(); ++i)
      if (row[i] > 0) lo_row = std::min(lo_row, row[i]), hi_row = std::max(hi_row, row[i]);
    MESSAGE("passes ", passes, ": column maxima ", col.minCoeff(), "..", col.maxCoeff(),
            ", nonnegative rows ", lo_row, "..", hi_row);
    if (passes == 10) {  // measured: columns 0.996..3.8, rows 0.18..1
      CHECK(col.minCoeff() >= 0.5);
      CHECK(col.maxCoeff() <= 5.0);
      CHECK(lo_row >= 0.1);
      CHECK(hi_row <= 1.5);
    }
    if (passes == 0) CHECK(eq.D == Vector::Ones(eq.D.size()));
  }
}
