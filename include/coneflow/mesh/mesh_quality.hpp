// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Element quality of a tetrahedral mesh: dihedral angles and volumes.

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include <Eigen/Geometry>

#include "coneflow/mesh/tetra_mesh.hpp"

namespace coneflow {

/// The six dihedral angles [degrees] of tetrahedron (p0..p3), one per edge in the order
/// (0,1), (0,2), (0,3), (1,2), (1,3), (2,3). A regular tetrahedron has 70.53 degrees everywhere;
/// slivers have angles near 0 and 180. Degenerate faces give NaN.
inline std::array<double, 6> dihedral_angles(const Eigen::Vector3d& p0, const Eigen::Vector3d& p1,
                                             const Eigen::Vector3d& p2, const Eigen::Vector3d& p3) {
  const Eigen::Vector3d p[4] = {p0, p1, p2, p3};
  // Unit normal of the face opposite vertex k, pointing away from vertex k.
  Eigen::Vector3d n[4];
  for (int k = 0; k < 4; ++k) {
    const int a = (k + 1) % 4, b = (k + 2) % 4, c = (k + 3) % 4;
    Eigen::Vector3d m = (p[b] - p[a]).cross(p[c] - p[a]);
    if (m.dot(p[k] - p[a]) > 0) m = -m;
    n[k] = m / m.norm();
  }
  // The edge (i, j) is shared by the faces opposite the two other vertices k, l.
  const int edges[6][4] = {{0, 1, 2, 3}, {0, 2, 1, 3}, {0, 3, 1, 2},
                           {1, 2, 0, 3}, {1, 3, 0, 2}, {2, 3, 0, 1}};
  std::array<double, 6> angles{};
  const double pi = 3.14159265358979323846;
  for (int e = 0; e < 6; ++e) {
    const double c = std::clamp(n[edges[e][2]].dot(n[edges[e][3]]), -1.0, 1.0);
    angles[e] = (pi - std::acos(c)) * 180.0 / pi;
  }
  return angles;
}

/// Summary quality of a mesh.
struct MeshQuality {
  double min_dihedral = 0;  ///< smallest dihedral angle over all elements [degrees]
  double max_dihedral = 0;  ///< largest dihedral angle over all elements [degrees]
  double min_volume = 0;    ///< smallest signed volume [m^3] (<= 0: inverted/degenerate)
  double max_volume = 0;    ///< largest signed volume [m^3]
  double total_volume = 0;  ///< sum of signed volumes [m^3]
  Index worst_element = -1; ///< element with the smallest dihedral angle
};

/// Dihedral-angle and volume summary of all tetrahedra. An empty mesh gives zeros and
/// worst_element = -1.
inline MeshQuality mesh_quality(const TetraMesh& mesh) {
  MeshQuality q;
  if (mesh.tetrahedra.empty()) return q;
  q.min_dihedral = std::numeric_limits<double>::infinity();
  q.max_dihedral = -q.min_dihedral;
  q.min_volume = q.min_dihedral;
  q.max_volume = -q.min_dihedral;
  for (Index t = 0; t < mesh.num_tetrahedra(); ++t) {
    const auto x = mesh.tet_vertices(t);
    const auto a = dihedral_angles(x.row(0).transpose(), x.row(1).transpose(),
                                   x.row(2).transpose(), x.row(3).transpose());
    for (double angle : a) {
      const double v = std::isnan(angle) ? 0.0 : angle;  // degenerate counts as the worst
      if (v < q.min_dihedral) {
        q.min_dihedral = v;
        q.worst_element = t;
      }
      q.max_dihedral = std::max(q.max_dihedral, std::isnan(angle) ? 180.0 : angle);
    }
    const double vol = tetra_volume(mesh, t);
    q.min_volume = std::min(q.min_volume, vol);
    q.max_volume = std::max(q.max_volume, vol);
    q.total_volume += vol;
  }
  return q;
}

}  // namespace coneflow
