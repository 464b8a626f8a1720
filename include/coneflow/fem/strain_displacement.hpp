// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// The strain-displacement matrix B_u of the paper's eq. (25).

#include <Eigen/Core>

#include "coneflow/fem/element_order.hpp"
#include "coneflow/fem/tet_geometry.hpp"

namespace coneflow {

/// B_u (6 x 3n) from physical shape-function gradients G (n x 3, row a = grad N_a [1/m]):
/// eps = B_u u_hat with u_hat node-major (u_x, u_y, u_z of node 0, then node 1, ...) and eps in
/// Voigt order with engineering shears (exx, eyy, ezz, 2exy, 2exz, 2eyz).
template <int N>
Eigen::Matrix<double, 6, 3 * N> strain_displacement(const Eigen::Matrix<double, N, 3>& grad) {
  Eigen::Matrix<double, 6, 3 * N> b = Eigen::Matrix<double, 6, 3 * N>::Zero();
  for (int a = 0; a < N; ++a) {
    const double gx = grad(a, 0), gy = grad(a, 1), gz = grad(a, 2);
    b(0, 3 * a) = gx;
    b(1, 3 * a + 1) = gy;
    b(2, 3 * a + 2) = gz;
    b(3, 3 * a) = gy;  // 2 eps_xy = du_x/dy + du_y/dx
    b(3, 3 * a + 1) = gx;
    b(4, 3 * a) = gz;  // 2 eps_xz = du_x/dz + du_z/dx
    b(4, 3 * a + 2) = gx;
    b(5, 3 * a + 1) = gz;  // 2 eps_yz = du_y/dz + du_z/dy
    b(5, 3 * a + 2) = gy;
  }
  return b;
}

/// Physical gradients (displacement_nodes x 3) [1/m] of the displacement shape functions at
/// reference point xi of a TetGeometry or CurvedTetGeometry.
template <class Order, class Geometry>
Eigen::Matrix<double, Order::displacement_nodes, 3> displacement_gradients(
    const Geometry& geometry, const Eigen::Vector3d& xi) {
  return Order::DisplacementShape::gradients(xi) * geometry.inverse_jacobian_at(xi);
}

/// B_u (6 x displacement_dofs) [1/m] of element order `Order` at reference point xi.
template <class Order, class Geometry>
Eigen::Matrix<double, 6, Order::displacement_dofs> strain_displacement(
    const Geometry& geometry, const Eigen::Vector3d& xi) {
  return strain_displacement<Order::displacement_nodes>(
      displacement_gradients<Order>(geometry, xi));
}

}  // namespace coneflow
