// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Reader of Gmsh .msh version 4.1 ASCII files (tetrahedral volume meshes with tagged boundary
/// triangles).

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <fstream>
#include <istream>
#include <map>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "coneflow/core/error.hpp"
#include "coneflow/mesh/tetra_mesh.hpp"

namespace coneflow {

/// Options of read_gmsh().
struct GmshReadOptions {
  /// Inverted tetrahedra (negative volume) are an error by default (they usually mean a broken
  /// export); with true they are reoriented by swapping their vertices 1 and 2.
  bool reorient_inverted = false;
  /// A 10-node tetrahedron's mid-edge node must lie within this distance, relative to the
  /// element's longest edge, of its edge's midpoint (coneflow's P2 elements are straight-sided).
  double midpoint_tolerance = 1e-6;
};

/// What read_gmsh() returns: the mesh plus the Gmsh bookkeeping needed to map results back.
///
/// mesh.tetrahedron_tags holds the first physical tag of each tetrahedron's volume entity (the
/// entity tag if the entity has no physical tag); mesh.boundary_faces/boundary_tags hold the
/// 3- and 6-node triangles with the same rule for surface entities. Only nodes used by
/// tetrahedra become mesh vertices, in file order; 10-node tetrahedra keep their 4 vertices.
struct GmshMesh {
  TetraMesh mesh;  ///< the tetrahedra, their vertices and tagged boundary faces
  /// (dimension, physical tag) -> name, from $PhysicalNames.
  std::map<std::pair<int, int>, std::string> physical_names;
  /// Gmsh node tag of each mesh vertex.
  std::vector<long long> vertex_node_tags;
  /// Gmsh element tag of each tetrahedron.
  std::vector<long long> element_tags;
  /// Number of tetrahedra reoriented (only with GmshReadOptions::reorient_inverted).
  Index reoriented = 0;
};

namespace detail {

class GmshParser {
 public:
  GmshParser(std::istream& in, std::string source) : in_(in), source_(std::move(source)) {}

  [[noreturn]] void fail(const std::string& what) const {
    throw Error(concat(source_, ":", line_number_, ": ", what));
  }
  [[noreturn]] void fail_at(long long line, const std::string& what) const {
    throw Error(concat(source_, ":", line, ": ", what));
  }

  /// Next non-blank line split into tokens; false at end of file.
  bool next(std::vector<std::string>& tokens) {
    std::string line;
    while (std::getline(in_, line)) {
      ++line_number_;
      tokens.clear();
      std::size_t i = 0;
      while (i < line.size()) {
        while (i < line.size() && is_space(line[i])) ++i;
        if (i >= line.size()) break;
        std::size_t j = i;
        if (line[i] == '"') {  // quoted name, may contain spaces
          j = line.find('"', i + 1);
          if (j == std::string::npos) fail("unterminated quoted string");
          ++j;
        } else {
          while (j < line.size() && !is_space(line[j])) ++j;
        }
        tokens.push_back(line.substr(i, j - i));
        i = j;
      }
      if (!tokens.empty()) return true;
    }
    return false;
  }

  /// Next line inside section `section`; end of file is an error.
  void require(std::vector<std::string>& tokens, const char* section, const char* expecting) {
    if (!next(tokens))
      fail(concat("unexpected end of file in section $", section, " (expecting ", expecting, ")"));
    if (tokens[0].size() > 0 && tokens[0][0] == '$')
      fail(concat("found '", tokens[0], "' inside section $", section, " while expecting ",
                  expecting, " (section too short)"));
  }

  void expect_count(const std::vector<std::string>& tokens, std::size_t min, std::size_t max,
                    const char* what) const {
    if (tokens.size() < min || tokens.size() > max)
      fail(concat(what, ": found ", tokens.size(), " fields, expected ",
                  min == max ? concat(min) : concat(min, " to ", max)));
  }

  long long integer(const std::string& token, const char* what) const {
    long long v = 0;
    const char* end = token.data() + token.size();
    const auto r = std::from_chars(token.data(), end, v);
    if (r.ec != std::errc() || r.ptr != end)
      fail(concat(what, " = '", token, "' is not an integer"));
    return v;
  }
  long long count(const std::string& token, const char* what) const {
    const long long v = integer(token, what);
    if (v < 0) fail(concat(what, " = ", v, " must be >= 0"));
    return v;
  }
  double real(const std::string& token, const char* what) const {
    double v = 0;
    const char* end = token.data() + token.size();
    const auto r = std::from_chars(token.data(), end, v);
    if (r.ec != std::errc() || r.ptr != end) fail(concat(what, " = '", token, "' is not a number"));
    if (!std::isfinite(v)) fail(concat(what, " = ", token, " is not finite"));
    return v;
  }

  void end_section(const char* section) {
    std::vector<std::string> t;
    if (!next(t)) fail(concat("unexpected end of file: missing $End", section));
    if (t.size() != 1 || t[0] != std::string("$End") + section)
      fail(concat("expected $End", section, ", found '", t[0], "' (section longer than its counts)"));
  }

  long long line() const { return line_number_; }

 private:
  static bool is_space(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n'; }
  std::istream& in_;
  std::string source_;
  long long line_number_ = 0;
};

struct GmshElement {
  long long tag;
  long long line;
  int entity_dim;
  long long entity_tag;
  std::vector<long long> nodes;
};

}  // namespace detail

/// Parses a Gmsh 4.1 ASCII mesh from a stream. `source` names the input in error messages.
///
/// Reads $MeshFormat (must be 4.1, ASCII), $PhysicalNames, $Entities, $Nodes and $Elements; other
/// sections are skipped. Element types 4 (4-node tet), 11 (10-node tet), 2 (3-node triangle) and
/// 9 (6-node triangle) are used; other element types are ignored. Every malformed input throws
/// Error as "<source>:<line>: <what was wrong>"; inverted tetrahedra throw with their element tag
/// unless options.reorient_inverted; degenerate (zero-volume) ones always throw.
inline GmshMesh parse_gmsh(std::istream& in, const GmshReadOptions& options = {},
                           const std::string& source = "<gmsh>") {
  using detail::concat;
  detail::GmshParser p(in, source);
  GmshMesh out;
  std::vector<std::string> t;
  bool have_format = false, have_nodes = false, have_elements = false, have_entities = false;
  // Physical tags of surface (dim 2) and volume (dim 3) entities.
  std::map<std::pair<int, long long>, std::vector<long long>> entity_physicals;
  std::unordered_map<long long, std::size_t> node_index;  // node tag -> position in node_xyz
  std::vector<Eigen::Vector3d> node_xyz;
  std::vector<long long> node_tags;
  std::vector<detail::GmshElement> tets, tris;

  while (p.next(t)) {
    const std::string head = t[0];
    if (head.empty() || head[0] != '$' || t.size() != 1)
      p.fail(concat("expected a section header such as $MeshFormat, found '", head, "'"));
    const std::string name = head.substr(1);
    if (name == "MeshFormat") {
      p.require(t, "MeshFormat", "'version file-type data-size'");
      p.expect_count(t, 3, 3, "$MeshFormat line");
      if (t[0] != "4.1")
        p.fail(concat("mesh format version ", t[0], " is not supported: only 4.1 is (gmsh -format msh41)"));
      if (t[1] != "0")
        p.fail(concat("file-type ", t[1], " is not supported: only ASCII (0) is (gmsh -bin 0)"));
      p.end_section("MeshFormat");
      have_format = true;
      continue;
    }
    if (!have_format) p.fail(concat("section ", head, " before $MeshFormat"));
    if (name == "PhysicalNames") {
      p.require(t, "PhysicalNames", "the number of names");
      p.expect_count(t, 1, 1, "$PhysicalNames count line");
      const long long n = p.count(t[0], "numPhysicalNames");
      for (long long i = 0; i < n; ++i) {
        p.require(t, "PhysicalNames", "'dimension physicalTag \"name\"'");
        p.expect_count(t, 3, 3, "physical name line");
        const long long dim = p.integer(t[0], "physical name dimension");
        const long long tag = p.integer(t[1], "physical tag");
        if (dim < 0 || dim > 3) p.fail(concat("physical name dimension = ", dim, " must be 0..3"));
        std::string nm = t[2];
        if (nm.size() >= 2 && nm.front() == '"' && nm.back() == '"') nm = nm.substr(1, nm.size() - 2);
        out.physical_names[{static_cast<int>(dim), static_cast<int>(tag)}] = nm;
      }
      p.end_section("PhysicalNames");
    } else if (name == "Entities") {
      if (have_entities) p.fail("a second $Entities section");
      have_entities = true;
      p.require(t, "Entities", "'numPoints numCurves numSurfaces numVolumes'");
      p.expect_count(t, 4, 4, "$Entities count line");
      long long counts[4];
      for (int d = 0; d < 4; ++d) counts[d] = p.count(t[static_cast<std::size_t>(d)], "entity count");
      for (int d = 0; d < 4; ++d)
        for (long long i = 0; i < counts[d]; ++i) {
          p.require(t, "Entities", d == 0 ? "a point entity" : "a curve/surface/volume entity");
          // point: tag x y z nphys phys...; others: tag 6 bounds nphys phys... nbound bound...
          const std::size_t first_phys = d == 0 ? 5 : 8;
          if (t.size() < first_phys)
            p.fail(concat("entity line has ", t.size(), " fields, expected at least ", first_phys));
          const long long tag = p.integer(t[0], "entity tag");
          for (std::size_t k = 1; k + 1 < first_phys; ++k) p.real(t[k], "entity coordinate");
          const long long nphys = p.count(t[first_phys - 1], "numPhysicalTags");
          if (static_cast<long long>(t.size()) < static_cast<long long>(first_phys) + nphys)
            p.fail(concat("entity ", tag, " announces ", nphys, " physical tags but the line has only ",
                          static_cast<long long>(t.size()) - static_cast<long long>(first_phys)));
          std::vector<long long> phys;
          for (long long k = 0; k < nphys; ++k)
            phys.push_back(p.integer(t[first_phys + static_cast<std::size_t>(k)], "physical tag"));
          std::size_t used = first_phys + static_cast<std::size_t>(nphys);
          if (d > 0) {
            if (t.size() <= used) p.fail(concat("entity ", tag, ": missing numBounding count"));
            const long long nb = p.count(t[used], "numBounding");
            if (static_cast<long long>(t.size()) != static_cast<long long>(used) + 1 + nb)
              p.fail(concat("entity ", tag, " announces ", nb, " bounding entities but the line has ",
                            static_cast<long long>(t.size()) - static_cast<long long>(used) - 1));
            for (std::size_t k = used + 1; k < t.size(); ++k) p.integer(t[k], "bounding entity tag");
          } else if (t.size() != used) {
            p.fail(concat("point entity ", tag, " has ", t.size() - used, " extra fields"));
          }
          if (d >= 2) entity_physicals[{d, tag}] = std::move(phys);
        }
      p.end_section("Entities");
    } else if (name == "Nodes") {
      if (have_nodes) p.fail("a second $Nodes section");
      have_nodes = true;
      p.require(t, "Nodes", "'numEntityBlocks numNodes minNodeTag maxNodeTag'");
      p.expect_count(t, 4, 4, "$Nodes header");
      const long long blocks = p.count(t[0], "numEntityBlocks");
      const long long total = p.count(t[1], "numNodes");
      long long seen = 0;
      for (long long b = 0; b < blocks; ++b) {
        p.require(t, "Nodes", "'entityDim entityTag parametric numNodesInBlock'");
        p.expect_count(t, 4, 4, "node block header");
        const long long dim = p.integer(t[0], "entityDim");
        if (dim < 0 || dim > 3) p.fail(concat("entityDim = ", dim, " must be 0..3"));
        p.integer(t[1], "entityTag");
        const long long parametric = p.integer(t[2], "parametric");
        if (parametric != 0 && parametric != 1) p.fail(concat("parametric = ", parametric, " must be 0 or 1"));
        const long long n = p.count(t[3], "numNodesInBlock");
        if (seen + n > total)
          p.fail(concat("node blocks hold more than the ", total, " nodes announced in the header"));
        for (long long i = 0; i < n; ++i) {
          p.require(t, "Nodes", "a node tag");
          p.expect_count(t, 1, 1, "node tag line");
          const long long tag = p.integer(t[0], "node tag");
          if (tag <= 0) p.fail(concat("node tag = ", tag, " must be > 0"));
          if (!node_index.emplace(tag, node_tags.size()).second)
            p.fail(concat("node tag ", tag, " appears twice"));
          node_tags.push_back(tag);
        }
        const std::size_t want = parametric ? static_cast<std::size_t>(3 + dim) : 3;
        for (long long i = 0; i < n; ++i) {
          p.require(t, "Nodes", "node coordinates 'x y z'");
          p.expect_count(t, want, want, "node coordinate line");
          node_xyz.emplace_back(p.real(t[0], "x"), p.real(t[1], "y"), p.real(t[2], "z"));
        }
        seen += n;
      }
      if (seen != total)
        p.fail(concat("node blocks hold ", seen, " nodes but the header announced ", total));
      p.end_section("Nodes");
    } else if (name == "Elements") {
      if (have_elements) p.fail("a second $Elements section");
      have_elements = true;
      p.require(t, "Elements", "'numEntityBlocks numElements minElementTag maxElementTag'");
      p.expect_count(t, 4, 4, "$Elements header");
      const long long blocks = p.count(t[0], "numEntityBlocks");
      const long long total = p.count(t[1], "numElements");
      long long seen = 0;
      for (long long b = 0; b < blocks; ++b) {
        p.require(t, "Elements", "'entityDim entityTag elementType numElementsInBlock'");
        p.expect_count(t, 4, 4, "element block header");
        const long long dim = p.integer(t[0], "entityDim");
        if (dim < 0 || dim > 3) p.fail(concat("entityDim = ", dim, " must be 0..3"));
        const long long entity = p.integer(t[1], "entityTag");
        const long long type = p.integer(t[2], "elementType");
        const long long n = p.count(t[3], "numElementsInBlock");
        if (seen + n > total)
          p.fail(concat("element blocks hold more than the ", total, " elements announced"));
        const int nodes = type == 4 ? 4 : type == 11 ? 10 : type == 2 ? 3 : type == 9 ? 6 : -1;
        const int expected_dim = (type == 4 || type == 11) ? 3 : 2;
        if (nodes > 0 && dim != expected_dim)
          p.fail(concat("element type ", type, " in a block of entity dimension ", dim,
                        ": it must be ", expected_dim));
        for (long long i = 0; i < n; ++i) {
          p.require(t, "Elements", "'elementTag nodeTag...'");
          if (nodes < 0) continue;  // element type we do not use (points, lines, ...)
          p.expect_count(t, static_cast<std::size_t>(nodes) + 1, static_cast<std::size_t>(nodes) + 1,
                         concat("element of type ", type, " line").c_str());
          detail::GmshElement e{p.integer(t[0], "element tag"), p.line(), static_cast<int>(dim),
                                entity, {}};
          for (int k = 1; k <= nodes; ++k) e.nodes.push_back(p.integer(t[static_cast<std::size_t>(k)], "node tag"));
          (expected_dim == 3 ? tets : tris).push_back(std::move(e));
        }
        seen += n;
      }
      if (seen != total)
        p.fail(concat("element blocks hold ", seen, " elements but the header announced ", total));
      p.end_section("Elements");
    } else {
      // Unknown section: skip to its end marker.
      const std::string end = "$End" + name;
      const long long start = p.line();
      bool closed = false;
      while (p.next(t))
        if (t[0] == end) {
          closed = true;
          break;
        }
      if (!closed) p.fail_at(start, concat("section ", head, " is never closed by ", end));
    }
  }
  if (!have_format) p.fail("no $MeshFormat section (not a Gmsh file?)");
  if (!have_nodes) p.fail("no $Nodes section");
  if (!have_elements) p.fail("no $Elements section");
  if (tets.empty()) p.fail("the file has no tetrahedra (element types 4 or 11)");

  auto lookup = [&](const detail::GmshElement& e, long long tag) -> std::size_t {
    const auto it = node_index.find(tag);
    if (it == node_index.end())
      p.fail_at(e.line, concat("element ", e.tag, " references node ", tag,
                               ", which is not in $Nodes"));
    return it->second;
  };
  auto region_tag = [&](int dim, long long entity) -> Index {
    const auto it = entity_physicals.find({dim, entity});
    const long long v = (it != entity_physicals.end() && !it->second.empty()) ? it->second[0] : entity;
    return static_cast<Index>(v);
  };
  // Vertices: nodes used as tetrahedron vertices, in file order.
  std::vector<char> used(node_xyz.size(), 0);
  for (const auto& e : tets)
    for (int k = 0; k < 4; ++k) used[lookup(e, e.nodes[static_cast<std::size_t>(k)])] = 1;
  std::vector<Index> vertex_of(node_xyz.size(), -1);
  Index nv = 0;
  for (std::size_t i = 0; i < node_xyz.size(); ++i)
    if (used[i]) vertex_of[i] = nv++;
  out.mesh.vertices.resize(nv, 3);
  out.vertex_node_tags.resize(static_cast<std::size_t>(nv));
  for (std::size_t i = 0; i < node_xyz.size(); ++i)
    if (used[i]) {
      out.mesh.vertices.row(vertex_of[i]) = node_xyz[i].transpose();
      out.vertex_node_tags[static_cast<std::size_t>(vertex_of[i])] = node_tags[i];
    }
  static constexpr int edges[6][2] = {{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {2, 3}};
  for (const auto& e : tets) {
    std::array<Index, 4> tet{};
    Eigen::Vector3d x[4];
    for (int k = 0; k < 4; ++k) {
      const std::size_t i = lookup(e, e.nodes[static_cast<std::size_t>(k)]);
      tet[k] = vertex_of[i];
      x[k] = node_xyz[i];
    }
    for (int k = 0; k < 4; ++k)
      for (int j = 0; j < k; ++j)
        if (tet[k] == tet[j])
          p.fail_at(e.line, concat("tetrahedron ", e.tag, " repeats node ", e.nodes[static_cast<std::size_t>(k)]));
    double longest = 0;
    for (const auto& ed : edges) longest = std::max(longest, (x[ed[0]] - x[ed[1]]).norm());
    if (e.nodes.size() == 10) {
      // Match each mid-node to an edge midpoint by position (independent of the node order).
      bool matched[6] = {false, false, false, false, false, false};
      for (int k = 4; k < 10; ++k) {
        const Eigen::Vector3d m = node_xyz[lookup(e, e.nodes[static_cast<std::size_t>(k)])];
        int hit = -1;
        for (int ed = 0; ed < 6; ++ed)
          if (!matched[ed] && (m - 0.5 * (x[edges[ed][0]] + x[edges[ed][1]])).norm() <=
                                  options.midpoint_tolerance * longest)
            hit = ed;
        if (hit < 0)
          p.fail_at(e.line, concat("10-node tetrahedron ", e.tag, ": node ", e.nodes[static_cast<std::size_t>(k)],
                                   " at (", m.transpose(), ") is not at an edge midpoint",
                                   " (curved elements are not supported)"));
        matched[hit] = true;
      }
    }
    const double vol = signed_volume(x[0], x[1], x[2], x[3]);
    if (std::abs(vol) <= 1e-12 * longest * longest * longest)
      p.fail_at(e.line, concat("tetrahedron ", e.tag, " is degenerate: volume ", vol, " [m^3]"));
    if (vol < 0) {
      if (!options.reorient_inverted)
        p.fail_at(e.line, concat("tetrahedron ", e.tag, " is inverted: volume ", vol,
                                 " [m^3] < 0 (set GmshReadOptions::reorient_inverted to fix)"));
      std::swap(tet[1], tet[2]);
      ++out.reoriented;
    }
    out.mesh.tetrahedra.push_back(tet);
    out.mesh.tetrahedron_tags.push_back(region_tag(3, e.entity_tag));
    out.element_tags.push_back(e.tag);
  }
  for (const auto& e : tris) {
    std::array<Index, 3> f{};
    for (int k = 0; k < 3; ++k) {
      const std::size_t i = lookup(e, e.nodes[static_cast<std::size_t>(k)]);
      if (vertex_of[i] < 0)
        p.fail_at(e.line, concat("triangle ", e.tag, " uses node ", e.nodes[static_cast<std::size_t>(k)],
                                 ", which is not a vertex of any tetrahedron"));
      f[k] = vertex_of[i];
    }
    out.mesh.boundary_faces.push_back(f);
    out.mesh.boundary_tags.push_back(region_tag(2, e.entity_tag));
  }
  return out;
}

/// Reads a Gmsh 4.1 ASCII file; see parse_gmsh(). Throws Error if the file cannot be opened.
inline GmshMesh read_gmsh(const std::string& path, const GmshReadOptions& options = {}) {
  std::ifstream in(path);
  if (!in) throw Error(detail::concat("cannot open Gmsh file '", path, "'"));
  return parse_gmsh(in, options, path);
}

}  // namespace coneflow
