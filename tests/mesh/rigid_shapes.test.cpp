// Closest point, outward normal and signed gap of the rigid shapes (mesh/box_shape.hpp,
// mesh/cylinder_shape.hpp, mesh/surface_shape.hpp) against closed forms, and the property
// contact relies on: from any point, moving by (e - gap) along the returned normal ends
// outside the body, at edges and corners too.
#include <doctest/doctest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <random>
#include <vector>

#include <Eigen/Geometry>

#include "coneflow/core/error.hpp"
#include "coneflow/mesh/box_shape.hpp"
#include "coneflow/mesh/cylinder_shape.hpp"
#include "coneflow/mesh/surface_shape.hpp"

using namespace coneflow;

namespace {

// The unit cube [0, 1]^3 as 12 outward triangles.
SurfaceMesh shapes_unit_cube() {
  SurfaceMesh m;
  m.vertices.resize(8, 3);
  for (int i = 0; i < 8; ++i) m.vertices.row(i) << (i & 1), (i >> 1 & 1), (i >> 2 & 1);
  const int f[12][3] = {{0, 2, 1}, {1, 2, 3}, {4, 5, 6}, {5, 7, 6}, {0, 1, 4}, {1, 5, 4},
                        {2, 6, 3}, {3, 6, 7}, {0, 4, 2}, {2, 4, 6}, {1, 3, 5}, {3, 7, 5}};
  m.triangles.resize(12, 3);
  for (int i = 0; i < 12; ++i) m.triangles.row(i) << f[i][0], f[i][1], f[i][2];
  return m;
}

// Exact distance from x to the axis-aligned box [lo, hi], and minus the depth inside.
double shapes_box_gap(const Eigen::Vector3d& x, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  const Eigen::Vector3d out = (lo - x).cwiseMax(x - hi).cwiseMax(0.0);
  if (out.norm() > 0) return out.norm();
  return -(x - lo).cwiseMin(hi - x).minCoeff();
}

// The L-shaped prism: unit cells (0,0), (1,0), (0,1) of a 2 x 2 x 1 grid, its boundary quads
// (faces without a neighbour cell) split into outward triangles on welded integer vertices.
SurfaceMesh shapes_l_prism() {
  const int cells[3][2] = {{0, 0}, {1, 0}, {0, 1}};
  auto present = [&](int i, int j, int k) {
    if (k != 0) return false;
    for (const auto& c : cells) if (c[0] == i && c[1] == j) return true;
    return false;
  };
  std::vector<Eigen::Vector3i> verts;
  auto vid = [&](const Eigen::Vector3i& p) {
    for (std::size_t i = 0; i < verts.size(); ++i) if (verts[i] == p) return static_cast<Index>(i);
    verts.push_back(p);
    return static_cast<Index>(verts.size() - 1);
  };
  std::vector<std::array<Index, 3>> tris;
  for (const auto& c : cells)
    for (int d = 0; d < 3; ++d)
      for (int s : {1, -1}) {
        Eigen::Vector3i cell(c[0], c[1], 0), nb = cell;
        nb[d] += s;
        if (present(nb[0], nb[1], nb[2])) continue;
        const int u = (d + 1) % 3, v = (d + 2) % 3;
        const int uv[4][2] = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
        Index q[4];
        for (int k = 0; k < 4; ++k) {
          Eigen::Vector3i p = cell;
          if (s > 0) p[d] += 1;
          const int kk = s > 0 ? k : 3 - k;  // reversed order: the normal flips
          p[u] += uv[kk][0];
          p[v] += uv[kk][1];
          q[k] = vid(p);
        }
        tris.push_back({q[0], q[1], q[2]});
        tris.push_back({q[0], q[2], q[3]});
      }
  SurfaceMesh m;
  m.vertices.resize(static_cast<Index>(verts.size()), 3);
  for (std::size_t i = 0; i < verts.size(); ++i) m.vertices.row(static_cast<Index>(i)) = verts[i].cast<double>().transpose();
  m.triangles.resize(static_cast<Index>(tris.size()), 3);
  for (std::size_t i = 0; i < tris.size(); ++i)
    for (int k = 0; k < 3; ++k) m.triangles(static_cast<Index>(i), k) = tris[i][k];
  return m;
}

// The exact signed distance of the L-prism: inside, the depth below the nearest of the outer
// box (0, 2)^2 x (0, 1) faces and of the missing quarter [1, 2]^2 (in the xy plane); outside,
// the nearest of the three cell boxes.
double shapes_l_gap(const Eigen::Vector3d& p) {
  const double x = p[0], y = p[1], z = p[2];
  if (x > 0 && x < 2 && y > 0 && y < 2 && z > 0 && z < 1 && !(x >= 1 && y >= 1)) {
    const double d = std::min({x, 2 - x, y, 2 - y, z, 1 - z});
    return -std::min(d, std::hypot(std::max(1 - x, 0.0), std::max(1 - y, 0.0)));
  }
  double g = INFINITY;
  for (const Eigen::Vector3d& lo : {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(0, 1, 0)})
    g = std::min(g, std::max(0.0, shapes_box_gap(p, lo, lo + Eigen::Vector3d::Ones())));
  return g;
}

}  // namespace

TEST_CASE("Rigid shapes: a rotated box against closed forms, faces, edges, corners and inside") {
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  const Eigen::Vector3d c(1, -2, 0.5), h(0.5, 1, 2);
  const BoxShape box(c, h, R);
  auto world = [&](double a, double b, double d) { return Eigen::Vector3d(c + R * Eigen::Vector3d(a, b, d)); };
  // Face: 0.3 beyond +x: gap 0.3, normal R e_x. Edge (+x, +y) at offsets (0.3, 0.4): gap 0.5,
  // normal R (0.6, 0.8, 0). Corner offsets (0.1, 0.2, 0.2): gap 0.3. Inside, 0.1 below the +z
  // face and deeper elsewhere: gap -0.1, normal R e_z. Tolerance: rounding of the rotation.
  struct Case { Eigen::Vector3d local; double gap; Eigen::Vector3d normal; };
  const Case cases[] = {{{0.8, 0, 0}, 0.3, {1, 0, 0}},
                        {{0.8, 1.4, 1}, 0.5, {0.6, 0.8, 0}},
                        {{-0.6, -1.2, 2.2}, 0.3, Eigen::Vector3d(-1, -2, 2) / 3},
                        {{0.1, 0.2, 1.9}, -0.1, {0, 0, 1}},
                        {{-0.45, 0, 0}, -0.05, {-1, 0, 0}}};
  for (const Case& k : cases) {
    const SurfacePoint s = box.closest(world(k.local[0], k.local[1], k.local[2]));
    CHECK(s.gap == doctest::Approx(k.gap).epsilon(1e-12));
    CHECK((s.normal - R * k.normal).norm() <= 1e-12);
    // The nearest point is on the surface and x = point + gap * normal (off a corner's inside).
    CHECK(std::abs(box.closest(s.point).gap) <= 1e-12);
    CHECK((s.point + s.gap * s.normal - world(k.local[0], k.local[1], k.local[2])).norm() <= 1e-12);
  }
  // Infinite extent: a strip infinite in y.
  const BoxShape strip(Eigen::Vector3d::Zero(), Eigen::Vector3d(1, INFINITY, 0.5));
  CHECK(strip.closest(Eigen::Vector3d(0.2, 1e6, 1.5)).gap == doctest::Approx(1.0));
  CHECK(strip.closest(Eigen::Vector3d(0.2, 1e6, 0.4)).gap == doctest::Approx(-0.1));
  CHECK_THROWS_AS(BoxShape(c, Eigen::Vector3d(0.5, 0, 1)), Error);
  CHECK_THROWS_AS(BoxShape(c, Eigen::Vector3d(0.5, NAN, 1)), Error);
  CHECK_THROWS_AS(BoxShape(c, h, Eigen::Matrix3d::Identity() * 2), Error);
  CHECK_THROWS_AS(BoxShape(c, h, -Eigen::Matrix3d::Identity()), Error);  // left-handed
}

TEST_CASE("Rigid shapes: a capped cylinder against closed forms") {
  const Eigen::Vector3d axis = Eigen::Vector3d(0, 1, 1).normalized();
  const Eigen::Vector3d u = Eigen::Vector3d::UnitX();  // orthogonal to the axis
  const Eigen::Vector3d c(0.5, 0, 0);
  const CylinderShape cyl(c, axis, 1.0, 2.0);
  // Mantle: r = 3 at z = 1: gap 2, normal u. Cap: r = 0.5, z = 2.5: gap 0.5, normal axis.
  // Rim: r = 1.3, z = 2.4: gap 0.5 (3-4-5 over 0.1), normal (0.6 u + 0.8 axis). Inside near the
  // mantle (r = 0.9, z = 0): gap -0.1, normal u; near the cap (r = 0, z = -1.95): gap -0.05,
  // normal -axis.
  struct Case { double r, z, gap; Eigen::Vector3d normal; };
  const Case cases[] = {{3, 1, 2, u}, {0.5, 2.5, 0.5, axis}, {1.3, 2.4, 0.5, 0.6 * u + 0.8 * axis},
                        {0.9, 0, -0.1, u}, {0, -1.95, -0.05, -axis}};
  for (const Case& k : cases) {
    const Eigen::Vector3d x = c + k.r * u + k.z * axis;
    const SurfacePoint s = cyl.closest(x);
    CHECK(s.gap == doctest::Approx(k.gap).epsilon(1e-12));
    CHECK((s.normal - k.normal).norm() <= 1e-12);
    CHECK(std::abs(cyl.closest(s.point).gap) <= 1e-12);
  }
  CHECK_THROWS_AS(CylinderShape(c, Eigen::Vector3d(0, 0, 2), 1, 1), Error);
  CHECK_THROWS_AS(CylinderShape(c, axis, 0, 1), Error);
  CHECK_THROWS_AS(CylinderShape(c, axis, 1, -1), Error);
}

TEST_CASE("Rigid shapes: a triangulated cube equals the box, and no point is sent the wrong way") {
  const SurfaceShape cube(shapes_unit_cube(), "cube");
  const BoxShape box(Eigen::Vector3d::Constant(0.5), Eigen::Vector3d::Constant(0.5));
  const Eigen::Vector3d lo = Eigen::Vector3d::Zero(), hi = Eigen::Vector3d::Ones();
  std::mt19937 rng(22);
  // Points in [-0.5, 1.5]^3, half of them snapped onto the planes through faces, edges and
  // corners (the sign's hard cases: a point level with an edge sees two faces at one distance).
  std::uniform_real_distribution<double> coord(-0.5, 1.5);
  std::uniform_int_distribution<int> snap(0, 5);
  double worst_gap = 0, worst_box = 0;
  int wrong_side = 0;
  const double e = 1e-9;
  for (int i = 0; i < 20000; ++i) {
    Eigen::Vector3d x;
    for (int k = 0; k < 3; ++k) {
      const int s = snap(rng);
      x[k] = s == 0 ? 0.0 : s == 1 ? 1.0 : coord(rng);
    }
    const double exact = shapes_box_gap(x, lo, hi);
    const SurfacePoint a = cube.closest(x), b = box.closest(x);
    worst_gap = std::max(worst_gap, std::abs(a.gap - exact));
    worst_box = std::max(worst_box, std::abs(b.gap - exact));
    // Recovery: x + (e - gap) n is outside by about e for both shapes.
    if (shapes_box_gap(x + (e - a.gap) * a.normal, lo, hi) <= 0.5 * e) ++wrong_side;
    if (shapes_box_gap(x + (e - b.gap) * b.normal, lo, hi) <= 0.5 * e) ++wrong_side;
  }
  MESSAGE("triangulated cube: worst |gap - exact| " << worst_gap << ", box " << worst_box);
  // Rounding of a few operations on O(1) coordinates.
  CHECK(worst_gap <= 1e-14);
  CHECK(worst_box <= 1e-14);
  CHECK(wrong_side == 0);
  // An open surface: the plane z = 0 from two triangles, material above.
  SurfaceMesh plane;
  plane.vertices.resize(4, 3);
  plane.vertices << -1, -1, 0, 1, -1, 0, 1, 1, 0, -1, 1, 0;
  plane.triangles.resize(2, 3);
  plane.triangles << 0, 1, 2, 0, 2, 3;
  const SurfaceShape floor(plane, "floor");
  for (const Eigen::Vector3d& x : {Eigen::Vector3d(0.3, 0.3, 0.2), Eigen::Vector3d(0.5, 0.5, -0.1),
                                  Eigen::Vector3d(0, 0, 0.25)}) {  // the last on the diagonal
    const SurfacePoint s = floor.closest(x);
    CHECK(s.gap == doctest::Approx(x[2]).epsilon(1e-15));
    // On the diagonal the nearest feature is the shared edge, the normal the direction from
    // its nearest point (rounding of the edge parameter).
    CHECK((s.normal - Eigen::Vector3d::UnitZ()).norm() <= 1e-15);
  }
}

TEST_CASE("Rigid shapes: a non-convex triangulated body gets the sign right at its re-entrant edge") {
  // The L-prism's re-entrant edge x = y = 1: a point inside near it is nearest to the edge, and
  // a point outside in the missing quarter sees both inner faces behind it. Signing by the
  // nearest triangle's face normal instead of the edge's pseudo-normal gets 0.88 m wrong on
  // this sample and sends 35 points the wrong way (measured with that mutant).
  const SurfaceShape l(shapes_l_prism(), "L");
  CHECK(l.mesh().num_triangles() == 28);
  std::mt19937 rng(22);
  std::uniform_real_distribution<double> coord(-0.5, 2.5);
  std::uniform_int_distribution<int> snap(0, 6);
  double worst = 0;
  int wrong_side = 0;
  for (int i = 0; i < 20000; ++i) {
    Eigen::Vector3d x;
    for (int k = 0; k < 3; ++k) {
      const int q = snap(rng);
      x[k] = q < 3 ? double(q) : coord(rng);  // grid planes: faces, edges, corners
    }
    if (x[2] > 1.5) x[2] -= 1;
    const SurfacePoint s = l.closest(x);
    worst = std::max(worst, std::abs(s.gap - shapes_l_gap(x)));
    // At a re-entrant edge the way out along the normal may end on the adjoining face (gap 0),
    // never inside.
    if (shapes_l_gap(x + (1e-9 - s.gap) * s.normal) < -1e-15) ++wrong_side;
  }
  MESSAGE("L-prism: worst |gap - exact| " << worst);
  CHECK(worst <= 1e-14);
  CHECK(wrong_side == 0);
}

TEST_CASE("Rigid shapes: a surface that is degenerate, non-manifold or inconsistently oriented is refused") {
  SurfaceMesh m = shapes_unit_cube();
  SurfaceMesh flipped = m;
  flipped.triangles.row(3) << 5, 6, 7;  // was (5, 7, 6)
  CHECK_THROWS_WITH_AS(SurfaceShape(flipped, "f"), doctest::Contains("inconsistent orientation"), Error);
  SurfaceMesh flat = m;
  flat.vertices.row(7) = flat.vertices.row(6);  // two corners on one point: a zero-area triangle
  CHECK_THROWS_WITH_AS(SurfaceShape(flat, "d"), doctest::Contains("degenerate"), Error);
  SurfaceMesh three = m;
  three.triangles.conservativeResize(13, 3);
  three.triangles.row(12) << 0, 1, 7;  // a third triangle on edge (0, 1)
  CHECK_THROWS_WITH_AS(SurfaceShape(three, "n"), doctest::Contains("non-manifold"), Error);
  SurfaceMesh out_of_range = m;
  out_of_range.triangles(0, 0) = 8;
  CHECK_THROWS_WITH_AS(SurfaceShape(out_of_range, "o"), doctest::Contains("triangle 0"), Error);
  SurfaceMesh nan = m;
  nan.vertices(2, 1) = NAN;
  CHECK_THROWS_WITH_AS(SurfaceShape(nan, "v"), doctest::Contains("vertex 2"), Error);
  CHECK_THROWS_AS(SurfaceShape(SurfaceMesh{}, "empty"), Error);
}
