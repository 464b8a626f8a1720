// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Element-order policies: which interpolation the displacement/inertia and the stress use.
/// Element code is written once against these compile-time constants.

#include "coneflow/fem/reference_tetrahedron.hpp"
#include "coneflow/fem/reference_triangle.hpp"

namespace coneflow {

/// Mixed tetrahedron with Lagrange displacement/inertia of degree DisplacementDegree and
/// element-wise (discontinuous) Lagrange stress of degree StressDegree = DisplacementDegree - 1.
///
/// Dof counts are per element: displacement/inertia 3 * displacement_nodes (node-major,
/// (x, y, z) per node), stress 6 * stress_nodes (node-major, Voigt (xx, yy, zz, xy, xz, yz)).
/// The quadrature degrees are those that integrate the element matrices exactly on a
/// straight-sided tetrahedron (affine map, constant Jacobian).
template <int DisplacementDegree, int StressDegree>
struct ElementOrder {
  static_assert(DisplacementDegree >= 1 && DisplacementDegree <= 2, "P1 or P2 displacement");
  static_assert(StressDegree == DisplacementDegree - 1, "stress one degree below displacement");

  /// Displacement shape functions.
  using DisplacementShape = LagrangeTetrahedron<DisplacementDegree>;
  using StressShape = LagrangeTetrahedron<StressDegree>;  ///< stress shape functions (per element)
  /// Shape functions of the displacement trace on a face (3- or 6-node triangle).
  using FaceShape = LagrangeTriangle<DisplacementDegree>;

  static constexpr int displacement_degree = DisplacementDegree;  ///< 1 or 2
  static constexpr int stress_degree = StressDegree;  ///< 0 or 1 (discontinuous)
  static constexpr int displacement_nodes = DisplacementShape::nodes;  ///< 10 or 4
  static constexpr int stress_nodes = StressShape::nodes;              ///< 4 or 1
  static constexpr int face_nodes = FaceShape::nodes;                  ///< 6 or 3
  static constexpr int displacement_dofs = 3 * displacement_nodes;     ///< 30 or 12
  static constexpr int inertia_dofs = displacement_dofs;               ///< r uses N_u
  static constexpr int stress_dofs = 6 * stress_nodes;                 ///< 24 or 6
  /// B_e = int N_sigma' B_u: degree stress + (displacement - 1).
  static constexpr int coupling_quadrature_degree = StressDegree + DisplacementDegree - 1;
  /// C_e = int N_sigma' Cmat N_sigma.
  static constexpr int compliance_quadrature_degree = 2 * StressDegree;
  /// M_e, A_e, D_e = int N_u' N_u (constant density).
  static constexpr int mass_quadrature_degree = 2 * DisplacementDegree;
  /// Body force / traction that is linear in space against N_u.
  static constexpr int load_quadrature_degree = DisplacementDegree + 1;

  /// On a curved (isoparametric, CurvedTetGeometry) element J is of degree D - 1 in xi, det J of
  /// degree 3 (D - 1), and grad_x N det J = grad_xi N adj(J) of degree (D - 1) + 2 (D - 1): the
  /// integrands times det J stay polynomials. Degrees capped at 5, the highest stored rule.
  static constexpr int curved_degree(int degree) { return degree < 5 ? degree : 5; }
  /// B_e on a curved element: N_sigma (S) grad_xi N (D - 1) adj J (2 (D - 1)); exact (4 for P2P1).
  static constexpr int curved_coupling_quadrature_degree =
      curved_degree(StressDegree + 3 * (DisplacementDegree - 1));
  /// C_e on a curved element: 2 S + 3 (D - 1); exact (5 for P2P1).
  static constexpr int curved_compliance_quadrature_degree =
      curved_degree(2 * StressDegree + 3 * (DisplacementDegree - 1));
  /// M_e on a curved element: 2 D + 3 (D - 1) = 7 for P2, integrated with the degree-5 rule (not
  /// exact: the mass of a curved element is off by the curvature's square, a small term).
  static constexpr int curved_mass_quadrature_degree =
      curved_degree(2 * DisplacementDegree + 3 * (DisplacementDegree - 1));
  /// A constant body force against N_u on a curved element: D + 3 (D - 1); exact (5 for P2).
  static constexpr int curved_body_force_quadrature_degree =
      curved_degree(DisplacementDegree + 3 * (DisplacementDegree - 1));
};

/// The paper's element: quadratic displacement and inertia (10 nodes), linear discontinuous
/// stress (4 stress nodes at the vertices).
using P2P1 = ElementOrder<2, 1>;
/// The cheap element: linear displacement and inertia (4 nodes), constant stress (1 node).
using P1P0 = ElementOrder<1, 0>;

}  // namespace coneflow
