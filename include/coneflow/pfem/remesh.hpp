#pragma once
/// @file
/// Quality remeshing of the domain alpha_shape() recognised: the second stage of the PFEM
/// remeshing (after boundary recognition, before the mapping of the fields).
///
/// The alpha shape's tetrahedra are the Delaunay tetrahedra of the particles, and a Delaunay
/// tetrahedralisation of well-spaced points still has slivers (four nearly coplanar vertices,
/// dihedral angles near 0 and 180 degrees): a jittered lattice of 1000 particles gives about 1%
/// of its tetrahedra below 5 degrees, some below 0.3. Those elements ruin the step problem, so the
/// domain is remeshed, keeping its boundary:
///
/// 1. The particles' Delaunay tetrahedralisation is rebuilt (the same one the alpha shape took)
///    and its cells are marked inside (the alpha shape's tetrahedra) or outside.
/// 2. CGAL's isotropic tetrahedral remeshing (Tetrahedral_remeshing package) improves the inside
///    with the interface to the outside protected: edge splits and collapses towards the target
///    edge length, edge flips for the dihedral angles, Laplacian smoothing of the interior
///    vertices. Boundary vertices and boundary faces are never touched, so every boundary
///    particle stays where it is and the volume is the recognised one to round-off.
/// 3. Boundary slivers, which no interior operation can reach, are peeled (see
///    RemeshSettings::peel_below_deg): the only change to the boundary, reported as
///    RemeshReport::peeled_volume.
///
/// Why not keep every interior particle where it is and only flip (less mapping diffusion)?
/// Measured on the jittered clouds of tests/pfem (see the file's report): flips alone leave
/// slivers in the interior (their vertices are where the particles are, and four particles on
/// a sphere admit no good tetrahedron), while the smoothing moves every interior particle by a
/// fraction of the spacing and leaves none below 5 degrees. The paper erases the interior
/// particles and remeshes with TetGen; this is the same in effect (interior nodes are new,
/// boundary nodes are particles) with the boundary kept exactly.
///
/// CGAL's remeshing packages are GPL-3.0-or-later.

#include <algorithm>
#include <array>
#include <cmath>
#include <iostream>
#include <limits>
#include <streambuf>
#include <unordered_map>
#include <utility>
#include <vector>

#include <CGAL/Delaunay_triangulation_3.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Tetrahedral_remeshing/Remeshing_triangulation_3.h>
#include <CGAL/tetrahedral_remeshing.h>

#include <Eigen/Core>

#include "coneflow/core/error.hpp"
#include "coneflow/core/timer.hpp"
#include "coneflow/core/types.hpp"
#include "coneflow/mesh/mesh_quality.hpp"
#include "coneflow/mesh/tetra_mesh.hpp"
#include "coneflow/pfem/alpha_shape.hpp"

namespace coneflow {

/// Settings of remesh().
struct RemeshSettings {
  /// The edge length the remeshing aims at [m]: interior edges longer than 4/3 of it are split,
  /// shorter than 4/5 of it collapsed. 0 (the default): the mean edge length of the recognised
  /// domain, which keeps the element count about the same from step to step. Must be >= 0 and
  /// finite. (Uniform only: CGAL 5.5's remeshing reads its sizing field at one point.)
  double target_edge_length = 0;
  /// Rounds of split, collapse, flip and smooth; CGAL follows them with 3 rounds of flip and
  /// smooth. More rounds raise the smallest angle and cost time (measured in the report: 1 round
  /// about 0.15 s per 5000 tetrahedra). Must be >= 1.
  int iterations = 1;
  /// Boundary slivers below this smallest dihedral angle [degrees] are peeled off: a tetrahedron
  /// with two or three faces on the boundary (so all its vertices on it) whose removal leaves
  /// every vertex in some other tetrahedron. Such a cap is flat, and the boundary protection
  /// keeps any interior operation from reaching it. Peeling changes the boundary and the volume
  /// by the caps' volume (RemeshReport::peeled_volume). 0 turns it off. Must be in [0, 60].
  double peel_below_deg = 5;

  /// Throws Error naming the first invalid field, its value and what is allowed.
  void validate() const {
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
  double min_dihedral_deg = 0;  ///< smallest dihedral angle of the new mesh [degrees]
  double max_dihedral_deg = 0;  ///< largest dihedral angle of the new mesh [degrees]
  Index below_5_deg = 0;        ///< new tetrahedra with a dihedral angle below 5 degrees
  double input_min_dihedral_deg = 0;  ///< smallest dihedral angle of the recognised domain
  Index input_below_5_deg = 0;        ///< recognised tetrahedra with an angle below 5 degrees
  double recognised_volume = 0;  ///< volume of the alpha shape's tetrahedra [m^3]
  double mesh_volume = 0;        ///< volume of the new mesh [m^3] (= recognised - peeled)
  double peeled_volume = 0;      ///< volume of the peeled boundary slivers [m^3]
  Index peeled_elements = 0;     ///< boundary slivers peeled off
  double target_edge_length = 0;  ///< the edge length aimed at [m]
  Index elements = 0;             ///< tetrahedra of the new mesh
  Index vertices = 0;             ///< vertices of the new mesh = kept + moved + inserted
  Index kept_particles = 0;       ///< vertices that are a particle at its position
  /// Interior particles the smoothing relocated. Their vertices have source_particle -1 (the
  /// fields must be mapped to them like to an inserted vertex).
  Index moved_vertices = 0;
  Index inserted_vertices = 0;  ///< vertices the edge splits created
  /// Domain particles (not isolated) dropped by edge collapses; domain particles =
  /// kept + moved + removed.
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
  RemeshReport report;
};

namespace detail {

/// Vertex info of the remeshing triangulation: the particle's row, -1 for an inserted vertex
/// (a struct so that CGAL's default-constructed vertices get -1, not an indeterminate int).
struct RemeshParticle {
  Index row = -1;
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

struct FaceKeyHash {
  std::size_t operator()(const std::array<Index, 3>& a) const {
    std::size_t h = 0;
    for (Index v : a) h = h * 0x9E3779B97F4A7C15ull + static_cast<std::size_t>(v) + 1;
    return h;
  }
};

/// Sorted vertices of face f (the face opposite local vertex f) of tetrahedron t.
inline std::array<Index, 3> sorted_face(const std::array<Index, 4>& t, int f) {
  std::array<Index, 3> face{};
  std::size_t j = 0;
  for (int v = 0; v < 4; ++v)
    if (v != f) face[j++] = t[static_cast<std::size_t>(v)];
  std::sort(face.begin(), face.end());
  return face;
}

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
        edges.emplace_back(std::min(t[static_cast<std::size_t>(i)], t[static_cast<std::size_t>(j)]),
                           std::max(t[static_cast<std::size_t>(i)], t[static_cast<std::size_t>(j)]));
  std::sort(edges.begin(), edges.end());
  edges.erase(std::unique(edges.begin(), edges.end()), edges.end());
  double sum = 0;
  for (const auto& e : edges) sum += (mesh.vertices.row(e.first) - mesh.vertices.row(e.second)).norm();
  return sum / static_cast<double>(edges.size());
}

/// Removes boundary slivers (RemeshSettings::peel_below_deg) from `mesh` until none is left;
/// returns how many and their volume. A removal exposes faces, so a cap under a cap goes too.
inline std::pair<Index, double> peel_boundary_slivers(TetraMesh& mesh, double below_deg) {
  if (below_deg <= 0) return {0, 0.0};
  const std::size_t nt = mesh.tetrahedra.size();
  std::unordered_map<std::array<Index, 3>, int, FaceKeyHash> face_count;
  face_count.reserve(4 * nt);
  for (const auto& t : mesh.tetrahedra)
    for (int f = 0; f < 4; ++f) ++face_count[sorted_face(t, f)];
  std::vector<Index> vertex_cells(static_cast<std::size_t>(mesh.num_vertices()), 0);
  for (const auto& t : mesh.tetrahedra)
    for (Index v : t) ++vertex_cells[static_cast<std::size_t>(v)];

  std::vector<char> removed(nt, 0);
  std::vector<double> angle(nt, -1);  // computed on demand: most tetrahedra are never asked
  Index count = 0;
  double volume = 0;
  for (bool changed = true; changed;) {
    changed = false;
    for (std::size_t t = 0; t < nt; ++t) {
      if (removed[t]) continue;
      const auto& tet = mesh.tetrahedra[t];
      int on_boundary = 0;
      for (int f = 0; f < 4; ++f) on_boundary += face_count[sorted_face(tet, f)] == 1;
      // Four boundary faces: a lone tetrahedron, a body of its own; peeling would erase it.
      if (on_boundary < 2 || on_boundary > 3) continue;
      bool orphans = false;
      for (Index v : tet) orphans = orphans || vertex_cells[static_cast<std::size_t>(v)] < 2;
      if (orphans) continue;
      if (angle[t] < 0) angle[t] = min_dihedral(mesh, static_cast<Index>(t));
      if (angle[t] >= below_deg) continue;
      removed[t] = 1;
      ++count;
      volume += tetra_volume(mesh, static_cast<Index>(t));
      for (int f = 0; f < 4; ++f) --face_count[sorted_face(tet, f)];
      for (Index v : tet) --vertex_cells[static_cast<std::size_t>(v)];
      changed = true;
    }
  }
  if (count > 0) {
    std::size_t k = 0;
    for (std::size_t t = 0; t < nt; ++t)
      if (!removed[t]) mesh.tetrahedra[k++] = mesh.tetrahedra[t];
    mesh.tetrahedra.resize(k);
  }
  return {count, volume};
}

/// The faces only one tetrahedron has, as boundary_faces with tag 0.
inline void fill_boundary_faces(TetraMesh& mesh) {
  std::unordered_map<std::array<Index, 3>, std::array<Index, 2>, FaceKeyHash> faces;
  faces.reserve(4 * mesh.tetrahedra.size());
  for (const auto& t : mesh.tetrahedra)
    for (int f = 0; f < 4; ++f) {
      auto it = faces.emplace(sorted_face(t, f), std::array<Index, 2>{0, 0}).first;
      ++it->second[0];
    }
  mesh.boundary_faces.clear();
  mesh.boundary_tags.clear();
  // In tetrahedron order, so the result does not depend on the hash table's iteration order.
  for (const auto& t : mesh.tetrahedra)
    for (int f = 0; f < 4; ++f) {
      const auto key = sorted_face(t, f);
      if (faces[key][0] != 1) continue;
      std::array<Index, 3> face{};
      std::size_t j = 0;
      for (int v = 0; v < 4; ++v)
        if (v != f) face[j++] = t[static_cast<std::size_t>(v)];
      mesh.boundary_faces.push_back(face);
      mesh.boundary_tags.push_back(0);
    }
}

}  // namespace detail

/// Remeshes the domain alpha_shape() recognised into a quality tetrahedral mesh of the same
/// domain (see the file comment for the method). The isolated particles are not part of it.
/// Boundary particles stay, at their exact positions; interior particles are moved, dropped or
/// joined by new vertices (source_particle tells which vertex is which particle).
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

  using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
  using VertexBase = CGAL::Tetrahedral_remeshing::Remeshing_vertex_base_3<
      Kernel, CGAL::Triangulation_vertex_base_with_info_3<detail::RemeshParticle, Kernel>>;
  using CellBase = CGAL::Tetrahedral_remeshing::Remeshing_cell_base_3<Kernel>;
  using Triangulation = CGAL::Tetrahedral_remeshing::Remeshing_triangulation_3<
      Kernel, CGAL::Sequential_tag, VertexBase, CellBase>;
  // The Delaunay tetrahedralisation on the remesher's data structure, so it can be handed over.
  using Delaunay = CGAL::Delaunay_triangulation_3<Kernel, Triangulation::Tds>;
  using Point = Kernel::Point_3;

  RemeshedDomain result;
  RemeshReport& report = result.report;
  report.recognised_volume = 0;
  report.input_min_dihedral_deg = 180;
  for (Index t = 0; t < input.num_tetrahedra(); ++t) {
    report.recognised_volume += tetra_volume(input, t);
    const double a = detail::min_dihedral(input, t);
    report.input_min_dihedral_deg = std::min(report.input_min_dihedral_deg, a);
    report.input_below_5_deg += a < 5;
  }
  report.target_edge_length = settings.target_edge_length > 0 ? settings.target_edge_length
                                                               : detail::mean_edge_length(input);

  // The same Delaunay tetrahedralisation as alpha_shape(): the same points in the same order
  // through the same spatially sorted insertion (so a degenerate lattice is split alike).
  const Index n = input.num_vertices();
  std::vector<std::pair<Point, detail::RemeshParticle>> points;
  points.reserve(static_cast<std::size_t>(n));
  for (Index i = 0; i < n; ++i)
    points.emplace_back(Point(input.vertices(i, 0), input.vertices(i, 1), input.vertices(i, 2)),
                        detail::RemeshParticle{i});
  Delaunay delaunay(points.begin(), points.end());

  // Inside: subdomain 1, outside (removed by the alpha criterion, or infinite): 0. The
  // remesher takes the faces between them as the boundary it protects.
  std::unordered_map<std::array<Index, 4>, char, detail::TetKeyHash> kept;
  kept.reserve(input.tetrahedra.size());
  for (const auto& t : input.tetrahedra) kept.emplace(detail::sorted_tet(t), 0);
  for (auto c = delaunay.all_cells_begin(); c != delaunay.all_cells_end(); ++c) {
    c->set_subdomain_index(0);
    if (delaunay.is_infinite(c)) continue;
    const auto it = kept.find(detail::sorted_tet({c->vertex(0)->info().row, c->vertex(1)->info().row,
                                                  c->vertex(2)->info().row, c->vertex(3)->info().row}));
    if (it == kept.end()) continue;
    it->second = 1;
    c->set_subdomain_index(1);
  }
  for (std::size_t t = 0; t < input.tetrahedra.size(); ++t)
    if (!kept[detail::sorted_tet(input.tetrahedra[t])])
      throw Error(detail::concat("remesh: tetrahedron ", t, " of the recognised domain (vertices ",
                                 input.tetrahedra[t][0], ", ", input.tetrahedra[t][1], ", ",
                                 input.tetrahedra[t][2], ", ", input.tetrahedra[t][3],
                                 ") is not a Delaunay tetrahedron of the particles: the domain "
                                 "must be alpha_shape()'s, unmodified"));

  Triangulation triangulation;
  triangulation.swap(delaunay);
  {
    const detail::ScopedSilentCout silence;
    CGAL::tetrahedral_isotropic_remeshing(
        triangulation, report.target_edge_length,
        CGAL::parameters::remesh_boundaries(false).number_of_iterations(
            static_cast<unsigned>(settings.iterations)));
  }

  // The inside cells become the new mesh; vertices numbered in order of first use.
  TetraMesh& mesh = result.mesh;
  std::unordered_map<Triangulation::Vertex_handle, Index> number;
  std::vector<Eigen::Vector3d> position;
  std::vector<Index> identity;  // the particle a vertex carries (moved or not), -1 if inserted
  for (auto c = triangulation.finite_cells_begin(); c != triangulation.finite_cells_end(); ++c) {
    if (c->subdomain_index() == 0) continue;
    std::array<Index, 4> tet{};
    for (int i = 0; i < 4; ++i) {
      const auto v = c->vertex(i);
      auto it = number.find(v);
      if (it == number.end()) {
        it = number.emplace(v, static_cast<Index>(position.size())).first;
        position.emplace_back(v->point().x(), v->point().y(), v->point().z());
        identity.push_back(v->info().row);
      }
      tet[static_cast<std::size_t>(i)] = it->second;
    }
    mesh.tetrahedra.push_back(tet);
  }
  mesh.vertices.resize(static_cast<Index>(position.size()), 3);
  for (std::size_t v = 0; v < position.size(); ++v)
    mesh.vertices.row(static_cast<Index>(v)) = position[v].transpose();
  fix_orientation(mesh);

  const auto peeled = detail::peel_boundary_slivers(mesh, settings.peel_below_deg);
  report.peeled_elements = peeled.first;
  report.peeled_volume = peeled.second;
  detail::fill_boundary_faces(mesh);

  result.source_particle.assign(position.size(), -1);
  Index domain_particles = 0;
  for (char isolated : domain.isolated) domain_particles += !isolated;
  for (std::size_t v = 0; v < position.size(); ++v) {
    const Index p = identity[v];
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
