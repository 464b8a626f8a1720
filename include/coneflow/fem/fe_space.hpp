// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// The displacement space of a tetrahedral mesh for one element order: node coordinates, element
/// connectivity and boundary faces.

#include <array>
#include <string>
#include <vector>

#include "coneflow/core/error.hpp"
#include "coneflow/core/types.hpp"
#include "coneflow/fem/element_order.hpp"
#include "coneflow/fem/curved_tet_geometry.hpp"
#include "coneflow/fem/tet_geometry.hpp"
#include "coneflow/mesh/boundary_faces.hpp"
#include "coneflow/mesh/p2_numbering.hpp"
#include "coneflow/mesh/tetra_mesh.hpp"

namespace coneflow {

/// How an element's geometry follows its nodes.
enum class ElementMap {
  /// The affine map of the four vertices (TetGeometry); mid-edge nodes carry displacement and
  /// move with it (for output) but do not curve the element. The paper's choice, and what a
  /// PFEM remeshing gives anyway (new mid-edge nodes sit on the chords).
  Straight,
  /// The isoparametric map of all ten nodes (CurvedTetGeometry, P2 only; P1 elements are affine
  /// either way): the geometry keeps the curvature the quadratic displacement gave the element.
  /// Needed where elements bend through large rotations on a fixed mesh (the paper's beams,
  /// docs/examples/cantilever.md): with Straight, every step drops that curvature, an error of
  /// first order in the element length.
  Curved,
};

/// Displacement nodes of a mesh for element order `Order`: the mesh vertices first, then (P2)
/// one node per edge. Global dof of node a, component k is 3a + k. An element's geometry is the
/// map chosen by `element_map` (Straight by default): use with_geometry() to get it.
template <class Order>
struct FeSpace {
  /// Displacement nodes of one element.
  static constexpr int nodes_per_element = Order::displacement_nodes;
  /// One element's node positions [m].
  using ElementNodes = Eigen::Matrix<double, nodes_per_element, 3>;

  TetraMesh mesh;                                     ///< topology and tags (vertices kept in sync)
  Eigen::Matrix<Scalar, Eigen::Dynamic, 3> nodes;     ///< current node coordinates [m]
  std::vector<std::array<Index, nodes_per_element>> elements;  ///< element node ids
  std::vector<BoundaryFace> boundary;                 ///< boundary faces with their tags
  ElementMap element_map = ElementMap::Straight;      ///< straight or curved elements (P2)

  Index num_nodes() const { return static_cast<Index>(nodes.rows()); }  ///< displacement nodes
  Index num_dofs() const { return 3 * num_nodes(); }  ///< 3 per node
  Index num_elements() const { return static_cast<Index>(elements.size()); }  ///< tetrahedra
  Index num_vertices() const { return mesh.num_vertices(); }  ///< mesh vertices

  /// Current vertex coordinates of element e (4 x 3) [m].
  TetVertices element_vertices(Index e) const {
    TetVertices x;
    for (int i = 0; i < 4; ++i) x.row(i) = nodes.row(elements[static_cast<std::size_t>(e)][i]);
    return x;
  }

  /// Current coordinates of all nodes of element e (nodes_per_element x 3) [m].
  ElementNodes element_nodes(Index e) const {
    ElementNodes x;
    for (int a = 0; a < nodes_per_element; ++a)
      x.row(a) = nodes.row(elements[static_cast<std::size_t>(e)][a]);
    return x;
  }

  /// Whether elements use the curved map (element_map == Curved and quadratic elements).
  bool curved() const { return nodes_per_element == 10 && element_map == ElementMap::Curved; }

  /// Calls f(geometry) with element e's map, a TetGeometry or (curved()) a CurvedTetGeometry,
  /// validated (tet_geometry(), curved_tet_geometry() throw Error for an inverted, degenerate or
  /// folded element), and returns what f returns. f is typically a generic lambda: element code
  /// is written once for both maps.
  template <class F>
  decltype(auto) with_geometry(Index e, F&& f) const {
    if constexpr (nodes_per_element == 10) {
      if (element_map == ElementMap::Curved) return f(curved_tet_geometry(element_nodes(e), e));
    }
    return f(tet_geometry(element_vertices(e), e));
  }

  /// Volume of element e on its map [m^3].
  double element_volume(Index e) const {
    return with_geometry(e, [](const auto& g) { return g.volume; });
  }

  /// Moves every node by its displacement increment (size num_dofs(), node-major) [m].
  void displace(const Vector& du) {
    for (Index a = 0; a < num_nodes(); ++a) nodes.row(a) += du.segment<3>(3 * a).transpose();
    mesh.vertices = nodes.topRows(mesh.num_vertices());
  }
};

/// The first element that the displacement increment `du` (size num_dofs()) would leave inverted,
/// degenerate or folded, with with_geometry()'s message for it; element -1 and an empty message
/// if every element stays valid. Serial, one geometry per element: cheap next to a step's solve.
struct InvalidElement {
  Index element = -1;   ///< the element, or -1 if none
  std::string message;  ///< why (with_geometry()'s Error text)
};

/// See InvalidElement.
template <class Order>
InvalidElement first_invalid_element(const FeSpace<Order>& space, const Vector& du) {
  if (du.size() != space.num_dofs())
    detail::throw_invalid("first_invalid_element: du size", du.size(),
                          detail::concat(space.num_dofs(), " (3 per node)"));
  FeSpace<Order> moved;
  moved.element_map = space.element_map;
  moved.elements = space.elements;
  moved.nodes = space.nodes;
  for (Index a = 0; a < moved.num_nodes(); ++a)
    moved.nodes.row(a) += du.template segment<3>(3 * a).transpose();
  for (Index e = 0; e < moved.num_elements(); ++e) {
    try {
      moved.with_geometry(e, [](const auto&) { return 0; });
    } catch (const Error& error) {
      return InvalidElement{e, error.what()};
    }
  }
  return {};
}

/// Builds the space of `mesh` (validated, positively oriented) for element order `Order`.
template <class Order>
FeSpace<Order> make_fe_space(const TetraMesh& mesh) {
  mesh.validate();
  FeSpace<Order> space;
  space.mesh = mesh;
  space.boundary = extract_boundary_faces(mesh);
  if constexpr (Order::displacement_nodes == 10) {
    const P2Numbering p2 = p2_numbering(mesh);
    space.nodes = p2_node_coordinates(mesh, p2);
    space.elements = p2.element_nodes;
  } else {
    space.nodes = mesh.vertices;
    space.elements = mesh.tetrahedra;
  }
  for (Index e = 0; e < space.num_elements(); ++e) tet_geometry(space.element_vertices(e), e);
  return space;
}

}  // namespace coneflow
