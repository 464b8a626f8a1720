// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// The second-order cone {(t, u) : t >= ||u||} with its Nesterov-Todd scaling.

#include <algorithm>
#include <cmath>
#include <limits>

#include "coneflow/core/types.hpp"

namespace coneflow {
namespace detail {

/// Interior-point operations on the second-order cone of dimension dim (>= 1), rows
/// [offset, offset + dim). With J = diag(1, -1, ..., -1), the NT scaling is W = eta Wbar,
/// Wbar = [wbar0, wbar1'; wbar1, I + wbar1 wbar1'/(1 + wbar0)] (symmetric, wbar'J wbar = 1),
/// so that W z = W^{-1} s = lambda and H = W'W = eta^2 (2 wbar wbar' - J).
struct SecondOrderCone {
  Index offset = 0;
  Index dim = 0;
  Vector wbar;
  double eta = 1;
  Vector lambda;

  SecondOrderCone(Index off, Index d) : offset(off), dim(d), wbar(d), lambda(d) {}

  static double residual(const double* x, Index d) {  // x0^2 - ||x1||^2, computed stably
    double n1 = 0;
    for (Index i = 1; i < d; ++i) n1 += x[i] * x[i];
    n1 = std::sqrt(n1);
    return (x[0] - n1) * (x[0] + n1);
  }
  static double norm_tail(const double* x, Index d) {
    double n1 = 0;
    for (Index i = 1; i < d; ++i) n1 += x[i] * x[i];
    return std::sqrt(n1);
  }

  double degree() const { return 1; }
  double margin(const double* s) const { return s[0] - norm_tail(s, dim); }
  void add_identity(double* s, double a) const { s[0] += a; }
  void identity(double* e) const {
    e[0] = 1;
    for (Index i = 1; i < dim; ++i) e[i] = 0;
  }

  bool update_scaling(const double* s, const double* z) {
    const double s_res = residual(s, dim), z_res = residual(z, dim);
    if (!(s[0] > 0) || !(z[0] > 0) || !(s_res > 0) || !(z_res > 0)) return false;
    const double s_scale = std::sqrt(s_res), z_scale = std::sqrt(z_res);
    // Normalised points sbar = s/sqrt(s'Js), zbar = z/sqrt(z'Jz); gamma^2 = (1 + zbar'sbar)/2.
    double dot = 0;
    for (Index i = 0; i < dim; ++i) dot += (s[i] / s_scale) * (z[i] / z_scale);
    const double gamma = std::sqrt((1 + dot) / 2);
    wbar[0] = (s[0] / s_scale + z[0] / z_scale) / (2 * gamma);
    for (Index i = 1; i < dim; ++i) wbar[i] = (s[i] / s_scale - z[i] / z_scale) / (2 * gamma);
    eta = std::sqrt(s_scale / z_scale);
    mul_w(z, lambda.data());
    return std::isfinite(eta) && std::isfinite(wbar[0]);
  }

  void set_identity_scaling() {
    wbar.setZero();
    wbar[0] = 1;
    eta = 1;
    lambda.setZero();
    lambda[0] = 1;
  }

  template <class Block>
  void hessian(Block&& H) const {
    const double e2 = eta * eta;
    for (Index j = 0; j < dim; ++j)
      for (Index i = 0; i < dim; ++i) H(i, j) = e2 * 2 * wbar[i] * wbar[j];
    H(0, 0) -= e2;
    for (Index i = 1; i < dim; ++i) H(i, i) += e2;
  }

  // y = eta Wbar x. Wbar x = (w0 x0 + w1'x1, x1 + (x0 + w1'x1/(1 + w0)) w1).
  void mul_w(const double* x, double* y) const {
    double w1x1 = 0;
    for (Index i = 1; i < dim; ++i) w1x1 += wbar[i] * x[i];
    const double c = x[0] + w1x1 / (1 + wbar[0]);
    y[0] = eta * (wbar[0] * x[0] + w1x1);
    for (Index i = 1; i < dim; ++i) y[i] = eta * (x[i] + c * wbar[i]);
  }
  void mul_wt(const double* x, double* y) const { mul_w(x, y); }
  // W^{-1} = (1/eta) J Wbar J.
  void mul_winv(const double* x, double* y) const {
    double w1x1 = 0;
    for (Index i = 1; i < dim; ++i) w1x1 -= wbar[i] * x[i];  // (J x)_1 = -x_1
    const double c = x[0] + w1x1 / (1 + wbar[0]);
    y[0] = (wbar[0] * x[0] + w1x1) / eta;
    for (Index i = 1; i < dim; ++i) y[i] = -(-x[i] + c * wbar[i]) / eta;
  }
  void mul_winvt(const double* x, double* y) const { mul_winv(x, y); }

  void circ(const double* x, const double* y, double* out) const {
    double d = 0;
    for (Index i = 0; i < dim; ++i) d += x[i] * y[i];
    const double x0 = x[0], y0 = y[0];
    for (Index i = 1; i < dim; ++i) out[i] = x0 * y[i] + y0 * x[i];
    out[0] = d;
  }
  void lambda_inv_circ(const double* d, double* u) const {
    const double* l = lambda.data();
    double l1d1 = 0;
    for (Index i = 1; i < dim; ++i) l1d1 += l[i] * d[i];
    const double det = residual(l, dim);
    const double u0 = (l[0] * d[0] - l1d1) / det;
    for (Index i = 1; i < dim; ++i) u[i] = (d[i] - u0 * l[i]) / l[0];
    u[0] = u0;
  }

  /// Largest alpha with x + alpha dx in the cone, for x in its interior.
  double step_length(const double* x, const double* dx) const {
    const double inf = std::numeric_limits<double>::infinity();
    double alpha = dx[0] < 0 ? -x[0] / dx[0] : inf;
    if (dim == 1) return alpha;
    double a = dx[0] * dx[0], b = x[0] * dx[0], c = residual(x, dim);
    for (Index i = 1; i < dim; ++i) {
      a -= dx[i] * dx[i];
      b -= x[i] * dx[i];
    }
    b *= 2;
    // Roots of a t^2 + b t + c = 0 (c > 0): the smallest positive one bounds the step.
    double root = inf;
    if (a == 0) {
      if (b < 0) root = -c / b;
    } else {
      const double disc = b * b - 4 * a * c;
      if (disc >= 0) {
        const double sq = std::sqrt(disc);
        const double qq = -0.5 * (b + (b >= 0 ? sq : -sq));
        const double r1 = qq / a, r2 = qq != 0 ? c / qq : inf;
        if (r1 > 0) root = std::min(root, r1);
        if (r2 > 0) root = std::min(root, r2);
      }
    }
    return std::min(alpha, root);
  }
};

}  // namespace detail
}  // namespace coneflow
