// Tests of the PFEM layer: point location in a mesh, and the fields it lets the PFEM map.
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <random>

#include "coneflow/fem/reference_tetrahedron.hpp"
#include "coneflow/mesh/box.hpp"
#include "coneflow/mesh/p2_numbering.hpp"
#include "coneflow/pfem/point_location.hpp"
#include "support/distorted_box.hpp"

using namespace coneflow;

namespace {

TetraMesh distorted_box() {
  return test::distorted_box(Eigen::Vector3d(-1, 0, 2), Eigen::Vector3d(2, 1, 4.5), 6, 4, 5);
}

// The element holding p most deeply, by trying every element (the locator's rule).
Index brute_force_holder(const TetraMesh& mesh, const Eigen::Vector3d& p) {
  Index best = -1;
  double depth = -1e300;
  for (Index t = 0; t < mesh.num_tetrahedra(); ++t) {
    const auto x = mesh.tet_vertices(t);
    Eigen::Matrix3d jac;
    for (int i = 0; i < 3; ++i) jac.col(i) = (x.row(i + 1) - x.row(0)).transpose();
    const Eigen::Vector3d l = jac.inverse() * (p - x.row(0).transpose());
    const double d = std::min({1 - l.sum(), l[0], l[1], l[2]});
    if (d >= -1e-12 && d > depth) {
      depth = d;
      best = t;
    }
  }
  return best;
}

Eigen::Vector3d point_of(const TetraMesh& mesh, const Location& loc) {
  const auto x = mesh.tet_vertices(loc.tetrahedron);
  Eigen::Vector3d q = Eigen::Vector3d::Zero();
  for (int i = 0; i < 4; ++i) q += loc.barycentric[static_cast<std::size_t>(i)] * x.row(i).transpose();
  return q;
}

}  // namespace

TEST_CASE("PointLocator finds the element that holds a point, as a search of every element does") {
  std::mt19937 rng(11);
  const TetraMesh mesh = distorted_box();
  const PointLocator locator(mesh);
  std::uniform_real_distribution<double> ux(-1, 2), uy(0, 1), uz(2, 4.5);
  Eigen::Matrix<double, Eigen::Dynamic, 3> points(400, 3);
  for (Index i = 0; i < points.rows(); ++i) points.row(i) << ux(rng), uy(rng), uz(rng);
  const std::vector<Location> found = locator.locate_all(points);
  for (Index i = 0; i < points.rows(); ++i) {
    const Location& loc = found[static_cast<std::size_t>(i)];
    const Eigen::Vector3d p = points.row(i).transpose();
    REQUIRE(loc.tetrahedron == brute_force_holder(mesh, p));
    CHECK(loc.distance == 0);
    CHECK((point_of(mesh, loc) - p).norm() <= 1e-12);
    for (double l : loc.barycentric) CHECK(l >= -1e-12);
  }
  // A mesh vertex belongs to many elements: one of them, the same every time.
  const Eigen::Vector3d vertex = mesh.vertices.row(40).transpose();
  const Location a = locator.locate(vertex), b = PointLocator(mesh).locate(vertex);
  CHECK(a.tetrahedron == b.tetrahedron);
  CHECK(a.tetrahedron == brute_force_holder(mesh, vertex));
  CHECK((point_of(mesh, a) - vertex).norm() <= 1e-12);
}

TEST_CASE("fields interpolated at located points: linear by P1, quadratic by P2, exactly") {
  std::mt19937 rng(5);
  const TetraMesh mesh = distorted_box();
  const PointLocator locator(mesh);
  const P2Numbering p2 = p2_numbering(mesh);
  auto linear = [](const Eigen::Vector3d& x) { return 0.3 - 1.5 * x[0] + 2.0 * x[1] + 0.7 * x[2]; };
  auto quadratic = [](const Eigen::Vector3d& x) {
    return 1.0 + x[0] * x[1] - 2.0 * x[2] * x[2] + 0.5 * x[0] * x[2] + x[1];
  };
  // Nodal values: vertices, then edge midpoints (straight edges).
  std::vector<double> vertex_lin(static_cast<std::size_t>(mesh.num_vertices()));
  std::vector<double> node_quad(static_cast<std::size_t>(p2.num_nodes()));
  for (Index v = 0; v < mesh.num_vertices(); ++v) {
    vertex_lin[static_cast<std::size_t>(v)] = linear(mesh.vertices.row(v).transpose());
    node_quad[static_cast<std::size_t>(v)] = quadratic(mesh.vertices.row(v).transpose());
  }
  for (Index e = 0; e < static_cast<Index>(p2.edges.size()); ++e) {
    const auto& edge = p2.edges[static_cast<std::size_t>(e)];
    const Eigen::Vector3d mid = 0.5 * (mesh.vertices.row(edge[0]) + mesh.vertices.row(edge[1])).transpose();
    node_quad[static_cast<std::size_t>(mesh.num_vertices() + e)] = quadratic(mid);
  }
  std::uniform_real_distribution<double> ux(-1, 2), uy(0, 1), uz(2, 4.5);
  for (int n = 0; n < 200; ++n) {
    const Eigen::Vector3d p(ux(rng), uy(rng), uz(rng));
    const Location loc = locator.locate(p);
    const auto& tet = mesh.tetrahedra[static_cast<std::size_t>(loc.tetrahedron)];
    double lin = 0;
    for (int i = 0; i < 4; ++i) lin += loc.barycentric[static_cast<std::size_t>(i)] * vertex_lin[static_cast<std::size_t>(tet[i])];
    CHECK(lin == doctest::Approx(linear(p)).epsilon(1e-12));
    const auto shape = LagrangeTetrahedron<2>::values(loc.reference());
    double quad = 0;
    for (int a = 0; a < 10; ++a)
      quad += shape[a] * node_quad[static_cast<std::size_t>(p2.element_nodes[static_cast<std::size_t>(loc.tetrahedron)][a])];
    CHECK(quad == doctest::Approx(quadratic(p)).epsilon(1e-12));
  }
}

TEST_CASE("PointLocator takes a point outside the mesh to the mesh's closest point") {
  const TetraMesh mesh = box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1), 4, 4, 4);
  const PointLocator locator(mesh);
  struct Case {
    Eigen::Vector3d p, closest;
  };
  const Case cases[] = {
      {{1.3, 0.45, 0.61}, {1.0, 0.45, 0.61}},    // beyond a face
      {{1.2, 1.1, -0.2}, {1.0, 1.0, 0.0}},       // beyond a corner
      {{0.5, -0.25, 1.5}, {0.5, 0.0, 1.0}},      // beyond an edge
      {{-7.0, 0.3, 0.2}, {0.0, 0.3, 0.2}},       // far out: many rings of buckets
  };
  for (const Case& c : cases) {
    const Location loc = locator.locate(c.p);
    CHECK(loc.distance == doctest::Approx((c.p - c.closest).norm()).epsilon(1e-12));
    CHECK((point_of(mesh, loc) - c.closest).norm() <= 1e-12);
    for (double l : loc.barycentric) CHECK(l >= 0);
  }
}

TEST_CASE("PointLocator's closest point for points around two separate boxes is the analytic one") {
  // Two boxes meshed into one mesh, points scattered around and between them: the distance to
  // the union of two boxes is min over the boxes of |max(lo - p, 0, p - hi)|. Points between
  // and beside the boxes are where the first ring of buckets with an element does not hold the
  // closest one.
  const Eigen::Vector3d lo_a(0, 0, 0), hi_a(1, 1, 1), lo_b(2.5, 1.5, 0.25), hi_b(3.5, 2.0, 0.75);
  TetraMesh mesh = box_mesh(lo_a, hi_a, 3, 3, 3);
  const TetraMesh b = box_mesh(lo_b, hi_b, 4, 2, 2);
  const Index offset = mesh.num_vertices();
  mesh.vertices.conservativeResize(offset + b.num_vertices(), 3);
  mesh.vertices.bottomRows(b.num_vertices()) = b.vertices;
  for (auto t : b.tetrahedra) {
    for (Index& v : t) v += offset;
    mesh.tetrahedra.push_back(t);
  }
  const PointLocator locator(mesh);
  auto box_distance = [](const Eigen::Vector3d& p, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
    return (lo - p).cwiseMax(p - hi).cwiseMax(0.0).norm();
  };
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> ux(-1.5, 5), uy(-1.5, 3.5), uz(-1.5, 2.5);
  int outside = 0;
  for (int n = 0; n < 2000; ++n) {
    const Eigen::Vector3d p(ux(rng), uy(rng), uz(rng));
    const double exact = std::min(box_distance(p, lo_a, hi_a), box_distance(p, lo_b, hi_b));
    const Location loc = locator.locate(p);
    if (exact > 0) ++outside;
    REQUIRE(std::abs(loc.distance - exact) <= 1e-12 * (1 + exact));
    CHECK(std::abs((point_of(mesh, loc) - p).norm() - exact) <= 1e-12 * (1 + exact));
  }
  CHECK(outside > 1500);
}

TEST_CASE("PointLocator: errors name the element or the point") {
  TetraMesh mesh = box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1), 1, 1, 1);
  const PointLocator ok(mesh);
  CHECK_THROWS_WITH_AS(ok.locate(Eigen::Vector3d(0, std::nan(""), 0)), doctest::Contains("must be finite"),
                       Error);
  std::swap(mesh.tetrahedra[2][0], mesh.tetrahedra[2][1]);  // inverted
  CHECK_THROWS_WITH_AS(PointLocator{mesh}, doctest::Contains("tetrahedron 2 is inverted"), Error);
  const TetraMesh empty;
  CHECK(PointLocator(empty).locate(Eigen::Vector3d::Zero()).tetrahedron == -1);
}
