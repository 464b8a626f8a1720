// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Numbering of the quadratic (mid-edge) nodes of a tetrahedral mesh.

#include <algorithm>
#include <array>
#include <tuple>
#include <vector>

#include "coneflow/mesh/tetra_mesh.hpp"

namespace coneflow {

/// The P2 node numbering of a mesh: node ids 0..num_vertices-1 are the vertices, node
/// num_vertices + e is the midpoint of edge e. Edges are the unique vertex pairs (lo < hi)
/// sorted lexicographically, so the numbering depends only on the set of tetrahedra, not on
/// their order (deterministic across runs and platforms).
struct P2Numbering {
  Index num_vertices = 0;  ///< P2 nodes 0 .. num_vertices - 1 are the vertices
  /// Edge e as its vertex pair (lo < hi).
  std::vector<std::array<Index, 2>> edges;
  /// Per tetrahedron: its 10 node ids in the paper's Fig. 1 order (vertices 0..3, then the
  /// mid-edge nodes of edges [0-1], [0-2], [0-3], [1-2], [1-3], [2-3] of the element).
  std::vector<std::array<Index, 10>> element_nodes;

  /// Vertices + edges.
  Index num_nodes() const { return num_vertices + static_cast<Index>(edges.size()); }
};

/// Builds the P2 numbering of a mesh in O(n log n). The element's local edges follow
/// kTetrahedronEdges of fem/reference_tetrahedron.hpp (same pairs, repeated here because mesh
/// does not depend on fem).
inline P2Numbering p2_numbering(const TetraMesh& mesh) {
  static constexpr int local_edges[6][2] = {{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {2, 3}};
  P2Numbering p;
  p.num_vertices = mesh.num_vertices();
  const std::size_t nt = mesh.tetrahedra.size();
  std::vector<std::tuple<Index, Index, Index>> all;  // (lo, hi, 6 t + local edge)
  all.reserve(6 * nt);
  for (std::size_t t = 0; t < nt; ++t)
    for (int e = 0; e < 6; ++e) {
      Index a = mesh.tetrahedra[t][local_edges[e][0]], b = mesh.tetrahedra[t][local_edges[e][1]];
      if (a > b) std::swap(a, b);
      all.emplace_back(a, b, static_cast<Index>(6 * t + static_cast<std::size_t>(e)));
    }
  std::sort(all.begin(), all.end());
  p.element_nodes.resize(nt);
  for (std::size_t t = 0; t < nt; ++t)
    for (int i = 0; i < 4; ++i) p.element_nodes[t][i] = mesh.tetrahedra[t][i];
  for (std::size_t k = 0; k < all.size(); ++k) {
    const auto [a, b, slot] = all[k];
    if (k == 0 || std::get<0>(all[k - 1]) != a || std::get<1>(all[k - 1]) != b)
      p.edges.push_back({a, b});
    p.element_nodes[static_cast<std::size_t>(slot / 6)][4 + slot % 6] =
        p.num_vertices + static_cast<Index>(p.edges.size()) - 1;
  }
  return p;
}

/// Coordinates of all P2 nodes (num_nodes x 3) [m]: the vertices, then the edge midpoints.
inline Eigen::Matrix<Scalar, Eigen::Dynamic, 3> p2_node_coordinates(const TetraMesh& mesh,
                                                                    const P2Numbering& p2) {
  Eigen::Matrix<Scalar, Eigen::Dynamic, 3> x(p2.num_nodes(), 3);
  x.topRows(mesh.num_vertices()) = mesh.vertices;
  for (std::size_t e = 0; e < p2.edges.size(); ++e)
    x.row(p2.num_vertices + static_cast<Index>(e)) =
        0.5 * (mesh.vertices.row(p2.edges[e][0]) + mesh.vertices.row(p2.edges[e][1]));
  return x;
}

}  // namespace coneflow
