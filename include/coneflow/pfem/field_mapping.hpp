// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// The PFEM's transfer of a body's fields from the old mesh to the new one built on the
/// particles where the last step left them (the Unique Element Method: every new value is read
/// from one old element).
///
/// Both spaces are on the current configuration, and their elements are taken as straight:
/// the affine map of the four vertices (a P2 dof lives at its edge's chord midpoint, wherever
/// the mid-edge node itself has moved). A Curved old space is located and evaluated on its
/// vertices' tetrahedra too, so its mapping is exact only up to the curvature.
///
/// Nodal fields (velocity, total displacement; P2 or P1): each new node is located in the old
/// mesh (PointLocator: the element that holds it most deeply, or the old mesh's closest point
/// for a node outside it) and takes the old element's displacement interpolation there. The
/// fields are continuous, so the element chosen only matters for rounding; a node both meshes
/// have (a particle, the midpoint of an edge both have) takes the old nodal value bit for bit.
///
/// Element fields (stress, plastic strain, equivalent plastic strain; discontinuous, at the
/// element's stress nodes: the 4 vertices for P2P1, the centroid for P1P0): the fields jump
/// between elements, so a point on a shared vertex has as many values as elements around it,
/// and the Unique Element Method's one element per point must be chosen with care. Here the
/// point is the new element's corner seen from inside the new element: for new element e and
/// its stress node x_v, the old element is the one holding x_v + 1e-6 (c_e - x_v) (c_e the
/// centroid), and that old element's linear field is evaluated AT x_v (its barycentric
/// coordinates of x_v may leave [0, 1] by ~1e-6 times the ratio of the new element's size to
/// the old one's: linear extrapolation within one element, exact for a linear field). Hence:
/// - an element present unchanged in both meshes gets exactly its own values, and the old
///   discontinuities survive wherever the meshes agree (giving every element at x_v the value
///   of one old element would smear each jump over the new elements around the vertex);
/// - at a particle (a vertex of both meshes) whose inside point is in the old mesh, the new
///   value is bit for bit one of the old element-vertex values there
///   (detail::snapped_shape_values): nothing is averaged, so a stress inside a yield cone stays
///   inside it, and remeshing the same particles again and again adds no diffusion;
/// - a new stress node outside the old mesh (its inside point outside) takes the old field at
///   the closest point of the old mesh, a convex combination of one old element's values.
/// The equivalent plastic strain follows the same rule, floored at 0: at a new vertex on an old
/// face (the new boundary on the old one) a barycentric coordinate rounds to ~ -1e-17, and a
/// field that is 0 at the other nodes would come out ~ -1e-16.
///
/// Non-associated Drucker-Prager reads the previous step's I1 from the stress itself
/// (build_step_problem sets NodeContext::sigma_previous to the state's stress at the node, and
/// DruckerPrager::k_tilde and near_apex read I1 only from it), so mapping the stress maps it:
/// there is no separate history to carry.
///
/// Nothing here conserves mass or momentum by construction: the mass changes with the meshed
/// volume (rho times the new volume), and the momentum is conserved where the new velocity is
/// the old field, e.g. a velocity quadratic (P2; linear for P1) over the old mesh on a new mesh
/// of the same volume. MappingReport says how far both moved.

#include <algorithm>
#include <cmath>
#include <limits>
#include <type_traits>
#include <vector>

#include <Eigen/Core>

#include "coneflow/core/error.hpp"
#include "coneflow/core/parallel_failure.hpp"
#include "coneflow/core/timer.hpp"
#include "coneflow/core/types.hpp"
#include "coneflow/fem/fe_space.hpp"
#include "coneflow/fem/quadrature.hpp"
#include "coneflow/fem/reference_tetrahedron.hpp"
#include "coneflow/fem/step_problem.hpp"
#include "coneflow/mesh/tetra_mesh.hpp"
#include "coneflow/pfem/element_stress_at.hpp"
#include "coneflow/pfem/point_location.hpp"

namespace coneflow {

/// Everything a body carries from one mesh to the next: the step state (stress per element,
/// velocity per dof), the total displacement and the accumulated plastic strains (as
/// IncrementalSolver holds them: state(), displacement(), plastic_strain(),
/// equivalent_plastic_strain()).
template <class Order>
struct BodyFields {
  /// Stress per element (Order::stress_dofs: node-major Voigt) [Pa] and velocity per dof [m/s].
  StepState<Order> state;
  /// Total displacement per dof (node-major) [m]; carried for output only.
  Vector displacement;
  /// Accumulated plastic strain per element (node-major Voigt, engineering shear) [-]; empty
  /// (none accumulated yet) or one per element.
  std::vector<Eigen::Matrix<double, Order::stress_dofs, 1>> plastic_strain;
  /// Accumulated equivalent plastic strain per element and stress node [-]; empty or one per
  /// element, each >= 0.
  std::vector<Eigen::Matrix<double, Order::stress_nodes, 1>> equivalent_plastic_strain;

  /// Checks the fields against `space`: stress one per element, velocity and displacement one
  /// value per dof, plastic fields empty or one per element, every value finite (equivalent
  /// plastic strain also >= 0). Throws Error naming the field, the element or dof and the value.
  void validate_for(const FeSpace<Order>& space) const {
    const std::size_t ne = static_cast<std::size_t>(space.num_elements());
    const Index nd = space.num_dofs();
    if (state.stress.size() != ne)
      throw Error(detail::concat("BodyFields.state.stress has ", state.stress.size(),
                                 " elements: the space has ", ne));
    check_elements("BodyFields.state.stress", state.stress);
    check_dofs("BodyFields.state.velocity", state.velocity, nd);
    check_dofs("BodyFields.displacement", displacement, nd);
    if (!plastic_strain.empty() && plastic_strain.size() != ne)
      throw Error(detail::concat("BodyFields.plastic_strain has ", plastic_strain.size(),
                                 " elements: it must be empty or have the space's ", ne));
    check_elements("BodyFields.plastic_strain", plastic_strain);
    if (!equivalent_plastic_strain.empty() && equivalent_plastic_strain.size() != ne)
      throw Error(detail::concat("BodyFields.equivalent_plastic_strain has ",
                                 equivalent_plastic_strain.size(),
                                 " elements: it must be empty or have the space's ", ne));
    check_elements("BodyFields.equivalent_plastic_strain", equivalent_plastic_strain);
    for (std::size_t e = 0; e < equivalent_plastic_strain.size(); ++e)
      if (equivalent_plastic_strain[e].minCoeff() < 0)
        throw Error(detail::concat("BodyFields.equivalent_plastic_strain of element ", e, " = (",
                                   equivalent_plastic_strain[e].transpose(),
                                   ") is invalid: it must be >= 0"));
  }

 private:
  template <class Values>
  static void check_elements(const char* field, const std::vector<Values>& values) {
    for (std::size_t e = 0; e < values.size(); ++e)
      if (!values[e].allFinite())
        throw Error(detail::concat(field, " of element ", e, " = (", values[e].transpose(),
                                   ") is invalid: values must be finite"));
  }
  static void check_dofs(const char* field, const Vector& values, Index dofs) {
    if (values.size() != dofs)
      throw Error(detail::concat(field, " has ", values.size(), " entries: the space has ", dofs,
                                 " dofs"));
    for (Index d = 0; d < dofs; ++d)
      if (!std::isfinite(values[d]))
        throw Error(detail::concat(field, "[", d, "] = ", values[d],
                                   " is invalid: values must be finite"));
  }
};

/// What map_fields() measured.
struct MappingReport {
  /// @var mass_before
  /// Density times the volume of the old mesh [kg].
  /// @var mass_after
  /// Density times the volume of the new mesh [kg]: mass_after / mass_before - 1 is the remesh's
  /// mass change (the StepRecord's mapping_mass_change).
  double mass_before = 0, mass_after = 0;
  /// @var momentum_before
  /// The integral of density times velocity over the old mesh, with the velocity's own (P2 or
  /// P1, consistent) interpolation, exact quadrature [kg m/s] (x, y, z).
  /// @var momentum_after
  /// The same integral over the new mesh with the mapped velocity [kg m/s]: its difference from
  /// momentum_before is the momentum the mapping created or lost.
  Eigen::Vector3d momentum_before = Eigen::Vector3d::Zero(),
                  momentum_after = Eigen::Vector3d::Zero();
  /// New displacement nodes outside the old mesh, and the largest distance of one from it [m]
  /// (0 when none): where the nodal fields were extended from the old boundary.
  Index nodes_outside = 0;
  double max_outside_distance = 0;  ///< farthest new node outside the old mesh [m]
  /// Wall-clock time of map_fields() [s].
  double seconds = 0;
};

namespace detail {

/// A new stress node's inside point is x_v + kMappingInset (c_e - x_v): deep enough that the
/// locator's 1e-12 inside tolerance cannot take a neighbour of e (its depth in e is
/// kMappingInset / 4), close enough that the old element's barycentric coordinates of x_v stay
/// within ~1e-6 of [0, 1].
inline constexpr double kMappingInset = 1e-6;

/// The straight-sided tetrahedra of a space's vertices, as a mesh for the PointLocator: the
/// current vertex coordinates (the first num_vertices() nodes) and each element's four
/// vertex nodes, so the locator sees exactly the geometry the fields live on.
template <class Order>
TetraMesh vertex_mesh(const FeSpace<Order>& space) {
  TetraMesh mesh;
  mesh.vertices = space.nodes.topRows(space.num_vertices());
  mesh.tetrahedra.resize(space.elements.size());
  for (std::size_t e = 0; e < space.elements.size(); ++e)
    for (int i = 0; i < 4; ++i) mesh.tetrahedra[e][static_cast<std::size_t>(i)] = space.elements[e][i];
  return mesh;
}

/// Where each node's dof lives on the straight map: a vertex where it is, a P2 mid-edge node at
/// its edge's chord midpoint 0.5 (x_i + x_j) (num_nodes x 3) [m].
template <class Order>
Eigen::Matrix<double, Eigen::Dynamic, 3> straight_node_positions(const FeSpace<Order>& space) {
  Eigen::Matrix<double, Eigen::Dynamic, 3> x = space.nodes;
  if constexpr (Order::displacement_nodes == 10) {
    for (const auto& nodes : space.elements)
      for (int k = 0; k < 6; ++k) {
        const auto& edge = kTetrahedronEdges[static_cast<std::size_t>(k)];
        x.row(nodes[4 + k]) = 0.5 * (space.nodes.row(nodes[edge[0]]) + space.nodes.row(nodes[edge[1]]));
      }
  }
  return x;
}

/// Mass (density times volume) [kg] and momentum (integral of density times velocity) [kg m/s]
/// of a space, each element on its own map with a rule exact for the velocity's interpolation
/// (degree 2 for P2 on a straight element, the degree-5 rule on a curved one: 2 + 3 for det J).
/// Elements in parallel, summed in element order (the same sums on any thread count). Throws
/// the Error of the first inverted or degenerate element (its map's check).
template <class Order>
void mass_and_momentum(const FeSpace<Order>& space, const Vector& velocity, double density,
                       double& mass, Eigen::Vector3d& momentum) {
  constexpr int N = Order::displacement_nodes;
  const Index ne = space.num_elements();
  std::vector<double> volume(static_cast<std::size_t>(ne));
  std::vector<Eigen::Vector3d> integral(static_cast<std::size_t>(ne));
  detail::ParallelFailure failure;  // an Error must not leave the OpenMP region: rethrown after
#pragma omp parallel for schedule(static)
  for (Index e = 0; e < ne; ++e) {
    failure.guard(e, [&] {
      const auto& nodes = space.elements[static_cast<std::size_t>(e)];
      Eigen::Matrix<double, 3, N> v;
      for (int a = 0; a < N; ++a) v.col(a) = velocity.segment<3>(3 * nodes[a]);
      space.with_geometry(e, [&](const auto& g) {
        constexpr bool affine = std::decay_t<decltype(g)>::affine;
        const QuadratureRule<3>& rule = tetrahedron_quadrature(
            affine ? Order::displacement_degree : Order::curved_body_force_quadrature_degree);
        Eigen::Vector3d sum = Eigen::Vector3d::Zero();
        for (int q = 0; q < rule.size(); ++q) {
          const Eigen::Vector3d& xi = rule.points[static_cast<std::size_t>(q)];
          sum += (rule.weights[static_cast<std::size_t>(q)] * g.det_jacobian_at(xi)) *
                 (v * Order::DisplacementShape::values(xi));
        }
        integral[static_cast<std::size_t>(e)] = sum;
        volume[static_cast<std::size_t>(e)] = g.volume;
      });
    });
  }
  failure.rethrow_if_any();  // the lowest bad element's Error, on any thread count
  double total = 0;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (Index e = 0; e < ne; ++e) {
    total += volume[static_cast<std::size_t>(e)];
    sum += integral[static_cast<std::size_t>(e)];
  }
  mass = density * total;
  momentum = density * sum;
}

}  // namespace detail

/// Maps `fields` of the old space `from` onto the new space `to` (both on the current
/// configuration, same Order): nodal fields by interpolation at each new node in the old
/// element that holds it, element fields at each new stress node from the old element that
/// holds the node's inside point (see the file comment for the rules and why). Plastic fields
/// that are empty stay empty. `density` [kg/m^3] (finite, >= 0) only scales the report's
/// mass and momentum; `report` (optional) receives them, the new nodes outside the old mesh
/// and the time. Location and evaluation run on the OpenMP threads. Throws Error for invalid
/// fields (BodyFields::validate_for), a bad density, an old space without elements when the
/// new one has some, or an inverted or degenerate element (tet_geometry()).
template <class Order>
BodyFields<Order> map_fields(const FeSpace<Order>& from, const BodyFields<Order>& fields,
                             const FeSpace<Order>& to, double density,
                             MappingReport* report = nullptr) {
  constexpr int N = Order::displacement_nodes, SN = Order::stress_nodes;
  const Timer timer;
  fields.validate_for(from);
  if (!(density >= 0) || !std::isfinite(density))
    detail::throw_invalid("map_fields density", density, "finite and >= 0 [kg/m^3]");
  const Index nn = to.num_nodes(), ne = to.num_elements();
  if (from.num_elements() == 0 && (nn > 0 || ne > 0))
    throw Error(detail::concat("map_fields: the old space has no elements; the new one has ", ne,
                               " elements and ", nn, " nodes to map onto"));
  const PointLocator locator(detail::vertex_mesh(from));
  const Vector& old_velocity = fields.state.velocity;
  const Vector& old_displacement = fields.displacement;

  BodyFields<Order> out;
  MappingReport measured;

  // Nodal fields: each new node in the old element that holds it (or its closest point).
  const Eigen::Matrix<double, Eigen::Dynamic, 3> node_x = detail::straight_node_positions(to);
  const std::vector<Location> at_nodes = locator.locate_all(node_x);
  out.state.velocity.resize(to.num_dofs());
  out.displacement.resize(to.num_dofs());
  detail::ParallelFailure node_failure;
#pragma omp parallel for schedule(static)
  for (Index a = 0; a < nn; ++a) node_failure.guard(a, [&] {
    const Location& loc = at_nodes[static_cast<std::size_t>(a)];
    const auto& old_nodes = from.elements[static_cast<std::size_t>(loc.tetrahedron)];
    const auto w = detail::snapped_shape_values<Order::displacement_degree>(
        loc.barycentric, from.element_vertices(loc.tetrahedron), node_x.row(a).transpose(),
        loc.distance == 0);
    Eigen::Vector3d v = Eigen::Vector3d::Zero(), u = Eigen::Vector3d::Zero();
    for (int b = 0; b < N; ++b) {
      v += w[b] * old_velocity.segment<3>(3 * old_nodes[b]);
      u += w[b] * old_displacement.segment<3>(3 * old_nodes[b]);
    }
    out.state.velocity.template segment<3>(3 * a) = v;
    out.displacement.template segment<3>(3 * a) = u;
  });
  node_failure.rethrow_if_any();
  for (const Location& loc : at_nodes)
    if (loc.distance > 0) {
      ++measured.nodes_outside;
      measured.max_outside_distance = std::max(measured.max_outside_distance, loc.distance);
    }

  // Element fields: each new stress node from the old element holding its inside point.
  static_assert(SN == 4 || SN == 1, "stress nodes at the vertices (P1) or the centroid (P0)");
  auto stress_node = [](const TetVertices& xv, int s) -> Eigen::RowVector3d {
    return SN == 4 ? Eigen::RowVector3d(xv.row(s)) : Eigen::RowVector3d(0.25 * xv.colwise().sum());
  };
  Eigen::Matrix<double, Eigen::Dynamic, 3> inside_x(static_cast<Index>(ne) * SN, 3);
  detail::ParallelFailure inset_failure;
#pragma omp parallel for schedule(static)
  for (Index e = 0; e < ne; ++e) inset_failure.guard(e, [&] {
    const TetVertices xv = to.element_vertices(e);
    const Eigen::RowVector3d centroid = 0.25 * xv.colwise().sum();
    for (int s = 0; s < SN; ++s)
      inside_x.row(e * SN + s) =
          stress_node(xv, s) + detail::kMappingInset * (centroid - stress_node(xv, s));
  });
  inset_failure.rethrow_if_any();
  const std::vector<Location> at_stress = locator.locate_all(inside_x);
  const bool plastic = !fields.plastic_strain.empty();
  const bool equivalent = !fields.equivalent_plastic_strain.empty();
  out.state.stress.resize(static_cast<std::size_t>(ne));
  if (plastic) out.plastic_strain.resize(static_cast<std::size_t>(ne));
  if (equivalent) out.equivalent_plastic_strain.resize(static_cast<std::size_t>(ne));
  detail::ParallelFailure stress_failure;
#pragma omp parallel for schedule(static)
  for (Index e = 0; e < ne; ++e) stress_failure.guard(e, [&] {
    const std::size_t se = static_cast<std::size_t>(e);
    const TetVertices xv = to.element_vertices(e);
    for (int s = 0; s < SN; ++s) {
      const Location& loc = at_stress[static_cast<std::size_t>(e * SN + s)];
      const std::size_t t = static_cast<std::size_t>(loc.tetrahedron);
      const Eigen::Vector3d x = stress_node(xv, s).transpose();
      const bool inside = loc.distance == 0;
      const std::array<double, 4> lambda =
          inside ? locator.barycentric(loc.tetrahedron, x) : loc.barycentric;
      const auto w = detail::snapped_shape_values<Order::stress_degree>(
          lambda, from.element_vertices(loc.tetrahedron), x, inside);
      out.state.stress[se].template segment<6>(6 * s) =
          detail::combine_nodes<6>(w, fields.state.stress[t]);
      if (plastic)
        out.plastic_strain[se].template segment<6>(6 * s) =
            detail::combine_nodes<6>(w, fields.plastic_strain[t]);
      if (equivalent)
        out.equivalent_plastic_strain[se][s] =
            std::max(0.0, w.dot(fields.equivalent_plastic_strain[t]));
    }
  });
  stress_failure.rethrow_if_any();

  // Always measured: the pass over the new elements is also their check (an inverted element
  // throws here), and costs little next to the location.
  detail::mass_and_momentum(from, old_velocity, density, measured.mass_before,
                            measured.momentum_before);
  detail::mass_and_momentum(to, out.state.velocity, density, measured.mass_after,
                            measured.momentum_after);
  measured.seconds = timer.seconds();
  if (report) *report = measured;
  return out;
}

}  // namespace coneflow
