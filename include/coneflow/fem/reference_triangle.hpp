// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Lagrange shape functions of degree 1 and 2 on the reference triangle
/// {s, t >= 0, s + t <= 1} (area 1/2), used for face (traction) integrals.
///
/// Node order: vertices 0 (0,0), 1 (1,0), 2 (0,1); mid-edge 3 [0-1], 4 [1-2], 5 [2-0].

#include <array>

#include <Eigen/Core>

namespace coneflow {

/// The three edges of a triangle as local vertex pairs, in the order of mid-edge nodes 3..5.
inline constexpr std::array<std::array<int, 2>, 3> kTriangleEdges = {
    {{{0, 1}}, {{1, 2}}, {{2, 0}}}};

namespace detail {

/// Quadratic Lagrange shape functions on a simplex with V vertices from its barycentric
/// coordinates l (V): vertex functions l_i (2 l_i - 1), then edge functions 4 l_i l_j in the order
/// of `edges` (E local vertex pairs). Shared by the reference triangle and tetrahedron.
template <int V, int E>
Eigen::Matrix<double, V + E, 1> quadratic_simplex_values(
    const Eigen::Matrix<double, V, 1>& l, const std::array<std::array<int, 2>, E>& edges) {
  Eigen::Matrix<double, V + E, 1> n;
  for (int i = 0; i < V; ++i) n(i) = l(i) * (2.0 * l(i) - 1.0);
  for (int e = 0; e < E; ++e) n(V + e) = 4.0 * l(edges[e][0]) * l(edges[e][1]);
  return n;
}

/// Their gradients ((V + E) x D) from l and the barycentric gradients dl (V x D, constant on the
/// simplex): (4 l_i - 1) grad l_i and 4 (l_j grad l_i + l_i grad l_j).
template <int V, int E, int D>
Eigen::Matrix<double, V + E, D> quadratic_simplex_gradients(
    const Eigen::Matrix<double, V, 1>& l, const Eigen::Matrix<double, V, D>& dl,
    const std::array<std::array<int, 2>, E>& edges) {
  Eigen::Matrix<double, V + E, D> g;
  for (int i = 0; i < V; ++i) g.row(i) = (4.0 * l(i) - 1.0) * dl.row(i);
  for (int e = 0; e < E; ++e) {
    const int i = edges[e][0], j = edges[e][1];
    g.row(V + e) = 4.0 * (l(j) * dl.row(i) + l(i) * dl.row(j));
  }
  return g;
}

}  // namespace detail

/// Lagrange shape functions of the given degree (1 or 2) on the reference triangle;
/// `values(s)` is N (nodes x 1), `gradients(s)` is dN/ds (nodes x 2).
template <int Degree>
struct LagrangeTriangle;

/// Degree 1: N_0 = 1 - s - t, N_1 = s, N_2 = t.
template <>
struct LagrangeTriangle<1> {
  static constexpr int degree = 1;  ///< polynomial degree
  static constexpr int nodes = 3;  ///< number of nodes (shape functions)
  using Values = Eigen::Matrix<double, 3, 1>;  ///< N at one point: nodes x 1
  using Gradients = Eigen::Matrix<double, 3, 2>;  ///< dN/dxi at one point: nodes x 2
  /// The shape functions N at reference point xi.
  static Values values(const Eigen::Vector2d& s) {
    Values n;
    n << 1.0 - s(0) - s(1), s(0), s(1);
    return n;
  }
  /// Their gradients at xi, row a = dN_a/dxi.
  static Gradients gradients(const Eigen::Vector2d& /*s*/) {
    Gradients g;
    g << -1, -1, 1, 0, 0, 1;
    return g;
  }
};

/// Degree 2: vertex functions L_i (2 L_i - 1), edge functions 4 L_i L_j.
template <>
struct LagrangeTriangle<2> {
  static constexpr int degree = 2;  ///< polynomial degree
  static constexpr int nodes = 6;  ///< number of nodes (shape functions)
  using Values = Eigen::Matrix<double, 6, 1>;  ///< N at one point: nodes x 1
  using Gradients = Eigen::Matrix<double, 6, 2>;  ///< dN/dxi at one point: nodes x 2
  /// The shape functions N at reference point xi.
  static Values values(const Eigen::Vector2d& s) {
    return detail::quadratic_simplex_values<3, 3>(LagrangeTriangle<1>::values(s), kTriangleEdges);
  }
  /// Their gradients at xi, row a = dN_a/dxi.
  static Gradients gradients(const Eigen::Vector2d& s) {
    return detail::quadratic_simplex_gradients<3, 3, 2>(
        LagrangeTriangle<1>::values(s), LagrangeTriangle<1>::gradients(s), kTriangleEdges);
  }
};

}  // namespace coneflow
