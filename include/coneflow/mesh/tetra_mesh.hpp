// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// The tetrahedral mesh container of coneflow, its validation, volumes and orientation fix.

#include <array>
#include <cmath>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>  // cross(): declared in Core, defined here

#include "coneflow/core/error.hpp"
#include "coneflow/core/types.hpp"

namespace coneflow {

/// A linear tetrahedral mesh: vertex coordinates, 4 vertex indices per tetrahedron, optional
/// region tags per tetrahedron and optional tagged boundary triangles.
///
/// A valid mesh has positively oriented tetrahedra (signed volume > 0, the reference order
/// 0 (0,0,0), 1 (1,0,0), 2 (0,1,0), 3 (0,0,1)). Quadratic (P2) nodes are not stored: they sit
/// at edge midpoints and are numbered by p2_numbering().
struct TetraMesh {
  /// N x 3 vertex coordinates [m].
  Eigen::Matrix<Scalar, Eigen::Dynamic, 3> vertices;
  /// Vertex indices (0-based) of each tetrahedron.
  std::vector<std::array<Index, 4>> tetrahedra;
  /// Optional region (material) tag per tetrahedron: empty, or one per tetrahedron.
  std::vector<Index> tetrahedron_tags;
  /// Optional tagged boundary triangles (vertex indices); orientation not significant.
  std::vector<std::array<Index, 3>> boundary_faces;
  /// Tag of each boundary face: one per entry of boundary_faces.
  std::vector<Index> boundary_tags;

  Index num_vertices() const { return static_cast<Index>(vertices.rows()); }  ///< vertices
  Index num_tetrahedra() const { return static_cast<Index>(tetrahedra.size()); }  ///< elements

  /// Vertex coordinates of tetrahedron t, row i = vertex i (4 x 3) [m].
  Eigen::Matrix<double, 4, 3> tet_vertices(Index t) const {
    Eigen::Matrix<double, 4, 3> x;
    for (int i = 0; i < 4; ++i) x.row(i) = vertices.row(tetrahedra[static_cast<std::size_t>(t)][i]);
    return x;
  }

  /// Checks finiteness of coordinates, index ranges, repeated vertices in a tetrahedron and the
  /// sizes of the tag arrays; throws Error naming the first offending entry.
  void validate() const {
    for (Index v = 0; v < num_vertices(); ++v)
      if (!vertices.row(v).allFinite())
        throw Error(detail::concat("TetraMesh.vertices row ", v, " = (", vertices.row(v),
                                   "): coordinates must be finite"));
    const Index n = num_vertices();
    for (std::size_t t = 0; t < tetrahedra.size(); ++t) {
      const auto& tet = tetrahedra[t];
      for (int i = 0; i < 4; ++i) {
        if (tet[i] < 0 || tet[i] >= n)
          throw Error(detail::concat("TetraMesh.tetrahedra[", t, "][", i, "] = ", tet[i],
                                     ": vertex indices must be in 0..", n - 1));
        for (int j = 0; j < i; ++j)
          if (tet[i] == tet[j])
            throw Error(detail::concat("TetraMesh.tetrahedra[", t, "] repeats vertex ", tet[i]));
      }
    }
    if (!tetrahedron_tags.empty() && tetrahedron_tags.size() != tetrahedra.size())
      throw Error(detail::concat("TetraMesh.tetrahedron_tags has ", tetrahedron_tags.size(),
                                 " entries: it must be empty or have one per tetrahedron (",
                                 tetrahedra.size(), ")"));
    if (boundary_tags.size() != boundary_faces.size())
      throw Error(detail::concat("TetraMesh.boundary_tags has ", boundary_tags.size(),
                                 " entries: it must have one per boundary face (",
                                 boundary_faces.size(), ")"));
    for (std::size_t f = 0; f < boundary_faces.size(); ++f)
      for (int i = 0; i < 3; ++i)
        if (boundary_faces[f][i] < 0 || boundary_faces[f][i] >= n)
          throw Error(detail::concat("TetraMesh.boundary_faces[", f, "][", i,
                                     "] = ", boundary_faces[f][i],
                                     ": vertex indices must be in 0..", n - 1));
  }
};

/// Signed volume of the tetrahedron (p0, p1, p2, p3) [m^3]: positive for the reference order.
inline double signed_volume(const Eigen::Vector3d& p0, const Eigen::Vector3d& p1,
                            const Eigen::Vector3d& p2, const Eigen::Vector3d& p3) {
  return (p1 - p0).dot((p2 - p0).cross(p3 - p0)) / 6.0;
}

/// Signed volume of tetrahedron t of the mesh [m^3].
inline double tetra_volume(const TetraMesh& mesh, Index t) {
  const auto& tet = mesh.tetrahedra[static_cast<std::size_t>(t)];
  return signed_volume(mesh.vertices.row(tet[0]).transpose(), mesh.vertices.row(tet[1]).transpose(),
                       mesh.vertices.row(tet[2]).transpose(), mesh.vertices.row(tet[3]).transpose());
}

/// Signed volumes of all tetrahedra [m^3] (negative = inverted).
inline std::vector<double> tetra_volumes(const TetraMesh& mesh) {
  std::vector<double> v(mesh.tetrahedra.size());
  for (std::size_t t = 0; t < v.size(); ++t) v[t] = tetra_volume(mesh, static_cast<Index>(t));
  return v;
}

/// Makes every tetrahedron positively oriented by swapping its vertices 1 and 2 where the signed
/// volume is negative; returns how many were flipped. Zero-volume tetrahedra are left alone
/// (orientation is undefined for them); mesh_quality() reports them.
inline Index fix_orientation(TetraMesh& mesh) {
  Index flipped = 0;
  for (std::size_t t = 0; t < mesh.tetrahedra.size(); ++t)
    if (tetra_volume(mesh, static_cast<Index>(t)) < 0) {
      std::swap(mesh.tetrahedra[t][1], mesh.tetrahedra[t][2]);
      ++flipped;
    }
  return flipped;
}

}  // namespace coneflow
