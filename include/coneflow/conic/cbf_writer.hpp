// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Writer of a ConicProblem in the Conic Benchmark Format (CBF, version 3), so external solvers
/// (MOSEK, CVXOPT via a converter, ...) can solve the very same problem.
///
/// Layout of the written file: all our variables are free scalars (`VAR n 1 / F n`); every
/// non-PSD cone of ours becomes one CON cone line, in our row order, with ACOORD = -A and
/// BCOORD = b (Zero -> L=, Nonnegative -> L+, SecondOrder -> Q, RotatedSecondOrder -> QR); every
/// PSD cone becomes one PSDCON block, in our order, with HCOORD = -smat(A rows), DCOORD = smat(b)
/// (the sqrt(2) of svec undone). The objective is OBJACOORD = q, OBJBCOORD = objective_constant.
///
/// CBF has no quadratic objective, so a nonzero P is written as an epigraph: one extra variable
/// t (the last one, index n) is added to the objective and bounded by a last CON cone
/// QR (t, 1, F x), i.e. 2 t >= |F x|^2 = x'Px with P = F'F. The written problem thus has one extra
/// variable and one extra cone, and the same optimum (with t = 1/2 x'Px).
///
/// Round trip: reading the file back (cbf_reader.hpp) gives exactly the problem written, to the
/// last bit, when P is empty and every PSD cone comes after all other cones (CBF lists CON rows
/// before PSDCON blocks; otherwise the rows come back permuted that way). The BlockStructure is
/// not stored. Doubles are written in the shortest form that reads back exactly; off-diagonal
/// PSD coordinates (a / sqrt(2)) are computed and written with long double precision (21 digits)
/// so that the reader's sqrt(2) * v restores a exactly.

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <numeric>
#include <ostream>
#include <string>
#include <vector>

#include <Eigen/Eigenvalues>

#include "coneflow/conic/cone.hpp"
#include "coneflow/conic/problem.hpp"
#include "coneflow/core/error.hpp"
#include "coneflow/core/types.hpp"

namespace coneflow {
namespace detail {

/// Shortest decimal form of a double that reads back exactly.
inline std::string cbf_number(double v) {
  char buffer[64];
  const auto r = std::to_chars(buffer, buffer + sizeof buffer, v);
  return std::string(buffer, r.ptr);
}

/// A long double with 21 significant digits (enough for the 64-bit x87 mantissa).
inline std::string cbf_number(long double v) {
  char buffer[96];
  const auto r = std::to_chars(buffer, buffer + sizeof buffer, v, std::chars_format::general, 21);
  return std::string(buffer, r.ptr);
}

/// Appends the parts (integers, strings, characters) to `s`; faster than a stream per line.
inline void cbf_put(std::string& s, long long v) {
  char buffer[24];
  const auto r = std::to_chars(buffer, buffer + sizeof buffer, v);
  s.append(buffer, r.ptr);
}
inline void cbf_put(std::string& s, int v) { cbf_put(s, static_cast<long long>(v)); }
inline void cbf_put(std::string& s, const std::string& v) { s += v; }
inline void cbf_put(std::string& s, const char* v) { s += v; }
inline void cbf_put(std::string& s, char v) { s += v; }
template <class... Parts>
void cbf_line(std::string& s, const Parts&... parts) {
  (cbf_put(s, parts), ...);
}

/// Buffered text output: lines are assembled in a small string handed to the stream in chunks.
class CbfOut {
 public:
  explicit CbfOut(std::ostream& out) : out_(out) { buffer_.reserve(1 << 16); }
  template <class... Parts>
  void put(const Parts&... parts) {
    cbf_line(buffer_, parts...);
    if (buffer_.size() >= (1 << 16)) flush();
  }
  void flush() {
    out_.write(buffer_.data(), static_cast<std::streamsize>(buffer_.size()));
    buffer_.clear();
  }

 private:
  std::ostream& out_;
  std::string buffer_;
};

/// Value to write for svec entry `a` at matrix coordinate (k, l): a itself on the diagonal,
/// a / sqrt(2) off it.
inline std::string cbf_matrix_value(double a, Index k, Index l) {
  if (k == l) return cbf_number(a);
  return cbf_number(static_cast<long double>(a) / std::sqrt(2.0L));
}

/// Factor of the quadratic objective: rows of F with P = F'F (P given by its upper triangle).
///
/// P is split into the connected components of its sparsity graph and each component is
/// factored by a dense symmetric eigensolver, P_c = V diag(lambda) V', F_c = diag(sqrt lambda) V'
/// (eigenvalues <= 1e-14 max|lambda| dropped), so a block-diagonal P (one small block per finite
/// element) costs a sum of small eigenproblems. A component costs O(size^3).
/// @param P      n x n, upper triangle
/// @param rows   receives the number of rows of F
/// @return       the entries of F (rows x n)
/// @throws Error if a component has an eigenvalue below -1e-8 max|lambda| (P not PSD)
inline std::vector<Triplet> quadratic_factor(const SparseMatrix& P, Index& rows) {
  const Index n = static_cast<Index>(P.cols());
  std::vector<Index> parent(static_cast<std::size_t>(n));
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](Index i) {
    while (parent[i] != i) i = parent[i] = parent[parent[i]];
    return i;
  };
  std::vector<char> used(static_cast<std::size_t>(n), 0);
  for (Index c = 0; c < P.outerSize(); ++c)
    for (SparseMatrix::InnerIterator it(P, c); it; ++it) {
      if (it.value() == 0) continue;
      used[it.row()] = used[it.col()] = 1;
      const Index a = find(static_cast<Index>(it.row())), b = find(static_cast<Index>(it.col()));
      if (a != b) parent[std::max(a, b)] = std::min(a, b);  // root = smallest index
    }
  // Members of each component, in increasing variable order, components by smallest member.
  std::vector<Index> root_of(static_cast<std::size_t>(n)), order;
  for (Index i = 0; i < n; ++i)
    if (used[i]) root_of[i] = find(i), order.push_back(i);
  std::stable_sort(order.begin(), order.end(),
                   [&](Index x, Index y) { return root_of[x] < root_of[y]; });
  std::vector<Index> local(static_cast<std::size_t>(n), -1);
  std::vector<Triplet> f;
  rows = 0;
  for (std::size_t start = 0; start < order.size();) {
    std::size_t end = start;
    while (end < order.size() && root_of[order[end]] == root_of[order[start]]) ++end;
    const Index size = static_cast<Index>(end - start);
    for (Index a = 0; a < size; ++a) local[order[start + a]] = a;
    Matrix m = Matrix::Zero(size, size);
    for (Index a = 0; a < size; ++a) {
      const Index col = order[start + a];
      for (SparseMatrix::InnerIterator it(P, col); it; ++it) {
        if (it.row() > it.col() || it.value() == 0) continue;
        const Index b = local[it.row()];
        m(b, a) += it.value();
        if (b != a) m(a, b) += it.value();
      }
    }
    Vector lambda;
    Matrix v;
    if (size == 1) {
      lambda = m.col(0);
      v = Matrix::Ones(1, 1);
    } else {
      Eigen::SelfAdjointEigenSolver<Matrix> eig(m);
      if (eig.info() != Eigen::Success)
        throw Error(concat("write_cbf: the eigensolver failed on the block of P holding variable ",
                           order[start], " (", size, " variables)"));
      lambda = eig.eigenvalues();
      v = eig.eigenvectors();
    }
    const double scale = lambda.cwiseAbs().maxCoeff();
    if (lambda.minCoeff() < -1e-8 * scale)
      throw Error(concat("write_cbf: P is not positive semidefinite: its block holding variable ",
                         order[start], " (", size, " variables) has eigenvalue ",
                         lambda.minCoeff(), " (largest magnitude ", scale, ")"));
    for (Index k = 0; k < size; ++k) {
      if (!(lambda[k] > 1e-14 * scale)) continue;
      const double root = std::sqrt(lambda[k]);
      for (Index a = 0; a < size; ++a)
        if (v(a, k) != 0) f.emplace_back(rows, order[start + a], root * v(a, k));
      ++rows;
    }
    start = end;
  }
  return f;
}

}  // namespace detail

/// Writes a problem in CBF (version 3); see the file comment for the layout and the epigraph of
/// a quadratic objective.
/// @throws Error if the problem is invalid (ConicProblem::validate), P is not PSD, or the stream
///         fails
inline void write_cbf(const ConicProblem& problem, std::ostream& out) {
  problem.validate();
  const Index n = problem.variables();
  Index f_rows = 0;
  const std::vector<Triplet> f =
      problem.P.nonZeros() > 0 ? detail::quadratic_factor(problem.P, f_rows) : std::vector<Triplet>{};
  const bool epigraph = f_rows > 0;
  const Index n_out = n + (epigraph ? 1 : 0);

  // Where each of our rows goes: CON row, or (PSDCON block, k, l).
  struct Place {
    Index con = -1, block = -1, k = 0, l = 0;
  };
  std::vector<Place> place(static_cast<std::size_t>(problem.rows()));
  std::vector<const ConeSpec*> scalar_cones, psd_cones;
  Index row = 0, con_rows = 0;
  for (const ConeSpec& cone : problem.cones) {
    if (cone.kind == ConeKind::PositiveSemidefinite) {
      const Index block = static_cast<Index>(psd_cones.size());
      for (Index l = 0; l < cone.dim; ++l)
        for (Index k = l; k < cone.dim; ++k) place[row + svec_index(cone.dim, k, l)] = {-1, block, k, l};
      row += cone.rows();
      psd_cones.push_back(&cone);
    } else {
      for (Index t = 0; t < cone.dim; ++t) place[row++].con = con_rows++;
      scalar_cones.push_back(&cone);
    }
  }
  const Index total_con_rows = con_rows + (epigraph ? 2 + f_rows : 0);

  // CBF puts each section's entry count before its entries: count first, then stream the
  // entries through a small buffer, so no copy of the whole file is held in memory.
  long long n_acoord = 0, n_hcoord = 0, n_bcoord = 0, n_dcoord = 0, n_obj = 0;
  for (Index j = 0; j < problem.A.outerSize(); ++j)
    for (SparseMatrix::InnerIterator it(problem.A, j); it; ++it)
      if (it.value() != 0) ++(place[it.row()].con >= 0 ? n_acoord : n_hcoord);
  for (Index i = 0; i < problem.rows(); ++i)
    if (problem.b[i] != 0) ++(place[i].con >= 0 ? n_bcoord : n_dcoord);
  for (Index j = 0; j < n; ++j) n_obj += problem.q[j] != 0;
  if (epigraph) {
    n_acoord += 1 + static_cast<long long>(f.size());
    n_bcoord += 1;
    n_obj += 1;
  }

  detail::CbfOut w(out);
  w.put("# Conic Benchmark Format, written by coneflow\n");
  if (epigraph)
    w.put("# variable ", n, " is the epigraph t >= 1/2 x'Px of the quadratic objective\n");
  w.put("VER\n3\n\nOBJSENSE\nMIN\n\n");
  if (n_out > 0) w.put("VAR\n", n_out, " 1\nF ", n_out, "\n\n");
  if (!psd_cones.empty()) {
    w.put("PSDCON\n", static_cast<long long>(psd_cones.size()), '\n');
    for (const ConeSpec* c : psd_cones) w.put(c->dim, '\n');
    w.put('\n');
  }
  if (total_con_rows > 0) {
    w.put("CON\n", total_con_rows, ' ',
          static_cast<long long>(scalar_cones.size()) + (epigraph ? 1 : 0), '\n');
    for (const ConeSpec* c : scalar_cones) {
      const char* name = c->kind == ConeKind::Zero          ? "L="
                         : c->kind == ConeKind::Nonnegative ? "L+"
                         : c->kind == ConeKind::SecondOrder ? "Q"
                                                            : "QR";
      w.put(name, ' ', c->dim, '\n');
    }
    if (epigraph) w.put("QR ", 2 + f_rows, '\n');
    w.put('\n');
  }
  if (n_obj > 0) {
    w.put("OBJACOORD\n", n_obj, '\n');
    for (Index j = 0; j < n; ++j)
      if (problem.q[j] != 0) w.put(j, ' ', detail::cbf_number(problem.q[j]), '\n');
    if (epigraph) w.put(n, " 1\n");
    w.put('\n');
  }
  if (problem.objective_constant != 0)
    w.put("OBJBCOORD\n", detail::cbf_number(problem.objective_constant), "\n\n");
  if (n_acoord > 0) {
    w.put("ACOORD\n", n_acoord, '\n');
    for (Index j = 0; j < problem.A.outerSize(); ++j)
      for (SparseMatrix::InnerIterator it(problem.A, j); it; ++it) {
        const Place& p = place[it.row()];
        if (it.value() != 0 && p.con >= 0)
          w.put(p.con, ' ', j, ' ', detail::cbf_number(-it.value()), '\n');
      }
    if (epigraph) {
      // QR (t, 1, F x) as CBF rows g = (t, 1, F x): t's coefficient, a constant 1, then F.
      w.put(con_rows, ' ', n, " 1\n");
      for (const Triplet& t : f)
        w.put(con_rows + 2 + t.row(), ' ', t.col(), ' ', detail::cbf_number(t.value()), '\n');
    }
    w.put('\n');
  }
  if (n_bcoord > 0) {
    w.put("BCOORD\n", n_bcoord, '\n');
    for (Index i = 0; i < problem.rows(); ++i)
      if (problem.b[i] != 0 && place[i].con >= 0)
        w.put(place[i].con, ' ', detail::cbf_number(problem.b[i]), '\n');
    if (epigraph) w.put(con_rows + 1, " 1\n");
    w.put('\n');
  }
  if (n_hcoord > 0) {
    w.put("HCOORD\n", n_hcoord, '\n');
    for (Index j = 0; j < problem.A.outerSize(); ++j)
      for (SparseMatrix::InnerIterator it(problem.A, j); it; ++it) {
        const Place& p = place[it.row()];
        if (it.value() != 0 && p.con < 0)
          w.put(p.block, ' ', j, ' ', p.k, ' ', p.l, ' ',
                detail::cbf_matrix_value(-it.value(), p.k, p.l), '\n');
      }
    w.put('\n');
  }
  if (n_dcoord > 0) {
    w.put("DCOORD\n", n_dcoord, '\n');
    for (Index i = 0; i < problem.rows(); ++i) {
      const Place& p = place[i];
      if (problem.b[i] != 0 && p.con < 0)
        w.put(p.block, ' ', p.k, ' ', p.l, ' ', detail::cbf_matrix_value(problem.b[i], p.k, p.l),
              '\n');
    }
    w.put('\n');
  }
  w.flush();
  out.flush();
  if (!out) throw Error("write_cbf: the output stream failed");
}

/// Writes a problem to a CBF file atomically: to `path + ".tmp"`, then renamed onto `path`, so
/// `path` never holds half a problem.
/// @throws Error as write_cbf(problem, stream), or naming the path if it cannot be written
inline void write_cbf(const ConicProblem& problem, const std::string& path) {
  const std::string temp = path + ".tmp";
  {
    std::ofstream out(temp, std::ios::binary | std::ios::trunc);
    if (!out) throw Error(detail::concat("write_cbf: cannot open '", temp, "' for writing"));
    try {
      write_cbf(problem, out);
    } catch (...) {
      out.close();
      std::remove(temp.c_str());
      throw;
    }
    out.close();
    if (!out) {
      std::remove(temp.c_str());
      throw Error(detail::concat("write_cbf: writing '", temp, "' failed"));
    }
  }
  if (std::rename(temp.c_str(), path.c_str()) != 0) {
    std::remove(temp.c_str());
    throw Error(detail::concat("write_cbf: cannot rename '", temp, "' to '", path, "'"));
  }
}

}  // namespace coneflow
