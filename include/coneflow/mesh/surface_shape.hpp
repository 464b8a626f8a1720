// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// A rigid body given by a triangulated surface (an STL or OBJ file, a plane made of two
/// triangles): closest point, outward normal and signed gap with a sign that is right at edges
/// and corners too.

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "coneflow/core/error.hpp"
#include "coneflow/core/types.hpp"
#include "coneflow/mesh/rigid_shape.hpp"
#include "coneflow/mesh/surface_mesh.hpp"

namespace coneflow {

/// A triangulated surface as a rigid body: the material is on the side the triangles' normals
/// point to (right-hand rule; outward for a closed body). The surface may be open (a plane, a
/// slope face): then "inside" is the half-space behind the nearest triangle.
///
/// Why pseudo-normals: the sign of the gap of a point whose nearest surface point is on an edge
/// or a vertex is ambiguous with either adjacent face normal (at a convex edge a point outside
/// can be behind one of them). The sign is taken against the nearest feature's pseudo-normal:
/// the face normal for a face, the sum of the two face normals for an edge, the angle-weighted
/// sum of the face normals for a vertex; for a closed, consistently oriented surface this sign
/// is exact (angle-weighted pseudo-normal theorem of Baerentzen and Aanaes). The returned
/// normal is the face normal on a face and the unit direction between x and its nearest point
/// on an edge or vertex (the pseudo-normal when x is within 1e-9 of the surface's size of it).
///
/// The query is a linear scan over the triangles with a bounding-sphere cut: fine for bodies of
/// hundreds to a few thousand triangles (a footing, a pile); larger surfaces need a tree.
class SurfaceShape final : public RigidShape {
 public:
  /// Builds the shape of `mesh` (`source` names it in messages). Throws Error for what
  /// SurfaceMesh::validate rejects, an empty mesh, a degenerate triangle (area below 1e-12 of
  /// the bounding box diagonal squared), an edge shared by more than two triangles
  /// (non-manifold) and two triangles that run through a shared edge in the same direction
  /// (inconsistent orientation: the inside would be undefined).
  explicit SurfaceShape(SurfaceMesh mesh, std::string source = "SurfaceShape")
      : mesh_(std::move(mesh)), source_(std::move(source)) {
    mesh_.validate(source_);
    const Index nt = mesh_.num_triangles();
    if (nt == 0) throw Error(source_ + ": the surface has no triangles");
    const Eigen::Vector3d lo = mesh_.vertices.colwise().minCoeff().transpose();
    const Eigen::Vector3d hi = mesh_.vertices.colwise().maxCoeff().transpose();
    scale_ = (hi - lo).norm();
    face_normal_.resize(static_cast<std::size_t>(nt));
    center_.resize(static_cast<std::size_t>(nt));
    radius_.resize(static_cast<std::size_t>(nt));
    vertex_normal_.assign(static_cast<std::size_t>(mesh_.num_vertices()), Eigen::Vector3d::Zero());
    for (Index t = 0; t < nt; ++t) {
      const auto& [a, b, c] = corners(t);
      const Eigen::Vector3d n = (b - a).cross(c - a);
      if (!(n.norm() > 2e-12 * scale_ * scale_))
        throw Error(detail::concat(source_, ": triangle ", t, " (vertices ", mesh_.triangles.row(t),
                                   ") is degenerate: area ", n.norm() / 2,
                                   " m^2, allowed > 1e-12 of the bounding box diagonal squared"));
      const auto ts = static_cast<std::size_t>(t);
      face_normal_[ts] = n.normalized();
      center_[ts] = (a + b + c) / 3;
      radius_[ts] = std::max({(a - center_[ts]).norm(), (b - center_[ts]).norm(),
                              (c - center_[ts]).norm()});
      const std::array<Eigen::Vector3d, 3> x{a, b, c};
      for (int k = 0; k < 3; ++k) {  // angle-weighted vertex pseudo-normal
        const Eigen::Vector3d e1 = (x[(k + 1) % 3] - x[k]).normalized();
        const Eigen::Vector3d e2 = (x[(k + 2) % 3] - x[k]).normalized();
        const double angle = std::acos(std::clamp(e1.dot(e2), -1.0, 1.0));
        vertex_normal_[static_cast<std::size_t>(mesh_.triangles(t, k))] += angle * face_normal_[ts];
      }
    }
    // A sum that cancels (two triangles back to back: a surface folded onto itself) has no
    // direction: the vertex's first face normal stands in, so every normal stays a unit vector.
    std::vector<bool> cancelled(vertex_normal_.size());
    for (std::size_t v = 0; v < vertex_normal_.size(); ++v) {
      cancelled[v] = !(vertex_normal_[v].norm() > 1e-12);
      if (!cancelled[v]) vertex_normal_[v].normalize();
    }
    for (Index t = 0; t < nt; ++t)
      for (int k = 0; k < 3; ++k) {
        const auto v = static_cast<std::size_t>(mesh_.triangles(t, k));
        if (cancelled[v]) vertex_normal_[v] = face_normal_[static_cast<std::size_t>(t)], cancelled[v] = false;
      }
    // Edges: at most two triangles each, running through it in opposite directions.
    std::map<std::pair<Index, Index>, std::vector<std::pair<Index, int>>> edges;  // -> (t, +-1)
    for (Index t = 0; t < nt; ++t)
      for (int k = 0; k < 3; ++k) {
        const Index u = mesh_.triangles(t, k), v = mesh_.triangles(t, (k + 1) % 3);
        edges[{std::min(u, v), std::max(u, v)}].push_back({t, u < v ? 1 : -1});
      }
    for (const auto& [key, users] : edges) {
      if (users.size() > 2)
        throw Error(detail::concat(source_, ": edge (", key.first, ", ", key.second, ") is shared by ",
                                   users.size(), " triangles (", users[0].first, ", ",
                                   users[1].first, ", ", users[2].first,
                                   ", ...): non-manifold, allowed at most 2"));
      if (users.size() == 2 && users[0].second == users[1].second)
        throw Error(detail::concat(source_, ": triangles ", users[0].first, " and ", users[1].first,
                                   " run through their shared edge (", key.first, ", ", key.second,
                                   ") in the same direction: inconsistent orientation (flip one)"));
      Eigen::Vector3d n = Eigen::Vector3d::Zero();
      for (const auto& tu : users) n += face_normal_[static_cast<std::size_t>(tu.first)];
      edge_normal_[key] = n.norm() > 0 ? Eigen::Vector3d(n.normalized())
                                       : face_normal_[static_cast<std::size_t>(users[0].first)];
    }
  }

  /// The surface, as given.
  const SurfaceMesh& mesh() const { return mesh_; }

  SurfacePoint closest(const Eigen::Vector3d& x) const override {
    double best = std::numeric_limits<double>::infinity();
    Index best_t = -1;
    int best_feature = 0;
    Eigen::Vector3d best_point = Eigen::Vector3d::Zero();
    for (Index t = 0; t < mesh_.num_triangles(); ++t) {
      const auto ts = static_cast<std::size_t>(t);
      const double lower = (x - center_[ts]).norm() - radius_[ts];
      if (lower > 0 && lower * lower > best) continue;
      int feature = 0;
      const auto& [a, b, c] = corners(t);
      const Eigen::Vector3d p = closest_on_triangle(x, a, b, c, feature);
      const double d2 = (x - p).squaredNorm();
      if (d2 < best) best = d2, best_t = t, best_feature = feature, best_point = p;
    }
    const Eigen::Vector3d pseudo = pseudo_normal(best_t, best_feature);
    const Eigen::Vector3d d = x - best_point;
    const double dist = std::sqrt(best);
    const double sign = d.dot(pseudo) >= 0 ? 1.0 : -1.0;
    SurfacePoint s;
    s.point = best_point;
    s.gap = sign * dist;
    if (best_feature == 0 || !(dist > 1e-9 * scale_))
      s.normal = best_feature == 0 ? face_normal_[static_cast<std::size_t>(best_t)] : pseudo;
    else
      s.normal = sign * d / dist;
    return s;
  }

  std::string describe() const override {
    // The whole surface is part of a run's configuration: a checksum of its coordinates.
    std::uint64_t h = 1469598103934665603ull;
    auto mix = [&h](std::uint64_t v) { h = (h ^ v) * 1099511628211ull; };
    for (Index v = 0; v < mesh_.num_vertices(); ++v)
      for (int k = 0; k < 3; ++k) {
        std::uint64_t bits = 0;
        const double c = mesh_.vertices(v, k);
        std::memcpy(&bits, &c, sizeof bits);
        mix(bits);
      }
    for (Index t = 0; t < mesh_.num_triangles(); ++t)
      for (int k = 0; k < 3; ++k) mix(static_cast<std::uint64_t>(mesh_.triangles(t, k)));
    return detail::concat("surface(", source_, " ", mesh_.num_vertices(), "v ",
                          mesh_.num_triangles(), "t #", h, ")");
  }

 private:
  std::array<Eigen::Vector3d, 3> corners(Index t) const {
    return {mesh_.vertices.row(mesh_.triangles(t, 0)).transpose(),
            mesh_.vertices.row(mesh_.triangles(t, 1)).transpose(),
            mesh_.vertices.row(mesh_.triangles(t, 2)).transpose()};
  }

  /// The pseudo-normal of feature `f` of triangle t: 0 the face, 1..3 vertex f-1, 4..6 the edge
  /// from local vertex f-4 to the next.
  Eigen::Vector3d pseudo_normal(Index t, int f) const {
    if (f == 0) return face_normal_[static_cast<std::size_t>(t)];
    if (f <= 3) return vertex_normal_[static_cast<std::size_t>(mesh_.triangles(t, f - 1))];
    const Index u = mesh_.triangles(t, f - 4), v = mesh_.triangles(t, (f - 3) % 3);
    return edge_normal_.at({std::min(u, v), std::max(u, v)});
  }

  /// The nearest point of triangle (a, b, c) to p, by the Voronoi region of p (vertex, edge or
  /// face, in barycentric terms), and which feature it is on (see pseudo_normal).
  static Eigen::Vector3d closest_on_triangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                                             const Eigen::Vector3d& b, const Eigen::Vector3d& c,
                                             int& feature) {
    const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
    const double d1 = ab.dot(ap), d2 = ac.dot(ap);
    if (d1 <= 0 && d2 <= 0) return feature = 1, a;
    const Eigen::Vector3d bp = p - b;
    const double d3 = ab.dot(bp), d4 = ac.dot(bp);
    if (d3 >= 0 && d4 <= d3) return feature = 2, b;
    const double vc = d1 * d4 - d3 * d2;
    if (vc <= 0 && d1 >= 0 && d3 <= 0) return feature = 4, Eigen::Vector3d(a + d1 / (d1 - d3) * ab);
    const Eigen::Vector3d cp = p - c;
    const double d5 = ab.dot(cp), d6 = ac.dot(cp);
    if (d6 >= 0 && d5 <= d6) return feature = 3, c;
    const double vb = d5 * d2 - d1 * d6;
    if (vb <= 0 && d2 >= 0 && d6 <= 0) return feature = 6, Eigen::Vector3d(a + d2 / (d2 - d6) * ac);
    const double va = d3 * d6 - d5 * d4;
    if (va <= 0 && d4 - d3 >= 0 && d5 - d6 >= 0)
      return feature = 5, Eigen::Vector3d(b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b));
    const double s = 1 / (va + vb + vc);
    feature = 0;
    return a + ab * (vb * s) + ac * (vc * s);
  }

  SurfaceMesh mesh_;
  std::string source_;
  double scale_ = 0;
  std::vector<Eigen::Vector3d> face_normal_, center_, vertex_normal_;
  std::vector<double> radius_;
  std::map<std::pair<Index, Index>, Eigen::Vector3d> edge_normal_;
};

}  // namespace coneflow
