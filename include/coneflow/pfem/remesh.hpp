// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Quality remeshing of the domain alpha_shape() recognised: the second stage of the PFEM
/// remeshing (after boundary recognition, before the mapping of the fields).
///
/// The alpha shape's tetrahedra are the Delaunay tetrahedra of the particles, and a Delaunay
/// tetrahedralisation of well-spaced points still has slivers (four nearly cospherical
/// vertices, dihedral angles near 0 and 180 degrees): a jittered lattice of 1000 particles gives
/// about 1% of its tetrahedra below 5 degrees, some below 0.3. Those elements ruin the step
/// problem, so the domain is improved with its boundary kept. Three methods:
///
/// - keep_particles: every particle stays a vertex where it is. Worst element first, an element
///   below RemeshSettings::flip_goal_deg is replaced by the best of its 2-3 flips (through a
///   face) and 3-2 flips (of an edge with three elements) that raises the smallest angle of the
///   elements involved; an element still below 5 degrees then has its interior vertices tried
///   at nearby positions (a pattern search on the smallest angle of their elements), and the
///   flips run again. Only those few vertices move.
/// - isotropic: CGAL's isotropic tetrahedral remeshing (Tetrahedral_remeshing package) with the
///   boundary protected: edge splits and collapses towards a target edge length, edge flips of
///   any degree, Laplacian smoothing of every interior vertex. Better angles on average, and the
///   element size follows the target whatever the particles did, but every interior particle
///   moves (the paper erases the interior particles and remeshes with TetGen: this is that in
///   effect).
/// - automatic (the default): keep_particles, and isotropic on its result when it leaves an
///   element below 5 degrees.
///
/// Why automatic, measured on jittered lattice clouds (0.3 spacing; box 1400 to 18000
/// tetrahedra, ball with a surface layer 3500 to 62000, boxes with rough faces 7000 to 34000):
/// keep_particles left no element below 5 degrees on every box and ball (smallest 5.2 to 10.7),
/// moved 0 to 10 particles of 343 to 10658 and took 0.003, 0.026 and 0.11 s at 1400, 4900 and
/// 18000 tetrahedra; isotropic reached 10 to 15 degrees but left one ball at 0.45, moved every
/// interior particle (45 to 75% of them all) and took 0.08, 0.29 and 1.4 s. Keeping the
/// particles keeps the mapping's diffusion away from all but a handful of nodes, at a tenth of
/// the time; where it cannot clear a sliver (1 of 34000 on a rough-faced box) isotropic can.
///
/// In every method the boundary vertices and boundary faces are never touched, so every boundary
/// particle stays where it is and the volume is the recognised one to round-off, except for
/// boundary slivers no interior operation can reach, which are peeled
/// (RemeshSettings::peel_below_deg, RemeshReport::peeled_volume: on the rough-faced boxes 0 to 6
/// caps, at most 1e-4 of the volume).
///
/// CGAL's remeshing packages are GPL-3.0-or-later.

#include <algorithm>
#include <array>
#include <cmath>
#include <iostream>
#include <limits>
#include <set>
#include <streambuf>
#include <unordered_map>
#include <utility>
#include <vector>

#include <CGAL/Delaunay_triangulation_3.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Tetrahedral_remeshing/Remeshing_triangulation_3.h>
#include <CGAL/Triangulation_vertex_base_with_info_3.h>
#include <CGAL/tetrahedral_remeshing.h>

#include <Eigen/Core>

#include "coneflow/core/error.hpp"
#include "coneflow/core/timer.hpp"
#include "coneflow/core/types.hpp"
#include "coneflow/mesh/mesh_quality.hpp"
#include "coneflow/mesh/tetra_mesh.hpp"
#include "coneflow/pfem/alpha_shape.hpp"

namespace coneflow {

/// How remesh() improves the domain (see the file comment for what each does and costs).
enum class RemeshMethod {
  keep_particles,  ///< flips, and a few vertices moved: the particles stay
  isotropic,       ///< CGAL's isotropic remeshing: every interior particle moves
  automatic        ///< keep_particles, then isotropic if an element below 5 degrees is left
};

/// Settings of remesh().
struct RemeshSettings {
  /// The method; automatic by default.
  RemeshMethod method = RemeshMethod::automatic;
  /// keep_particles: elements whose smallest dihedral angle is below this [degrees] are
  /// flipped when a flip raises it. Higher removes more 5-15 degree elements (and a few more
  /// elements merge: a 3-2 flip makes two of three). Must be in (0, 60].
  double flip_goal_deg = 15;
  /// isotropic: the edge length aimed at [m]: interior edges longer than 4/3 of it are split,
  /// shorter than 4/5 of it collapsed. 0 (the default): the mean edge length of the recognised
  /// domain, which keeps the element count about the same from step to step. A target well
  /// above the boundary's spacing leaves poor elements against the protected boundary (twice
  /// the mean on the test box: 1.2 degrees). Must be >= 0 and finite. (Uniform only: CGAL
  /// 5.5's remeshing reads its sizing field at one point.)
  double target_edge_length = 0;
  /// isotropic: rounds of split, collapse, flip and smooth; CGAL follows them with 3 rounds of
  /// flip and smooth. More rounds raise the smallest angle and cost time. Must be >= 1.
  int iterations = 1;
  /// Boundary slivers below this smallest dihedral angle [degrees] are peeled off: a tetrahedron
  /// with two or three faces on the boundary (so all its vertices on it) whose removal leaves
  /// every vertex in some other tetrahedron. Such a cap is flat and sits on the protected
  /// boundary, where keep_particles' flips cannot reach it (isotropic's flips of any degree
  /// sometimes can). Peeling changes the boundary and the volume by the caps' volume
  /// (RemeshReport::peeled_volume); automatic peels before it decides, so caps alone do not
  /// send it to isotropic. 0 turns peeling off: the volume is then exact, and automatic falls
  /// back to isotropic where caps are left. Must be in [0, 60].
  double peel_below_deg = 5;

  /// Throws Error naming the first invalid field, its value and what is allowed.
  void validate() const {
    if (method != RemeshMethod::keep_particles && method != RemeshMethod::isotropic &&
        method != RemeshMethod::automatic)
      detail::throw_invalid("RemeshSettings.method", static_cast<int>(method),
                            "keep_particles, isotropic or automatic");
    if (!(flip_goal_deg > 0 && flip_goal_deg <= 60))
      detail::throw_invalid("RemeshSettings.flip_goal_deg", flip_goal_deg,
                            "an angle in (0, 60] degrees");
    if (!(target_edge_length >= 0) || !std::isfinite(target_edge_length))
      detail::throw_invalid("RemeshSettings.target_edge_length", target_edge_length,
                            "a finite length >= 0 (0: the mean edge length of the domain)");
    if (iterations < 1)
      detail::throw_invalid("RemeshSettings.iterations", iterations, "an integer >= 1");
    if (!(peel_below_deg >= 0 && peel_below_deg <= 60))
      detail::throw_invalid("RemeshSettings.peel_below_deg", peel_below_deg,
                            "an angle in [0, 60] degrees (0: no peeling)");
  }
};

/// What remesh() did and the quality of the new mesh.
struct RemeshReport {
  /// The method that made the mesh: keep_particles or isotropic (automatic reports which).
  RemeshMethod method = RemeshMethod::keep_particles;
  double min_dihedral_deg = 0;        ///< smallest dihedral angle of the new mesh [degrees]
  double max_dihedral_deg = 0;        ///< largest dihedral angle of the new mesh [degrees]
  Index below_5_deg = 0;              ///< new tetrahedra with a dihedral angle below 5 degrees
  double input_min_dihedral_deg = 0;  ///< smallest dihedral angle of the recognised domain
  Index input_below_5_deg = 0;        ///< recognised tetrahedra with an angle below 5 degrees
  double recognised_volume = 0;       ///< volume of the alpha shape's tetrahedra [m^3]
  double mesh_volume = 0;             ///< volume of the new mesh [m^3] (= recognised - peeled)
  double peeled_volume = 0;           ///< volume of the peeled boundary slivers [m^3]
  Index peeled_elements = 0;          ///< boundary slivers peeled off
  Index flips = 0;  ///< 2-3 and 3-2 flips keep_particles made (also before a fallback)
  double target_edge_length = 0;  ///< isotropic: the edge length aimed at [m] (else 0)
  Index elements = 0;             ///< tetrahedra of the new mesh
  Index vertices = 0;             ///< vertices of the new mesh = kept + moved + inserted
  Index kept_particles = 0;       ///< vertices that are a particle at its position
  /// Particles that were moved (keep_particles: to free a sliver; isotropic: by the smoothing).
  /// Their vertices have source_particle -1: the fields must be mapped to them like to an
  /// inserted vertex.
  Index moved_vertices = 0;
  Index inserted_vertices = 0;  ///< vertices the isotropic remeshing's edge splits created
  /// Domain particles (not isolated) dropped by the isotropic remeshing's edge collapses;
  /// domain particles = kept + moved + removed.
  Index removed_vertices = 0;
  double seconds = 0;  ///< wall-clock time of remesh() [s]
};

/// The remeshed domain.
struct RemeshedDomain {
  /// Valid, positively oriented tetrahedra; boundary_faces: the faces that only one tetrahedron
  /// has (tag 0).
  TetraMesh mesh;
  /// Per vertex of `mesh`: the row of the input particle it is (same position, bit for bit), or
  /// -1 for a vertex the remeshing inserted or moved.
  std::vector<Index> source_particle;
  RemeshReport report;  ///< what the remeshing did
};

namespace detail {

/// Vertex info of the remeshing triangulation: the particle's row, -1 for an inserted vertex (a
/// struct so that CGAL's default-constructed vertices get -1, not an indeterminate int), and the
/// vertex's row in the extracted mesh (set by inside_mesh()).
struct RemeshParticle {
  Index row = -1;
  Index number = -1;
};

/// A stream buffer that swallows everything: CGAL 5.5's remesher prints "Resolution reached" to
/// std::cout unconditionally, which would land in every time step's output.
class NullBuffer : public std::streambuf {
 protected:
  int overflow(int c) override { return traits_type::not_eof(c); }
  std::streamsize xsputn(const char*, std::streamsize n) override { return n; }
};

/// Silences std::cout while alive (restored also when the remesher throws).
class ScopedSilentCout {
 public:
  ScopedSilentCout() : old_(std::cout.rdbuf(&null_)) {}
  ~ScopedSilentCout() { std::cout.rdbuf(old_); }
  ScopedSilentCout(const ScopedSilentCout&) = delete;
  ScopedSilentCout& operator=(const ScopedSilentCout&) = delete;

 private:
  NullBuffer null_;
  std::streambuf* old_;
};

/// Sorted vertex quadruple of a tetrahedron, the key that finds it in another triangulation.
inline std::array<Index, 4> sorted_tet(std::array<Index, 4> t) {
  std::sort(t.begin(), t.end());
  return t;
}

struct TetKeyHash {
  std::size_t operator()(const std::array<Index, 4>& a) const {
    std::size_t h = 0;
    for (Index v : a) h = h * 0x9E3779B97F4A7C15ull + static_cast<std::size_t>(v) + 1;
    return h;
  }
};

/// Smallest dihedral angle of tetrahedron t [degrees] (0 for a degenerate one).
inline double min_dihedral(const TetraMesh& mesh, Index t) {
  const auto x = mesh.tet_vertices(t);
  const auto a = dihedral_angles(x.row(0).transpose(), x.row(1).transpose(), x.row(2).transpose(),
                                 x.row(3).transpose());
  double m = 180;
  for (double angle : a) m = std::min(m, std::isnan(angle) ? 0.0 : angle);
  return m;
}

/// Mean length of the distinct edges of the mesh's tetrahedra [m].
inline double mean_edge_length(const TetraMesh& mesh) {
  std::vector<std::pair<Index, Index>> edges;
  edges.reserve(6 * mesh.tetrahedra.size());
  for (const auto& t : mesh.tetrahedra)
    for (int i = 0; i < 4; ++i)
      for (int j = i + 1; j < 4; ++j)
        edges.emplace_back(
            std::min(t[static_cast<std::size_t>(i)], t[static_cast<std::size_t>(j)]),
            std::max(t[static_cast<std::size_t>(i)], t[static_cast<std::size_t>(j)]));
  std::sort(edges.begin(), edges.end());
  edges.erase(std::unique(edges.begin(), edges.end()), edges.end());
  double sum = 0;
  for (const auto& e : edges)
    sum += (mesh.vertices.row(e.first) - mesh.vertices.row(e.second)).norm();
  return sum / static_cast<double>(edges.size());
}

using RemeshKernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using RemeshVertexBase = CGAL::Tetrahedral_remeshing::Remeshing_vertex_base_3<
    RemeshKernel, CGAL::Triangulation_vertex_base_with_info_3<RemeshParticle, RemeshKernel>>;
using RemeshCellBase = CGAL::Tetrahedral_remeshing::Remeshing_cell_base_3<RemeshKernel>;
/// The triangulation both methods work on: a CGAL Triangulation_3 whose cells carry a subdomain
/// index (1 inside the domain, 0 outside) and whose vertices carry their particle.
using RemeshTriangulation =
    CGAL::Tetrahedral_remeshing::Remeshing_triangulation_3<RemeshKernel, CGAL::Sequential_tag,
                                                           RemeshVertexBase, RemeshCellBase>;
using RemeshPoint = RemeshKernel::Point_3;
using RemeshCell = RemeshTriangulation::Cell_handle;
using RemeshVertex = RemeshTriangulation::Vertex_handle;

inline Eigen::Vector3d to_eigen(const RemeshPoint& p) { return {p.x(), p.y(), p.z()}; }

/// Smallest dihedral angle of the tetrahedron (a, b, c, d) [degrees], 0 if degenerate.
inline double min_dihedral(const RemeshPoint& a, const RemeshPoint& b, const RemeshPoint& c,
                           const RemeshPoint& d) {
  const auto angles = dihedral_angles(to_eigen(a), to_eigen(b), to_eigen(c), to_eigen(d));
  double m = 180;
  for (double angle : angles) m = std::min(m, std::isnan(angle) ? 0.0 : angle);
  return m;
}

inline double min_dihedral(RemeshCell c) {
  return min_dihedral(c->vertex(0)->point(), c->vertex(1)->point(), c->vertex(2)->point(),
                      c->vertex(3)->point());
}

/// The keep_particles method's flips: worst element first, each element below `goal` degrees
/// takes the best 2-3 or 3-2 flip that raises the smallest angle of the elements it replaces,
/// pass after pass until a pass flips nothing. Only flips among inside cells, whose union is
/// unchanged: the boundary cannot move. Returns the number of flips.
inline Index flip_slivers(RemeshTriangulation& tr, double goal) {
  const auto inside = [&](RemeshCell c) { return !tr.is_infinite(c) && c->subdomain_index() == 1; };
  Index flips = 0;
  for (int pass = 0; pass < 50; ++pass) {
    std::vector<std::pair<double, RemeshCell>> bad;
    for (RemeshCell c : tr.finite_cell_handles())
      if (c->subdomain_index() == 1) {
        const double q = min_dihedral(c);
        if (q < goal) bad.emplace_back(q, c);
      }
    std::stable_sort(bad.begin(), bad.end(),
                     [](const auto& x, const auto& y) { return x.first < y.first; });
    // Cells a flip of this pass destroyed (their handles may be reused by new cells: those wait
    // for the next pass).
    std::set<RemeshCell> gone;
    Index done = 0;
    for (const auto& entry : bad) {
      const RemeshCell c = entry.second;
      if (gone.count(c)) continue;
      const double own = entry.first;
      double best = own;
      int kind = 0, bi = -1, bj = -1;
      // 2-3: through face i, the new edge joins the two apexes.
      for (int i = 0; i < 4; ++i) {
        const RemeshCell d = c->neighbor(i);
        if (!inside(d)) continue;
        const RemeshPoint& a = c->vertex(i)->point();
        const RemeshPoint& e = d->vertex(d->index(c))->point();
        const RemeshPoint& f0 = c->vertex((i + 1) & 3)->point();
        const RemeshPoint& f1 = c->vertex((i + 2) & 3)->point();
        const RemeshPoint& f2 = c->vertex((i + 3) & 3)->point();
        const auto o = CGAL::orientation(a, e, f0, f1);
        if (o == CGAL::COPLANAR || CGAL::orientation(a, e, f1, f2) != o ||
            CGAL::orientation(a, e, f2, f0) != o)
          continue;  // the segment a-e misses the face: not flippable
        const double now = std::min(own, min_dihedral(d));
        const double after = std::min(
            {min_dihedral(a, e, f0, f1), min_dihedral(a, e, f1, f2), min_dihedral(a, e, f2, f0)});
        if (after > now && after > best) {
          best = after;
          kind = 23;
          bi = i;
        }
      }
      // 3-2: edge (i, j) with exactly three cells, all inside; its link triangle becomes a face.
      for (int i = 0; i < 4; ++i)
        for (int j = i + 1; j < 4; ++j) {
          auto circulator = tr.incident_cells(c, i, j);
          const auto start = circulator;
          int degree = 0;
          bool all_inside = true;
          double now = 180;
          std::array<RemeshVertex, 3> ring{};
          const RemeshVertex u = c->vertex(i), w = c->vertex(j);
          do {
            if (!inside(circulator)) {
              all_inside = false;
              break;
            }
            now = std::min(now, min_dihedral(circulator));
            if (degree < 3)
              for (int k = 0; k < 4; ++k) {
                const RemeshVertex v = circulator->vertex(k);
                if (v != u && v != w && std::find(ring.begin(), ring.end(), v) == ring.end())
                  for (auto& slot : ring)
                    if (slot == RemeshVertex()) {
                      slot = v;
                      break;
                    }
              }
            ++degree;
          } while (++circulator != start && degree <= 3);
          if (!all_inside || degree != 3 || ring[2] == RemeshVertex()) continue;
          const RemeshPoint& r0 = ring[0]->point();
          const RemeshPoint& r1 = ring[1]->point();
          const RemeshPoint& r2 = ring[2]->point();
          const auto ou = CGAL::orientation(r0, r1, r2, u->point());
          const auto ow = CGAL::orientation(r0, r1, r2, w->point());
          if (ou == CGAL::COPLANAR || ow == CGAL::COPLANAR || ou == ow) continue;
          const double after =
              std::min(min_dihedral(r0, r1, r2, u->point()), min_dihedral(r0, r1, r2, w->point()));
          if (after > now && after > best) {
            best = after;
            kind = 32;
            bi = i;
            bj = j;
          }
        }
      if (kind == 23) {
        const RemeshCell d = c->neighbor(bi);
        const RemeshVertex a = c->vertex(bi), e = d->vertex(d->index(c));
        if (!tr.flip(c, bi)) continue;
        gone.insert(c);
        gone.insert(d);
        RemeshCell nc;
        int ia = 0, ie = 0;
        if (tr.is_edge(a, e, nc, ia, ie)) {
          auto circulator = tr.incident_cells(nc, ia, ie);
          const auto start = circulator;
          do circulator->set_subdomain_index(1);
          while (++circulator != start);
        }
        ++flips;
        ++done;
      } else if (kind == 32) {
        const RemeshVertex u = c->vertex(bi), w = c->vertex(bj);
        std::vector<RemeshCell> old;
        std::vector<RemeshVertex> ring;
        auto circulator = tr.incident_cells(c, bi, bj);
        const auto start = circulator;
        do {
          old.push_back(circulator);
          for (int k = 0; k < 4; ++k) {
            const RemeshVertex v = circulator->vertex(k);
            if (v != u && v != w && std::find(ring.begin(), ring.end(), v) == ring.end())
              ring.push_back(v);
          }
        } while (++circulator != start);
        if (!tr.flip(c, bi, bj)) continue;
        for (RemeshCell o : old) gone.insert(o);
        RemeshCell nc;
        int i0 = 0, i1 = 0, i2 = 0;
        if (tr.is_facet(ring[0], ring[1], ring[2], nc, i0, i1, i2)) {
          nc->set_subdomain_index(1);
          nc->neighbor(6 - i0 - i1 - i2)->set_subdomain_index(1);
        }
        ++flips;
        ++done;
      }
    }
    if (done == 0) break;
  }
  return flips;
}

/// The keep_particles method's last resort for an element below `bound` degrees that no flip
/// helps: each of its interior vertices (all of whose cells are inside, so not on the boundary)
/// is tried at 26 directions x 3 steps around it (a pattern search, twice, the second with a
/// third of the steps) and kept at the position that most raises the smallest angle of its
/// cells with none inverted. Deterministic. Returns the vertices moved.
inline std::vector<RemeshVertex> relocate_sliver_vertices(RemeshTriangulation& tr, double bound) {
  // In the cells' order, not the handles' (addresses differ from run to run).
  std::vector<RemeshVertex> candidates;
  std::set<RemeshVertex> seen;
  for (RemeshCell c : tr.finite_cell_handles())
    if (c->subdomain_index() == 1 && min_dihedral(c) < bound)
      for (int i = 0; i < 4; ++i)
        if (seen.insert(c->vertex(i)).second) candidates.push_back(c->vertex(i));
  std::vector<RemeshVertex> moved;
  std::vector<RemeshCell> star;
  std::vector<RemeshVertex> neighbours;
  for (RemeshVertex v : candidates) {
    star.clear();
    tr.incident_cells(v, std::back_inserter(star));
    bool interior = true;
    for (RemeshCell c : star)
      interior = interior && !tr.is_infinite(c) && c->subdomain_index() == 1;
    if (!interior) continue;
    const auto star_quality = [&]() {
      double m = 180;
      for (RemeshCell c : star) {
        if (CGAL::orientation(c->vertex(0)->point(), c->vertex(1)->point(), c->vertex(2)->point(),
                              c->vertex(3)->point()) != CGAL::POSITIVE)
          return -1.0;
        m = std::min(m, min_dihedral(c));
      }
      return m;
    };
    neighbours.clear();
    tr.finite_adjacent_vertices(v, std::back_inserter(neighbours));
    double length = 0;
    for (RemeshVertex w : neighbours)
      length += std::sqrt(CGAL::squared_distance(v->point(), w->point()));
    length /= static_cast<double>(neighbours.size());
    const RemeshPoint start = v->point();
    RemeshPoint best_point = start;
    double best = star_quality();
    const double start_quality = best;
    for (double scale : {1.0, 1.0 / 3.0}) {
      const RemeshPoint centre = best_point;
      for (int dx = -1; dx <= 1; ++dx)
        for (int dy = -1; dy <= 1; ++dy)
          for (int dz = -1; dz <= 1; ++dz) {
            if (dx == 0 && dy == 0 && dz == 0) continue;
            const double norm = std::sqrt(static_cast<double>(dx * dx + dy * dy + dz * dz));
            for (double step : {0.05, 0.15, 0.3}) {
              const double s = scale * step * length / norm;
              v->set_point(
                  RemeshPoint(centre.x() + s * dx, centre.y() + s * dy, centre.z() + s * dz));
              const double q = star_quality();
              if (q > best) {
                best = q;
                best_point = v->point();
              }
            }
          }
    }
    v->set_point(best_point);
    if (best > start_quality) moved.push_back(v);
  }
  return moved;
}

/// Peels boundary slivers (RemeshSettings::peel_below_deg) off the inside: an inside cell below
/// `below_deg` degrees with two or three outside neighbours, none of whose vertices would be left
/// without an inside cell, becomes outside. A peel exposes faces, so a cap under a cap goes too.
/// Returns the peeled cells (to undo) and adds their volume to `volume`.
inline std::vector<RemeshCell> peel_boundary_slivers(RemeshTriangulation& tr, double below_deg,
                                                     double& volume) {
  std::vector<RemeshCell> peeled;
  if (below_deg <= 0) return peeled;
  const auto inside = [&](RemeshCell c) { return !tr.is_infinite(c) && c->subdomain_index() == 1; };
  std::vector<RemeshCell> work;
  for (RemeshCell c : tr.finite_cell_handles())
    if (c->subdomain_index() == 1) work.push_back(c);
  std::vector<RemeshCell> star;
  while (!work.empty()) {
    const RemeshCell c = work.back();
    work.pop_back();
    if (!inside(c)) continue;
    int outside = 0;
    for (int i = 0; i < 4; ++i) outside += !inside(c->neighbor(i));
    // Four outside neighbours: a lone tetrahedron, a body of its own; peeling would erase it.
    if (outside < 2 || outside > 3 || min_dihedral(c) >= below_deg) continue;
    bool orphans = false;
    for (int i = 0; i < 4 && !orphans; ++i) {
      star.clear();
      tr.finite_incident_cells(c->vertex(i), std::back_inserter(star));
      orphans = std::count_if(star.begin(), star.end(), inside) < 2;
    }
    if (orphans) continue;
    c->set_subdomain_index(0);
    peeled.push_back(c);
    volume += std::abs(CGAL::volume(c->vertex(0)->point(), c->vertex(1)->point(),
                                    c->vertex(2)->point(), c->vertex(3)->point()));
    for (int i = 0; i < 4; ++i)
      if (inside(c->neighbor(i))) work.push_back(c->neighbor(i));
  }
  return peeled;
}

/// The mesh of the inside cells, positively oriented, its boundary faces (an inside cell's
/// faces towards an outside one, tag 0) filled; vertices numbered in order of first use, each
/// with the particle it carries in `carried` (-1 for an inserted vertex).
inline TetraMesh inside_mesh(RemeshTriangulation& tr, std::vector<Index>& carried) {
  for (RemeshVertex v : tr.finite_vertex_handles()) v->info().number = -1;
  TetraMesh mesh;
  std::vector<Eigen::Vector3d> position;
  carried.clear();
  const auto number = [&](RemeshVertex v) {
    if (v->info().number < 0) {
      v->info().number = static_cast<Index>(position.size());
      position.push_back(to_eigen(v->point()));
      carried.push_back(v->info().row);
    }
    return v->info().number;
  };
  for (RemeshCell c : tr.finite_cell_handles()) {
    if (c->subdomain_index() == 0) continue;
    std::array<Index, 4> tet{};
    for (int i = 0; i < 4; ++i) tet[static_cast<std::size_t>(i)] = number(c->vertex(i));
    mesh.tetrahedra.push_back(tet);
    for (int i = 0; i < 4; ++i) {
      const RemeshCell d = c->neighbor(i);
      if (!tr.is_infinite(d) && d->subdomain_index() != 0) continue;
      mesh.boundary_faces.push_back({tet[static_cast<std::size_t>((i + 1) & 3)],
                                     tet[static_cast<std::size_t>((i + 2) & 3)],
                                     tet[static_cast<std::size_t>((i + 3) & 3)]});
      mesh.boundary_tags.push_back(0);
    }
  }
  mesh.vertices.resize(static_cast<Index>(position.size()), 3);
  for (std::size_t v = 0; v < position.size(); ++v)
    mesh.vertices.row(static_cast<Index>(v)) = position[v].transpose();
  fix_orientation(mesh);
  return mesh;
}

}  // namespace detail

/// Remeshes the domain alpha_shape() recognised into a quality tetrahedral mesh of the same
/// domain (see the file comment for the methods). The isolated particles are not part of it.
/// Boundary particles stay, at their exact positions; interior particles stay or are moved,
/// dropped or joined by new vertices, by the method (source_particle tells which vertex is
/// which particle).
///
/// Throws Error for an invalid setting, a domain without tetrahedra, or an AlphaShape whose
/// tetrahedra are not Delaunay tetrahedra of its particles (it did not come from alpha_shape()).
inline RemeshedDomain remesh(const AlphaShape& domain, const RemeshSettings& settings = {}) {
  const Timer timer;
  settings.validate();
  const TetraMesh& input = domain.mesh;
  if (input.tetrahedra.empty())
    throw Error(
        "remesh: the recognised domain has no tetrahedra (all particles isolated, or fewer than "
        "four not on one plane): there is nothing to remesh");
  // The Delaunay tetrahedralisation on the remesher's data structure, so it can be handed over.
  using Delaunay =
      CGAL::Delaunay_triangulation_3<detail::RemeshKernel, detail::RemeshTriangulation::Tds>;

  RemeshedDomain result;
  RemeshReport& report = result.report;
  report.input_min_dihedral_deg = 180;
  for (Index t = 0; t < input.num_tetrahedra(); ++t) {
    report.recognised_volume += tetra_volume(input, t);
    const double a = detail::min_dihedral(input, t);
    report.input_min_dihedral_deg = std::min(report.input_min_dihedral_deg, a);
    report.input_below_5_deg += a < 5;
  }

  // The same Delaunay tetrahedralisation as alpha_shape(): the same points in the same order
  // through the same spatially sorted insertion (so a degenerate lattice is split alike).
  const Index n = input.num_vertices();
  std::vector<std::pair<detail::RemeshPoint, detail::RemeshParticle>> points;
  points.reserve(static_cast<std::size_t>(n));
  for (Index i = 0; i < n; ++i)
    points.emplace_back(
        detail::RemeshPoint(input.vertices(i, 0), input.vertices(i, 1), input.vertices(i, 2)),
        detail::RemeshParticle{i});
  Delaunay delaunay(points.begin(), points.end());

  // Inside: subdomain 1, outside (removed by the alpha criterion, or infinite): 0. Both methods
  // take the faces between them as the boundary they must not change. The same construction
  // visits the cells in the same order as alpha_shape() did, which listed the kept ones in that
  // order: a walk in step finds them without a search. Only if that fails (an AlphaShape from
  // elsewhere) a hash table of the tetrahedra decides.
  for (auto c = delaunay.all_cells_begin(); c != delaunay.all_cells_end(); ++c)
    c->set_subdomain_index(0);
  const auto key_of = [](auto c) {
    return detail::sorted_tet({c->vertex(0)->info().row, c->vertex(1)->info().row,
                               c->vertex(2)->info().row, c->vertex(3)->info().row});
  };
  std::size_t next = 0;
  for (auto c = delaunay.finite_cells_begin(); c != delaunay.finite_cells_end(); ++c)
    if (next < input.tetrahedra.size() && key_of(c) == detail::sorted_tet(input.tetrahedra[next])) {
      c->set_subdomain_index(1);
      ++next;
    }
  if (next != input.tetrahedra.size()) {
    std::unordered_map<std::array<Index, 4>, char, detail::TetKeyHash> kept;
    kept.reserve(input.tetrahedra.size());
    for (const auto& t : input.tetrahedra) kept.emplace(detail::sorted_tet(t), 0);
    for (auto c = delaunay.finite_cells_begin(); c != delaunay.finite_cells_end(); ++c) {
      const auto it = kept.find(key_of(c));
      c->set_subdomain_index(it == kept.end() ? 0 : 1);
      if (it != kept.end()) it->second = 1;
    }
    for (std::size_t t = 0; t < input.tetrahedra.size(); ++t)
      if (!kept[detail::sorted_tet(input.tetrahedra[t])])
        throw Error(detail::concat("remesh: tetrahedron ", t,
                                   " of the recognised domain (vertices ", input.tetrahedra[t][0],
                                   ", ", input.tetrahedra[t][1], ", ", input.tetrahedra[t][2], ", ",
                                   input.tetrahedra[t][3],
                                   ") is not a Delaunay tetrahedron of the particles: the domain "
                                   "must be alpha_shape()'s, unmodified"));
  }
  detail::RemeshTriangulation triangulation;
  triangulation.swap(delaunay);

  std::vector<Index> carried;  // per vertex of the mesh: the particle it carries, -1 if inserted
  TetraMesh& mesh = result.mesh;
  report.method = settings.method == RemeshMethod::isotropic ? RemeshMethod::isotropic
                                                             : RemeshMethod::keep_particles;
  if (report.method == RemeshMethod::keep_particles) {
    report.flips = detail::flip_slivers(triangulation, settings.flip_goal_deg);
    // Relocation rounds: each moves the interior vertices of what is left below 5 degrees and
    // lets the flips use the new positions. Three suffice on the measured clouds; more find
    // nothing new.
    for (int round = 0; round < 3; ++round) {
      if (detail::relocate_sliver_vertices(triangulation, 5.0).empty()) break;
      report.flips += detail::flip_slivers(triangulation, settings.flip_goal_deg);
    }
    const std::vector<detail::RemeshCell> peeled =
        detail::peel_boundary_slivers(triangulation, settings.peel_below_deg, report.peeled_volume);
    report.peeled_elements = static_cast<Index>(peeled.size());
    bool sliver_left = false;
    for (detail::RemeshCell c : triangulation.finite_cell_handles())
      if (c->subdomain_index() == 1 && detail::min_dihedral(c) < 5) {
        sliver_left = true;
        break;
      }
    if (settings.method == RemeshMethod::automatic && sliver_left) {
      // isotropic from the flipped triangulation (no worse a start), the caps put back: it
      // remeshes the domain as recognised and may flip them away without peeling.
      for (detail::RemeshCell c : peeled) c->set_subdomain_index(1);
      report.peeled_elements = 0;
      report.peeled_volume = 0;
      report.method = RemeshMethod::isotropic;
    }
  }
  if (report.method == RemeshMethod::isotropic) {
    report.target_edge_length = settings.target_edge_length > 0 ? settings.target_edge_length
                                                                : detail::mean_edge_length(input);
    {
      const detail::ScopedSilentCout silence;
      CGAL::tetrahedral_isotropic_remeshing(
          triangulation, report.target_edge_length,
          CGAL::parameters::remesh_boundaries(false).number_of_iterations(
              static_cast<unsigned>(settings.iterations)));
    }
    report.peeled_elements = static_cast<Index>(
        detail::peel_boundary_slivers(triangulation, settings.peel_below_deg, report.peeled_volume)
            .size());
  }
  mesh = detail::inside_mesh(triangulation, carried);

  result.source_particle.assign(carried.size(), -1);
  Index domain_particles = 0;
  for (char isolated : domain.isolated) domain_particles += !isolated;
  for (std::size_t v = 0; v < carried.size(); ++v) {
    const Index p = carried[v];
    if (p < 0) {
      ++report.inserted_vertices;
    } else if (mesh.vertices.row(static_cast<Index>(v)) == input.vertices.row(p)) {
      result.source_particle[v] = p;
      ++report.kept_particles;
    } else {
      ++report.moved_vertices;
    }
  }
  report.removed_vertices = domain_particles - report.kept_particles - report.moved_vertices;

  const MeshQuality quality = mesh_quality(mesh);
  report.min_dihedral_deg = quality.min_dihedral;
  report.max_dihedral_deg = quality.max_dihedral;
  report.mesh_volume = quality.total_volume;
  for (Index t = 0; t < mesh.num_tetrahedra(); ++t)
    report.below_5_deg += detail::min_dihedral(mesh, t) < 5;
  report.elements = mesh.num_tetrahedra();
  report.vertices = mesh.num_vertices();
  report.seconds = timer.seconds();
  return result;
}

}  // namespace coneflow
