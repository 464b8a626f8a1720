// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// A triangulated surface (vertices and triangles), as read from an STL or OBJ file
/// (io/surface_reader.hpp) and turned into a rigid body by SurfaceShape.

#include <cmath>
#include <string>

#include <Eigen/Core>

#include "coneflow/core/error.hpp"
#include "coneflow/core/types.hpp"

namespace coneflow {

/// Vertices (rows, [m]) and triangles (rows of three vertex indices, counter-clockwise seen
/// from the side the outward normal points to: the right-hand rule gives the normal).
struct SurfaceMesh {
  Eigen::Matrix<double, Eigen::Dynamic, 3> vertices;  ///< num_vertices x 3 [m]
  Eigen::Matrix<Index, Eigen::Dynamic, 3> triangles;  ///< num_triangles x 3 vertex indices

  Index num_vertices() const { return static_cast<Index>(vertices.rows()); }   ///< rows
  Index num_triangles() const { return static_cast<Index>(triangles.rows()); } ///< rows

  /// Throws Error (naming `source`, e.g. the file) for a non-finite vertex, a vertex index out
  /// of range or a triangle that repeats a vertex. Degenerate (zero-area) and non-manifold
  /// triangles are SurfaceShape's concern: a reader may return them.
  void validate(const std::string& source = "SurfaceMesh") const {
    for (Index v = 0; v < num_vertices(); ++v)
      if (!vertices.row(v).allFinite())
        throw Error(detail::concat(source, ": vertex ", v, " = (", vertices.row(v),
                                   ") is not finite"));
    for (Index t = 0; t < num_triangles(); ++t) {
      for (int k = 0; k < 3; ++k)
        if (triangles(t, k) < 0 || triangles(t, k) >= num_vertices())
          throw Error(detail::concat(source, ": triangle ", t, " has vertex index ", triangles(t, k),
                                     ": allowed 0..", num_vertices() - 1));
      if (triangles(t, 0) == triangles(t, 1) || triangles(t, 1) == triangles(t, 2) ||
          triangles(t, 0) == triangles(t, 2))
        throw Error(detail::concat(source, ": triangle ", t, " = (", triangles.row(t),
                                   ") repeats a vertex: three distinct vertices needed"));
    }
  }
};

}  // namespace coneflow
