// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// The cone of positive semidefinite n x n matrices in svec form, with its Nesterov-Todd scaling.

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>

#include "coneflow/conic/cone.hpp"
#include "coneflow/core/types.hpp"

namespace coneflow {
namespace detail {

/// Interior-point operations on the PSD cone of order n, rows [offset, offset + n(n+1)/2) in the
/// svec order of conic/cone.hpp. NT scaling: with S = L_s L_s', Z = L_z L_z' and the SVD
/// L_z' L_s = U Lambda V', R = L_s V Lambda^{-1/2} gives R' Z R = R^{-1} S R^{-T} = Lambda, so
/// W(X) = R' X R, W^{-T}(X) = R^{-1} X R^{-T}, lambda = svec(Lambda) (diagonal).
/// Meant for small orders (Mohr-Coulomb uses n = 3): every operation is dense. Orders up to
/// kStackOrder work in matrices on the stack, so the interior-point loop allocates nothing for
/// them; larger orders (a CBF file's PSD cone) use heap matrices.
struct PsdCone {
  static constexpr int kStackOrder = 6;
  using StackMatrix =
      Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor, kStackOrder, kStackOrder>;

 private:
  // Calls f(M()) with M = Matrix3d for order 3 (Mohr-Coulomb's cones: fixed-size,
  // unrolled kernels), StackMatrix for the other orders up to kStackOrder, Matrix above: the
  // operations below are written once for all three.
  template <class F>
  decltype(auto) with_matrix_type(F&& f) const {
    if (n == 3) return f(Eigen::Matrix3d());
    return n <= kStackOrder ? f(StackMatrix()) : f(Matrix());
  }

 public:
  Index offset = 0;
  Index n = 0;
  Index rows = 0;
  Matrix R, Rinv;
  Vector lambda_diag;  // eigenvalues Lambda
  Vector lambda;       // svec(Lambda)

  PsdCone(Index off, Index order)
      : offset(off), n(order), rows(order * (order + 1) / 2), R(order, order),
        Rinv(order, order), lambda_diag(order), lambda(rows) {}

  double degree() const { return static_cast<double>(n); }
  double margin(const double* s) const {
    return with_matrix_type([&](auto proto) {
      using M = decltype(proto);
      Eigen::SelfAdjointEigenSolver<M> eig(unpack<M>(s), Eigen::EigenvaluesOnly);
      return eig.eigenvalues()(0);
    });
  }
  void add_identity(double* s, double a) const {
    for (Index i = 0; i < n; ++i) s[svec_index(n, i, i)] += a;
  }
  void identity(double* e) const {
    for (Index i = 0; i < rows; ++i) e[i] = 0;
    add_identity(e, 1);
  }

  bool update_scaling(const double* s, const double* z) {
    return with_matrix_type([&](auto proto) {
      using M = decltype(proto);
      using V = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, M::MaxRowsAtCompileTime, 1>;
      Eigen::LLT<M> ls(unpack<M>(s)), lz(unpack<M>(z));
      if (ls.info() != Eigen::Success || lz.info() != Eigen::Success) return false;
      const M Ls = ls.matrixL(), Lz = lz.matrixL();
      const M LzLs = Lz.transpose() * Ls;
      Eigen::JacobiSVD<M> svd(LzLs, Eigen::ComputeFullU | Eigen::ComputeFullV);
      lambda_diag = svd.singularValues();
      if (!(lambda_diag.minCoeff() > 0)) return false;
      const V inv_sqrt = svd.singularValues().cwiseSqrt().cwiseInverse();
      const M LsV = Ls * svd.matrixV();
      R = LsV * inv_sqrt.asDiagonal();
      // R^{-1} = Lambda^{-1/2} U' Lz' (from R' Z R = Lambda).
      const M ULz = svd.matrixU().transpose() * Lz.transpose();
      Rinv = inv_sqrt.asDiagonal() * ULz;
      for (Index i = 0; i < rows; ++i) lambda[i] = 0;
      for (Index i = 0; i < n; ++i) lambda[svec_index(n, i, i)] = lambda_diag[i];
      return R.allFinite() && Rinv.allFinite();
    });
  }

  void set_identity_scaling() {
    R.setIdentity();
    Rinv.setIdentity();
    lambda_diag.setOnes();
    for (Index i = 0; i < rows; ++i) lambda[i] = 0;
    for (Index i = 0; i < n; ++i) lambda[svec_index(n, i, i)] = 1;
  }

  // H = W'W: X -> R R' X R R'. Built column by column from the svec basis: column k is
  // svec(RR' E_k RR') for the k-th basis matrix E_k (entry (i, j) and its mirror).
  template <class Block>
  void hessian(Block&& H) const {
    with_matrix_type([&](auto proto) {
      using M = decltype(proto);
      const M r = R;
      const M RRt = r * r.transpose();
      const double r2 = std::sqrt(2.0);
      for (Index j = 0; j < n; ++j)
        for (Index i = j; i < n; ++i) {
          // RR' E RR' with E = e_i e_j' + e_j e_i' (scaled) is a sum of two outer products.
          const double w = i == j ? 1.0 : 1.0 / r2;
          M X = w * RRt.col(i) * RRt.col(j).transpose();
          if (i != j) X += w * RRt.col(j) * RRt.col(i).transpose();
          pack(X, H.col(svec_index(n, i, j)));
        }
    });
  }
  void mul_w(const double* x, double* y) const { congruence(R, x, y, true); }
  void mul_wt(const double* x, double* y) const { congruence(R, x, y, false); }
  void mul_winv(const double* x, double* y) const { congruence(Rinv, x, y, true); }
  void mul_winvt(const double* x, double* y) const { congruence(Rinv, x, y, false); }
  /// Jordan product (XY + YX)/2.
  void circ(const double* x, const double* y, double* out) const {
    with_matrix_type([&](auto proto) {
      using M = decltype(proto);
      const M X = unpack<M>(x), Y = unpack<M>(y);
      M XY = X * Y;
      const M sym = 0.5 * (XY + XY.transpose());  // YX = (XY)' for symmetric X, Y
      pack(sym, out);
    });
  }
  /// Solves (Lambda U + U Lambda)/2 = D for the diagonal Lambda of the current scaling.
  void lambda_inv_circ(const double* d, double* u) const {
    with_matrix_type([&](auto proto) {
      using M = decltype(proto);
      M D = unpack<M>(d);
      for (Index j = 0; j < n; ++j)
        for (Index i = 0; i < n; ++i) D(i, j) *= 2 / (lambda_diag[i] + lambda_diag[j]);
      pack(D, u);
    });
  }
  /// Largest alpha with X + alpha dX PSD, for X positive definite.
  double step_length(const double* x, const double* dx) const {
    return with_matrix_type([&](auto proto) {
      using M = decltype(proto);
      Eigen::LLT<M> lx(unpack<M>(x));
      if (lx.info() != Eigen::Success) return 0.0;
      M Md = unpack<M>(dx);
      // L^{-1} dX L^{-T}
      lx.matrixL().solveInPlace(Md);
      M Mt = Md.transpose();
      lx.matrixL().solveInPlace(Mt);
      const M sym = 0.5 * (Mt + Mt.transpose());
      Eigen::SelfAdjointEigenSolver<M> eig(sym, Eigen::EigenvaluesOnly);
      const double lmin = eig.eigenvalues()(0);
      return lmin < 0 ? -1 / lmin : std::numeric_limits<double>::infinity();
    });
  }

 private:
  template <class M>
  M unpack(const double* x) const {
    M X(n, n);
    const double r2 = std::sqrt(2.0);
    for (Index j = 0; j < n; ++j)
      for (Index i = j; i < n; ++i) {
        const double v = x[svec_index(n, i, j)];
        X(i, j) = X(j, i) = i == j ? v : v / r2;
      }
    return X;
  }
  // svec(X) into x[0..rows): a double* or a column of a matrix block.
  template <class M, class Out>
  void pack(const M& X, Out&& x) const {
    const double r2 = std::sqrt(2.0);
    for (Index j = 0; j < n; ++j)
      for (Index i = j; i < n; ++i)
        x[svec_index(n, i, j)] = i == j ? X(i, j) : r2 * 0.5 * (X(i, j) + X(j, i));
  }
  // y = svec(T' X T) (transpose_left) or svec(T X T') for X = smat(x).
  void congruence(const Matrix& T, const double* x, double* y, bool transpose_left) const {
    with_matrix_type([&](auto proto) {
      using M = decltype(proto);
      const M t = T, X = unpack<M>(x);
      M TX, Y;
      if (transpose_left) {
        TX.noalias() = t.transpose() * X;
        Y.noalias() = TX * t;
      } else {
        TX.noalias() = t * X;
        Y.noalias() = TX * t.transpose();
      }
      pack(Y, y);
    });
  }
};

}  // namespace detail
}  // namespace coneflow
