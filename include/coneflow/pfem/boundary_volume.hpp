// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Keeps the volume a step's quadratic displacement gives the body when the geometry goes on
/// with straight elements: the free boundary vertices take the volume the mid-edge nodes swept.

#include <algorithm>
#include <cmath>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "coneflow/core/error.hpp"
#include "coneflow/core/types.hpp"
#include "coneflow/fem/fe_space.hpp"
#include "coneflow/fem/reference_tetrahedron.hpp"

namespace coneflow {

/// What conserve_boundary_volume() did.
struct BoundaryVolumeCorrection {
  double swept_volume = 0;  ///< volume the mid-edge nodes' quadratic part swept outwards [m^3]
  double added_volume = 0;  ///< volume the vertex moves give the straight boundary [m^3]
  Index moved_vertices = 0; ///< boundary vertices moved
  double largest_move = 0;  ///< largest vertex move [m]
};

/// After a step with displacement increment `du` (size space.num_dofs(), already applied to
/// space.nodes), moves every boundary vertex v with `movable[v]` along its area-weighted normal
/// so that the straight boundary gains the volume the step's quadratic displacement gave the
/// curved one; a vertex whose move would be at most `negligible_move` [m] keeps its place.
/// No-op for linear elements.
///
/// Why: with ElementMap::Straight (and after every remeshing, which rebuilds straight elements
/// from the vertices) the geometry drops each step's mid-edge offsets d_e = du_e - (du_a +
/// du_b) / 2. On a boundary face f (area A, outward normal n) the quadratic edge functions
/// 4 L_a L_b integrate to A / 3 each, so the curved boundary swept dV_f = (A / 3) sum_e d_e . n
/// more than the straight one. Measured on the Bingham slump (96 tetrahedra): the step keeps the
/// curved volume to 0.02% a step, the straight geometry lost 0.28-0.30% a step, every step, in
/// the same sign (a spreading, convex free surface bulges outwards between its vertices).
/// Each face gives dV_f in equal shares to its movable vertices, and vertex v moves by dV_v /
/// A_v along n_v, A_v = sum over its faces of (A_f / 3) n_f . n_v: to first order the straight
/// boundary gains exactly sum dV_f. Vertices on walls (not movable) keep their place: a face
/// with none movable keeps its dV_f out (reported as swept - added).
template <class Order>
BoundaryVolumeCorrection conserve_boundary_volume(FeSpace<Order>& space, const Vector& du,
                                                  const std::vector<bool>& movable,
                                                  double negligible_move = 0) {
  BoundaryVolumeCorrection out;
  const Index nv = space.num_vertices();
  if (du.size() != space.num_dofs())
    detail::throw_invalid("conserve_boundary_volume: du size", du.size(),
                          detail::concat(space.num_dofs(), " (3 per node)"));
  if (!(negligible_move >= 0) || !std::isfinite(negligible_move))
    detail::throw_invalid("conserve_boundary_volume: negligible_move", negligible_move, ">= 0 and finite [m]");
  if (static_cast<Index>(movable.size()) != nv)
    detail::throw_invalid("conserve_boundary_volume: movable size", movable.size(),
                          detail::concat(nv, " (one per mesh vertex)"));
  if constexpr (Order::displacement_nodes != 10) {
    return out;
  } else {
    std::vector<double> share(static_cast<std::size_t>(nv), 0.0);
    std::vector<double> vertex_area(static_cast<std::size_t>(nv), 0.0);
    std::vector<Eigen::Vector3d> normal(static_cast<std::size_t>(nv), Eigen::Vector3d::Zero());
    struct Face {
      std::array<Index, 3> v;
      Eigen::Vector3d n;  // unit
      double area, swept;
    };
    std::vector<Face> faces;
    faces.reserve(space.boundary.size());
    for (const BoundaryFace& bf : space.boundary) {
      const auto& el = space.elements[static_cast<std::size_t>(bf.element)];
      const Eigen::Vector3d x0 = space.nodes.row(bf.vertices[0]).transpose();
      const Eigen::Vector3d x1 = space.nodes.row(bf.vertices[1]).transpose();
      const Eigen::Vector3d x2 = space.nodes.row(bf.vertices[2]).transpose();
      const Eigen::Vector3d cross = (x1 - x0).cross(x2 - x0);  // outward (face orientation)
      const double twice_area = cross.norm();
      if (!(twice_area > 0)) continue;
      Face f{bf.vertices, cross / twice_area, 0.5 * twice_area, 0.0};
      double offsets = 0;
      for (std::size_t e = 0; e < kTetrahedronEdges.size(); ++e) {
        const auto& edge = kTetrahedronEdges[e];
        // The face's edges are the three that avoid the local vertex opposite it.
        if (edge[0] == bf.local_face || edge[1] == bf.local_face) continue;
        const Index m = el[4 + e];
        const Index a = el[static_cast<std::size_t>(edge[0])], b = el[static_cast<std::size_t>(edge[1])];
        const Eigen::Vector3d d = du.template segment<3>(3 * m) -
                                  0.5 * (du.template segment<3>(3 * a) + du.template segment<3>(3 * b));
        offsets += d.dot(f.n);
      }
      f.swept = f.area / 3 * offsets;
      out.swept_volume += f.swept;
      int free_vertices = 0;
      for (Index v : f.v) free_vertices += movable[static_cast<std::size_t>(v)] ? 1 : 0;
      for (Index v : f.v) {
        normal[static_cast<std::size_t>(v)] += f.area * f.n;
        vertex_area[static_cast<std::size_t>(v)] += f.area / 3;
        if (movable[static_cast<std::size_t>(v)]) share[static_cast<std::size_t>(v)] += f.swept / free_vertices;
      }
      faces.push_back(f);
    }
    std::vector<double> projected_area(static_cast<std::size_t>(nv), 0.0);
    for (Eigen::Vector3d& n : normal)
      if (n.norm() > 0) n.normalize();
    for (const Face& f : faces)
      for (Index v : f.v)
        projected_area[static_cast<std::size_t>(v)] += f.area / 3 * f.n.dot(normal[static_cast<std::size_t>(v)]);
    for (Index v = 0; v < nv; ++v) {
      const auto i = static_cast<std::size_t>(v);
      // A vertex whose faces fold back on each other (a sharp crest or corner: its normal
      // projects less than half its faces' area) would need a large move: it keeps its place
      // and its share stays out.
      if (!movable[i] || share[i] == 0 || !(projected_area[i] > 0.5 * vertex_area[i])) continue;
      const double move = share[i] / projected_area[i];
      // Moves below negligible_move (round-off of a body at rest, a flat face sliding on
      // itself) change no volume that matters and would only roughen flat faces, whose nearly
      // coplanar vertices the next alpha shape turns into slivers.
      if (std::abs(move) <= negligible_move) continue;
      space.nodes.row(v) += move * normal[i].transpose();
      out.added_volume += share[i];
      ++out.moved_vertices;
      out.largest_move = std::max(out.largest_move, std::abs(move));
    }
    space.mesh.vertices = space.nodes.topRows(nv);
    return out;
  }
}

}  // namespace coneflow
