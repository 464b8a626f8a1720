// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Where points lie in a tetrahedral mesh: the element that holds each one and its barycentric
/// coordinates there, or, for a point outside the mesh, the closest point of the mesh. The PFEM
/// maps its fields from the old mesh to the new one this way (step 4 of the loop, the Unique
/// Element Method): every new node takes its values from one old element.
///
/// Elements are taken as straight-sided: the affine map of their four vertices. A curved
/// (isoparametric) P2 element is located by its vertices' tetrahedron.

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <vector>

#include <Eigen/Core>
#include <Eigen/LU>

#include "coneflow/core/error.hpp"
#include "coneflow/core/parallel_failure.hpp"
#include "coneflow/core/types.hpp"
#include "coneflow/fem/tet_geometry.hpp"
#include "coneflow/mesh/boundary_faces.hpp"
#include "coneflow/mesh/tetra_mesh.hpp"

namespace coneflow {

/// The result of PointLocator::locate().
struct Location {
  /// The element (-1 only for a mesh without elements).
  Index tetrahedron = -1;
  /// Barycentric coordinates (lambda_0..lambda_3, summing to 1) of the point in the element, or,
  /// outside the mesh, of its closest point in the element (each then in [0, 1]).
  std::array<double, 4> barycentric{};
  /// 0 for a point in the mesh, else its distance to the mesh [m].
  double distance = 0;
  /// The reference coordinates (xi, eta, zeta) = (lambda_1, lambda_2, lambda_3), for the shape
  /// functions of fem/reference_tetrahedron.hpp.
  Eigen::Vector3d reference() const { return {barycentric[1], barycentric[2], barycentric[3]}; }
};

/// Locates points in a mesh through a uniform grid of buckets over its bounding box, each
/// element listed in the buckets its bounding box overlaps (about one element per bucket).
///
/// A point inside goes to the element that holds it most deeply (the largest smallest
/// barycentric coordinate; the lower index on a tie), so that a point on a shared face, edge or
/// vertex gets one element, the same every time. A point outside goes to the element with the
/// closest point, found by searching rings of buckets outward until no unsearched bucket can be
/// closer. The locator copies what it needs: the mesh may change or go afterwards.
class PointLocator {
 public:
  /// Throws Error (tet_geometry's) for an inverted or degenerate element or a non-finite
  /// coordinate: the mesh's validate() and fix_orientation() come first.
  explicit PointLocator(const TetraMesh& mesh) {
    const Index nt = mesh.num_tetrahedra();
    geometry_.reserve(static_cast<std::size_t>(nt));
    std::vector<Eigen::Vector3d> lo(static_cast<std::size_t>(nt)), hi(static_cast<std::size_t>(nt));
    if (nt == 0) return;
    box_lo_ = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
    box_hi_ = -box_lo_;
    for (Index t = 0; t < nt; ++t) {
      geometry_.push_back(tet_geometry(mesh.tet_vertices(t), t));
      const TetVertices& x = geometry_.back().vertices;
      const Eigen::Vector3d l = x.colwise().minCoeff().transpose(), h = x.colwise().maxCoeff().transpose();
      lo[static_cast<std::size_t>(t)] = l;
      hi[static_cast<std::size_t>(t)] = h;
      box_lo_ = box_lo_.cwiseMin(l);
      box_hi_ = box_hi_.cwiseMax(h);
    }
    // About one element per bucket, buckets as cubic as the box allows.
    const Eigen::Vector3d extent = (box_hi_ - box_lo_).cwiseMax(1e-300);
    const double side = std::cbrt(extent.prod() / static_cast<double>(nt));
    for (int a = 0; a < 3; ++a) {
      dims_[a] = static_cast<Index>(std::clamp(std::ceil(extent[a] / side), 1.0, 1024.0));
      cell_[a] = extent[a] / static_cast<double>(dims_[a]);
    }
    min_cell_ = cell_.minCoeff();
    const std::size_t cells = static_cast<std::size_t>(dims_[0]) * dims_[1] * dims_[2];
    start_.assign(cells + 1, 0);
    for (int pass = 0; pass < 2; ++pass) {  // count, then fill
      std::vector<Index> fill;
      if (pass == 1) {
        for (std::size_t c = 0; c < cells; ++c) start_[c + 1] += start_[c];
        members_.resize(static_cast<std::size_t>(start_[cells]));
        fill.assign(start_.begin(), start_.end() - 1);
      }
      for (Index t = 0; t < nt; ++t) {
        const std::array<Index, 3> c0 = cell_of(lo[static_cast<std::size_t>(t)]);
        const std::array<Index, 3> c1 = cell_of(hi[static_cast<std::size_t>(t)]);
        for (Index k = c0[2]; k <= c1[2]; ++k)
          for (Index j = c0[1]; j <= c1[1]; ++j)
            for (Index i = c0[0]; i <= c1[0]; ++i) {
              const std::size_t c = flat(i, j, k);
              if (pass == 0)
                ++start_[c + 1];
              else
                members_[static_cast<std::size_t>(fill[c]++)] = t;
            }
      }
    }
  }

  /// The location of p (see the class). Throws Error for a non-finite point.
  Location locate(const Eigen::Vector3d& p) const {
    if (!p.allFinite())
      throw Error(detail::concat("PointLocator::locate: point (", p.transpose(),
                                 "): coordinates must be finite"));
    Location best;
    if (geometry_.empty()) return best;
    const std::array<Index, 3> home = cell_of(p);
    // Inside: every element holding p overlaps p's bucket.
    double best_depth = -std::numeric_limits<double>::infinity();
    const std::size_t c = flat(home[0], home[1], home[2]);
    for (Index m = start_[c]; m < start_[c + 1]; ++m) {
      const Index t = members_[static_cast<std::size_t>(m)];
      const std::array<double, 4> lambda = barycentric(t, p);
      const double depth = *std::min_element(lambda.begin(), lambda.end());
      if (depth >= -kInsideTolerance && (depth > best_depth || (depth == best_depth && t < best.tetrahedron))) {
        best_depth = depth;
        best.tetrahedron = t;
        best.barycentric = lambda;
      }
    }
    if (best.tetrahedron >= 0) return best;
    // Outside: rings of buckets around p's (clamped) bucket. An element listed only in buckets
    // beyond ring r is at least r * min_cell_ away, so the search stops once the best is closer.
    best.distance = std::numeric_limits<double>::infinity();
    const Index max_ring = std::max({dims_[0], dims_[1], dims_[2]});
    for (Index r = 0; r <= max_ring; ++r) {
      for (Index k = home[2] - r; k <= home[2] + r; ++k)
        for (Index j = home[1] - r; j <= home[1] + r; ++j)
          for (Index i = home[0] - r; i <= home[0] + r; ++i) {
            if (std::max({std::abs(i - home[0]), std::abs(j - home[1]), std::abs(k - home[2])}) != r)
              continue;  // not on ring r
            if (i < 0 || j < 0 || k < 0 || i >= dims_[0] || j >= dims_[1] || k >= dims_[2]) continue;
            const std::size_t cc = flat(i, j, k);
            for (Index m = start_[cc]; m < start_[cc + 1]; ++m)
              consider_outside(members_[static_cast<std::size_t>(m)], p, best);
          }
      if (best.distance <= static_cast<double>(r) * min_cell_) break;
    }
    return best;
  }

  /// locate() for each row of `points` (N x 3), on the OpenMP threads.
  std::vector<Location> locate_all(const Eigen::Matrix<double, Eigen::Dynamic, 3>& points) const {
    const Index n = static_cast<Index>(points.rows());
    for (Index i = 0; i < n; ++i)
      if (!points.row(i).allFinite())
        throw Error(detail::concat("PointLocator::locate_all: points row ", i, " = (",
                                   points.row(i), "): coordinates must be finite"));
    std::vector<Location> out(static_cast<std::size_t>(n));
    detail::ParallelFailure failure;  // e.g. bad_alloc: it must not leave the OpenMP region
#pragma omp parallel for schedule(dynamic, 256)
    for (Index i = 0; i < n; ++i)
      failure.guard(i, [&] { out[static_cast<std::size_t>(i)] = locate(points.row(i).transpose()); });
    failure.rethrow_if_any();
    return out;
  }

  /// Buckets per axis of the grid.
  std::array<Index, 3> grid() const { return dims_; }

  /// Barycentric coordinates (summing to 1) of any point p in element t's affine map, with the
  /// arithmetic locate() uses; outside the element some are negative. The field mapping
  /// evaluates an element's linear field a little beyond it this way (pfem/field_mapping.hpp).
  /// t must be an element of the mesh (0..elements - 1): not checked, it runs once per point.
  std::array<double, 4> barycentric(Index t, const Eigen::Vector3d& p) const {
    const TetGeometry& g = geometry_[static_cast<std::size_t>(t)];
    const Eigen::Vector3d l = g.inverse_jacobian * (p - g.vertices.row(0).transpose());
    return {1.0 - l.sum(), l[0], l[1], l[2]};
  }

 private:
  // A point counts as inside an element when no barycentric coordinate is below -1e-12: the
  // coordinates of a point on a face computed in two neighbours differ by rounding.
  static constexpr double kInsideTolerance = 1e-12;

  // Closest point of element t to p (outside the element): the closest of its four faces'.
  void consider_outside(Index t, const Eigen::Vector3d& p, Location& best) const {
    const TetVertices& x = geometry_[static_cast<std::size_t>(t)].vertices;
    for (const auto& f : kTetrahedronFaces) {
      const Eigen::Vector3d q = closest_on_triangle(p, x.row(f[0]).transpose(), x.row(f[1]).transpose(),
                                                    x.row(f[2]).transpose());
      const double d = (p - q).norm();
      if (d < best.distance || (d == best.distance && t < best.tetrahedron)) {
        best.distance = d;
        best.tetrahedron = t;
        std::array<double, 4> lambda = barycentric(t, q);
        double sum = 0;
        for (double& v : lambda) sum += (v = std::max(v, 0.0));  // rounding below 0 on the face
        for (double& v : lambda) v /= sum;
        best.barycentric = lambda;
      }
    }
  }

  // The point of triangle (a, b, c) closest to p, by the region of the triangle's plane p
  // projects into (vertex, edge or face).
  static Eigen::Vector3d closest_on_triangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                                             const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
    const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
    const double d1 = ab.dot(ap), d2 = ac.dot(ap);
    if (d1 <= 0 && d2 <= 0) return a;
    const Eigen::Vector3d bp = p - b;
    const double d3 = ab.dot(bp), d4 = ac.dot(bp);
    if (d3 >= 0 && d4 <= d3) return b;
    const double vc = d1 * d4 - d3 * d2;
    if (vc <= 0 && d1 >= 0 && d3 <= 0) return a + (d1 / (d1 - d3)) * ab;
    const Eigen::Vector3d cp = p - c;
    const double d5 = ab.dot(cp), d6 = ac.dot(cp);
    if (d6 >= 0 && d5 <= d6) return c;
    const double vb = d5 * d2 - d1 * d6;
    if (vb <= 0 && d2 >= 0 && d6 <= 0) return a + (d2 / (d2 - d6)) * ac;
    const double va = d3 * d6 - d5 * d4;
    if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0)
      return b + ((d4 - d3) / ((d4 - d3) + (d5 - d6))) * (c - b);
    const double denom = 1.0 / (va + vb + vc);
    return a + ab * (vb * denom) + ac * (vc * denom);
  }

  // The bucket of p, clamped into the grid.
  std::array<Index, 3> cell_of(const Eigen::Vector3d& p) const {
    std::array<Index, 3> c{};
    for (int a = 0; a < 3; ++a) {
      const double u = std::floor((p[a] - box_lo_[a]) / cell_[a]);
      c[static_cast<std::size_t>(a)] =
          static_cast<Index>(std::clamp(u, 0.0, static_cast<double>(dims_[a] - 1)));
    }
    return c;
  }
  std::size_t flat(Index i, Index j, Index k) const {
    return static_cast<std::size_t>(i) +
           static_cast<std::size_t>(dims_[0]) *
               (static_cast<std::size_t>(j) + static_cast<std::size_t>(dims_[1]) * static_cast<std::size_t>(k));
  }

  std::vector<TetGeometry> geometry_;  // per element: vertices, J^{-1} (checked by tet_geometry)
  Eigen::Vector3d box_lo_ = Eigen::Vector3d::Zero(), box_hi_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d cell_ = Eigen::Vector3d::Ones();
  double min_cell_ = 1;
  std::array<Index, 3> dims_{{1, 1, 1}};
  std::vector<Index> start_, members_;  // CSR: bucket -> elements
};

}  // namespace coneflow
