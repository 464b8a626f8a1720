// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Structured tetrahedral mesh of a box.

#include <array>
#include <cmath>

#include "coneflow/mesh/boundary_faces.hpp"
#include "coneflow/mesh/tetra_mesh.hpp"

namespace coneflow {

/// Boundary tags of box_mesh(): the side of the box a boundary face lies on.
enum BoxSide : Index { kBoxXMin = 1, kBoxXMax = 2, kBoxYMin = 3, kBoxYMax = 4, kBoxZMin = 5, kBoxZMax = 6 };

/// Mesh of the box [lo.x, hi.x] x [lo.y, hi.y] x [lo.z, hi.z] [m] with nx x ny x nz cells, each
/// cube split into 6 tetrahedra around its main diagonal (Kuhn/Freudenthal split, which is
/// conforming across cells because every cube face is cut along the diagonal through its
/// lowest corner). Vertex (i, j, k) has index i + (nx+1) (j + (ny+1) k). All tetrahedra are
/// positively oriented; the boundary faces are filled in and tagged xmin = 1, xmax = 2,
/// ymin = 3, ymax = 4, zmin = 5, zmax = 6 (BoxSide). Throws Error for n < 1, non-finite
/// bounds or hi <= lo.
inline TetraMesh box_mesh(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, Index nx, Index ny,
                          Index nz) {
  const Index n[3] = {nx, ny, nz};
  const char* names[3] = {"nx", "ny", "nz"};
  for (int d = 0; d < 3; ++d) {
    if (n[d] < 1) detail::throw_invalid(std::string("box_mesh ") + names[d], n[d], ">= 1");
    if (!(std::isfinite(lo(d)) && std::isfinite(hi(d)) && hi(d) > lo(d)))
      throw Error(detail::concat("box_mesh bounds [", lo(d), ", ", hi(d), "] in direction ", d,
                                 ": they must be finite with hi > lo"));
  }
  if (static_cast<double>(nx) * ny * nz * 6 > 2e9)
    throw Error(detail::concat("box_mesh with ", nx, " x ", ny, " x ", nz,
                               " cells exceeds the index range"));
  TetraMesh mesh;
  mesh.vertices.resize((nx + 1) * (ny + 1) * (nz + 1), 3);
  auto id = [&](Index i, Index j, Index k) { return i + (nx + 1) * (j + (ny + 1) * k); };
  for (Index k = 0; k <= nz; ++k)
    for (Index j = 0; j <= ny; ++j)
      for (Index i = 0; i <= nx; ++i) {
        // Exact end points (no lo + n h rounding) so side classification below is robust.
        const Index c[3] = {i, j, k};
        for (int d = 0; d < 3; ++d)
          mesh.vertices(id(i, j, k), d) =
              c[d] == n[d] ? hi(d) : lo(d) + (hi(d) - lo(d)) * static_cast<double>(c[d]) / n[d];
      }
  static constexpr int perms[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2},
                                      {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  mesh.tetrahedra.reserve(static_cast<std::size_t>(6 * nx * ny * nz));
  for (Index k = 0; k < nz; ++k)
    for (Index j = 0; j < ny; ++j)
      for (Index i = 0; i < nx; ++i)
        for (const auto& p : perms) {
          // Monotone lattice path from the cell's lowest to its highest corner.
          Index c[3] = {i, j, k};
          std::array<Index, 4> tet{};
          tet[0] = id(c[0], c[1], c[2]);
          for (int s = 0; s < 3; ++s) {
            ++c[p[s]];
            tet[s + 1] = id(c[0], c[1], c[2]);
          }
          // Odd permutations of the axes give negative orientation.
          const bool odd = (p[0] == 0 && p[1] == 2) || (p[0] == 1 && p[1] == 0) ||
                           (p[0] == 2 && p[1] == 1);
          if (odd) std::swap(tet[1], tet[2]);
          mesh.tetrahedra.push_back(tet);
        }
  for (const BoundaryFace& f : extract_boundary_faces(mesh)) {
    Index tag = 0;
    for (int d = 0; d < 3 && tag == 0; ++d) {
      bool at_lo = true, at_hi = true;
      for (Index v : f.vertices) {
        at_lo = at_lo && mesh.vertices(v, d) == lo(d);
        at_hi = at_hi && mesh.vertices(v, d) == hi(d);
      }
      if (at_lo) tag = 2 * d + 1;
      if (at_hi) tag = 2 * d + 2;
    }
    mesh.boundary_faces.push_back(f.vertices);
    mesh.boundary_tags.push_back(tag);
  }
  return mesh;
}

}  // namespace coneflow
