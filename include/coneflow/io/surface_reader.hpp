// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Readers of triangulated surfaces: STL (ASCII and binary) and Wavefront OBJ, into a
/// SurfaceMesh with shared vertices. Every malformed input is a coneflow::Error naming the
/// source, the line (text) or triangle (binary) and what is allowed; never a crash.

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "coneflow/core/error.hpp"
#include "coneflow/core/types.hpp"
#include "coneflow/mesh/surface_mesh.hpp"

namespace coneflow {

/// The file formats of parse_surface().
enum class SurfaceFormat {
  Stl,  ///< STL, ASCII or binary (told apart by the binary size rule, then "solid")
  Obj,  ///< Wavefront OBJ: `v` and `f` lines (polygons fan-triangulated), the rest ignored
};

namespace detail {

/// Collects triangles given by corner coordinates, welding corners with bitwise equal
/// coordinates into one vertex (STL stores every triangle's corners separately; writers repeat
/// the same numbers for a shared corner, so exact equality is the right test).
class SurfaceBuilder {
 public:
  Index vertex(const Eigen::Vector3d& x) {
    const std::array<double, 3> key{x[0] == 0 ? 0.0 : x[0], x[1] == 0 ? 0.0 : x[1],
                                    x[2] == 0 ? 0.0 : x[2]};  // -0 == 0
    const auto [it, fresh] = index_.emplace(key, static_cast<Index>(vertices_.size()));
    if (fresh) vertices_.push_back(x);
    return it->second;
  }
  void triangle(Index a, Index b, Index c) { triangles_.push_back({a, b, c}); }
  void add_vertex(const Eigen::Vector3d& x) { vertices_.push_back(x); }  // OBJ: no welding
  Index size() const { return static_cast<Index>(vertices_.size()); }
  SurfaceMesh finish() const {
    SurfaceMesh m;
    m.vertices.resize(static_cast<Index>(vertices_.size()), 3);
    for (std::size_t i = 0; i < vertices_.size(); ++i)
      m.vertices.row(static_cast<Index>(i)) = vertices_[i].transpose();
    m.triangles.resize(static_cast<Index>(triangles_.size()), 3);
    for (std::size_t i = 0; i < triangles_.size(); ++i)
      for (int k = 0; k < 3; ++k) m.triangles(static_cast<Index>(i), k) = triangles_[i][k];
    return m;
  }

 private:
  std::map<std::array<double, 3>, Index> index_;
  std::vector<Eigen::Vector3d> vertices_;
  std::vector<std::array<Index, 3>> triangles_;
};

/// Parses a finite double token; false if it is not a whole number token or not finite.
inline bool parse_finite(const std::string& token, double& value) {
  if (token.empty()) return false;
  char* end = nullptr;
  value = std::strtod(token.c_str(), &end);
  return end == token.c_str() + token.size() && std::isfinite(value);
}

/// A triangle's check after its corners are known: three distinct (welded) vertices.
inline void check_triangle(const std::string& where, Index a, Index b, Index c) {
  if (a == b || b == c || a == c)
    throw Error(concat(where, ": the triangle has two equal corners (degenerate): three distinct "
                              "points needed"));
}

inline SurfaceMesh parse_stl_binary(const std::string& bytes, const std::string& source) {
  std::uint32_t n = 0;
  std::memcpy(&n, bytes.data() + 80, 4);  // little-endian, as the format says
  SurfaceBuilder b;
  for (std::uint32_t t = 0; t < n; ++t) {
    const char* rec = bytes.data() + 84 + 50 * static_cast<std::size_t>(t);
    Index v[3];
    for (int k = 0; k < 3; ++k) {
      float f[3];
      std::memcpy(f, rec + 12 + 12 * k, 12);
      const Eigen::Vector3d x(f[0], f[1], f[2]);
      if (!x.allFinite())
        throw Error(concat(source, ": triangle ", t, " corner ", k, " = (", x.transpose(),
                           ") is not finite"));
      v[k] = b.vertex(x);
    }
    check_triangle(concat(source, ": triangle ", t), v[0], v[1], v[2]);
    b.triangle(v[0], v[1], v[2]);
  }
  return b.finish();
}

inline SurfaceMesh parse_stl_ascii(const std::string& bytes, const std::string& source) {
  std::istringstream in(bytes);
  std::string line;
  long line_no = 0;
  SurfaceBuilder b;
  enum { Solid, Facet, Loop, Vertex, EndLoop, EndFacet } want = Solid;
  Index corner[3];
  int corners = 0;
  bool ended = false;
  auto fail = [&](const std::string& what) -> void {
    throw Error(concat(source, ":", line_no, ": ", what));
  };
  while (std::getline(in, line)) {
    ++line_no;
    std::istringstream words(line);
    std::string key;
    if (!(words >> key)) continue;  // blank line
    if (ended) fail(concat("'", key, "' after endsolid: one solid per file"));
    if (want == Solid) {
      if (key != "solid") fail(concat("'", key, "': an ASCII STL starts with 'solid'"));
      want = Facet;
    } else if (want == Facet) {
      if (key == "endsolid") {
        ended = true;
      } else if (key == "facet") {
        want = Loop;  // the facet normal is ignored: the corners' order defines it
      } else {
        fail(concat("'", key, "': expected 'facet' or 'endsolid'"));
      }
    } else if (want == Loop) {
      std::string loop;
      if (key != "outer" || !(words >> loop) || loop != "loop") fail("expected 'outer loop'");
      want = Vertex;
      corners = 0;
    } else if (want == Vertex) {
      if (key != "vertex") fail(concat("'", key, "': expected 'vertex x y z' (3 per facet)"));
      std::string c[3], extra;
      double x[3];
      for (int k = 0; k < 3; ++k)
        if (!(words >> c[k]) || !parse_finite(c[k], x[k]))
          fail(concat("vertex coordinate ", k, " = '", c[k], "' is invalid: a finite number"));
      if (words >> extra) fail(concat("'", extra, "' after the vertex's 3 coordinates"));
      corner[corners++] = b.vertex(Eigen::Vector3d(x[0], x[1], x[2]));
      if (corners == 3) want = EndLoop;
    } else if (want == EndLoop) {
      if (key != "endloop")
        fail(concat("'", key, "': expected 'endloop' (a facet has exactly 3 vertices)"));
      want = EndFacet;
    } else {
      if (key != "endfacet") fail(concat("'", key, "': expected 'endfacet'"));
      check_triangle(concat(source, ":", line_no), corner[0], corner[1], corner[2]);
      b.triangle(corner[0], corner[1], corner[2]);
      want = Facet;
    }
  }
  if (!ended)
    throw Error(concat(source, ":", line_no, ": the file ends inside the solid (truncated): "
                                             "expected 'endsolid'"));
  return b.finish();
}

inline SurfaceMesh parse_obj(const std::string& bytes, const std::string& source) {
  std::istringstream in(bytes);
  std::string line;
  long line_no = 0;
  SurfaceBuilder b;
  std::vector<std::array<Index, 3>> faces;
  std::vector<long> face_line;
  while (std::getline(in, line)) {
    ++line_no;
    const std::string at = concat(source, ":", line_no);
    std::istringstream words(line);
    std::string key;
    if (!(words >> key) || key[0] == '#') continue;
    if (key == "v") {
      std::string c[3];
      double x[3];
      for (int k = 0; k < 3; ++k)
        if (!(words >> c[k]) || !parse_finite(c[k], x[k]))
          throw Error(concat(at, ": vertex coordinate ", k, " = '", c[k],
                             "' is invalid: a finite number"));
      b.add_vertex(Eigen::Vector3d(x[0], x[1], x[2]));  // an optional w is ignored
    } else if (key == "f") {
      std::vector<Index> poly;
      std::string token;
      while (words >> token) {
        const std::string index = token.substr(0, token.find('/'));  // v, v/vt, v/vt/vn, v//vn
        char* end = nullptr;
        const long long i = std::strtoll(index.c_str(), &end, 10);
        const long long nv = b.size();
        if (index.empty() || end != index.c_str() + index.size() || i == 0 || i > nv || i < -nv)
          throw Error(concat(at, ": face vertex '", token, "' is invalid: an index 1..", nv,
                             " or -1..-", nv, " (relative) of a vertex defined above"));
        poly.push_back(static_cast<Index>(i > 0 ? i - 1 : nv + i));
      }
      if (poly.size() < 3)
        throw Error(concat(at, ": a face with ", poly.size(), " vertices: at least 3 needed"));
      for (std::size_t k = 1; k + 1 < poly.size(); ++k) {  // fan: (0, k, k+1)
        check_triangle(at, poly[0], poly[k], poly[k + 1]);
        b.triangle(poly[0], poly[k], poly[k + 1]);
      }
    }
    // vn, vt, o, g, s, usemtl, mtllib, l, ...: not geometry of a rigid surface, ignored.
  }
  return b.finish();
}

}  // namespace detail

/// Parses the contents `bytes` of a surface file of `format`; `source` names it in messages.
/// STL: a binary file is one whose size is 84 + 50 n for the n its header declares (this rule
/// comes first: binary files may start with "solid" too); otherwise it must be ASCII text, one
/// solid of facets with exactly three vertices each. Corners with bitwise equal coordinates
/// become one vertex. OBJ: `v x y z` and `f i j k ...` (1-based or negative indices, `i/t/n`
/// allowed); polygons are split into fans. Throws Error for a truncated file, a non-finite or
/// non-numeric coordinate, an index out of range and a triangle with two equal corners; the
/// result passes SurfaceMesh::validate (degenerate areas and non-manifold edges are checked
/// by SurfaceShape).
inline SurfaceMesh parse_surface(const std::string& bytes, SurfaceFormat format,
                                 const std::string& source = "surface") {
  SurfaceMesh m;
  if (format == SurfaceFormat::Obj) {
    m = detail::parse_obj(bytes, source);
  } else {
    std::uint32_t n = 0;
    if (bytes.size() >= 84) std::memcpy(&n, bytes.data() + 80, 4);
    const bool binary = bytes.size() >= 84 && bytes.size() == 84 + 50 * static_cast<std::uint64_t>(n);
    if (binary) {
      m = detail::parse_stl_binary(bytes, source);
    } else {
      std::size_t first = 0;
      while (first < bytes.size() && std::isspace(static_cast<unsigned char>(bytes[first]))) ++first;
      // A binary file may start with "solid" too: text means printable ASCII and whitespace.
      const bool text = std::all_of(bytes.begin(), bytes.end(), [](char c) {
        const auto u = static_cast<unsigned char>(c);
        return std::isprint(u) || std::isspace(u);
      });
      if (bytes.compare(first, 5, "solid") != 0 || !text) {
        if (bytes.size() >= 84)
          throw Error(detail::concat(source, ": not an STL file: a binary STL declaring ", n,
                                     " triangles has ", 84 + 50 * static_cast<std::uint64_t>(n),
                                     " bytes, this one ", bytes.size(),
                                     " (truncated?), and an ASCII STL is text starting with 'solid'"));
        throw Error(detail::concat(source, ": not an STL file: ", bytes.size(),
                                   " bytes, fewer than a binary header (84) and no 'solid'"));
      }
      m = detail::parse_stl_ascii(bytes, source);
    }
  }
  if (m.num_triangles() == 0) throw Error(source + ": the file has no triangles");
  m.validate(source);
  return m;
}

/// Reads a surface file, the format from its extension (.stl or .obj, any case). Throws Error
/// for another extension, a file that cannot be read, and whatever parse_surface rejects.
inline SurfaceMesh read_surface(const std::string& path) {
  std::string ext = path.size() >= 4 ? path.substr(path.size() - 4) : "";
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (ext != ".stl" && ext != ".obj")
    throw Error(detail::concat("read_surface: '", path, "' has an unknown extension: .stl or .obj"));
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(detail::concat("read_surface: cannot open '", path, "'"));
  std::ostringstream all;
  all << in.rdbuf();
  return parse_surface(all.str(), ext == ".stl" ? SurfaceFormat::Stl : SurfaceFormat::Obj, path);
}

}  // namespace coneflow
