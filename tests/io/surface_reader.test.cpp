// The STL (ASCII, binary) and OBJ readers (io/surface_reader.hpp) on the good and malformed
// files of tests/data/surfaces: what they read, and the message of what they refuse.
#include <doctest/doctest.h>

#include <cmath>
#include <string>

#include "coneflow/core/error.hpp"
#include "coneflow/io/surface_reader.hpp"
#include "coneflow/mesh/surface_shape.hpp"

using namespace coneflow;

namespace {
std::string surface_file(const char* name) {
  return std::string(CONEFLOW_SOURCE_DIR) + "/tests/data/surfaces/" + name;
}
}  // namespace

TEST_CASE("Surface reader: the tetrahedron in ASCII and binary STL, the cube in OBJ") {
  // The tetrahedron (0,0,0), (1,0,0), (0,1,0), (0,0,1): 4 triangles, 12 corners welded to 4
  // vertices. (1,1,1) is 2/sqrt(3) beyond the slanted face; (-1,-1,-1) sqrt(3) from the
  // origin corner; (0.1, 0.1, 0.1) 0.1 inside the three axis faces.
  for (const char* name : {"tetra.stl", "tetra_binary.stl"}) {
    INFO(name);
    const SurfaceMesh m = read_surface(surface_file(name));
    CHECK(m.num_vertices() == 4);
    CHECK(m.num_triangles() == 4);
    const SurfaceShape tet(m, name);
    CHECK(tet.closest(Eigen::Vector3d(1, 1, 1)).gap == doctest::Approx(2 / std::sqrt(3.0)).epsilon(1e-14));
    const SurfacePoint corner = tet.closest(Eigen::Vector3d(-1, -1, -1));
    CHECK(corner.gap == doctest::Approx(std::sqrt(3.0)).epsilon(1e-14));
    CHECK((corner.normal + Eigen::Vector3d::Ones().normalized()).norm() <= 1e-14);
    CHECK(tet.closest(Eigen::Vector3d(0.1, 0.1, 0.1)).gap == doctest::Approx(-0.1).epsilon(1e-14));
  }
  // The cube of quads: 6 faces fan-split into 12 triangles on 8 vertices, a valid closed shape.
  const SurfaceMesh cube = read_surface(surface_file("cube.obj"));
  CHECK(cube.num_vertices() == 8);
  CHECK(cube.num_triangles() == 12);
  const SurfaceShape shape(cube, "cube.obj");
  CHECK(shape.closest(Eigen::Vector3d(0.5, 0.5, 0.6)).gap == doctest::Approx(-0.4).epsilon(1e-14));
  CHECK(shape.closest(Eigen::Vector3d(2, 0.5, 0.5)).gap == doctest::Approx(1.0).epsilon(1e-14));
  // OBJ negative (relative) indices.
  const SurfaceMesh rel = parse_surface("v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\n", SurfaceFormat::Obj, "rel");
  CHECK(rel.triangles.row(0) == Eigen::Matrix<Index, 1, 3>(0, 1, 2));
}

TEST_CASE("Surface reader: malformed files name the file, the line or triangle, and what is allowed") {
  struct Bad { const char* file; const char* says; };
  const Bad cases[] = {
      {"truncated.stl", "truncated.stl:"},            // ends inside a facet
      {"nan.stl", "'nan' is invalid: a finite number"},
      {"four_vertices.stl", "a facet has exactly 3 vertices"},
      {"truncated_binary.stl", "(truncated?)"},
      {"bad_index.obj", "bad_index.obj:9: face vertex '9' is invalid"},
      {"short_face.obj", "at least 3 needed"},
      {"bad_number.obj", "bad_number.obj:2: vertex coordinate 2 = 'x'"},
  };
  for (const Bad& b : cases) {
    INFO(b.file);
    CHECK_THROWS_WITH_AS(read_surface(surface_file(b.file)), doctest::Contains(b.says), Error);
  }
  CHECK_THROWS_WITH_AS(read_surface(surface_file("truncated.stl")), doctest::Contains("expected 'endsolid'"), Error);
  // Read fine, refused as bodies: the file name and the triangle or edge in the message.
  CHECK_THROWS_WITH_AS(SurfaceShape(read_surface(surface_file("degenerate.obj")), "degenerate.obj"),
                       doctest::Contains("degenerate.obj: triangle 0"), Error);
  CHECK_THROWS_WITH_AS(SurfaceShape(read_surface(surface_file("nonmanifold.obj")), "nonmanifold.obj"),
                       doctest::Contains("non-manifold"), Error);
  CHECK_THROWS_WITH_AS(SurfaceShape(read_surface(surface_file("flipped.obj")), "flipped.obj"),
                       doctest::Contains("inconsistent orientation"), Error);
  CHECK_THROWS_WITH_AS(read_surface(surface_file("missing.stl")), doctest::Contains("cannot open"), Error);
  CHECK_THROWS_WITH_AS(read_surface("surface.ply"), doctest::Contains(".stl or .obj"), Error);
  // A binary STL whose header declares more triangles than the file holds, and an empty file.
  CHECK_THROWS_AS(parse_surface(std::string(84, '\0') + "x", SurfaceFormat::Stl, "b"), Error);
  CHECK_THROWS_WITH_AS(parse_surface(std::string(84, '\0'), SurfaceFormat::Stl, "zero"),
                       doctest::Contains("no triangles"), Error);
  CHECK_THROWS_AS(parse_surface("", SurfaceFormat::Obj, "empty"), Error);
  // A facet whose corners weld to two points (degenerate) is refused by the reader itself.
  CHECK_THROWS_WITH_AS(parse_surface("solid\nfacet\nouter loop\nvertex 0 0 0\nvertex 0 0 0\nvertex 1 0 0\n"
                                     "endloop\nendfacet\nendsolid\n", SurfaceFormat::Stl, "w.stl"),
                       doctest::Contains("w.stl:8: the triangle has two equal corners"), Error);
}
