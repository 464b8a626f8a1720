// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Element matrices of the mixed (Hellinger-Reissner) tetrahedron, the paper's eqs. (27)-(31).
///
/// Dof ordering (all per element, node order of reference_tetrahedron.hpp):
///  - displacement / inertia r: node-major, index 3a + k for node a, component k in (x, y, z);
///  - stress: node-major, index 6s + c for stress node s, Voigt component c in
///    (xx, yy, zz, xy, xz, yz).
/// Every function takes the element's map: a straight-sided TetGeometry (mid-edge nodes at edge
/// midpoints; every matrix integrated exactly by the rule of degree given in the ElementOrder
/// policy) or a CurvedTetGeometry (the isoparametric 10-node map; the curved_* degrees, exact but
/// for the mass, see ElementOrder).

#include <Eigen/Core>

#include "coneflow/fem/elasticity.hpp"
#include "coneflow/fem/element_order.hpp"
#include "coneflow/fem/quadrature.hpp"
#include "coneflow/fem/strain_displacement.hpp"
#include "coneflow/fem/curved_tet_geometry.hpp"
#include "coneflow/fem/tet_geometry.hpp"

namespace coneflow {

namespace detail {
/// The quadrature degree for a map: the straight one when it is affine, else the curved one.
template <class Geometry>
constexpr int degree_for(int straight, int curved) {
  return Geometry::affine ? straight : curved;
}
}  // namespace detail

/// B_e = int N_sigma' B_u dV, (stress_dofs x displacement_dofs) [m^2]. B_e' sigma_hat are the
/// internal nodal forces of the (discontinuous) element stress sigma_hat.
template <class Order, class Geometry>
Eigen::Matrix<double, Order::stress_dofs, Order::displacement_dofs> element_coupling(
    const Geometry& g) {
  Eigen::Matrix<double, Order::stress_dofs, Order::displacement_dofs> b;
  b.setZero();
  const auto& rule = tetrahedron_quadrature(detail::degree_for<Geometry>(
      Order::coupling_quadrature_degree, Order::curved_coupling_quadrature_degree));
  for (int q = 0; q < rule.size(); ++q) {
    const auto bu = strain_displacement<Order>(g, rule.points[q]);
    const auto ns = Order::StressShape::values(rule.points[q]);
    const double w = rule.weights[q] * g.det_jacobian_at(rule.points[q]);
    for (int s = 0; s < Order::stress_nodes; ++s)
      b.template middleRows<6>(6 * s) += (w * ns(s)) * bu;
  }
  return b;
}

/// Scalar stress-node mass int N_sigma_s N_sigma_t dV, (stress_nodes x stress_nodes) [m^3].
template <class Order, class Geometry>
Eigen::Matrix<double, Order::stress_nodes, Order::stress_nodes> element_stress_mass(
    const Geometry& g) {
  Eigen::Matrix<double, Order::stress_nodes, Order::stress_nodes> m;
  m.setZero();
  const auto& rule = tetrahedron_quadrature(detail::degree_for<Geometry>(
      Order::compliance_quadrature_degree, Order::curved_compliance_quadrature_degree));
  for (int q = 0; q < rule.size(); ++q) {
    const auto n = Order::StressShape::values(rule.points[q]);
    m += (rule.weights[q] * g.det_jacobian_at(rule.points[q])) * (n * n.transpose());
  }
  return m;
}

/// C_e = int N_sigma' Cmat N_sigma dV (stress_dofs x stress_dofs) [m^3/Pa], Cmat the 6x6
/// compliance (compliance_matrix()); equals (stress mass) kron Cmat for a constant Cmat.
template <class Order, class Geometry>
Eigen::Matrix<double, Order::stress_dofs, Order::stress_dofs> element_compliance(
    const Geometry& g, const VoigtMatrix& compliance) {
  const auto ms = element_stress_mass<Order>(g);
  Eigen::Matrix<double, Order::stress_dofs, Order::stress_dofs> c;
  for (int s = 0; s < Order::stress_nodes; ++s)
    for (int t = 0; t < Order::stress_nodes; ++t)
      c.template block<6, 6>(6 * s, 6 * t) = ms(s, t) * compliance;
  return c;
}

/// Scalar consistent mass int N_a N_b dV (displacement_nodes x displacement_nodes) [m^3],
/// without density.
template <class Order, class Geometry>
Eigen::Matrix<double, Order::displacement_nodes, Order::displacement_nodes> element_scalar_mass(
    const Geometry& g) {
  Eigen::Matrix<double, Order::displacement_nodes, Order::displacement_nodes> m;
  m.setZero();
  const auto& rule = tetrahedron_quadrature(detail::degree_for<Geometry>(
      Order::mass_quadrature_degree, Order::curved_mass_quadrature_degree));
  for (int q = 0; q < rule.size(); ++q) {
    const auto n = Order::DisplacementShape::values(rule.points[q]);
    m += (rule.weights[q] * g.det_jacobian_at(rule.points[q])) * (n * n.transpose());
  }
  return m;
}

/// Expands a scalar nodal matrix (n x n) to the 3-component node-major form (3n x 3n):
/// entry (3a + k, 3b + k) = s(a, b).
template <int N>
Eigen::Matrix<double, 3 * N, 3 * N> expand_to_vector(const Eigen::Matrix<double, N, N>& s) {
  Eigen::Matrix<double, 3 * N, 3 * N> v;
  v.setZero();
  for (int a = 0; a < N; ++a)
    for (int b = 0; b < N; ++b)
      for (int k = 0; k < 3; ++k) v(3 * a + k, 3 * b + k) = s(a, b);
  return v;
}

/// Vector consistent mass M_e = int N_u' N_u dV (displacement_dofs square) [m^3], no density.
template <class Order, class Geometry>
Eigen::Matrix<double, Order::displacement_dofs, Order::displacement_dofs> element_mass(
    const Geometry& g) {
  return expand_to_vector<Order::displacement_nodes>(element_scalar_mass<Order>(g));
}

/// A_e = int N_r' N_u dV (inertia_dofs x displacement_dofs) [m^3]. r is interpolated with the
/// displacement shape functions, discontinuous per element, so A_e = M_e.
template <class Order, class Geometry>
Eigen::Matrix<double, Order::inertia_dofs, Order::displacement_dofs> element_inertia_coupling(
    const Geometry& g) {
  return element_mass<Order>(g);
}

/// D_e = int N_r' (1/density) N_r dV (inertia_dofs square) [m^3 / (kg/m^3)] for a density
/// constant in the element (pass the step's rho~ = rho / (theta1 theta2)). Throws Error if
/// density is not finite and > 0.
template <class Order, class Geometry>
Eigen::Matrix<double, Order::inertia_dofs, Order::inertia_dofs> element_inertia_compliance(
    const Geometry& g, double density) {
  if (!(std::isfinite(density) && density > 0))
    detail::throw_invalid("density", density, "finite and > 0 [kg/m^3]");
  return element_mass<Order>(g) / density;
}

/// Body-force load int N_u' b dV (displacement_dofs) [N] of a constant body force b [N/m^3].
/// For P2 the vertex entries are -V/20 b and the mid-edge entries V/5 b (they sum to V b).
template <class Order, class Geometry>
Eigen::Matrix<double, Order::displacement_dofs, 1> element_body_force(const Geometry& g,
                                                                       const Eigen::Vector3d& b) {
  Eigen::Matrix<double, Order::displacement_dofs, 1> f;
  f.setZero();
  const auto& rule = tetrahedron_quadrature(detail::degree_for<Geometry>(
      Order::displacement_degree, Order::curved_body_force_quadrature_degree));
  for (int q = 0; q < rule.size(); ++q) {
    const auto n = Order::DisplacementShape::values(rule.points[q]);
    const double w = rule.weights[q] * g.det_jacobian_at(rule.points[q]);
    for (int a = 0; a < Order::displacement_nodes; ++a) f.template segment<3>(3 * a) += w * n(a) * b;
  }
  return f;
}

/// Body-force load int N_u' b(x) dV for a position-dependent body force: `body(x)` returns the
/// force density [N/m^3] at physical point x; the rule is exact when b is a polynomial of degree
/// <= quadrature_degree - displacement_degree (on a curved element, minus 3 (D - 1) more).
template <class Order, class Geometry, class BodyForce>
Eigen::Matrix<double, Order::displacement_dofs, 1> element_body_force(const Geometry& g,
                                                                       const BodyForce& body,
                                                                       int quadrature_degree) {
  Eigen::Matrix<double, Order::displacement_dofs, 1> f;
  f.setZero();
  const auto& rule = tetrahedron_quadrature(quadrature_degree);
  for (int q = 0; q < rule.size(); ++q) {
    const auto n = Order::DisplacementShape::values(rule.points[q]);
    const Eigen::Vector3d b = body(g.map(rule.points[q]));
    const double w = rule.weights[q] * g.det_jacobian_at(rule.points[q]);
    for (int a = 0; a < Order::displacement_nodes; ++a) f.template segment<3>(3 * a) += w * n(a) * b;
  }
  return f;
}

/// All element matrices of one tetrahedron for one element order, computed together.
template <class Order>
struct ElementMatrices {
  double volume = 0;  ///< [m^3]
  Eigen::Matrix<double, Order::stress_dofs, Order::displacement_dofs> coupling;    ///< B_e
  Eigen::Matrix<double, Order::stress_dofs, Order::stress_dofs> compliance;        ///< C_e
  Eigen::Matrix<double, Order::displacement_nodes, Order::displacement_nodes> mass;  ///< scalar M_e
};

/// Computes B_e, C_e and the scalar M_e (A_e = expand_to_vector(M_e), D_e = A_e / rho~) on the
/// element map g (TetGeometry or CurvedTetGeometry) with compliance Cmat. A step that needs no
/// compliance (rigid-plastic) or no mass (static) passes false for it: that matrix is then zero.
template <class Order, class Geometry>
ElementMatrices<Order> element_matrices_on(const Geometry& g, const VoigtMatrix& compliance,
                                           bool with_compliance = true, bool with_mass = true) {
  ElementMatrices<Order> m;
  m.volume = g.volume;
  m.coupling = element_coupling<Order>(g);
  if (with_compliance)
    m.compliance = element_compliance<Order>(g, compliance);
  else
    m.compliance.setZero();
  if (with_mass)
    m.mass = element_scalar_mass<Order>(g);
  else
    m.mass.setZero();
  return m;
}

/// The same for the straight tetrahedron with vertices x (row i = vertex i). Throws Error for an
/// inverted or degenerate element (see tet_geometry()).
template <class Order>
ElementMatrices<Order> element_matrices(const TetVertices& x, const VoigtMatrix& compliance,
                                        Index element = -1) {
  return element_matrices_on<Order>(tet_geometry(x, element), compliance);
}

}  // namespace coneflow
