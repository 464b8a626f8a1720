// Tests of the PFEM layer: quality remeshing of the recognised domain.
#include <doctest/doctest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <random>
#include <set>
#include <vector>

#include "coneflow/mesh/mesh_quality.hpp"
#include "coneflow/pfem/alpha_shape.hpp"
#include "coneflow/pfem/remesh.hpp"
#include "support/math_constants.hpp"

using namespace coneflow;

namespace {

using RemeshPoints = Eigen::Matrix<double, Eigen::Dynamic, 3>;

RemeshPoints remesh_points(const std::vector<Eigen::Vector3d>& p) {
  RemeshPoints m(static_cast<Index>(p.size()), 3);
  for (std::size_t i = 0; i < p.size(); ++i) m.row(static_cast<Index>(i)) = p[i].transpose();
  return m;
}

// Lattice points (i, j, k) h, i, j, k in 0..n, for which keep(i, j, k), each coordinate jittered
// by up to jitter h unless on_face(i, j, k, axis) says the point lies on a face normal to that
// axis: the faces stay planar (the box stays a box), the interior gets the near-cospherical
// quadruples that make Delaunay slivers. Deterministic (fixed seed).
template <class Keep, class OnFace>
std::vector<Eigen::Vector3d> jittered_lattice(int n, double h, double jitter, Keep&& keep,
                                              OnFace&& on_face) {
  std::mt19937 rng(20240611u);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  std::vector<Eigen::Vector3d> p;
  for (int k = 0; k <= n; ++k)
    for (int j = 0; j <= n; ++j)
      for (int i = 0; i <= n; ++i) {
        if (!keep(i, j, k)) continue;
        Eigen::Vector3d x = h * Eigen::Vector3d(i, j, k);
        for (int axis = 0; axis < 3; ++axis) {
          const double r = unit(rng);
          if (!on_face(i, j, k, axis)) x[axis] += jitter * h * r;
        }
        p.push_back(x);
      }
  return p;
}

double remesh_boundary_area(const TetraMesh& mesh) {
  double a = 0;
  for (const auto& f : mesh.boundary_faces) {
    const Eigen::Vector3d p0 = mesh.vertices.row(f[0]).transpose();
    const Eigen::Vector3d p1 = mesh.vertices.row(f[1]).transpose();
    const Eigen::Vector3d p2 = mesh.vertices.row(f[2]).transpose();
    a += 0.5 * (p1 - p0).cross(p2 - p0).norm();
  }
  return a;
}

double remesh_volume(const TetraMesh& mesh) {
  double v = 0;
  for (Index t = 0; t < mesh.num_tetrahedra(); ++t) v += tetra_volume(mesh, t);
  return v;
}

// Everything remesh() promises. Without peeling (a domain with planar or spherical faces has no
// boundary caps) the boundary is the same triangles and the volume the same; with peeling, the
// volume lost is the caps' and every boundary particle is still a vertex.
void check_remeshed(const AlphaShape& shape, const RemeshedDomain& out, bool peels = false) {
  const TetraMesh& mesh = out.mesh;
  const RemeshReport& r = out.report;
  mesh.validate();
  REQUIRE(out.source_particle.size() == static_cast<std::size_t>(mesh.num_vertices()));
  for (Index t = 0; t < mesh.num_tetrahedra(); ++t) REQUIRE(tetra_volume(mesh, t) > 0);

  // The input had slivers, so a remesh() that handed the input back would fail below.
  CHECK(r.input_below_5_deg > 0);
  CHECK(r.input_min_dihedral_deg < 5);
  // The goal: no element below 5 degrees. An independent count from the mesh itself.
  Index below = 0;
  for (Index t = 0; t < mesh.num_tetrahedra(); ++t) {
    const auto x = mesh.tet_vertices(t);
    const auto a = dihedral_angles(x.row(0).transpose(), x.row(1).transpose(), x.row(2).transpose(),
                                   x.row(3).transpose());
    below += *std::min_element(a.begin(), a.end()) < 5;
  }
  CHECK(below == 0);
  CHECK(r.below_5_deg == 0);
  const MeshQuality q = mesh_quality(mesh);
  CHECK(r.min_dihedral_deg == q.min_dihedral);
  CHECK(r.max_dihedral_deg == q.max_dihedral);
  CHECK(q.min_dihedral >= 5);
  MESSAGE("remesh: ", shape.mesh.num_tetrahedra(), " -> ", r.elements, " tetrahedra, min dihedral ",
          r.input_min_dihedral_deg, " -> ", r.min_dihedral_deg, " deg, max ", r.max_dihedral_deg,
          " deg; kept ", r.kept_particles, " moved ", r.moved_vertices, " inserted ",
          r.inserted_vertices, " removed ", r.removed_vertices, "; ", r.seconds, " s");

  // Each vertex with a source is that particle, bit for bit, and no particle is two vertices.
  std::vector<char> used(static_cast<std::size_t>(shape.mesh.num_vertices()), 0);
  Index sourced = 0;
  for (Index v = 0; v < mesh.num_vertices(); ++v) {
    const Index p = out.source_particle[static_cast<std::size_t>(v)];
    if (p < 0) continue;
    REQUIRE(p < shape.mesh.num_vertices());
    REQUIRE(!used[static_cast<std::size_t>(p)]);
    used[static_cast<std::size_t>(p)] = 1;
    REQUIRE(shape.isolated[static_cast<std::size_t>(p)] == 0);
    REQUIRE(mesh.vertices.row(v) == shape.mesh.vertices.row(p));
    ++sourced;
  }
  // Every boundary particle is a vertex, and the boundary is the same triangles of particles:
  // the surface is unchanged, not only its area.
  std::set<std::array<Index, 3>> before, after;
  for (const auto& f : shape.mesh.boundary_faces) {
    std::array<Index, 3> key = f;
    std::sort(key.begin(), key.end());
    before.insert(key);
    for (Index p : f) REQUIRE(used[static_cast<std::size_t>(p)]);
  }
  for (const auto& f : mesh.boundary_faces) {
    std::array<Index, 3> key{};
    for (int i = 0; i < 3; ++i) {
      key[static_cast<std::size_t>(i)] =
          out.source_particle[static_cast<std::size_t>(f[static_cast<std::size_t>(i)])];
      REQUIRE(key[static_cast<std::size_t>(i)] >= 0);
    }
    std::sort(key.begin(), key.end());
    after.insert(key);
  }
  CHECK(mesh.boundary_tags == std::vector<Index>(mesh.boundary_faces.size(), 0));

  // The same surface encloses the same volume: equal to round-off (sums of ~1e4 terms of
  // size V/1e4 in double: well inside 1e-9 relative). Peeling removes the caps' volume.
  const double recognised = remesh_volume(shape.mesh);
  CHECK(r.recognised_volume == doctest::Approx(recognised).epsilon(1e-12));
  CHECK(r.mesh_volume == doctest::Approx(remesh_volume(mesh)).epsilon(1e-12));
  CHECK(remesh_volume(mesh) + r.peeled_volume == doctest::Approx(recognised).epsilon(1e-9));
  if (!peels) {
    CHECK(after == before);
    CHECK(mesh.boundary_faces.size() == shape.mesh.boundary_faces.size());
    CHECK(r.peeled_elements == 0);
    CHECK(r.peeled_volume == 0);
    CHECK(remesh_volume(mesh) == doctest::Approx(recognised).epsilon(1e-9));
    CHECK(remesh_boundary_area(mesh) ==
          doctest::Approx(remesh_boundary_area(shape.mesh)).epsilon(1e-9));
  } else {
    // Caps are flat: what they hold is a sliver of the volume.
    CHECK(r.peeled_elements > 0);
    CHECK(r.peeled_volume > 0);
    CHECK(r.peeled_volume < 1e-3 * recognised);
  }

  // The report's counts add up.
  Index domain_particles = 0;
  for (char isolated : shape.isolated) domain_particles += !isolated;
  CHECK(r.kept_particles == sourced);
  CHECK(r.elements == mesh.num_tetrahedra());
  CHECK(r.vertices == mesh.num_vertices());
  CHECK(r.vertices == r.kept_particles + r.moved_vertices + r.inserted_vertices);
  CHECK(domain_particles == r.kept_particles + r.moved_vertices + r.removed_vertices);
  CHECK(r.seconds > 0);
  if (r.method == RemeshMethod::keep_particles) {
    // Every particle stays a vertex; only the few freeing a sliver move (here under 2%).
    CHECK(r.inserted_vertices == 0);
    CHECK(r.removed_vertices == 0);
    CHECK(r.moved_vertices <= domain_particles / 50);
    CHECK(r.target_edge_length == 0);
  } else {
    REQUIRE(r.method == RemeshMethod::isotropic);
    CHECK(r.flips >= 0);
    CHECK(r.target_edge_length > 0);
  }
}

// remesh() by both methods, each checked; returns the keep_particles result.
RemeshedDomain remesh_both_ways(const AlphaShape& shape, bool peels = false) {
  RemeshSettings isotropic;
  isotropic.method = RemeshMethod::isotropic;
  const RemeshedDomain iso = remesh(shape, isotropic);
  CHECK(iso.report.method == RemeshMethod::isotropic);
  check_remeshed(shape, iso, peels && iso.report.peeled_elements > 0);
  RemeshSettings keep;
  keep.method = RemeshMethod::keep_particles;
  RemeshedDomain kept = remesh(shape, keep);
  CHECK(kept.report.method == RemeshMethod::keep_particles);
  check_remeshed(shape, kept, peels);
  // automatic takes keep_particles when it leaves nothing below 5 degrees, as here.
  const RemeshedDomain automatic = remesh(shape);
  CHECK(automatic.report.method == RemeshMethod::keep_particles);
  CHECK(automatic.mesh.tetrahedra == kept.mesh.tetrahedra);
  return kept;
}

}  // namespace

TEST_CASE("remesh: a jittered box lattice keeps its boundary and loses its slivers") {
  const int n = 9;  // 1000 particles, ~5000 tetrahedra
  const double h = 0.1;
  const auto p = jittered_lattice(
      n, h, 0.2, [](int, int, int) { return true; },
      [&](int i, int j, int k, int axis) {
        const int c = axis == 0 ? i : axis == 1 ? j : k;
        return c == 0 || c == n;
      });
  const AlphaShape shape = alpha_shape(remesh_points(p));
  const RemeshedDomain out = remesh_both_ways(shape);
  // The box is whole: its volume and surface in closed form.
  const double l = n * h;
  CHECK(out.report.mesh_volume == doctest::Approx(l * l * l).epsilon(1e-9));
  CHECK(remesh_boundary_area(out.mesh) == doctest::Approx(6 * l * l).epsilon(1e-9));
  // Flips only merge (3-2) or split (2-3) a few elements.
  CHECK(out.report.flips > 0);
  CHECK(out.report.elements > shape.mesh.num_tetrahedra() * 9 / 10);
  CHECK(out.report.elements <= shape.mesh.num_tetrahedra());

  RemeshSettings isotropic;
  isotropic.method = RemeshMethod::isotropic;
  const RemeshedDomain iso = remesh(shape, isotropic);
  // The default target is the domain's mean edge length: about h (lattice edges h, face
  // diagonals sqrt(2) h, a few body diagonals), so the element count stays about the same.
  CHECK(iso.report.target_edge_length > h);
  CHECK(iso.report.target_edge_length < std::sqrt(2.0) * h);
  CHECK(iso.report.elements > shape.mesh.num_tetrahedra() / 2);
  CHECK(iso.report.elements < 2 * shape.mesh.num_tetrahedra());
  // Every particle of the six faces is a boundary particle (the lattice's surface count).
  CHECK(iso.report.kept_particles >= (n + 1) * (n + 1) * (n + 1) - (n - 1) * (n - 1) * (n - 1));
  // A coarser target gives fewer elements, the boundary still the same. (Its quality is not
  // asserted: elements between a coarse interior and the protected fine boundary are poor,
  // 1.2 degrees at twice the mean edge length.)
  isotropic.target_edge_length = 2 * iso.report.target_edge_length;
  const RemeshedDomain coarse = remesh(shape, isotropic);
  coarse.mesh.validate();
  CHECK(coarse.report.target_edge_length == isotropic.target_edge_length);
  CHECK(coarse.report.elements < iso.report.elements / 2);
  CHECK(coarse.report.mesh_volume == doctest::Approx(l * l * l).epsilon(1e-9));
  CHECK(coarse.report.kept_particles == iso.report.kept_particles);
}

TEST_CASE("remesh: an L-shaped block keeps its notch and its boundary") {
  // x-z section: the n h square less the notch (n/2, n] x (n/2, n], the full depth in y. The
  // notch faces are kept planar like the outer ones.
  const int n = 10, m = n / 2;
  const double h = 0.1;
  const auto in_l = [&](int i, int, int k) { return i <= m || k <= m; };
  const auto p = jittered_lattice(n, h, 0.2, in_l, [&](int i, int j, int k, int axis) {
    if (axis == 0) return i == 0 || i == n || (i == m && k >= m);
    if (axis == 1) return j == 0 || j == n;
    return k == 0 || k == n || (k == m && i >= m);
  });
  AlphaShapeSettings alpha;
  alpha.characteristic_length = std::sqrt(3.0) * h;  // the lattice's; keeps the notch open
  const AlphaShape shape = alpha_shape(remesh_points(p), alpha);
  const RemeshedDomain out = remesh_both_ways(shape);
  // The notch stays open: no vertex of the new mesh lies deep inside it (the alpha shape keeps
  // at most a fillet of about one spacing at the reentrant edge).
  for (Index v = 0; v < out.mesh.num_vertices(); ++v) {
    const double x = out.mesh.vertices(v, 0), z = out.mesh.vertices(v, 2);
    REQUIRE(!(x > (m + 1.5) * h && z > (m + 1.5) * h));
  }
  const double l_volume = (n * n - (n - m) * (n - m)) * h * h * n * h;
  CHECK(out.report.mesh_volume > l_volume);
  CHECK(out.report.mesh_volume < l_volume + 0.5 * 2 * h * 2 * h * n * h);
}

TEST_CASE("remesh: a ball of particles with a surface layer, and a free particle left out") {
  // Jittered lattice points inside the ball of radius R, less a shell of half a spacing, and
  // Fibonacci points on the sphere at about the same spacing; one particle far outside.
  const double radius = 0.5, h = 0.1;
  std::mt19937 rng(7u);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  std::vector<Eigen::Vector3d> p;
  const int n = 5;
  for (int k = -n; k <= n; ++k)
    for (int j = -n; j <= n; ++j)
      for (int i = -n; i <= n; ++i) {
        Eigen::Vector3d x = h * Eigen::Vector3d(i, j, k);
        for (int a = 0; a < 3; ++a) x[a] += 0.2 * h * unit(rng);
        if (x.norm() < radius - 0.5 * h) p.push_back(x);
      }
  const int surface =
      static_cast<int>(std::lround(4 * coneflow_test::kPi * radius * radius / (0.866 * h * h)));
  const double golden = coneflow_test::kPi * (3 - std::sqrt(5.0));
  for (int s = 0; s < surface; ++s) {
    const double z = 1 - (s + 0.5) * 2.0 / surface, r = std::sqrt(1 - z * z);
    p.push_back(radius * Eigen::Vector3d(r * std::cos(golden * s), r * std::sin(golden * s), z));
  }
  p.push_back(Eigen::Vector3d(0, 0, radius + 6 * h));
  AlphaShapeSettings alpha;
  alpha.characteristic_length = 1.2 * std::sqrt(3.0) * h;  // fixed: the free particle stays free
  const AlphaShape shape = alpha_shape(remesh_points(p), alpha);
  REQUIRE(shape.isolated.back() == 1);
  const RemeshedDomain out = remesh_both_ways(shape);
  // The free particle is no vertex of the new mesh, and nothing reaches out to it.
  for (Index v = 0; v < out.mesh.num_vertices(); ++v)
    REQUIRE(out.mesh.vertices.row(v).norm() <= radius * (1 + 1e-12));
  // The polyhedron inscribed in the sphere: a little less than the ball's volume.
  const double ball = 4.0 / 3.0 * coneflow_test::kPi * radius * radius * radius;
  CHECK(out.report.mesh_volume < ball);
  CHECK(out.report.mesh_volume > 0.95 * ball);
}

TEST_CASE("remesh: a box with rough faces loses its flat boundary caps, and little volume") {
  // Every coordinate jittered, the faces too: the alpha shape keeps flat tetrahedra on the
  // faces (two boundary faces each, all four vertices on the boundary), which no interior
  // operation can reach. They are peeled.
  const int n = 10;
  const double h = 0.1;
  const auto p = jittered_lattice(
      n, h, 0.4, [](int, int, int) { return true; }, [](int, int, int, int) { return false; });
  AlphaShapeSettings alpha;
  alpha.characteristic_length = 1.2 * std::sqrt(3.0) * h;
  const AlphaShape shape = alpha_shape(remesh_points(p), alpha);
  const RemeshedDomain out = remesh_both_ways(shape, true);
  MESSAGE("rough box: peeled ", out.report.peeled_elements, " caps, ",
          out.report.peeled_volume / out.report.recognised_volume, " of the volume");

  // Without peeling keep_particles leaves the caps (its flips are 2-3 and 3-2 only); automatic
  // then takes isotropic, whose edge flips of any degree remove them here, the boundary and the
  // volume exact.
  RemeshSettings no_peel;
  no_peel.peel_below_deg = 0;
  no_peel.method = RemeshMethod::keep_particles;
  const RemeshedDomain kept = remesh(shape, no_peel);
  CHECK(kept.report.below_5_deg >= out.report.peeled_elements);
  CHECK(kept.report.peeled_elements == 0);
  CHECK(kept.report.mesh_volume == doctest::Approx(kept.report.recognised_volume).epsilon(1e-9));
  no_peel.method = RemeshMethod::automatic;
  const RemeshedDomain fallback = remesh(shape, no_peel);
  CHECK(fallback.report.method == RemeshMethod::isotropic);
  check_remeshed(shape, fallback);
}

TEST_CASE("remesh: errors name the field and the value; an empty domain is an error") {
  const int n = 3;
  const auto p = jittered_lattice(
      n, 1.0, 0.1, [](int, int, int) { return true; },
      [&](int i, int j, int k, int axis) {
        const int c = axis == 0 ? i : axis == 1 ? j : k;
        return c == 0 || c == n;
      });
  const AlphaShape shape = alpha_shape(remesh_points(p));
  RemeshSettings bad;
  bad.method = static_cast<RemeshMethod>(7);
  CHECK_THROWS_WITH_AS(remesh(shape, bad), doctest::Contains("RemeshSettings.method = 7"), Error);
  bad = {};
  bad.flip_goal_deg = 0;
  CHECK_THROWS_WITH_AS(remesh(shape, bad), doctest::Contains("RemeshSettings.flip_goal_deg = 0"),
                       Error);
  bad.flip_goal_deg = 61;
  CHECK_THROWS_WITH_AS(remesh(shape, bad), doctest::Contains("RemeshSettings.flip_goal_deg = 61"),
                       Error);
  bad = {};
  bad.target_edge_length = -1;
  CHECK_THROWS_WITH_AS(remesh(shape, bad),
                       doctest::Contains("RemeshSettings.target_edge_length = -1"), Error);
  bad.target_edge_length = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_WITH_AS(remesh(shape, bad),
                       doctest::Contains("RemeshSettings.target_edge_length = nan"), Error);
  bad = {};
  bad.iterations = 0;
  CHECK_THROWS_WITH_AS(remesh(shape, bad), doctest::Contains("RemeshSettings.iterations = 0"),
                       Error);
  bad = {};
  bad.peel_below_deg = 61;
  CHECK_THROWS_WITH_AS(remesh(shape, bad), doctest::Contains("RemeshSettings.peel_below_deg = 61"),
                       Error);
  bad.peel_below_deg = -1;
  CHECK_THROWS_WITH_AS(remesh(shape, bad), doctest::Contains("RemeshSettings.peel_below_deg = -1"),
                       Error);
  CHECK_NOTHROW(RemeshSettings{}.validate());

  // Four particles on a plane: no tetrahedron recognised.
  RemeshPoints flat(4, 3);
  flat << 0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0;
  CHECK_THROWS_WITH_AS(remesh(alpha_shape(flat)), doctest::Contains("no tetrahedra"), Error);

  // A domain whose tetrahedra are not the particles' Delaunay tetrahedra.
  AlphaShape tampered = shape;
  tampered.mesh.vertices.row(0).swap(tampered.mesh.vertices.row(63));
  CHECK_THROWS_WITH_AS(remesh(tampered), doctest::Contains("is not a Delaunay tetrahedron"), Error);
}
