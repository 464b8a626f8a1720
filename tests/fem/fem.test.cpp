// Tests of the finite-element foundation: reference elements, quadrature, element matrices.
#include <doctest/doctest.h>

#include <cmath>
#include <random>

#include "coneflow/fem/elasticity.hpp"
#include "coneflow/fem/element_matrices.hpp"
#include "coneflow/fem/element_order.hpp"
#include "coneflow/fem/face_load.hpp"
#include "coneflow/fem/quadrature.hpp"
#include "coneflow/fem/reference_tetrahedron.hpp"
#include "coneflow/fem/reference_triangle.hpp"
#include "coneflow/fem/strain_displacement.hpp"
#include "coneflow/fem/tet_geometry.hpp"
#include "support/skew_tetrahedron.hpp"

using namespace coneflow;

namespace {

double factorial(int n) { return n <= 1 ? 1.0 : n * factorial(n - 1); }

TetVertices skew_tet() { return test::skew_tetrahedron(); }

}  // namespace

TEST_CASE("tetrahedron quadrature integrates all monomials up to its degree exactly") {
  for (int degree = 0; degree <= 5; ++degree) {
    const auto& rule = tetrahedron_quadrature(degree);
    CHECK(rule.degree >= degree);
    for (double w : rule.weights) CHECK(w > 0);  // positive rules only
    for (const auto& p : rule.points) {
      CHECK(p.minCoeff() > 0);
      CHECK(p.sum() < 1);  // interior points
    }
    for (int a = 0; a <= degree; ++a)
      for (int b = 0; a + b <= degree; ++b)
        for (int c = 0; a + b + c <= degree; ++c) {
          double sum = 0;
          for (int q = 0; q < rule.size(); ++q)
            sum += rule.weights[q] * std::pow(rule.points[q](0), a) *
                   std::pow(rule.points[q](1), b) * std::pow(rule.points[q](2), c);
          const double exact = factorial(a) * factorial(b) * factorial(c) / factorial(a + b + c + 3);
          // Weights/points carry ~17 digits; sums of <= 14 terms lose at most a few ulps.
          CHECK(sum == doctest::Approx(exact).epsilon(1e-13));
        }
  }
  // The rules really stop at their degree (otherwise a test of "exact to degree d" proves
  // nothing about choosing the cheapest rule): the degree-2 rule is not exact for x^3.
  const auto& r2 = tetrahedron_quadrature(2);
  double sum = 0;
  for (int q = 0; q < r2.size(); ++q) sum += r2.weights[q] * std::pow(r2.points[q](0), 3);
  CHECK(std::abs(sum - 1.0 / 120.0) > 1e-4);
  CHECK_THROWS_AS(tetrahedron_quadrature(6), Error);
  CHECK_THROWS_AS(tetrahedron_quadrature(-1), Error);
}

TEST_CASE("triangle quadrature integrates all monomials up to its degree exactly") {
  for (int degree = 0; degree <= 5; ++degree) {
    const auto& rule = triangle_quadrature(degree);
    for (double w : rule.weights) CHECK(w > 0);
    for (int a = 0; a <= degree; ++a)
      for (int b = 0; a + b <= degree; ++b) {
        double sum = 0;
        for (int q = 0; q < rule.size(); ++q)
          sum += rule.weights[q] * std::pow(rule.points[q](0), a) * std::pow(rule.points[q](1), b);
        const double exact = factorial(a) * factorial(b) / factorial(a + b + 2);
        CHECK(sum == doctest::Approx(exact).epsilon(1e-13));
      }
  }
  CHECK_THROWS_AS(triangle_quadrature(7), Error);
}

template <class Shape>
void check_shape_functions() {
  // Kronecker property at the nodes and partition of unity anywhere.
  for (int a = 0; a < Shape::nodes; ++a) {
    const auto n = Shape::values(Shape::node(a));
    for (int b = 0; b < Shape::nodes; ++b) CHECK(n(b) == doctest::Approx(a == b ? 1.0 : 0.0));
  }
  std::mt19937 gen(7);
  std::uniform_real_distribution<double> u(0.0, 0.33);
  for (int k = 0; k < 20; ++k) {
    const Eigen::Vector3d xi(u(gen), u(gen), u(gen));
    CHECK(Shape::values(xi).sum() == doctest::Approx(1.0).epsilon(1e-14));
    CHECK(Shape::gradients(xi).colwise().sum().norm() < 1e-13);
    // Gradients against central differences; quadratic functions make the central difference
    // exact up to rounding (h^2 f''' = 0), so 1e-8 is only the cancellation error at h = 1e-4.
    const double h = 1e-4;
    const auto g = Shape::gradients(xi);
    for (int d = 0; d < 3; ++d) {
      Eigen::Vector3d e = Eigen::Vector3d::Zero();
      e(d) = h;
      const auto fd = ((Shape::values(xi + e) - Shape::values(xi - e)) / (2 * h)).eval();
      CHECK((fd - g.col(d)).norm() < 1e-8);
    }
  }
}

TEST_CASE("shape functions: Kronecker property, partition of unity, gradients") {
  check_shape_functions<LagrangeTetrahedron<0>>();
  check_shape_functions<LagrangeTetrahedron<1>>();
  check_shape_functions<LagrangeTetrahedron<2>>();
  // The paper's Fig. 1 node positions (0-based): node 7 = paper's node 8 = (0.5, 0.5, 0).
  CHECK((LagrangeTetrahedron<2>::node(4) - Eigen::Vector3d(0.5, 0, 0)).norm() == 0);
  CHECK((LagrangeTetrahedron<2>::node(5) - Eigen::Vector3d(0, 0.5, 0)).norm() == 0);
  CHECK((LagrangeTetrahedron<2>::node(6) - Eigen::Vector3d(0, 0, 0.5)).norm() == 0);
  CHECK((LagrangeTetrahedron<2>::node(7) - Eigen::Vector3d(0.5, 0.5, 0)).norm() == 0);
  CHECK((LagrangeTetrahedron<2>::node(8) - Eigen::Vector3d(0.5, 0, 0.5)).norm() == 0);
  CHECK((LagrangeTetrahedron<2>::node(9) - Eigen::Vector3d(0, 0.5, 0.5)).norm() == 0);
  // Triangles: Kronecker at the 6 nodes.
  const Eigen::Vector2d tri_nodes[6] = {{0, 0}, {1, 0}, {0, 1}, {0.5, 0}, {0.5, 0.5}, {0, 0.5}};
  for (int a = 0; a < 6; ++a) {
    const auto n = LagrangeTriangle<2>::values(tri_nodes[a]);
    for (int b = 0; b < 6; ++b) CHECK(n(b) == doctest::Approx(a == b ? 1.0 : 0.0));
  }
}

TEST_CASE("element order policies expose consistent constants") {
  static_assert(P2P1::displacement_nodes == 10 && P2P1::stress_nodes == 4);
  static_assert(P2P1::displacement_dofs == 30 && P2P1::stress_dofs == 24);
  static_assert(P2P1::face_nodes == 6 && P2P1::mass_quadrature_degree == 4);
  static_assert(P1P0::displacement_nodes == 4 && P1P0::stress_nodes == 1);
  static_assert(P1P0::displacement_dofs == 12 && P1P0::stress_dofs == 6);
  static_assert(P1P0::face_nodes == 3 && P1P0::coupling_quadrature_degree == 0);
  CHECK(P2P1::coupling_quadrature_degree == 2);
}

TEST_CASE("elasticity and compliance matrices are inverse, engineering shear") {
  const double e = 2.5e7, nu = 0.3;
  const VoigtMatrix d = elasticity_matrix(e, nu), c = compliance_matrix(e, nu);
  CHECK((d * c - VoigtMatrix::Identity()).norm() < 1e-12);
  // Pure shear gamma_xy = 2 eps_xy = 1e-3 gives tau = G gamma with G = E / (2 (1 + nu)).
  VoigtVector eps = VoigtVector::Zero();
  eps(3) = 1e-3;
  CHECK((d * eps)(3) == doctest::Approx(e / (2 * 1.3) * 1e-3));
  CHECK_THROWS_AS(elasticity_matrix(e, 0.5), Error);
  CHECK_THROWS_AS(compliance_matrix(-1.0, 0.2), Error);
  CHECK_NOTHROW(compliance_matrix(e, 0.5));  // incompressible limit is fine for compliance
}

TEST_CASE("tet geometry: volume, inverted and degenerate elements throw") {
  const TetGeometry g = tet_geometry(skew_tet());
  // Volume by the scalar triple product, computed independently.
  const TetVertices x = skew_tet();
  const Eigen::Vector3d a = x.row(1) - x.row(0), b = x.row(2) - x.row(0), c = x.row(3) - x.row(0);
  CHECK(g.volume == doctest::Approx(a.dot(b.cross(c)) / 6.0));
  CHECK((g.jacobian * g.inverse_jacobian - Eigen::Matrix3d::Identity()).norm() < 1e-14);
  TetVertices inverted = x;
  inverted.row(1).swap(inverted.row(2));
  try {
    tet_geometry(inverted, 17);
    FAIL("inverted element accepted");
  } catch (const Error& err) {
    const std::string msg = err.what();
    CHECK(msg.find("tetrahedron 17 is inverted") != std::string::npos);
    CHECK(msg.find("volume -") != std::string::npos);
    CHECK(msg.find("(1.3, 0.10000000000000001, -0.10000000000000001)") != std::string::npos);
  }
  TetVertices flat = x;
  flat.row(3) = 0.5 * (x.row(1) + x.row(2));  // coplanar with the others
  CHECK_THROWS_WITH_AS(tet_geometry(flat, 3), doctest::Contains("degenerate"), Error);
  TetVertices nan = x;
  nan(2, 1) = std::nan("");
  CHECK_THROWS_AS(tet_geometry(nan), Error);
}

template <class Order>
void check_element_matrices() {
  const TetGeometry g = tet_geometry(skew_tet());
  const double v = g.volume;
  const auto b = element_coupling<Order>(g);

  // Patch test: for u = G x (+ c), B_u u_hat is the constant strain of G at every point.
  Eigen::Matrix3d grad;
  grad << 1e-3, 2e-3, -1e-3,  //
      -4e-3, 5e-4, 3e-3,      //
      2e-3, -1e-3, 7e-4;
  const Eigen::Vector3d c(0.1, -0.2, 0.3);
  Eigen::Matrix<double, Order::displacement_dofs, 1> u;
  for (int a = 0; a < Order::displacement_nodes; ++a)
    u.template segment<3>(3 * a) = grad * g.map(Order::DisplacementShape::node(a)) + c;
  VoigtVector eps_exact;
  eps_exact << grad(0, 0), grad(1, 1), grad(2, 2), grad(0, 1) + grad(1, 0),
      grad(0, 2) + grad(2, 0), grad(1, 2) + grad(2, 1);
  const auto& rule = tetrahedron_quadrature(3);
  for (int q = 0; q < rule.size(); ++q) {
    const VoigtVector eps = strain_displacement<Order>(g, rule.points[q]) * u;
    CHECK((eps - eps_exact).norm() < 1e-15);
  }

  // A constant stress sigma at every stress node: B_e' sigma_hat = int B_u' sigma dV equals the
  // boundary integral of N_u' (sigma n) over the 4 faces (Gauss), and sums to zero per component.
  VoigtVector sigma;
  sigma << 1.0, -2.0, 0.5, 0.3, -0.7, 1.1;
  Eigen::Matrix<double, Order::stress_dofs, 1> sigma_hat;
  for (int s = 0; s < Order::stress_nodes; ++s) sigma_hat.template segment<6>(6 * s) = sigma;
  const Eigen::Matrix<double, Order::displacement_dofs, 1> internal = b.transpose() * sigma_hat;
  Eigen::Matrix3d tensor;
  tensor << sigma(0), sigma(3), sigma(4),  //
      sigma(3), sigma(1), sigma(5),        //
      sigma(4), sigma(5), sigma(2);
  Eigen::Matrix<double, Order::displacement_dofs, 1> boundary;
  boundary.setZero();
  for (int f = 0; f < 4; ++f) {
    const auto nodes = tet_face_nodes<Order>(f);
    Eigen::Matrix3d face;
    for (int i = 0; i < 3; ++i) face.row(i) = g.vertices.row(nodes[i]);
    const auto load = face_traction_load<Order>(
        face, [&](const Eigen::Vector3d&, const Eigen::Vector3d& n) -> Eigen::Vector3d {
          return tensor * n;
        },
        Order::displacement_degree);
    for (int i = 0; i < Order::face_nodes; ++i)
      boundary.template segment<3>(3 * nodes[i]) += load.template segment<3>(3 * i);
  }
  // Entries are O(|sigma| * area) ~ 1; both sides are exact integrals, so rounding only.
  CHECK((internal - boundary).norm() < 1e-13);
  for (int k = 0; k < 3; ++k) {
    double total = 0;
    for (int a = 0; a < Order::displacement_nodes; ++a) total += internal(3 * a + k);
    CHECK(std::abs(total) < 1e-14);
  }

  // C_e for a constant stress: sigma_hat' C_e sigma_hat = V sigma' Cmat sigma.
  const VoigtMatrix cmat = compliance_matrix(1e3, 0.25);
  const auto ce = element_compliance<Order>(g, cmat);
  CHECK(sigma_hat.dot(ce * sigma_hat) == doctest::Approx(v * sigma.dot(cmat * sigma)));
  CHECK((ce - ce.transpose()).norm() < 1e-15);

  // Mass: the scalar mass sums to V, the vector mass to 3V; A_e = M_e; D_e = M_e / rho.
  const auto m = element_scalar_mass<Order>(g);
  CHECK(m.sum() == doctest::Approx(v));
  const auto mv = element_mass<Order>(g);
  CHECK(mv.sum() == doctest::Approx(3 * v));
  CHECK((element_inertia_coupling<Order>(g) - mv).norm() == 0);
  CHECK((element_inertia_compliance<Order>(g, 2000.0) * 2000.0 - mv).norm() < 1e-15);
  CHECK_THROWS_AS(element_inertia_compliance<Order>(g, 0.0), Error);
  // u' M u = int |u|^2 for the linear field above: check against a degree-5 rule (independent
  // path: evaluate the field at the quadrature points directly).
  double integral = 0;
  const auto& r5 = tetrahedron_quadrature(5);
  for (int q = 0; q < r5.size(); ++q) {
    const Eigen::Vector3d uq = grad * g.map(r5.points[q]) + c;
    integral += r5.weights[q] * g.det_jacobian * uq.squaredNorm();
  }
  CHECK(u.dot(mv * u) == doctest::Approx(integral).epsilon(1e-13));

  // Body force: total equals V b.
  const Eigen::Vector3d bf(0, 0, -19.6e3);
  const auto fb = element_body_force<Order>(g, bf);
  Eigen::Vector3d total = Eigen::Vector3d::Zero();
  for (int a = 0; a < Order::displacement_nodes; ++a) total += fb.template segment<3>(3 * a);
  CHECK((total - v * bf).norm() < 1e-9);
  // A body force linear in x: compare with the element mass applied to its nodal values
  // (exact, since the linear field is represented exactly by N_u).
  const auto fl = element_body_force<Order>(
      g, [&](const Eigen::Vector3d& p) -> Eigen::Vector3d { return grad * p + c; },
      Order::displacement_degree + 1);
  CHECK((fl - mv * u).norm() < 1e-15);
}

TEST_CASE("element matrices P2P1: Gauss theorem, patch test, compliance, mass, loads") {
  check_element_matrices<P2P1>();
  // P2 body-force split: vertices -V/20, mid-edges V/5.
  const TetGeometry g = tet_geometry(skew_tet());
  const auto fb = element_body_force<P2P1>(g, Eigen::Vector3d(0, 0, 1));
  CHECK(fb(2) == doctest::Approx(-g.volume / 20));
  CHECK(fb(3 * 7 + 2) == doctest::Approx(g.volume / 5));
  // The P2 mass of the reference element has the textbook entries: vertex-vertex diagonal
  // 6V/420 = V/70... (Zienkiewicz: M_ii = 6/420 V, M_edge,edge = 32/420 V).
  const TetGeometry ref = tet_geometry(
      (TetVertices() << 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1).finished());
  const auto m = element_scalar_mass<P2P1>(ref);
  CHECK(m(0, 0) == doctest::Approx(6.0 / 420.0 / 6.0));
  CHECK(m(4, 4) == doctest::Approx(32.0 / 420.0 / 6.0));
}

TEST_CASE("element matrices P1P0: Gauss theorem, patch test, compliance, mass, loads") {
  check_element_matrices<P1P0>();
  const TetGeometry g = tet_geometry(skew_tet());
  const auto m = element_scalar_mass<P1P0>(g);
  CHECK(m(0, 0) == doctest::Approx(g.volume / 10));  // textbook P1 mass: (1 + delta) V / 20
  CHECK(m(0, 1) == doctest::Approx(g.volume / 20));
}

TEST_CASE("face loads: constant traction split, pressure follows the normal, face nodes") {
  Eigen::Matrix3d face;
  face << 0, 0, 0, 2, 0, 0, 0, 1, 0;  // area 1, normal +z
  const Eigen::Vector3d t(1.0, 2.0, 3.0);
  const auto f2 = face_traction_load<P2P1>(face, t);
  for (int i = 0; i < 3; ++i) CHECK(f2.segment<3>(3 * i).norm() < 1e-15);  // P2 vertices: 0
  for (int i = 3; i < 6; ++i) CHECK((f2.segment<3>(3 * i) - t / 3).norm() < 1e-15);
  const auto f1 = face_traction_load<P1P0>(face, t);
  for (int i = 0; i < 3; ++i) CHECK((f1.segment<3>(3 * i) - t / 3).norm() < 1e-15);
  const auto p = face_pressure_load<P1P0>(face, 10.0);
  for (int i = 0; i < 3; ++i) CHECK((p.segment<3>(3 * i) - Eigen::Vector3d(0, 0, -10.0 / 3)).norm() < 1e-14);
  // Rotating the face (follower load) rotates the force with it.
  Eigen::Matrix3d tilted;
  tilted << 0, 0, 0, 2, 0, 0, 0, 0, 1;  // normal -y
  const auto pt = face_pressure_load<P1P0>(tilted, 10.0);
  CHECK((pt.segment<3>(0) - Eigen::Vector3d(0, 10.0 / 3, 0)).norm() < 1e-14);
  Eigen::Matrix3d line;
  line << 0, 0, 0, 1, 0, 0, 2, 0, 0;
  CHECK_THROWS_AS(face_traction_load<P2P1>(line, t), Error);
  // Face node maps: face 3 (opposite vertex 3) of P2 = vertices 0, 2, 1 and edges 0-2, 1-2, 0-1.
  const auto n3 = tet_face_nodes<P2P1>(3);
  CHECK(n3 == std::array<int, 6>{0, 2, 1, 5, 7, 4});
  CHECK_THROWS_AS(tet_face_nodes<P2P1>(4), Error);
}
