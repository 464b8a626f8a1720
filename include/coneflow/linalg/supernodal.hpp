// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// In-header supernodal multifrontal sparse Cholesky (LL') on Eigen's dense kernels: the
/// default LinearBackend for the IPM's Schur complement (3D P2 stiffness pattern).

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <functional>
#include <memory>
#include <numeric>
#include <type_traits>
#include <vector>
#ifdef _OPENMP
#include <omp.h>
#endif

#include "coneflow/core/error.hpp"
#include "coneflow/core/types.hpp"
#include "coneflow/linalg/amd_ordering.hpp"
#include "coneflow/linalg/blas_kernels.hpp"
#include "coneflow/linalg/nested_dissection.hpp"
#include "coneflow/linalg/page_buffer.hpp"
#include "coneflow/linalg/simd_gemm.hpp"

namespace coneflow {
namespace backend {

/// LinearBackend (docs/concepts/linear_backend.md): supernodal multifrontal Cholesky.
///
/// analyze_pattern: fill-reducing ordering (the Ordering policy, perm[new] = old), elimination
/// tree (Liu), postorder, column counts (Gilbert-Ng-Peyton), fundamental supernodes, relaxed
/// amalgamation (CHOLMOD's rule: merge a child into its parent while the merged block has at most
/// 4 columns, or <= 16 columns and < 80% explicit zeros, <= 48 and < 10%, or < 5% zeros), row
/// structure per supernode, the maps that scatter A and the children's update matrices, and the
/// tree schedule for the OpenMP threads and the update-matrix storage. factorize: per supernode,
/// assemble A's columns and the children's update matrices (extend-add), dense LL' of the
/// diagonal block, triangular solve of the rows below, rank update of the new update matrix; no
/// allocation of its own. With more than one thread at analyze_pattern, the supernodal tree is
/// split into independent subtrees (shared by a dynamic loop, each on its own update-matrix
/// stack, in postorder) and the top separators above them (each with its own update-matrix
/// slot, run when its last child finishes; their big dense kernels are split over the idle
/// threads by taskloops). The factor
/// is the serial one up to the rounding of the split kernels. solve_in_place: forward and
/// backward substitution by supernodes.
///
/// Takes the lower triangle (diagonal included) of an SPD matrix in CSC form (n x n).
/// Kernels: SimdKernels (default: our AVX2/AVX-512 product chosen at run time for the CPU,
/// linalg/simd_gemm.hpp), EigenKernels (Eigen's, compiled for the build's instruction set) or
/// BlasKernels (the process's BLAS/LAPACK, linalg/blas_kernels.hpp).
template <class Ordering = NestedDissectionOrdering, class Kernels = SimdKernels>
class BasicSupernodal {
  static constexpr bool use_blas = std::is_same<Kernels, BlasKernels>::value;
  static constexpr bool use_simd = std::is_same<Kernels, SimdKernels>::value;

 public:
  /// The backend in reports and benchmark tables: "supernodal" (SimdKernels), "supernodal-blas"
  /// or "supernodal-eigen", so that runs with different kernels are told apart.
  static constexpr const char* name = use_blas   ? "supernodal-blas"
                                      : use_simd ? "supernodal"
                                                 : "supernodal-eigen";

  BasicSupernodal() = default;
  /// A backend whose fill-reducing ordering is `ordering` (an ordering policy with its settings,
  /// e.g. a NestedDissectionOrdering with another leaf_size); the default constructor uses
  /// Ordering's defaults.
  explicit BasicSupernodal(Ordering ordering) : ordering_(std::move(ordering)) {}

  /// SimdKernels only: the instruction set of the dense products, by default the best this CPU
  /// has (SimdIsa::None on a CPU without AVX2+FMA: Eigen's kernels throughout). A lower one can
  /// be chosen (tests, benchmarks); one the CPU lacks is an Error.
  /// With EigenKernels or BlasKernels only None is allowed: those kernels have no instruction
  /// set to choose, and a request they would silently ignore is an Error.
  void set_instruction_set(SimdIsa isa) {
    if (!use_simd && isa != SimdIsa::None)
      throw Error(detail::concat("backend::", name, "::set_instruction_set: ",
                                 detail::simd::to_string(isa),
                                 " has no effect on this backend's kernels (allowed: none; the "
                                 "SIMD kernels are backend::Supernodal's)"));
    if (!detail::simd::supported(isa))
      throw Error(detail::concat("backend::Supernodal::set_instruction_set: ",
                                 detail::simd::to_string(isa),
                                 " is not supported by this CPU or compiler (allowed: none up to ",
                                 detail::simd::to_string(detail::simd::best_isa()), ")"));
    isa_ = isa;
  }
  /// The instruction set the dense products use (None for EigenKernels and BlasKernels).
  SimdIsa instruction_set() const { return use_simd ? isa_ : SimdIsa::None; }

  /// The ordering policy (settable before analyze_pattern, e.g. leaf size of nested dissection).
  Ordering& ordering() { return ordering_; }

  /// Dense kernels (diagonal LL', triangular solve, update) of more than `flops` operations are
  /// split over the OpenMP threads (omp_get_max_threads(); no effect without OpenMP). Default
  /// 5e7 (~10 ms of work); 0 splits every kernel (used by the tests).
  void set_parallel_threshold(double flops) { parallel_flops_ = flops; }

  /// Whether solve_in_place runs the subtrees of the tree schedule on the OpenMP threads (off by
  /// default: the solves are memory-bound and, on the shared 2-core machine at load ~7, 2 threads
  /// were not faster than 1 at 5k and 20k elements; docs/concepts/linear_backend.md).
  void set_parallel_solve(bool on) { parallel_solve_ = on; }

  /// Symbolic analysis: once per sparsity pattern.
  void analyze_pattern(const SparseMatrix& lower_in) {
    if (lower_in.rows() != lower_in.cols())
      detail::throw_invalid("backend::Supernodal matrix rows", lower_in.rows(),
                            detail::concat("equal to cols = ", lower_in.cols()));
    const SparseMatrix* lower = &lower_in;
    SparseMatrix compressed;
    if (!lower_in.isCompressed()) {
      compressed = lower_in;
      compressed.makeCompressed();
      lower = &compressed;
    }
    analyzed_ = false;
    ok_ = false;
    if (use_blas && !detail::blas_api().ok())
      throw Error(detail::concat("backend::BasicSupernodal<..., BlasKernels>: BLAS/LAPACK ",
                                 detail::blas_api().source));
    n_ = static_cast<Index>(lower->rows());
    nnz_a_ = static_cast<std::int64_t>(lower->nonZeros());
    const std::size_t n = static_cast<std::size_t>(n_);

    // 1. Fill-reducing ordering.
    std::vector<Index> perm0 = n_ > 0 ? ordering_(*lower) : std::vector<Index>{};
    check_permutation(perm0);
    std::vector<Index> inv0(n);
    for (Index k = 0; k < n_; ++k) inv0[perm0[k]] = k;

    // 2. Elimination tree of P A P' (Liu: rows of the upper triangle, path compression), then
    //    its postorder, which makes every supernode a contiguous range of columns.
    std::vector<Index> ptr, idx, src;
    permuted_upper(*lower, inv0, ptr, idx);
    std::vector<Index> parent0 = elimination_tree(ptr, idx);
    std::vector<Index> post = postorder(parent0);
    perm_.resize(n);
    std::vector<Index> inv_post(n);
    for (Index k = 0; k < n_; ++k) inv_post[post[k]] = k;
    for (Index k = 0; k < n_; ++k) perm_[k] = perm0[post[k]];
    std::vector<Index> inv(n);
    for (Index k = 0; k < n_; ++k) inv[perm_[k]] = k;
    std::vector<Index> parent(n);
    for (Index k = 0; k < n_; ++k) {
      const Index p = parent0[post[k]];
      parent[k] = p < 0 ? -1 : inv_post[p];
    }

    // 3. Permuted lower triangle with the source position of every entry.
    permuted_lower(*lower, inv, ptr, idx, src);

    // 4. Column counts of L (diagonal included).
    std::vector<Index> count = column_counts(parent, ptr, idx);

    // 5. Fundamental supernodes, then relaxed amalgamation.
    std::vector<Index> nchild(n, 0);
    for (Index j = 0; j < n_; ++j)
      if (parent[j] >= 0) ++nchild[parent[j]];
    struct Group {
      Index first, last, rows;  // columns [first, last]; rows of the first column, diagonal incl.
      std::int64_t nnz;         // true nonzeros of L in these columns
    };
    std::vector<Group> stack;
    for (Index j = 0; j < n_;) {
      Group b{j, j, count[j], count[j]};
      while (b.last + 1 < n_ && parent[b.last] == b.last + 1 && nchild[b.last + 1] == 1 &&
             count[b.last] == count[b.last + 1] + 1) {
        ++b.last;
        b.nnz += count[b.last];
      }
      j = b.last + 1;
      while (!stack.empty()) {
        const Group& s = stack.back();
        if (s.last + 1 != b.first || parent[s.last] < b.first || parent[s.last] > b.last) break;
        const std::int64_t w = b.last - s.first + 1;
        const std::int64_t r = (s.last - s.first + 1) + b.rows;
        const std::int64_t storage = w * r - w * (w - 1) / 2;
        const std::int64_t nnz = s.nnz + b.nnz;
        const double zeros = static_cast<double>(storage - nnz) / static_cast<double>(storage);
        const bool merge = w <= 4 || (w <= 16 && zeros < 0.8) || (w <= 48 && zeros < 0.1) ||
                           zeros < 0.05;
        if (!merge) break;
        b = Group{s.first, b.last, static_cast<Index>(r), nnz};
        stack.pop_back();
      }
      stack.push_back(b);
    }
    const Index ns = static_cast<Index>(stack.size());
    ns_ = ns;
    sn_start_.resize(static_cast<std::size_t>(ns) + 1);
    col_sn_.resize(n);
    for (Index s = 0; s < ns; ++s) {
      sn_start_[s] = stack[s].first;
      for (Index j = stack[s].first; j <= stack[s].last; ++j) col_sn_[j] = s;
    }
    sn_start_[ns] = n_;
    sn_parent_.assign(static_cast<std::size_t>(ns), -1);
    for (Index s = 0; s < ns; ++s) {
      const Index p = parent[sn_start_[s + 1] - 1];
      sn_parent_[s] = p < 0 ? -1 : col_sn_[p];
    }
    // children lists (ascending, which is the stack order of their update matrices)
    child_ptr_.assign(static_cast<std::size_t>(ns) + 1, 0);
    for (Index s = 0; s < ns; ++s)
      if (sn_parent_[s] >= 0) ++child_ptr_[sn_parent_[s] + 1];
    for (Index s = 0; s < ns; ++s) child_ptr_[s + 1] += child_ptr_[s];
    child_.resize(static_cast<std::size_t>(child_ptr_[ns]));
    {
      std::vector<Index> fill(child_ptr_.begin(), child_ptr_.end() - 1);
      for (Index s = 0; s < ns; ++s)
        if (sn_parent_[s] >= 0) child_[fill[sn_parent_[s]]++] = s;
    }

    // 6. Row structure of every supernode (its columns, then the rows below, ascending), the
    //    extend-add maps (child's rows below -> position in the parent's rows) and the map of
    //    every entry of A into the panel of L that holds it.
    rows_ptr_.assign(static_cast<std::size_t>(ns) + 1, 0);
    rows_.clear();
    relmap_.clear();
    std::vector<Index> mark(n, -1), pos(n, -1);
    for (Index s = 0; s < ns; ++s) {
      const Index first = sn_start_[s], last = sn_start_[s + 1] - 1;
      const std::size_t begin = rows_.size();
      for (Index j = first; j <= last; ++j) rows_.push_back(j);
      for (Index j = first; j <= last; ++j)
        for (Index k = ptr[j]; k < ptr[j + 1]; ++k) {
          const Index i = idx[k];
          if (i > last && mark[i] != s) mark[i] = s, rows_.push_back(i);
        }
      for (Index c = child_ptr_[s]; c < child_ptr_[s + 1]; ++c) {
        const Index ch = child_[c];
        const Index wc = sn_start_[ch + 1] - sn_start_[ch];
        for (Index k = rows_ptr_[ch] + wc; k < rows_ptr_[ch + 1]; ++k) {
          const Index i = rows_[k];
          if (i > last && mark[i] != s) mark[i] = s, rows_.push_back(i);
        }
      }
      std::sort(rows_.begin() + static_cast<std::ptrdiff_t>(begin) + (last - first + 1), rows_.end());
      rows_ptr_[s + 1] = static_cast<Index>(rows_.size());
    }
    relmap_.assign(rows_.size(), -1);
    lx_ptr_.assign(static_cast<std::size_t>(ns) + 1, 0);
    amap_.resize(src.size());
    asrc_ = src;
    std::size_t max_below = 0;
    for (Index s = 0; s < ns; ++s) {
      const Index first = sn_start_[s], w = sn_start_[s + 1] - first;
      const Index r = rows_ptr_[s + 1] - rows_ptr_[s];
      for (Index k = 0; k < r; ++k) pos[rows_[rows_ptr_[s] + k]] = k;
      for (Index c = child_ptr_[s]; c < child_ptr_[s + 1]; ++c) {
        const Index ch = child_[c];
        const Index wc = sn_start_[ch + 1] - sn_start_[ch];
        for (Index k = rows_ptr_[ch] + wc; k < rows_ptr_[ch + 1]; ++k) {
          const Index p = pos[rows_[k]];
          if (p < 0 || p >= r || rows_[rows_ptr_[s] + p] != rows_[k])
            throw Error("backend::Supernodal: internal error, child row not in parent structure");
          relmap_[k] = p;
        }
      }
      for (Index j = first; j < first + w; ++j)
        for (Index k = ptr[j]; k < ptr[j + 1]; ++k)
          amap_[k] = static_cast<std::int64_t>(j - first) * r + pos[idx[k]];
      lx_ptr_[s + 1] = lx_ptr_[s] + static_cast<std::int64_t>(r) * w;
      max_below = std::max(max_below, static_cast<std::size_t>(r));
    }
    a_ptr_.assign(static_cast<std::size_t>(ns) + 1, 0);
    for (Index s = 0; s <= ns; ++s) a_ptr_[s] = ptr[sn_start_[s]];
    // 7. Tree schedule and update-matrix storage (sized here: factorize allocates nothing).
    const std::int64_t update_entries = schedule_tree(max_threads());
    // Uninitialised on purpose: factorize writes every entry before reading it, and zero-filling
    // here would touch (page-fault) hundreds of MB twice.
    // Fresh memory, first written by factorize: huge-page advice makes those first writes cheap.
    lx_.reset(new double[static_cast<std::size_t>(lx_ptr_[ns])]);
    detail::advise_huge_pages(lx_.get(), static_cast<std::size_t>(lx_ptr_[ns]) * sizeof(double));
    const std::size_t stack_size = static_cast<std::size_t>(std::max<std::int64_t>(update_entries, 1));
    stack_.reset(new double[stack_size]);
    detail::advise_huge_pages(stack_.get(), stack_size * sizeof(double));
    max_rows_ = static_cast<Index>(max_below);
    nnz_l_ = 0;
    flops_ = 0.0;
    for (Index j = 0; j < n_; ++j) {
      nnz_l_ += count[j];
      flops_ += static_cast<double>(count[j]) * count[j];
    }
    pattern_outer_.assign(lower->outerIndexPtr(), lower->outerIndexPtr() + n_ + 1);
    pattern_inner_.assign(lower->innerIndexPtr(), lower->innerIndexPtr() + lower->nonZeros());
    analyzed_ = true;
  }

  /// Numeric factorisation of a matrix with the analysed pattern; false if not positive definite.
  bool factorize(const SparseMatrix& lower) {
    if (!analyzed_) analyze_pattern(lower);
    if (lower.rows() != n_ || lower.cols() != n_ ||
        static_cast<std::int64_t>(lower.nonZeros()) != nnz_a_)
      detail::throw_invalid("backend::Supernodal::factorize matrix nonzeros", lower.nonZeros(),
                            detail::concat("the analysed pattern (", n_, " x ", n_, ", ", nnz_a_,
                                           " nonzeros)"));
    ok_ = false;
    if (!lower.isCompressed()) {
      // Rare: fall back to a compressed copy so the source map stays valid.
      SparseMatrix c = lower;
      c.makeCompressed();
      return factorize(c);
    }
    // O(nnz(A)) guard: a different pattern with the same count would silently give garbage.
    if (!std::equal(pattern_outer_.begin(), pattern_outer_.end(), lower.outerIndexPtr()) ||
        !std::equal(pattern_inner_.begin(), pattern_inner_.end(), lower.innerIndexPtr()))
      throw Error("backend::Supernodal::factorize: the sparsity pattern differs from the one "
                  "given to analyze_pattern (call analyze_pattern again)");
    const double* values = lower.valuePtr();
    if (top_nodes_.empty() && tasks_.size() == 1) {
      // One subtree (one thread at analyze_pattern): the serial postorder, no parallel region,
      // so the big kernels are still split over the threads.
      ok_ = factor_range(tasks_[0], values);
      return ok_;
    }
    // Subtrees are independent tasks; a separator (top node) runs, on the thread of whichever of
    // its children finishes last, once its children counter reaches zero. Every node does the
    // same arithmetic in the same order (children's updates added in ascending order) whatever
    // thread runs it, so the factor depends on the schedule only through the split kernels.
    for (Index s : top_nodes_)
      pending_[s].store(child_ptr_[s + 1] - child_ptr_[s], std::memory_order_relaxed);
    // A dynamic loop over the tasks rather than OpenMP tasks: the same schedule (climb needs no
    // task of its own), without the task descriptors the runtime allocates per factorisation.
    std::atomic<bool> failed{false};
    const Index count = static_cast<Index>(tasks_.size());
#ifdef _OPENMP
#pragma omp parallel for schedule(dynamic, 1)
#endif
    for (Index t = 0; t < count; ++t) {
      const SubtreeTask& task = tasks_[static_cast<std::size_t>(t)];
      if (!failed.load(std::memory_order_relaxed)) {
        if (factor_range(task, values))
          climb(task.last, values, failed);
        else
          failed.store(true);
      }
    }
    if (failed.load()) return false;
    ok_ = true;
    return true;
  }

  /// Whether the last factorisation succeeded.
  bool ok() const { return ok_; }

  /// Overwrites rhs (size n) with the solution of A x = rhs; requires ok(). Works in scratch
  /// vectors of the object, sized on the first call: no allocation per solve, but two threads
  /// must not solve with the same object at once.
  void solve_in_place(Vector& rhs) const {
    solve_columns(rhs, solve_y_, solve_tmp_, solve_z_);
  }

  /// Solves L L' X = B in place for the columns of `rhs` (n x k): the factor is read from memory
  /// once for all k columns (the solves are bound by reading L), in column blocks of about
  /// 256 KiB whose products for every column run while the block is in cache; each column equals
  /// its solve_in_place(Vector&) up to rounding. Same scratch rules as that overload: sized on
  /// the first call with k columns, not reentrant.
  void solve_in_place(Matrix& rhs) const {
    solve_columns(rhs, solve_ym_, solve_tmp_, solve_z_);
  }

  /// Nonzeros of the factor L (diagonal included), excluding the explicit zeros of amalgamation.
  std::int64_t nnz_l() const { return nnz_l_; }
  /// Floating-point operations of one factorisation counted on the true pattern of L: the sum of
  /// the squared column counts, the convention of CHOLMOD's Common::fl (so the two compare).
  double flops() const { return flops_; }
  /// Entries stored for L (with the explicit zeros of relaxed supernodes).
  std::int64_t stored_l() const { return analyzed_ ? lx_ptr_[ns_] : 0; }
  /// Number of supernodes.
  Index supernodes() const { return ns_; }
  /// The fill-reducing permutation used, perm[new] = old (after postordering).
  const std::vector<Index>& permutation() const { return perm_; }
  /// Independent subtrees that factorize shares over the threads (1 when analyze_pattern saw one
  /// thread: the serial postorder). Chosen in analyze_pattern for omp_get_max_threads() threads.
  std::size_t subtree_tasks() const { return tasks_.size(); }
  /// Supernodes above the subtrees (the top separators), factored once their children are done.
  std::size_t top_supernodes() const { return top_nodes_.size(); }
  /// Doubles held for update matrices (per-subtree stacks plus one slot per top supernode).
  std::int64_t update_storage() const { return update_entries_; }

  /// The factor L of P A P' (P = permutation()), n x n lower triangular with the explicit zeros of
  /// relaxed supernodes; requires ok(). Allocates: for tests and inspection, not the IPM loop.
  SparseMatrix factor_l() const {
    if (!ok_) throw Error("backend::Supernodal::factor_l: no successful factorisation");
    std::vector<Triplet> t;
    t.reserve(static_cast<std::size_t>(lx_ptr_[ns_]));
    for (Index s = 0; s < ns_; ++s) {
      const Index first = sn_start_[s], w = sn_start_[s + 1] - first;
      const Index r = rows_ptr_[s + 1] - rows_ptr_[s];
      const double* panel = lx_.get() + lx_ptr_[s];
      for (Index k = 0; k < w; ++k)
        for (Index i = k; i < r; ++i)
          t.emplace_back(rows_[rows_ptr_[s] + i], first + k, panel[static_cast<std::ptrdiff_t>(k) * r + i]);
    }
    SparseMatrix l(n_, n_);
    l.setFromTriplets(t.begin(), t.end());
    return l;
  }

 private:
  void check_permutation(const std::vector<Index>& p) const {
    if (static_cast<Index>(p.size()) != n_)
      detail::throw_invalid("backend::Supernodal ordering size", p.size(), detail::concat("n = ", n_));
    std::vector<char> seen(p.size(), 0);
    for (Index v : p) {
      if (v < 0 || v >= n_ || seen[v])
        detail::throw_invalid("backend::Supernodal ordering entry", v,
                              "a permutation of 0..n-1 (each index once)");
      seen[v] = 1;
    }
  }

  // Pattern of the upper triangle of P A P' (column k: rows < k), CSC.
  void permuted_upper(const SparseMatrix& lower, const std::vector<Index>& inv,
                      std::vector<Index>& ptr, std::vector<Index>& idx) const {
    ptr.assign(static_cast<std::size_t>(n_) + 1, 0);
    for (Index j = 0; j < n_; ++j)
      for (SparseMatrix::InnerIterator it(lower, j); it; ++it) {
        const Index a = inv[it.row()], b = inv[j];
        if (a != b) ++ptr[std::max(a, b) + 1];
      }
    for (Index j = 0; j < n_; ++j) ptr[j + 1] += ptr[j];
    idx.resize(static_cast<std::size_t>(ptr[n_]));
    std::vector<Index> fill(ptr.begin(), ptr.end() - 1);
    for (Index j = 0; j < n_; ++j)
      for (SparseMatrix::InnerIterator it(lower, j); it; ++it) {
        const Index a = inv[it.row()], b = inv[j];
        if (a != b) idx[fill[std::max(a, b)]++] = std::min(a, b);
      }
  }

  // Lower triangle of P A P' (column j: rows >= j, sorted), with src = position in `lower`.
  void permuted_lower(const SparseMatrix& lower, const std::vector<Index>& inv,
                      std::vector<Index>& ptr, std::vector<Index>& idx,
                      std::vector<Index>& src) const {
    ptr.assign(static_cast<std::size_t>(n_) + 1, 0);
    const Index* outer = lower.outerIndexPtr();
    const Index* inner = lower.innerIndexPtr();
    for (Index j = 0; j < n_; ++j)
      for (Index k = outer[j]; k < outer[j + 1]; ++k)
        ++ptr[std::min(inv[inner[k]], inv[j]) + 1];
    for (Index j = 0; j < n_; ++j) ptr[j + 1] += ptr[j];
    idx.resize(static_cast<std::size_t>(ptr[n_]));
    src.resize(idx.size());
    std::vector<Index> fill(ptr.begin(), ptr.end() - 1);
    for (Index j = 0; j < n_; ++j)
      for (Index k = outer[j]; k < outer[j + 1]; ++k) {
        const Index a = inv[inner[k]], b = inv[j];
        const Index c = std::min(a, b), q = fill[c]++;
        idx[q] = std::max(a, b);
        src[q] = k;
      }
    // Sort each column by row (keeps amap_ accesses in increasing order).
    std::vector<std::pair<Index, Index>> buf;
    for (Index j = 0; j < n_; ++j) {
      buf.clear();
      for (Index k = ptr[j]; k < ptr[j + 1]; ++k) buf.emplace_back(idx[k], src[k]);
      std::sort(buf.begin(), buf.end());
      for (Index k = ptr[j]; k < ptr[j + 1]; ++k)
        idx[k] = buf[k - ptr[j]].first, src[k] = buf[k - ptr[j]].second;
    }
  }

  std::vector<Index> elimination_tree(const std::vector<Index>& ptr,
                                      const std::vector<Index>& idx) const {
    std::vector<Index> parent(static_cast<std::size_t>(n_), -1), ancestor(static_cast<std::size_t>(n_), -1);
    for (Index k = 0; k < n_; ++k)
      for (Index q = ptr[k]; q < ptr[k + 1]; ++q)
        for (Index i = idx[q]; i != -1 && i < k;) {
          const Index next = ancestor[i];
          ancestor[i] = k;
          if (next == -1) parent[i] = k;
          i = next;
        }
    return parent;
  }

  std::vector<Index> postorder(const std::vector<Index>& parent) const {
    const std::size_t n = static_cast<std::size_t>(n_);
    std::vector<Index> head(n, -1), next(n, -1), post, stack;
    post.reserve(n);
    for (Index j = n_ - 1; j >= 0; --j)
      if (parent[j] >= 0) next[j] = head[parent[j]], head[parent[j]] = j;
    for (Index root = 0; root < n_; ++root) {
      if (parent[root] >= 0) continue;
      stack.push_back(root);
      while (!stack.empty()) {
        const Index p = stack.back();
        const Index c = head[p];
        if (c == -1) {
          stack.pop_back();
          post.push_back(p);
        } else {
          head[p] = next[c];
          stack.push_back(c);
        }
      }
    }
    return post;
  }

  // Gilbert-Ng-Peyton column counts for a postordered etree: c(j) = number of row subtrees that
  // contain j, summed from +1 at each leaf of a row subtree and -1 at the least common ancestor of
  // consecutive leaves and at the parent of each row's own node.
  std::vector<Index> column_counts(const std::vector<Index>& parent, const std::vector<Index>& ptr,
                                   const std::vector<Index>& idx) const {
    const std::size_t n = static_cast<std::size_t>(n_);
    std::vector<Index> first(n, -1), delta(n, 0), last_seen(n, -1), prev_leaf(n, -1), uf(n);
    for (Index k = 0; k < n_; ++k) {
      delta[k] = first[k] == -1 ? 1 : 0;  // etree leaf: its row subtree is itself
      for (Index j = k; j != -1 && first[j] == -1; j = parent[j]) first[j] = k;
    }
    std::iota(uf.begin(), uf.end(), 0);
    for (Index j = 0; j < n_; ++j) {
      if (parent[j] >= 0) --delta[parent[j]];
      for (Index q = ptr[j]; q < ptr[j + 1]; ++q) {
        const Index i = idx[q];
        if (i <= j) continue;
        if (last_seen[i] < first[j]) {  // j is a leaf of row subtree i
          ++delta[j];
          const Index pl = prev_leaf[i];
          if (pl != -1) {
            Index root = pl;
            while (uf[root] != root) root = uf[root];
            for (Index v = pl; v != root;) {  // path compression
              const Index nx = uf[v];
              uf[v] = root;
              v = nx;
            }
            --delta[root];  // root = least common ancestor of pl and j
          }
          prev_leaf[i] = j;
        }
        last_seen[i] = j;
      }
      if (parent[j] >= 0) uf[j] = parent[j];
    }
    for (Index j = 0; j < n_; ++j)
      if (parent[j] >= 0) delta[parent[j]] += delta[j];
    return delta;
  }

  using Block = Eigen::Ref<Matrix, 0, Eigen::OuterStride<>>;

  /// A subtree of the supernodal tree: supernodes [first, last] (contiguous in postorder, last is
  /// its root), factored serially on its own update-matrix stack starting at stack_[base].
  struct SubtreeTask {
    Index first, last;
    std::int64_t base;
    double work;
  };

  static int max_threads() {
#ifdef _OPENMP
    return omp_get_max_threads();
#else
    return 1;
#endif
  }

  static int thread_id() {
#ifdef _OPENMP
    return omp_get_thread_num();
#else
    return 0;
#endif
  }

  // Forward substitution with supernode s: y_s <- L_ss^-1 y_s, then the rows below get
  // -L_bs y_s, into y, or (z != nullptr, a subtree task) into z for the top columns.
  // solve_in_place for a Vector or an n x k Matrix `rhs` (Y).
  // y, tmp, z: work storage, resized only when too small.
  template <class Y>
  void solve_columns(Y& rhs, Y& y, Vector& tmp, Vector& z) const {
    if (!ok_) throw Error("backend::Supernodal::solve_in_place: no successful factorisation");
    if (rhs.rows() != n_)
      detail::throw_invalid("backend::Supernodal::solve_in_place rhs size", rhs.rows(),
                            detail::concat("n = ", n_));
    const Index k = static_cast<Index>(rhs.cols());
    y.resize(n_, k);
    for (Index i = 0; i < n_; ++i) y.row(i) = rhs.row(perm_[i]);
    const int threads = max_threads();
    if (!parallel_solve_ || tasks_.size() <= 1 || threads <= 1) {
      if (tmp.size() < max_rows_ * k) tmp.resize(max_rows_ * k);
      for (Index s = 0; s < ns_; ++s) forward_node(s, y, tmp.data(), nullptr);
      for (Index s = ns_ - 1; s >= 0; --s) backward_node(s, y, tmp.data());
    } else {
      // Same subtree schedule as factorize. Forward: a subtree writes its own columns and the
      // top columns; the latter go to a buffer per task, summed in task order afterwards (no
      // race, same result for any thread count). Backward: the top first, then every subtree
      // reads the (final) top columns and writes only its own.
      const std::size_t nt = top_cols_.size(), tasks = tasks_.size();
      const std::ptrdiff_t per_thread = static_cast<std::ptrdiff_t>(max_rows_) * k;
      const std::ptrdiff_t per_task = static_cast<std::ptrdiff_t>(nt) * k;
      if (tmp.size() < static_cast<Index>(threads) * max_rows_ * k)
        tmp.resize(static_cast<Index>(threads) * max_rows_ * k);
      const Index z_size = static_cast<Index>(tasks) * static_cast<Index>(nt) * k;
      if (z.size() < z_size) z.resize(z_size);  // shared by the 1- and k-column solves
      z.head(z_size).setZero();
      const Index count = static_cast<Index>(tasks);
#ifdef _OPENMP
#pragma omp parallel for schedule(dynamic, 1)
#endif
      for (Index t = 0; t < count; ++t) {
        double* scratch = tmp.data() + static_cast<std::ptrdiff_t>(thread_id()) * per_thread;
        double* zt = z.data() + static_cast<std::ptrdiff_t>(t) * per_task;
        for (Index s = tasks_[t].first; s <= tasks_[t].last; ++s) forward_node(s, y, scratch, zt);
      }
      // z of a task: nt x k, column-major (column c of the top entries at c * nt).
      for (std::size_t t = 0; t < tasks; ++t)
        for (Index c = 0; c < k; ++c)
          for (std::size_t q = 0; q < nt; ++q)
            y(top_cols_[q], c) -= z[static_cast<Index>(t * nt * k + c * nt + q)];
      for (Index s : top_nodes_) forward_node(s, y, tmp.data(), nullptr);
      for (auto it = top_nodes_.rbegin(); it != top_nodes_.rend(); ++it)
        backward_node(*it, y, tmp.data());
#ifdef _OPENMP
#pragma omp parallel for schedule(dynamic, 1)
#endif
      for (Index t = 0; t < count; ++t) {
        double* scratch = tmp.data() + static_cast<std::ptrdiff_t>(thread_id()) * per_thread;
        for (Index s = tasks_[t].last; s >= tasks_[t].first; --s) backward_node(s, y, scratch);
      }
    }
    for (Index i = 0; i < n_; ++i) rhs.row(perm_[i]) = y.row(i);
  }

  // Columns of supernode s taken together by a multi-column solve: about 256 KiB of the factor
  // (r rows of it), at least 8. Each column's products then read that block from cache, so L
  // comes from memory once for all of them. (For one column the unblocked form is faster: one
  // GEMV over the whole panel, 0.083 against 0.111 s at 20k elements.)
  static Index solve_block_width(Index r, Index w) {
    constexpr Index kBlockDoubles = 32768;
    return std::min(w, std::max<Index>(8, kBlockDoubles / std::max<Index>(r, 1)));
  }

  // Forward substitution through supernode s for the k columns of y (a Vector or n x k Matrix):
  // y_s <- L_ss^-1 y_s and t = L_bs y_s, in one pass over the panel for one column, by column
  // blocks (solve_block_width) for several; the rows below get -t in y or, for top columns
  // (top_index_), +t in z (nt x k).
  template <class Y>
  void forward_node(Index s, Y& y, double* tmp, double* z) const {
    using CMap = Eigen::Map<const Matrix, 0, Eigen::OuterStride<>>;
    using Panel = Eigen::Matrix<double, Eigen::Dynamic, Y::ColsAtCompileTime>;
    const Index first = sn_start_[s], w = sn_start_[s + 1] - first;
    const Index r = rows_ptr_[s + 1] - rows_ptr_[s], m = r - w;
    const Index k = static_cast<Index>(y.cols());
    CMap f(lx_.get() + lx_ptr_[s], r, w, Eigen::OuterStride<>(r));
    Eigen::Map<Panel> t(tmp, m, k);
    if (k == 1) {
      auto ys = y.middleRows(first, w);
      f.topRows(w).template triangularView<Eigen::Lower>().solveInPlace(ys);
      if (m > 0) {
        t.setZero();
        if (!simd_gemv_add(m, w, 1.0, f.data() + w, r, ys.data(), t.data()))
          t.noalias() = f.bottomRows(m) * ys;
      }
    } else {
      t.setZero();
      const Index bw = solve_block_width(r, w);
      for (Index j0 = 0; j0 < w; j0 += bw) {
        const Index b = std::min(bw, w - j0), rest = w - j0 - b;
        for (Index c = 0; c < k; ++c) {
          auto ys = y.col(c).segment(first, w);
          auto yb = ys.segment(j0, b);
          f.block(j0, j0, b, b).template triangularView<Eigen::Lower>().solveInPlace(yb);
          const double* below = f.data() + j0 * r;  // column j0 of the panel
          if (rest > 0 &&
              !simd_gemv_add(rest, b, -1.0, below + j0 + b, r, yb.data(), ys.data() + j0 + b))
            ys.tail(rest).noalias() -= f.block(j0 + b, j0, rest, b) * yb;
          if (m > 0 && !simd_gemv_add(m, b, 1.0, below + w, r, yb.data(), t.col(c).data()))
            t.col(c).noalias() += f.block(w, j0, m, b) * yb;
        }
      }
    }
    if (m == 0) return;
    const Index* rows = rows_.data() + rows_ptr_[s] + w;
    const std::ptrdiff_t nt = static_cast<std::ptrdiff_t>(top_cols_.size());
    for (Index c = 0; c < k; ++c) {
      if (z == nullptr) {
        for (Index i = 0; i < m; ++i) y(rows[i], c) -= t(i, c);
      } else {
        double* zc = z + c * nt;
        for (Index i = 0; i < m; ++i) {
          const Index q = top_index_[rows[i]];
          if (q >= 0)
            zc[q] += t(i, c);
          else
            y(rows[i], c) -= t(i, c);
        }
      }
    }
  }
  // Backward substitution through supernode s: y_s <- L_ss^-T (y_s - L_bs' y_b), with the
  // column blocks of forward_node (last block first) for several columns.
  template <class Y>
  void backward_node(Index s, Y& y, double* tmp) const {
    using CMap = Eigen::Map<const Matrix, 0, Eigen::OuterStride<>>;
    using Panel = Eigen::Matrix<double, Eigen::Dynamic, Y::ColsAtCompileTime>;
    const Index first = sn_start_[s], w = sn_start_[s + 1] - first;
    const Index r = rows_ptr_[s + 1] - rows_ptr_[s], m = r - w;
    const Index k = static_cast<Index>(y.cols());
    CMap f(lx_.get() + lx_ptr_[s], r, w, Eigen::OuterStride<>(r));
    Eigen::Map<Panel> t(tmp, m, k);
    const Index* rows = rows_.data() + rows_ptr_[s] + w;
    for (Index i = 0; i < m; ++i) t.row(i) = y.row(rows[i]);
    if (k == 1) {
      auto ys = y.middleRows(first, w);
      if (m > 0 && !simd_gemv_t_sub(m, w, f.data() + w, r, t.data(), ys.data()))
        ys.noalias() -= f.bottomRows(m).transpose() * t;
      f.topRows(w).transpose().template triangularView<Eigen::Upper>().solveInPlace(ys);
      return;
    }
    const Index bw = solve_block_width(r, w);
    for (Index j0 = (w - 1) / bw * bw; j0 >= 0; j0 -= bw) {
      const Index b = std::min(bw, w - j0), rest = w - j0 - b;
      for (Index c = 0; c < k; ++c) {
        auto ys = y.col(c).segment(first, w);
        auto yb = ys.segment(j0, b);
        const double* below = f.data() + j0 * r;  // column j0 of the panel
        if (m > 0 && !simd_gemv_t_sub(m, b, below + w, r, t.col(c).data(), yb.data()))
          yb.noalias() -= f.block(w, j0, m, b).transpose() * t.col(c);
        if (rest > 0 &&
            !simd_gemv_t_sub(rest, b, below + j0 + b, r, ys.data() + j0 + b, yb.data()))
          yb.noalias() -= f.block(j0 + b, j0, rest, b).transpose() * ys.tail(rest);
        f.block(j0, j0, b, b).transpose().template triangularView<Eigen::Upper>().solveInPlace(yb);
      }
    }
  }

  // Peak of the update-matrix stack when supernodes [first, last] (a union of whole subtrees) are
  // factored in postorder: children on top are consumed, the new one is built beyond them.
  std::int64_t stack_peak(Index first, Index last) const {
    std::int64_t top = 0, peak = 0;
    for (Index s = first; s <= last; ++s) {
      std::int64_t children = 0;
      for (Index c = child_ptr_[s]; c < child_ptr_[s + 1]; ++c) {
        const std::int64_t mc = below(child_[c]);
        children += mc * mc;
      }
      const std::int64_t m = below(s);
      peak = std::max(peak, top + m * m);
      top = top - children + m * m;
    }
    return peak;
  }

  // Rows of supernode s below its diagonal block (the order of its update matrix).
  Index below(Index s) const {
    return rows_ptr_[s + 1] - rows_ptr_[s] - (sn_start_[s + 1] - sn_start_[s]);
  }

  // Splits the supernodal tree for `threads` threads (Geist-Ng): start from the roots and replace
  // the heaviest subtree by its children (its root becomes a top node) until there are at least
  // 2 subtrees per thread and a greedy (largest first) assignment of them to the threads is within
  // 5% of perfect balance. Work per supernode: the flops of its three dense kernels plus its
  // assembly traffic. Lays out the update-matrix storage (a stack per subtree, a fixed slot per
  // top node) and returns its size in doubles.
  std::int64_t schedule_tree(int threads) {
    const Index ns = ns_;
    std::vector<double> work(static_cast<std::size_t>(ns)), subtree(static_cast<std::size_t>(ns), 0.0);
    std::vector<Index> first_desc(static_cast<std::size_t>(ns));
    for (Index s = 0; s < ns; ++s) first_desc[s] = s;
    for (Index s = 0; s < ns; ++s) {  // postorder: children before parents
      const double w = sn_start_[s + 1] - sn_start_[s], m = below(s), r = w + m;
      work[s] = w * w * w / 3.0 + m * w * w + m * m * w + 4.0 * (r * w + m * m);
      subtree[s] += work[s];
      const Index p = sn_parent_[s];
      if (p >= 0) subtree[p] += subtree[s], first_desc[p] = std::min(first_desc[p], first_desc[s]);
    }
    tasks_.clear();
    top_nodes_.clear();
    is_top_.assign(static_cast<std::size_t>(ns), 0);
    if (threads <= 1 || ns == 0) {
      if (ns > 0) tasks_.push_back(SubtreeTask{0, ns - 1, 0, 0.0});
    } else {
      std::vector<Index> set;
      for (Index s = 0; s < ns; ++s)
        if (sn_parent_[s] < 0) set.push_back(s);
      const std::size_t p = static_cast<std::size_t>(threads);
      std::vector<double> bins(p), sorted;
      for (;;) {
        const auto heaviest = std::max_element(
            set.begin(), set.end(), [&](Index a, Index b) { return subtree[a] < subtree[b]; });
        const Index h = *heaviest;
        if (child_ptr_[h] == child_ptr_[h + 1] || set.size() >= 32 * p) break;
        if (set.size() >= 2 * p) {
          sorted.clear();
          double total = 0.0;
          for (Index s : set) sorted.push_back(subtree[s]), total += subtree[s];
          std::sort(sorted.begin(), sorted.end(), std::greater<double>());
          std::fill(bins.begin(), bins.end(), 0.0);
          for (double v : sorted) *std::min_element(bins.begin(), bins.end()) += v;
          if (*std::max_element(bins.begin(), bins.end()) <= 1.05 * total / static_cast<double>(p))
            break;
        }
        is_top_[h] = 1;
        set.erase(heaviest);
        for (Index c = child_ptr_[h]; c < child_ptr_[h + 1]; ++c) set.push_back(child_[c]);
      }
      std::sort(set.begin(), set.end(), [&](Index a, Index b) { return subtree[a] > subtree[b]; });
      for (Index h : set) tasks_.push_back(SubtreeTask{first_desc[h], h, 0, subtree[h]});
      for (Index s = 0; s < ns; ++s)
        if (is_top_[s]) top_nodes_.push_back(s);
    }
    std::int64_t offset = 0;
    for (SubtreeTask& t : tasks_) {
      t.base = offset;
      offset += stack_peak(t.first, t.last);
    }
    u_pos_.assign(static_cast<std::size_t>(ns), 0);
    for (Index s : top_nodes_) {
      u_pos_[s] = offset;
      offset += static_cast<std::int64_t>(below(s)) * below(s);
    }
    top_index_.assign(static_cast<std::size_t>(n_), -1);
    top_cols_.clear();
    for (Index s : top_nodes_)
      for (Index j = sn_start_[s]; j < sn_start_[s + 1]; ++j)
        top_index_[j] = static_cast<Index>(top_cols_.size()), top_cols_.push_back(j);
    pending_.reset(new std::atomic<Index>[static_cast<std::size_t>(std::max<Index>(ns, 1))]);
    update_entries_ = offset;
    return offset;
  }

  // Factors the supernodes of one subtree task in postorder on its own stack.
  bool factor_range(const SubtreeTask& task, const double* values) {
    std::int64_t top = task.base;
    for (Index s = task.first; s <= task.last; ++s) {
      const std::int64_t m = below(s);
      // children's update matrices sit on top of the stack, in order; ours goes beyond them
      std::int64_t base = top;
      for (Index c = child_ptr_[s]; c < child_ptr_[s + 1]; ++c) base = std::min(base, u_pos_[child_[c]]);
      double* u = stack_.get() + top;
      if (!factor_supernode(s, values, u)) return false;
      if (m > 0 && base != top) std::copy(u, u + m * m, stack_.get() + base);
      u_pos_[s] = base;
      top = base + m * m;
    }
    return true;
  }

  // After the subtree or top node s is done: counts it off at its parent and, if it was the last
  // child, factors the parent here (and so on up the tree).
  void climb(Index s, const double* values, std::atomic<bool>& failed) {
    for (Index p = sn_parent_[s]; p >= 0 && is_top_[p]; p = sn_parent_[p]) {
      if (pending_[p].fetch_sub(1, std::memory_order_acq_rel) != 1) return;
      if (failed.load(std::memory_order_relaxed)) return;
      if (!factor_supernode(p, values, stack_.get() + u_pos_[p])) {
        failed.store(true);
        return;
      }
    }
  }

  // Assembles supernode s (A's columns and the children's update matrices), factors its
  // diagonal block, solves the rows below and writes its update matrix (below(s)^2) to u.
  bool factor_supernode(Index s, const double* values, double* u) {
    using Map = Eigen::Map<Matrix, 0, Eigen::OuterStride<>>;
    const Index w = sn_start_[s + 1] - sn_start_[s];
    const Index r = rows_ptr_[s + 1] - rows_ptr_[s];
    const Index m = r - w;
    double* panel = lx_.get() + lx_ptr_[s];
    std::fill(panel, panel + static_cast<std::ptrdiff_t>(r) * w, 0.0);
    for (Index k = a_ptr_[s]; k < a_ptr_[s + 1]; ++k) panel[amap_[k]] += values[asrc_[k]];
    // One contiguous fill of the whole m x m block: zeroing and moving only the lower triangle
    // (the part that is used) column by column was not faster in an A/B run at 20k elements
    // (1.03-1.35x slower, noisy), so the simple form stays.
    std::fill(u, u + static_cast<std::ptrdiff_t>(m) * m, 0.0);
    for (Index c = child_ptr_[s]; c < child_ptr_[s + 1]; ++c) extend_add(child_[c], w, r, panel, u);
    Map f(panel, r, w, Eigen::OuterStride<>(r));
    Block diag = f.topRows(w);
    if (!dense_llt(diag)) return false;
    for (Index k = 0; k < w; ++k)
      if (!(panel[static_cast<std::ptrdiff_t>(k) * r + k] > 0.0) ||
          !std::isfinite(panel[static_cast<std::ptrdiff_t>(k) * r + k]))
        return false;
    if (m > 0) {
      Block lower_rows = f.bottomRows(m);
      solve_right_lower_transpose(diag, lower_rows);
      Map um(u, m, m, Eigen::OuterStride<>(m));
      Block ub = um;
      lower_rank_update(ub, lower_rows);
    }
    return true;
  }

  // Runs f(0), ..., f(nblocks - 1) on the OpenMP threads: a parallel loop when called outside a
  // parallel region, a taskloop inside factorize's tree tasks (idle threads pick up the blocks
  // of the top separators while the others finish their subtrees).
  template <class F>
  static void parallel_blocks(Index nblocks, const F& f) {
#ifdef _OPENMP
    if (omp_in_parallel()) {
#pragma omp taskloop grainsize(1) shared(f)
      for (Index b = 0; b < nblocks; ++b) f(b);
    } else {
#pragma omp parallel for schedule(dynamic, 1)
      for (Index b = 0; b < nblocks; ++b) f(b);
    }
#else
    for (Index b = 0; b < nblocks; ++b) f(b);
#endif
  }

  // Whether a dense kernel of `flops` operations is worth splitting over the OpenMP threads
  // (below ~5e7 flops, ~10 ms, the fork/join and the smaller GEMMs cost more than they give,
  // the more so on a loaded machine).
  bool parallel_pays(double flops) const {
#ifdef _OPENMP
    if (!(flops > parallel_flops_)) return false;
    return omp_in_parallel() ? omp_get_num_threads() > 1 : omp_get_max_threads() > 1;
#else
    (void)flops;
    return false;
#endif
  }

  // c <- c - a a' on the lower triangle of c (m x m), a is m x k. Column blocks of c are
  // independent: with OpenMP they are shared dynamically (the first blocks are the tallest).
  void lower_rank_update(Block& c, const Block& a) const {
    const Index m = static_cast<Index>(c.rows()), k = static_cast<Index>(a.cols());
    if (use_blas) {
      const int ldc = static_cast<int>(c.outerStride()), lda = static_cast<int>(a.outerStride());
      const double alpha = -1.0, beta = 1.0;
      detail::blas_api().dsyrk("L", "N", &m, &k, &alpha, a.data(), &lda, &beta, c.data(), &ldc);
      return;
    }
    if (simd_pays(m, m, k)) {
      // Column blocks of c, each with the rows from its diagonal down as one product (the
      // upper half of the diagonal block is computed too and never read: nb/2 of m columns).
      constexpr Index nb = 96;
      const Index lda = static_cast<Index>(a.outerStride()), ldc = static_cast<Index>(c.outerStride());
      const auto block = [&](Index b) {
        const Index j0 = b * nb, jw = std::min(nb, m - j0);
        detail::simd::gemm_nt_sub(isa_, m - j0, jw, k, a.data() + j0, lda, a.data() + j0, lda,
                                  c.data() + j0 + j0 * ldc, ldc);
      };
      const Index nblocks = (m + nb - 1) / nb;
      if (parallel_pays(static_cast<double>(m) * m * k))
        parallel_blocks(nblocks, block);
      else
        for (Index b = 0; b < nblocks; ++b) block(b);
      return;
    }
    if (!parallel_pays(static_cast<double>(m) * m * k)) {
      c.template selfadjointView<Eigen::Lower>().rankUpdate(a, -1.0);
      return;
    }
    constexpr Index nb = 96;
    parallel_blocks((m + nb - 1) / nb, [&](Index b) {
      const Index j0 = b * nb, jw = std::min(nb, m - j0), rest = m - j0 - jw;
      auto aj = a.middleRows(j0, jw);
      c.block(j0, j0, jw, jw).template selfadjointView<Eigen::Lower>().rankUpdate(aj, -1.0);
      if (rest > 0)
        c.block(j0 + jw, j0, rest, jw).noalias() -= a.bottomRows(rest) * aj.transpose();
    });
  }

  // b <- b l^-T (l lower triangular, w x w); rows of b are independent.
  void solve_right_lower_transpose(const Block& l, Block& b) const {
    const Index m = static_cast<Index>(b.rows()), w = static_cast<Index>(l.rows());
    if (use_blas) {
      const int ldl = static_cast<int>(l.outerStride()), ldb = static_cast<int>(b.outerStride());
      const double one = 1.0;
      detail::blas_api().dtrsm("R", "L", "T", "N", &m, &w, &one, l.data(), &ldl, b.data(), &ldb);
      return;
    }
    if (simd_pays(m, w, w)) {
      const Index ldl = static_cast<Index>(l.outerStride()), ldb = static_cast<Index>(b.outerStride());
      constexpr Index nb = 128;
      if (!parallel_pays(static_cast<double>(m) * w * w)) {
        solve_right_lower_transpose_simd(l.data(), ldl, w, b.data(), ldb, m);
        return;
      }
      parallel_blocks((m + nb - 1) / nb, [&](Index q) {
        const Index r0 = q * nb, rh = std::min(nb, m - r0);
        solve_right_lower_transpose_simd(l.data(), ldl, w, b.data() + r0, ldb, rh);
      });
      return;
    }
    if (!parallel_pays(static_cast<double>(m) * w * w)) {
      l.transpose().template triangularView<Eigen::Upper>().template solveInPlace<Eigen::OnTheRight>(b);
      return;
    }
    constexpr Index nb = 128;
    parallel_blocks((m + nb - 1) / nb, [&](Index q) {
      const Index r0 = q * nb, rh = std::min(nb, m - r0);
      auto rows = b.middleRows(r0, rh);
      l.transpose().template triangularView<Eigen::Upper>().template solveInPlace<Eigen::OnTheRight>(rows);
    });
  }

  // In-place dense LL' of the lower triangle of a (w x w); false if not positive definite. Large
  // blocks (the top separators of nested dissection) are factored by right-looking blocks so the
  // solve and the update use the threads.
  bool dense_llt(Block& a) const {
    const Index w = static_cast<Index>(a.rows());
    if (use_blas) {
      const int lda = static_cast<int>(a.outerStride());
      int info = 0;
      detail::blas_api().dpotrf("L", &w, a.data(), &lda, &info);
      return info == 0;
    }
    // With the SIMD products the blocked form pays on one thread too: its solve and update are
    // most of the work, Eigen's LL' only the nb x nb diagonal blocks.
    const bool simd = simd_pays(w, w, w);
    const Index nb = simd ? 96 : 192;
    if (w <= 2 * nb || (!simd && !parallel_pays(static_cast<double>(w) * w * w / 3.0))) {
      Eigen::LLT<Block> llt(a);
      return llt.info() == Eigen::Success;
    }
    for (Index k = 0; k < w; k += nb) {
      const Index kb = std::min(nb, w - k), rest = w - k - kb;
      Block a11 = a.block(k, k, kb, kb);
      Eigen::LLT<Block> llt(a11);
      if (llt.info() != Eigen::Success) return false;
      if (rest == 0) break;
      Block a21 = a.block(k + kb, k, rest, kb);
      solve_right_lower_transpose(a11, a21);
      Block a22 = a.block(k + kb, k + kb, rest, rest);
      lower_rank_update(a22, a21);
    }
    return true;
  }

  // Whether a product of m x n x k multiply-adds goes to the SIMD kernels: SimdKernels on a CPU
  // with them, and big enough for the packing to pay (below, Eigen's small-product paths).
  bool simd_pays(Index m, Index n, Index k) const {
    if (!use_simd || isa_ == SimdIsa::None) return false;
    return k >= 4 && static_cast<double>(m) * n * k >= kSimdMinMultiplyAdds;
  }
  static constexpr double kSimdMinMultiplyAdds = 32768;

  // The triangular solves' matrix-vector products with the SIMD kernels (y += alpha A x and
  // y -= A' x, A m x n with leading dimension lda); false when this backend has none to run, the
  // caller then takes Eigen's product. Every size: the kernels have no packing to amortise.
  bool simd_gemv_add(Index m, Index n, double alpha, const double* a, Index lda, const double* x,
                     double* y) const {
    return use_simd && detail::simd::gemv_n_add(isa_, m, n, alpha, a, lda, x, y);
  }
  bool simd_gemv_t_sub(Index m, Index n, const double* a, Index lda, const double* x,
                       double* y) const {
    return use_simd && detail::simd::gemv_t_sub(isa_, m, n, a, lda, x, y);
  }

  // b <- b l^-T for l lower triangular (w x w, leading dimension ldl) and b (rows x w, ldb), by
  // halves: b1 <- b1 l11^-T, b2 -= b1 l21', b2 <- b2 l22^-T; the product is the SIMD one, Eigen's
  // triangular solve does blocks of at most 48 columns.
  void solve_right_lower_transpose_simd(const double* l, Index ldl, Index w, double* b, Index ldb,
                                        Index rows) const {
    if (w <= 48) {
      using ConstMap = Eigen::Map<const Matrix, 0, Eigen::OuterStride<>>;
      using Map = Eigen::Map<Matrix, 0, Eigen::OuterStride<>>;
      ConstMap lm(l, w, w, Eigen::OuterStride<>(ldl));
      Map bm(b, rows, w, Eigen::OuterStride<>(ldb));
      lm.transpose().template triangularView<Eigen::Upper>().template solveInPlace<Eigen::OnTheRight>(bm);
      return;
    }
    const Index h = w / 2;
    solve_right_lower_transpose_simd(l, ldl, h, b, ldb, rows);
    detail::simd::gemm_nt_sub(isa_, rows, w - h, h, b, ldb, l + h, ldl, b + h * ldb, ldb);
    solve_right_lower_transpose_simd(l + h + h * ldl, ldl, w - h, b + h * ldb, ldb, rows);
  }

  // Adds child ch's update matrix (lower triangle) into the parent's panel (columns < w) and
  // update matrix u (the parent has r rows, w columns).
  void extend_add(Index ch, Index w, Index r, double* panel, double* u) const {
    const Index wc = sn_start_[ch + 1] - sn_start_[ch];
    const Index mc = rows_ptr_[ch + 1] - rows_ptr_[ch] - wc;
    const Index m = r - w;
    const Index* rel = relmap_.data() + rows_ptr_[ch] + wc;
    const double* uc = stack_.get() + u_pos_[ch];
    for (Index jj = 0; jj < mc; ++jj) {
      const Index t = rel[jj];
      const double* col = uc + static_cast<std::ptrdiff_t>(jj) * mc;
      if (t < w) {
        double* dst = panel + static_cast<std::ptrdiff_t>(t) * r;
        for (Index ii = jj; ii < mc; ++ii) dst[rel[ii]] += col[ii];
      } else {
        double* dst = u + static_cast<std::ptrdiff_t>(t - w) * m;
        for (Index ii = jj; ii < mc; ++ii) dst[rel[ii] - w] += col[ii];
      }
    }
  }

  Ordering ordering_{};
  SimdIsa isa_ = use_simd ? detail::simd::best_isa() : SimdIsa::None;
  double parallel_flops_ = 5e7;
  bool parallel_solve_ = false;
  Index n_ = 0, ns_ = 0, max_rows_ = 0;
  std::int64_t nnz_a_ = 0, nnz_l_ = 0;
  double flops_ = 0.0;
  bool analyzed_ = false, ok_ = false;
  std::vector<Index> perm_, sn_start_, col_sn_, sn_parent_, child_ptr_, child_;
  std::vector<Index> rows_ptr_, rows_, relmap_, a_ptr_, asrc_, pattern_outer_, pattern_inner_;
  std::vector<std::int64_t> amap_, lx_ptr_, u_pos_;
  std::unique_ptr<double[]> lx_, stack_;
  // tree schedule (schedule_tree): subtree tasks, largest first; top nodes in postorder
  std::vector<SubtreeTask> tasks_;
  std::vector<Index> top_nodes_;
  std::vector<char> is_top_;
  std::vector<Index> top_index_, top_cols_;  // per column: position among the top columns or -1
  std::unique_ptr<std::atomic<Index>[]> pending_;  // children not yet done, per top node
  std::int64_t update_entries_ = 0;
  // solve_in_place(Vector&)'s work storage (permuted right-hand side, node scratch, top-column
  // buffers of the parallel solve).
  mutable Vector solve_y_, solve_tmp_, solve_z_;
  mutable Matrix solve_ym_;  // the permuted right-hand sides of solve_in_place(Matrix&)
};

/// The supernodal backend with the default ordering (nested dissection, AMD on small parts).
using Supernodal = BasicSupernodal<NestedDissectionOrdering>;
/// Supernodal with Eigen's dense kernels only (compiled for the build's instruction set): the
/// baseline of the SIMD kernels in bench/backends and the tests.
using SupernodalEigen = BasicSupernodal<NestedDissectionOrdering, EigenKernels>;
/// The supernodal backend ordered by AMD.
using SupernodalAmd = BasicSupernodal<AmdOrdering>;
/// The supernodal backend on the process's BLAS/LAPACK (for an optimised BLAS; see BlasKernels).
using SupernodalBlas = BasicSupernodal<NestedDissectionOrdering, BlasKernels>;

}  // namespace backend
}  // namespace coneflow
