// slope_mesh: the volume of the domain in closed form, boundary tags on their planes, no
// inverted element, and the quality the docs quote.
#include <doctest/doctest.h>

#include <cmath>

#include "coneflow/mesh/mesh_quality.hpp"
#include "coneflow/mesh/slope.hpp"

using namespace coneflow;

namespace {

// Closed-form volumes (independent of the builder: integrals of the ground height over the plan).
// Plane: W [(T + X) D + H X - g H^2 / 2], X = gH + C the far end.
double plane_slope_volume(const SlopeGeometry& g) {
  const double X = g.run() + g.crest_extent;
  return g.width * ((g.toe_extent + X) * g.foundation_depth + g.height * X -
                    g.gradient * g.height * g.height / 2);
}

// Corner, plan [-T, a + C] x [-T, a + A] with a = gH: plan area x D plus the ground above z = 0.
// Convex (min): H C A over the high quadrant, the two face strips a H / 2 per unit length, the
// face square int int min(x, y)/g = a^3 / (3 g). Concave (max): the same pieces over the
// complementary quadrants, the square giving 2 a^3 / (3 g).
double corner_slope_volume(const SlopeGeometry& g) {
  const double H = g.height, a = g.run(), T = g.toe_extent, C = g.crest_extent, A = g.arm_length;
  const double plan = (T + a + C) * (T + a + A) * g.foundation_depth;
  if (g.kind == SlopeKind::ConvexCorner)
    return plan + H * C * A + a * H / 2 * (A + C) + a * a * a / (3 * g.gradient);
  return plan + 2 * T * a * H / 2 + H * T * (A + C) + 2 * a * a * a / (3 * g.gradient) +
         H * a * (A + C) + H * C * A;
}

// Every face of a tag lies on its plane; the ground faces on the ground surface.
void check_slope_tags(const TetraMesh& m, const SlopeGeometry& g) {
  const double xmin = m.vertices.col(0).minCoeff(), xmax = m.vertices.col(0).maxCoeff();
  const double ymin = m.vertices.col(1).minCoeff(), ymax = m.vertices.col(1).maxCoeff();
  const bool convex = g.kind == SlopeKind::ConvexCorner;
  auto ground = [&](double x, double y) {
    if (g.kind == SlopeKind::Plane) {
      if (g.gradient == 0) return x < 0 ? 0.0 : g.height;
      return std::clamp(x / g.gradient, 0.0, g.height);
    }
    return std::clamp((convex ? std::min(x, y) : std::max(x, y)) / g.gradient, 0.0, g.height);
  };
  int count[7] = {0, 0, 0, 0, 0, 0, 0};
  REQUIRE(m.boundary_faces.size() == m.boundary_tags.size());
  for (std::size_t f = 0; f < m.boundary_faces.size(); ++f) {
    const Index tag = m.boundary_tags[f];
    REQUIRE(tag >= kSlopeBase);
    REQUIRE(tag <= kSlopeSurface);
    ++count[tag];
    for (Index v : m.boundary_faces[f]) {
      const Eigen::Vector3d x = m.vertices.row(v).transpose();
      switch (tag) {
        case kSlopeBase: CHECK(x[2] == -g.foundation_depth); break;
        case kSlopeXMin: CHECK(x[0] == xmin); break;
        case kSlopeXMax: CHECK(x[0] == xmax); break;
        case kSlopeYMin: CHECK(x[1] == ymin); break;
        case kSlopeYMax: CHECK(x[1] == ymax); break;
        default:
          // A vertical cut's face nodes are at x = 0 with any z in [0, H].
          if (g.kind == SlopeKind::Plane && g.gradient == 0 && x[0] == 0) {
            CHECK(x[2] >= 0);
            CHECK(x[2] <= g.height);
          } else {
            CHECK(x[2] == doctest::Approx(ground(x[0], x[1])).epsilon(1e-12));
          }
      }
    }
  }
  for (int t = 1; t <= 6; ++t) CHECK(count[t] > 0);
}

}  // namespace

TEST_CASE("slope_mesh plane: closed-form volume, tags on their planes, no inverted element") {
  for (double gradient : {2.0, 1.0, 0.0}) {
    SlopeGeometry g;
    g.gradient = gradient;
    g.foundation_depth = 5;
    g.toe_extent = 10;
    g.crest_extent = 15;
    for (Index n : {2, 4, 6}) {
      CAPTURE(gradient);
      CAPTURE(n);
      const TetraMesh m = slope_mesh(g, n);
      m.validate();
      const MeshQuality q = mesh_quality(m);
      // Sums of a few hundred volumes: rounding ~1e-13 relative.
      CHECK(q.total_volume == doctest::Approx(plane_slope_volume(g)).epsilon(1e-12));
      CHECK(q.min_volume > 0);
      // Measured (n = 2..6, gradient 0..2): min dihedral 4.2 deg (gradient 2, n = 4: the thin
      // one-layer prism under the sheared face rows); 3 deg leaves margin and catches a fold.
      CHECK(q.min_dihedral > 3.0);
      check_slope_tags(m, g);
      // Plane strain: one cell layer, every vertex on y = 0 or y = width.
      for (Index v = 0; v < m.num_vertices(); ++v)
        CHECK((m.vertices(v, 1) == 0 || m.vertices(v, 1) == g.width));
    }
  }
}

TEST_CASE("slope_mesh corner: closed-form volume (convex, concave), tags, no inverted element") {
  for (SlopeKind kind : {SlopeKind::ConvexCorner, SlopeKind::ConcaveCorner}) {
    SlopeGeometry g;
    g.kind = kind;
    g.crest_extent = 15;  // different arms, so a swapped x/y extent changes the volume
    g.arm_length = 25;
    g.toe_extent = 12;
    for (Index n : {1, 2}) {
      CAPTURE(to_string(kind));
      CAPTURE(n);
      const TetraMesh m = slope_mesh(g, n);
      m.validate();
      const MeshQuality q = mesh_quality(m);
      CHECK(q.total_volume == doctest::Approx(corner_slope_volume(g)).epsilon(1e-12));
      CHECK(q.min_volume > 0);
      CHECK(q.min_dihedral > 3.0);
      check_slope_tags(m, g);
    }
  }
  // The convex and concave domains differ exactly by the two corner pieces.
  SlopeGeometry convex, concave;
  convex.kind = SlopeKind::ConvexCorner;
  concave.kind = SlopeKind::ConcaveCorner;
  CHECK(mesh_quality(slope_mesh(concave, 2)).total_volume >
        mesh_quality(slope_mesh(convex, 2)).total_volume);
}

TEST_CASE("slope_mesh rejects invalid geometry and sizes, naming the field") {
  SlopeGeometry g;
  g.height = -1;
  CHECK_THROWS_WITH_AS(slope_mesh(g, 2), doctest::Contains("SlopeGeometry.height"), Error);
  g = SlopeGeometry{};
  g.kind = SlopeKind::ConvexCorner;
  g.gradient = 0;
  CHECK_THROWS_WITH_AS(slope_mesh(g, 2), doctest::Contains("SlopeGeometry.gradient"), Error);
  g = SlopeGeometry{};
  CHECK_THROWS_WITH_AS(slope_mesh(g, 0), doctest::Contains("cells_per_height"), Error);
}
