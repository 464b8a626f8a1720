// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Boundary recognition of a particle cloud by the alpha-shape method (paper §3 and Fig. 2,
/// step 2 of the loop): the Delaunay tetrahedralisation of the particles, less every
/// tetrahedron whose circumscribed sphere has a diameter above alpha h_e. What is left is the
/// domain the particles occupy, with its boundary, including the voids and separate bodies the
/// convex hull of the cloud would fill or join.
///
/// This is the first stage of the PFEM remeshing; pfem/remesh.hpp improves the recognised domain,
/// pfem/field_mapping.hpp maps the fields onto it and pfem/simulation.hpp runs the loop.

#include <array>
#include <cmath>
#include <limits>
#include <utility>
#include <vector>

#include <CGAL/Delaunay_triangulation_3.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Triangulation_cell_base_with_info_3.h>
#include <CGAL/Triangulation_data_structure_3.h>
#include <CGAL/Triangulation_vertex_base_with_info_3.h>

#include <Eigen/Core>

#include "coneflow/core/error.hpp"
#include "coneflow/core/types.hpp"
#include "coneflow/mesh/tetra_mesh.hpp"

namespace coneflow {

/// Settings of alpha_shape().
struct AlphaShapeSettings {
  /// Tetrahedra whose circumscribed sphere's diameter exceeds alpha h_e are removed. The paper
  /// quotes 1.2–1.6 from the PFEM literature; 1.4 is coneflow's default. Must be > 0.
  double alpha = 1.4;
  /// The characteristic length h_e [m]. 0 (the default): the mean circumdiameter of all finite
  /// Delaunay tetrahedra, the paper's choice. That mean includes the convex hull's long
  /// tetrahedra: for a cloud with large voids or separate bodies it grows until they are kept
  /// (tests/pfem: two boxes 3 h apart merge, h_e 0.51 against 0.17). Set it (e.g. to the initial
  /// mesh's circumdiameter) to keep the criterion fixed while the cloud deforms. Must be >= 0
  /// and finite.
  double characteristic_length = 0;
};

/// The domain alpha_shape() recognised.
struct AlphaShape {
  /// vertices: all particles, in input order (row i = particle i); tetrahedra: the kept Delaunay
  /// tetrahedra, positively oriented; boundary_faces: the faces of kept tetrahedra that no other
  /// kept tetrahedron shares (tag 0). A valid TetraMesh.
  TetraMesh mesh;
  /// h_e that was used [m] (the mean circumdiameter when the setting was 0).
  double characteristic_length = 0;
  /// Finite tetrahedra of the Delaunay tetrahedralisation (kept and removed).
  Index delaunay_tetrahedra = 0;
  /// Per particle: 1 if no kept tetrahedron has it as a vertex (a particle flying free).
  std::vector<char> isolated;
};

/// The alpha shape of `points` (N x 3 particle coordinates [m]). Throws Error for a coordinate
/// that is not finite, two particles at the same position (a Delaunay tetrahedralisation has
/// one vertex there, so one of them would silently belong to no element), or an invalid
/// setting. Fewer than four particles, or all on one plane, give no tetrahedra and every
/// particle isolated.
inline AlphaShape alpha_shape(const Eigen::Matrix<double, Eigen::Dynamic, 3>& points,
                              const AlphaShapeSettings& settings = {}) {
  if (!(settings.alpha > 0) || !std::isfinite(settings.alpha))
    detail::throw_invalid("AlphaShapeSettings.alpha", settings.alpha, "a finite number > 0");
  if (!(settings.characteristic_length >= 0) || !std::isfinite(settings.characteristic_length))
    detail::throw_invalid("AlphaShapeSettings.characteristic_length",
                          settings.characteristic_length,
                          "a finite length >= 0 (0: the mean circumdiameter)");
  const Index n = static_cast<Index>(points.rows());
  for (Index i = 0; i < n; ++i)
    if (!points.row(i).allFinite())
      throw Error(detail::concat("alpha_shape: points row ", i, " = (", points.row(i),
                                 "): coordinates must be finite"));

  using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
  // Vertex info: the particle's row. Cell info: the kept tetrahedron's index, -1 if removed
  // or infinite.
  using VertexBase = CGAL::Triangulation_vertex_base_with_info_3<Index, Kernel>;
  using CellBase = CGAL::Triangulation_cell_base_with_info_3<
      Index, Kernel, CGAL::Delaunay_triangulation_cell_base_3<Kernel>>;
  using DataStructure = CGAL::Triangulation_data_structure_3<VertexBase, CellBase>;
  using Delaunay = CGAL::Delaunay_triangulation_3<Kernel, DataStructure>;
  using Point = Kernel::Point_3;

  AlphaShape result;
  result.mesh.vertices = points;
  result.isolated.assign(static_cast<std::size_t>(n), 1);

  std::vector<std::pair<Point, Index>> input;
  input.reserve(static_cast<std::size_t>(n));
  for (Index i = 0; i < n; ++i) input.emplace_back(Point(points(i, 0), points(i, 1), points(i, 2)), i);
  Delaunay delaunay(input.begin(), input.end());  // spatially sorted insertion
  if (static_cast<Index>(delaunay.number_of_vertices()) != n) {
    // A duplicate was merged into an earlier vertex: find the pair to name it.
    std::vector<char> seen(static_cast<std::size_t>(n), 0);
    for (auto v = delaunay.finite_vertices_begin(); v != delaunay.finite_vertices_end(); ++v)
      seen[static_cast<std::size_t>(v->info())] = 1;
    for (Index i = 0; i < n; ++i)
      if (!seen[static_cast<std::size_t>(i)]) {
        const auto twin = delaunay.nearest_vertex(input[static_cast<std::size_t>(i)].first);
        throw Error(detail::concat("alpha_shape: points rows ", twin->info(), " and ", i,
                                   " coincide at (", points.row(i),
                                   "): particles must be at distinct positions"));
      }
  }
  if (delaunay.dimension() < 3) return result;

  // Circumdiameters of the finite cells, in the triangulation's cell order.
  std::vector<double> diameter;
  diameter.reserve(delaunay.number_of_finite_cells());
  double sum = 0;
  Index flat_cells = 0;
  for (auto c = delaunay.finite_cells_begin(); c != delaunay.finite_cells_end(); ++c) {
    const Point& p0 = c->vertex(0)->point();
    const Point& p1 = c->vertex(1)->point();
    const Point& p2 = c->vertex(2)->point();
    const Point& p3 = c->vertex(3)->point();
    // Cospherical particles (a lattice, or one turned by round-off) can give a Delaunay cell
    // whose four vertices are exactly coplanar: its circumsphere is infinite and CGAL's
    // squared_radius would divide by zero. Such a cell holds no volume: it is removed.
    if (CGAL::orientation(p0, p1, p2, p3) == CGAL::COPLANAR) {
      diameter.push_back(std::numeric_limits<double>::infinity());
      ++flat_cells;
      continue;
    }
    const double d = 2.0 * std::sqrt(CGAL::squared_radius(p0, p1, p2, p3));
    diameter.push_back(d);
    sum += d;
  }
  result.delaunay_tetrahedra = static_cast<Index>(diameter.size());
  const Index measured = result.delaunay_tetrahedra - flat_cells;
  result.characteristic_length =
      settings.characteristic_length > 0 ? settings.characteristic_length
      : measured > 0                     ? sum / static_cast<double>(measured)
                                         : 0.0;
  const double limit = settings.alpha * result.characteristic_length;

  // Keep a cell when its diameter is within the limit; number the kept cells.
  for (auto c = delaunay.all_cells_begin(); c != delaunay.all_cells_end(); ++c) c->info() = -1;
  std::size_t k = 0;
  for (auto c = delaunay.finite_cells_begin(); c != delaunay.finite_cells_end(); ++c, ++k) {
    if (diameter[k] > limit) continue;
    c->info() = result.mesh.num_tetrahedra();
    std::array<Index, 4> tet{};
    for (int i = 0; i < 4; ++i) {
      tet[static_cast<std::size_t>(i)] = c->vertex(i)->info();
      result.isolated[static_cast<std::size_t>(c->vertex(i)->info())] = 0;
    }
    // CGAL orients its cells positively in its own convention; the signed volume decides ours.
    if (signed_volume(points.row(tet[0]).transpose(), points.row(tet[1]).transpose(),
                      points.row(tet[2]).transpose(), points.row(tet[3]).transpose()) < 0)
      std::swap(tet[2], tet[3]);
    result.mesh.tetrahedra.push_back(tet);
  }

  // Boundary faces: a kept cell's face whose neighbour is infinite or removed.
  for (auto c = delaunay.finite_cells_begin(); c != delaunay.finite_cells_end(); ++c) {
    if (c->info() < 0) continue;
    for (int f = 0; f < 4; ++f) {
      if (c->neighbor(f)->info() >= 0) continue;
      std::array<Index, 3> face{};
      std::size_t j = 0;
      for (int v = 0; v < 4; ++v)
        if (v != f) face[j++] = c->vertex(v)->info();
      result.mesh.boundary_faces.push_back(face);
      result.mesh.boundary_tags.push_back(0);
    }
  }
  return result;
}

}  // namespace coneflow
