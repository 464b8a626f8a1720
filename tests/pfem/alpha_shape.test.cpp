// Tests of the PFEM layer: boundary recognition by the alpha shape.
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <numeric>
#include <vector>

#include "coneflow/pfem/alpha_shape.hpp"

using namespace coneflow;

namespace {

using Points = Eigen::Matrix<double, Eigen::Dynamic, 3>;

// Lattice points i h, j h, k h (i < nx + 1, ...) shifted by `origin`, for which keep(i, j, k).
template <class Keep>
void add_lattice(std::vector<Eigen::Vector3d>& out, int nx, int ny, int nz, double h,
                 const Eigen::Vector3d& origin, Keep&& keep) {
  for (int k = 0; k <= nz; ++k)
    for (int j = 0; j <= ny; ++j)
      for (int i = 0; i <= nx; ++i)
        if (keep(i, j, k)) out.push_back(origin + h * Eigen::Vector3d(i, j, k));
}

Points to_matrix(const std::vector<Eigen::Vector3d>& p) {
  Points m(static_cast<Index>(p.size()), 3);
  for (std::size_t i = 0; i < p.size(); ++i) m.row(static_cast<Index>(i)) = p[i].transpose();
  return m;
}

double total_volume(const TetraMesh& mesh) {
  const std::vector<double> v = tetra_volumes(mesh);
  return std::accumulate(v.begin(), v.end(), 0.0);
}

double boundary_area(const TetraMesh& mesh) {
  double a = 0;
  for (const auto& f : mesh.boundary_faces) {
    const Eigen::Vector3d p0 = mesh.vertices.row(f[0]).transpose();
    const Eigen::Vector3d p1 = mesh.vertices.row(f[1]).transpose();
    const Eigen::Vector3d p2 = mesh.vertices.row(f[2]).transpose();
    a += 0.5 * (p1 - p0).cross(p2 - p0).norm();
  }
  return a;
}

// Connected pieces of the kept tetrahedra (two tetrahedra joined by a shared vertex or more).
int pieces(const TetraMesh& mesh) {
  std::vector<Index> parent(static_cast<std::size_t>(mesh.num_vertices()));
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](Index v) {
    while (parent[static_cast<std::size_t>(v)] != v) v = parent[static_cast<std::size_t>(v)];
    return v;
  };
  std::vector<char> used(parent.size(), 0);
  for (const auto& t : mesh.tetrahedra)
    for (int i = 0; i < 4; ++i) {
      used[static_cast<std::size_t>(t[i])] = 1;
      parent[static_cast<std::size_t>(find(t[i]))] = find(t[0]);
    }
  int count = 0;
  for (Index v = 0; v < mesh.num_vertices(); ++v)
    if (used[static_cast<std::size_t>(v)] && find(v) == v) ++count;
  return count;
}

}  // namespace

TEST_CASE("the alpha shape of a box lattice is the box, whole") {
  // Every Delaunay tetrahedron of a cubic lattice lies in one cube and shares its circumsphere
  // (diameter sqrt(3) h), so the mean circumdiameter is sqrt(3) h and nothing is removed.
  const int nx = 5, ny = 3, nz = 4;
  const double h = 0.25;
  std::vector<Eigen::Vector3d> p;
  add_lattice(p, nx, ny, nz, h, Eigen::Vector3d(1.0, -2.0, 0.5), [](int, int, int) { return true; });
  const AlphaShape shape = alpha_shape(to_matrix(p));
  shape.mesh.validate();
  CHECK(shape.characteristic_length == doctest::Approx(std::sqrt(3.0) * h).epsilon(1e-12));
  CHECK(shape.mesh.num_tetrahedra() == shape.delaunay_tetrahedra);
  for (Index t = 0; t < shape.mesh.num_tetrahedra(); ++t) REQUIRE(tetra_volume(shape.mesh, t) > 0);
  const double lx = nx * h, ly = ny * h, lz = nz * h;
  CHECK(total_volume(shape.mesh) == doctest::Approx(lx * ly * lz).epsilon(1e-12));
  // Each square of the surface is two triangles.
  CHECK(shape.mesh.boundary_faces.size() == std::size_t(4 * (nx * ny + ny * nz + nz * nx)));
  CHECK(boundary_area(shape.mesh) == doctest::Approx(2 * (lx * ly + ly * lz + lz * lx)).epsilon(1e-12));
  CHECK(std::count(shape.isolated.begin(), shape.isolated.end(), 1) == 0);
}

TEST_CASE("the alpha shape separates two bodies and finds a free particle") {
  // Two lattice boxes 3h apart and one particle 5h above them: the Delaunay tetrahedra that
  // bridge the gap or reach the particle have circumdiameters of 3h or more, above
  // alpha h_e = 1.4 sqrt(3) h = 2.42 h; those of the boxes have sqrt(3) h.
  const double h = 0.1;
  std::vector<Eigen::Vector3d> p;
  auto all = [](int, int, int) { return true; };
  add_lattice(p, 3, 2, 2, h, Eigen::Vector3d(0, 0, 0), all);
  add_lattice(p, 2, 2, 3, h, Eigen::Vector3d(6 * h, 0, 0), all);
  p.push_back(Eigen::Vector3d(4.5 * h, h, 8 * h));
  AlphaShapeSettings settings;
  settings.characteristic_length = std::sqrt(3.0) * h;
  const AlphaShape shape = alpha_shape(to_matrix(p), settings);
  shape.mesh.validate();
  CHECK(shape.characteristic_length == settings.characteristic_length);
  CHECK(shape.mesh.num_tetrahedra() < shape.delaunay_tetrahedra);
  const double boxes = (3 * 2 * 2 + 2 * 2 * 3) * h * h * h;
  CHECK(total_volume(shape.mesh) == doctest::Approx(boxes).epsilon(1e-12));
  CHECK(boundary_area(shape.mesh) ==
        doctest::Approx(2 * 2 * (3 * 2 + 2 * 2 + 2 * 3) * h * h).epsilon(1e-12));
  CHECK(pieces(shape.mesh) == 2);
  for (std::size_t i = 0; i + 1 < p.size(); ++i) REQUIRE(shape.isolated[i] == 0);
  CHECK(shape.isolated.back() == 1);
  // With the mean circumdiameter instead, the long hull tetrahedra raise h_e (here to about
  // 0.51 against the lattice's 0.17): the criterion then keeps most of them and the two bodies
  // merge into one. A cloud with large voids needs the fixed h_e.
  const AlphaShape by_mean = alpha_shape(to_matrix(p));
  CHECK(by_mean.characteristic_length > 2 * settings.characteristic_length);
  CHECK(by_mean.mesh.num_tetrahedra() > shape.mesh.num_tetrahedra());
  CHECK(pieces(by_mean.mesh) == 1);
}

TEST_CASE("the alpha shape of an L-shaped cloud leaves the notch open but for the corner fillet") {
  // x-z section: the 6h x 6h square less the notch (2h, 6h] x (2h, 6h], 2h deep in y. The
  // convex hull fills half the notch; the alpha shape keeps the L's cubes (circumdiameter
  // sqrt(3) h) and, of the notch, only tetrahedra at the reentrant edge that span less than
  // alpha h_e.
  const double h = 0.5;
  std::vector<Eigen::Vector3d> p;
  add_lattice(p, 6, 2, 6, h, Eigen::Vector3d(0, 0, 0), [](int i, int, int k) { return i <= 2 || k <= 2; });
  AlphaShapeSettings settings;
  settings.characteristic_length = std::sqrt(3.0) * h;
  const AlphaShape shape = alpha_shape(to_matrix(p), settings);
  shape.mesh.validate();
  const double depth = 2 * h, l_volume = (36 - 16) * h * h * depth, hull_extra = 8 * h * h * depth;
  double delaunay_volume = 0;
  {
    AlphaShapeSettings keep_all;
    keep_all.alpha = 1e6;
    const AlphaShape hull = alpha_shape(to_matrix(p), keep_all);
    CHECK(hull.mesh.num_tetrahedra() == hull.delaunay_tetrahedra);
    delaunay_volume = total_volume(hull.mesh);
  }
  CHECK(delaunay_volume == doctest::Approx(l_volume + hull_extra).epsilon(1e-12));
  const double kept = total_volume(shape.mesh);
  MESSAGE("L: kept volume ", kept, " against the L's ", l_volume, " and the hull's ", delaunay_volume);
  // The fillet: the prism on the right triangle (2h, 2h), (3h, 2h), (2h, 3h) along the edge,
  // whose tetrahedra have the lattice's circumdiameter sqrt(3) h; every other notch
  // tetrahedron spans more than alpha h_e.
  CHECK(kept - l_volume == doctest::Approx(0.5 * h * h * depth).epsilon(1e-12));
  CHECK(std::count(shape.isolated.begin(), shape.isolated.end(), 1) == 0);
}

TEST_CASE("alpha_shape: errors name the field and the value; flat clouds give no tetrahedra") {
  std::vector<Eigen::Vector3d> p;
  add_lattice(p, 1, 1, 1, 1.0, Eigen::Vector3d::Zero(), [](int, int, int) { return true; });
  Points m = to_matrix(p);
  AlphaShapeSettings bad;
  bad.alpha = 0;
  CHECK_THROWS_WITH_AS(alpha_shape(m, bad), doctest::Contains("AlphaShapeSettings.alpha = 0"), Error);
  bad = {};
  bad.characteristic_length = -1;
  CHECK_THROWS_WITH_AS(alpha_shape(m, bad),
                       doctest::Contains("AlphaShapeSettings.characteristic_length = -1"), Error);
  bad.characteristic_length = std::numeric_limits<double>::infinity();
  CHECK_THROWS_WITH_AS(alpha_shape(m, bad), doctest::Contains("characteristic_length = inf"), Error);
  Points nan = m;
  nan(3, 1) = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_WITH_AS(alpha_shape(nan), doctest::Contains("points row 3"), Error);
  Points twin(m.rows() + 1, 3);
  twin << m, m.row(5);
  CHECK_THROWS_WITH_AS(alpha_shape(twin), doctest::Contains("rows 5 and 8 coincide"), Error);
  // Four points on a plane, and three points: no tetrahedron, every particle isolated.
  Points flat(4, 3);
  flat << 0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0;
  const AlphaShape none = alpha_shape(flat);
  CHECK(none.mesh.num_tetrahedra() == 0);
  CHECK(none.delaunay_tetrahedra == 0);
  CHECK(std::count(none.isolated.begin(), none.isolated.end(), 1) == 4);
  CHECK(alpha_shape(flat.topRows(3)).mesh.num_tetrahedra() == 0);
}
