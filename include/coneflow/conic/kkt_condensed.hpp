#pragma once
/// @file
/// The condensed Newton-system solver for block-separable problems (design.md §3).

#include <Eigen/Cholesky>
#include <algorithm>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "coneflow/conic/cone_product.hpp"
#include "coneflow/conic/problem.hpp"
#include "coneflow/conic/settings.hpp"
#include "coneflow/core/error.hpp"
#include "coneflow/core/timer.hpp"
#include "coneflow/core/types.hpp"
#include "coneflow/linalg/page_buffer.hpp"
#ifdef _OPENMP
#include <omp.h>
#endif

namespace coneflow {
namespace detail {

/// Calls f(std::integral_constant<int, N>) with N = n for the block sizes of the common elements
/// (P2P1: 24 stresses, 30 inertia variables), Eigen::Dynamic otherwise: fixed-size Eigen kernels
/// unroll and vectorise the small per-block solves and products, dynamic ones run at ~0.6 GFlop/s.
template <class F>
void dispatch_block_size(Index n, F&& f) {
  switch (n) {
    case 24: f(std::integral_constant<int, 24>{}); break;
    case 30: f(std::integral_constant<int, 30>{}); break;
    default: f(std::integral_constant<int, Eigen::Dynamic>{}); break;
  }
}

/// A column-major rows x cols matrix in storage owned elsewhere (a block's slice of the
/// CondensedKkt's PageBuffer): the small per-block matrices share one buffer instead of one heap
/// allocation each. data(), rows(), cols() and (i, j) as for Matrix; map() for Eigen expressions.
struct DenseView {
  double* ptr = nullptr;
  Index r = 0, c = 0;
  double* data() const { return ptr; }
  Index rows() const { return r; }
  Index cols() const { return c; }
  double& operator()(Index i, Index j) const { return ptr[i + static_cast<std::ptrdiff_t>(j) * r]; }
  Eigen::Map<Matrix> map() const { return Eigen::Map<Matrix>(ptr, r, c); }
};

/// n x n lower Cholesky factor stored in `L` (a Matrix or DenseView, n x n), viewed with size N.
template <int N, class M>
Eigen::Map<const Eigen::Matrix<double, N, N>> fixed_square(const M& L) {
  return Eigen::Map<const Eigen::Matrix<double, N, N>>(L.data(), L.rows(), L.cols());
}

/// r x n matrix `A` (a Matrix or DenseView) viewed with N columns.
template <int N, class M>
Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, N>> fixed_cols(const M& A) {
  return Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, N>>(A.data(), A.rows(), A.cols());
}

/// Adds E Q^{-1} E' (Q = L L', L lower n x n, E ne x n) into S's lower-triangle value slots
/// `slots` (column-major over the ne x ne lower triangle) of `sv`, atomically: X = L^{-1} E',
/// X'X. `X` (>= n x ne) and `M` (>= ne x ne) are the caller's per-thread scratch.
template <int N>
void add_gram(const DenseView& L, const DenseView& E, const std::vector<Index>& slots, Matrix& X,
              Matrix& M, double* sv) {
  const Index n = L.rows(), ne = E.rows();
  if (ne == 0 || n == 0) return;
  auto Xb = X.topLeftCorner(n, ne);
  Xb = E.map().transpose();
  fixed_square<N>(L).template triangularView<Eigen::Lower>().solveInPlace(Xb);
  auto Mb = M.topLeftCorner(ne, ne);
  Mb.template triangularView<Eigen::Lower>().setZero();
  Mb.template selfadjointView<Eigen::Lower>().rankUpdate(Xb.transpose());
  std::size_t s = 0;
  for (Index jj = 0; jj < ne; ++jj)
    for (Index ii = jj; ii < ne; ++ii) {
      const double v = Mb(ii, jj);
#pragma omp atomic
      sv[slots[s]] += v;
      ++s;
    }
}

/// Solves L L' t = t in place (L lower n x n, viewed with size N).
template <int N, class V>
void solve_cholesky(const DenseView& L, V&& t) {
  if (L.rows() == 0) return;
  const auto Lf = fixed_square<N>(L);
  Lf.template triangularView<Eigen::Lower>().solveInPlace(t);
  Lf.transpose().template triangularView<Eigen::Upper>().solveInPlace(t);
}

/// Solves (a regularised) [P, A'; A, -H] [x; z] = [rx; rz] for a problem whose variables and cone
/// rows split into blocks (BlockStructure) and whose only coupling rows are the leading equality
/// rows E. Per block k, with G_k its cone rows and E_k its columns of the equality rows:
///   Q_k = P_k + G_k' (H_k + dI)^{-1} G_k + d min(1, diag)          (dense, SPD)
///   S   = sum_k E_k Q_k^{-1} E_k' + d min(1, diag)                 (sparse SPD, the only global matrix)
/// S is factored by the LinearBackend; everything else is dense per-block work, done in parallel.
template <class Backend>
class CondensedKkt {
 public:
  static constexpr const char* name = "condensed";

  /// Checks that P, A and the cones really have the structure `blocks` claims; throws Error.
  static void check_structure(const SparseMatrix& P_full, const SparseMatrix& A,
                              const std::vector<ConeSpec>& cones, const BlockStructure& blocks) {
    const Index n = static_cast<Index>(A.cols()), m = static_cast<Index>(A.rows());
    const Index nb = blocks.blocks();
    if (nb < 1 || blocks.row_offsets.size() != blocks.variable_offsets.size())
      throw Error(detail::concat("BlockStructure: variable_offsets has ",
                                 blocks.variable_offsets.size(), " entries and row_offsets ",
                                 blocks.row_offsets.size(), ": both must have blocks()+1 >= 2"));
    const Index nglob = blocks.global_variables;
    if (nglob < 0 || nglob > n)
      throw Error(detail::concat("BlockStructure.global_variables = ", nglob, ": it must be in 0..", n));
    if (blocks.variable_offsets.front() != 0 || blocks.variable_offsets.back() != n - nglob)
      throw Error(detail::concat("BlockStructure.variable_offsets runs from ",
                                 blocks.variable_offsets.front(), " to ",
                                 blocks.variable_offsets.back(), ": it must run from 0 to ",
                                 n - nglob, " (variables minus global_variables)"));
    if (blocks.global_rows < 0 || blocks.row_offsets.front() != blocks.global_rows ||
        blocks.row_offsets.back() != m)
      throw Error(detail::concat("BlockStructure.row_offsets runs from ",
                                 blocks.row_offsets.front(), " to ", blocks.row_offsets.back(),
                                 ": it must run from global_rows = ", blocks.global_rows,
                                 " to the row count ", m));
    for (Index k = 0; k < nb; ++k) {
      if (blocks.variable_offsets[k + 1] <= blocks.variable_offsets[k] ||
          blocks.row_offsets[k + 1] < blocks.row_offsets[k])
        throw Error(detail::concat("BlockStructure: block ", k,
                                   " has a non-increasing offset; each block needs >= 1 variable"));
    }
    std::vector<Index> block_of_var(static_cast<std::size_t>(n), -1);
    for (Index k = 0; k < nb; ++k)
      for (Index j = blocks.variable_offsets[k]; j < blocks.variable_offsets[k + 1]; ++j)
        block_of_var[static_cast<std::size_t>(j)] = k;
    auto block_of_row = [&](Index i) {
      return static_cast<Index>(std::upper_bound(blocks.row_offsets.begin(),
                                                 blocks.row_offsets.end(), i) -
                                blocks.row_offsets.begin()) - 1;
    };
    Index offset = 0;
    for (std::size_t c = 0; c < cones.size(); ++c) {
      const Index r = cones[c].rows();
      const bool global = offset < blocks.global_rows;
      if (global && (cones[c].kind != ConeKind::Zero || offset + r > blocks.global_rows))
        throw Error(detail::concat("BlockStructure: cone ", c, " (", to_string(cones[c].kind),
                                   ", rows ", offset, "..", offset + r - 1,
                                   ") overlaps the global rows 0..", blocks.global_rows - 1,
                                   ", which must be zero cones only"));
      if (!global) {
        if (cones[c].kind == ConeKind::Zero)
          throw Error(detail::concat("BlockStructure: cone ", c, " is a zero cone inside block ",
                                     block_of_row(offset),
                                     ": equalities must be among the global rows"));
        if (r > 0 && block_of_row(offset) != block_of_row(offset + r - 1))
          throw Error(detail::concat("BlockStructure: cone ", c, " (rows ", offset, "..",
                                     offset + r - 1, ") straddles two blocks"));
      }
      offset += r;
    }
    for (Index j = n - nglob; j < n; ++j) {
      for (SparseMatrix::InnerIterator e(A, j); e; ++e)
        if (e.row() >= blocks.global_rows)
          throw Error(detail::concat("BlockStructure: global variable ", j, " has A(", e.row(),
                                     ", ", j, ") outside the global rows"));
      for (SparseMatrix::InnerIterator e(P_full, j); e; ++e)
        if (e.value() != 0)
          throw Error(detail::concat("BlockStructure: P(", e.row(), ", ", j,
                                     ") touches global variable ", j, ": P must be zero there"));
    }
    for (Index j = 0; j < n - nglob; ++j) {
      for (SparseMatrix::InnerIterator e(A, j); e; ++e)
        if (e.row() >= blocks.global_rows && block_of_row(e.row()) != block_of_var[static_cast<std::size_t>(j)])
          throw Error(detail::concat("BlockStructure: A(", e.row(), ", ", j, ") couples row block ",
                                     block_of_row(e.row()), " with variable block ",
                                     block_of_var[static_cast<std::size_t>(j)]));
      for (SparseMatrix::InnerIterator e(P_full, j); e; ++e)
        if (e.value() != 0 &&
            block_of_var[static_cast<std::size_t>(e.row())] != block_of_var[static_cast<std::size_t>(j)])
          throw Error(detail::concat("BlockStructure: P(", e.row(), ", ", j,
                                     ") couples two blocks: P must be block diagonal"));
    }
  }

  void setup(const SparseMatrix& P, const SparseMatrix& A, ConeProduct& cones,
             const BlockStructure& structure) {
    cones_ = &cones;
    ng_ = structure.global_rows;
    const Index nb = structure.blocks();
    blocks_.assign(static_cast<std::size_t>(nb), Block{});
    Index max_nv = 0, max_nr = 0, max_ne = 0;
    std::size_t arena_size = 0;
    for (Index k = 0; k < nb; ++k) {
      Block& b = blocks_[static_cast<std::size_t>(k)];
      b.v0 = structure.variable_offsets[k];
      b.nv = structure.variable_offsets[k + 1] - b.v0;
      b.r0 = structure.row_offsets[k];
      b.nr = structure.row_offsets[k + 1] - b.r0;
      // Cone-coupled variables (a cone row touches them) and free ones. When P does not couple
      // the two sets, Q_k = diag(Q_c, Q_f) with Q_f = P_f + reg constant in the solve: only Q_c
      // changes with the scaling (for the PFEM step: 24 stresses vs 30 inertia variables).
      std::vector<char> coupled(static_cast<std::size_t>(b.nv), 0);
      for (Index j = 0; j < b.nv; ++j) {
        for (SparseMatrix::InnerIterator e(A, b.v0 + j); e; ++e) {
          if (e.row() < ng_) {
            b.global_rows.push_back(e.row());
          } else if (e.value() != 0) {
            coupled[static_cast<std::size_t>(j)] = 1;
          }
        }
      }
      bool separable = true;
      for (Index j = 0; j < b.nv && separable; ++j)
        for (SparseMatrix::InnerIterator e(P, b.v0 + j); e; ++e)
          if (e.value() != 0 && coupled[static_cast<std::size_t>(e.row() - b.v0)] !=
                                    coupled[static_cast<std::size_t>(j)]) {
            separable = false;
            break;
          }
      for (Index j = 0; j < b.nv; ++j)
        (!separable || coupled[static_cast<std::size_t>(j)] ? b.cvar : b.fvar).push_back(j);
      std::sort(b.global_rows.begin(), b.global_rows.end());
      b.global_rows.erase(std::unique(b.global_rows.begin(), b.global_rows.end()),
                          b.global_rows.end());
      const Index nc = static_cast<Index>(b.cvar.size()), nf = static_cast<Index>(b.fvar.size());
      const Index ne = static_cast<Index>(b.global_rows.size());
      const std::size_t need =
          static_cast<std::size_t>(2 * nc * nc + 2 * nf * nf + 2 * b.nr * nc + ne * (nc + nf));
      b.arena_offset = arena_size;
      arena_size += need;
      max_nv = std::max(max_nv, b.nv);
      max_nr = std::max(max_nr, b.nr);
      max_ne = std::max(max_ne, ne);
    }
    // The blocks' dense matrices, zero-initialised, in one buffer (PageBuffer: fresh pages are
    // the cost of this setup, not the arithmetic), filled from P and A.
    arena_.allocate(arena_size);
    std::vector<Index> local;
    std::vector<char> in_c;
    for (Index k = 0; k < nb; ++k) {
      Block& b = blocks_[static_cast<std::size_t>(k)];
      const Index nc = static_cast<Index>(b.cvar.size()), nf = static_cast<Index>(b.fvar.size());
      const Index ne = static_cast<Index>(b.global_rows.size());
      double* at = arena_.data() + b.arena_offset;
      auto take = [&at](Index rows, Index cols) {
        DenseView v{at, rows, cols};
        at += static_cast<std::ptrdiff_t>(rows) * cols;
        return v;
      };
      b.Pc = take(nc, nc);
      b.Pf = take(nf, nf);
      b.G = take(b.nr, nc);
      b.V = take(b.nr, nc);
      b.Ec = take(ne, nc);
      b.Ef = take(ne, nf);
      b.Lc = take(nc, nc);
      b.Lf = take(nf, nf);
      local.assign(static_cast<std::size_t>(b.nv), 0);
      in_c.assign(static_cast<std::size_t>(b.nv), 0);
      for (Index i = 0; i < nc; ++i) {
        local[static_cast<std::size_t>(b.cvar[static_cast<std::size_t>(i)])] = i;
        in_c[static_cast<std::size_t>(b.cvar[static_cast<std::size_t>(i)])] = 1;
      }
      for (Index i = 0; i < nf; ++i)
        local[static_cast<std::size_t>(b.fvar[static_cast<std::size_t>(i)])] = i;
      for (Index j = 0; j < b.nv; ++j) {
        const bool cj = in_c[static_cast<std::size_t>(j)];
        const Index lj = local[static_cast<std::size_t>(j)];
        for (SparseMatrix::InnerIterator e(P, b.v0 + j); e; ++e) {
          const Index li = local[static_cast<std::size_t>(e.row() - b.v0)];
          (cj ? b.Pc : b.Pf)(li, lj) = e.value();
        }
        for (SparseMatrix::InnerIterator e(A, b.v0 + j); e; ++e) {
          if (e.row() < ng_) {
            const Index g = static_cast<Index>(
                std::lower_bound(b.global_rows.begin(), b.global_rows.end(), e.row()) -
                b.global_rows.begin());
            (cj ? b.Ec : b.Ef)(g, lj) = e.value();
          } else {
            b.G(e.row() - b.r0, lj) = e.value();  // cj holds: only coupled columns have cone rows
          }
        }
      }
    }
    // Border: the global variables' columns on the equality rows (dense, few columns).
    n_ = static_cast<Index>(A.cols());
    nglob_ = structure.global_variables;
    F_ = Matrix::Zero(ng_, nglob_);
    for (Index j = 0; j < nglob_; ++j)
      for (SparseMatrix::InnerIterator e(A, n_ - nglob_ + j); e; ++e) F_(e.row(), j) = e.value();
    // The scaled cones of each block.
    for (const ConeProduct::ConeRef& ref : cones.cone_refs()) {
      const Index k = static_cast<Index>(std::upper_bound(structure.row_offsets.begin(),
                                                          structure.row_offsets.end(), ref.offset) -
                                         structure.row_offsets.begin()) - 1;
      blocks_[static_cast<std::size_t>(k)].cones.push_back(ref);
    }
    // Pattern of S (lower triangle): the union of the blocks' cliques on their equality rows,
    // plus the diagonal; column j's rows are gathered from the blocks touching row j (no
    // triplet list of every clique entry, no sort of it).
    std::vector<Index> row_start(static_cast<std::size_t>(ng_) + 1, 0);
    for (const Block& b : blocks_)
      for (Index r : b.global_rows) ++row_start[static_cast<std::size_t>(r) + 1];
    for (Index i = 0; i < ng_; ++i)
      row_start[static_cast<std::size_t>(i) + 1] += row_start[static_cast<std::size_t>(i)];
    std::vector<Index> row_blocks(static_cast<std::size_t>(row_start.back()));
    {
      std::vector<Index> fill(row_start.begin(), row_start.end() - 1);
      for (Index k = 0; k < nb; ++k)
        for (Index r : blocks_[static_cast<std::size_t>(k)].global_rows)
          row_blocks[static_cast<std::size_t>(fill[static_cast<std::size_t>(r)]++)] = k;
    }
    std::vector<Index> outer(static_cast<std::size_t>(ng_) + 1, 0), inner;
    std::vector<Index> mark(static_cast<std::size_t>(ng_), -1);
    for (Index j = 0; j < ng_; ++j) {
      const std::size_t first = inner.size();
      inner.push_back(j);
      mark[static_cast<std::size_t>(j)] = j;
      const Index p0 = row_start[static_cast<std::size_t>(j)];
      const Index p1 = row_start[static_cast<std::size_t>(j) + 1];
      for (Index p = p0; p < p1; ++p) {
        const Index k = row_blocks[static_cast<std::size_t>(p)];
        const std::vector<Index>& rows = blocks_[static_cast<std::size_t>(k)].global_rows;
        for (auto r = std::upper_bound(rows.begin(), rows.end(), j); r != rows.end(); ++r)
          if (mark[static_cast<std::size_t>(*r)] != j) {
            mark[static_cast<std::size_t>(*r)] = j;
            inner.push_back(*r);
          }
      }
      std::sort(inner.begin() + static_cast<std::ptrdiff_t>(first), inner.end());
      outer[static_cast<std::size_t>(j) + 1] = static_cast<Index>(inner.size());
    }
    S_.resize(ng_, ng_);
    S_.resizeNonZeros(static_cast<Index>(inner.size()));
    std::copy(outer.begin(), outer.end(), S_.outerIndexPtr());
    std::copy(inner.begin(), inner.end(), S_.innerIndexPtr());
    std::fill(S_.valuePtr(), S_.valuePtr() + inner.size(), 0.0);
    diag_slot_.resize(static_cast<std::size_t>(ng_));
    for (Index i = 0; i < ng_; ++i) diag_slot_[static_cast<std::size_t>(i)] = slot(i, i);
    for (Block& b : blocks_) {
      const std::size_t ne = b.global_rows.size();
      b.s_slots.clear();
      b.s_slots.reserve(ne * (ne + 1) / 2);
      for (std::size_t jj = 0; jj < ne; ++jj)
        for (std::size_t ii = jj; ii < ne; ++ii)
          b.s_slots.push_back(slot(b.global_rows[ii], b.global_rows[jj]));
    }
    S0_.assign(static_cast<std::size_t>(S_.nonZeros()), 0.0);
    constant_valid_ = false;
    Index threads = 1;
#ifdef _OPENMP
    threads = std::max(1, omp_get_max_threads());
#endif
    work_.assign(static_cast<std::size_t>(threads), Work{});
    for (Work& w : work_) {
      w.a.resize(max_nv);
      w.b.resize(max_nv);
      w.c.resize(max_nr);
      w.d.resize(max_nr);
      w.e.resize(max_ne);
      w.f.resize(max_nv);
      w.X.resize(max_nv, std::max(max_nv, max_ne));
      w.M.resize(max_ne, max_ne);
    }
    backend_.analyze_pattern(S_);
  }

  bool factor(const ConeProduct& cones, double delta) {
    Timer timer;
    cones_ = &cones;
    int failed = 0;
    // The constant part (free variables): Q_f's Cholesky and E_f Q_f^{-1} E_f' in S, once per delta.
    if (!constant_valid_ || delta != constant_delta_) {
      constant_valid_ = assemble_constant(delta);
      constant_delta_ = delta;
      if (!constant_valid_) {
        assemble_s_ += timer.seconds();
        return false;
      }
    }
    std::copy(S0_.begin(), S0_.end(), S_.valuePtr());
    double* sv = S_.valuePtr();
    const Index nb = static_cast<Index>(blocks_.size());
#pragma omp parallel for schedule(dynamic, 32)
    for (Index k = 0; k < nb; ++k) {
      Block& b = blocks_[static_cast<std::size_t>(k)];
      const Index nc = static_cast<Index>(b.cvar.size());
      if (nc == 0) continue;
      // V = W^{-T} G_k, cone by cone (closed form): G'H^{-1}G = V'V is a Gram matrix, PSD in
      // floating point however ill-conditioned H = W'W is near the cone boundary, where forming
      // H and factoring it squares the condition number and fails (docs/performance.md).
      for (const ConeProduct::ConeRef& ref : b.cones) {
        const Index off = ref.offset - b.r0;
        cones.visit(ref, [&](const auto& c) {
          for (Index j = 0; j < nc; ++j)
            c.mul_winvt(b.G.map().col(j).data() + off, b.V.map().col(j).data() + off);
        });
      }
      // delta, but relative to a diagonal entry below 1: an absolute delta would perturb the
      // small compliance entries of a finite-element block (1e-9 after equilibration) by a
      // large relative amount, while a delta relative to large entries (V'V grows like 1/s
      // near the cone boundary) would swamp the small eigenvalues of an ill-conditioned Q.
      bool ok = false;
      // Fixed-size kernels for the common block sizes (dispatch_block_size): Q_c = P_c + V'V
      // and its Cholesky factor in place, in b.Lc's storage.
      dispatch_block_size(nc, [&](auto size) {
        constexpr int N = decltype(size)::value;
        using Square = Eigen::Matrix<double, N, N>;
        Eigen::Map<Square> Lc(b.Lc.data(), nc, nc);
        for (int attempt = 0; attempt < 2 && !ok; ++attempt) {
          Lc = Eigen::Map<const Square>(b.Pc.data(), nc, nc);
          if (b.nr > 0)
            Lc.template selfadjointView<Eigen::Lower>().rankUpdate(fixed_cols<N>(b.V).transpose());
          double max_diag = 0;
          for (Index i = 0; i < nc; ++i) {
            double& qii = Lc(i, i);
            max_diag = std::max(max_diag, qii);
            qii += delta * (qii > 0 ? std::min(1.0, qii) : 1.0);
          }
          // Fallback: a shift of eps-relative size, only for a block that lost definiteness to
          // round-off (P_c singular on the cone's null space with a rank-deficient V).
          if (attempt == 1) Lc.diagonal().array() += 1e-14 * max_diag + delta;
          Eigen::LLT<Eigen::Ref<Square>> llt(Lc);
          ok = llt.info() == Eigen::Success;
        }
      });
      if (!ok) {
#pragma omp atomic write
        failed = 1;
        continue;
      }
      Work& w = work();
      dispatch_block_size(nc, [&](auto size) {
        add_gram<decltype(size)::value>(b.Lc, b.Ec, b.s_slots, w.X, w.M, sv);
      });
    }
    // The equality block's regularisation, by the same rule as Q's.
    for (Index i = 0; i < ng_; ++i) {
      double& sii = sv[diag_slot_[static_cast<std::size_t>(i)]];
      sii += delta * (sii > 0 ? std::min(1.0, sii) : 1.0);
    }
    assemble_s_ += timer.seconds();
    if (failed) return false;
    timer.restart();
    const bool factored = backend_.factorize(S_);
    if (factored && nglob_ > 0) {
      // Border system T = F' S^{-1} F + delta I for the global variables (P = 0 on them).
      W_ = F_;
      Vector col(ng_);
      for (Index j = 0; j < nglob_; ++j) {
        col = F_.col(j);
        backend_.solve_in_place(col);
        W_.col(j) = col;
      }
      Matrix T = F_.transpose() * W_;
      for (Index j = 0; j < nglob_; ++j) T(j, j) += delta * std::max(1.0, std::abs(T(j, j)));
      T_llt_.compute(T);
      if (T_llt_.info() != Eigen::Success) {
        factor_s_ += timer.seconds();
        return false;
      }
    }
    factor_s_ += timer.seconds();
    return factored;
  }

  /// Solves [P + reg, A'; A, -H] [x; z] = [rx; rz] with the factors of the last factor() call
  /// (H = W'W of the NT scaling, applied through W^{-1} only). No allocation.
  void solve(const Vector& rx, const Vector& rz, Vector& x, Vector& z) {
    const Vector* rxs[1] = {&rx};
    const Vector* rzs[1] = {&rz};
    Vector* xs[1] = {&x};
    Vector* zs[1] = {&z};
    solve_columns(1, rxs, rzs, xs, zs);
  }

  /// Two independent right-hand sides with the same factors, in one pass over the blocks: the
  /// blocks' matrices (tens of MB at 1k elements, more than the caches) are read once for both
  /// columns, each column with exactly the arithmetic of solve() (same results bit for bit).
  void solve(const Vector& rx0, const Vector& rz0, Vector& x0, Vector& z0, const Vector& rx1,
             const Vector& rz1, Vector& x1, Vector& z1) {
    const Vector* rxs[2] = {&rx0, &rx1};
    const Vector* rzs[2] = {&rz0, &rz1};
    Vector* xs[2] = {&x0, &x1};
    Vector* zs[2] = {&z0, &z1};
    solve_columns(2, rxs, rzs, xs, zs);
  }

  // solve() for `cols` (1 or 2) right-hand sides; column c uses y_[c], rzw_[c].
  void solve_columns(int cols, const Vector* const* rxs, const Vector* const* rzs,
                     Vector* const* xs, Vector* const* zs) {
    Timer timer;
    const Index nb = static_cast<Index>(blocks_.size());
    const ConeProduct& cones = *cones_;
    for (int col = 0; col < cols; ++col) {
      xs[col]->resize(rxs[col]->size());
      zs[col]->resize(rzs[col]->size());
      y_[col] = -rzs[col]->head(ng_);
      rzw_[col].resize(rzs[col]->size());
    }
#pragma omp parallel for schedule(dynamic, 32)
    for (Index k = 0; k < nb; ++k) {
      const Block& b = blocks_[static_cast<std::size_t>(k)];
      Work& w = work();
      for (int col = 0; col < cols; ++col) {
        const Vector& rx = *rxs[col];
        const Vector& rz = *rzs[col];
        Vector& x = *xs[col];
        Vector& rzw = rzw_[col];
        double* y = y_[col].data();
        const Index nc = static_cast<Index>(b.cvar.size()), nf = static_cast<Index>(b.fvar.size());
        const Index ne = static_cast<Index>(b.global_rows.size());
        if (b.nr > 0) {
          // G'H^{-1} rz = V' (W^{-T} rz); W^{-T} rz is kept for z below.
          for (const ConeProduct::ConeRef& ref : b.cones)
            cones.visit(ref, [&](const auto& c) {
              c.mul_winvt(rz.data() + ref.offset, rzw.data() + ref.offset);
            });
        }
        auto et = w.e.head(ne);
        et.setZero();
        dispatch_block_size(nc, [&](auto size) {
          constexpr int N = decltype(size)::value;
          Eigen::Map<Eigen::Matrix<double, N, 1>> tc(w.a.data(), nc);
          for (Index i = 0; i < nc; ++i) tc[i] = rx[b.v0 + b.cvar[static_cast<std::size_t>(i)]];
          if (b.nr > 0 && nc > 0)
            tc.noalias() += fixed_cols<N>(b.V).transpose() * rzw.segment(b.r0, b.nr);
          solve_cholesky<N>(b.Lc, tc);
          for (Index i = 0; i < nc; ++i) x[b.v0 + b.cvar[static_cast<std::size_t>(i)]] = tc[i];
          if (ne > 0 && nc > 0) et.noalias() += fixed_cols<N>(b.Ec) * tc;
        });
        dispatch_block_size(nf, [&](auto size) {
          constexpr int N = decltype(size)::value;
          Eigen::Map<Eigen::Matrix<double, N, 1>> tf(w.b.data(), nf);
          for (Index i = 0; i < nf; ++i) tf[i] = rx[b.v0 + b.fvar[static_cast<std::size_t>(i)]];
          solve_cholesky<N>(b.Lf, tf);
          for (Index i = 0; i < nf; ++i) x[b.v0 + b.fvar[static_cast<std::size_t>(i)]] = tf[i];
          if (ne > 0 && nf > 0) et.noalias() += fixed_cols<N>(b.Ef) * tf;
        });
        for (Index i = 0; i < ne; ++i) {
#pragma omp atomic
          y[b.global_rows[static_cast<std::size_t>(i)]] += et[i];
        }
      }
    }
    for (int col = 0; col < cols; ++col) {
      Vector& y = y_[col];
      backend_solve(y);
      if (nglob_ > 0) {
        // S y - F g = y0-rhs and F' y + delta g = rx_g:  T g = rx_g - F' y0,  y = y0 + W g.
        const Vector g = T_llt_.solve(rxs[col]->tail(nglob_) - F_.transpose() * y);
        y.noalias() += W_ * g;
        xs[col]->tail(nglob_) = g;
      }
      zs[col]->head(ng_) = y;
    }
#pragma omp parallel for schedule(dynamic, 32)
    for (Index k = 0; k < nb; ++k) {
      const Block& b = blocks_[static_cast<std::size_t>(k)];
      Work& w = work();
      for (int col = 0; col < cols; ++col) {
        Vector& x = *xs[col];
        Vector& z = *zs[col];
        const Vector& y = y_[col];
        const Vector& rzw = rzw_[col];
        const Index nc = static_cast<Index>(b.cvar.size()), nf = static_cast<Index>(b.fvar.size());
        const Index ne = static_cast<Index>(b.global_rows.size());
        auto yl = w.e.head(ne);
        for (Index i = 0; i < ne; ++i) yl[i] = y[b.global_rows[static_cast<std::size_t>(i)]];
        dispatch_block_size(nc, [&](auto size) {
          constexpr int N = decltype(size)::value;
          Eigen::Map<Eigen::Matrix<double, N, 1>> tc(w.a.data(), nc);
          if (ne > 0 && nc > 0) {
            tc.noalias() = fixed_cols<N>(b.Ec).transpose() * yl;
            solve_cholesky<N>(b.Lc, tc);
            for (Index i = 0; i < nc; ++i) x[b.v0 + b.cvar[static_cast<std::size_t>(i)]] -= tc[i];
          }
          if (b.nr > 0) {
            // z = H^{-1}(G x - rz) = W^{-1} (V x_c - W^{-T} rz).
            for (Index i = 0; i < nc; ++i) tc[i] = x[b.v0 + b.cvar[static_cast<std::size_t>(i)]];
            auto u = w.c.head(b.nr);
            if (nc > 0)
              u.noalias() = fixed_cols<N>(b.V) * tc;
            else
              u.setZero();
            u -= rzw.segment(b.r0, b.nr);
            for (const ConeProduct::ConeRef& ref : b.cones)
              cones.visit(ref, [&](const auto& c) {
                c.mul_winv(u.data() + (ref.offset - b.r0), z.data() + ref.offset);
              });
          }
        });
        if (ne > 0 && nf > 0) {
          dispatch_block_size(nf, [&](auto size) {
            constexpr int N = decltype(size)::value;
            Eigen::Map<Eigen::Matrix<double, N, 1>> tf(w.b.data(), nf);
            tf.noalias() = fixed_cols<N>(b.Ef).transpose() * yl;
            solve_cholesky<N>(b.Lf, tf);
            for (Index i = 0; i < nf; ++i) x[b.v0 + b.fvar[static_cast<std::size_t>(i)]] -= tf[i];
          });
        }
      }
    }
    solve_s_ += timer.seconds();
  }

  /// Whether the backend's parallel triangular solve is in use (chosen by timing, see
  /// backend_solve, or set); false for a backend without one.
  bool parallel_solve() const { return parallel_solve_ == 1; }

  /// Fixes the triangular-solve mode (Serial, Parallel) or leaves it to the timed trial
  /// (Automatic, the default). Call after setup(); no effect on a backend without a parallel solve.
  void set_triangular_solve(TriangularSolve mode) {
    mode_ = mode;
    if (mode == TriangularSolve::Automatic) {
      parallel_solve_ = -1;
      trial_solves_ = 0;
      trial_s_[0] = trial_s_[1] = 0;
      return;
    }
    parallel_solve_ = mode == TriangularSolve::Parallel ? 1 : 0;
    if constexpr (has_parallel_solve<Backend>::value)
      backend_.set_parallel_solve(parallel_solve_ == 1);
  }

  /// What backend_solve ran, for Info::triangular_solve (values listed there).
  std::string triangular_solve_report() const {
    if constexpr (!has_parallel_solve<Backend>::value) {
      return "serial (backend has no parallel solve)";
    } else {
      if (mode_ != TriangularSolve::Automatic)
        return parallel_solve_ == 1 ? "parallel (set)" : "serial (set)";
      if (parallel_solve_ >= 0) return parallel_solve_ == 1 ? "parallel (timed)" : "serial (timed)";
      int threads = 1;
#ifdef _OPENMP
      threads = omp_get_max_threads();
#endif
      return threads > 1 ? "trial unfinished" : "serial (one thread)";
    }
  }

  double assemble_seconds() const { return assemble_s_; }
  double factor_seconds() const { return factor_s_; }
  double solve_seconds() const { return solve_s_; }
  const SparseMatrix& schur_complement() const { return S_; }

 private:
  struct Block {
    Index v0 = 0, nv = 0, r0 = 0, nr = 0;
    std::vector<Index> global_rows;  // sorted equality rows this block touches
    std::vector<Index> cvar, fvar;   // local indices of the cone-coupled and the free variables
    // Views into arena_ (from arena_offset on, in this order):
    DenseView Pc, Pf;                // P on cvar x cvar and fvar x fvar (no P between them)
    DenseView G, V;                  // cone rows x cvar: A's block and V = W^{-T} G
    DenseView Ec, Ef;                // equality rows x cvar / fvar
    DenseView Lc, Lf;                // Cholesky factors (lower) of Q_c and Q_f
    std::size_t arena_offset = 0;
    std::vector<ConeProduct::ConeRef> cones;  // the scaled cones on this block's rows
    std::vector<Index> s_slots;  // value slots in S of the lower triangle of E Q^{-1} E'
  };
  struct Work {  // per-thread scratch, sized once in setup()
    Vector a, b, c, d, e, f;
    Matrix X, M;
  };

  Work& work() {
#ifdef _OPENMP
    return work_[static_cast<std::size_t>(omp_get_thread_num())];
#else
    return work_[0];
#endif
  }

  // Q_f = P_f + reg, its Cholesky factor, and S0 = sum_k E_f Q_f^{-1} E_f' (lower, in S's slots).
  bool assemble_constant(double delta) {
    std::fill(S0_.begin(), S0_.end(), 0.0);
    int failed = 0;
    const Index nb = static_cast<Index>(blocks_.size());
    double* sv = S0_.data();
#pragma omp parallel for schedule(dynamic, 32)
    for (Index k = 0; k < nb; ++k) {
      Block& b = blocks_[static_cast<std::size_t>(k)];
      const Index nf = static_cast<Index>(b.fvar.size());
      if (nf == 0) continue;
      Eigen::Map<Matrix> Lf = b.Lf.map();
      Lf = b.Pf.map();
      for (Index i = 0; i < nf; ++i) {
        double& qii = Lf(i, i);
        qii += delta * (qii > 0 ? std::min(1.0, qii) : 1.0);
      }
      Eigen::LLT<Eigen::Ref<Matrix>> llt(Lf);
      if (llt.info() != Eigen::Success) {
#pragma omp atomic write
        failed = 1;
        continue;
      }
      Work& w = work();
      dispatch_block_size(nf, [&](auto size) {
        add_gram<decltype(size)::value>(b.Lf, b.Ef, b.s_slots, w.X, w.M, sv);
      });
    }
    return failed == 0;
  }

  template <class B, class = void>
  struct has_parallel_solve : std::false_type {};
  template <class B>
  struct has_parallel_solve<B, std::void_t<decltype(std::declval<B&>().set_parallel_solve(true))>>
      : std::true_type {};

  // S y = rhs with the backend. A backend with a parallel triangular solve
  // (Supernodal::set_parallel_solve) is timed inside the solve itself: the first
  // kTrialSolves solves serial, the next kTrialSolves parallel, then the faster mode stays.
  // Whether it pays depends on the factor's shape and the load, so it is measured here, on
  // this S, rather than fixed (docs/performance.md).
  void backend_solve(Vector& rhs) {
    if constexpr (has_parallel_solve<Backend>::value) {
      int threads = 1;
#ifdef _OPENMP
      threads = omp_get_max_threads();
#endif
      if (parallel_solve_ < 0 && threads > 1) {
        const bool parallel = trial_solves_ >= kTrialSolves;
        backend_.set_parallel_solve(parallel);
        Timer t;
        backend_.solve_in_place(rhs);
        trial_s_[parallel ? 1 : 0] += t.seconds();
        if (++trial_solves_ == 2 * kTrialSolves) {
          parallel_solve_ = trial_s_[1] < trial_s_[0] ? 1 : 0;
          backend_.set_parallel_solve(parallel_solve_ == 1);
        }
        return;
      }
    }
    backend_.solve_in_place(rhs);
  }

  Index slot(Index row, Index col) const {
    const Index* begin = S_.innerIndexPtr() + S_.outerIndexPtr()[col];
    const Index* end = S_.innerIndexPtr() + S_.outerIndexPtr()[col + 1];
    return static_cast<Index>(std::lower_bound(begin, end, row) - S_.innerIndexPtr());
  }

  const ConeProduct* cones_ = nullptr;
  std::vector<Work> work_;
  std::vector<double> S0_;  // values of the constant part of S (free variables), for constant_delta_
  bool constant_valid_ = false;
  double constant_delta_ = 0;
  Index ng_ = 0, n_ = 0, nglob_ = 0;
  Matrix F_, W_;
  Eigen::LLT<Matrix> T_llt_;
  std::vector<Block> blocks_;
  PageBuffer arena_;  // the blocks' dense matrices (Block's views)
  std::vector<Index> cone_block_;
  SparseMatrix S_;
  std::vector<Index> diag_slot_;
  Backend backend_;
  Vector y_[2], rzw_[2];  // per right-hand side column of solve_columns
  double assemble_s_ = 0, factor_s_ = 0, solve_s_ = 0;
  static constexpr int kTrialSolves = 3;  // timed solves per mode before choosing
  int parallel_solve_ = -1;               // -1: not chosen yet, 0: serial, 1: parallel
  TriangularSolve mode_ = TriangularSolve::Automatic;
  int trial_solves_ = 0;
  double trial_s_[2] = {0, 0};
};

}  // namespace detail
}  // namespace coneflow
