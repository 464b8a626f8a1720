// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Symmetric quadrature rules with positive weights on the reference tetrahedron (volume 1/6)
/// and the reference triangle (area 1/2).
///
/// Tetrahedron: degree 1 (1 point), 2 (4), 3 (8), 4 and 5 (14, one rule); triangle: degree 1 (1),
/// 2 (3), 3 and 4 (6, one rule), 5 (7). Rules with negative weights (Keast's 5- and 11-point)
/// are avoided on purpose: a negative weight can make a consistent mass matrix indefinite for
/// a non-polynomial integrand. The numbers are the classical S31/S22 (tetrahedron) and S21
/// (triangle) orbit rules, refined to full double precision by solving the moment equations.

#include <vector>

#include <Eigen/Core>

#include "coneflow/core/error.hpp"

namespace coneflow {

/// A quadrature rule on a reference simplex of dimension Dim: sum_q weights[q] f(points[q])
/// approximates the integral of f over the reference simplex; exact for polynomials of total
/// degree <= `degree`.
template <int Dim>
struct QuadratureRule {
  int degree = 0;  ///< polynomials of this degree are integrated exactly
  std::vector<Eigen::Matrix<double, Dim, 1>> points;  ///< reference coordinates
  std::vector<double> weights;  ///< one per point
  int size() const { return static_cast<int>(weights.size()); }  ///< number of points
};

namespace detail {

/// Appends the orbit of barycentric point (a, a, a, 1 - 3a) (4 points) with weight w.
inline void add_s31(QuadratureRule<3>& r, double a, double w) {
  const double c = 1.0 - 3.0 * a;
  const double l[4][4] = {{c, a, a, a}, {a, c, a, a}, {a, a, c, a}, {a, a, a, c}};
  for (const auto& b : l) {
    r.points.emplace_back(b[1], b[2], b[3]);
    r.weights.push_back(w);
  }
}

/// Appends the orbit of barycentric point (b, b, 1/2 - b, 1/2 - b) (6 points) with weight w.
inline void add_s22(QuadratureRule<3>& r, double b, double w) {
  const double c = 0.5 - b;
  const int pairs[6][2] = {{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {2, 3}};
  for (const auto& p : pairs) {
    double l[4] = {c, c, c, c};
    l[p[0]] = b;
    l[p[1]] = b;
    r.points.emplace_back(l[1], l[2], l[3]);
    r.weights.push_back(w);
  }
}

/// Appends the orbit of barycentric point (a, a, 1 - 2a) (3 points) with weight w.
inline void add_s21(QuadratureRule<2>& r, double a, double w) {
  const double c = 1.0 - 2.0 * a;
  const double l[3][3] = {{c, a, a}, {a, c, a}, {a, a, c}};
  for (const auto& b : l) {
    r.points.emplace_back(b[1], b[2]);
    r.weights.push_back(w);
  }
}

inline QuadratureRule<3> make_tetrahedron_rule(int degree) {
  QuadratureRule<3> r;
  if (degree <= 1) {
    r.degree = 1;
    r.points.emplace_back(0.25, 0.25, 0.25);
    r.weights.push_back(1.0 / 6.0);
  } else if (degree == 2) {
    r.degree = 2;
    add_s31(r, 0.13819660112501051518, 1.0 / 24.0);
  } else if (degree == 3) {
    r.degree = 3;
    add_s31(r, 0.32816330251638168504, 0.022702973756181232054);
    add_s31(r, 0.10804724989842858764, 0.018963692910485434613);
  } else {
    r.degree = 5;
    add_s31(r, 0.092735250310891226402, 0.012248840519393658257);
    add_s31(r, 0.3108859192633006098, 0.0187813209530026418);
    add_s22(r, 0.045503704125649649492, 0.007091003462846911073);
  }
  return r;
}

inline QuadratureRule<2> make_triangle_rule(int degree) {
  QuadratureRule<2> r;
  if (degree <= 1) {
    r.degree = 1;
    r.points.emplace_back(1.0 / 3.0, 1.0 / 3.0);
    r.weights.push_back(0.5);
  } else if (degree == 2) {
    r.degree = 2;
    add_s21(r, 1.0 / 6.0, 1.0 / 6.0);
  } else if (degree <= 4) {
    r.degree = 4;
    add_s21(r, 0.44594849091596488632, 0.11169079483900573285);
    add_s21(r, 0.09157621350977074346, 0.054975871827660933819);
  } else {
    r.degree = 5;
    r.points.emplace_back(1.0 / 3.0, 1.0 / 3.0);
    r.weights.push_back(0.1125);
    add_s21(r, 0.1012865073234563388, 0.062969590272413576298);
    add_s21(r, 0.47014206410511508977, 0.066197076394253090369);
  }
  return r;
}

}  // namespace detail

/// The cheapest stored tetrahedron rule exact for total degree `degree` (0..5); throws Error
/// for a degree outside 0..5. The rules are built once and shared (thread-safe).
inline const QuadratureRule<3>& tetrahedron_quadrature(int degree) {
  static const QuadratureRule<3> rules[6] = {
      detail::make_tetrahedron_rule(1), detail::make_tetrahedron_rule(1),
      detail::make_tetrahedron_rule(2), detail::make_tetrahedron_rule(3),
      detail::make_tetrahedron_rule(4), detail::make_tetrahedron_rule(5)};
  if (degree < 0 || degree > 5)
    detail::throw_invalid("tetrahedron_quadrature degree", degree, "0..5");
  return rules[degree];
}

/// The cheapest stored triangle rule exact for total degree `degree` (0..5); throws Error
/// for a degree outside 0..5.
inline const QuadratureRule<2>& triangle_quadrature(int degree) {
  static const QuadratureRule<2> rules[6] = {
      detail::make_triangle_rule(1), detail::make_triangle_rule(1), detail::make_triangle_rule(2),
      detail::make_triangle_rule(3), detail::make_triangle_rule(4), detail::make_triangle_rule(5)};
  if (degree < 0 || degree > 5) detail::throw_invalid("triangle_quadrature degree", degree, "0..5");
  return rules[degree];
}

}  // namespace coneflow
