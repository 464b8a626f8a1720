// Curved (isoparametric) 10-node tetrahedra: agreement with the straight map when the mid-edge
// nodes sit on the chords, completeness for linear fields, closed-surface identities of the
// curved faces, the fold check, and the end-moment beam against the arc.
#include <doctest/doctest.h>

#include <cmath>

#include "coneflow/fem/curved_tet_geometry.hpp"
#include "coneflow/fem/element_matrices.hpp"
#include "coneflow/fem/face_load.hpp"
#include "coneflow/fem/strain_displacement.hpp"
#include "support/skew_tetrahedron.hpp"

using namespace coneflow;

namespace {

TetVertices skewed_vertices() { return test::skew_tetrahedron(); }

// The 10 nodes of the straight element (mid-edge nodes at the chord midpoints).
Tet10Nodes straight_nodes(const TetVertices& v) {
  Tet10Nodes x;
  x.topRows<4>() = v;
  for (int e = 0; e < 6; ++e)
    x.row(4 + e) = 0.5 * (v.row(kTetrahedronEdges[e][0]) + v.row(kTetrahedronEdges[e][1]));
  return x;
}

// The same element with its mid-edge nodes pushed off the chords (by up to ~15% of an edge):
// every edge and face curved.
Tet10Nodes curved_nodes() {
  Tet10Nodes x = straight_nodes(skewed_vertices());
  const double push[6][3] = {{0.05, 0.12, -0.04}, {-0.1, 0.03, 0.08}, {0.07, -0.06, 0.02},
                             {0.02, 0.09, 0.11},  {-0.06, -0.04, 0.1}, {0.11, 0.02, -0.05}};
  for (int e = 0; e < 6; ++e) x.row(4 + e) += Eigen::RowVector3d(push[e][0], push[e][1], push[e][2]);
  return x;
}

template <class A, class B>
double relative_difference(const A& a, const B& b) {
  return (a - b).norm() / b.norm();
}

}  // namespace

TEST_CASE("A curved element with its mid-edge nodes on the chords is the straight element") {
  const TetVertices v = skewed_vertices();
  const TetGeometry straight = tet_geometry(v);
  const CurvedTetGeometry curved = curved_tet_geometry(straight_nodes(v));
  // Both integrate the same polynomials exactly (the curved rules are of higher degree), so
  // only round-off separates them.
  CHECK(curved.volume == doctest::Approx(straight.volume).epsilon(1e-13));
  CHECK(relative_difference(element_coupling<P2P1>(curved), element_coupling<P2P1>(straight)) < 1e-12);
  CHECK(relative_difference(element_stress_mass<P2P1>(curved), element_stress_mass<P2P1>(straight)) <
        1e-12);
  CHECK(relative_difference(element_scalar_mass<P2P1>(curved), element_scalar_mass<P2P1>(straight)) <
        1e-12);
  const Eigen::Vector3d b(1.0, -2.0, 9.81);
  CHECK(relative_difference(element_body_force<P2P1>(curved, b), element_body_force<P2P1>(straight, b)) <
        1e-12);
}

TEST_CASE("A curved element reproduces linear displacement fields exactly") {
  // Isoparametric completeness: u = G x at the (curved) nodes gives grad u = G at every point.
  const CurvedTetGeometry g = curved_tet_geometry(curved_nodes());
  Eigen::Matrix3d G;
  G << 1e-3, 2e-3, -5e-4,  //
      -1e-3, 4e-4, 3e-3,   //
      7e-4, -2e-3, 1.5e-3;
  Eigen::Matrix<double, 30, 1> u;
  for (int a = 0; a < 10; ++a) u.segment<3>(3 * a) = G * g.nodes.row(a).transpose();
  Eigen::Matrix<double, 6, 1> exact;
  exact << G(0, 0), G(1, 1), G(2, 2), G(0, 1) + G(1, 0), G(0, 2) + G(2, 0), G(1, 2) + G(2, 1);
  const auto& rule = tetrahedron_quadrature(5);
  for (int q = 0; q < rule.size(); ++q) {
    const Eigen::Matrix<double, 6, 1> eps = strain_displacement<P2P1>(g, rule.points[q]) * u;
    CHECK((eps - exact).norm() < 1e-14);
  }
  // ... so B_e u = int N_sigma' eps dV = (stress mass row sums) x eps.
  const auto be = element_coupling<P2P1>(g);
  const auto ms = element_stress_mass<P2P1>(g);
  const Eigen::Matrix<double, 24, 1> bu = be * u;
  for (int s = 0; s < 4; ++s)
    CHECK((bu.segment<6>(6 * s) - ms.row(s).sum() * exact).norm() < 1e-13 * exact.norm());
}

TEST_CASE("The curved faces of a curved element close its volume") {
  // Divergence theorem on the curved element: sum over its faces of (1/3) int x.n dS = volume,
  // and int n dS = 0. The traction t = (x.n / 3, 0, 0) summed over a face's nodes is
  // (int x.n dS / 3, 0, 0) (the face shape functions sum to 1); x.n |x_s x x_t| is a polynomial
  // of degree 4, integrated exactly. The volume is int det J (degree 3, exact): the two computations
  // share nothing but the node coordinates.
  const CurvedTetGeometry g = curved_tet_geometry(curved_nodes());
  double flux = 0;
  Eigen::Vector3d vector_area = Eigen::Vector3d::Zero();
  for (int f = 0; f < 4; ++f) {
    const auto local = tet_face_nodes<P2P1>(f);
    Eigen::Matrix<double, 6, 3> face;
    for (int i = 0; i < 6; ++i) face.row(i) = g.nodes.row(local[i]);
    const auto fx = curved_face_traction_load<P2P1>(
        face,
        [](const Eigen::Vector3d& x, const Eigen::Vector3d& n) {
          return Eigen::Vector3d(x.dot(n) / 3, 0, 0);
        },
        4);
    const auto fn = curved_face_traction_load<P2P1>(
        face, [](const Eigen::Vector3d&, const Eigen::Vector3d& n) { return n; }, 4);
    for (int i = 0; i < 6; ++i) {
      flux += fx[3 * i];
      vector_area += fn.segment<3>(3 * i);
    }
  }
  const TetGeometry chord = tet_geometry(skewed_vertices());
  MESSAGE("curved volume " << g.volume << ", chord volume " << chord.volume);
  CHECK(std::abs(g.volume - chord.volume) > 0.01 * chord.volume);  // the element is curved
  CHECK(flux == doctest::Approx(g.volume).epsilon(1e-12));
  CHECK(vector_area.norm() < 1e-13);
}

TEST_CASE("A curved element that folds over itself is refused with its element named") {
  Tet10Nodes x = curved_nodes();
  // Mid-edge node of edge 0-1 moved beyond vertex 1: det J changes sign near that vertex.
  x.row(4) = x.row(1) + 0.6 * (x.row(1) - x.row(0));
  CHECK_THROWS_WITH_AS(curved_tet_geometry(x, 42), doctest::Contains("tetrahedron 42 (curved"), Error);
  Tet10Nodes nan = curved_nodes();
  nan(7, 2) = std::nan("");
  CHECK_THROWS_WITH_AS(curved_tet_geometry(nan, 3), doctest::Contains("non-finite"), Error);
}
