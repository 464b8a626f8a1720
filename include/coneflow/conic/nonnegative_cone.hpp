// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// The nonnegative orthant R_+^d with its Nesterov-Todd scaling (diagonal).

#include <algorithm>
#include <cmath>
#include <limits>

#include "coneflow/core/types.hpp"

namespace coneflow {
namespace detail {

/// Interior-point operations on R_+^d occupying rows [offset, offset + dim) of s and z.
/// NT scaling: W = diag(sqrt(s/z)), lambda = sqrt(s z), H = W'W = diag(s/z).
struct NonnegativeCone {
  Index offset = 0;
  Index dim = 0;
  Vector w;       // NT scaling diagonal
  Vector lambda;  // scaled point W z = W^{-1} s

  NonnegativeCone(Index off, Index d) : offset(off), dim(d), w(d), lambda(d) {}

  double degree() const { return dim; }
  double margin(const double* s) const {
    double m = std::numeric_limits<double>::infinity();
    for (Index i = 0; i < dim; ++i) m = std::min(m, s[i]);
    return m;
  }
  void add_identity(double* s, double a) const {
    for (Index i = 0; i < dim; ++i) s[i] += a;
  }
  bool update_scaling(const double* s, const double* z) {
    for (Index i = 0; i < dim; ++i) {
      if (!(s[i] > 0) || !(z[i] > 0)) return false;
      w[i] = std::sqrt(s[i] / z[i]);
      lambda[i] = std::sqrt(s[i] * z[i]);
    }
    return true;
  }
  void set_identity_scaling() {
    w.setOnes();
    lambda.setOnes();
  }
  /// H = W'W as a dense dim x dim block (diagonal).
  template <class Block>
  void hessian(Block&& H) const {
    H.setZero();
    for (Index i = 0; i < dim; ++i) H(i, i) = w[i] * w[i];
  }
  void mul_w(const double* x, double* y) const {
    for (Index i = 0; i < dim; ++i) y[i] = w[i] * x[i];
  }
  void mul_wt(const double* x, double* y) const { mul_w(x, y); }
  void mul_winv(const double* x, double* y) const {
    for (Index i = 0; i < dim; ++i) y[i] = x[i] / w[i];
  }
  void mul_winvt(const double* x, double* y) const { mul_winv(x, y); }
  /// Jordan product x o y (elementwise).
  void circ(const double* x, const double* y, double* out) const {
    for (Index i = 0; i < dim; ++i) out[i] = x[i] * y[i];
  }
  /// Solves lambda o u = d.
  void lambda_inv_circ(const double* d, double* u) const {
    for (Index i = 0; i < dim; ++i) u[i] = d[i] / lambda[i];
  }
  void identity(double* e) const {
    for (Index i = 0; i < dim; ++i) e[i] = 1;
  }
  /// Largest alpha with x + alpha dx >= 0 (infinity if unbounded).
  double step_length(const double* x, const double* dx) const {
    double a = std::numeric_limits<double>::infinity();
    for (Index i = 0; i < dim; ++i)
      if (dx[i] < 0) a = std::min(a, -x[i] / dx[i]);
    return a;
  }
};

}  // namespace detail
}  // namespace coneflow
