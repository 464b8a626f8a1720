// TetraMesh::validate(): every branch (non-finite coordinates, vertex indices out of range,
// a repeated vertex, tag arrays of the wrong size, boundary faces out of range) refuses the mesh
// with a message naming the field and the entry.
#include <doctest/doctest.h>

#include <limits>
#include <string>

#include "coneflow/mesh/box.hpp"
#include "coneflow/mesh/tetra_mesh.hpp"

using namespace coneflow;

namespace {

// Two cells (12 tetrahedra, 12 vertices) with region tags and two tagged boundary faces.
TetraMesh validation_mesh() {
  TetraMesh m = box_mesh(Eigen::Vector3d::Zero(), Eigen::Vector3d(2, 1, 1), 2, 1, 1);
  m.tetrahedron_tags.assign(m.tetrahedra.size(), 1);
  m.boundary_faces = {{0, 1, 3}, {4, 5, 7}};
  m.boundary_tags = {10, 11};
  return m;
}

std::string mesh_error(const TetraMesh& m) {
  try {
    m.validate();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST_CASE("validation: TetraMesh::validate names every kind of bad entry") {
  const TetraMesh good = validation_mesh();
  REQUIRE(good.num_vertices() == 12);
  REQUIRE(good.num_tetrahedra() == 12);
  CHECK(mesh_error(good).empty());
  auto refused = [](const TetraMesh& m, const char* needle) {
    const std::string message = mesh_error(m);
    INFO("message: '", message, "'");
    CHECK(message.find(needle) != std::string::npos);
  };

  SUBCASE("non-finite coordinates") {
    for (double bad : {std::numeric_limits<double>::quiet_NaN(),
                       std::numeric_limits<double>::infinity(),
                       -std::numeric_limits<double>::infinity()}) {
      TetraMesh m = good;
      m.vertices(5, 2) = bad;
      refused(m, "TetraMesh.vertices row 5 = (");
      refused(m, "coordinates must be finite");
    }
  }
  SUBCASE("vertex indices out of range, either side") {
    TetraMesh m = good;
    m.tetrahedra[3][2] = 12;
    refused(m, "TetraMesh.tetrahedra[3][2] = 12: vertex indices must be in 0..11");
    m.tetrahedra[3][2] = -1;
    refused(m, "TetraMesh.tetrahedra[3][2] = -1");
  }
  SUBCASE("a repeated vertex (a flat tetrahedron by numbering)") {
    TetraMesh m = good;
    m.tetrahedra[7][3] = m.tetrahedra[7][0];
    refused(m, (std::string("TetraMesh.tetrahedra[7] repeats vertex ") +
                std::to_string(m.tetrahedra[7][0]))
                   .c_str());
    m = good;
    m.tetrahedra[0][2] = m.tetrahedra[0][1];
    refused(m, "TetraMesh.tetrahedra[0] repeats vertex");
  }
  SUBCASE("region tags: empty or one per tetrahedron") {
    TetraMesh m = good;
    m.tetrahedron_tags.pop_back();
    refused(m, "TetraMesh.tetrahedron_tags has 11 entries: it must be empty or have one per "
               "tetrahedron (12)");
    m.tetrahedron_tags.clear();
    CHECK(mesh_error(m).empty());
  }
  SUBCASE("boundary tags: one per boundary face") {
    TetraMesh m = good;
    m.boundary_tags.push_back(12);
    refused(m, "TetraMesh.boundary_tags has 3 entries: it must have one per boundary face (2)");
    m.boundary_tags.clear();
    refused(m, "TetraMesh.boundary_tags has 0 entries");
  }
  SUBCASE("boundary faces out of range") {
    TetraMesh m = good;
    m.boundary_faces[1][2] = 99;
    refused(m, "TetraMesh.boundary_faces[1][2] = 99: vertex indices must be in 0..11");
    m.boundary_faces[1][2] = -4;
    refused(m, "TetraMesh.boundary_faces[1][2] = -4");
  }
}
