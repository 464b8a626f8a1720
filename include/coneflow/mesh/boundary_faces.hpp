// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Extraction of the boundary triangles (faces that belong to exactly one tetrahedron).

#include <algorithm>
#include <array>
#include <map>
#include <vector>

#include "coneflow/mesh/tetra_mesh.hpp"

namespace coneflow {

/// Local vertices of face f of a tetrahedron (face f is opposite vertex f), ordered so that
/// (b - a) x (c - a) points outward for a positively oriented tetrahedron. The one face table of
/// coneflow: boundary extraction here and face loads in fem (fem/face_load.hpp) both use it.
inline constexpr std::array<std::array<int, 3>, 4> kTetrahedronFaces = {
    {{{1, 2, 3}}, {{0, 3, 2}}, {{0, 1, 3}}, {{0, 2, 1}}}};

/// One boundary triangle: its vertices in outward orientation (for a positively oriented
/// element), the element it belongs to, its local face in that element (0..3, opposite that
/// local vertex) and its tag (from TetraMesh::boundary_faces/boundary_tags, 0 if untagged).
struct BoundaryFace {
  std::array<Index, 3> vertices{};  ///< mesh vertices, outward orientation
  Index element = -1;  ///< the tetrahedron it belongs to
  int local_face = -1;  ///< 0..3, the face opposite that local vertex
  Index tag = 0;  ///< boundary tag (box side, Gmsh physical group)
};

/// All faces belonging to exactly one tetrahedron, sorted by (element, local face). Throws
/// Error if a face is shared by more than two tetrahedra (non-manifold mesh), naming the face's
/// vertices. Tags come from the mesh's tagged boundary faces matched by vertex set.
inline std::vector<BoundaryFace> extract_boundary_faces(const TetraMesh& mesh) {
  using Key = std::array<Index, 3>;
  auto key_of = [](Key k) {
    std::sort(k.begin(), k.end());
    return k;
  };
  struct Entry {
    Key key;
    Index element;
    int local_face;
    bool operator<(const Entry& o) const {
      return key != o.key ? key < o.key
                          : (element != o.element ? element < o.element : local_face < o.local_face);
    }
  };
  std::vector<Entry> all;
  all.reserve(4 * mesh.tetrahedra.size());
  for (std::size_t t = 0; t < mesh.tetrahedra.size(); ++t)
    for (int f = 0; f < 4; ++f) {
      const auto& lf = kTetrahedronFaces[f];
      const Key k = {mesh.tetrahedra[t][lf[0]], mesh.tetrahedra[t][lf[1]], mesh.tetrahedra[t][lf[2]]};
      all.push_back({key_of(k), static_cast<Index>(t), f});
    }
  std::sort(all.begin(), all.end());
  std::map<Key, Index> tags;
  for (std::size_t f = 0; f < mesh.boundary_faces.size() && f < mesh.boundary_tags.size(); ++f)
    tags[key_of(mesh.boundary_faces[f])] = mesh.boundary_tags[f];
  std::vector<BoundaryFace> out;
  for (std::size_t i = 0; i < all.size();) {
    std::size_t j = i;
    while (j < all.size() && all[j].key == all[i].key) ++j;
    if (j - i > 2)
      throw Error(detail::concat("mesh face (", all[i].key[0], ", ", all[i].key[1], ", ",
                                 all[i].key[2], ") is shared by ", j - i,
                                 " tetrahedra: at most 2 are allowed (non-manifold mesh)"));
    if (j - i == 1) {
      BoundaryFace b;
      b.element = all[i].element;
      b.local_face = all[i].local_face;
      const auto& lf = kTetrahedronFaces[b.local_face];
      for (int k = 0; k < 3; ++k) b.vertices[k] = mesh.tetrahedra[b.element][lf[k]];
      const auto it = tags.find(all[i].key);
      if (it != tags.end()) b.tag = it->second;
      out.push_back(b);
    }
    i = j;
  }
  std::sort(out.begin(), out.end(), [](const BoundaryFace& a, const BoundaryFace& b) {
    return a.element != b.element ? a.element < b.element : a.local_face < b.local_face;
  });
  return out;
}

}  // namespace coneflow
