// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Structured, graded tetrahedral meshes of soil slopes: a prismatic (plane-strain) slope and a
/// 3D slope with a turning corner (convex or concave), built by mapping a Kuhn-split box mesh.

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "coneflow/mesh/boundary_faces.hpp"
#include "coneflow/mesh/box.hpp"
#include "coneflow/mesh/tetra_mesh.hpp"

namespace coneflow {

/// Boundary tags of slope_mesh(): the base (fixed), the four lateral planes (rollers) and the
/// ground surface (toe, face and crest: free).
enum SlopeTag : Index {
  kSlopeBase = 1,    ///< z = -foundation_depth
  kSlopeXMin = 2,    ///< x = -toe_extent (in front of the toe)
  kSlopeXMax = 3,    ///< x = gradient height + crest_extent (behind the crest)
  kSlopeYMin = 4,    ///< y = 0 (plane) or y = -toe_extent (corner)
  kSlopeYMax = 5,    ///< y = width (plane) or y = gradient height + arm_length (corner)
  kSlopeSurface = 6  ///< the ground surface: toe, slope face(s), crest
};

/// Which slope slope_mesh() builds.
enum class SlopeKind {
  Plane,         ///< prismatic slope, one layer of cells across the width (plane strain)
  ConvexCorner,  ///< two faces meeting at 90 deg in plan, the high ground a quadrant (a nose)
  ConcaveCorner  ///< two faces meeting at 90 deg in plan, the low ground a quadrant (a bay)
};

/// Stable lowercase name of a kind ("plane", "convex", "concave").
inline const char* to_string(SlopeKind k) {
  switch (k) {
    case SlopeKind::Plane:
      return "plane";
    case SlopeKind::ConvexCorner:
      return "convex";
    case SlopeKind::ConcaveCorner:
      return "concave";
  }
  return "unknown";
}

/// Geometry of a slope [m]. Coordinates: z up, the toe line of the face through the origin, the
/// ground z = 0 in front of the toe, the crest z = height behind it.
///
/// Plane: the face is z = x / gradient for 0 <= x <= gradient * height (gradient = horizontal
/// per vertical: 2 is a 1:2 slope, 0 a vertical cut); the domain is x in [-toe_extent,
/// gradient*height + crest_extent], y in [0, width], z from -foundation_depth to the ground.
///
/// Corner (gradient > 0): two faces z = x / gradient and z = y / gradient (0 <= x, y <=
/// gradient*height) meet at 90 deg in plan. Convex: the ground is z = clamp(min(x, y)/gradient,
/// 0, height), the high ground the quadrant x, y > gradient*height. Concave: z = clamp(max(x, y)
/// / gradient, 0, height), the low ground the quadrant x, y < 0. The plan is x in [-toe_extent,
/// gradient*height + crest_extent], y in [-toe_extent, gradient*height + arm_length]. Convex:
/// the face x = gradient z runs along y as an arm of length arm_length past the corner's crest,
/// the face y = gradient z along x for crest_extent (one face's arm is the other's crest).
/// Concave: both faces run toe_extent past the corner's toe (the arms lie over y < 0 and x < 0),
/// the high ground behind them is crest_extent and arm_length deep. The model's ends cut the
/// arms with planes on which slope_mesh's users put rollers (mirror planes). `width` is not used.
///
/// Defaults near the paper's Fig. 10a (height 10 m, 1:2).
struct SlopeGeometry {
  SlopeKind kind = SlopeKind::Plane;  ///< plane strain, or a convex or concave corner
  double height = 10;            ///< H [m], > 0
  double gradient = 2;           ///< horizontal per vertical of the face(s), >= 0 (> 0 corner)
  double foundation_depth = 10;  ///< soil below the toe [m], > 0
  double toe_extent = 20;        ///< ground in front of the toe [m], > 0
  double crest_extent = 20;      ///< ground behind the crest [m], > 0
  double arm_length = 20;        ///< corner: length of the y arm past the crest [m], > 0
  double width = 1;              ///< plane: thickness of the prism in y [m], > 0

  /// Throws Error naming the first invalid field.
  void validate() const {
    auto positive = [](const char* name, double v) {
      if (!(std::isfinite(v) && v > 0)) detail::throw_invalid(name, v, "finite and > 0 [m]");
    };
    positive("SlopeGeometry.height", height);
    positive("SlopeGeometry.foundation_depth", foundation_depth);
    positive("SlopeGeometry.toe_extent", toe_extent);
    positive("SlopeGeometry.crest_extent", crest_extent);
    positive("SlopeGeometry.arm_length", arm_length);
    positive("SlopeGeometry.width", width);
    const bool corner = kind != SlopeKind::Plane;
    if (!(std::isfinite(gradient) && (corner ? gradient > 0 : gradient >= 0) && gradient <= 20))
      detail::throw_invalid("SlopeGeometry.gradient", gradient,
                            corner ? "in (0, 20] (horizontal per vertical) for a corner slope"
                                   : "in [0, 20] (horizontal per vertical; 0: a vertical cut)");
  }
  /// Horizontal run of a face, gradient * height [m].
  double run() const { return gradient * height; }
};

namespace detail {

/// Power-graded coordinates of n + 1 lines from `a` (fine end) to `b`: a + (b - a) (i/n)^p.
inline std::vector<double> graded_lines(double a, double b, Index n, double p) {
  std::vector<double> x(static_cast<std::size_t>(n + 1));
  for (Index i = 0; i <= n; ++i)
    x[static_cast<std::size_t>(i)] =
        i == n ? b : a + (b - a) * std::pow(static_cast<double>(i) / static_cast<double>(n), p);
  return x;
}

/// Cells of a graded region of length `extent` whose first cell is about `h`.
inline Index graded_cells(double extent, double h, double p) {
  return std::max<Index>(1, static_cast<Index>(std::ceil(std::pow(extent / h, 1.0 / p) - 1e-9)));
}

/// Lines of an axis: [-front, 0] graded towards 0, [0, run] uniform (n_run cells), [run, run +
/// back] graded towards run. Returns the coordinates; `first_run` gets the index of the line 0.
inline std::vector<double> slope_axis(double front, double run, Index n_run, double back, double h,
                                      double p, Index& first_run) {
  std::vector<double> lines;
  const std::vector<double> f = graded_lines(0.0, -front, graded_cells(front, h, p), p);
  for (auto it = f.rbegin(); it != f.rend(); ++it) lines.push_back(*it);
  first_run = static_cast<Index>(lines.size()) - 1;
  for (Index i = 1; i <= n_run; ++i)
    lines.push_back(i == n_run ? run : run * static_cast<double>(i) / static_cast<double>(n_run));
  const std::vector<double> g = graded_lines(run, run + back, graded_cells(back, h, p), p);
  for (std::size_t i = 1; i < g.size(); ++i) lines.push_back(g[i]);
  return lines;
}

/// Keeps the tetrahedra `keep` selects, drops unused vertices, and tags the boundary faces by
/// position (exact coordinates: every boundary vertex was placed on its plane exactly).
template <class Keep>
TetraMesh finish_slope_mesh(const TetraMesh& full, Keep keep, double xmin, double xmax, double ymin,
                            double ymax, double zmin) {
  TetraMesh mesh;
  std::vector<Index> renumber(static_cast<std::size_t>(full.num_vertices()), -1);
  Index nv = 0;
  for (std::size_t t = 0; t < full.tetrahedra.size(); ++t) {
    if (!keep(full.tetrahedra[t])) continue;
    std::array<Index, 4> tet = full.tetrahedra[t];
    for (Index& v : tet) {
      Index& r = renumber[static_cast<std::size_t>(v)];
      if (r < 0) r = nv++;
      v = r;
    }
    mesh.tetrahedra.push_back(tet);
  }
  mesh.vertices.resize(nv, 3);
  for (Index v = 0; v < full.num_vertices(); ++v)
    if (renumber[static_cast<std::size_t>(v)] >= 0)
      mesh.vertices.row(renumber[static_cast<std::size_t>(v)]) = full.vertices.row(v);
  for (const BoundaryFace& f : extract_boundary_faces(mesh)) {
    auto all = [&](int d, double value) {
      for (Index v : f.vertices)
        if (mesh.vertices(v, d) != value) return false;
      return true;
    };
    Index tag = kSlopeSurface;
    if (all(2, zmin))
      tag = kSlopeBase;
    else if (all(0, xmin))
      tag = kSlopeXMin;
    else if (all(0, xmax))
      tag = kSlopeXMax;
    else if (all(1, ymin))
      tag = kSlopeYMin;
    else if (all(1, ymax))
      tag = kSlopeYMax;
    mesh.boundary_faces.push_back(f.vertices);
    mesh.boundary_tags.push_back(tag);
  }
  return mesh;
}

}  // namespace detail

/// Tetrahedral mesh of the slope `g` with about `cells_per_height` cells over the height H near
/// the face (cell size h = H / cells_per_height there), graded (power 1.5) to coarser cells
/// towards the far ends and the base. Boundary faces are tagged by SlopeTag.
///
/// Why a mapped structured mesh and not CGAL Mesh_3: it is deterministic (the same mesh on every
/// machine and run, so FOS tables are reproducible), fast (milliseconds), needs no CGAL, and its
/// faces are exact planes, so the mesh's volume is the domain's. Construction: a box mesh of
/// logical cells (box_mesh's Kuhn split, conforming) whose vertices are moved:
///
/// Plane: logical columns over x at z <= 0 (toe region graded towards the toe, round(gradient *
/// cells_per_height) uniform cells under the face, the crest region graded towards the crest),
/// rows over z (foundation graded towards z = 0, cells_per_height uniform rows over the height).
/// Above z = 0 a column at x0 (its position at z = 0, x0 >= 0) sits at x = g z + (X - g z) x0 / X,
/// X the far end: the rows shear with the face (a vertical cut included). Cells of the toe
/// columns above z = 0 are dropped. One cell layer in y.
///
/// Corner: a plan grid (x and y lines as the plane's x lines, the same uniform lines under both
/// faces, so the crease x = y of the ground lies on the Kuhn split's diagonals) and vertical
/// lines from the base to the ground, each with nz uniform cells, nz = round((H + D)/h). The
/// ground is linear on every top triangle, so the mesh surface is the exact ground.
///
/// Throws Error for invalid geometry or cells_per_height outside 1..200.
inline TetraMesh slope_mesh(const SlopeGeometry& g, Index cells_per_height) {
  g.validate();
  if (cells_per_height < 1 || cells_per_height > 200)
    detail::throw_invalid("slope_mesh cells_per_height", cells_per_height, "1..200");
  constexpr double p = 1.5;
  const double H = g.height, D = g.foundation_depth, run = g.run();
  const double h = H / static_cast<double>(cells_per_height);
  const Index n_run = static_cast<Index>(std::lround(g.gradient * cells_per_height));
  Index x0 = 0;
  const std::vector<double> xs =
      detail::slope_axis(g.toe_extent, run, n_run, g.crest_extent, h, p, x0);
  const Index nx = static_cast<Index>(xs.size()) - 1;
  const double xmin = xs.front(), xmax = xs.back();

  if (g.kind == SlopeKind::Plane) {
    const Index nd = detail::graded_cells(D, h, p), nh = cells_per_height, nz = nd + nh;
    const std::vector<double> zd = detail::graded_lines(0.0, -D, nd, p);
    TetraMesh full =
        box_mesh(Eigen::Vector3d::Zero(),
                 Eigen::Vector3d(static_cast<double>(nx), 1.0, static_cast<double>(nz)), nx, 1, nz);
    for (Index v = 0; v < full.num_vertices(); ++v) {
      const Index i = static_cast<Index>(std::lround(full.vertices(v, 0)));
      const Index k = static_cast<Index>(std::lround(full.vertices(v, 2)));
      const double x_base = xs[static_cast<std::size_t>(i)];
      double x = x_base, z = 0;
      if (k <= nd) {
        z = zd[static_cast<std::size_t>(nd - k)];
      } else {
        z = k == nz ? H : H * static_cast<double>(k - nd) / static_cast<double>(nh);
        if (i >= x0 && i < nx) x = g.gradient * z + (xmax - g.gradient * z) * (x_base / xmax);
      }
      full.vertices(v, 0) = x;
      full.vertices(v, 1) = full.vertices(v, 1) == 0 ? 0.0 : g.width;
      full.vertices(v, 2) = z;
    }
    // The logical cell of a Kuhn tetrahedron is at its lowest vertex (index-wise): drop the toe
    // columns' cells above z = 0 (logical i < x0, k >= nd). Decided on the logical indices,
    // recovered from the vertex numbering i + (nx+1)(j + 2k).
    auto keep = [&](const std::array<Index, 4>& tet) {
      Index imin = nx, kmin = nz;
      for (Index v : tet) {
        imin = std::min(imin, v % (nx + 1));
        kmin = std::min(kmin, v / (2 * (nx + 1)));
      }
      return !(imin < x0 && kmin >= nd);
    };
    return detail::finish_slope_mesh(full, keep, xmin, xmax, 0.0, g.width, -D);
  }

  Index y0 = 0;
  const std::vector<double> ys =
      detail::slope_axis(g.toe_extent, run, n_run, g.arm_length, h, p, y0);
  const Index ny = static_cast<Index>(ys.size()) - 1;
  const Index nz = std::max<Index>(2, static_cast<Index>(std::lround((H + D) / h)));
  const bool convex = g.kind == SlopeKind::ConvexCorner;
  auto ground = [&](double x, double y) {
    const double s = convex ? std::min(x, y) : std::max(x, y);
    return std::clamp(s / g.gradient, 0.0, H);
  };
  TetraMesh full = box_mesh(
      Eigen::Vector3d::Zero(),
      Eigen::Vector3d(static_cast<double>(nx), static_cast<double>(ny), static_cast<double>(nz)),
      nx, ny, nz);
  for (Index v = 0; v < full.num_vertices(); ++v) {
    const Index i = static_cast<Index>(std::lround(full.vertices(v, 0)));
    const Index j = static_cast<Index>(std::lround(full.vertices(v, 1)));
    const Index k = static_cast<Index>(std::lround(full.vertices(v, 2)));
    const double x = xs[static_cast<std::size_t>(i)], y = ys[static_cast<std::size_t>(j)];
    const double top = ground(x, y);
    full.vertices(v, 0) = x;
    full.vertices(v, 1) = y;
    full.vertices(v, 2) =
        k == 0 ? -D : (k == nz ? top : -D + (top + D) * static_cast<double>(k) / nz);
  }
  return detail::finish_slope_mesh(
      full, [](const std::array<Index, 4>&) { return true; }, xmin, xmax, ys.front(), ys.back(),
      -D);
}

}  // namespace coneflow
