// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Lagrange shape functions of degree 0, 1 and 2 on the reference tetrahedron
/// {xi, eta, zeta >= 0, xi + eta + zeta <= 1} (volume 1/6).
///
/// Node order is the paper's Fig. 1 (0-based here):
///   vertices 0 (0,0,0), 1 (1,0,0), 2 (0,1,0), 3 (0,0,1);
///   mid-edge 4 [0-1], 5 [0-2], 6 [0-3], 7 [1-2], 8 [1-3], 9 [2-3].
/// Degree 0 has one node at the centroid (the constant stress of P1P0).

#include <array>

#include <Eigen/Core>

#include "coneflow/fem/reference_triangle.hpp"  // detail::quadratic_simplex_* (shared P2 form)

namespace coneflow {

/// The six edges of a tetrahedron as local vertex pairs, in the order of the mid-edge nodes
/// 4..9 of the quadratic element (paper Fig. 1).
inline constexpr std::array<std::array<int, 2>, 6> kTetrahedronEdges = {
    {{{0, 1}}, {{0, 2}}, {{0, 3}}, {{1, 2}}, {{1, 3}}, {{2, 3}}}};

/// Lagrange shape functions of the given degree (0, 1 or 2) on the reference tetrahedron.
///
/// `values(xi)` is the vector N (nodes x 1) at reference point xi; `gradients(xi)` is dN/dxi
/// (nodes x 3, row a = gradient of N_a with respect to (xi, eta, zeta)); `node(a)` is the
/// reference position of node a.
template <int Degree>
struct LagrangeTetrahedron;

/// Degree 0: one node at the centroid, N = 1.
template <>
struct LagrangeTetrahedron<0> {
  static constexpr int degree = 0;  ///< polynomial degree
  static constexpr int nodes = 1;  ///< number of nodes (shape functions)
  using Values = Eigen::Matrix<double, 1, 1>;  ///< N at one point: nodes x 1
  using Gradients = Eigen::Matrix<double, 1, 3>;  ///< dN/dxi at one point: nodes x 3
  /// The shape functions N at reference point xi.
  static Values values(const Eigen::Vector3d& /*xi*/) { return Values::Ones(); }
  /// Their gradients at xi, row a = dN_a/dxi.
  static Gradients gradients(const Eigen::Vector3d& /*xi*/) { return Gradients::Zero(); }
  /// The reference coordinates of node a.
  static Eigen::Vector3d node(int /*a*/) { return Eigen::Vector3d::Constant(0.25); }
};

/// Degree 1: the barycentric coordinates, N_0 = 1 - xi - eta - zeta, N_1 = xi, N_2 = eta,
/// N_3 = zeta.
template <>
struct LagrangeTetrahedron<1> {
  static constexpr int degree = 1;  ///< polynomial degree
  static constexpr int nodes = 4;  ///< number of nodes (shape functions)
  using Values = Eigen::Matrix<double, 4, 1>;  ///< N at one point: nodes x 1
  using Gradients = Eigen::Matrix<double, 4, 3>;  ///< dN/dxi at one point: nodes x 3
  /// The shape functions N at reference point xi.
  static Values values(const Eigen::Vector3d& xi) {
    Values n;
    n << 1.0 - xi(0) - xi(1) - xi(2), xi(0), xi(1), xi(2);
    return n;
  }
  /// Their gradients at xi, row a = dN_a/dxi.
  static Gradients gradients(const Eigen::Vector3d& /*xi*/) {
    Gradients g;
    g << -1, -1, -1,  //
        1, 0, 0,      //
        0, 1, 0,      //
        0, 0, 1;
    return g;
  }
  /// The reference coordinates of node a.
  static Eigen::Vector3d node(int a) {
    Eigen::Vector3d p = Eigen::Vector3d::Zero();
    if (a > 0) p(a - 1) = 1.0;
    return p;
  }
};

/// Degree 2: vertex functions L_i (2 L_i - 1), edge functions 4 L_i L_j (L = barycentric).
template <>
struct LagrangeTetrahedron<2> {
  static constexpr int degree = 2;  ///< polynomial degree
  static constexpr int nodes = 10;  ///< number of nodes (shape functions)
  using Values = Eigen::Matrix<double, 10, 1>;  ///< N at one point: nodes x 1
  using Gradients = Eigen::Matrix<double, 10, 3>;  ///< dN/dxi at one point: nodes x 3
  /// The shape functions N at reference point xi.
  static Values values(const Eigen::Vector3d& xi) {
    return detail::quadratic_simplex_values<4, 6>(LagrangeTetrahedron<1>::values(xi),
                                                  kTetrahedronEdges);
  }
  /// Their gradients at xi, row a = dN_a/dxi.
  static Gradients gradients(const Eigen::Vector3d& xi) {
    return detail::quadratic_simplex_gradients<4, 6, 3>(LagrangeTetrahedron<1>::values(xi),
                                                        LagrangeTetrahedron<1>::gradients(xi),
                                                        kTetrahedronEdges);
  }
  /// The reference coordinates of node a.
  static Eigen::Vector3d node(int a) {
    if (a < 4) return LagrangeTetrahedron<1>::node(a);
    const auto& e = kTetrahedronEdges[a - 4];
    return 0.5 * (LagrangeTetrahedron<1>::node(e[0]) + LagrangeTetrahedron<1>::node(e[1]));
  }
};

}  // namespace coneflow
