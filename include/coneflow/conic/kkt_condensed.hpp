// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// The condensed Newton-system solver for block-separable problems.

#include <Eigen/Cholesky>
#include <algorithm>
#include <cstdint>
#include <limits>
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
#include "coneflow/linalg/backend_traits.hpp"
#include "coneflow/linalg/page_buffer.hpp"
#include "coneflow/linalg/small_dense.hpp"
#ifdef _OPENMP
#include <omp.h>
#endif

namespace coneflow {
namespace detail {

/// Calls f(std::integral_constant<int, N>) with N = n for the block sizes of the common elements
/// (P2P1: 24 stresses, 30 inertia variables, 10 per displacement component), Eigen::Dynamic
/// otherwise: with the size known at compile time the small per-block solves and products
/// unroll and vectorise; Eigen's dynamic-size kernels run at ~0.6 GFlop/s on them.
template <class F>
void dispatch_block_size(Index n, F&& f) {
  switch (n) {
    case 10: f(std::integral_constant<int, 10>{}); break;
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

/// Writes E Q^{-1} E' (Q = L L', L n x n in small_dense::prepare_solves form, E ne x n), its
/// lower triangle column by column, to `out` (ne(ne+1)/2 doubles), as Y'Y with Y = L^{-1} E'
/// (n x ne, kept: the solves apply E Q^{-1} as Y' L^{-1}), by small_dense::solve_gram. `z` and `m` are the caller's per-thread scratch
/// (padded_rows(ne) x n and padded_rows(ne)^2 doubles). With `y_ready`, Y already holds
/// L^{-1} E' (a free group that shares its matrices with an earlier one) and only its Gram is
/// added.
template <int N>
void add_gram(bool wide, const DenseView& L, const DenseView& E, const DenseView& Y, double* z,
              double* m, double* out, bool y_ready = false) {
  const Index n = L.rows(), ne = E.rows();
  if (ne == 0 || n == 0) return;
  small_dense::solve_gram<N>(wide, L.data(), n, E.data(), ne, Y.data(), y_ready, z, m);
  const Index ld = small_dense::padded_rows(ne);
  std::size_t s = 0;
  for (Index jj = 0; jj < ne; ++jj)
    for (Index ii = jj; ii < ne; ++ii) {
      out[s++] = m[ii + static_cast<std::ptrdiff_t>(jj) * ld];
    }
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
    Timer phase;
    cones_ = &cones;
    ng_ = structure.global_rows;
    const Index nb = structure.blocks();
    blocks_.assign(static_cast<std::size_t>(nb), Block{});
    for (Index k = 0; k < nb; ++k) {
      Block& b = blocks_[static_cast<std::size_t>(k)];
      b.v0 = structure.variable_offsets[k];
      b.nv = structure.variable_offsets[k + 1] - b.v0;
      b.r0 = structure.row_offsets[k];
      b.nr = structure.row_offsets[k + 1] - b.r0;
    }
    // The scaled cones of each block.
    for (const ConeProduct::ConeRef& ref : cones.cone_refs()) {
      const Index k = static_cast<Index>(std::upper_bound(structure.row_offsets.begin(),
                                                          structure.row_offsets.end(), ref.offset) -
                                         structure.row_offsets.begin()) - 1;
      ConeBlock cb;
      cb.ref = ref;
      blocks_[static_cast<std::size_t>(k)].cones.push_back(cb);
    }
    // Structure of every block, then one buffer for all their dense matrices. Only the nonzero
    // sub-blocks are stored: a cone's rows touch few of the block's variables (a yield cone the
    // six stresses of its node, of the element's 24), and P often splits the free variables
    // into independent groups (a P2 mass matrix: one 10 x 10 block per displacement
    // component). Storing the dense 28 x 24 G and 30 x 30 P_f would triple the bytes every
    // Newton solve streams through, and the work of every pass over them.
    // The matrices the solves read (Block::hot_offset) come first, block after block, the ones
    // only factor() reads after them: a solve pass streams one contiguous region.
    Index max_nv = 0, max_nr = 0, max_ne = 0, max_cone = 0;
    std::size_t hot_size = 0, cold_size = 0;
    // Each block's structure and, below, its matrices depend only on its own columns: both
    // loops run over the threads, each thread with its own scratch.
#pragma omp parallel
    {
      BlockScratch scratch;
#pragma omp for schedule(dynamic, 64)
      for (Index k = 0; k < nb; ++k) describe_block(P, A, blocks_[static_cast<std::size_t>(k)], scratch);
    }
    pass_index_bytes_ = 0;
    for (Index k = 0; k < nb; ++k) {
      Block& b = blocks_[static_cast<std::size_t>(k)];
      b.hot_offset = hot_size;
      hot_size += b.hot_doubles;
      pass_index_bytes_ += sizeof(Block) + b.cones.size() * sizeof(ConeBlock) +
                           b.groups.size() * sizeof(FreeGroup) +
                           sizeof(Index) * (b.global_rows.size() + b.cvar.size() + b.fvar.size() +
                                            b.cone_cols.size() + b.group_rows.size());
      b.cold_offset = cold_size;
      cold_size += b.cold_doubles;
      max_nv = std::max(max_nv, b.nv);
      max_nr = std::max(max_nr, b.nr);
      max_ne = std::max(max_ne, static_cast<Index>(b.global_rows.size()));
      for (const ConeBlock& cb : b.cones) max_cone = std::max(max_cone, cb.ref.rows);
    }
    // Zero-initialised (PageBuffer: fresh pages are the cost of this setup, not the
    // arithmetic), then filled from P and A.
    setup_phase_s_[0] = phase.seconds();
    phase.restart();
    for (Block& b : blocks_) b.cold_offset += hot_size;
    hot_bytes_ = hot_size * sizeof(double);
    traffic_ = Traffic{};
    arena_.allocate(hot_size + cold_size);
#pragma omp parallel
    {
      BlockScratch scratch;
#pragma omp for schedule(dynamic, 64)
      for (Index k = 0; k < nb; ++k) fill_block(P, A, blocks_[static_cast<std::size_t>(k)], scratch);
    }
    setup_phase_s_[1] = phase.seconds();
    phase.restart();
    // Border: the global variables' columns on the equality rows (dense, few columns).
    n_ = static_cast<Index>(A.cols());
    nglob_ = structure.global_variables;
    border_g_.resize(nglob_);
    F_ = Matrix::Zero(ng_, nglob_);
    for (Index j = 0; j < nglob_; ++j)
      for (SparseMatrix::InnerIterator e(A, n_ - nglob_ + j); e; ++e) F_(e.row(), j) = e.value();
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
    // Each block's slots in S (binary searches in S's columns) on the threads.
#pragma omp parallel for schedule(dynamic, 64)
    for (Index k = 0; k < nb; ++k) {
      Block& b = blocks_[static_cast<std::size_t>(k)];
      const std::size_t ne = b.global_rows.size();
      b.s_slots.clear();
      b.s_slots.reserve(ne * (ne + 1) / 2);
      for (std::size_t jj = 0; jj < ne; ++jj)
        for (std::size_t ii = jj; ii < ne; ++ii)
          b.s_slots.push_back(slot(b.global_rows[ii], b.global_rows[jj]));
      // The free groups' Gram matrices land on the lower triangles of their own rows.
      b.group_slots.clear();
      for (FreeGroup& g : b.groups) {
        g.slots_begin = static_cast<Index>(b.group_slots.size());
        const Index* rows = b.group_rows.data() + g.rows_begin;
        for (Index jj = 0; jj < g.ne; ++jj)
          for (Index ii = jj; ii < g.ne; ++ii)
            b.group_slots.push_back(slot(b.global_rows[static_cast<std::size_t>(rows[ii])],
                                         b.global_rows[static_cast<std::size_t>(rows[jj])]));
      }
    }
    build_gathers();
    relocate_lists_in_block_order();  // last: nothing below reallocates them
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
      w.c.resize(std::max(max_nr, max_cone));
      w.e.resize(max_ne);
      w.f.resize(max_ne);
      const std::size_t padded = static_cast<std::size_t>(small_dense::padded_rows(max_ne));
      w.z.assign(padded * static_cast<std::size_t>(max_nv), 0.0);
      w.m.assign(padded * padded, 0.0);
    }
    setup_phase_s_[2] = phase.seconds();
    phase.restart();
    backend_.analyze_pattern(S_);
    setup_phase_s_[3] = phase.seconds();
  }

  /// Seconds of setup()'s phases: block structure, block matrices (arena, filled), pattern of S,
  /// the backend's symbolic analysis; and the arena's size in bytes.
  const double* setup_phase_seconds() const { return setup_phase_s_; }
  std::size_t block_bytes() const { return arena_.size() * sizeof(double); }

  /// Bytes the solves have streamed since setup(), counted, not measured: `blocks`, the two
  /// passes over the blocks per solve (the matrices they read, the blocks' index lists and the
  /// right-hand side, solution and cone vectors, once each per pass); `triangular`, the
  /// backend's stored factor, forward and backward per solve with S (two columns paired in one
  /// pass count once; 0 for a backend without stored_l()). Divided by the matching times, they
  /// give each pass's rate, to compare with the machine's memory read rate (bench/step).
  struct Traffic {
    double blocks = 0, triangular = 0;
  };
  const Traffic& traffic() const { return traffic_; }

  bool factor(const ConeProduct& cones, double delta) {
    Timer timer;
    cones_ = &cones;
    int failed = 0;
    const bool wide = small_dense::wide_kernels();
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
#pragma omp parallel for num_threads(work_threads()) schedule(dynamic, 32)
    for (Index k = 0; k < nb; ++k) {
      Block& b = blocks_[static_cast<std::size_t>(k)];
      const Index nc = static_cast<Index>(b.cvar.size());
      if (nc == 0) continue;
      // V = W^{-T} G_k, cone by cone (closed form): G'H^{-1}G = V'V is a Gram matrix, PSD in
      // floating point however ill-conditioned H = W'W is near the cone boundary, where forming
      // H and factoring it squares the condition number and fails (docs/performance.md).
      // Only the columns a cone's rows touch are stored (ConeBlock).
      for (ConeBlock& cb : b.cones)
        cones.visit(cb.ref, [&](const auto& c) {
          for (Index a = 0; a < cb.ncols; ++a)
            c.mul_winvt(cb.G.data() + a * cb.ref.rows, cb.V.data() + a * cb.ref.rows);
        });
      // delta, but relative to a diagonal entry below 1: an absolute delta would perturb the
      // small compliance entries of a finite-element block (1e-9 after equilibration) by a
      // large relative amount, while a delta relative to large entries (V'V grows like 1/s
      // near the cone boundary) would swamp the small eigenvalues of an ill-conditioned Q.
      bool ok = false;
      // Fixed-size kernels for the common block sizes (dispatch_block_size): Q_c = P_c + V'V
      // and its Cholesky factor in place, in b.Lc's storage, in the solves' form
      // (small_dense::cholesky_prepared).
      dispatch_block_size(nc, [&](auto size) {
        constexpr int N = decltype(size)::value;
        using Square = Eigen::Matrix<double, N, N>;
        Eigen::Map<Square> Lc(b.Lc.data(), nc, nc);
        for (int attempt = 0; attempt < 2 && !ok; ++attempt) {
          Lc = Eigen::Map<const Square>(b.Pc.data(), nc, nc);
          add_cone_grams(b, Lc);
          double max_diag = 0;
          for (Index i = 0; i < nc; ++i) {
            double& qii = Lc(i, i);
            max_diag = std::max(max_diag, qii);
            qii += delta * (qii > 0 ? std::min(1.0, qii) : 1.0);
          }
          // Fallback: a shift of eps-relative size, only for a block that lost definiteness to
          // round-off (P_c singular on the cone's null space with a rank-deficient V).
          if (attempt == 1) Lc.diagonal().array() += 1e-14 * max_diag + delta;
          ok = small_dense::cholesky_prepared<N>(wide, b.Lc.data(), nc);
        }
      });
      if (!ok) {
#pragma omp atomic write
        failed = 1;
        continue;
      }
      Work& w = work();
      dispatch_block_size(nc, [&](auto size) {
        add_gram<decltype(size)::value>(wide, b.Lc, b.Ec, b.Y, w.z.data(), w.m.data(),
                                        gram_.data() + b.gram_offset);
      });
    }
    gather(s_gather_, gram_.data(), sv);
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

  /// Two independent right-hand sides with the same factors, in one pass over the blocks and,
  /// with a backend that has a multi-column solve (Supernodal), one pass over its factor: the
  /// blocks' matrices (tens of MB at 1k elements, more than the caches) and L are read from
  /// memory once for both columns. Each column gets the operations of solve(); the blocks' part
  /// is bit for bit the same, the backend's equal up to rounding.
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
    const bool wide = small_dense::wide_kernels();
    for (int col = 0; col < cols; ++col) {
      xs[col]->resize(rxs[col]->size());
      zs[col]->resize(rzs[col]->size());
      y_[col] = -rzs[col]->head(ng_);
      rzw_[col].resize(rzs[col]->size());
    }
    // Each block writes its E_c x_c terms to its own slice of y_terms_, gathered into y_ below
    // row by row in block order: no atomic read-modify-write per row and block, and the sums
    // are the same for any thread count and schedule.
#pragma omp parallel num_threads(work_threads())
    {
      Work& w = work();
#pragma omp for schedule(dynamic, 32)
      for (Index k = 0; k < nb; ++k) {
        const Block& b = blocks_[static_cast<std::size_t>(k)];
        for (int col = 0; col < cols; ++col) {
          const Vector& rx = *rxs[col];
          const Vector& rz = *rzs[col];
          Vector& x = *xs[col];
          Vector& rzw = rzw_[col];
          double* y = y_terms_[col].data() + b.y_offset;
          const Index nc = static_cast<Index>(b.cvar.size());
          const Index ne = static_cast<Index>(b.global_rows.size());
          // G'H^{-1} rz = V' (W^{-T} rz), cone by cone; W^{-T} rz is kept for z below.
          for (const ConeBlock& cb : b.cones)
            cones.visit(cb.ref, [&](const auto& c) {
              c.mul_winvt(rz.data() + cb.ref.offset, rzw.data() + cb.ref.offset);
            });
          auto et = w.e.head(ne);
          et.setZero();
          dispatch_block_size(nc, [&](auto size) {
            constexpr int N = decltype(size)::value;
            Eigen::Map<Eigen::Matrix<double, N, 1>> tc(w.a.data(), nc);
            for (Index i = 0; i < nc; ++i) tc[i] = rx[b.v0 + b.cvar[static_cast<std::size_t>(i)]];
            for (const ConeBlock& cb : b.cones) {
              const Index* cc = b.cone_cols.data() + cb.cols_begin;
              const double* r = rzw.data() + cb.ref.offset;
              for (Index a = 0; a < cb.ncols; ++a) {
                const double* v = cb.V.data() + a * cb.ref.rows;
                double sum = 0;
                for (Index i = 0; i < cb.ref.rows; ++i) sum += v[i] * r[i];
                tc[cc[a]] += sum;
              }
            }
            if (nc == 0) return;
            // x_c = L^{-T}(u - Y y) with u = L^{-1} t and E_c x_c = Y'u - Y'Y y: this pass keeps u
            // in x_c and adds Y'u to the right-hand side of S; the second pass finishes x_c.
            small_dense::solve_lower<N>(wide, b.Lc.data(), nc, tc.data());
            if (ne > 0)
              small_dense::add_transposed_product<N>(wide, b.Y.data(), nc, ne, tc.data(), et.data());
            else
              small_dense::solve_lower_transpose<N>(wide, b.Lc.data(), nc, tc.data());
            for (Index i = 0; i < nc; ++i) x[b.v0 + b.cvar[static_cast<std::size_t>(i)]] = tc[i];
          });
          for (const FreeGroup& g : b.groups)
            dispatch_block_size(g.n, [&](auto size) {
              constexpr int N = decltype(size)::value;
              const Index* vars = b.fvar.data() + g.vars_begin;
              Eigen::Map<Eigen::Matrix<double, N, 1>> tf(w.b.data(), g.n);
              for (Index i = 0; i < g.n; ++i) tf[i] = rx[b.v0 + vars[i]];
              small_dense::solve_lower<N>(wide, g.L.data(), g.n, tf.data());  // as for x_c
              if (g.ne > 0) {
                auto u = w.f.head(g.ne);
                u.setZero();
                small_dense::add_transposed_product<N>(wide, g.Y.data(), g.n, g.ne, tf.data(), u.data());
                const Index* rows = b.group_rows.data() + g.rows_begin;
                for (Index i = 0; i < g.ne; ++i) et[rows[i]] += u[i];
              } else {
                small_dense::solve_lower_transpose<N>(wide, g.L.data(), g.n, tf.data());
              }
              for (Index i = 0; i < g.n; ++i) x[b.v0 + vars[i]] = tf[i];
            });
          for (Index i = 0; i < ne; ++i) y[i] = et[i];
        }
      }
    }
    for (int col = 0; col < cols; ++col) gather(y_gather_, y_terms_[col].data(), y_[col].data());
    Timer triangular;
    const bool paired = cols == 2 && backend_pair_solve();
    count_traffic(cols, paired);
    for (int col = 0; col < cols; ++col) {
      Vector& y = y_[col];
      if (!paired) backend_solve(y);
      if (nglob_ > 0) {
        // S y - F g = y0-rhs and F' y + delta g = rx_g:  T g = rx_g - F' y0,  y = y0 + W g.
        Vector& g = border_g_;  // a member: no allocation per solve
        g = rxs[col]->tail(nglob_);
        g.noalias() -= F_.transpose() * y;
        T_llt_.solveInPlace(g);
        y.noalias() += W_ * g;
        xs[col]->tail(nglob_) = g;
      }
      zs[col]->head(ng_) = y;
    }
    triangular_s_ += triangular.seconds();
#pragma omp parallel for num_threads(work_threads()) schedule(dynamic, 32)
    for (Index k = 0; k < nb; ++k) {
      const Block& b = blocks_[static_cast<std::size_t>(k)];
      Work& w = work();
      for (int col = 0; col < cols; ++col) {
        Vector& x = *xs[col];
        Vector& z = *zs[col];
        const Vector& y = y_[col];
        const Vector& rzw = rzw_[col];
        const Index nc = static_cast<Index>(b.cvar.size());
        const Index ne = static_cast<Index>(b.global_rows.size());
        auto yl = w.e.head(ne);
        for (Index i = 0; i < ne; ++i) yl[i] = y[b.global_rows[static_cast<std::size_t>(i)]];
        dispatch_block_size(nc, [&](auto size) {
          constexpr int N = decltype(size)::value;
          Eigen::Map<Eigen::Matrix<double, N, 1>> tc(w.a.data(), nc);
          for (Index i = 0; i < nc; ++i) tc[i] = x[b.v0 + b.cvar[static_cast<std::size_t>(i)]];
          if (ne > 0 && nc > 0) {
            small_dense::subtract_product<N>(wide, b.Y.data(), nc, ne, yl.data(), tc.data());
            small_dense::solve_lower_transpose<N>(wide, b.Lc.data(), nc, tc.data());
            for (Index i = 0; i < nc; ++i) x[b.v0 + b.cvar[static_cast<std::size_t>(i)]] = tc[i];
          }
          // z = H^{-1}(G x - rz) = W^{-1} (V x_c - W^{-T} rz), cone by cone.
          for (const ConeBlock& cb : b.cones) {
            const Index* cc = b.cone_cols.data() + cb.cols_begin;
            const Index rows = cb.ref.rows;
            double* u = w.c.data();
            for (Index i = 0; i < rows; ++i) u[i] = -rzw[cb.ref.offset + i];
            for (Index a = 0; a < cb.ncols; ++a) {
              const double* v = cb.V.data() + a * rows;
              const double xa = tc[cc[a]];
              for (Index i = 0; i < rows; ++i) u[i] += v[i] * xa;
            }
            cones.visit(cb.ref, [&](const auto& c) { c.mul_winv(u, z.data() + cb.ref.offset); });
          }
        });
        for (const FreeGroup& g : b.groups) {
          if (g.ne == 0) continue;
          dispatch_block_size(g.n, [&](auto size) {
            constexpr int N = decltype(size)::value;
            const Index* rows = b.group_rows.data() + g.rows_begin;
            auto yg = w.f.head(g.ne);
            for (Index i = 0; i < g.ne; ++i) yg[i] = yl[rows[i]];
            const Index* vars = b.fvar.data() + g.vars_begin;
            Eigen::Map<Eigen::Matrix<double, N, 1>> tf(w.b.data(), g.n);
            for (Index i = 0; i < g.n; ++i) tf[i] = x[b.v0 + vars[i]];
            small_dense::subtract_product<N>(wide, g.Y.data(), g.n, g.ne, yg.data(), tf.data());
            small_dense::solve_lower_transpose<N>(wide, g.L.data(), g.n, tf.data());
            for (Index i = 0; i < g.n; ++i) x[b.v0 + vars[i]] = tf[i];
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
  /// The part of solve_seconds() in the backend's solves with S (and the border's), the rest
  /// being the two passes over the blocks.
  double triangular_seconds() const { return triangular_s_; }
  const SparseMatrix& schur_complement() const { return S_; }

 private:
  // One cone of a block: its rows and the cone-coupled variables they touch (ncols positions in
  // cvar order, increasing, at Block::cone_cols[cols_begin]); G and V are rows x ncols.
  struct ConeBlock {
    ConeProduct::ConeRef ref;
    Index cols_begin = 0, ncols = 0;
    DenseView G, V;  // A's entries and V = W^{-T} G
  };
  // Free variables that P couples among themselves (a connected component of P_f's graph): n
  // variables at Block::fvar[vars_begin], ne equality rows at Block::group_rows[rows_begin]
  // (positions in global_rows, increasing), the Gram's ne(ne+1)/2 slots at group_slots[slots_begin].
  // A group whose P and E equal an earlier group's of the same block (`owner`, its index in
  // Block::groups; -1: none) shares that group's four matrices instead of storing copies: a P2
  // mass matrix gives three equal 10 x 10 groups per element, one per displacement component,
  // and each solve then streams one copy of L and Y where it streamed three.
  struct FreeGroup {
    Index vars_begin = 0, n = 0, rows_begin = 0, ne = 0, slots_begin = 0;
    Index owner = -1;
    // P (n x n), L = chol(P + reg) (in small_dense::prepare_solves form), E (ne x n), Y = L^{-1} E'
    DenseView P, L, E, Y;
  };
  struct Block {
    Index v0 = 0, nv = 0, r0 = 0, nr = 0;
    std::vector<Index> global_rows;  // sorted equality rows this block touches
    std::vector<Index> cvar, fvar;   // local indices of the cone-coupled and the free variables (by group)
    // Views into arena_: Lc, Y, the cones' V and the groups' L and Y (what the solves read,
    // hot_doubles from hot_offset on); Pc, Ec, the cones' G and the groups' P and E (what only
    // factor() reads, cold_doubles from cold_offset on).
    DenseView Pc, Lc;                // P on cvar x cvar; Q_c = L L' (small_dense::prepare_solves form)
    DenseView Ec, Y;                 // equality rows x cvar, and Y = Lc^{-1} Ec' (add_gram)
    std::size_t hot_offset = 0, hot_doubles = 0, cold_offset = 0, cold_doubles = 0;
    std::vector<ConeBlock> cones;    // the scaled cones on this block's rows
    std::vector<Index> cone_cols;    // ConeBlock column lists
    std::vector<FreeGroup> groups;
    std::vector<Index> group_rows;   // FreeGroup row lists
    // Value slots in S of the lower triangle of E_c Q_c^{-1} E_c', and the same for the free
    // groups: setup only (build_gathers turns them into the gathers and frees them).
    std::vector<Index> s_slots;
    std::vector<Index> group_slots;
    // Where this block's terms go before they are summed (gather): its E_c Q_c^{-1} E_c' in
    // gram_, its groups' Grams in gram0_ (group g at gram0_offset + g.slots_begin), its rows of
    // E x in y_terms_.
    std::size_t gram_offset = 0, gram0_offset = 0, y_offset = 0;
  };
  // Sums of the blocks' terms into a vector, entry by entry in block order: entry i becomes
  // out[i] + sum of terms[pos[p]] for p in [start[i], start[i+1]). Positions are 32-bit: the
  // list is as long as the terms buffer, and halving it halves the gather's index traffic.
  struct Gather {
    std::vector<std::size_t> start;
    std::vector<std::uint32_t> pos;
  };
  struct Work {  // per-thread scratch, sized once in setup()
    Vector a, b, c, e, f;
    std::vector<double> z, m;  // add_gram's (small_dense::solve_gram)
  };
  // Setup's reusable per-block index maps (sized to the block at hand).
  struct BlockScratch {
    std::vector<Index> local, group_of, parent, row_cone, last, col_pos, row_pos, rows;
    std::vector<Index> group_pos, value_begin;
    std::vector<double> group_values;
    std::vector<char> coupled, in_c;
    std::vector<std::vector<Index>> cone_lists;
  };

  // Deterministic assembly. The blocks' contributions to S (and to y in the solves) overlap:
  // every entry of S on a row shared by neighbouring elements receives the terms of each of
  // them. Adding them atomically from the threads summed them in whatever order the threads
  // arrived, so two runs of the same step differed in the last bits, which a PFEM run amplifies
  // into different results. Instead each block writes its terms to its own slice of a buffer
  // (any schedule), and each entry then sums its terms in block order (gather): S, y and the
  // whole step are bit for bit the same for any thread count and schedule. The cost is one
  // write and one read of the terms (3.7 kB per P2 element) and a 4-byte index per term.
  void build_gathers() {
    const std::size_t nnz = static_cast<std::size_t>(S_.nonZeros());
    std::size_t gram = 0, gram0 = 0, yt = 0;
    for (Block& b : blocks_) {
      b.gram_offset = gram;
      b.gram0_offset = gram0;
      b.y_offset = yt;
      gram += b.s_slots.size();
      gram0 += b.group_slots.size();
      yt += b.global_rows.size();
    }
    if (std::max(gram, gram0) > std::numeric_limits<std::uint32_t>::max())
      throw Error(detail::concat("CondensedKkt: the blocks' Schur-complement terms (", std::max(gram, gram0),
                                 ") exceed 2^32 - 1, the most the condensed assembly indexes"));
    gram_.assign(gram, 0.0);  // stays zero for a block without cone variables (never written)
    gram0_.assign(gram0, 0.0);
    for (Vector& t : y_terms_) t.setZero(static_cast<Index>(yt));
    auto build = [&](Gather& g, std::size_t entries, auto&& targets, auto&& offset) {
      g.start.assign(entries + 1, 0);
      for (const Block& b : blocks_)
        for (Index t : targets(b)) ++g.start[static_cast<std::size_t>(t) + 1];
      for (std::size_t i = 0; i < entries; ++i) g.start[i + 1] += g.start[i];
      g.pos.resize(g.start.back());
      std::vector<std::size_t> fill(g.start.begin(), g.start.end() - 1);
      for (const Block& b : blocks_) {  // block order: the order every entry sums in
        const std::vector<Index>& tl = targets(b);
        for (std::size_t q = 0; q < tl.size(); ++q)
          g.pos[fill[static_cast<std::size_t>(tl[q])]++] = static_cast<std::uint32_t>(offset(b) + q);
      }
    };
    build(s_gather_, nnz, [](const Block& b) -> const std::vector<Index>& { return b.s_slots; },
          [](const Block& b) { return b.gram_offset; });
    build(group_gather_, nnz, [](const Block& b) -> const std::vector<Index>& { return b.group_slots; },
          [](const Block& b) { return b.gram0_offset; });
    build(y_gather_, static_cast<std::size_t>(ng_),
          [](const Block& b) -> const std::vector<Index>& { return b.global_rows; },
          [](const Block& b) { return b.y_offset; });
    // The slot lists are in the gathers now: freed (4 bytes a term, 1.9 kB a P2 element).
    for (Block& b : blocks_) {
      std::vector<Index>().swap(b.s_slots);
      std::vector<Index>().swap(b.group_slots);
    }
  }

  static void gather(const Gather& g, const double* terms, double* out) {
    const std::ptrdiff_t n = static_cast<std::ptrdiff_t>(g.start.size()) - 1;
#pragma omp parallel for schedule(static) if (n > 4096)
    for (std::ptrdiff_t i = 0; i < n; ++i) {
      double v = out[i];
      for (std::size_t p = g.start[static_cast<std::size_t>(i)]; p < g.start[static_cast<std::size_t>(i) + 1]; ++p)
        v += terms[g.pos[p]];
      out[i] = v;
    }
  }

  // Threads for a parallel region that uses work(): OpenMP's current count, but no more than
  // the scratch setup() made (a caller may raise the count between setup and solve).
  int work_threads() const {
#ifdef _OPENMP
    return std::max(1, std::min(omp_get_max_threads(), static_cast<int>(work_.size())));
#else
    return 1;
#endif
  }

  Work& work() {
#ifdef _OPENMP
    return work_[static_cast<std::size_t>(omp_get_thread_num())];
#else
    return work_[0];
#endif
  }

  // s.row_cone[r] = the position in b.cones of the cone holding block row r.
  static void map_cone_rows(const Block& b, BlockScratch& s) {
    s.row_cone.assign(static_cast<std::size_t>(b.nr), -1);
    for (std::size_t ci = 0; ci < b.cones.size(); ++ci) {
      const ConeProduct::ConeRef& ref = b.cones[ci].ref;
      for (Index r = 0; r < ref.rows; ++r)
        s.row_cone[static_cast<std::size_t>(ref.offset - b.r0 + r)] = static_cast<Index>(ci);
    }
  }

  // Block b's structure from P and A: its equality rows, the split of its variables into
  // cone-coupled and free ones, each cone's columns, the free groups and their rows; sets
  // b.hot_doubles and b.cold_doubles.
  void describe_block(const SparseMatrix& P, const SparseMatrix& A, Block& b, BlockScratch& s) const {
    const std::size_t nv = static_cast<std::size_t>(b.nv);
    s.coupled.assign(nv, 0);
    b.global_rows.clear();
    for (Index j = 0; j < b.nv; ++j)
      for (SparseMatrix::InnerIterator e(A, b.v0 + j); e; ++e) {
        if (e.row() < ng_)
          b.global_rows.push_back(e.row());
        else if (e.value() != 0)
          s.coupled[static_cast<std::size_t>(j)] = 1;
      }
    std::sort(b.global_rows.begin(), b.global_rows.end());
    b.global_rows.erase(std::unique(b.global_rows.begin(), b.global_rows.end()), b.global_rows.end());
    // Cone-coupled variables (a cone row touches them) and free ones. When P does not couple
    // the two sets, Q_k = diag(Q_c, Q_f) with Q_f = P_f + reg constant in the solve: only Q_c
    // changes with the scaling (for the PFEM step: 24 stresses vs 30 inertia variables).
    bool separable = true;
    for (Index j = 0; j < b.nv && separable; ++j)
      for (SparseMatrix::InnerIterator e(P, b.v0 + j); e; ++e)
        if (e.value() != 0 && s.coupled[static_cast<std::size_t>(e.row() - b.v0)] !=
                                  s.coupled[static_cast<std::size_t>(j)]) {
          separable = false;
          break;
        }
    b.cvar.clear();
    b.fvar.clear();
    for (Index j = 0; j < b.nv; ++j)
      (!separable || s.coupled[static_cast<std::size_t>(j)] ? b.cvar : b.fvar).push_back(j);
    const Index nc = static_cast<Index>(b.cvar.size()), nf = static_cast<Index>(b.fvar.size());
    const Index ne = static_cast<Index>(b.global_rows.size());
    std::size_t doubles = static_cast<std::size_t>(nc * nc + ne * nc);  // each region's share

    // Each cone's columns: the cvar positions its rows touch with a nonzero.
    const Index ncones = static_cast<Index>(b.cones.size());
    map_cone_rows(b, s);
    if (static_cast<Index>(s.cone_lists.size()) < ncones) s.cone_lists.resize(static_cast<std::size_t>(ncones));
    for (Index ci = 0; ci < ncones; ++ci) s.cone_lists[static_cast<std::size_t>(ci)].clear();
    s.last.assign(static_cast<std::size_t>(ncones), -1);
    for (Index i = 0; i < nc; ++i)
      for (SparseMatrix::InnerIterator e(A, b.v0 + b.cvar[static_cast<std::size_t>(i)]); e; ++e) {
        if (e.row() < ng_ || e.value() == 0) continue;
        const Index ci = s.row_cone[static_cast<std::size_t>(e.row() - b.r0)];
        if (ci < 0 || s.last[static_cast<std::size_t>(ci)] == i) continue;
        s.last[static_cast<std::size_t>(ci)] = i;
        s.cone_lists[static_cast<std::size_t>(ci)].push_back(i);
      }
    b.cone_cols.clear();
    for (Index ci = 0; ci < ncones; ++ci) {
      ConeBlock& cb = b.cones[static_cast<std::size_t>(ci)];
      const std::vector<Index>& list = s.cone_lists[static_cast<std::size_t>(ci)];
      cb.cols_begin = static_cast<Index>(b.cone_cols.size());
      cb.ncols = static_cast<Index>(list.size());
      b.cone_cols.insert(b.cone_cols.end(), list.begin(), list.end());
      doubles += static_cast<std::size_t>(cb.ref.rows * cb.ncols);
    }

    // Free groups: connected components of P's graph on the free variables (union-find).
    s.local.assign(nv, -1);
    for (Index i = 0; i < nf; ++i) s.local[static_cast<std::size_t>(b.fvar[static_cast<std::size_t>(i)])] = i;
    s.parent.resize(static_cast<std::size_t>(nf));
    for (Index i = 0; i < nf; ++i) s.parent[static_cast<std::size_t>(i)] = i;
    auto root = [&s](Index i) {
      while (s.parent[static_cast<std::size_t>(i)] != i)
        i = s.parent[static_cast<std::size_t>(i)] = s.parent[static_cast<std::size_t>(s.parent[static_cast<std::size_t>(i)])];
      return i;
    };
    for (Index i = 0; i < nf; ++i)
      for (SparseMatrix::InnerIterator e(P, b.v0 + b.fvar[static_cast<std::size_t>(i)]); e; ++e) {
        if (e.value() == 0) continue;
        const Index a = root(i), c = root(s.local[static_cast<std::size_t>(e.row() - b.v0)]);
        if (a != c) s.parent[static_cast<std::size_t>(std::max(a, c))] = std::min(a, c);
      }
    // Groups in order of their smallest member; fvar reordered group by group.
    b.groups.clear();
    b.group_rows.clear();
    s.group_of.assign(static_cast<std::size_t>(nf), -1);
    for (Index i = 0; i < nf; ++i) {
      const Index r = root(i);
      if (s.group_of[static_cast<std::size_t>(r)] < 0) {
        s.group_of[static_cast<std::size_t>(r)] = static_cast<Index>(b.groups.size());
        b.groups.emplace_back();
      }
      s.group_of[static_cast<std::size_t>(i)] = s.group_of[static_cast<std::size_t>(r)];
      ++b.groups[static_cast<std::size_t>(s.group_of[static_cast<std::size_t>(i)])].n;
    }
    std::vector<Index>& ordered = s.rows;  // the reordered fvar, then reused for row lists
    ordered.assign(static_cast<std::size_t>(nf), 0);
    {
      Index begin = 0;
      for (FreeGroup& g : b.groups) {
        g.vars_begin = begin;
        begin += g.n;
        g.n = 0;
      }
      for (Index i = 0; i < nf; ++i) {
        FreeGroup& g = b.groups[static_cast<std::size_t>(s.group_of[static_cast<std::size_t>(i)])];
        ordered[static_cast<std::size_t>(g.vars_begin + g.n++)] = b.fvar[static_cast<std::size_t>(i)];
      }
    }
    b.fvar.assign(ordered.begin(), ordered.end());
    for (FreeGroup& g : b.groups) {
      std::vector<Index>& rows = s.rows;
      rows.clear();
      for (Index p = 0; p < g.n; ++p)
        for (SparseMatrix::InnerIterator e(A, b.v0 + b.fvar[static_cast<std::size_t>(g.vars_begin + p)]); e; ++e)
          if (e.row() < ng_)
            rows.push_back(static_cast<Index>(
                std::lower_bound(b.global_rows.begin(), b.global_rows.end(), e.row()) -
                b.global_rows.begin()));
      std::sort(rows.begin(), rows.end());
      rows.erase(std::unique(rows.begin(), rows.end()), rows.end());
      g.rows_begin = static_cast<Index>(b.group_rows.size());
      g.ne = static_cast<Index>(rows.size());
      b.group_rows.insert(b.group_rows.end(), rows.begin(), rows.end());
    }
    find_shared_groups(P, A, b, s);
    for (const FreeGroup& g : b.groups)
      if (g.owner < 0) doubles += static_cast<std::size_t>(g.n * g.n + g.ne * g.n);
    // Every hot matrix has a cold one of the same size (L for P, Y' for E, V for G).
    b.hot_doubles = b.cold_doubles = doubles;
  }

  // Sets FreeGroup::owner: each group's P (n x n) and E (ne x n, on its own rows in order) are
  // written densely into scratch and compared, exactly, with the earlier groups' of the same
  // sizes. Equal values give equal factors and Y bit for bit, so sharing changes no result.
  void find_shared_groups(const SparseMatrix& P, const SparseMatrix& A, Block& b,
                          BlockScratch& s) const {
    const std::size_t ngroups = b.groups.size();
    if (ngroups < 2) return;
    s.group_pos.assign(static_cast<std::size_t>(b.nv), -1);
    s.value_begin.assign(ngroups + 1, 0);
    for (std::size_t gi = 0; gi < ngroups; ++gi) {
      const FreeGroup& g = b.groups[gi];
      for (Index p = 0; p < g.n; ++p)
        s.group_pos[static_cast<std::size_t>(b.fvar[static_cast<std::size_t>(g.vars_begin + p)])] = p;
      s.value_begin[gi + 1] = s.value_begin[gi] + g.n * g.n + g.ne * g.n;
    }
    s.group_values.assign(static_cast<std::size_t>(s.value_begin[ngroups]), 0.0);
    for (std::size_t gi = 0; gi < ngroups; ++gi) {
      const FreeGroup& g = b.groups[gi];
      double* pv = s.group_values.data() + s.value_begin[gi];
      double* ev = pv + g.n * g.n;
      const Index* rows = b.group_rows.data() + g.rows_begin;
      for (Index p = 0; p < g.n; ++p) {
        const Index col = b.v0 + b.fvar[static_cast<std::size_t>(g.vars_begin + p)];
        // P couples a free variable only with its own group (groups are P's components).
        for (SparseMatrix::InnerIterator e(P, col); e; ++e)
          if (e.value() != 0)
            pv[s.group_pos[static_cast<std::size_t>(e.row() - b.v0)] + p * g.n] = e.value();
        for (SparseMatrix::InnerIterator e(A, col); e; ++e) {
          if (e.row() >= ng_ || e.value() == 0) continue;
          const Index pos = static_cast<Index>(
              std::lower_bound(b.global_rows.begin(), b.global_rows.end(), e.row()) -
              b.global_rows.begin());
          ev[(std::lower_bound(rows, rows + g.ne, pos) - rows) + p * g.ne] = e.value();
        }
      }
      for (std::size_t hi = 0; hi < gi; ++hi) {
        const FreeGroup& h = b.groups[hi];
        if (h.owner >= 0 || h.n != g.n || h.ne != g.ne) continue;
        if (std::equal(pv, pv + (g.n * g.n + g.ne * g.n),
                       s.group_values.data() + s.value_begin[hi])) {
          b.groups[gi].owner = static_cast<Index>(hi);
          break;
        }
      }
    }
  }

  // Places block b's matrices in arena_ (zeros) and copies P's and A's entries into them.
  void fill_block(const SparseMatrix& P, const SparseMatrix& A, Block& b, BlockScratch& s) {
    const Index nc = static_cast<Index>(b.cvar.size());
    const Index ne = static_cast<Index>(b.global_rows.size());
    const Index ncones = static_cast<Index>(b.cones.size());
    const Index ngroups = static_cast<Index>(b.groups.size());
    double* hot = arena_.data() + b.hot_offset;
    double* cold = arena_.data() + b.cold_offset;
    auto take = [](double*& at, Index rows, Index cols) {
      DenseView v{at, rows, cols};
      at += static_cast<std::ptrdiff_t>(rows) * cols;
      return v;
    };
    // In the order the first solve pass reads them.
    for (ConeBlock& cb : b.cones) {
      cb.G = take(cold, cb.ref.rows, cb.ncols);
      cb.V = take(hot, cb.ref.rows, cb.ncols);
    }
    b.Pc = take(cold, nc, nc);
    b.Lc = take(hot, nc, nc);
    b.Ec = take(cold, ne, nc);
    b.Y = take(hot, nc, ne);
    for (FreeGroup& g : b.groups) {
      if (g.owner >= 0) {  // owners come first (owner < own index): their views are set
        const FreeGroup& o = b.groups[static_cast<std::size_t>(g.owner)];
        g.P = o.P;
        g.L = o.L;
        g.E = o.E;
        g.Y = o.Y;
        continue;
      }
      g.P = take(cold, g.n, g.n);
      g.L = take(hot, g.n, g.n);
      g.E = take(cold, g.ne, g.n);
      g.Y = take(hot, g.n, g.ne);
    }
    // Local position of every variable (in cvar, or in its group), its group (-1: coupled).
    const std::size_t nv = static_cast<std::size_t>(b.nv);
    s.local.assign(nv, 0);
    s.group_of.assign(nv, -1);
    for (Index i = 0; i < nc; ++i) s.local[static_cast<std::size_t>(b.cvar[static_cast<std::size_t>(i)])] = i;
    for (Index gi = 0; gi < ngroups; ++gi) {
      const FreeGroup& g = b.groups[static_cast<std::size_t>(gi)];
      for (Index p = 0; p < g.n; ++p) {
        const std::size_t j = static_cast<std::size_t>(b.fvar[static_cast<std::size_t>(g.vars_begin + p)]);
        s.local[j] = p;
        s.group_of[j] = gi;
      }
    }
    map_cone_rows(b, s);
    s.col_pos.assign(static_cast<std::size_t>(ncones * nc), -1);
    for (Index ci = 0; ci < ncones; ++ci) {
      const ConeBlock& cb = b.cones[static_cast<std::size_t>(ci)];
      for (Index a = 0; a < cb.ncols; ++a)
        s.col_pos[static_cast<std::size_t>(ci * nc + b.cone_cols[static_cast<std::size_t>(cb.cols_begin + a)])] = a;
    }
    s.row_pos.assign(static_cast<std::size_t>(ngroups * ne), -1);
    for (Index gi = 0; gi < ngroups; ++gi) {
      const FreeGroup& g = b.groups[static_cast<std::size_t>(gi)];
      for (Index a = 0; a < g.ne; ++a)
        s.row_pos[static_cast<std::size_t>(gi * ne + b.group_rows[static_cast<std::size_t>(g.rows_begin + a)])] = a;
    }
    for (Index j = 0; j < b.nv; ++j) {
      const Index lj = s.local[static_cast<std::size_t>(j)];
      const Index gj = s.group_of[static_cast<std::size_t>(j)];
      // Zero entries are skipped: the split into coupled variables and groups ignored them.
      for (SparseMatrix::InnerIterator e(P, b.v0 + j); e; ++e) {
        if (e.value() == 0) continue;
        const Index li = s.local[static_cast<std::size_t>(e.row() - b.v0)];
        (gj < 0 ? b.Pc : b.groups[static_cast<std::size_t>(gj)].P)(li, lj) = e.value();
      }
      for (SparseMatrix::InnerIterator e(A, b.v0 + j); e; ++e) {
        if (e.value() == 0) continue;
        if (e.row() < ng_) {
          const Index pos = static_cast<Index>(
              std::lower_bound(b.global_rows.begin(), b.global_rows.end(), e.row()) -
              b.global_rows.begin());
          if (gj < 0)
            b.Ec(pos, lj) = e.value();
          else
            b.groups[static_cast<std::size_t>(gj)].E(s.row_pos[static_cast<std::size_t>(gj * ne + pos)], lj) = e.value();
        } else {  // a cone row: only coupled variables have nonzeros there
          const Index r = e.row() - b.r0;
          const Index ci = s.row_cone[static_cast<std::size_t>(r)];
          ConeBlock& cb = b.cones[static_cast<std::size_t>(ci)];
          cb.G(r - (cb.ref.offset - b.r0), s.col_pos[static_cast<std::size_t>(ci * nc + lj)]) = e.value();
        }
      }
    }
  }

  // Q_c += G'H^{-1}G = sum over the block's cones of V'V, on each cone's columns (lower triangle).
  template <class M>
  static void add_cone_grams(const Block& b, M& Q) {
    for (const ConeBlock& cb : b.cones) {
      const Index* cc = b.cone_cols.data() + cb.cols_begin;
      const Index rows = cb.ref.rows;
      for (Index a2 = 0; a2 < cb.ncols; ++a2) {
        const double* v2 = cb.V.data() + a2 * rows;
        for (Index a1 = a2; a1 < cb.ncols; ++a1) {
          const double* v1 = cb.V.data() + a1 * rows;
          double sum = 0;
          for (Index i = 0; i < rows; ++i) sum += v1[i] * v2[i];
          Q(cc[a1], cc[a2]) += sum;
        }
      }
    }
  }

  // Each free group: L = chol(P + reg), and S0 = sum of E Q^{-1} E' (lower, in S's slots).
  bool assemble_constant(double delta) {
    std::fill(S0_.begin(), S0_.end(), 0.0);
    int failed = 0;
    const bool wide = small_dense::wide_kernels();
    const Index nb = static_cast<Index>(blocks_.size());
    double* sv = S0_.data();
#pragma omp parallel for num_threads(work_threads()) schedule(dynamic, 32)
    for (Index k = 0; k < nb; ++k) {
      Block& b = blocks_[static_cast<std::size_t>(k)];
      for (FreeGroup& g : b.groups) {
        Work& w = work();
        if (g.owner >= 0) {  // L and Y are its owner's, computed above in this loop
          dispatch_block_size(g.n, [&](auto size) {
            add_gram<decltype(size)::value>(wide, g.L, g.E, g.Y, w.z.data(), w.m.data(),
                                            gram0_.data() + b.gram0_offset + g.slots_begin, true);
          });
          continue;
        }
        Eigen::Map<Matrix> L = g.L.map();
        L = g.P.map();
        for (Index i = 0; i < g.n; ++i) {
          double& qii = L(i, i);
          qii += delta * (qii > 0 ? std::min(1.0, qii) : 1.0);
        }
        bool ok = false;
        dispatch_block_size(g.n, [&](auto size) {
          constexpr int N = decltype(size)::value;
          ok = small_dense::cholesky_prepared<N>(wide, g.L.data(), g.n);
          if (ok)
            add_gram<N>(wide, g.L, g.E, g.Y, w.z.data(), w.m.data(),
                        gram0_.data() + b.gram0_offset + g.slots_begin);
        });
        if (!ok) {
#pragma omp atomic write
          failed = 1;
          continue;
        }
      }
    }
    if (failed) return false;
    gather(group_gather_, gram0_.data(), sv);
    return true;
  }

  // The index lists the solves' passes read, copied block after block into fresh storage (the
  // old copies freed only after all are made), so that they lie in memory in the order the
  // passes read them. describe_block built them on the threads, interleaved with its scratch,
  // and a pass then waited on a scattered heap line per list and block: this cut the block
  // passes' time by 12% at 9450 elements (docs/performance.md, session 14). It relies on the
  // allocator placing consecutive allocations next to each other, as glibc's does; with one
  // that does not, the lists are as before.
  void relocate_lists_in_block_order() {
    struct Lists {
      std::vector<Index> global_rows, cvar, fvar;
      std::vector<ConeBlock> cones;
      std::vector<Index> cone_cols;
      std::vector<FreeGroup> groups;
      std::vector<Index> group_rows;
    };
    std::vector<Lists> fresh(blocks_.size());
    for (std::size_t k = 0; k < blocks_.size(); ++k) {
      const Block& b = blocks_[k];
      fresh[k] = Lists{b.global_rows, b.cvar, b.fvar, b.cones, b.cone_cols, b.groups, b.group_rows};
    }
    for (std::size_t k = 0; k < blocks_.size(); ++k) {
      Block& b = blocks_[k];
      Lists& f = fresh[k];
      b.global_rows.swap(f.global_rows);
      b.cvar.swap(f.cvar);
      b.fvar.swap(f.fvar);
      b.cones.swap(f.cones);
      b.cone_cols.swap(f.cone_cols);
      b.groups.swap(f.groups);
      b.group_rows.swap(f.group_rows);
    }
  }

  // Adds one solve_columns call's bytes to traffic_ (see traffic()).
  void count_traffic(int cols, bool paired) {
    // Per column: x and the right-hand side's two parts read or written once in each pass, the
    // cones' W^{-T} rz written in the first and read in the second; the cones' scalings (wbar,
    // lambda) read once per pass.
    const double n = static_cast<double>(n_), m = static_cast<double>(cones_->rows());
    const double vectors = static_cast<double>(sizeof(double)) * (cols * 4.0 * (n + m) + 2.0 * m);
    traffic_.blocks += 2.0 * static_cast<double>(hot_bytes_ + pass_index_bytes_) + vectors;
    if constexpr (has_stored_factor_size<Backend>::value) {
      const double factor = 2.0 * static_cast<double>(sizeof(double)) *
                            static_cast<double>(backend_.stored_l());
      traffic_.triangular += (paired ? 1 : cols) * factor;
    }
  }

  // Whether backend_solve is still timing the serial and parallel triangular solves (a backend
  // with a parallel solve, more than one thread, mode not fixed by set_triangular_solve).
  bool trial_running() const {
    if constexpr (has_parallel_solve<Backend>::value) {
      int threads = 1;
#ifdef _OPENMP
      threads = omp_get_max_threads();
#endif
      return parallel_solve_ < 0 && threads > 1;
    } else {
      return false;
    }
  }

  // S y = rhs with the backend. A backend with a parallel triangular solve
  // (Supernodal::set_parallel_solve) is timed inside the solve itself: the first
  // kTrialSolves solves serial, the next kTrialSolves parallel, then the faster mode stays.
  // Whether it pays depends on the factor's shape and the load, so it is measured here, on
  // this S, rather than fixed (docs/performance.md).
  void backend_solve(Vector& rhs) {
    if constexpr (has_parallel_solve<Backend>::value) {
      if (trial_running()) {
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

  // S [y0 y1] = [rhs0 rhs1] in one pass over the factor (Supernodal::solve_in_place(Matrix&):
  // L is read from memory once for both columns). Returns false, having done nothing, when the
  // backend has no multi-column solve or the serial/parallel trial of backend_solve is still
  // running (its timings are per single solve).
  bool backend_pair_solve() {
    if constexpr (has_multi_column_solve<Backend>::value) {
      if (trial_running()) return false;
      const Index n = y_[0].size();
      pair_y_.resize(n, 2);
      pair_y_.col(0) = y_[0];
      pair_y_.col(1) = y_[1];
      backend_.solve_in_place(pair_y_);
      y_[0] = pair_y_.col(0);
      y_[1] = pair_y_.col(1);
      return true;
    } else {
      return false;
    }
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
  SparseMatrix S_;
  std::vector<Index> diag_slot_;
  // The blocks' terms (Block::gram_offset, gram0_offset, y_offset) and their gathers into S_,
  // S0_ and y_ (build_gathers).
  std::vector<double> gram_, gram0_;
  Vector y_terms_[2];
  Gather s_gather_, group_gather_, y_gather_;
  Backend backend_;
  Vector y_[2], rzw_[2];  // per right-hand side column of solve_columns
  Matrix pair_y_;         // both columns of y_ for backend_pair_solve
  Vector border_g_;       // the global variables' part of a solve (nglob_ > 0)
  double assemble_s_ = 0, factor_s_ = 0, solve_s_ = 0, triangular_s_ = 0;
  std::size_t hot_bytes_ = 0, pass_index_bytes_ = 0;  // what one block pass reads (traffic())
  Traffic traffic_;
  double setup_phase_s_[4] = {0, 0, 0, 0};
  static constexpr int kTrialSolves = 3;  // timed solves per mode before choosing
  int parallel_solve_ = -1;               // -1: not chosen yet, 0: serial, 1: parallel
  TriangularSolve mode_ = TriangularSolve::Automatic;
  int trial_solves_ = 0;
  double trial_s_[2] = {0, 0};
};

}  // namespace detail
}  // namespace coneflow
