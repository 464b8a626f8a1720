// Tests of the mesh layer: container, quality, P2 numbering, boundary faces, box, Gmsh reader.
#include <doctest/doctest.h>

#include <map>
#include <random>
#include <set>
#include <sstream>

#include "coneflow/fem/face_load.hpp"
#include "coneflow/mesh/boundary_faces.hpp"
#include "coneflow/mesh/box.hpp"
#include "coneflow/mesh/gmsh_reader.hpp"
#include "coneflow/mesh/mesh_quality.hpp"
#include "coneflow/mesh/p2_numbering.hpp"
#include "coneflow/mesh/tetra_mesh.hpp"

using namespace coneflow;

TEST_CASE("box mesh: volume, orientation, conformity, tags") {
  const Eigen::Vector3d lo(-1.0, 0.5, 2.0), hi(2.0, 1.5, 2.8);
  const TetraMesh m = box_mesh(lo, hi, 3, 2, 4);
  CHECK_NOTHROW(m.validate());
  CHECK(m.num_vertices() == 4 * 3 * 5);
  CHECK(m.num_tetrahedra() == 6 * 3 * 2 * 4);
  const MeshQuality q = mesh_quality(m);
  CHECK(q.min_volume > 0);
  // Box volume 3 * 1 * 0.8 = 2.4; summing 144 positive volumes loses a few ulps only.
  CHECK(q.total_volume == doctest::Approx(2.4).epsilon(1e-13));
  // Kuhn tetrahedra of a cube have dihedral angles 45, 60 and 90 degrees; stretching the cells
  // changes them, so only check the bounds are sane (strictly inside (0, 180)).
  CHECK(q.min_dihedral > 10);
  CHECK(q.max_dihedral < 170);
  // Conformity: every face is shared by exactly 1 (boundary) or 2 (interior) tetrahedra and the
  // boundary faces tile the box surface: 2 triangles per boundary cell face.
  std::map<std::array<Index, 3>, int> faces;
  for (const auto& t : m.tetrahedra)
    for (const auto& lf : kTetrahedronFaces) {
      std::array<Index, 3> k = {t[lf[0]], t[lf[1]], t[lf[2]]};
      std::sort(k.begin(), k.end());
      ++faces[k];
    }
  int boundary = 0;
  for (const auto& [k, n] : faces) {
    CHECK((n == 1 || n == 2));
    boundary += n == 1;
  }
  const int expected_boundary = 2 * 2 * (3 * 2 + 2 * 4 + 3 * 4);
  CHECK(boundary == expected_boundary);
  CHECK(m.boundary_faces.size() == static_cast<std::size_t>(expected_boundary));
  // Tags: the area per side equals the side's area; faces lie on their side.
  std::map<Index, double> area;
  for (std::size_t f = 0; f < m.boundary_faces.size(); ++f) {
    const auto& v = m.boundary_faces[f];
    const Eigen::Vector3d a = m.vertices.row(v[0]), b = m.vertices.row(v[1]), c = m.vertices.row(v[2]);
    area[m.boundary_tags[f]] += 0.5 * (b - a).cross(c - a).norm();
    const Index tag = m.boundary_tags[f];
    REQUIRE(tag >= 1);
    REQUIRE(tag <= 6);
    const int d = (tag - 1) / 2;
    const double plane = tag % 2 ? lo(d) : hi(d);
    CHECK(a(d) == plane);
    CHECK(b(d) == plane);
    CHECK(c(d) == plane);
  }
  CHECK(area[kBoxXMin] == doctest::Approx(0.8));
  CHECK(area[kBoxXMax] == doctest::Approx(0.8));
  CHECK(area[kBoxYMin] == doctest::Approx(2.4));
  CHECK(area[kBoxZMax] == doctest::Approx(3.0));
  // Extracted boundary faces are outward: the divergence theorem on x gives the volume,
  // sum over faces of (centroid . n) area / 3 = V.
  double flux = 0;
  for (const BoundaryFace& f : extract_boundary_faces(m)) {
    const Eigen::Vector3d a = m.vertices.row(f.vertices[0]), b = m.vertices.row(f.vertices[1]),
                          c = m.vertices.row(f.vertices[2]);
    flux += ((a + b + c) / 3).dot(0.5 * (b - a).cross(c - a)) / 3;
    CHECK(f.tag >= 1);
  }
  CHECK(flux == doctest::Approx(2.4));
  CHECK_THROWS_AS(box_mesh(lo, hi, 0, 1, 1), Error);
  CHECK_THROWS_AS(box_mesh(hi, lo, 1, 1, 1), Error);
}

TEST_CASE("face table: face f omits vertex f, normals point outward, fem's face nodes use it") {
  // A positively oriented, deliberately irregular tetrahedron.
  const Eigen::Vector3d p[4] = {{0, 0, 0}, {2, 0.1, 0}, {0.3, 1.5, 0.2}, {0.1, 0.4, 1.2}};
  REQUIRE((p[1] - p[0]).cross(p[2] - p[0]).dot(p[3] - p[0]) > 0);
  for (int f = 0; f < 4; ++f) {
    const auto& v = kTetrahedronFaces[f];
    for (int i = 0; i < 3; ++i) CHECK(v[i] != f);
    const Eigen::Vector3d n = (p[v[1]] - p[v[0]]).cross(p[v[2]] - p[v[0]]);
    CHECK(n.dot(p[v[0]] - p[f]) > 0);  // away from the opposite vertex
    const auto linear = tet_face_nodes<P1P0>(f);
    const auto quadratic = tet_face_nodes<P2P1>(f);
    for (int i = 0; i < 3; ++i) {
      CHECK(linear[i] == v[i]);
      CHECK(quadratic[i] == v[i]);
    }
  }
}

TEST_CASE("P2 numbering: unique edges, shared mid-nodes, midpoints") {
  const TetraMesh m = box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1), 2, 2, 2);
  const P2Numbering p2 = p2_numbering(m);
  // Edges of a Kuhn-split n^3 grid: axis edges 3 n (n+1)^2, face diagonals 3 n^2 (n+1),
  // body diagonals n^3: for n = 2: 54 + 36 + 8 = 98.
  CHECK(p2.edges.size() == 98);
  CHECK(p2.num_nodes() == 27 + 98);
  const auto x = p2_node_coordinates(m, p2);
  std::set<std::array<Index, 2>> unique(p2.edges.begin(), p2.edges.end());
  CHECK(unique.size() == p2.edges.size());
  for (std::size_t t = 0; t < m.tetrahedra.size(); ++t)
    for (int e = 0; e < 6; ++e) {
      const Index node = p2.element_nodes[t][4 + e];
      const auto& le = kTetrahedronEdges[e];
      const Eigen::RowVector3d mid =
          0.5 * (m.vertices.row(m.tetrahedra[t][le[0]]) + m.vertices.row(m.tetrahedra[t][le[1]]));
      CHECK((x.row(node) - mid).norm() == 0);
    }
  // Deterministic and independent of the element order.
  TetraMesh shuffled = m;
  std::reverse(shuffled.tetrahedra.begin(), shuffled.tetrahedra.end());
  CHECK(p2_numbering(shuffled).edges == p2.edges);
}

TEST_CASE("orientation fix and quality of a regular tetrahedron") {
  TetraMesh m;
  m.vertices.resize(4, 3);
  m.vertices << 1, 1, 1, 1, -1, -1, -1, 1, -1, -1, -1, 1;  // regular tetrahedron
  m.tetrahedra = {{0, 1, 2, 3}};
  const double v0 = tetra_volume(m, 0);
  const Index flipped = fix_orientation(m);
  CHECK(flipped == (v0 < 0 ? 1 : 0));
  CHECK(tetra_volume(m, 0) == doctest::Approx(8.0 / 3.0));  // edge 2 sqrt 2: a^3 / (6 sqrt 2)
  const MeshQuality q = mesh_quality(m);
  CHECK(q.min_dihedral == doctest::Approx(std::acos(1.0 / 3.0) * 180 / 3.14159265358979323846));
  CHECK(q.max_dihedral == doctest::Approx(70.528779365509308));
  m.tetrahedra[0][3] = 7;
  CHECK_THROWS_AS(m.validate(), Error);
  // Non-manifold: three tetrahedra on one face.
  TetraMesh nm;
  nm.vertices.resize(6, 3);
  nm.vertices << 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, -1, 0.2, 0.2, 1;
  nm.tetrahedra = {{0, 1, 2, 3}, {0, 2, 1, 4}, {0, 1, 2, 5}};
  CHECK_THROWS_WITH_AS(extract_boundary_faces(nm), doctest::Contains("shared by 3"), Error);
}

namespace {

// A valid Gmsh 4.1 file: two tetrahedra (tags 3, 4) in volume 1 (physical 20), one triangle in
// surface 1 (physical 10), an unused node 6 and a point element that must be ignored.
const std::vector<std::string> kValidMsh = {
    "$MeshFormat",                    // 1
    "4.1 0 8",                        // 2
    "$EndMeshFormat",                 // 3
    "$PhysicalNames",                 // 4
    "2",                              // 5
    "2 10 \"bottom face\"",           // 6
    "3 20 \"soil\"",                  // 7
    "$EndPhysicalNames",              // 8
    "$Entities",                      // 9
    "0 0 1 1",                        // 10
    "1 0 0 0 1 1 0 1 10 0",           // 11
    "1 0 0 0 1 1 1 1 20 1 1",         // 12
    "$EndEntities",                   // 13
    "$Nodes",                         // 14
    "2 6 1 6",                        // 15
    "0 1 0 1",                        // 16
    "6",                              // 17
    "5 5 5",                          // 18
    "3 1 0 5",                        // 19
    "1",                              // 20
    "2",                              // 21
    "3",                              // 22
    "4",                              // 23
    "5",                              // 24
    "0 0 0",                          // 25
    "1 0 0",                          // 26
    "0 1 0",                          // 27
    "0 0 1",                          // 28
    "1 1 1",                          // 29
    "$EndNodes",                      // 30
    "$Elements",                      // 31
    "3 4 1 4",                        // 32
    "0 1 15 1",                       // 33
    "1 6",                            // 34
    "2 1 2 1",                        // 35
    "2 1 2 3",                        // 36
    "3 1 4 2",                        // 37
    "3 1 2 3 4",                      // 38
    "4 2 3 4 5",                      // 39
    "$EndElements",                   // 40
};

std::string join(const std::vector<std::string>& lines) {
  std::string s;
  for (const auto& l : lines) s += l + "\n";
  return s;
}

GmshMesh parse(const std::string& text, const GmshReadOptions& o = {}) {
  std::istringstream in(text);
  return parse_gmsh(in, o, "test.msh");
}

std::vector<std::string> with_line(int line, const std::string& replacement) {
  auto l = kValidMsh;
  l[static_cast<std::size_t>(line - 1)] = replacement;
  return l;
}

}  // namespace

TEST_CASE("gmsh reader: a valid 4.1 file") {
  const GmshMesh g = parse(join(kValidMsh));
  CHECK(g.mesh.num_vertices() == 5);  // node 6 is not used by a tetrahedron
  CHECK(g.mesh.num_tetrahedra() == 2);
  CHECK(g.element_tags == std::vector<long long>{3, 4});
  CHECK(g.vertex_node_tags == std::vector<long long>{1, 2, 3, 4, 5});
  CHECK(g.mesh.tetrahedron_tags == std::vector<Index>{20, 20});
  REQUIRE(g.mesh.boundary_faces.size() == 1);
  CHECK(g.mesh.boundary_tags[0] == 10);
  CHECK(g.physical_names.at({2, 10}) == "bottom face");
  CHECK(g.physical_names.at({3, 20}) == "soil");
  CHECK(g.mesh.vertices(4, 0) == 1.0);
  CHECK(tetra_volume(g.mesh, 1) == doctest::Approx(1.0 / 3.0));
  // Tags reach the boundary-face extraction.
  int tagged = 0;
  for (const auto& f : extract_boundary_faces(g.mesh)) tagged += f.tag == 10;
  CHECK(tagged == 1);
  // Windows line endings are accepted.
  std::string crlf;
  for (const auto& l : kValidMsh) crlf += l + "\r\n";
  CHECK(parse(crlf).mesh.num_tetrahedra() == 2);
}

TEST_CASE("gmsh reader: 10-node tetrahedra keep their vertices, mid-nodes checked") {
  // Gmsh's 10-node order has nodes 8, 9 on edges 2-3 and 1-3 (0-based); the reader matches
  // mid-nodes by position, so it accepts any order of the 6 mid-nodes.
  const std::string text = join({"$MeshFormat", "4.1 0 8", "$EndMeshFormat", "$Nodes",
                                 "1 10 1 10", "3 1 0 10", "1", "2", "3", "4", "5", "6", "7",
                                 "8", "9", "10", "0 0 0", "2 0 0", "0 2 0", "0 0 2", "1 0 0",
                                 "1 1 0", "0 1 0", "0 0 1", "0 1 1", "1 0 1", "$EndNodes",
                                 "$Elements", "1 1 1 1", "3 1 11 1", "7 1 2 3 4 5 6 7 8 9 10",
                                 "$EndElements"});
  const GmshMesh g = parse(text);
  CHECK(g.mesh.num_vertices() == 4);
  CHECK(tetra_volume(g.mesh, 0) == doctest::Approx(8.0 / 6.0));
  // Move mid-node 6 (line 22: "1 1 0", midpoint of 1-2) off its edge: curved, rejected.
  std::string curved = text;
  curved.replace(curved.find("1 1 0\n"), 6, "1 1.2 0\n");
  CHECK_THROWS_WITH_AS(parse(curved), doctest::Contains("test.msh:31: 10-node tetrahedron 7"), Error);
}

TEST_CASE("gmsh reader: malformed files throw Error with the line number") {
  struct Case {
    std::string text;
    std::string expected;  // substring of the message, includes "test.msh:<line>:"
  };
  auto without = [](int line) {
    auto l = kValidMsh;
    l.erase(l.begin() + (line - 1));
    return join(l);
  };
  auto plus = [](const std::string& extra) { return join(kValidMsh) + extra; };
  const std::vector<Case> cases = {
      {join(with_line(2, "2.2 0 8")), "test.msh:2: mesh format version 2.2"},
      {join(with_line(2, "4.1 1 8")), "test.msh:2: file-type 1"},
      {join(with_line(15, "2 6 1")), "test.msh:15: $Nodes header: found 3 fields"},
      {join(with_line(26, "1 abc 0")), "test.msh:26: y = 'abc' is not a number"},
      {join(with_line(28, "0 0 nan")), "test.msh:28: z = nan is not finite"},
      {without(30), "test.msh:30: expected $EndNodes, found '$Elements'"},
      {join(with_line(39, "4 2 3 4 7")), "test.msh:39: element 4 references node 7"},
      {join(with_line(38, "3 1 3 2 4")), "test.msh:38: tetrahedron 3 is inverted"},
      {join(with_line(15, "2 7 1 6")), "test.msh:29: node blocks hold 6 nodes but the header announced 7"},
      {join(with_line(39, "4 2 3 4")), "test.msh:39: element of type 4 line: found 4 fields"},
      {join(with_line(39, "4 2 3 3 5")), "test.msh:39: tetrahedron 4 repeats node 3"},
      {join(with_line(39, "4 2 3 4 4")), "test.msh:39: tetrahedron 4 repeats node 4"},
      {join(with_line(12, "1 0 0 0 1 1 1 5 20 1 1")), "test.msh:12: entity 1 announces 5 physical tags"},
      {join(with_line(21, "1")), "test.msh:21: node tag 1 appears twice"},
      {join(with_line(37, "3 1 4 3")), "test.msh:37: element blocks hold more than the 4 elements"},
      {[] {
         auto l = with_line(37, "3 1 4 3");
         l[31] = "3 5 1 5";
         return join(l);
       }(),
       "test.msh:40: found '$EndElements' inside section $Elements"},
      {join(with_line(1, "MeshFormat")), "test.msh:1: expected a section header"},
      {plus("$Foo\nbar\n"), "test.msh:41: section $Foo is never closed by $EndFoo"},
      {join(with_line(6, "2 10 \"bottom face")), "test.msh:6: unterminated quoted string"},
      {join(with_line(37, "3 1 4 -2")), "test.msh:37: numElementsInBlock = -2 must be >= 0"},
      {join(with_line(37, "2 1 4 2")), "test.msh:37: element type 4 in a block of entity dimension 2"},
      {join(with_line(32, "3 99999999999999999999 1 4")), "test.msh:32: numElements = '99999999999999999999' is not an integer"},
      {"", "test.msh:0: no $MeshFormat section"},
  };
  for (const Case& c : cases) {
    CAPTURE(c.expected);
    CHECK_THROWS_WITH_AS(parse(c.text), doctest::Contains(c.expected.c_str()), Error);
  }
  // The inverted element is accepted with the reorient option, and fixed.
  GmshReadOptions o;
  o.reorient_inverted = true;
  const GmshMesh g = parse(join(with_line(38, "3 1 3 2 4")), o);
  CHECK(g.reoriented == 1);
  CHECK(tetra_volume(g.mesh, 0) > 0);
  CHECK_THROWS_WITH_AS(read_gmsh("/nonexistent/x.msh"), doctest::Contains("cannot open"), Error);
}

TEST_CASE("gmsh reader never crashes on truncated or mutated input") {
  // Every proper prefix (by lines) is invalid and must throw Error, nothing else.
  for (std::size_t n = 0; n < kValidMsh.size(); ++n) {
    const std::vector<std::string> prefix(kValidMsh.begin(), kValidMsh.begin() + static_cast<long>(n));
    CHECK_THROWS_AS(parse(join(prefix)), Error);
  }
  // Random byte mutations: either a valid parse or an Error (fixed seed: reproducible).
  std::mt19937 gen(12345);
  const std::string base = join(kValidMsh);
  int errors = 0, parsed = 0;
  for (int trial = 0; trial < 400; ++trial) {
    std::string s = base;
    const int edits = 1 + static_cast<int>(gen() % 4);
    for (int e = 0; e < edits; ++e) s[gen() % s.size()] = static_cast<char>(gen() % 256);
    try {
      const GmshMesh g = parse(s);
      g.mesh.validate();
      ++parsed;
    } catch (const Error&) {
      ++errors;
    }
  }
  CHECK(errors + parsed == 400);
  CHECK(errors > 100);  // most mutations break the file
}
