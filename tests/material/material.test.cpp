// The yield cones of include/coneflow/material: conformance to the YieldCone concept (every model
// and a user cone defined only here), the consistency of each node map with its closed-form yield
// function, single-node limit states solved by coneflow::solve against closed forms (triaxial
// compression/extension, plane strain), the non-associated scheme, and Bingham's viscous cost.
//
// Tolerances: the interior-point method stops at relative residuals and gap <= 1e-8 (Settings
// defaults; the single-node problems are posed in units of 1e5 Pa so that every number is O(1)),
// so a limit load is asserted to 1e-6 relative, which a wrong coefficient (sin phi vs tan phi,
// sqrt3 vs 3, a missing sqrt2) misses by orders of magnitude. Map checks without a solver are
// exact up to rounding: 1e-12 relative to the stress scale (1e5 Pa).
#include <doctest/doctest.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <type_traits>
#include <vector>

#include "coneflow/conic/interior_point.hpp"
#include "coneflow/material/bingham.hpp"
#include "coneflow/material/drucker_prager.hpp"
#include "coneflow/material/elastic.hpp"
#include "coneflow/material/mohr_coulomb.hpp"
#include "coneflow/material/newtonian.hpp"
#include "coneflow/material/tresca.hpp"
#include "coneflow/material/von_mises.hpp"
#include "coneflow/material/yield_cone.hpp"

using namespace coneflow;

// BEGIN doc example: BoxYield (docs/concepts/yield_cone.md shows this block verbatim)
#include <array>
#include <cmath>

#include <Eigen/Core>

#include "coneflow/material/isotropic_compliance.hpp"
#include "coneflow/material/yield_cone.hpp"

/// A user yield cone: |sigma_xx| <= f, as two nonnegative rows (f - sxx, f + sxx) per node.
class BoxYield {
 public:
  static constexpr int rows = 2;
  static constexpr int extra = 0;
  static constexpr const char* name = "BoxYield";
  static constexpr std::array<coneflow::ConeSpec, 1> cone_layout() {
    return {{coneflow::ConeSpec{coneflow::ConeKind::Nonnegative, 2}}};
  }

  BoxYield(double young, double poisson, double f)
      : compliance_(coneflow::isotropic_compliance(young, poisson)), f_(f) {
    if (!(f > 0)) coneflow::detail::throw_invalid("BoxYield strength f", f, "> 0 [Pa]");
  }

  Eigen::Matrix<double, 6, 6> compliance() const { return compliance_; }

  void node_map(const coneflow::NodeContext&, Eigen::Matrix<double, rows, 6>& H_stress,
                Eigen::Matrix<double, rows, extra>&, Eigen::Matrix<double, rows, 1>& d) const {
    H_stress.setZero();
    H_stress(0, 0) = -1;  // f - sxx >= 0
    H_stress(1, 0) = 1;   // f + sxx >= 0
    d.setConstant(f_);
  }
  void extra_cost(const coneflow::NodeContext&, Eigen::Matrix<double, extra, extra>&,
                  Eigen::Matrix<double, extra, 1>&) const {}

  double yield_function(const Eigen::Matrix<double, 6, 1>& s) const { return std::abs(s[0]) - f_; }
  double utilisation(const Eigen::Matrix<double, 6, 1>& s) const { return std::abs(s[0]) / f_; }

 private:
  Eigen::Matrix<double, 6, 6> compliance_;
  double f_;
};

static_assert(coneflow::check_yield_cone<BoxYield>());
// END doc example: BoxYield

namespace {

using Voigt = Eigen::Matrix<double, 6, 1>;
const double pi = std::acos(-1.0);
double deg(double d) { return d * pi / 180; }

// ---- compile-time conformance ------------------------------------------------------------------

static_assert(check_yield_cone<Elastic>());
static_assert(check_yield_cone<DruckerPrager<>>());
static_assert(check_yield_cone<DruckerPrager<DruckerPragerFit::Compression>>());
static_assert(check_yield_cone<DruckerPrager<DruckerPragerFit::Inscribed>>());
static_assert(check_yield_cone<DruckerPrager<DruckerPragerFit::PlaneStrain>>());
static_assert(check_yield_cone<VonMises>());
static_assert(check_yield_cone<MohrCoulomb>());
static_assert(check_yield_cone<Tresca>());
static_assert(check_yield_cone<Bingham>());
static_assert(check_yield_cone<Newtonian>());
static_assert(DruckerPragerFit::Paper == DruckerPragerFit::Extension);
static_assert(std::is_same_v<DruckerPrager<>, DruckerPrager<DruckerPragerFit::Extension>>);
#if defined(__cpp_concepts) && __cpp_concepts >= 201907L
static_assert(YieldCone<MohrCoulomb> && YieldCone<BoxYield>);
#endif

// Types that miss one piece of the contract each: the trait must say no (not fail to compile).
struct NoCone {};
struct WrongRowSum : BoxYield {
  static constexpr std::array<ConeSpec, 1> cone_layout() {
    return {{ConeSpec{ConeKind::Nonnegative, 3}}};
  }
};
struct NotConstexprLayout : BoxYield {
  static std::array<ConeSpec, 1> cone_layout() { return {{ConeSpec{ConeKind::Nonnegative, 2}}}; }
};
struct WrongNodeMap : BoxYield {
  void node_map(const NodeContext&, Eigen::Matrix<double, 3, 6>&, Eigen::Matrix<double, 3, 0>&,
                Eigen::Matrix<double, 3, 1>&) const {}
};
struct NegativeRows : BoxYield {
  static constexpr int rows = -1;  // Eigen::Dynamic: not a fixed size
};
static_assert(!is_yield_cone_v<NoCone>);
static_assert(!is_yield_cone_v<WrongRowSum>);
static_assert(!is_yield_cone_v<NotConstexprLayout>);
static_assert(!is_yield_cone_v<WrongNodeMap>);
static_assert(!is_yield_cone_v<NegativeRows>);
struct ExtraWithoutRows : Elastic {
  static constexpr int extra = 1;  // a variable in no cone: never linked to the stress
  void node_map(const NodeContext&, Eigen::Matrix<double, 0, 6>&, Eigen::Matrix<double, 0, 1>&,
                Eigen::Matrix<double, 0, 1>&) const {}  // otherwise well-formed: only sizes fail
  void extra_cost(const NodeContext&, Eigen::Matrix<double, 1, 1>&,
                  Eigen::Matrix<double, 1, 1>&) const {}
};
static_assert(!is_yield_cone_v<ExtraWithoutRows>);
static_assert(is_yield_cone_v<BoxYield>);

// ---- helpers ---------------------------------------------------------------------------------

// Symmetric matrix of an svec vector (conic/cone.hpp order and sqrt2 scaling).
Eigen::MatrixXd smat(const Eigen::VectorXd& v, int n) {
  Eigen::MatrixXd S(n, n);
  for (int j = 0; j < n; ++j)
    for (int i = j; i < n; ++i)
      S(i, j) = S(j, i) = v[svec_index(n, i, j)] / (i == j ? 1.0 : std::sqrt(2.0));
  return S;
}

// Largest violation of s in K(layout): <= 0 inside, > 0 outside (in the units of s).
template <class Layout>
double cone_violation(const Layout& layout, const Eigen::VectorXd& s) {
  double worst = -std::numeric_limits<double>::infinity();
  Index offset = 0;
  for (const ConeSpec& c : layout) {
    const Index r = c.rows();
    const Eigen::VectorXd part = s.segment(offset, r);
    switch (c.kind) {
      case ConeKind::Nonnegative: worst = std::max(worst, -part.minCoeff()); break;
      case ConeKind::SecondOrder: worst = std::max(worst, part.tail(r - 1).norm() - part[0]); break;
      case ConeKind::PositiveSemidefinite: {
        Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(smat(part, c.dim));
        worst = std::max(worst, -eig.eigenvalues().minCoeff());
        break;
      }
      default: FAIL("unexpected cone kind in a yield cone");
    }
    offset += r;
  }
  return worst;
}

template <class Y>
struct NodeBlocks {
  Eigen::Matrix<double, Y::rows, 6> H;
  Eigen::Matrix<double, Y::rows, Y::extra> He;
  Eigen::Matrix<double, Y::rows, 1> d;
  NodeBlocks(const Y& y, const NodeContext& node) {
    H.setConstant(std::nan(""));  // node_map must write every entry
    He.setConstant(std::nan(""));
    d.setConstant(std::nan(""));
    y.node_map(node, H, He, d);
  }
  Eigen::VectorXd rows_at(const Voigt& sigma, const Eigen::VectorXd& xi) const {
    Eigen::VectorXd s = H * sigma + d;
    if (Y::extra > 0) s += He * xi;
    return s;
  }
};

Voigt voigt(const Eigen::Matrix3d& S) {
  Voigt v;
  v << S(0, 0), S(1, 1), S(2, 2), S(0, 1), S(0, 2), S(1, 2);
  return v;
}

Eigen::Matrix3d random_rotation(std::mt19937& rng) {
  std::normal_distribution<double> n(0, 1);
  Eigen::Quaterniond q(n(rng), n(rng), n(rng), n(rng));
  return q.normalized().toRotationMatrix();
}

// Stress with principal values l rotated by R: R diag(l) R'.
Voigt principal_to_voigt(const Eigen::Vector3d& l, const Eigen::Matrix3d& R) {
  return voigt(R * l.asDiagonal() * R.transpose());
}

SparseMatrix to_sparse(const Eigen::MatrixXd& M) {
  SparseMatrix S = M.sparseView(0.0, 0.0);
  S.makeCompressed();
  return S;
}

// One stress node sigma = sigma0 + t dir + sum_i w_i free[i] (w free), with the model's cone and
// extra variables xi: maximise t. Returns the solution; x = (t, w, xi).
//
// The problem is solved in units of `units` Pa (x = stress / units; the cone condition is
// homogeneous, so only b is divided) and x is returned in Pa. At the default 1e5 Pa every number
// is O(1); see the report of the material layer for what the solver does with b ~ 1e5 unscaled.
template <class Y>
Solution solve_limit(const Y& y, const NodeContext& node, const Voigt& sigma0, const Voigt& dir,
                     const std::vector<Voigt>& free_dirs = {}, double units = 1e5) {
  const NodeBlocks<Y> nb(y, node);
  const int nf = static_cast<int>(free_dirs.size());
  const int n = 1 + nf + Y::extra;
  Eigen::MatrixXd G(Y::rows, n);  // s = G x + h
  G.col(0) = nb.H * dir;
  for (int i = 0; i < nf; ++i) G.col(1 + i) = nb.H * free_dirs[i];
  if (Y::extra > 0) G.rightCols(Y::extra) = nb.He;
  ConicProblem p;
  p.A = to_sparse(-G);
  p.b = (nb.d + nb.H * sigma0) / units;
  p.q = Eigen::VectorXd::Zero(n);
  p.q[0] = -1;
  p.P = SparseMatrix(n, n);
  const auto layout = Y::cone_layout();
  p.cones.assign(layout.begin(), layout.end());
  Solution sol = solve(p);
  sol.x *= units;
  return sol;
}

// One stress node with the quadratic objective 1/2 (sigma - sigma_tr)' C (sigma - sigma_tr) (the
// elastic return mapping: sigma is the C-metric projection of the trial stress onto the cone).
// x = (sigma, xi), solved in units of `units` Pa as solve_limit (P scales with units^2, q with
// units) and returned in Pa.
template <class Y>
Solution solve_return(const Y& y, const NodeContext& node, const Voigt& sigma_trial,
                      double units = 1e5) {
  const NodeBlocks<Y> nb(y, node);
  const int n = 6 + Y::extra;
  Eigen::MatrixXd G(Y::rows, n);
  G.leftCols(6) = nb.H;
  if (Y::extra > 0) G.rightCols(Y::extra) = nb.He;
  const Eigen::Matrix<double, 6, 6> C = y.compliance();
  Eigen::MatrixXd P = Eigen::MatrixXd::Zero(n, n);
  P.topLeftCorner(6, 6) = C * (units * units);
  ConicProblem p;
  p.P = to_sparse(P.triangularView<Eigen::Upper>());
  p.q = Eigen::VectorXd::Zero(n);
  p.q.head(6) = -units * (C * sigma_trial);
  p.A = to_sparse(-G);
  p.b = nb.d / units;
  const auto layout = Y::cone_layout();
  p.cones.assign(layout.begin(), layout.end());
  Solution sol = solve(p);
  sol.x *= units;
  return sol;
}

bool solved(const Solution& s) {
  if (s.info.status != Status::Solved) MESSAGE(s.info.brief_report());
  return s.info.status == Status::Solved;
}

// Closed forms, tension positive, confining stress p0 < 0 (compression), deviator q > 0.
// Triaxial compression: two principal stresses p0, one p0 - q (more compressive): lambda_max =
// p0, lambda_min = p0 - q. MC: p0 (1 + s) - (p0 - q)(1 - s) = 2 c cos  =>
//     q_c = (2 c cos phi - 2 p0 sin phi) / (1 - sin phi),
// i.e. the compression-positive (2 c cos phi + 2 sigma3 sin phi)/(1 - sin phi) with sigma3 = -p0.
// Triaxial extension: two at p0, one p0 + q: lambda_max = p0 + q, lambda_min = p0  =>
//     q_e = (2 c cos phi - 2 p0 sin phi) / (1 + sin phi).
// Drucker-Prager: I1 = 3 p0 -+ q, sqrt(J2) = q / sqrt3, alpha I1 + sqrt(J2) = k  =>
//     q = (k - 3 alpha p0) / (1/sqrt3 -+ alpha)   (compression: -, extension: +).
double mc_q_compression(double c, double phi, double p0) {
  return (2 * c * std::cos(phi) - 2 * p0 * std::sin(phi)) / (1 - std::sin(phi));
}
double mc_q_extension(double c, double phi, double p0) {
  return (2 * c * std::cos(phi) - 2 * p0 * std::sin(phi)) / (1 + std::sin(phi));
}
double dp_q(double alpha, double k, double p0, bool compression) {
  return (k - 3 * alpha * p0) / (1 / std::sqrt(3.0) + (compression ? -alpha : alpha));
}

const Voigt hydrostatic_unit = (Voigt() << 1, 1, 1, 0, 0, 0).finished();
const Voigt axial_z = (Voigt() << 0, 0, 1, 0, 0, 0).finished();

// Triaxial limit deviator of a model, axes rotated by R (so shears and the svec map take part).
template <class Y>
double triaxial_limit(const Y& y, double p0, bool compression, const Eigen::Matrix3d& R) {
  const Voigt sigma0 = p0 * hydrostatic_unit;  // isotropic: invariant under R
  const Eigen::Vector3d e(0, 0, compression ? -1.0 : 1.0);
  const Voigt dir = principal_to_voigt(e, R);
  const Solution sol = solve_limit(y, NodeContext{}, sigma0, dir);
  REQUIRE(solved(sol));
  return sol.x[0];
}

}  // namespace

// ---- runtime conformance: sizes, layout, blocks written in full ---------------------------------

template <class Y>
void check_shapes(const Y& y) {
  CAPTURE(Y::name);
  CHECK(detail::constexpr_layout_rows(Y::cone_layout()) == Y::rows);
  Index total = 0;
  for (const ConeSpec& c : Y::cone_layout()) total += c.rows();  // conic's own row count agrees
  CHECK(total == Y::rows);
  NodeContext node;
  node.sigma_previous << -1e5, -2e5, -3e5, 1e4, -2e4, 3e4;
  const NodeBlocks<Y> nb(y, node);
  CHECK(nb.H.allFinite());
  CHECK(nb.He.allFinite());
  CHECK(nb.d.allFinite());
  Eigen::Matrix<double, Y::extra, Y::extra> P;
  Eigen::Matrix<double, Y::extra, 1> q;
  P.setZero();
  q.setZero();
  y.extra_cost(node, P, q);
  CHECK(P.allFinite());
  CHECK((P - P.transpose()).norm() == 0);
  if (Y::extra > 0) {
    const Eigen::MatrixXd Pd = P;
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(Pd);
    CHECK(eig.eigenvalues().minCoeff() >= 0);  // convex cost
  }
  const Eigen::Matrix<double, 6, 6> C = y.compliance();
  CHECK((C - C.transpose()).norm() == 0);
}

TEST_CASE("every model and a user cone have consistent sizes and fully written blocks") {
  check_shapes(Elastic(1e7, 0.3));
  check_shapes(DruckerPrager<>(1e7, 0.3, 1e4, deg(30), deg(10)));
  check_shapes(DruckerPrager<DruckerPragerFit::Compression>(1e7, 0.3, 1e4, deg(30)));
  check_shapes(DruckerPrager<DruckerPragerFit::Inscribed>(1e7, 0.3, 1e4, deg(30)));
  check_shapes(DruckerPrager<DruckerPragerFit::PlaneStrain>(1e7, 0.3, 1e4, deg(30)));
  check_shapes(VonMises(1e7, 0.3, 1e4));
  check_shapes(MohrCoulomb(1e7, 0.3, 1e4, deg(30), deg(5)));
  check_shapes(Tresca(1e7, 0.3, 1e4));
  check_shapes(Bingham(50, 2, 1e8));
  check_shapes(Newtonian(2, 1e8));
  check_shapes(BoxYield(1e7, 0.3, 1e4));
  CHECK(Elastic::rows == 0);
  CHECK(MohrCoulomb::rows == 13);
  CHECK(MohrCoulomb::extra == 2);
  CHECK(std::string(DruckerPrager<>::name) == "DruckerPrager(extension)");
  CHECK(std::string(Tresca::name) == "Tresca");
  CHECK(std::string(Newtonian::name) == "Newtonian");
}

TEST_CASE("compliances: isotropic elastic entries and Bingham's volumetric-only part") {
  const double E = 2e7, nu = 0.25;
  const Eigen::Matrix<double, 6, 6> C = DruckerPrager<>(E, nu, 1e4, deg(30)).compliance();
  CHECK(C(0, 0) == doctest::Approx(1 / E).epsilon(1e-14));
  CHECK(C(0, 1) == doctest::Approx(-nu / E).epsilon(1e-14));
  CHECK(C(3, 3) == doctest::Approx(2 * (1 + nu) / E).epsilon(1e-14));
  CHECK(C(3, 4) == 0);
  // Bingham: eps = C sigma gives volumetric strain I1 / (3K) for any stress, zero for a deviator.
  const double K = 3e8;
  const Eigen::Matrix<double, 6, 6> Cb = Bingham(10, 1, K).compliance();
  const Voigt s = (Voigt() << -3e5, -1e5, 2e5, 4e4, 0, -1e4).finished();
  const Voigt eps = Cb * s;
  CHECK(eps.head<3>().sum() == doctest::Approx(stress_i1(s) / (3 * K)).epsilon(1e-13));
  CHECK(eps.tail<3>().norm() == 0);
  CHECK(eps[0] == doctest::Approx(eps[2]).epsilon(1e-15));  // isotropic volumetric strain
}

// ---- map consistency against the closed-form yield functions ------------------------------------

namespace {

// Random stress with principal values in [-3e5, 1e5] Pa, random axes.
Voigt random_stress(std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-3e5, 1e5);
  return principal_to_voigt(Eigen::Vector3d(u(rng), u(rng), u(rng)), random_rotation(rng));
}

// For a cone without extra variables the rows are a function of sigma: s in K exactly when F <= 0,
// and the SOC margin s_0 - ||s_1..6|| equals -F (DP form) where applicable.
template <class Y>
void check_no_extra_cone_matches_yield(const Y& y, bool soc_margin_is_minus_f) {
  CAPTURE(Y::name);
  std::mt19937 rng(7);
  const NodeBlocks<Y> nb(y, NodeContext{});
  int inside = 0, outside = 0;
  for (int trial = 0; trial < 400; ++trial) {
    const Voigt sigma = random_stress(rng);
    const double F = y.yield_function(sigma);
    if (std::abs(F) < 1e-6 * 1e5) continue;  // too close to the surface to classify by rounding
    const Eigen::VectorXd s = nb.rows_at(sigma, Eigen::VectorXd());
    const double v = cone_violation(Y::cone_layout(), s);
    if (F < 0) {
      ++inside;
      CHECK(v <= 1e-9);
    } else {
      ++outside;
      CHECK(v > 0);  // no extra variable to choose: the rows are outside K
    }
    if (soc_margin_is_minus_f)
      CHECK(s[0] - s.tail(6).norm() == doctest::Approx(-F).epsilon(1e-12).scale(1e5));
    // utilisation is 1 exactly where F = 0: both sides of it agree in sign.
    CHECK((y.utilisation(sigma) < 1) == (F < 0));
  }
  CHECK(inside >= 40);
  CHECK(outside >= 40);
}

}  // namespace

TEST_CASE("Drucker-Prager, von Mises and the user box: rows in K exactly where F <= 0") {
  check_no_extra_cone_matches_yield(DruckerPrager<>(1e7, 0.3, 2e4, deg(30)), true);
  check_no_extra_cone_matches_yield(DruckerPrager<DruckerPragerFit::Compression>(1e7, 0.3, 2e4, deg(25)), true);
  check_no_extra_cone_matches_yield(DruckerPrager<DruckerPragerFit::Inscribed>(1e7, 0.3, 2e4, deg(35)), true);
  check_no_extra_cone_matches_yield(DruckerPrager<DruckerPragerFit::PlaneStrain>(1e7, 0.3, 2e4, deg(20)), true);
  check_no_extra_cone_matches_yield(VonMises(1e7, 0.3, 8e4), true);
  check_no_extra_cone_matches_yield(BoxYield(1e7, 0.3, 1.2e5), false);
}

// Utilisation is the ratio of the shear demand to the shear capacity at the same centre: for the
// cones in (I1, sqrt J2) the deviator scaled by 1/u at fixed mean stress lies on the surface, for
// Mohr-Coulomb (and Tresca) the Mohr circle of radius (l_max - l_min)/2 scaled by 1/u about its
// centre (l_max + l_min)/2. io/write_solid.hpp writes it as the "yield utilisation [-]" field.
TEST_CASE("utilisation: shear demand over capacity at the same mean stress / circle centre") {
  std::mt19937 rng(11);
  auto check_deviatoric = [&](const auto& y, double scale) {
    CAPTURE(std::decay_t<decltype(y)>::name);
    for (int trial = 0; trial < 50; ++trial) {
      const Voigt sigma = random_stress(rng) * scale;
      const double u = y.utilisation(sigma);
      if (!(u > 1e-3 && std::isfinite(u))) continue;
      Voigt dev = sigma;
      const double m = stress_i1(sigma) / 3;
      dev.head<3>().array() -= m;
      Voigt on = dev / u;
      on.head<3>().array() += m;
      // F [Pa] is rounding only: 1e-12 of the stress's size (a wrong ratio misses by O(size)).
      CHECK(std::abs(y.yield_function(on)) <= 1e-12 * (on.norm() + 1e5 * scale));
    }
  };
  check_deviatoric(DruckerPrager<>(1e7, 0.3, 2e4, deg(30)), 1.0);
  check_deviatoric(DruckerPrager<DruckerPragerFit::PlaneStrain>(1e7, 0.3, 0.0, deg(35)), 1.0);
  check_deviatoric(VonMises(1e7, 0.3, 8e4), 1.0);
  check_deviatoric(Bingham(50, 1, 1e6), 1e-3);
  auto check_circle = [&](const auto& y) {
    CAPTURE(std::decay_t<decltype(y)>::name);
    for (int trial = 0; trial < 50; ++trial) {
      const Eigen::Matrix3d R = random_rotation(rng);
      std::uniform_real_distribution<double> dist(-3e5, 1e5), t(0.0, 1.0);
      const double lo = std::min(dist(rng), dist(rng)), hi = lo + (1e5 - lo) * t(rng);
      const double mid = lo + (hi - lo) * t(rng);
      const double u = y.utilisation(principal_to_voigt(Eigen::Vector3d(lo, mid, hi), R));
      if (!(u > 1e-3 && std::isfinite(u))) continue;
      const double c = (hi + lo) / 2, r = (hi - lo) / 2 / u;
      const double l2 = c + (mid - c) / u;  // the middle one stays between the others
      const Voigt on = principal_to_voigt(Eigen::Vector3d(c - r, l2, c + r), R);
      // Rounding of the eigen-decomposition only: 1e-12 of the stress's size.
      CHECK(std::abs(y.yield_function(on)) <= 1e-12 * (on.norm() + 1e5));
    }
  };
  check_circle(MohrCoulomb(1e7, 0.3, 1e4, deg(30)));
  check_circle(Tresca(1e7, 0.3, 4e4));
  // Numbers: MC (c = 10 kPa, phi = 30 deg) at principal (-300, -200, -100) kPa:
  // (l_max - l_min) / (2 c cos phi - (l_max + l_min) sin phi) = 200 / (17.3205 + 200).
  const Voigt s = principal_to_voigt(Eigen::Vector3d(-3e5, -2e5, -1e5), Eigen::Matrix3d::Identity());
  CHECK(MohrCoulomb(1e7, 0.3, 1e4, deg(30)).utilisation(s) ==
        doctest::Approx(2e5 / (2e4 * std::cos(deg(30)) + 4e5 * 0.5)).epsilon(1e-12));
  // DP (paper fit): sqrt(J2) / (k - alpha I1), here J2 = (1e10 + 1e10 + 4e10) / 6, I1 = -6e5.
  const DruckerPrager<> dp(1e7, 0.3, 1e4, deg(30));
  CHECK(dp.utilisation(s) ==
        doctest::Approx(1e5 / (dp.k() + 6e5 * dp.alpha())).epsilon(1e-12));
  // Beyond the apex (all-round tension above k / (3 alpha)) nothing is admissible: +infinity;
  // at the apex without shear, 0; an elastic material never yields, 0.
  const Voigt tension = (Voigt() << 1e6, 1e6, 1e6, 0, 0, 0).finished();
  CHECK(std::isinf(dp.utilisation(tension)));
  CHECK(DruckerPrager<>(1e7, 0.3, 0.0, deg(30)).utilisation(Voigt::Zero()) == 0);
  CHECK(Elastic(1e7, 0.3).utilisation(s) == 0);
}

TEST_CASE("the sqrt(J2) rows of eq. 41 have squared norm J2 and ignore the mean stress") {
  Eigen::Matrix<double, 6, 6> R = Eigen::Matrix<double, 6, 6>::Zero();
  detail::write_sqrt_j2_rows(R, 0, 1.0);
  std::mt19937 rng(3);
  for (int t = 0; t < 20; ++t) {
    const Voigt s = random_stress(rng);
    CHECK((R * s).squaredNorm() == doctest::Approx(stress_j2(s)).epsilon(1e-12));
    // J2 from the principal stresses, independently: ((l1-l2)^2 + (l2-l3)^2 + (l3-l1)^2) / 6.
    const Eigen::Vector3d l = principal_stresses(s);
    const double j2 = ((l[0] - l[1]) * (l[0] - l[1]) + (l[1] - l[2]) * (l[1] - l[2]) +
                       (l[2] - l[0]) * (l[2] - l[0])) / 6;
    CHECK(stress_j2(s) == doctest::Approx(j2).epsilon(1e-9));
  }
  CHECK((R * hydrostatic_unit).norm() == 0);
}

TEST_CASE("Mohr-Coulomb: (a, b) = (lambda_max, lambda_min) admits exactly the MC stresses") {
  const double c = 2e4, phi = deg(30);
  const MohrCoulomb mc(1e7, 0.3, c, phi);
  const NodeBlocks<MohrCoulomb> nb(mc, NodeContext{});
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(0, 5e4);
  int inside = 0, outside = 0;
  for (int trial = 0; trial < 300; ++trial) {
    const Voigt sigma = random_stress(rng);
    const Eigen::Vector3d l = principal_stresses(sigma);
    const double F = mc.yield_function(sigma);
    // Closed form, independently of the class: lambda_max (1 + sin) - lambda_min (1 - sin) - 2c cos.
    CHECK(F == doctest::Approx(l[2] * (1 + std::sin(phi)) - l[0] * (1 - std::sin(phi)) -
                               2 * c * std::cos(phi)).scale(1e5));
    if (std::abs(F) < 1e-6 * 1e5) continue;
    const Eigen::Vector2d witness(l[2], l[0]);
    const Eigen::VectorXd s = nb.rows_at(sigma, witness);
    // The PSD blocks sit on their boundary (an eigenvalue 0) and the linear row is -F.
    CHECK(s[12] == doctest::Approx(-F).epsilon(1e-12).scale(1e5));
    CHECK(cone_violation(std::array<ConeSpec, 2>{{psd_cone(3), psd_cone(3)}}, s.head(12)) <=
          1e-9 * 1e5);
    if (F < 0) {
      ++inside;
      CHECK(cone_violation(MohrCoulomb::cone_layout(), s) <= 1e-9 * 1e5);
    } else {
      ++outside;
      // No xi works: the PSD blocks need a >= lambda_max, b <= lambda_min, and row 12 decreases
      // in a and increases in b, so the witness is the best choice. Sample other choices too.
      for (int k = 0; k < 10; ++k) {
        const double da = u(rng) - 2.5e4, db = u(rng) - 2.5e4;
        const Eigen::VectorXd sk = nb.rows_at(sigma, witness + Eigen::Vector2d(da, -db));
        CHECK(cone_violation(MohrCoulomb::cone_layout(), sk) > 0);
      }
    }
    CHECK((mc.utilisation(sigma) < 1) == (F < 0));
  }
  CHECK(inside >= 40);
  CHECK(outside >= 40);
}

TEST_CASE("Mohr-Coulomb svec map: a I - sigma holds sigma's tensor components, shears times sqrt2") {
  const MohrCoulomb mc(1e7, 0.3, 1e4, deg(20));
  const NodeBlocks<MohrCoulomb> nb(mc, NodeContext{});
  const Voigt sigma = (Voigt() << 1, 2, 3, 4, 5, 6).finished();
  const Eigen::VectorXd s = nb.rows_at(sigma, Eigen::Vector2d(10, -20));
  Eigen::Matrix3d S;
  S << 1, 4, 5, 4, 2, 6, 5, 6, 3;
  CHECK((smat(s.head(6), 3) - (10 * Eigen::Matrix3d::Identity() - S)).norm() < 1e-14);
  CHECK((smat(s.segment(6, 6), 3) - (S + 20 * Eigen::Matrix3d::Identity())).norm() < 1e-14);
  CHECK(s[12] == doctest::Approx(2e4 * std::cos(deg(20)) - 10 * (1 + std::sin(deg(20))) -
                                 20 * (1 - std::sin(deg(20)))));
}

TEST_CASE("Bingham: the cone bounds only the plastic part; xi = dev(sigma) always fits") {
  const double tau_y = 80;
  const Bingham b(tau_y, 3, 1e8);
  const NodeBlocks<Bingham> nb(b, NodeContext{});
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-80, 80);
  int flowing = 0, rigid = 0;
  for (int t = 0; t < 200; ++t) {
    Voigt sigma;
    for (int i = 0; i < 6; ++i) sigma[i] = u(rng);
    sigma.head<3>().array() -= 1e3;  // a mean pressure the cone must not see
    Voigt dev = sigma;
    dev.head<3>().array() -= stress_i1(sigma) / 3;
    CHECK(cone_violation(Bingham::cone_layout(), nb.rows_at(sigma, dev)) <= 1e-12);
    const Eigen::VectorXd s0 = nb.rows_at(sigma, Voigt::Zero());
    const double F = b.yield_function(sigma);
    CHECK(s0[0] - s0.tail(6).norm() == doctest::Approx(-F).scale(100));
    (F > 0 ? flowing : rigid) += 1;
  }
  CHECK(flowing >= 20);
  CHECK(rigid >= 20);
}

// ---- limit states through coneflow::solve -------------------------------------------------------

TEST_CASE("triaxial compression and extension limits: every fit and Mohr-Coulomb vs closed forms") {
  const double c = 1e4, p0 = -1e5;  // c = 10 kPa at a confining stress of 100 kPa (compression)
  std::mt19937 rng(2022);
  for (double phi_deg : {0.0, 20.0, 35.0}) {
    const double phi = deg(phi_deg);
    CAPTURE(phi_deg);
    const Eigen::Matrix3d I = Eigen::Matrix3d::Identity(), R = random_rotation(rng);
    const double qc = mc_q_compression(c, phi, p0), qe = mc_q_extension(c, phi, p0);

    // Mohr-Coulomb, exact: the PSD formulation reproduces both meridians, in any axes.
    const MohrCoulomb mc(1e7, 0.3, c, phi);
    for (const Eigen::Matrix3d& axes : {I, R}) {
      CHECK(triaxial_limit(mc, p0, true, axes) == doctest::Approx(qc).epsilon(1e-6));
      CHECK(triaxial_limit(mc, p0, false, axes) == doctest::Approx(qe).epsilon(1e-6));
    }

    // Drucker-Prager: each fit against its own closed form, and against MC on its meridian.
    const DruckerPrager<DruckerPragerFit::Extension> ext(1e7, 0.3, c, phi);
    const DruckerPrager<DruckerPragerFit::Compression> comp(1e7, 0.3, c, phi);
    const DruckerPrager<DruckerPragerFit::Inscribed> ins(1e7, 0.3, c, phi);
    const DruckerPrager<DruckerPragerFit::PlaneStrain> ps(1e7, 0.3, c, phi);
    auto dp_check = [&](const auto& dp, double& q_comp, double& q_ext) {
      q_comp = triaxial_limit(dp, p0, true, R);
      q_ext = triaxial_limit(dp, p0, false, R);
      CHECK(q_comp == doctest::Approx(dp_q(dp.alpha(), dp.k(), p0, true)).epsilon(1e-6));
      CHECK(q_ext == doctest::Approx(dp_q(dp.alpha(), dp.k(), p0, false)).epsilon(1e-6));
    };
    double ext_c, ext_e, comp_c, comp_e, ins_c, ins_e, ps_c, ps_e;
    dp_check(ext, ext_c, ext_e);
    dp_check(comp, comp_c, comp_e);
    dp_check(ins, ins_c, ins_e);
    dp_check(ps, ps_c, ps_e);
    CHECK(ext_e == doctest::Approx(qe).epsilon(1e-6));   // extension fit touches MC in extension
    CHECK(comp_c == doctest::Approx(qc).epsilon(1e-6));  // compression fit touches MC in compression
    if (phi_deg > 0) {
      // The paper's (extension) fit passes through the extension vertices and is weaker than MC
      // in compression (it cuts the hexagon); the compression fit is stronger than MC in
      // extension (it circumscribes); the inscribed fit is weaker on both meridians.
      CHECK(ext_c < qc * (1 - 1e-3));
      CHECK(comp_e > qe * (1 + 1e-3));
      CHECK(ins_c < qc * (1 - 1e-3));
      CHECK(ins_e < qe * (1 - 1e-3));
    } else {
      // phi = 0: every fit is von Mises. Extension/compression fits: k = 2c/sqrt3, q = 2c
      // (Tresca's triaxial strength); inscribed and plane strain: k = c, q = sqrt3 c.
      CHECK(ext_c == doctest::Approx(2 * c).epsilon(1e-6));
      CHECK(ins_c == doctest::Approx(std::sqrt(3.0) * c).epsilon(1e-6));
      CHECK(ps_e == doctest::Approx(std::sqrt(3.0) * c).epsilon(1e-6));
    }
  }
  // Tresca and von Mises are MC / DP at phi = 0: q = 2 s_u and q = sqrt3 k on both meridians.
  const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
  CHECK(triaxial_limit(Tresca(1e7, 0.3, c), p0, true, I) == doctest::Approx(2 * c).epsilon(1e-6));
  CHECK(triaxial_limit(Tresca(1e7, 0.3, c), p0, false, I) == doctest::Approx(2 * c).epsilon(1e-6));
  CHECK(triaxial_limit(VonMises(1e7, 0.3, c), p0, true, I) ==
        doctest::Approx(std::sqrt(3.0) * c).epsilon(1e-6));
}

TEST_CASE("plane strain (sigma_zz free): the plane-strain fit and MC give t = c cos phi - p sin phi") {
  // In-plane stress p0 + t (1, -1, 0) with sigma_zz a free variable: maximising t over sigma_zz
  // is the lower-bound (static) plane-strain strength. For MC the in-plane radius is bounded by
  // c cos phi - p sin phi with p the in-plane mean stress (sigma_zz intermediate); for associated
  // DP the optimum sigma_zz is where dF/dsigma_zz = 0, i.e. zero out-of-plane plastic strain, and
  // the plane-strain fit is defined to match MC there.
  const double c = 1e4, p0 = -1e5;
  const Voigt sigma0 = p0 * hydrostatic_unit;
  const Voigt dir = (Voigt() << 1, -1, 0, 0, 0, 0).finished();
  for (double phi_deg : {0.0, 20.0, 35.0}) {
    CAPTURE(phi_deg);
    const double phi = deg(phi_deg);
    const double t_exact = c * std::cos(phi) - p0 * std::sin(phi);
    const Solution dp =
        solve_limit(DruckerPrager<DruckerPragerFit::PlaneStrain>(1e7, 0.3, c, phi), NodeContext{},
                    sigma0, dir, {axial_z});
    REQUIRE(solved(dp));
    CHECK(dp.x[0] == doctest::Approx(t_exact).epsilon(1e-6));
    const Solution mc = solve_limit(MohrCoulomb(1e7, 0.3, c, phi), NodeContext{}, sigma0, dir,
                                    {axial_z});
    REQUIRE(solved(mc));
    CHECK(mc.x[0] == doctest::Approx(t_exact).epsilon(1e-6));
    // The paper's (extension) fit is stronger than MC in plane strain for phi > 0 (not a match).
    if (phi_deg > 0) {
      const Solution paper =
          solve_limit(DruckerPrager<>(1e7, 0.3, c, phi), NodeContext{}, sigma0, dir, {axial_z});
      REQUIRE(solved(paper));
      CHECK(paper.x[0] > t_exact * (1 + 1e-3));
    }
  }
}

TEST_CASE("the inscribed fit touches the Mohr-Coulomb hexagon and stays inside it") {
  // Walk the DP-inscribed surface over all Lode angles at a fixed mean stress: MC's F is <= 0
  // everywhere and reaches 0 (tangency). Sampling 6001 angles misses the tangent point by at most
  // ~(pi/6000)^2 relative (F is quadratic there), hence the 1e-6 lower bound.
  const double c = 1e4, p = -1e5;
  for (double phi_deg : {10.0, 20.0, 35.0}) {
    CAPTURE(phi_deg);
    const double phi = deg(phi_deg);
    const DruckerPrager<DruckerPragerFit::Inscribed> dp(1e7, 0.3, c, phi);
    const MohrCoulomb mc(1e7, 0.3, c, phi);
    const double radius = dp.k() - dp.alpha() * 3 * p;  // sqrt(J2) on the DP surface
    double worst = -1e300;
    for (int i = 0; i <= 6000; ++i) {
      const double theta = -pi / 6 + (pi / 3) * i / 6000.0;  // Lode angle
      const double r = 2 / std::sqrt(3.0) * radius;
      const Eigen::Vector3d l(p + r * std::sin(theta + 2 * pi / 3), p + r * std::sin(theta),
                              p + r * std::sin(theta - 2 * pi / 3));
      const Voigt sigma = principal_to_voigt(l, Eigen::Matrix3d::Identity());
      CHECK(std::abs(dp.yield_function(sigma)) < 1e-9 * 1e5);
      worst = std::max(worst, mc.yield_function(sigma));
    }
    CHECK(worst <= 1e-9 * 1e5);
    CHECK(worst >= -1e-6 * 1e5);
  }
}

TEST_CASE("user box cone through the solver: uniaxial limit f, and a shear it ignores") {
  const double f = 3e4;
  const BoxYield box(1e7, 0.3, f);
  const Voigt dir = (Voigt() << 1, 0, 0, 0.5, 0, 0).finished();
  const Solution sol = solve_limit(box, NodeContext{}, Voigt::Zero(), dir);
  REQUIRE(solved(sol));
  CHECK(sol.x[0] == doctest::Approx(f).epsilon(1e-6));
}

// ---- non-associated flow -----------------------------------------------------------------------

TEST_CASE("non-associated: psi = phi reproduces the associated cone exactly") {
  std::mt19937 rng(17);
  for (int t = 0; t < 10; ++t) {
    NodeContext node;
    node.sigma_previous = random_stress(rng);
    {
      const NodeBlocks<DruckerPrager<>> a(DruckerPrager<>(1e7, 0.3, 1e4, deg(30)), node);
      const NodeBlocks<DruckerPrager<>> n(DruckerPrager<>(1e7, 0.3, 1e4, deg(30), deg(30)), node);
      CHECK(a.H == n.H);
      CHECK(a.d == n.d);
    }
    const NodeBlocks<MohrCoulomb> a(MohrCoulomb(1e7, 0.3, 1e4, deg(30)), node);
    const NodeBlocks<MohrCoulomb> n(MohrCoulomb(1e7, 0.3, 1e4, deg(30), deg(30)), node);
    CHECK(a.H == n.H);
    CHECK(a.He == n.He);
    CHECK(a.d == n.d);
  }
}

TEST_CASE("non-associated DP: k_tilde = k - (alpha - alpha') I1_previous; cone = F at I1_previous") {
  const double c = 1e4, phi = deg(30), psi = deg(5);
  const DruckerPrager<> dp(1e7, 0.3, c, phi, psi);
  const DruckerPragerParameters at_psi = drucker_prager_parameters(DruckerPragerFit::Paper, c, psi);
  CHECK(dp.alpha_flow() == doctest::Approx(at_psi.alpha).epsilon(1e-15));
  std::mt19937 rng(23);
  for (int t = 0; t < 20; ++t) {
    NodeContext node;
    node.sigma_previous = random_stress(rng);
    const NodeBlocks<DruckerPrager<>> nb(dp, node);
    const double i1 = stress_i1(node.sigma_previous);
    if (dp.near_apex(node)) {  // tension near/beyond the apex: the associated cone (the apex test below)
      CHECK(nb.d[0] == dp.k());
      continue;
    }
    CHECK(nb.d[0] == doctest::Approx(dp.k() - (dp.alpha() - at_psi.alpha) * i1).scale(1e4));
    // At the previous stress the approximated cone F* equals the true F.
    const Eigen::VectorXd s = nb.rows_at(node.sigma_previous, Eigen::VectorXd());
    CHECK(s[0] - s.tail(6).norm() ==
          doctest::Approx(-dp.yield_function(node.sigma_previous)).epsilon(1e-12).scale(1e5));
  }
}

namespace {
// Gradient of the cone's margin function g(sigma) = ||s_1..6|| - s_0 (the normal of F*), for an
// SOC(7) cone without extra variables: H_rest' u/||u|| - H_0'.
template <class Y>
Voigt soc_normal(const Y& y, const NodeContext& node, const Voigt& sigma) {
  const NodeBlocks<Y> nb(y, node);
  const Eigen::Matrix<double, 6, 1> u = nb.H.template bottomRows<6>() * sigma;
  return nb.H.template bottomRows<6>().transpose() * (u / u.norm()) - nb.H.row(0).transpose();
}
}  // namespace

TEST_CASE("non-associated DP: psi = 0 gives a trace-free normal; psi = phi a trace of 3 alpha") {
  std::mt19937 rng(29);
  const DruckerPrager<> zero(1e7, 0.3, 1e4, deg(30), 0.0), assoc(1e7, 0.3, 1e4, deg(30));
  for (int t = 0; t < 10; ++t) {
    NodeContext node;
    node.sigma_previous = random_stress(rng);
    if (zero.near_apex(node)) continue;  // the associated cone there (the apex test below)
    const Voigt sigma = random_stress(rng);
    const Voigt n0 = soc_normal(zero, node, sigma), na = soc_normal(assoc, node, sigma);
    CHECK(std::abs(n0.head<3>().sum()) < 1e-14);
    CHECK(na.head<3>().sum() == doctest::Approx(3 * assoc.alpha()).epsilon(1e-12));
  }
}

TEST_CASE("return mapping through the solver: DP plastic volume change 0 for psi = 0, closed form for psi = phi") {
  // Closed form for the associated DP return from a trial stress with F_tr > 0 (isotropic
  // elasticity, K bulk, G shear modulus): lambda = F_tr / (9 K alpha^2 + G),
  // I1 = I1_tr - 9 K alpha lambda, sqrt(J2) = sqrt(J2_tr) - G lambda. With psi = 0 and
  // sigma_previous = sigma_tr: alpha' = 0, I1 unchanged and sqrt(J2) = sqrt(J2_tr) - F_tr.
  const double E = 1e7, nu = 0.3, c = 1e4, phi = deg(30);
  const double K = E / (3 * (1 - 2 * nu)), G = E / (2 * (1 + nu));
  std::mt19937 rng(31);
  const Voigt sigma_tr =
      principal_to_voigt(Eigen::Vector3d(-2.2e5, -1.0e5, -0.4e5), random_rotation(rng));
  NodeContext node;
  node.sigma_previous = sigma_tr;

  const DruckerPrager<> assoc(E, nu, c, phi);
  const double F_tr = assoc.yield_function(sigma_tr);
  REQUIRE(F_tr > 1e4);  // well outside: a real plastic return
  const double lambda = F_tr / (9 * K * assoc.alpha() * assoc.alpha() + G);
  const Solution sa = solve_return(assoc, node, sigma_tr);
  REQUIRE(solved(sa));
  const Voigt siga = sa.x.head<6>();
  CHECK(stress_i1(siga) ==
        doctest::Approx(stress_i1(sigma_tr) - 9 * K * assoc.alpha() * lambda).epsilon(1e-6));
  CHECK(std::sqrt(stress_j2(siga)) ==
        doctest::Approx(std::sqrt(stress_j2(sigma_tr)) - G * lambda).epsilon(1e-6));
  // Plastic strain increment C (sigma_tr - sigma) has the trace 3 alpha lambda (dilation > 0).
  const Voigt dep_a = assoc.compliance() * (sigma_tr - siga);
  CHECK(dep_a.head<3>().sum() == doctest::Approx(3 * assoc.alpha() * lambda).epsilon(1e-5));

  const DruckerPrager<> nonassoc(E, nu, c, phi, 0.0);
  const Solution sn = solve_return(nonassoc, node, sigma_tr);
  REQUIRE(solved(sn));
  const Voigt sign = sn.x.head<6>();
  CHECK(stress_i1(sign) == doctest::Approx(stress_i1(sigma_tr)).epsilon(1e-7));
  CHECK(std::sqrt(stress_j2(sign)) == doctest::Approx(std::sqrt(stress_j2(sigma_tr)) - F_tr).epsilon(1e-6));
  CHECK(std::abs(nonassoc.yield_function(sign)) < 1e-6 * 1e5);  // on the true F (to 0.1 Pa)
  const Voigt dep_n = nonassoc.compliance() * (sigma_tr - sign);
  CHECK(std::abs(dep_n.head<3>().sum()) < 1e-6 * dep_n.norm());
}

TEST_CASE("non-associated MC: k_tilde from (lambda_max + lambda_min)_previous; psi = 0 return is isochoric") {
  const double E = 1e7, nu = 0.3, c = 1e4, phi = deg(30);
  std::mt19937 rng(37);
  const Voigt sigma_tr =
      principal_to_voigt(Eigen::Vector3d(-2.4e5, -1.3e5, -0.3e5), random_rotation(rng));
  NodeContext node;
  node.sigma_previous = sigma_tr;
  const MohrCoulomb assoc(E, nu, c, phi), nonassoc(E, nu, c, phi, 0.0);
  // At sigma_previous the approximated cone coincides with MC (row 12 with the witness is -F).
  const Eigen::Vector3d l = principal_stresses(sigma_tr);
  const NodeBlocks<MohrCoulomb> nb(nonassoc, node);
  CHECK(nb.rows_at(sigma_tr, Eigen::Vector2d(l[2], l[0]))[12] ==
        doctest::Approx(-assoc.yield_function(sigma_tr)).epsilon(1e-12).scale(1e5));
  CHECK(nb.He(12, 0) == -1.0);  // sin psi = 0: normal (1, -1) on (a, b), trace-free
  CHECK(nb.He(12, 1) == 1.0);

  REQUIRE(assoc.yield_function(sigma_tr) > 1e4);
  const Solution sa = solve_return(assoc, node, sigma_tr);
  const Solution sn = solve_return(nonassoc, node, sigma_tr);
  REQUIRE(solved(sa));
  REQUIRE(solved(sn));
  const Voigt dep_a = assoc.compliance() * (sigma_tr - Voigt(sa.x.head<6>()));
  const Voigt dep_n = nonassoc.compliance() * (sigma_tr - Voigt(sn.x.head<6>()));
  // Associated MC: dilatant, plastic volume strain = lambda ((1 + sin) - (1 - sin)) = 2 sin phi
  // times the plastic multiplier > 0; psi = 0: none.
  CHECK(dep_a.head<3>().sum() > 1e-3 * dep_a.norm());
  CHECK(std::abs(dep_n.head<3>().sum()) < 1e-6 * dep_n.norm());
  CHECK(std::abs(assoc.yield_function(sa.x.head<6>())) < 1e-6 * 1e5);  // on F, to 0.1 Pa
  CHECK(nonassoc.utilisation(sn.x.head<6>()) < 1 + 1e-6);  // inside the true MC surface too
}

// The apex of the non-associated cones. With psi < phi the step cone's mean-stress slope is
// smaller than F's, so a node can end a step in tension beyond F's apex; eq. 46's k_tilde is then
// negative (an empty cone: the step is infeasible). Near the apex the models use the associated
// cone, whose return from hydrostatic tension is the apex itself: I1 = k / alpha, J2 = 0 (DP),
// sigma = c cot(phi) I (MC).
TEST_CASE("non-associated DP and MC at the apex: feasible step, return to the apex") {
  const double E = 1e7, nu = 0.3, c = 1e4, phi = deg(30);
  const DruckerPrager<> dp(E, nu, c, phi, 0.0);
  const double apex_i1 = dp.k() / dp.alpha();
  NodeContext node;
  node.sigma_previous = Voigt::Zero();
  node.sigma_previous.head<3>().setConstant(1.5 * apex_i1 / 3);  // beyond the apex
  // Without the apex rule eq. 46 would give a negative radius:
  CHECK(dp.k() - (dp.alpha() - dp.alpha_flow()) * 1.5 * apex_i1 < -0.4 * dp.k());
  CHECK(dp.near_apex(node));
  CHECK(dp.k_tilde(node) == dp.k());
  CHECK(dp.flow_alpha(node) == dp.alpha());
  const Solution sd = solve_return(dp, node, node.sigma_previous);
  REQUIRE(solved(sd));
  const Voigt sig = sd.x.head<6>();
  CHECK(stress_i1(sig) == doctest::Approx(apex_i1).epsilon(1e-6));
  CHECK(std::sqrt(stress_j2(sig)) < 1e-6 * dp.k());

  // The switch sits at k - alpha I1 = apex_margin k: just inside it the paper's cone is kept.
  NodeContext inside;
  inside.sigma_previous = Voigt::Zero();
  inside.sigma_previous.head<3>().setConstant(
      (dp.k() - 1.5 * DruckerPrager<>::apex_margin * dp.k()) / dp.alpha() / 3);
  CHECK_FALSE(dp.near_apex(inside));
  CHECK(dp.k_tilde(inside) ==
        doctest::Approx(dp.k() - (dp.alpha() - dp.alpha_flow()) * stress_i1(inside.sigma_previous)));

  const MohrCoulomb mc(E, nu, c, phi, 0.0);
  const double apex_mean = c / std::tan(phi);
  NodeContext mnode;
  mnode.sigma_previous = Voigt::Zero();
  mnode.sigma_previous.head<3>().setConstant(1.5 * apex_mean);
  CHECK(mc.near_apex(mnode));
  const Solution sm = solve_return(mc, mnode, mnode.sigma_previous);
  REQUIRE(solved(sm));
  const Eigen::Vector3d l = principal_stresses(Voigt(sm.x.head<6>()));
  CHECK(l[0] == doctest::Approx(apex_mean).epsilon(1e-6));
  CHECK(l[2] == doctest::Approx(apex_mean).epsilon(1e-6));
}

// ---- Bingham and Newtonian ---------------------------------------------------------------------

TEST_CASE("Bingham viscous cost: pure shear rate gives gradient dt*eps_dot and half the dissipation") {
  const double eta = 2.5, dt = 0.01, w = 0.125, gamma_dot = 4.0;
  const Bingham b(30, eta, 1e9);
  NodeContext node;
  node.dt = dt;
  node.weight = w;
  Eigen::Matrix<double, 6, 6> P;
  Eigen::Matrix<double, 6, 1> q;
  b.extra_cost(node, P, q);
  CHECK(q.norm() == 0);
  // Simple shear, engineering rate gamma_dot in xy: viscous stress s_xy = eta gamma_dot.
  const Voigt sv = (Voigt() << 0, 0, 0, eta * gamma_dot, 0, 0).finished();
  const Voigt rate = (Voigt() << 0, 0, 0, gamma_dot, 0, 0).finished();
  // Gradient = viscous strain increment (engineering) times the node's weight.
  CHECK(((P * sv) - w * dt * rate).norm() < 1e-15);
  // Dissipation rate D = s : eps_dot = eta gamma_dot^2; the quadratic potential is D dt / 2.
  const double D = eta * gamma_dot * gamma_dot;
  CHECK(0.5 * sv.dot(P * sv) == doctest::Approx(0.5 * D * dt * w).epsilon(1e-14));
  // A general deviatoric rate (tensor e, Voigt engineering 2e shears): s_v = 2 eta e,
  // cost = (dt/(4 eta)) s:s w = eta e:e dt w.
  const Eigen::Matrix3d e = (Eigen::Matrix3d() << 1, 0.3, -0.2, 0.3, -0.4, 0.5, -0.2, 0.5, -0.6).finished();
  const Voigt s_general = voigt(2 * eta * e);
  Voigt rate_general = voigt(e);
  rate_general.tail<3>() *= 2;
  CHECK(((P * s_general) - w * dt * rate_general).norm() < 1e-14);
  CHECK(0.5 * s_general.dot(P * s_general) ==
        doctest::Approx(eta * (e.array() * e.array()).sum() * dt * w).epsilon(1e-13));
}

namespace {
// One Bingham node driven by a strain increment: min 1/2 xi'P xi + w/2 sigma'C sigma - w deps'sigma
// subject to the cone, i.e. the node's share of the step problem with the displacement increment
// prescribed. x = (sigma, s_v).
Solution solve_driven(const Bingham& b, const NodeContext& node, const Voigt& deps) {
  const NodeBlocks<Bingham> nb(b, node);
  Eigen::Matrix<double, 6, 6> Pv;
  Eigen::Matrix<double, 6, 1> qv;
  b.extra_cost(node, Pv, qv);
  Eigen::MatrixXd P = Eigen::MatrixXd::Zero(12, 12);
  P.topLeftCorner(6, 6) = node.weight * b.compliance();
  P.bottomRightCorner(6, 6) = Pv;
  Eigen::MatrixXd G(7, 12);
  G << nb.H, nb.He;
  ConicProblem p;
  p.P = to_sparse(P.triangularView<Eigen::Upper>());
  p.q = Eigen::VectorXd::Zero(12);
  p.q.head(6) = -node.weight * deps;
  p.q.tail(6) = qv;
  p.A = to_sparse(-G);
  p.b = nb.d;
  p.cones = {second_order_cone(7)};
  return solve(p);
}
}  // namespace

TEST_CASE("Bingham node under a prescribed shear rate: tau = tau_y + eta gamma_dot") {
  const double tau_y = 40, eta = 5, dt = 0.02, gamma_dot = 3;
  NodeContext node;
  node.dt = dt;
  node.weight = 0.5;
  const Voigt deps = (Voigt() << 0, 0, 0, gamma_dot * dt, 0, 0).finished();
  {
    const Solution sol = solve_driven(Bingham(tau_y, eta, 1e6), node, deps);
    REQUIRE(solved(sol));
    CHECK(sol.x[3] == doctest::Approx(tau_y + eta * gamma_dot).epsilon(1e-6));
    CHECK(sol.x[9] == doctest::Approx(eta * gamma_dot).epsilon(1e-6));  // viscous part
    CHECK(sol.x.head<3>().norm() < 1e-6 * tau_y);  // no normal stress, no mean stress
    CHECK(sol.x.tail<6>().head<3>().norm() < 1e-6 * tau_y);  // trace(s_v) driven to 0
  }
  {
    // Uniaxial extension rate e = e0 (1, -1/2, -1/2): gamma_eq = sqrt(2 e:e) = sqrt3 e0 and
    // dev(sigma) = (2 eta + 2 tau_y / gamma_eq) e.
    const double e0 = 2.0;
    const Voigt d2 = (Voigt() << e0 * dt, -0.5 * e0 * dt, -0.5 * e0 * dt, 0, 0, 0).finished();
    const Solution sol = solve_driven(Bingham(tau_y, eta, 1e6), node, d2);
    REQUIRE(solved(sol));
    const double expected_xx = (2 * eta + 2 * tau_y / (std::sqrt(3.0) * e0)) * e0;
    CHECK(sol.x[0] == doctest::Approx(expected_xx).epsilon(1e-6));
    CHECK(sol.x[1] == doctest::Approx(-0.5 * expected_xx).epsilon(1e-6));
  }
  {
    // Newtonian: the cone with d = 0 (no interior) still solves to full accuracy (4 iterations
    // when this was written), tau = eta gamma_dot.
    const Solution sol = solve_driven(Newtonian(eta, 1e6), node, deps);
    REQUIRE(solved(sol));
    CHECK(sol.x[3] == doctest::Approx(eta * gamma_dot).epsilon(1e-6));
    CHECK(sol.x[9] == doctest::Approx(eta * gamma_dot).epsilon(1e-6));
  }
}

// ---- parameter validation ----------------------------------------------------------------------

TEST_CASE("constructors reject invalid parameters, naming the field and the allowed range") {
  using doctest::Contains;
  CHECK_THROWS_WITH_AS(DruckerPrager<>(-1, 0.3, 1e4, 0.5), Contains("Young's modulus E = -1"), Error);
  CHECK_THROWS_WITH_AS(DruckerPrager<>(1e7, 0.75, 1e4, 0.5), Contains("Poisson's ratio nu = 0.75"), Error);
  CHECK_THROWS_WITH_AS(DruckerPrager<>(1e7, -1, 1e4, 0.5), Contains("-1 < nu <= 0.5"), Error);
  CHECK_THROWS_WITH_AS(DruckerPrager<>(1e7, 0.3, -5, 0.5), Contains("cohesion c = -5"), Error);
  CHECK_THROWS_WITH_AS(DruckerPrager<>(1e7, 0.3, 1e4, pi / 2), Contains("friction angle phi"), Error);
  CHECK_THROWS_WITH_AS(DruckerPrager<>(1e7, 0.3, 1e4, -0.1), Contains("0 <= phi < pi/2"), Error);
  CHECK_THROWS_WITH_AS(DruckerPrager<>(1e7, 0.3, 1e4, 0.3, 0.4), Contains("dilation angle psi = 0.4"), Error);
  CHECK_THROWS_WITH_AS(MohrCoulomb(1e7, 0.3, 1e4, 0.3, -0.1), Contains("0 <= psi <= phi"), Error);
  CHECK_THROWS_WITH_AS(MohrCoulomb(1e7, 0.3, 0, 0), Contains("c > 0 is required when phi = 0"), Error);
  CHECK_THROWS_WITH_AS(MohrCoulomb(1e7, 0.3, std::nan(""), 0.3), Contains("cohesion c"), Error);
  CHECK_THROWS_WITH_AS(Tresca(1e7, 0.3, 0), Contains("undrained shear strength s_u = 0"), Error);
  CHECK_THROWS_WITH_AS(VonMises(1e7, 0.3, -2), Contains("von Mises shear strength k = -2"), Error);
  CHECK_THROWS_WITH_AS(Bingham(-1, 1, 1e6), Contains("yield stress tau_y = -1"), Error);
  CHECK_THROWS_WITH_AS(Bingham(1, 0, 1e6), Contains("viscosity eta = 0"), Error);
  CHECK_THROWS_WITH_AS(Newtonian(1, -3), Contains("bulk modulus K = -3"), Error);
  CHECK_THROWS_WITH_AS(Elastic(0, 0.3), Contains("Young's modulus E = 0"), Error);
  CHECK_THROWS_WITH_AS(BoxYield(1e7, 0.3, 0), Contains("BoxYield strength f = 0"), Error);
  // Edge values that are allowed: cohesionless sand, psi = 0, nu = 0, phi just below 90 degrees,
  // the incompressible nu = 0.5 (finite compliance; tests/material/incompressible.test.cpp).
  CHECK_NOTHROW(DruckerPrager<>(1e7, 0.0, 0.0, deg(30), 0.0));
  CHECK_NOTHROW(Elastic(1e7, 0.5));
  CHECK_NOTHROW(MohrCoulomb(1e7, 0.5, 1e4, deg(30), 0.0));
  CHECK_NOTHROW(MohrCoulomb(1e7, 0.49, 0.0, deg(89.9)));
  CHECK(VonMises::from_uniaxial(1e7, 0.3, std::sqrt(3.0) * 5e3).k() == doctest::Approx(5e3));
}

// ---- the documentation's example is this file's BoxYield ----------------------------------------

namespace {
std::string read_text(const std::string& path) {
  std::ifstream in(path);
  REQUIRE_MESSAGE(in.good(), "cannot open " << path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}
std::string between(const std::string& text, const std::string& begin, const std::string& end) {
  const auto b = text.find(begin);
  REQUIRE(b != std::string::npos);
  const auto start = text.find('\n', b) + 1;
  const auto e = text.find(end, start);
  REQUIRE(e != std::string::npos);
  return text.substr(start, text.rfind('\n', e) + 1 - start);
}
}  // namespace

TEST_CASE("docs/concepts/yield_cone.md shows the BoxYield of this test verbatim") {
  const std::string root = CONEFLOW_SOURCE_DIR;
  const std::string test = read_text(root + "/tests/material/material.test.cpp");
  const std::string doc = read_text(root + "/docs/concepts/yield_cone.md");
  const std::string code = between(test, "// BEGIN doc example: BoxYield", "// END doc example");
  const std::string shown = between(doc, "<!-- BEGIN BoxYield -->", "<!-- END BoxYield -->");
  CHECK(shown == "```cpp\n" + code + "```\n");
}
