// Tests of the PFEM layer: the transfer of a body's fields from an old mesh to a new one.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <random>
#include <tuple>

#include "coneflow/fem/element_order.hpp"
#include "coneflow/fem/fe_space.hpp"
#include "coneflow/mesh/box.hpp"
#include "coneflow/pfem/alpha_shape.hpp"
#include "coneflow/pfem/element_stress_at.hpp"
#include "coneflow/pfem/field_mapping.hpp"
#include "support/distorted_box.hpp"
#include "support/thread_counts.hpp"

using namespace coneflow;

namespace field_mapping_test {

const Eigen::Vector3d kLo(-1, 0, 2), kHi(2, 1, 4.5);

// A different linear field per stress component: sigma_k(x) = a_k + g_k . x [Pa].
Eigen::Matrix<double, 6, 1> linear_stress(const Eigen::Vector3d& x) {
  Eigen::Matrix<double, 6, 3> g;
  g << 1.0, -2.0, 0.5,  //
      0.3, 0.7, -1.1,   //
      -2.5, 0.2, 0.9,   //
      0.0, 1.3, -0.4,   //
      0.8, -0.6, 0.0,   //
      -0.2, 0.1, 2.2;
  Eigen::Matrix<double, 6, 1> a;
  a << -10, -12, -15, 1, -2, 3;
  return a + g * x;
}

// A quadratic velocity with every kind of term in some component [m/s].
Eigen::Vector3d quadratic_velocity(const Eigen::Vector3d& x) {
  return {1.0 + x[0] * x[1] - 2.0 * x[2] * x[2] + 0.5 * x[0],
          x[0] * x[0] - x[1] * x[2] + 3.0 * x[2] - 0.25,
          0.7 * x[1] * x[1] + x[0] * x[2] - x[1]};
}

Eigen::Vector3d linear_velocity(const Eigen::Vector3d& x) {
  return {0.5 - x[0] + 2.0 * x[1], 1.5 * x[2] - 0.3 * x[0], 0.2 + x[0] + x[1] + x[2]};
}

// Fields of `space` sampled from the analytic ones: nodal fields at the nodes (P2 mid-edge
// nodes of make_fe_space sit at the chord midpoints), element fields at the stress nodes.
template <class Order, class Velocity>
BodyFields<Order> sampled_fields(const FeSpace<Order>& space, Velocity&& velocity) {
  BodyFields<Order> f;
  f.state.velocity.resize(space.num_dofs());
  f.displacement.resize(space.num_dofs());
  for (Index a = 0; a < space.num_nodes(); ++a) {
    const Eigen::Vector3d x = space.nodes.row(a).transpose();
    f.state.velocity.template segment<3>(3 * a) = velocity(x);
    f.displacement.template segment<3>(3 * a) = 0.1 * velocity(x).reverse();
  }
  for (Index e = 0; e < space.num_elements(); ++e) {
    const TetVertices xv = space.element_vertices(e);
    Eigen::Matrix<double, Order::stress_dofs, 1> s, p;
    Eigen::Matrix<double, Order::stress_nodes, 1> q;
    for (int v = 0; v < Order::stress_nodes; ++v) {
      const Eigen::Vector3d x = Order::stress_nodes == 4
                                    ? Eigen::Vector3d(xv.row(v).transpose())
                                    : Eigen::Vector3d(0.25 * xv.colwise().sum().transpose());
      s.template segment<6>(6 * v) = linear_stress(x);
      p.template segment<6>(6 * v) = 1e-3 * linear_stress(x);
      q[v] = 3.0 + x[0] - 0.5 * x[1] + 0.25 * x[2];  // > 0 on the boxes used
    }
    f.state.stress.push_back(s);
    f.plastic_strain.push_back(p);
    f.equivalent_plastic_strain.push_back(q);
  }
  return f;
}

// Random fields (discontinuous stress: independent values per element and node).
template <class Order>
BodyFields<Order> random_fields(const FeSpace<Order>& space, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  BodyFields<Order> f;
  f.state.velocity = Vector::NullaryExpr(space.num_dofs(), [&] { return u(rng); });
  f.displacement = Vector::NullaryExpr(space.num_dofs(), [&] { return u(rng); });
  for (Index e = 0; e < space.num_elements(); ++e) {
    f.state.stress.push_back(Eigen::Matrix<double, Order::stress_dofs, 1>::NullaryExpr([&] { return 1e5 * u(rng); }));
    f.plastic_strain.push_back(Eigen::Matrix<double, Order::stress_dofs, 1>::NullaryExpr([&] { return u(rng); }));
    f.equivalent_plastic_strain.push_back(
        Eigen::Matrix<double, Order::stress_nodes, 1>::NullaryExpr([&] { return 1 + u(rng); }));
  }
  return f;
}

// The mesh with its elements in reverse order and each one's vertices turned cyclically
// (0, 1, 2, 3) -> (0, 2, 3, 1): an even permutation, so orientation is kept.
TetraMesh renumbered(const TetraMesh& mesh) {
  TetraMesh out;
  out.vertices = mesh.vertices;
  for (auto it = mesh.tetrahedra.rbegin(); it != mesh.tetrahedra.rend(); ++it)
    out.tetrahedra.push_back({{(*it)[0], (*it)[2], (*it)[3], (*it)[1]}});
  return out;
}

using Key = std::tuple<double, double, double>;
Key key_of(const Eigen::Vector3d& x) { return {x[0], x[1], x[2]}; }

template <class Order>
void check_linear_fields_reproduced() {
  const FeSpace<Order> from = make_fe_space<Order>(test::distorted_box(kLo, kHi, 6, 4, 5));
  const FeSpace<Order> to = make_fe_space<Order>(test::distorted_box(kLo, kHi, 4, 5, 3));
  constexpr bool p2 = Order::displacement_degree == 2;
  auto velocity = [](const Eigen::Vector3d& x) {
    return p2 ? quadratic_velocity(x) : linear_velocity(x);
  };
  const BodyFields<Order> old_fields = sampled_fields(from, velocity);
  MappingReport report;
  const BodyFields<Order> mapped = map_fields(from, old_fields, to, 1800.0, &report);
  // The sampled fields are in both spaces: mapping them is exact but for rounding. Values are
  // O(10) on O(1) coordinates, barycentric coordinates carry ~1e-15 from elements whose
  // distortion is bounded (0.4 cell): 1e-12 relative leaves three orders of margin, and
  // evaluating at the inside point instead of the vertex (an error of 1e-6 h |grad|) fails it.
  const BodyFields<Order> exact = sampled_fields(to, velocity);
  REQUIRE(mapped.state.velocity.size() == to.num_dofs());
  for (Index d = 0; d < to.num_dofs(); ++d) {
    REQUIRE(mapped.state.velocity[d] ==
            doctest::Approx(exact.state.velocity[d]).epsilon(1e-12).scale(10));
    REQUIRE(mapped.displacement[d] ==
            doctest::Approx(exact.displacement[d]).epsilon(1e-12).scale(1));
  }
  REQUIRE(mapped.state.stress.size() == static_cast<std::size_t>(to.num_elements()));
  for (std::size_t e = 0; e < mapped.state.stress.size(); ++e) {
    if (Order::stress_nodes == 4) {  // a linear field is in P1: every stress node exact
      REQUIRE((mapped.state.stress[e] - exact.state.stress[e]).cwiseAbs().maxCoeff() <= 1e-12 * 20);
      REQUIRE((mapped.plastic_strain[e] - exact.plastic_strain[e]).cwiseAbs().maxCoeff() <= 1e-12 * 0.02);
      REQUIRE((mapped.equivalent_plastic_strain[e] - exact.equivalent_plastic_strain[e])
                  .cwiseAbs()
                  .maxCoeff() <= 1e-12 * 10);
    } else {
      // P0 holds one value per element: the value of the old element that holds the new
      // centroid (any of them if it is on a shared face), found here by trying every one.
      const Eigen::Vector3d c = 0.25 * to.element_vertices(static_cast<Index>(e)).colwise().sum().transpose();
      bool from_a_holder = false;
      for (Index t = 0; t < from.num_elements() && !from_a_holder; ++t) {
        const TetGeometry g = tet_geometry(from.element_vertices(t));
        const Eigen::Vector3d l = g.inverse_jacobian * (c - g.vertices.row(0).transpose());
        const bool holds = std::min({1 - l.sum(), l[0], l[1], l[2]}) >= -1e-12;
        from_a_holder = holds && mapped.state.stress[e] == old_fields.state.stress[static_cast<std::size_t>(t)];
      }
      REQUIRE(from_a_holder);
    }
  }
  CHECK(report.nodes_outside == 0);
  CHECK(report.max_outside_distance == 0);
}

}  // namespace field_mapping_test

using namespace field_mapping_test;

TEST_CASE("map_fields reproduces fields that both meshes can hold (P2P1: linear stress, quadratic velocity)") {
  check_linear_fields_reproduced<P2P1>();
}

TEST_CASE("map_fields reproduces fields that both meshes can hold (P1P0: linear velocity; stress from one old element)") {
  check_linear_fields_reproduced<P1P0>();
}

TEST_CASE("map_fields onto the same mesh returns the fields bit for bit, also a discontinuous stress") {
  const TetraMesh mesh = test::distorted_box(kLo, kHi, 4, 3, 3);
  auto check = [&](auto order_tag) {
    using Order = decltype(order_tag);
    const FeSpace<Order> space = make_fe_space<Order>(mesh);
    const BodyFields<Order> f = random_fields(space, 7);
    // Same space: every value is the old one, not a rounded interpolation of it.
    const BodyFields<Order> same = map_fields(space, f, space, 1.0);
    CHECK(same.state.velocity == f.state.velocity);
    CHECK(same.displacement == f.displacement);
    for (std::size_t e = 0; e < f.state.stress.size(); ++e) {
      REQUIRE(same.state.stress[e] == f.state.stress[e]);
      REQUIRE(same.plastic_strain[e] == f.plastic_strain[e]);
      REQUIRE(same.equivalent_plastic_strain[e] == f.equivalent_plastic_strain[e]);
    }
    // The same elements, renumbered and with their vertices in another order: each new element
    // finds its old self through the inside point, each value is the old one at the same place.
    const FeSpace<Order> other = make_fe_space<Order>(renumbered(mesh));
    const BodyFields<Order> moved = map_fields(space, f, other, 1.0);
    std::map<Key, Index> old_node;
    for (Index a = 0; a < space.num_nodes(); ++a) old_node[key_of(space.nodes.row(a).transpose())] = a;
    for (Index a = 0; a < other.num_nodes(); ++a) {
      const Index b = old_node.at(key_of(other.nodes.row(a).transpose()));
      REQUIRE(moved.state.velocity.template segment<3>(3 * a) == f.state.velocity.template segment<3>(3 * b));
      REQUIRE(moved.displacement.template segment<3>(3 * a) == f.displacement.template segment<3>(3 * b));
    }
    const Index ne = space.num_elements();
    for (Index e = 0; e < ne; ++e) {
      const std::size_t old_e = static_cast<std::size_t>(ne - 1 - e), new_e = static_cast<std::size_t>(e);
      constexpr int kFrom[4] = {0, 2, 3, 1};  // new vertex i is old vertex kFrom[i]
      for (int i = 0; i < Order::stress_nodes; ++i) {
        const int j = Order::stress_nodes == 4 ? kFrom[i] : 0;
        REQUIRE(moved.state.stress[new_e].template segment<6>(6 * i) ==
                f.state.stress[old_e].template segment<6>(6 * j));
        REQUIRE(moved.plastic_strain[new_e].template segment<6>(6 * i) ==
                f.plastic_strain[old_e].template segment<6>(6 * j));
        REQUIRE(moved.equivalent_plastic_strain[new_e][i] == f.equivalent_plastic_strain[old_e][j]);
      }
    }
  };
  check(P2P1{});
  check(P1P0{});
}

TEST_CASE("map_fields onto a new mesh of the same particles: each new vertex value is one of the old ones there") {
  // The PFEM's case: the new mesh is built on the particles the old one moved, here the
  // Delaunay tetrahedralisation of the distorted box's vertices (alpha large: nothing removed;
  // vertices in input order), which joins them differently. A stress node of the new mesh then
  // takes, bit for bit, the value one old element has at that particle: nothing is averaged.
  const TetraMesh old_mesh = test::distorted_box(kLo, kHi, 4, 3, 3);
  AlphaShapeSettings settings;
  settings.alpha = 1e6;
  const TetraMesh new_mesh = alpha_shape(old_mesh.vertices, settings).mesh;
  const FeSpace<P2P1> from = make_fe_space<P2P1>(old_mesh), to = make_fe_space<P2P1>(new_mesh);
  // The meshes must differ for the test to mean anything: count new elements not in the old.
  std::map<std::array<Index, 4>, Index> old_elements;
  for (Index t = 0; t < from.num_elements(); ++t) {
    std::array<Index, 4> key{};
    for (int i = 0; i < 4; ++i) key[static_cast<std::size_t>(i)] = from.elements[static_cast<std::size_t>(t)][i];
    std::sort(key.begin(), key.end());
    old_elements[key] = t;
  }
  Index changed = 0;
  for (const auto& nodes : to.elements) {
    std::array<Index, 4> key{{nodes[0], nodes[1], nodes[2], nodes[3]}};
    std::sort(key.begin(), key.end());
    changed += old_elements.count(key) == 0 ? 1 : 0;
  }
  CHECK(changed > to.num_elements() / 4);
  const BodyFields<P2P1> f = random_fields(from, 11);
  MappingReport r;
  const BodyFields<P2P1> m = map_fields(from, f, to, 1.0, &r);
  CHECK(r.nodes_outside == 0);
  for (Index e = 0; e < to.num_elements(); ++e)
    for (int v = 0; v < 4; ++v) {
      const Index particle = to.elements[static_cast<std::size_t>(e)][v];
      const auto mapped = m.state.stress[static_cast<std::size_t>(e)].segment<6>(6 * v);
      bool found = false;
      for (Index t = 0; t < from.num_elements() && !found; ++t)
        for (int i = 0; i < 4; ++i)
          if (from.elements[static_cast<std::size_t>(t)][i] == particle &&
              f.state.stress[static_cast<std::size_t>(t)].segment<6>(6 * i) == mapped)
            found = true;
      REQUIRE(found);
    }
  for (Index a = 0; a < to.num_vertices(); ++a)
    REQUIRE(m.state.velocity.segment<3>(3 * a) == f.state.velocity.segment<3>(3 * a));
}

TEST_CASE("map_fields keeps the equivalent plastic strain >= 0 where rounding would dip below") {
  // A field that is 0 but at some element nodes: at a new vertex on an old face (every new
  // boundary vertex is on the old boundary) the face's opposite barycentric coordinate comes
  // out ~ -1e-17, and without the floor the value ~ -1e-16 (a new vertex within ~1e-6 h of an
  // old face, seen from the element beyond it, would give ~ -1e-7).
  const FeSpace<P2P1> from = make_fe_space<P2P1>(test::distorted_box(kLo, kHi, 6, 4, 5));
  const FeSpace<P2P1> to = make_fe_space<P2P1>(test::distorted_box(kLo, kHi, 4, 5, 3));
  BodyFields<P2P1> f = random_fields(from, 5);
  for (auto& q : f.equivalent_plastic_strain)
    for (int v = 0; v < 4; ++v) q[v] = q[v] > 1.5 ? q[v] : 0.0;  // a quarter of the nodes
  const BodyFields<P2P1> m = map_fields(from, f, to, 1.0);
  double smallest = 1;
  for (const auto& q : m.equivalent_plastic_strain) smallest = std::min(smallest, q.minCoeff());
  CHECK(smallest == 0);
}

TEST_CASE("map_fields' report: mass follows the volume, momentum is kept for a field both meshes hold") {
  const double rho = 1800;
  const Eigen::Vector3d lo(0, 0, 0), hi(1, 1, 1);
  const FeSpace<P2P1> from = make_fe_space<P2P1>(test::distorted_box(lo, hi, 4, 3, 5));
  const FeSpace<P2P1> to = make_fe_space<P2P1>(test::distorted_box(lo, hi, 3, 5, 4));
  SUBCASE("uniform velocity") {
    const Eigen::Vector3d v(1.5, -2.0, 0.5);
    BodyFields<P2P1> f = sampled_fields(from, [&](const Eigen::Vector3d&) { return v; });
    MappingReport r;
    map_fields(from, f, to, rho, &r);
    // Volumes are sums of ~500 element volumes of a unit box: rounding ~1e-15.
    CHECK(r.mass_before == doctest::Approx(rho).epsilon(1e-12));
    CHECK(r.mass_after == doctest::Approx(rho).epsilon(1e-12));
    CHECK((r.momentum_before - rho * v).norm() <= 1e-12 * rho * v.norm());
    CHECK((r.momentum_after - r.momentum_before).norm() <= 1e-12 * rho * v.norm());
    CHECK(r.seconds > 0);
  }
  SUBCASE("quadratic velocity: P2 integral exact, and kept") {
    BodyFields<P2P1> f = sampled_fields(from, quadratic_velocity);
    MappingReport r;
    map_fields(from, f, to, rho, &r);
    // The box integral of quadratic_velocity over [0,1]^3 (means: x = 1/2, x^2 = 1/3, xy = 1/4).
    const Eigen::Vector3d mean(1.0 + 0.25 - 2.0 / 3.0 + 0.25, 1.0 / 3.0 - 0.25 + 1.5 - 0.25,
                               0.7 / 3.0 + 0.25 - 0.5);
    CHECK((r.momentum_before - rho * mean).norm() <= 1e-12 * rho);
    CHECK((r.momentum_after - rho * mean).norm() <= 1e-12 * rho);
  }
  SUBCASE("a new mesh with more volume: mass by the volume ratio, uniform momentum with it") {
    const FeSpace<P2P1> longer =
        make_fe_space<P2P1>(box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1.25, 1, 1), 5, 4, 4));
    const Eigen::Vector3d v(0.3, 0.0, -1.0);
    BodyFields<P2P1> f = sampled_fields(from, [&](const Eigen::Vector3d&) { return v; });
    MappingReport r;
    map_fields(from, f, longer, rho, &r);
    CHECK(r.mass_after / r.mass_before == doctest::Approx(1.25).epsilon(1e-12));
    CHECK((r.momentum_after - 1.25 * rho * v).norm() <= 1e-12 * rho);
  }
}

TEST_CASE("map_fields onto a mesh that sticks out: nodes outside, their distance, the closest point's values") {
  // Old [0,1]^3, new [0,1.25] x [0,1]^2 (cells of 0.25 on both, so x = 1 is a plane of both).
  const FeSpace<P2P1> from =
      make_fe_space<P2P1>(box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1), 4, 4, 4));
  const FeSpace<P2P1> to =
      make_fe_space<P2P1>(box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1.25, 1, 1), 5, 4, 4));
  const BodyFields<P2P1> f = sampled_fields(from, quadratic_velocity);
  MappingReport r;
  const BodyFields<P2P1> m = map_fields(from, f, to, 1.0, &r);
  Index beyond = 0;
  for (Index a = 0; a < to.num_nodes(); ++a) {
    const Eigen::Vector3d x = to.nodes.row(a).transpose();
    if (x[0] > 1) ++beyond;
    // Beyond the face x = 1 the closest point of the old mesh is the projection onto it.
    const Eigen::Vector3d closest(std::min(x[0], 1.0), x[1], x[2]);
    REQUIRE((m.state.velocity.segment<3>(3 * a) - quadratic_velocity(closest)).norm() <= 1e-12 * 10);
  }
  // 25 vertices on x = 1.25; 56 mid-edge nodes on that face (4 x 5 + 5 x 4 grid edges, 16
  // diagonals); 81 at x = 1.125 on the edges from x = 1 to 1.25 (a Kuhn cell's edges step by
  // (1, dj, dk), dj, dk in {0, 1}: 25 + 20 + 20 + 16).
  CHECK(beyond == 25 + 56 + 81);
  CHECK(r.nodes_outside == beyond);
  CHECK(r.max_outside_distance == doctest::Approx(0.25).epsilon(1e-12));
  // A stress node beyond x = 1 (or on it, in an element beyond it) takes the field at the old
  // mesh's point closest to its inside point: the projection of that point onto x = 1.
  for (Index e = 0; e < to.num_elements(); ++e) {
    const TetVertices xv = to.element_vertices(e);
    const Eigen::RowVector3d c = 0.25 * xv.colwise().sum();
    for (int v = 0; v < 4; ++v) {
      const Eigen::Vector3d p = (xv.row(v) + 1e-6 * (c - xv.row(v))).transpose();
      const Eigen::Vector3d at = p[0] > 1 ? Eigen::Vector3d(1, p[1], p[2]) : Eigen::Vector3d(xv.row(v).transpose());
      REQUIRE((m.state.stress[static_cast<std::size_t>(e)].segment<6>(6 * v) - linear_stress(at))
                  .cwiseAbs()
                  .maxCoeff() <= 1e-12 * 20);
    }
  }
}

TEST_CASE("map_fields on one, two or three threads gives the same fields and sums") {
  const FeSpace<P2P1> from = make_fe_space<P2P1>(test::distorted_box(kLo, kHi, 5, 4, 4));
  const FeSpace<P2P1> to = make_fe_space<P2P1>(test::distorted_box(kLo, kHi, 4, 4, 5));
  const BodyFields<P2P1> f = random_fields(from, 3);
  BodyFields<P2P1> serial;
  MappingReport serial_report;
  test::for_each_thread_count({1, 2, 3}, [&](int threads) {
    MappingReport r;
    const BodyFields<P2P1> m = map_fields(from, f, to, 1.0, &r);
    if (threads == 1) {
      serial = m;
      serial_report = r;
      return;
    }
    CHECK(m.state.velocity == serial.state.velocity);
    CHECK(m.displacement == serial.displacement);
    for (std::size_t e = 0; e < m.state.stress.size(); ++e) {
      REQUIRE(m.state.stress[e] == serial.state.stress[e]);
      REQUIRE(m.plastic_strain[e] == serial.plastic_strain[e]);
      REQUIRE(m.equivalent_plastic_strain[e] == serial.equivalent_plastic_strain[e]);
    }
    // The report's sums run in element order whatever the thread count.
    CHECK(r.mass_after == serial_report.mass_after);
    CHECK(r.momentum_after == serial_report.momentum_after);
    CHECK(r.momentum_before == serial_report.momentum_before);
  });
}

TEST_CASE("element_stress_at evaluates an element's linear stress anywhere, exactly") {
  const FeSpace<P2P1> space = make_fe_space<P2P1>(test::distorted_box(kLo, kHi, 3, 3, 3));
  const BodyFields<P2P1> f = sampled_fields(space, quadratic_velocity);
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> u(-0.5, 1.5);
  for (Index e = 0; e < space.num_elements(); e += 7) {
    const TetVertices xv = space.element_vertices(e);
    // Points in and around the element (barycentric coordinates in [-0.5, 1.5]).
    const Eigen::Vector4d w(u(rng), u(rng), u(rng), u(rng));
    const Eigen::Vector3d x = (w.transpose() * xv).transpose() / w.sum();
    CHECK((element_stress_at(space, f.state.stress, e, x) - linear_stress(x)).cwiseAbs().maxCoeff() <=
          1e-11 * 20);
    CHECK(element_stress_at(space, f.state.stress, e, xv.row(2).transpose()) ==
          f.state.stress[static_cast<std::size_t>(e)].segment<6>(12));
  }
  CHECK_THROWS_WITH_AS(element_stress_at(space, f.state.stress, space.num_elements(), Eigen::Vector3d::Zero()),
                       doctest::Contains("element_stress_at element"), Error);
}

TEST_CASE("map_fields: invalid fields are named") {
  const FeSpace<P2P1> space = make_fe_space<P2P1>(box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1), 2, 1, 1));
  const BodyFields<P2P1> good = random_fields(space, 1);
  CHECK_NOTHROW(good.validate_for(space));
  auto fails = [&](auto&& spoil, const char* message) {
    BodyFields<P2P1> f = good;
    spoil(f);
    CHECK_THROWS_WITH_AS(map_fields(space, f, space, 1.0), doctest::Contains(message), Error);
  };
  const double nan = std::numeric_limits<double>::quiet_NaN();
  fails([](auto& f) { f.state.stress.pop_back(); }, "BodyFields.state.stress has 11 elements: the space has 12");
  fails([&](auto& f) { f.state.stress[4][7] = nan; }, "BodyFields.state.stress of element 4");
  fails([](auto& f) { f.state.velocity.resize(5); }, "BodyFields.state.velocity has 5 entries");
  fails([](auto& f) { f.state.velocity[8] = std::numeric_limits<double>::infinity(); },
        "BodyFields.state.velocity[8] = inf");
  fails([](auto& f) { f.displacement.resize(0); }, "BodyFields.displacement has 0 entries");
  fails([&](auto& f) { f.displacement[2] = nan; }, "BodyFields.displacement[2]");
  fails([](auto& f) { f.plastic_strain.pop_back(); }, "BodyFields.plastic_strain has 11 elements");
  fails([&](auto& f) { f.plastic_strain[0][0] = nan; }, "BodyFields.plastic_strain of element 0");
  fails([](auto& f) { f.equivalent_plastic_strain.resize(3); }, "BodyFields.equivalent_plastic_strain has 3");
  fails([](auto& f) { f.equivalent_plastic_strain[5][1] = -1e-3; },
        "BodyFields.equivalent_plastic_strain of element 5");
  CHECK_THROWS_WITH_AS(map_fields(space, good, space, -1.0), doctest::Contains("map_fields density = -1"), Error);
  CHECK_THROWS_WITH_AS(map_fields(space, good, space, nan), doctest::Contains("map_fields density"), Error);
  // Empty plastic fields are allowed, and stay empty.
  BodyFields<P2P1> bare = good;
  bare.plastic_strain.clear();
  bare.equivalent_plastic_strain.clear();
  const BodyFields<P2P1> mapped = map_fields(space, bare, space, 1.0);
  CHECK(mapped.plastic_strain.empty());
  CHECK(mapped.equivalent_plastic_strain.empty());
  // Inverted elements, old (the locator's check) or new (the report's pass over them).
  FeSpace<P2P1> inverted = space;
  std::swap(inverted.elements[3][0], inverted.elements[3][1]);
  CHECK_THROWS_WITH_AS(map_fields(space, good, inverted, 1.0), doctest::Contains("tetrahedron 3 is inverted"), Error);
  CHECK_THROWS_WITH_AS(map_fields(inverted, good, space, 1.0), doctest::Contains("tetrahedron 3 is inverted"), Error);
  // No old elements to map from.
  FeSpace<P2P1> none;
  const BodyFields<P2P1> nothing;
  CHECK_THROWS_WITH_AS(map_fields(none, nothing, space, 1.0), doctest::Contains("the old space has no elements"), Error);
}
