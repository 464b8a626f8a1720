// SPDX-License-Identifier: GPL-3.0-or-later
// coneflow 0.1.0: single-header distribution of coneflow/solver.hpp.
// Copyright the coneflow authors; GNU General Public License version 3 or later (LICENSE).
//
// GENERATED FILE, DO NOT EDIT. Made by tools/amalgamate.py from include/coneflow/
// solver.hpp and the 33 headers it reaches; edit those and rerun the script.
// Needs Eigen 3.4 (no CGAL) on the include path.
// The opt-in backends (coneflow/backends/*.hpp) are not part of it.
#pragma once

// ---- begin coneflow/solver.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_SOLVER_HPP
#define CONEFLOW_SINGLE_CONEFLOW_SOLVER_HPP
/// @file
/// The conic solver: core types and errors, the sparse SPD backends (linalg/) and the
/// interior-point method with its cones, problem, settings and CBF files (conic/).
/// Needs Eigen 3.4 only (no CGAL).
///
/// The list below is maintained by tools/update_umbrella.py and checked in CI; the amalgamated
/// single_include/coneflow/solver.hpp is generated from this file by tools/amalgamate.py.

// BEGIN generated include list (tools/update_umbrella.py)

// core
// ---- begin coneflow/core/error.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_CORE_ERROR_HPP
#define CONEFLOW_SINGLE_CONEFLOW_CORE_ERROR_HPP
/// @file
/// The one exception type of coneflow and the helpers that build its messages.

#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>

namespace coneflow {

/// Every error coneflow reports: bad input (a field, its value and what is allowed), malformed
/// files (with the line number), or a numerical failure that cannot be reported as a status.
class Error : public std::runtime_error {
 public:
  /// An error with the full message (field, value and what is allowed).
  explicit Error(const std::string& message) : std::runtime_error(message) {}
};

namespace detail {

template <class... Parts>
std::string concat(Parts&&... parts) {
  std::ostringstream out;
  out.precision(17);
  (out << ... << std::forward<Parts>(parts));
  return out.str();
}

/// Throws an Error naming the field, the offending value and what is allowed.
template <class Value>
[[noreturn]] void throw_invalid(const std::string& field, const Value& value,
                                const std::string& allowed) {
  throw Error(concat(field, " = ", value, " is invalid: ", allowed));
}

}  // namespace detail
}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_CORE_ERROR_HPP
// ---- end coneflow/core/error.hpp ----
// ---- begin coneflow/core/parallel_failure.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_CORE_PARALLEL_FAILURE_HPP
#define CONEFLOW_SINGLE_CONEFLOW_CORE_PARALLEL_FAILURE_HPP
/// @file
/// Carries an exception out of an OpenMP loop. An exception that leaves a parallel region ends
/// the program (std::terminate), so a bad element found on a worker thread would kill a run
/// instead of reaching the caller as a coneflow::Error it can handle (halve the step, write a
/// checkpoint). Each guarded loop body catches what it throws; after the loop the exception of
/// the lowest loop index is rethrown, so the caller sees the same error on any thread count.

#include <exception>
#include <limits>

// ---- begin coneflow/core/types.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_CORE_TYPES_HPP
#define CONEFLOW_SINGLE_CONEFLOW_CORE_TYPES_HPP
/// @file
/// Scalar, index and sparse-matrix types shared by every layer.

#include <Eigen/Core>
#include <Eigen/SparseCore>

namespace coneflow {

/// Index type for rows, columns and counts (signed, as Eigen's sparse storage index).
using Index = int;
/// Floating-point type of all numerics.
using Scalar = double;
/// Dense dynamic vector.
using Vector = Eigen::Matrix<Scalar, Eigen::Dynamic, 1>;
/// Dense dynamic matrix (column-major).
using Matrix = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>;
/// Compressed sparse column matrix, the storage of every sparse operator in coneflow.
using SparseMatrix = Eigen::SparseMatrix<Scalar, Eigen::ColMajor, Index>;
/// (row, column, value) triplet for assembling a SparseMatrix.
using Triplet = Eigen::Triplet<Scalar, Index>;

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_CORE_TYPES_HPP
// ---- end coneflow/core/types.hpp ----

namespace coneflow {
namespace detail {

/// The first exception (by loop index) thrown by the guarded bodies of one parallel loop.
/// Usage:
///
///     ParallelFailure failure;
///     #pragma omp parallel for
///     for (Index i = 0; i < n; ++i) failure.guard(i, [&] { ...may throw... });
///     failure.rethrow_if_any();
///
/// guard() never throws; the bodies of the other indices still run (their results are discarded
/// by the rethrow), which costs at most one loop's time on a path that ends in an error.
class ParallelFailure {
 public:
  /// Runs body(); if it throws, keeps the exception when i is the lowest failing index so far.
  template <class Body>
  void guard(Index i, Body&& body) noexcept {
    try {
      body();
    } catch (...) {
      record(i, std::current_exception());
    }
  }

  /// Whether a guarded body has thrown.
  bool failed() const { return static_cast<bool>(first_); }

  /// The lowest loop index whose body threw (meaningful only if failed()).
  Index index() const { return index_; }

  /// Rethrows the lowest index's exception, if any body threw. Call after the parallel loop.
  void rethrow_if_any() const {
    if (first_) std::rethrow_exception(first_);
  }

 private:
  void record(Index i, std::exception_ptr e) noexcept {
#pragma omp critical(coneflow_parallel_failure)
    {
      if (!first_ || i < index_) {
        first_ = e;
        index_ = i;
      }
    }
  }

  std::exception_ptr first_;
  Index index_ = std::numeric_limits<Index>::max();
};

}  // namespace detail
}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_CORE_PARALLEL_FAILURE_HPP
// ---- end coneflow/core/parallel_failure.hpp ----
// ---- begin coneflow/core/timer.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_CORE_TIMER_HPP
#define CONEFLOW_SINGLE_CONEFLOW_CORE_TIMER_HPP
/// @file
/// A wall-clock stopwatch used for the time splits reported by solvers.

#include <chrono>

namespace coneflow {

/// Wall-clock stopwatch; `seconds()` is the time since construction or the last `restart()`.
class Timer {
 public:
  Timer() : start_(Clock::now()) {}
  void restart() { start_ = Clock::now(); }  ///< starts again from zero
  /// Seconds since construction or the last restart().
  double seconds() const {
    return std::chrono::duration<double>(Clock::now() - start_).count();
  }

 private:
  using Clock = std::chrono::steady_clock;
  Clock::time_point start_;
};

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_CORE_TIMER_HPP
// ---- end coneflow/core/timer.hpp ----

// linalg
// ---- begin coneflow/linalg/amd_ordering.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_LINALG_AMD_ORDERING_HPP
#define CONEFLOW_SINGLE_CONEFLOW_LINALG_AMD_ORDERING_HPP
/// @file
/// Approximate minimum degree ordering (Eigen's AMD) as an Ordering policy of the sparse backends.

#include <Eigen/OrderingMethods>
#include <vector>


namespace coneflow {

/// Ordering policy: approximate minimum degree (Eigen::AMDOrdering) of the graph of A.
/// `operator()` takes the lower triangle (CSC, n x n) and returns perm with perm[new] = old.
struct AmdOrdering {
  static constexpr const char* name = "amd";  ///< the ordering in reports

  /// The fill-reducing permutation of the n x n symmetric matrix whose lower triangle (CSC) is
  /// `lower`: perm (size n) with perm[new] = old. Throws Error if `lower` is not square.
  std::vector<Index> operator()(const SparseMatrix& lower) const {
    if (lower.rows() != lower.cols())
      detail::throw_invalid("AmdOrdering matrix rows", lower.rows(),
                            detail::concat("equal to cols = ", lower.cols()));
    const Index n = static_cast<Index>(lower.rows());
    std::vector<Index> perm(static_cast<std::size_t>(n));
    if (n == 0) return perm;
    // Eigen's AMD symmetrises A + A' itself and returns the new-to-old map (it is the P^-1 that
    // SimplicialLLT applies).
    Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, Index> p;
    Eigen::AMDOrdering<Index> amd;
    amd(lower, p);
    for (Index k = 0; k < n; ++k) perm[static_cast<std::size_t>(k)] = p.indices()[k];
    return perm;
  }
};

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_LINALG_AMD_ORDERING_HPP
// ---- end coneflow/linalg/amd_ordering.hpp ----
// ---- begin coneflow/linalg/backend_traits.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_LINALG_BACKEND_TRAITS_HPP
#define CONEFLOW_SINGLE_CONEFLOW_LINALG_BACKEND_TRAITS_HPP
/// @file
/// Optional capabilities of a LinearBackend (docs/concepts/linear_backend.md), detected at
/// compile time so that callers use them where a backend has them and fall back where not.

#include <type_traits>
#include <utility>


namespace coneflow {
namespace detail {

/// Whether B has set_parallel_solve(bool): a triangular solve that can run on the OpenMP threads
/// (backend::Supernodal).
template <class B, class = void>
struct has_parallel_solve : std::false_type {};
template <class B>
struct has_parallel_solve<B, std::void_t<decltype(std::declval<B&>().set_parallel_solve(true))>>
    : std::true_type {};

/// Whether B has solve_in_place(Matrix&): several right-hand sides in one pass over the factor
/// (backend::Supernodal).
template <class B, class = void>
struct has_multi_column_solve : std::false_type {};
template <class B>
struct has_multi_column_solve<
    B, std::void_t<decltype(std::declval<const B&>().solve_in_place(std::declval<Matrix&>()))>>
    : std::true_type {};

/// Whether B has stored_l(): the entries its factor stores, which each triangular solve reads
/// (backend::Supernodal). CondensedKkt counts the solves' memory traffic from it.
template <class B, class = void>
struct has_stored_factor_size : std::false_type {};
template <class B>
struct has_stored_factor_size<B, std::void_t<decltype(std::declval<const B&>().stored_l())>>
    : std::true_type {};

}  // namespace detail
}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_LINALG_BACKEND_TRAITS_HPP
// ---- end coneflow/linalg/backend_traits.hpp ----
// ---- begin coneflow/linalg/blas_kernels.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_LINALG_BLAS_KERNELS_HPP
#define CONEFLOW_SINGLE_CONEFLOW_LINALG_BLAS_KERNELS_HPP
/// @file
/// Dense-kernel policies of backend::BasicSupernodal: Eigen's own kernels (compiled for the
/// instruction set of the build: SSE2 on baseline x86-64, AVX2/AVX-512 with -march=native) or
/// the process's BLAS/LAPACK (dsyrk, dtrsm, dpotrf), resolved at run time so that an optimised
/// BLAS (OpenBLAS, MKL: run-time CPU dispatch) speeds up a portable binary.

#include <string>

#if defined(__has_include)
#if __has_include(<dlfcn.h>)
#include <dlfcn.h>
#define CONEFLOW_DETAIL_HAVE_DLFCN 1
#endif
#endif

namespace coneflow {

/// Kernel policy: Eigen's dense LL', triangular solve and rank update (the default). Large
/// kernels are split over OpenMP threads (BasicSupernodal::set_parallel_threshold).
struct EigenKernels {
  static constexpr const char* name = "eigen";  ///< the kernels in reports
};

/// Kernel policy: the BLAS/LAPACK routines dsyrk, dtrsm and dpotrf of the running process.
/// They are looked up with dlsym in the already loaded libraries (e.g. the BLAS that CHOLMOD
/// pulls in), then in libblas.so.3 / liblapack.so.3 (Debian's update-alternatives names, the
/// reference BLAS or OpenBLAS/MKL as installed). Only worth it with an optimised BLAS: the
/// reference BLAS is several times slower than EigenKernels. The BLAS threads itself
/// (OPENBLAS_NUM_THREADS), so no OpenMP splitting is done on top.
struct BlasKernels {
  static constexpr const char* name = "blas";  ///< the kernels in reports
};

namespace detail {

/// Fortran BLAS/LAPACK entry points (hidden string lengths omitted: every string is one char).
struct BlasApi {
  using Dsyrk = void (*)(const char*, const char*, const int*, const int*, const double*,
                         const double*, const int*, const double*, double*, const int*);
  using Dtrsm = void (*)(const char*, const char*, const char*, const char*, const int*,
                         const int*, const double*, const double*, const int*, double*,
                         const int*);
  using Dpotrf = void (*)(const char*, const int*, double*, const int*, int*);
  Dsyrk dsyrk = nullptr;
  Dtrsm dtrsm = nullptr;
  Dpotrf dpotrf = nullptr;
  /// Where the routines were found ("process", "libblas.so.3 + liblapack.so.3") or why not.
  std::string source;
  bool ok() const { return dsyrk && dtrsm && dpotrf; }
};

/// The process-wide BLAS/LAPACK entry points, resolved once (thread-safe static).
inline const BlasApi& blas_api() {
  static const BlasApi api = [] {
    BlasApi a;
#ifdef CONEFLOW_DETAIL_HAVE_DLFCN
    auto find = [&](void* handle) {
      if (!a.dsyrk) a.dsyrk = reinterpret_cast<BlasApi::Dsyrk>(dlsym(handle, "dsyrk_"));
      if (!a.dtrsm) a.dtrsm = reinterpret_cast<BlasApi::Dtrsm>(dlsym(handle, "dtrsm_"));
      if (!a.dpotrf) a.dpotrf = reinterpret_cast<BlasApi::Dpotrf>(dlsym(handle, "dpotrf_"));
    };
    find(RTLD_DEFAULT);
    a.source = "process";
    if (!a.ok()) {
      // Kept open for the life of the process (the pointers must stay valid).
      if (void* h = dlopen("libblas.so.3", RTLD_NOW | RTLD_GLOBAL)) find(h);
      if (void* h = dlopen("liblapack.so.3", RTLD_NOW | RTLD_GLOBAL)) find(h);
      a.source = "libblas.so.3 + liblapack.so.3";
    }
    if (!a.ok()) a.source = "not found (dsyrk_, dtrsm_, dpotrf_ in the process, libblas.so.3, liblapack.so.3)";
#else
    a.source = "not available (no dlfcn.h)";
#endif
    return a;
  }();
  return api;
}

}  // namespace detail
}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_LINALG_BLAS_KERNELS_HPP
// ---- end coneflow/linalg/blas_kernels.hpp ----
// ---- begin coneflow/linalg/default_backend.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_LINALG_DEFAULT_BACKEND_HPP
#define CONEFLOW_SINGLE_CONEFLOW_LINALG_DEFAULT_BACKEND_HPP
/// @file
/// The LinearBackend that coneflow uses when the user does not pick one.

// ---- begin coneflow/linalg/supernodal.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_LINALG_SUPERNODAL_HPP
#define CONEFLOW_SINGLE_CONEFLOW_LINALG_SUPERNODAL_HPP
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

// ---- begin coneflow/linalg/nested_dissection.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_LINALG_NESTED_DISSECTION_HPP
#define CONEFLOW_SINGLE_CONEFLOW_LINALG_NESTED_DISSECTION_HPP
/// @file
/// Nested-dissection fill-reducing ordering: recursive bisection of the graph of A by vertex
/// separators taken from BFS level structures, with AMD on small subgraphs.

#include <algorithm>
#include <cstdint>
#include <numeric>
#include <unordered_map>
#include <vector>


namespace coneflow {
namespace detail {

/// Undirected graph in CSR form (no self loops) with vertex weights.
struct NdGraph {
  std::vector<Index> xadj, adj, weight;
  Index size() const { return static_cast<Index>(xadj.size()) - 1; }
};

/// The graph of a symmetric matrix given by its lower triangle (entries above the diagonal are
/// taken as their mirror, so a full matrix works too).
inline NdGraph graph_of_lower(const SparseMatrix& lower) {
  const Index n = static_cast<Index>(lower.cols());
  std::vector<Index> degree(static_cast<std::size_t>(n) + 1, 0);
  for (Index j = 0; j < n; ++j)
    for (SparseMatrix::InnerIterator it(lower, j); it; ++it)
      if (it.row() != j) {
        ++degree[static_cast<std::size_t>(it.row())];
        ++degree[static_cast<std::size_t>(j)];
      }
  NdGraph g;
  g.xadj.assign(static_cast<std::size_t>(n) + 1, 0);
  for (Index i = 0; i < n; ++i) g.xadj[i + 1] = g.xadj[i] + degree[i];
  g.adj.resize(static_cast<std::size_t>(g.xadj[n]));
  std::vector<Index> fill(g.xadj.begin(), g.xadj.end() - 1);
  for (Index j = 0; j < n; ++j)
    for (SparseMatrix::InnerIterator it(lower, j); it; ++it)
      if (it.row() != j) {
        g.adj[fill[it.row()]++] = j;
        g.adj[fill[j]++] = static_cast<Index>(it.row());
      }
  // Sort and drop duplicates (a full matrix gives each edge twice per side).
  std::vector<Index> xadj(static_cast<std::size_t>(n) + 1, 0);
  Index out = 0;
  for (Index i = 0; i < n; ++i) {
    auto b = g.adj.begin() + g.xadj[i], e = g.adj.begin() + g.xadj[i + 1];
    std::sort(b, e);
    e = std::unique(b, e);
    for (auto it = b; it != e; ++it) g.adj[out++] = *it;
    xadj[i + 1] = out;
  }
  g.adj.resize(static_cast<std::size_t>(out));
  g.xadj = std::move(xadj);
  g.weight.assign(static_cast<std::size_t>(n), 1);
  return g;
}

/// Merges indistinguishable vertices (equal closed neighbourhoods, e.g. the 3 dofs of a node) into
/// one weighted vertex; `members` lists the original vertices of each compressed vertex.
inline NdGraph compress_graph(const NdGraph& g, std::vector<std::vector<Index>>& members) {
  const Index n = g.size();
  std::vector<std::uint64_t> hash(static_cast<std::size_t>(n));
  for (Index v = 0; v < n; ++v) {
    // Order-independent hash of the closed neighbourhood (equal sets give equal hashes).
    std::uint64_t s = static_cast<std::uint64_t>(v) * 0x9E3779B97F4A7C15ULL;
    for (Index k = g.xadj[v]; k < g.xadj[v + 1]; ++k)
      s += static_cast<std::uint64_t>(g.adj[k]) * 0x9E3779B97F4A7C15ULL;
    hash[v] = s ^ (static_cast<std::uint64_t>(g.xadj[v + 1] - g.xadj[v]) << 40);
  }
  auto same = [&](Index a, Index b) {
    if (g.xadj[a + 1] - g.xadj[a] != g.xadj[b + 1] - g.xadj[b]) return false;
    // closed neighbourhoods: N(a) + a == N(b) + b, both adjacency lists sorted
    std::vector<Index> na(g.adj.begin() + g.xadj[a], g.adj.begin() + g.xadj[a + 1]);
    std::vector<Index> nb(g.adj.begin() + g.xadj[b], g.adj.begin() + g.xadj[b + 1]);
    na.insert(std::upper_bound(na.begin(), na.end(), a), a);
    nb.insert(std::upper_bound(nb.begin(), nb.end(), b), b);
    return na == nb;
  };
  std::vector<Index> group(static_cast<std::size_t>(n), -1);
  std::unordered_map<std::uint64_t, std::vector<Index>> buckets;
  buckets.reserve(static_cast<std::size_t>(n));
  members.clear();
  for (Index v = 0; v < n; ++v) {
    auto& reps = buckets[hash[v]];
    for (Index r : reps)
      if (same(r, v)) {
        group[v] = group[r];
        break;
      }
    if (group[v] < 0) {
      group[v] = static_cast<Index>(members.size());
      members.emplace_back();
      reps.push_back(v);
    }
    members[static_cast<std::size_t>(group[v])].push_back(v);
  }
  const Index m = static_cast<Index>(members.size());
  NdGraph c;
  c.xadj.assign(static_cast<std::size_t>(m) + 1, 0);
  c.weight.resize(static_cast<std::size_t>(m));
  std::vector<Index> mark(static_cast<std::size_t>(m), -1);
  for (Index q = 0; q < m; ++q) {
    const Index v = members[q].front();
    c.weight[q] = static_cast<Index>(members[q].size());
    mark[q] = q;
    for (Index k = g.xadj[v]; k < g.xadj[v + 1]; ++k) {
      const Index t = group[g.adj[k]];
      if (mark[t] != q) {
        mark[t] = q;
        c.adj.push_back(t);
      }
    }
    c.xadj[q + 1] = static_cast<Index>(c.adj.size());
  }
  return c;
}

/// Recursive nested dissection on a weighted graph; appends vertices to `order` (elimination
/// order: part A, part B, separator).
class NestedDissector {
 public:
  NestedDissector(const NdGraph& g, Index leaf_size) : g_(g), leaf_size_(leaf_size) {
    const std::size_t n = static_cast<std::size_t>(g.size());
    local_.assign(n, -1);
    level_.assign(n, -1);
    mark_.assign(n, 0);
    seen_.assign(n, 0);
  }

  void run(std::vector<Index>& order) {
    std::vector<Index> all(static_cast<std::size_t>(g_.size()));
    std::iota(all.begin(), all.end(), 0);
    dissect(all, order);
  }

 private:
  // Vertices of `set` are "active" while mark_ == stamp_.
  void activate(const std::vector<Index>& set) {
    ++stamp_;
    for (Index v : set) mark_[v] = stamp_;
  }
  bool active(Index v) const { return mark_[v] == stamp_; }

  // BFS from `root` over active vertices; fills level_ and returns the levels.
  // level_ is -1 everywhere but on the vertices of the previous BFS (visited_), so a BFS costs
  // the size of its component, not of the set.
  std::vector<std::vector<Index>> bfs(Index root) {
    for (Index v : visited_) level_[v] = -1;
    visited_.clear();
    std::vector<std::vector<Index>> levels;
    levels.push_back({root});
    level_[root] = 0;
    while (true) {
      visited_.insert(visited_.end(), levels.back().begin(), levels.back().end());
      std::vector<Index> next;
      for (Index v : levels.back())
        for (Index k = g_.xadj[v]; k < g_.xadj[v + 1]; ++k) {
          const Index u = g_.adj[k];
          if (active(u) && level_[u] < 0) {
            level_[u] = static_cast<Index>(levels.size());
            next.push_back(u);
          }
        }
      if (next.empty()) break;
      levels.push_back(std::move(next));
    }
    return levels;
  }

  Index active_degree(Index v) const {
    Index d = 0;
    for (Index k = g_.xadj[v]; k < g_.xadj[v + 1]; ++k) d += active(g_.adj[k]) ? 1 : 0;
    return d;
  }

  void order_with_amd(const std::vector<Index>& set, std::vector<Index>& order) {
    const Index m = static_cast<Index>(set.size());
    if (m <= 3) {
      order.insert(order.end(), set.begin(), set.end());
      return;
    }
    for (Index i = 0; i < m; ++i) local_[set[i]] = i;
    std::vector<Triplet> t;
    for (Index i = 0; i < m; ++i) {
      const Index v = set[i];
      t.emplace_back(i, i, 1.0);
      for (Index k = g_.xadj[v]; k < g_.xadj[v + 1]; ++k) {
        const Index u = g_.adj[k];
        if (active(u) && local_[u] > i) t.emplace_back(local_[u], i, 1.0);
      }
    }
    SparseMatrix sub(m, m);
    sub.setFromTriplets(t.begin(), t.end());
    const std::vector<Index> p = AmdOrdering{}(sub);
    for (Index k = 0; k < m; ++k) order.push_back(set[p[k]]);
    for (Index v : set) local_[v] = -1;
  }

  void dissect(const std::vector<Index>& set, std::vector<Index>& order) {
    activate(set);
    if (static_cast<Index>(set.size()) <= leaf_size_) {
      order_with_amd(set, order);
      return;
    }
    // Connected components are ordered independently (no separator needed between them).
    std::vector<std::vector<Index>> levels = bfs(set.front());
    Index reached = 0;
    for (const auto& l : levels) reached += static_cast<Index>(l.size());
    if (reached < static_cast<Index>(set.size())) {
      ++seen_stamp_;
      std::vector<std::vector<Index>> parts;
      for (Index v : set) {
        if (seen_[v] == seen_stamp_) continue;
        std::vector<Index> c;
        for (const auto& l : bfs(v))
          for (Index u : l) {
            c.push_back(u);
            seen_[u] = seen_stamp_;
          }
        parts.push_back(std::move(c));
      }
      for (const auto& p : parts) dissect(p, order);
      return;
    }
    // Pseudo-peripheral root (George & Liu): restart from a minimum-degree vertex of the last
    // level while the eccentricity grows.
    for (int it = 0; it < 6; ++it) {
      Index best = levels.back().front(), best_degree = active_degree(best);
      for (Index v : levels.back()) {
        const Index d = active_degree(v);
        if (d < best_degree) best = v, best_degree = d;
      }
      auto trial = bfs(best);
      if (trial.size() <= levels.size()) {
        bfs(levels.front().front());  // restore level_ for the kept structure
        break;
      }
      levels = std::move(trial);
    }
    const Index h = static_cast<Index>(levels.size());
    if (h < 3) {  // (nearly) a clique: nothing to dissect
      order_with_amd(set, order);
      return;
    }
    // Candidate separator at level m: the vertices of level m with a neighbour in level m+1.
    // Pick the level minimising |S| / (|A| |B|) (weighted), a balance-aware cut measure.
    std::vector<Index> level_weight(static_cast<std::size_t>(h), 0), sep_weight(static_cast<std::size_t>(h), 0);
    Index total = 0;
    for (Index l = 0; l < h; ++l) {
      for (Index v : levels[l]) {
        level_weight[l] += g_.weight[v];
        bool touches_next = false;
        for (Index k = g_.xadj[v]; k < g_.xadj[v + 1] && !touches_next; ++k) {
          const Index u = g_.adj[k];
          touches_next = active(u) && level_[u] == l + 1;
        }
        if (touches_next) sep_weight[l] += g_.weight[v];
      }
      total += level_weight[l];
    }
    Index best_level = -1;
    double best_cost = 0.0;
    Index below = level_weight[0];
    for (Index l = 1; l + 1 < h; ++l) {
      const double wa = static_cast<double>(below + level_weight[l] - sep_weight[l]);
      const double wb = static_cast<double>(total - below - level_weight[l]);
      below += level_weight[l];
      if (wa <= 0 || wb <= 0) continue;
      const double cost = static_cast<double>(sep_weight[l]) / (wa * wb);
      if (best_level < 0 || cost < best_cost) best_level = l, best_cost = cost;
    }
    if (best_level < 0) {
      order_with_amd(set, order);
      return;
    }
    std::vector<Index> part_a, part_b, sep;
    for (Index l = 0; l < h; ++l)
      for (Index v : levels[l]) {
        if (l < best_level) {
          part_a.push_back(v);
        } else if (l > best_level) {
          part_b.push_back(v);
        } else {
          bool touches_next = false;
          for (Index k = g_.xadj[v]; k < g_.xadj[v + 1] && !touches_next; ++k) {
            const Index u = g_.adj[k];
            touches_next = active(u) && level_[u] == l + 1;
          }
          (touches_next ? sep : part_a).push_back(v);
        }
      }
    dissect(part_a, order);
    dissect(part_b, order);
    order.insert(order.end(), sep.begin(), sep.end());
  }

  const NdGraph& g_;
  Index leaf_size_;
  std::vector<Index> local_, level_, mark_, seen_, visited_;
  Index stamp_ = 0, seen_stamp_ = 0;
};

}  // namespace detail

/// Ordering policy: nested dissection of the graph of A. Indistinguishable vertices (the dofs of
/// one node) are merged first; each connected subgraph larger than `leaf_size` merged vertices is
/// split by a vertex separator taken from a BFS level structure rooted at a pseudo-peripheral
/// vertex (the level minimising |S|/(|A||B|), thinned to the vertices touching the next level);
/// A and B are ordered recursively, then S. Smaller subgraphs are ordered by AMD.
/// `operator()` takes the lower triangle (CSC, n x n) and returns perm with perm[new] = old.
struct NestedDissectionOrdering {
  static constexpr const char* name = "nested-dissection";  ///< the ordering in reports
  /// Subgraphs with at most this many (merged) vertices are ordered by AMD; >= 1.
  Index leaf_size = 200;

  /// The fill-reducing permutation of the n x n symmetric matrix whose lower triangle (CSC) is
  /// `lower`: perm (size n) with perm[new] = old. Throws Error if `lower` is not square or
  /// leaf_size < 1.
  std::vector<Index> operator()(const SparseMatrix& lower) const {
    if (lower.rows() != lower.cols())
      detail::throw_invalid("NestedDissectionOrdering matrix rows", lower.rows(),
                            detail::concat("equal to cols = ", lower.cols()));
    if (leaf_size < 1) detail::throw_invalid("NestedDissectionOrdering::leaf_size", leaf_size, ">= 1");
    const detail::NdGraph g = detail::graph_of_lower(lower);
    std::vector<std::vector<Index>> members;
    const detail::NdGraph c = detail::compress_graph(g, members);
    std::vector<Index> corder;
    corder.reserve(members.size());
    detail::NestedDissector(c, leaf_size).run(corder);
    std::vector<Index> perm;
    perm.reserve(static_cast<std::size_t>(g.size()));
    for (Index q : corder) perm.insert(perm.end(), members[q].begin(), members[q].end());
    return perm;
  }
};

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_LINALG_NESTED_DISSECTION_HPP
// ---- end coneflow/linalg/nested_dissection.hpp ----
// ---- begin coneflow/linalg/page_buffer.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_LINALG_PAGE_BUFFER_HPP
#define CONEFLOW_SINGLE_CONEFLOW_LINALG_PAGE_BUFFER_HPP
/// @file
/// One zero-initialised buffer of doubles for many small dense matrices, on transparent huge
/// pages where the system offers them.

#include <cstddef>
#include <cstdlib>
#include <new>

#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace coneflow {
namespace detail {

/// Advises the kernel to back the whole 2 MiB pages inside [p, p + bytes) with transparent huge
/// pages, for memory not touched yet (a large fresh malloc or std::vector allocation, which
/// glibc maps afresh): its first writes then fault once per 2 MiB instead of once per 4 KiB,
/// the cost measured in docs/performance.md. Only a hint; a no-op off Linux.
inline void advise_huge_pages(void* p, std::size_t bytes) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  constexpr std::size_t huge = std::size_t{2} << 20;
  const std::size_t begin = (reinterpret_cast<std::size_t>(p) + huge - 1) & ~(huge - 1);
  const std::size_t end = (reinterpret_cast<std::size_t>(p) + bytes) & ~(huge - 1);
  if (end > begin) madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);
#else
  (void)p;
  (void)bytes;
#endif
}

/// A zero-initialised array of `size` doubles (move-only). Why: the first write to a fresh 4 KiB
/// page costs a page fault (about 7-12 us on the virtual machines measured, docs/performance.md),
/// more than the arithmetic done on it during setup; one buffer for all of a solver's small
/// per-block matrices, advised for 2 MiB transparent huge pages on Linux (MADV_HUGEPAGE; the
/// kernel's "madvise" mode honours it), takes a few hundred faults instead of thousands and
/// replaces thousands of heap allocations by one. Elsewhere, or when the advice is refused, it
/// is ordinary zeroed memory.
class PageBuffer {
 public:
  PageBuffer() = default;
  explicit PageBuffer(std::size_t size) { allocate(size); }
  PageBuffer(const PageBuffer&) = delete;
  PageBuffer& operator=(const PageBuffer&) = delete;
  PageBuffer(PageBuffer&& o) noexcept : data_(o.data_), bytes_(o.bytes_), mapped_(o.mapped_) {
    o.data_ = nullptr;
    o.bytes_ = 0;
  }
  PageBuffer& operator=(PageBuffer&& o) noexcept {
    if (this != &o) {
      release();
      data_ = o.data_;
      bytes_ = o.bytes_;
      mapped_ = o.mapped_;
      o.data_ = nullptr;
      o.bytes_ = 0;
    }
    return *this;
  }
  ~PageBuffer() { release(); }

  /// Replaces the contents by `size` zeros (previous pointers become invalid).
  void allocate(std::size_t size) {
    release();
    if (size == 0) return;
    bytes_ = size * sizeof(double);
#if defined(__linux__)
    // Anonymous mappings are zero-filled by the kernel; only worth it above a few huge pages.
    if (bytes_ >= (std::size_t{4} << 20)) {
      void* p = mmap(nullptr, bytes_, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
      if (p != MAP_FAILED) {
#ifdef MADV_HUGEPAGE
        madvise(p, bytes_, MADV_HUGEPAGE);  // a hint: refused advice leaves 4 KiB pages
#endif
        data_ = static_cast<double*>(p);
        mapped_ = true;
        return;
      }
    }
#endif
    data_ = static_cast<double*>(std::calloc(size, sizeof(double)));
    mapped_ = false;
    if (!data_)
      throw Error(detail::concat("PageBuffer: cannot allocate ", bytes_, " bytes"));
  }

  double* data() const { return data_; }
  /// Doubles held (0 before allocate()).
  std::size_t size() const { return bytes_ / sizeof(double); }

 private:
  void release() {
    if (!data_) return;
#if defined(__linux__)
    if (mapped_) {
      munmap(data_, bytes_);
      data_ = nullptr;
      return;
    }
#endif
    std::free(data_);
    data_ = nullptr;
  }

  double* data_ = nullptr;
  std::size_t bytes_ = 0;
  bool mapped_ = false;
};

}  // namespace detail
}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_LINALG_PAGE_BUFFER_HPP
// ---- end coneflow/linalg/page_buffer.hpp ----
// ---- begin coneflow/linalg/simd_gemm.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_LINALG_SIMD_GEMM_HPP
#define CONEFLOW_SINGLE_CONEFLOW_LINALG_SIMD_GEMM_HPP
/// @file
/// C -= A B' for column-major double matrices with micro-kernels for AVX2+FMA and AVX-512,
/// chosen at run time from the CPU (CPUID), so a binary built for baseline x86-64 (SSE2, what
/// Eigen's kernels are compiled for without -march) still gets the machine's vector units. The
/// dense updates of backend::Supernodal (SimdKernels policy) are this product; its triangular
/// solves use the matrix-vector products y += alpha A x and y -= A' x at the end of this file.
///
/// The scheme is the usual one of optimised BLAS (Goto & van de Geijn, ACM TOMS 34(3), 2008):
/// B's depth panel is packed into slivers of NR rows, A's into slivers of MR rows, and a
/// register-blocked MR x NR micro-kernel runs over the packed slivers. Packing buffers are
/// per thread and grow only (no allocation once they reached the largest panel).

#include <algorithm>
#include <cstddef>
#include <cstring>
#include <vector>


#if (defined(__x86_64__) || defined(_M_X64)) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>
#define CONEFLOW_DETAIL_SIMD_GEMM 1
#endif

namespace coneflow {

/// Instruction sets the SIMD kernels (SimdKernels) exist for, best last. None: the portable
/// product of the caller (Eigen's kernels, compiled for the build's instruction set).
enum class SimdIsa { None, Avx2, Avx512 };

/// Kernel policy of backend::BasicSupernodal (the default): the rank updates and the bulk of
/// the triangular solves are detail::simd::gemm_nt_sub, whose micro-kernel is chosen at run time
/// for the CPU (AVX-512, else AVX2+FMA); the small diagonal LL' and triangular blocks, and every
/// kernel on a CPU with neither instruction set, are Eigen's (as EigenKernels).
struct SimdKernels {
  static constexpr const char* name = "simd";  ///< the kernels in reports
};

namespace detail {
namespace simd {

using Isa = SimdIsa;

inline const char* to_string(Isa isa) {
  switch (isa) {
    case Isa::Avx2: return "avx2+fma";
    case Isa::Avx512: return "avx512f";
    default: return "none";
  }
}

/// Whether this CPU (and compiler) can run the kernels for `isa`. CPUID is read once: the
/// dispatchers below ask on every call, once per supernode in the triangular solves.
inline bool supported(Isa isa) {
#ifdef CONEFLOW_DETAIL_SIMD_GEMM
  static const bool avx2 = (__builtin_cpu_init(),  // needed when first called from a static
                            __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma"));
  static const bool avx512 = (__builtin_cpu_init(), __builtin_cpu_supports("avx512f") != 0);
  switch (isa) {
    case Isa::Avx2: return avx2;
    case Isa::Avx512: return avx512;
    default: return true;
  }
#else
  return isa == Isa::None;
#endif
}

/// The best instruction set of this CPU, detected once.
inline Isa best_isa() {
  static const Isa isa = supported(Isa::Avx512) ? Isa::Avx512
                         : supported(Isa::Avx2) ? Isa::Avx2
                                                : Isa::None;
  return isa;
}

#ifdef CONEFLOW_DETAIL_SIMD_GEMM

constexpr Index kDepth = 256;    // KC: depth of a packed panel (A sliver + B sliver fit L1)
constexpr Index kRowBlock = 96;  // MC: rows of A packed at once (96 x 256 doubles: 192 KiB, L2)
constexpr Index kColBlock = 2048;  // NC: rows of B packed at once (4 MiB)

// Per-thread packing storage, grown to the largest request and then reused.
inline double* pack_buffer(int which, std::size_t doubles) {
  thread_local std::vector<double> buffers[2];
  std::vector<double>& b = buffers[which];
  if (b.size() < doubles) b.resize(doubles);
  return b.data();
}

// Rows [r0, r0 + rows) of the columns [p0, p0 + depth) of M (column-major, leading dimension
// ld), packed into slivers of R rows: sliver s holds, for p = 0..depth-1, its R rows of column
// p0 + p (zero beyond the last row).
template <int R>
void pack_slivers(const double* M, Index ld, Index r0, Index rows, Index p0, Index depth,
                  double* out) {
  for (Index s = 0; s < rows; s += R) {
    const Index valid = std::min<Index>(R, rows - s);
    const double* src = M + (r0 + s) + p0 * ld;
    if (valid == R) {
      for (Index p = 0; p < depth; ++p, out += R) std::memcpy(out, src + p * ld, sizeof(double) * R);
    } else {
      for (Index p = 0; p < depth; ++p, out += R) {
        Index i = 0;
        for (; i < valid; ++i) out[i] = src[p * ld + i];
        for (; i < R; ++i) out[i] = 0.0;
      }
    }
  }
}

// C(0:mr, 0:nr) -= tile (MR x NR, column-major) for an edge tile.
template <int MR, int NR>
void subtract_tile(const double* tile, double* c, Index ldc, Index mr, Index nr) {
  for (Index j = 0; j < nr; ++j)
    for (Index i = 0; i < mr; ++i) c[i + j * ldc] -= tile[i + j * MR];
}

// The accumulators of both micro-kernels must live in registers for the whole depth loop. GCC
// keeps an array of vector accumulators in memory (a store per FMA, measured 11-13 GFlop/s
// instead of 26-44 for AVX2 on a Zen 3 core) unless every access to it has a constant index
// after full unrolling: hence the unroll pragmas on the AVX-512 kernel's column loops (its 24
// accumulators, checked in the disassembly: no stack access in the loop) and named accumulators
// in the AVX2 one, for which the pragmas did not suffice.

// AVX-512 micro-kernel: C (24 x 8) -= a-sliver (24 x depth) * b-sliver' (depth x 8); 24 of the
// 32 zmm registers hold C.
constexpr int kMr512 = 24, kNr512 = 8;
__attribute__((target("avx512f"))) inline void kernel_avx512(Index depth, const double* a,
                                                              const double* b, double* c,
                                                              Index ldc, Index mr, Index nr) {
  __m512d c0[kNr512], c1[kNr512], c2[kNr512];
#pragma GCC unroll 8
  for (int j = 0; j < kNr512; ++j) c0[j] = c1[j] = c2[j] = _mm512_setzero_pd();
  for (Index p = 0; p < depth; ++p, a += kMr512, b += kNr512) {
    const __m512d a0 = _mm512_loadu_pd(a), a1 = _mm512_loadu_pd(a + 8),
                  a2 = _mm512_loadu_pd(a + 16);
#pragma GCC unroll 8
    for (int j = 0; j < kNr512; ++j) {
      const __m512d bj = _mm512_set1_pd(b[j]);
      c0[j] = _mm512_fmadd_pd(a0, bj, c0[j]);
      c1[j] = _mm512_fmadd_pd(a1, bj, c1[j]);
      c2[j] = _mm512_fmadd_pd(a2, bj, c2[j]);
    }
  }
  if (mr == kMr512 && nr == kNr512) {
#pragma GCC unroll 8
    for (int j = 0; j < kNr512; ++j) {
      double* cj = c + j * ldc;
      _mm512_storeu_pd(cj, _mm512_sub_pd(_mm512_loadu_pd(cj), c0[j]));
      _mm512_storeu_pd(cj + 8, _mm512_sub_pd(_mm512_loadu_pd(cj + 8), c1[j]));
      _mm512_storeu_pd(cj + 16, _mm512_sub_pd(_mm512_loadu_pd(cj + 16), c2[j]));
    }
    return;
  }
  alignas(64) double tile[kMr512 * kNr512];
#pragma GCC unroll 8
  for (int j = 0; j < kNr512; ++j) {
    _mm512_store_pd(tile + j * kMr512, c0[j]);
    _mm512_store_pd(tile + j * kMr512 + 8, c1[j]);
    _mm512_store_pd(tile + j * kMr512 + 16, c2[j]);
  }
  subtract_tile<kMr512, kNr512>(tile, c, ldc, mr, nr);
}

// One column of the AVX2 tile: c0..c2 (rows 0-3, 4-7, 8-11) += a0..a2 * b. Inlined into the
// kernel, where c0..c2 are its named accumulators (registers, see above).
__attribute__((target("avx2,fma"), always_inline)) inline void tile_column_avx2(
    __m256d a0, __m256d a1, __m256d a2, const double* b, __m256d& c0, __m256d& c1, __m256d& c2) {
  const __m256d bj = _mm256_broadcast_sd(b);
  c0 = _mm256_fmadd_pd(a0, bj, c0);
  c1 = _mm256_fmadd_pd(a1, bj, c1);
  c2 = _mm256_fmadd_pd(a2, bj, c2);
}

// AVX2 + FMA micro-kernel: C (12 x 4) -= a-sliver (12 x depth) * b-sliver' (depth x 4); 12 of
// the 16 ymm registers hold C, accumulator cIJ for rows 4I..4I+3 of column J.
constexpr int kMr256 = 12, kNr256 = 4;
__attribute__((target("avx2,fma"))) inline void kernel_avx2(Index depth, const double* a,
                                                             const double* b, double* c,
                                                             Index ldc, Index mr, Index nr) {
  __m256d c00 = _mm256_setzero_pd(), c10 = c00, c20 = c00, c01 = c00, c11 = c00, c21 = c00,
          c02 = c00, c12 = c00, c22 = c00, c03 = c00, c13 = c00, c23 = c00;
  for (Index p = 0; p < depth; ++p, a += kMr256, b += kNr256) {
    const __m256d a0 = _mm256_loadu_pd(a), a1 = _mm256_loadu_pd(a + 4),
                  a2 = _mm256_loadu_pd(a + 8);
    tile_column_avx2(a0, a1, a2, b, c00, c10, c20);
    tile_column_avx2(a0, a1, a2, b + 1, c01, c11, c21);
    tile_column_avx2(a0, a1, a2, b + 2, c02, c12, c22);
    tile_column_avx2(a0, a1, a2, b + 3, c03, c13, c23);
  }
  const __m256d columns[kNr256][3] = {
      {c00, c10, c20}, {c01, c11, c21}, {c02, c12, c22}, {c03, c13, c23}};
  if (mr == kMr256 && nr == kNr256) {
    for (int j = 0; j < kNr256; ++j) {
      double* cj = c + j * ldc;
      _mm256_storeu_pd(cj, _mm256_sub_pd(_mm256_loadu_pd(cj), columns[j][0]));
      _mm256_storeu_pd(cj + 4, _mm256_sub_pd(_mm256_loadu_pd(cj + 4), columns[j][1]));
      _mm256_storeu_pd(cj + 8, _mm256_sub_pd(_mm256_loadu_pd(cj + 8), columns[j][2]));
    }
    return;
  }
  alignas(32) double tile[kMr256 * kNr256];
  for (int j = 0; j < kNr256; ++j) {
    _mm256_store_pd(tile + j * kMr256, columns[j][0]);
    _mm256_store_pd(tile + j * kMr256 + 4, columns[j][1]);
    _mm256_store_pd(tile + j * kMr256 + 8, columns[j][2]);
  }
  subtract_tile<kMr256, kNr256>(tile, c, ldc, mr, nr);
}

// The blocked loops around a micro-kernel of MR x NR.
template <int MR, int NR, class Kernel>
void gemm_nt_sub_blocked(Index m, Index n, Index k, const double* A, Index lda, const double* B,
                         Index ldb, double* C, Index ldc, Kernel kernel) {
  const Index nc_max = std::min(n, kColBlock), kc_max = std::min(k, kDepth);
  const Index mc_max = std::min(m, kRowBlock);
  double* bpack = pack_buffer(0, static_cast<std::size_t>((nc_max + NR - 1) / NR * NR * kc_max));
  double* apack = pack_buffer(1, static_cast<std::size_t>((mc_max + MR - 1) / MR * MR * kc_max));
  for (Index jc = 0; jc < n; jc += kColBlock) {
    const Index nc = std::min(kColBlock, n - jc);
    for (Index pc = 0; pc < k; pc += kDepth) {
      const Index kc = std::min(kDepth, k - pc);
      pack_slivers<NR>(B, ldb, jc, nc, pc, kc, bpack);
      for (Index ic = 0; ic < m; ic += kRowBlock) {
        const Index mc = std::min(kRowBlock, m - ic);
        pack_slivers<MR>(A, lda, ic, mc, pc, kc, apack);
        for (Index jr = 0; jr < nc; jr += NR) {
          const Index nr = std::min<Index>(NR, nc - jr);
          const double* bs = bpack + jr * kc;
          for (Index ir = 0; ir < mc; ir += MR) {
            const Index mr = std::min<Index>(MR, mc - ir);
            kernel(kc, apack + ir * kc, bs, C + (ic + ir) + (jc + jr) * ldc, ldc, mr, nr);
          }
        }
      }
    }
  }
}

// Matrix-vector products for AVX2+FMA (also what an AVX-512 CPU runs: they stream the matrix
// from memory or L2, where 512-bit registers gain little). Four columns at a time: y += alpha A x
// adds their four products into y in one load and store of y (two independent sums, so one FMA
// chain is not the bound); y -= A'x keeps two 4-wide partial sums per column over 8 rows.
__attribute__((target("avx2,fma"))) inline double horizontal_sum(__m256d v) {
  const __m128d lo = _mm256_castpd256_pd128(v), hi = _mm256_extractf128_pd(v, 1);
  const __m128d pair = _mm_add_pd(lo, hi);
  return _mm_cvtsd_f64(_mm_add_sd(pair, _mm_unpackhi_pd(pair, pair)));
}

__attribute__((target("avx2,fma"))) inline void gemv_n_avx2(Index m, Index n, double alpha,
                                                             const double* A, Index lda,
                                                             const double* x, double* y) {
  Index j = 0;
  for (; j + 4 <= n; j += 4) {
    const double* a0 = A + static_cast<std::ptrdiff_t>(j) * lda;
    const double *a1 = a0 + lda, *a2 = a1 + lda, *a3 = a2 + lda;
    const double s0 = alpha * x[j], s1 = alpha * x[j + 1], s2 = alpha * x[j + 2],
                 s3 = alpha * x[j + 3];
    const __m256d x0 = _mm256_set1_pd(s0), x1 = _mm256_set1_pd(s1), x2 = _mm256_set1_pd(s2),
                  x3 = _mm256_set1_pd(s3);
    Index i = 0;
    for (; i + 4 <= m; i += 4) {
      __m256d u = _mm256_mul_pd(_mm256_loadu_pd(a0 + i), x0);
      __m256d v = _mm256_mul_pd(_mm256_loadu_pd(a1 + i), x1);
      u = _mm256_fmadd_pd(_mm256_loadu_pd(a2 + i), x2, u);
      v = _mm256_fmadd_pd(_mm256_loadu_pd(a3 + i), x3, v);
      _mm256_storeu_pd(y + i, _mm256_add_pd(_mm256_loadu_pd(y + i), _mm256_add_pd(u, v)));
    }
    for (; i < m; ++i) y[i] += (a0[i] * s0 + a1[i] * s1) + (a2[i] * s2 + a3[i] * s3);
  }
  for (; j < n; ++j) {
    const double* a = A + static_cast<std::ptrdiff_t>(j) * lda;
    const double xj = alpha * x[j];
    for (Index i = 0; i < m; ++i) y[i] += a[i] * xj;
  }
}

__attribute__((target("avx2,fma"))) inline void gemv_t_sub_avx2(Index m, Index n, const double* A,
                                                                 Index lda, const double* x,
                                                                 double* y) {
  Index j = 0;
  for (; j + 4 <= n; j += 4) {
    const double* a0 = A + static_cast<std::ptrdiff_t>(j) * lda;
    const double *a1 = a0 + lda, *a2 = a1 + lda, *a3 = a2 + lda;
    __m256d s0 = _mm256_setzero_pd(), s1 = s0, s2 = s0, s3 = s0, t0 = s0, t1 = s0, t2 = s0,
            t3 = s0;
    Index i = 0;
    for (; i + 8 <= m; i += 8) {
      const __m256d xa = _mm256_loadu_pd(x + i), xb = _mm256_loadu_pd(x + i + 4);
      s0 = _mm256_fmadd_pd(_mm256_loadu_pd(a0 + i), xa, s0);
      s1 = _mm256_fmadd_pd(_mm256_loadu_pd(a1 + i), xa, s1);
      s2 = _mm256_fmadd_pd(_mm256_loadu_pd(a2 + i), xa, s2);
      s3 = _mm256_fmadd_pd(_mm256_loadu_pd(a3 + i), xa, s3);
      t0 = _mm256_fmadd_pd(_mm256_loadu_pd(a0 + i + 4), xb, t0);
      t1 = _mm256_fmadd_pd(_mm256_loadu_pd(a1 + i + 4), xb, t1);
      t2 = _mm256_fmadd_pd(_mm256_loadu_pd(a2 + i + 4), xb, t2);
      t3 = _mm256_fmadd_pd(_mm256_loadu_pd(a3 + i + 4), xb, t3);
    }
    double r0 = horizontal_sum(_mm256_add_pd(s0, t0)), r1 = horizontal_sum(_mm256_add_pd(s1, t1));
    double r2 = horizontal_sum(_mm256_add_pd(s2, t2)), r3 = horizontal_sum(_mm256_add_pd(s3, t3));
    for (; i < m; ++i) {
      r0 += a0[i] * x[i];
      r1 += a1[i] * x[i];
      r2 += a2[i] * x[i];
      r3 += a3[i] * x[i];
    }
    y[j] -= r0;
    y[j + 1] -= r1;
    y[j + 2] -= r2;
    y[j + 3] -= r3;
  }
  for (; j < n; ++j) {
    const double* a = A + static_cast<std::ptrdiff_t>(j) * lda;
    double r = 0;
    for (Index i = 0; i < m; ++i) r += a[i] * x[i];
    y[j] -= r;
  }
}

#endif  // CONEFLOW_DETAIL_SIMD_GEMM

// Whether the matrix-vector kernels run for `isa`: any SIMD set (an AVX-512 CPU has AVX2+FMA).
inline bool gemv_kernels_run(Isa isa) { return isa != Isa::None && supported(Isa::Avx2); }

/// y += alpha A x with A m x n column-major (leading dimension lda), y of m entries, for `isa`
/// (AVX2 and AVX-512 both run the AVX2+FMA kernel). Returns false (y untouched) when `isa` is
/// None or not available here: the caller then uses its portable product.
inline bool gemv_n_add(Isa isa, Index m, Index n, double alpha, const double* A, Index lda,
                       const double* x, double* y) {
#ifdef CONEFLOW_DETAIL_SIMD_GEMM
  if (gemv_kernels_run(isa)) {
    gemv_n_avx2(m, n, alpha, A, lda, x, y);
    return true;
  }
#else
  (void)m, (void)n, (void)alpha, (void)A, (void)lda, (void)x, (void)y;
#endif
  (void)isa;
  return false;
}

/// y -= A' x with A m x n column-major (leading dimension lda), x of m and y of n entries; the
/// kernels and the return value as for gemv_n_add.
inline bool gemv_t_sub(Isa isa, Index m, Index n, const double* A, Index lda, const double* x,
                       double* y) {
#ifdef CONEFLOW_DETAIL_SIMD_GEMM
  if (gemv_kernels_run(isa)) {
    gemv_t_sub_avx2(m, n, A, lda, x, y);
    return true;
  }
#else
  (void)m, (void)n, (void)A, (void)lda, (void)x, (void)y;
#endif
  (void)isa;
  return false;
}

/// C -= A B' with C m x n, A m x k, B n x k, all column-major with the given leading dimensions,
/// by the kernels of `isa`. Returns false (C untouched) when `isa` is None or not available
/// here: the caller then uses its portable product.
inline bool gemm_nt_sub(Isa isa, Index m, Index n, Index k, const double* A, Index lda,
                        const double* B, Index ldb, double* C, Index ldc) {
  if (m <= 0 || n <= 0 || k <= 0) return true;  // nothing to subtract
#ifdef CONEFLOW_DETAIL_SIMD_GEMM
  if (isa == Isa::Avx512 && supported(Isa::Avx512)) {
    gemm_nt_sub_blocked<kMr512, kNr512>(m, n, k, A, lda, B, ldb, C, ldc, kernel_avx512);
    return true;
  }
  if (isa == Isa::Avx2 && supported(Isa::Avx2)) {
    gemm_nt_sub_blocked<kMr256, kNr256>(m, n, k, A, lda, B, ldb, C, ldc, kernel_avx2);
    return true;
  }
#else
  (void)A, (void)lda, (void)B, (void)ldb, (void)C, (void)ldc;
#endif
  (void)isa;
  return false;
}

}  // namespace simd
}  // namespace detail
}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_LINALG_SIMD_GEMM_HPP
// ---- end coneflow/linalg/simd_gemm.hpp ----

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
#endif  // CONEFLOW_SINGLE_CONEFLOW_LINALG_SUPERNODAL_HPP
// ---- end coneflow/linalg/supernodal.hpp ----

namespace coneflow {
namespace backend {

/// Default in-header backend: supernodal multifrontal Cholesky with nested-dissection ordering.
using Default = Supernodal;

}  // namespace backend
}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_LINALG_DEFAULT_BACKEND_HPP
// ---- end coneflow/linalg/default_backend.hpp ----
// ---- begin coneflow/linalg/parallel_vector.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_LINALG_PARALLEL_VECTOR_HPP
#define CONEFLOW_SINGLE_CONEFLOW_LINALG_PARALLEL_VECTOR_HPP
// Coefficient-wise vector arithmetic over the OpenMP threads, for the interior-point method's
// per-iteration vector work (dozens of passes over vectors of a million entries on a
// finite-element step, each of them a serial Eigen loop otherwise; docs/performance.md, session
// 12). Only coefficient-wise work is split: every entry is computed exactly as the serial
// expression computes it, so the results do not depend on the thread count. Reductions whose
// value would depend on the summation order (dot products) stay with Eigen.

#include <algorithm>
#include <cmath>
#include <limits>

#ifdef _OPENMP
#include <omp.h>
#endif


namespace coneflow {
namespace detail {

/// From this many coefficients on, the functions below split the work over the threads; below,
/// a parallel region's start-up (microseconds) would cost as much as the loop.
constexpr Index kParallelVectorSize = Index(1) << 16;

/// The largest |v| of a stream of values, NaN-sticky: a NaN anywhere makes the result NaN, so
/// that a residual with a NaN can never pass a tolerance (Eigen's maxCoeff leaves NaN
/// unspecified). Padded to a cache line: one per thread, side by side in an array.
struct alignas(64) MaxAbs {
  double value = 0;
  bool nan = false;
  void add(double v) {
    const double a = std::abs(v);
    if (a > value)
      value = a;
    else if (a != a)
      nan = true;
  }
  void merge(const MaxAbs& other) {
    value = std::max(value, other.value);
    nan = nan || other.nan;
  }
  double result() const { return nan ? std::numeric_limits<double>::quiet_NaN() : value; }
};

/// Calls f(begin, end) on contiguous ranges covering [0, n), one per thread (range starts a
/// multiple of 8 coefficients, so Eigen's aligned packets line up), or once on [0, n) when n is
/// small. f must only write coefficients of its own range.
template <class F>
void for_each_range(Index n, F&& f) {
#ifdef _OPENMP
  if (n >= kParallelVectorSize && omp_get_max_threads() > 1) {
#pragma omp parallel
    {
      const Index t = omp_get_thread_num(), nt = omp_get_num_threads();
      auto start = [&](Index k) { return k == nt ? n : std::min(n, (n * k / nt) & ~Index(7)); };
      const Index begin = start(t), end = start(t + 1);
      if (end > begin) f(begin, end);
    }
    return;
  }
#endif
  f(Index(0), n);
}

/// dst = expr for a coefficient-wise expression (sums, scalings, quotients of vectors; no
/// products of matrices), over the threads. expr may read dst at the same index (x = x + a dx).
template <class Expr>
void parallel_assign(Vector& dst, const Eigen::MatrixBase<Expr>& expr) {
  const Index n = expr.size();
  if (dst.size() != n) dst.resize(n);
  const Expr& e = expr.derived();
  for_each_range(n, [&](Index begin, Index end) {
    dst.segment(begin, end - begin) = e.segment(begin, end - begin);
  });
}

/// max |v_i| over the threads; 0 for an empty vector, NaN if any entry is NaN (so that a residual
/// with a NaN never passes a tolerance).
inline double parallel_inf_norm(const Vector& v) {
  const Index n = v.size();
  MaxAbs all;
#pragma omp parallel if (n >= kParallelVectorSize)
  {
    MaxAbs mine;
#pragma omp for schedule(static) nowait
    for (Index i = 0; i < n; ++i) mine.add(v[i]);
#pragma omp critical(coneflow_parallel_inf_norm)
    all.merge(mine);  // a maximum: the order of the merges does not matter
  }
  return all.result();
}

/// Whether every entry of v is finite, over the threads.
inline bool parallel_all_finite(const Vector& v) {
  const Index n = v.size();
  bool bad = false;
#pragma omp parallel for schedule(static) reduction(|| : bad) if (n >= kParallelVectorSize)
  for (Index i = 0; i < n; ++i) bad = bad || !std::isfinite(v[i]);
  return !bad;
}

}  // namespace detail
}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_LINALG_PARALLEL_VECTOR_HPP
// ---- end coneflow/linalg/parallel_vector.hpp ----
// ---- begin coneflow/linalg/simplicial.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_LINALG_SIMPLICIAL_HPP
#define CONEFLOW_SINGLE_CONEFLOW_LINALG_SIMPLICIAL_HPP
/// @file
/// Eigen's simplicial LL' as a LinearBackend: in-header, simple, slow on 3D P2 stiffness patterns.

#include <Eigen/OrderingMethods>
#include <Eigen/SparseCholesky>


namespace coneflow {
namespace backend {

/// LinearBackend (docs/concepts/linear_backend.md) over Eigen::SimplicialLLT with AMD ordering.
/// Takes the lower triangle (diagonal included) of an SPD matrix in CSC form.
class Simplicial {
 public:
  static constexpr const char* name = "simplicial";  ///< the backend in reports

  /// Symbolic analysis (ordering, elimination tree, pattern of L): once per sparsity pattern.
  void analyze_pattern(const SparseMatrix& lower) {
    solver_.analyzePattern(lower);
    analyzed_ = solver_.info() == Eigen::Success;
    if (!analyzed_) throw Error("backend::Simplicial: symbolic analysis failed");
  }

  /// Numeric factorisation of a matrix with the analysed pattern; false if not positive definite.
  bool factorize(const SparseMatrix& lower) {
    if (!analyzed_) analyze_pattern(lower);
    solver_.factorize(lower);
    ok_ = solver_.info() == Eigen::Success;
    return ok_;
  }

  /// Whether the last factorisation succeeded.
  bool ok() const { return ok_; }

  /// Overwrites rhs (size n) with the solution of L L' x = rhs.
  void solve_in_place(Vector& rhs) const { rhs = solver_.solve(rhs); }

 private:
  Eigen::SimplicialLLT<SparseMatrix, Eigen::Lower, Eigen::AMDOrdering<Index>> solver_;
  bool analyzed_ = false;
  bool ok_ = false;
};

}  // namespace backend
}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_LINALG_SIMPLICIAL_HPP
// ---- end coneflow/linalg/simplicial.hpp ----
// ---- begin coneflow/linalg/small_dense.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_LINALG_SMALL_DENSE_HPP
#define CONEFLOW_SINGLE_CONEFLOW_LINALG_SMALL_DENSE_HPP
/// @file
/// Kernels for the small dense matrices of the condensed KKT system (one element's stresses and
/// inertia variables: n = 10, 24, 30): in the assembly of S, the Cholesky factor of each block
/// (cholesky_prepared) and its E Q^{-1} E' (solve_gram); in the solves, triangular solves with
/// that factor and the products with a tall Y (n x ne). Each in a portable form and an AVX2+FMA
/// form chosen per call (`wide`, from simd::supported). Y y and the substitutions' panel updates are simd_gemm.hpp's
/// y += alpha A x kernel (gemv_n_avx2); Y't has a kernel of its own (below). A build for
/// baseline x86-64 compiles the portable forms for SSE2, two doubles per instruction and no
/// fused multiply-add, and Eigen's fixed-size kernels likewise; these passes are bound by their
/// per-block work, not by memory bandwidth (docs/performance.md, sessions 10 and 11), so the
/// machine's 4-wide FMA units are worth the second form.
///
/// Storage: column-major, leading dimension n. A factor is n x n, prepared for the solves by
/// prepare_solves: L's strictly lower triangle, L' mirrored into the strictly upper one, and
/// 1 / L(j, j) on the diagonal. Both substitutions are then column updates (contiguous loads,
/// independent multiply-adds), and the chain from one unknown to the next is a multiply and a
/// multiply-add instead of a division (13-20 cycles of latency each, 24 in a row for n = 24).
/// N is n when known at compile time, else Eigen::Dynamic (-1) and the run-time n is used.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <type_traits>


namespace coneflow {
namespace detail {
namespace small_dense {

template <int N>
constexpr Index size_of(Index n) {
  return N > 0 ? static_cast<Index>(N) : n;
}

/// Turns the lower Cholesky factor in the n x n `l` (upper triangle unused) into the solves'
/// form: the strictly lower triangle copied into the strictly upper one, the diagonal inverted.
inline void prepare_solves(double* l, Index n) {
  for (Index j = 0; j < n; ++j) {
    for (Index i = j + 1; i < n; ++i) l[j + i * n] = l[i + j * n];
    l[j + j * n] = 1.0 / l[j + j * n];
  }
}

// Cholesky factorisation into the prepare_solves form, left-looking: column j of L is
// (Q(j:n, j) - L(j:n, 0:j) L(j, 0:j)') / L(j, j), where L(j, 0:j) is the mirrored, contiguous
// column j above the diagonal (written as each earlier column finished). `update` is the
// column update y -= A x (the portable loop or simd::gemv_n_avx2). False when a pivot is not
// positive and finite (NaN included), the rest of l then unspecified.
template <class Update>
bool cholesky_prepared_with(double* l, Index n, Update&& update) {
  for (Index j = 0; j < n; ++j) {
    double* col = l + static_cast<std::ptrdiff_t>(j) * n;
    update(n - j, j, l + j, n, col, col + j);
    const double pivot = col[j];
    if (!(pivot > 0) || !(pivot < std::numeric_limits<double>::infinity())) return false;
    const double inv = 1.0 / std::sqrt(pivot);
    col[j] = inv;
    for (Index i = j + 1; i < n; ++i) {
      const double lij = col[i] * inv;
      col[i] = lij;
      l[j + static_cast<std::ptrdiff_t>(i) * n] = lij;
    }
  }
  return true;
}

// ---- portable forms --------------------------------------------------------------------------

template <int N>
void solve_lower_portable(const double* l, Index n_, double* x) {
  const Index n = size_of<N>(n_);
  for (Index j = 0; j < n; ++j) {
    const double xj = x[j] * l[j + j * n];
    x[j] = xj;
    for (Index i = j + 1; i < n; ++i) x[i] -= l[i + j * n] * xj;
  }
}

template <int N>
void solve_lower_transpose_portable(const double* l, Index n_, double* x) {
  const Index n = size_of<N>(n_);
  for (Index i = n - 1; i >= 0; --i) {
    const double xi = x[i] * l[i + i * n];
    x[i] = xi;
    for (Index r = 0; r < i; ++r) x[r] -= l[r + i * n] * xi;
  }
}

template <int N>
void add_transposed_product_portable(const double* Y, Index n_, Index ne, const double* t,
                                     double* out) {
  const Index n = size_of<N>(n_);
  for (Index j = 0; j < ne; ++j) {
    const double* y = Y + static_cast<std::ptrdiff_t>(j) * n;
    double sum = 0;
    for (Index i = 0; i < n; ++i) sum += y[i] * t[i];
    out[j] += sum;
  }
}

template <int N>
void subtract_product_portable(const double* Y, Index n_, Index ne, const double* y, double* t) {
  const Index n = size_of<N>(n_);
  for (Index j = 0; j < ne; ++j) {
    const double* c = Y + static_cast<std::ptrdiff_t>(j) * n;
    const double yj = y[j];
    for (Index i = 0; i < n; ++i) t[i] -= c[i] * yj;
  }
}

/// Rows of the scratch that solve_gram works in: ne rounded up to whole 4-wide vectors.
inline Index padded_rows(Index ne) { return (ne + 3) / 4 * 4; }

// Z(:, j) = E(:, j) (or, with y_ready, the row j of Y', i.e. Y's column entries Y(j, :)) for the
// n columns of the padded scratch z (ld = padded_rows(ne)), zeros below row ne.
inline void load_gram_scratch(const double* E, Index n, Index ne, const double* Y, bool y_ready,
                              double* z) {
  const Index ld = padded_rows(ne);
  for (Index j = 0; j < n; ++j) {
    double* zj = z + static_cast<std::ptrdiff_t>(j) * ld;
    if (y_ready)
      for (Index i = 0; i < ne; ++i) zj[i] = Y[j + static_cast<std::ptrdiff_t>(i) * n];
    else
      std::copy(E + static_cast<std::ptrdiff_t>(j) * ne,
                E + static_cast<std::ptrdiff_t>(j + 1) * ne, zj);
    std::fill(zj + ne, zj + ld, 0.0);
  }
}

// Y = Z' (n x ne, leading dimension n) from the padded scratch.
inline void store_gram_solution(const double* z, Index n, Index ne, double* Y) {
  const Index ld = padded_rows(ne);
  for (Index i = 0; i < ne; ++i)
    for (Index j = 0; j < n; ++j)
      Y[j + static_cast<std::ptrdiff_t>(i) * n] = z[i + static_cast<std::ptrdiff_t>(j) * ld];
}

template <int N>
void solve_gram_portable(const double* l, Index n_, Index ne, bool solve, double* z, double* m) {
  const Index n = size_of<N>(n_), ld = padded_rows(ne);
  for (Index j = 0; solve && j < n; ++j) {
    double* zj = z + static_cast<std::ptrdiff_t>(j) * ld;
    const double* u = l + static_cast<std::ptrdiff_t>(j) * n;  // L(j, 0:j), mirrored
    for (Index k = 0; k < j; ++k) {
      const double* zk = z + static_cast<std::ptrdiff_t>(k) * ld;
      const double ujk = u[k];
      for (Index i = 0; i < ld; ++i) zj[i] -= zk[i] * ujk;
    }
    const double inv = l[j + static_cast<std::ptrdiff_t>(j) * n];
    for (Index i = 0; i < ld; ++i) zj[i] *= inv;
  }
  for (Index c = 0; c < ne; ++c)
    for (Index i = c; i < ne; ++i) {
      double sum = 0;
      for (Index k = 0; k < n; ++k)
        sum += z[i + static_cast<std::ptrdiff_t>(k) * ld] *
               z[c + static_cast<std::ptrdiff_t>(k) * ld];
      m[i + static_cast<std::ptrdiff_t>(c) * ld] = sum;
    }
}

// ---- AVX2+FMA forms --------------------------------------------------------------------------

#ifdef CONEFLOW_DETAIL_SIMD_GEMM

// Forward substitution in panels of four columns: the 4 x 4 diagonal block scalar, the rows
// below it in one 4-column update (simd::gemv_n_avx2, y -= A x).
template <int N>
__attribute__((target("avx2,fma"))) void solve_lower_avx2(const double* l, Index n_, double* x) {
  const Index n = size_of<N>(n_);
  for (Index j0 = 0; j0 < n; j0 += 4) {
    const Index j1 = std::min<Index>(j0 + 4, n);
    for (Index j = j0; j < j1; ++j) {
      const double xj = x[j] * l[j + j * n];
      x[j] = xj;
      for (Index i = j + 1; i < j1; ++i) x[i] -= l[i + j * n] * xj;
    }
    if (j1 == n) break;
    simd::gemv_n_avx2(n - j1, j1 - j0, -1.0, l + j1 + static_cast<std::ptrdiff_t>(j0) * n, n,
                      x + j0, x + j1);
  }
}

// Back substitution with L' from the strictly upper triangle, in panels of four columns aligned
// at 0 (the last one may be narrower): its diagonal block scalar, then the rows above it.
template <int N>
__attribute__((target("avx2,fma"))) void solve_lower_transpose_avx2(const double* l, Index n_,
                                                                    double* x) {
  const Index n = size_of<N>(n_);
  if (n == 0) return;
  for (Index b0 = ((n - 1) / 4) * 4; b0 >= 0; b0 -= 4) {
    const Index b1 = std::min<Index>(b0 + 4, n);
    for (Index i = b1 - 1; i >= b0; --i) {
      const double xi = x[i] * l[i + i * n];
      x[i] = xi;
      for (Index r = b0; r < i; ++r) x[r] -= l[r + i * n] * xi;
    }
    if (b0 == 0) break;
    simd::gemv_n_avx2(b0, b1 - b0, -1.0, l + static_cast<std::ptrdiff_t>(b0) * n, n, x + b0, x);
  }
}

// Four columns at a time: one 4-wide partial sum per column over the rows, the four reduced
// together (two horizontal adds and a lane swap) and added to out[j..j+3] in one store. Not
// simd::gemv_t_sub_avx2 (y -= A'x, the supernodal solves'): that one reduces each column on its
// own and steps 8 rows, leaving n = 10 and 30 partly scalar; the block passes were about 5%
// slower on it (same-time pairs, session 11).
template <int N>
__attribute__((target("avx2,fma"))) void add_transposed_product_avx2(const double* Y, Index n_,
                                                                     Index ne, const double* t,
                                                                     double* out) {
  const Index n = size_of<N>(n_);
  const Index n4 = n - n % 4;
  Index j = 0;
  for (; j + 4 <= ne; j += 4) {
    const double* y0 = Y + static_cast<std::ptrdiff_t>(j) * n;
    const double *y1 = y0 + n, *y2 = y1 + n, *y3 = y2 + n;
    __m256d s0 = _mm256_setzero_pd(), s1 = s0, s2 = s0, s3 = s0;
    for (Index i = 0; i < n4; i += 4) {
      const __m256d tv = _mm256_loadu_pd(t + i);
      s0 = _mm256_fmadd_pd(_mm256_loadu_pd(y0 + i), tv, s0);
      s1 = _mm256_fmadd_pd(_mm256_loadu_pd(y1 + i), tv, s1);
      s2 = _mm256_fmadd_pd(_mm256_loadu_pd(y2 + i), tv, s2);
      s3 = _mm256_fmadd_pd(_mm256_loadu_pd(y3 + i), tv, s3);
    }
    const __m256d h01 = _mm256_hadd_pd(s0, s1), h23 = _mm256_hadd_pd(s2, s3);
    __m256d sum = _mm256_add_pd(_mm256_permute2f128_pd(h01, h23, 0x20),
                                _mm256_permute2f128_pd(h01, h23, 0x31));
    if (n4 < n) {
      double tail[4] = {0, 0, 0, 0};
      for (Index i = n4; i < n; ++i) {
        tail[0] += y0[i] * t[i];
        tail[1] += y1[i] * t[i];
        tail[2] += y2[i] * t[i];
        tail[3] += y3[i] * t[i];
      }
      sum = _mm256_add_pd(sum, _mm256_loadu_pd(tail));
    }
    _mm256_storeu_pd(out + j, _mm256_add_pd(_mm256_loadu_pd(out + j), sum));
  }
  for (; j < ne; ++j) {
    const double* y = Y + static_cast<std::ptrdiff_t>(j) * n;
    double sum = 0;
    for (Index i = 0; i < n; ++i) sum += y[i] * t[i];
    out[j] += sum;
  }
}

// Rows [0, 4V) of solve_gram's triangular solve, z offset to the first of them: V 4-wide
// accumulators per column of Z (V <= 8 keeps them and the broadcast in the 16 registers), the
// columns in order, each against all the earlier ones.
template <int V>
__attribute__((target("avx2,fma"))) void solve_gram_rows_avx2(const double* l, Index n, double* z,
                                                              Index ld) {
  for (Index j = 0; j < n; ++j) {
    double* zj = z + static_cast<std::ptrdiff_t>(j) * ld;
    const double* u = l + static_cast<std::ptrdiff_t>(j) * n;
    __m256d acc[V];
    for (int v = 0; v < V; ++v) acc[v] = _mm256_loadu_pd(zj + 4 * v);
    for (Index k = 0; k < j; ++k) {
      const __m256d s = _mm256_broadcast_sd(u + k);
      const double* zk = z + static_cast<std::ptrdiff_t>(k) * ld;
      for (int v = 0; v < V; ++v) acc[v] = _mm256_fnmadd_pd(_mm256_loadu_pd(zk + 4 * v), s, acc[v]);
    }
    const __m256d inv = _mm256_broadcast_sd(l + j + static_cast<std::ptrdiff_t>(j) * n);
    for (int v = 0; v < V; ++v) _mm256_storeu_pd(zj + 4 * v, _mm256_mul_pd(acc[v], inv));
  }
}

// Rows [0, 4V) of column c of the Gram Z Z' (z offset to the first row, zc = &Z(c, 0)).
template <int V>
__attribute__((target("avx2,fma"))) void gram_rows_avx2(const double* z, Index ld, Index n,
                                                        const double* zc, double* out) {
  __m256d acc[V];
  for (int v = 0; v < V; ++v) acc[v] = _mm256_setzero_pd();
  for (Index k = 0; k < n; ++k) {
    const __m256d s = _mm256_broadcast_sd(zc + static_cast<std::ptrdiff_t>(k) * ld);
    const double* zk = z + static_cast<std::ptrdiff_t>(k) * ld;
    for (int v = 0; v < V; ++v) acc[v] = _mm256_fmadd_pd(_mm256_loadu_pd(zk + 4 * v), s, acc[v]);
  }
  for (int v = 0; v < V; ++v) _mm256_storeu_pd(out + 4 * v, acc[v]);
}

// Calls f(std::integral_constant<int, V>) for the chunks of up to 8 vectors covering rows
// [r0, ld), with the chunk's first row.
template <class F>
void for_each_row_chunk(Index r0, Index ld, F&& f) {
  for (; r0 < ld; r0 += 32) {
    switch (std::min<Index>(8, (ld - r0) / 4)) {
      case 1: f(std::integral_constant<int, 1>{}, r0); break;
      case 2: f(std::integral_constant<int, 2>{}, r0); break;
      case 3: f(std::integral_constant<int, 3>{}, r0); break;
      case 4: f(std::integral_constant<int, 4>{}, r0); break;
      case 5: f(std::integral_constant<int, 5>{}, r0); break;
      case 6: f(std::integral_constant<int, 6>{}, r0); break;
      case 7: f(std::integral_constant<int, 7>{}, r0); break;
      default: f(std::integral_constant<int, 8>{}, r0); break;
    }
  }
}

template <int N>
__attribute__((target("avx2,fma"))) void solve_gram_avx2(const double* l, Index n_, Index ne,
                                                         bool solve, double* z, double* m) {
  const Index n = size_of<N>(n_), ld = padded_rows(ne);
  if (solve)
    for_each_row_chunk(0, ld, [&](auto v, Index r0) {
      solve_gram_rows_avx2<decltype(v)::value>(l, n, z + r0, ld);
    });
  for (Index c = 0; c < ne; ++c)
    for_each_row_chunk(c / 4 * 4, ld, [&](auto v, Index r0) {
      gram_rows_avx2<decltype(v)::value>(z + r0, ld, n, z + c,
                                         m + r0 + static_cast<std::ptrdiff_t>(c) * ld);
    });
}

#endif  // CONEFLOW_DETAIL_SIMD_GEMM

// ---- dispatch --------------------------------------------------------------------------------

/// Whether this CPU runs the AVX2+FMA forms (read once).
inline bool wide_kernels() { return simd::supported(simd::Isa::Avx2); }

/// x = L^{-1} x (a factor in prepare_solves form).
template <int N>
void solve_lower(bool wide, const double* l, Index n, double* x) {
#ifdef CONEFLOW_DETAIL_SIMD_GEMM
  if (wide) return solve_lower_avx2<N>(l, n, x);
#endif
  (void)wide;
  solve_lower_portable<N>(l, n, x);
}

/// x = L^{-T} x (a factor in prepare_solves form).
template <int N>
void solve_lower_transpose(bool wide, const double* l, Index n, double* x) {
#ifdef CONEFLOW_DETAIL_SIMD_GEMM
  if (wide) return solve_lower_transpose_avx2<N>(l, n, x);
#endif
  (void)wide;
  solve_lower_transpose_portable<N>(l, n, x);
}

/// out[j] += Y(:, j)' t for the ne columns of Y (n x ne).
template <int N>
void add_transposed_product(bool wide, const double* Y, Index n, Index ne, const double* t,
                            double* out) {
#ifdef CONEFLOW_DETAIL_SIMD_GEMM
  if (wide) return add_transposed_product_avx2<N>(Y, n, ne, t, out);
#endif
  (void)wide;
  add_transposed_product_portable<N>(Y, n, ne, t, out);
}

/// t -= Y y (Y n x ne, y of length ne).
template <int N>
void subtract_product(bool wide, const double* Y, Index n, Index ne, const double* y, double* t) {
#ifdef CONEFLOW_DETAIL_SIMD_GEMM
  if (wide) return simd::gemv_n_avx2(size_of<N>(n), ne, -1.0, Y, size_of<N>(n), y, t);
#endif
  (void)wide;
  subtract_product_portable<N>(Y, n, ne, y, t);
}

/// Factors the SPD matrix Q in `l` (n x n, its lower triangle with the diagonal read, the
/// upper triangle overwritten) as Q = L L' straight into the prepare_solves form (the solves'
/// and solve_gram's input). Eigen's LLT on the fixed-size 24 x 24 took 1.9 us, its column
/// updates being dynamic-size products; this one's are the AVX2 gemv (wide) or a plain loop.
/// False when Q is not numerically positive definite (a pivot <= 0, inf or NaN).
template <int N>
bool cholesky_prepared(bool wide, double* l, Index n) {
  const Index nn = size_of<N>(n);
#ifdef CONEFLOW_DETAIL_SIMD_GEMM
  if (wide)
    return cholesky_prepared_with(l, nn, [](Index m, Index k, const double* A, Index lda,
                                            const double* x, double* y) {
      simd::gemv_n_avx2(m, k, -1.0, A, lda, x, y);
    });
#endif
  (void)wide;
  return cholesky_prepared_with(l, nn, [](Index m, Index k, const double* A, Index lda,
                                          const double* x, double* y) {
    for (Index c = 0; c < k; ++c) {
      const double* a = A + static_cast<std::ptrdiff_t>(c) * lda;
      const double xc = x[c];
      for (Index i = 0; i < m; ++i) y[i] -= a[i] * xc;
    }
  });
}

/// Y = L^{-1} E' and the lower triangle of Y'Y, the condensed KKT's E Q^{-1} E' for Q = L L'
/// (a factor in prepare_solves form, n x n; E ne x n and Y n x ne, column-major with leading
/// dimensions ne and n). Computed as Z = Y' = E L^{-T} in the scratch `z` (padded_rows(ne) x n,
/// the rows padded with zeros to whole 4-wide vectors): the rows of Z are independent
/// substitutions, so each column j, (E(:, j) - Z(:, 0:j) L(j, 0:j)') / L(j, j), is a handful of
/// vector multiply-adds per earlier column, L's row j being the mirrored, contiguous column j
/// of the prepared form. Then Y'Y = Z Z'. Eigen's triangular solve and rank update took 9 us
/// on n = 24, ne = 30 (their blocking and packing are for large matrices). With y_ready, Y is
/// given (a free group sharing an earlier one's matrices) and only its Gram is formed. The
/// Gram's lower triangle (rows i >= c of column c, i < ne) goes to `m`, leading dimension
/// padded_rows(ne); `m` needs padded_rows(ne)^2 doubles.
template <int N>
void solve_gram(bool wide, const double* l, Index n, const double* E, Index ne, double* Y,
                bool y_ready, double* z, double* m) {
  const Index nn = size_of<N>(n);
  load_gram_scratch(E, nn, ne, Y, y_ready, z);
#ifdef CONEFLOW_DETAIL_SIMD_GEMM
  if (wide)
    solve_gram_avx2<N>(l, nn, ne, !y_ready, z, m);
  else
#endif
    solve_gram_portable<N>(l, nn, ne, !y_ready, z, m);
  (void)wide;
  if (!y_ready) store_gram_solution(z, nn, ne, Y);
}

}  // namespace small_dense
}  // namespace detail
}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_LINALG_SMALL_DENSE_HPP
// ---- end coneflow/linalg/small_dense.hpp ----

// conic
// ---- begin coneflow/conic/cbf.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_CONIC_CBF_HPP
#define CONEFLOW_SINGLE_CONEFLOW_CONIC_CBF_HPP
/// @file
/// Conic Benchmark Format (CBF, version 3) input and output: read_cbf / parse_cbf /
/// read_cbf_model (cbf_reader.hpp) and write_cbf (cbf_writer.hpp).

// ---- begin coneflow/conic/cbf_reader.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_CONIC_CBF_READER_HPP
#define CONEFLOW_SINGLE_CONEFLOW_CONIC_CBF_READER_HPP
/// @file
/// Reader of the Conic Benchmark Format (CBF, version 3, as used by CBLIB and MOSEK) into a
/// ConicProblem.
///
/// Mapping. CBF states `min/max g_obj  s.t.  g_i in K_i, G_i >= 0 (PSD), x_j in K_j, X_j >= 0`
/// with `g_i = sum_j <F_ij, X_j> + sum_j a_ij x_j + b_i` and `G_i = sum_j x_j H_ij + D_i`. Our
/// variables are the scalar x (in CBF order), followed by one svec block per PSD variable X_j
/// (svec order and sqrt(2) scaling of conic/cone.hpp, so `<F, X>` = svec(F)' svec(X)). Our rows
/// `A x + s = b, s in K` come in this fixed order:
///   1. the CON rows in file order, one cone per CON cone line (a free `F` chunk constrains
///      nothing and takes no row; `CbfModel::constraint_rows` maps CBF rows to ours). L+ / L= /
///      Q / QR give rows `-(a x + F part) + s = b`; L- gives `(a x + F part) + s = -b`.
///   2. the VAR domains in file order, one cone per non-free chunk: `-x + s = 0` (`x + s = 0`
///      for L-).
///   3. the PSDCON blocks in file order, svec rows: `-sum_j x_j svec(H_ij) + s = svec(D_i)`.
///   4. the PSD variables in file order: `-svec(X_j) + s = 0` in a PSD cone.
/// All non-PSD cones thus come before all PSD cones, and no cones are merged, so the writer's
/// output (all variables free, scalar CON rows then PSDCON blocks) reads back into exactly the
/// problem that was read: read(write(read(file))) == read(file), to the last bit.
///
/// Every malformed input throws coneflow::Error "`<source>`: line N: `<what was wrong, what was
/// expected>`"; the reader never allocates more than the sizes declared in the file allow, and
/// those are capped by CbfReadOptions::max_size.

#include <charconv>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <istream>
#include <limits>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

// ---- begin coneflow/conic/cone.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_CONIC_CONE_HPP
#define CONEFLOW_SINGLE_CONEFLOW_CONIC_CONE_HPP
/// @file
/// The cones a conic problem's rows may belong to, and their row counts.

#include <string>


namespace coneflow {

/// Kind of a cone K_i in `A x + s = b, s in K = K_1 x ... x K_p`.
enum class ConeKind {
  Zero,                ///< {0}^d: equality rows.
  Nonnegative,         ///< R_+^d.
  SecondOrder,         ///< {(t, u) in R x R^{d-1} : t >= ||u||}.
  RotatedSecondOrder,  ///< {(t, v, u) : 2 t v >= ||u||^2, t, v >= 0}, d >= 2 (CBF's QR cone).
  PositiveSemidefinite ///< {svec(S) : S = S^T >= 0}, S of order n; see svec() below.
};

/// One cone of a product: its kind and its size. For PositiveSemidefinite, `dim` is the order n of
/// the matrix and the cone takes n(n+1)/2 rows, in the svec order of `svec_index`: the lower
/// triangle column by column, (0,0), (1,0), ..., (n-1,0), (1,1), ..., with off-diagonal entries
/// scaled by sqrt(2) so that svec(X)^T svec(Y) = trace(XY).
struct ConeSpec {
  ConeKind kind = ConeKind::Zero;  ///< which cone
  Index dim = 0;  ///< dimension (PSD: the matrix side n)

  /// Number of rows of A the cone occupies.
  Index rows() const {
    return kind == ConeKind::PositiveSemidefinite ? dim * (dim + 1) / 2 : dim;
  }
};

/// Row offset of entry (i, j), i >= j, of an order-n symmetric matrix in svec order.
inline Index svec_index(Index n, Index i, Index j) {
  if (i < j) std::swap(i, j);
  // Columns 0..j-1 hold n, n-1, ..., n-j+1 entries.
  return j * n - j * (j - 1) / 2 + (i - j);
}

/// Human-readable cone name, as used in messages and reports.
inline std::string to_string(ConeKind kind) {
  switch (kind) {
    case ConeKind::Zero: return "zero";
    case ConeKind::Nonnegative: return "nonnegative";
    case ConeKind::SecondOrder: return "second-order";
    case ConeKind::RotatedSecondOrder: return "rotated second-order";
    case ConeKind::PositiveSemidefinite: return "positive semidefinite";
  }
  return "unknown";
}

/// Shorthands for building cone lists: a cone of dimension d (psd_cone: of n x n matrices,
/// n (n + 1) / 2 rows in svec order).
/// @{
inline ConeSpec zero_cone(Index d) { return {ConeKind::Zero, d}; }
inline ConeSpec nonnegative_cone(Index d) { return {ConeKind::Nonnegative, d}; }
inline ConeSpec second_order_cone(Index d) { return {ConeKind::SecondOrder, d}; }
inline ConeSpec rotated_second_order_cone(Index d) { return {ConeKind::RotatedSecondOrder, d}; }
inline ConeSpec psd_cone(Index n) { return {ConeKind::PositiveSemidefinite, n}; }
/// @}

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_CONIC_CONE_HPP
// ---- end coneflow/conic/cone.hpp ----
// ---- begin coneflow/conic/problem.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_CONIC_PROBLEM_HPP
#define CONEFLOW_SINGLE_CONEFLOW_CONIC_PROBLEM_HPP
/// @file
/// The conic problem container: min 1/2 x'Px + q'x + c  s.t.  A x + s = b, s in K.

#include <cmath>
#include <vector>


namespace coneflow {

/// Optional description of a block-separable problem, which the condensed KKT path exploits.
///
/// Variables are split into contiguous blocks, block k owning `[variable_offsets[k],
/// variable_offsets[k+1])`. The first `global_rows` rows of A are equalities (zero cones) that may
/// couple blocks (in the finite-element step: equilibrium, one row per free dof). Every other row
/// belongs to one block, block k owning rows `[row_offsets[k], row_offsets[k+1])`
/// (row_offsets[0] == global_rows), may reference only that block's variables, and lies in a cone
/// (not the zero cone) that does not straddle two blocks. P must be block diagonal.
///
/// The last `global_variables` variables may belong to no block (a bordered unknown such as the
/// load multiplier of limit analysis): their columns may touch only the global rows and P must
/// be zero on them. The condensed path eliminates them by a small dense border system.
struct BlockStructure {
  Index global_rows = 0;                 ///< leading equality rows shared by the blocks
  Index global_variables = 0;            ///< trailing variables outside every block
  std::vector<Index> variable_offsets;  ///< size blocks()+1, from 0 to n - global_variables
  std::vector<Index> row_offsets;       ///< size blocks()+1, from global_rows to m

  /// Number of blocks.
  Index blocks() const {
    return variable_offsets.empty() ? 0 : static_cast<Index>(variable_offsets.size()) - 1;
  }
  bool empty() const { return variable_offsets.empty(); }  ///< no block structure declared
};

/// A convex conic problem with a quadratic objective,
///
///     minimise  1/2 x'Px + q'x + objective_constant
///     subject to  A x + s = b,  s in K = cones[0] x cones[1] x ...,
///
/// with x in R^n, s in R^m. The cones take A's rows in order; their row counts add up to m.
/// The dual is: maximise -1/2 x'Px - b'z + c subject to Px + q + A'z = 0, z in K* (= K here, all
/// cones being self-dual).
struct ConicProblem {
  SparseMatrix P;                 ///< n x n, symmetric PSD, upper triangle only (may be empty: LP)
  Vector q;                       ///< size n
  SparseMatrix A;                 ///< m x n
  Vector b;                       ///< size m
  std::vector<ConeSpec> cones;    ///< in row order; row counts sum to m
  Scalar objective_constant = 0;  ///< added to the reported objective
  BlockStructure blocks;          ///< optional: enables the condensed KKT path

  Index variables() const { return static_cast<Index>(q.size()); }  ///< n, the size of x
  Index rows() const { return static_cast<Index>(b.size()); }       ///< m, the rows of A

  /// Checks dimensions, cone sizes, finiteness and the P storage convention; throws Error naming
  /// the offending field and value.
  void validate() const {
    const Index n = variables();
    const Index m = rows();
    if (A.rows() != m || A.cols() != n)
      throw Error(detail::concat("ConicProblem.A is ", A.rows(), " x ", A.cols(),
                                 ": it must be rows() x variables() = ", m, " x ", n));
    if (P.size() != 0 && (P.rows() != n || P.cols() != n))
      throw Error(detail::concat("ConicProblem.P is ", P.rows(), " x ", P.cols(),
                                 ": it must be empty or ", n, " x ", n));
    Index total = 0;
    for (std::size_t i = 0; i < cones.size(); ++i) {
      const ConeSpec& c = cones[i];
      const Index min_dim = c.kind == ConeKind::SecondOrder          ? 1
                            : c.kind == ConeKind::RotatedSecondOrder ? 2
                                                                     : 1;
      if (c.dim < min_dim)
        throw Error(detail::concat("ConicProblem.cones[", i, "].dim = ", c.dim, " for a ",
                                   to_string(c.kind), " cone: it must be >= ", min_dim));
      total += c.rows();
    }
    if (total != m)
      throw Error(detail::concat("ConicProblem.cones take ", total,
                                 " rows in all: they must take rows() = ", m));
    auto check_finite = [](const char* field, const Scalar* v, Index size) {
      for (Index i = 0; i < size; ++i)
        if (!std::isfinite(v[i]))
          throw Error(detail::concat("ConicProblem.", field, " entry ", i, " = ", v[i],
                                     ": all entries must be finite"));
    };
    check_finite("q", q.data(), n);
    check_finite("b", b.data(), m);
    if (!std::isfinite(objective_constant))
      detail::throw_invalid("ConicProblem.objective_constant", objective_constant, "finite");
    for (int k = 0; k < A.outerSize(); ++k)
      for (SparseMatrix::InnerIterator it(A, k); it; ++it)
        if (!std::isfinite(it.value()))
          throw Error(detail::concat("ConicProblem.A(", it.row(), ", ", it.col(),
                                     ") = ", it.value(), ": all entries must be finite"));
    for (int k = 0; k < P.outerSize(); ++k)
      for (SparseMatrix::InnerIterator it(P, k); it; ++it) {
        if (!std::isfinite(it.value()))
          throw Error(detail::concat("ConicProblem.P(", it.row(), ", ", it.col(),
                                     ") = ", it.value(), ": all entries must be finite"));
        if (it.row() > it.col() && it.value() != 0)
          throw Error(detail::concat("ConicProblem.P(", it.row(), ", ", it.col(), ") = ",
                                     it.value(),
                                     " lies below the diagonal: P holds the upper triangle only"));
      }
  }
};

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_CONIC_PROBLEM_HPP
// ---- end coneflow/conic/problem.hpp ----

namespace coneflow {

/// Limits of the CBF reader, which guard against files whose declared sizes would exhaust memory.
struct CbfReadOptions {
  /// Largest accepted value of any declared count (variables, rows, entries, PSD svec sizes) and
  /// of the total number of our variables and rows. Must lie in [1, 1e9]. A fuzzer should set a
  /// small value (e.g. 1e6): 1e8 variables take several GB once assembled.
  long long max_size = 100000000;
};

/// A CBF problem as read: our minimisation problem plus what is needed to report results in the
/// file's own terms.
struct CbfModel {
  ConicProblem problem;  ///< minimises the file's objective, or its negative if `maximize`
  bool maximize = false; ///< the file says OBJSENSE MAX: problem.q and the constant are negated
  Index scalar_variables = 0;              ///< CBF's scalar x: our variables [0, scalar_variables)
  std::vector<Index> psd_variable_orders;  ///< order of each PSD variable X_j
  std::vector<Index> psd_variable_offsets; ///< first of our variables holding svec(X_j)
  std::vector<Index> constraint_rows;      ///< our row of each CBF CON row, -1 for free (F) rows
  std::vector<Index> psd_constraint_rows;  ///< our first row of each PSDCON block

  /// The objective in the file's sense, given the objective of `problem` (e.g. Info::primal_objective).
  double file_objective(double minimised_objective) const {
    return maximize ? -minimised_objective : minimised_objective;
  }
};

namespace detail {

/// Line-oriented tokenizer of a CBF stream: skips blank lines and `#` comments, keeps the line
/// number, and builds the error messages.
class CbfLines {
 public:
  CbfLines(std::istream& in, std::string source) : in_(in), source_(std::move(source)) {}

  /// Advances to the next line holding tokens; false at the end of the input.
  bool next() {
    while (std::getline(in_, text_)) {
      ++line_;
      const std::size_t hash = text_.find('#');
      if (hash != std::string::npos) text_.resize(hash);
      tokens_.clear();
      std::size_t i = 0;
      const std::size_t size = text_.size();
      while (i < size) {
        while (i < size && is_space(text_[i])) ++i;
        if (i == size) break;
        const std::size_t start = i;
        while (i < size && !is_space(text_[i])) ++i;
        tokens_.push_back({start, i - start});
      }
      if (!tokens_.empty()) return true;
    }
    ++line_;  // the end of the input is reported on the line after the last one
    at_end_ = true;
    tokens_.clear();
    return false;
  }

  std::size_t size() const { return tokens_.size(); }
  std::string token(std::size_t i) const { return text_.substr(tokens_[i].first, tokens_[i].second); }
  const char* begin(std::size_t i) const { return text_.data() + tokens_[i].first; }
  const char* end(std::size_t i) const { return begin(i) + tokens_[i].second; }
  long long line() const { return line_; }
  bool at_end() const { return at_end_; }
  /// The whole current line, shortened for messages.
  std::string quoted() const {
    std::string s;
    for (std::size_t i = 0; i < tokens_.size(); ++i) s += (i ? " " : "") + token(i);
    if (s.size() > 60) s = s.substr(0, 57) + "...";
    return "'" + s + "'";
  }

  template <class... Parts>
  [[noreturn]] void fail(Parts&&... parts) const {
    throw Error(concat(source_, ": line ", line_, ": ", std::forward<Parts>(parts)...));
  }

 private:
  static bool is_space(char c) {
    return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f';
  }

  std::istream& in_;
  std::string source_;
  std::string text_;
  std::vector<std::pair<std::size_t, std::size_t>> tokens_;
  long long line_ = 0;
  bool at_end_ = false;
};

/// The CBF section keywords coneflow understands.
enum class CbfSection {
  Ver, ObjSense, PsdVar, Var, Int, PsdCon, Con,
  ObjFCoord, ObjACoord, ObjBCoord, FCoord, ACoord, BCoord, HCoord, DCoord, Count
};

inline const char* cbf_section_name(CbfSection s) {
  static const char* const names[] = {"VER",       "OBJSENSE",  "PSDVAR",    "VAR",    "INT",
                                      "PSDCON",    "CON",       "OBJFCOORD", "OBJACOORD",
                                      "OBJBCOORD", "FCOORD",    "ACOORD",    "BCOORD", "HCOORD",
                                      "DCOORD"};
  return names[static_cast<int>(s)];
}

inline bool cbf_is_structure(CbfSection s) { return s <= CbfSection::Con; }

inline const char* cbf_known_keywords() {
  return "VER, OBJSENSE, PSDVAR, VAR, INT, PSDCON, CON, OBJFCOORD, OBJACOORD, OBJBCOORD, FCOORD, "
         "ACOORD, BCOORD, HCOORD, DCOORD";
}

/// One cone line of a VAR or CON section.
struct CbfChunk {
  ConeKind kind = ConeKind::Zero;
  bool free = false;      ///< F: no constraint
  bool negative = false;  ///< L-: the expression is <= 0
  Index dim = 0;
};

/// Parses a CBF stream; see the file comment for the mapping.
class CbfParser {
 public:
  CbfParser(std::istream& in, const std::string& source, const CbfReadOptions& options)
      : lines_(in, source), max_size_(options.max_size) {
    if (!(options.max_size >= 1 && options.max_size <= 1000000000))
      throw_invalid("CbfReadOptions.max_size", options.max_size, "in [1, 1e9]");
    for (auto& l : seen_) l = 0;
  }

  CbfModel parse() {
    bool first = true;
    while (lines_.next()) {
      const std::string word = lines_.token(0);
      const int section = keyword(word);
      if (section < 0) {
        if (is_unsupported_keyword(word))
          lines_.fail("section ", word, " is not supported by coneflow (supported: ",
                      cbf_known_keywords(), ")");
        lines_.fail("expected a section keyword (", cbf_known_keywords(), "), got ",
                    lines_.quoted());
      }
      const auto s = static_cast<CbfSection>(section);
      if (lines_.size() != 1)
        lines_.fail("the keyword ", word, " must stand alone on its line, got ", lines_.quoted());
      if (first && s != CbfSection::Ver)
        lines_.fail("a CBF file must start with VER, got ", word);
      first = false;
      if (seen_[section] != 0)
        lines_.fail("duplicate section ", word, " (first given at line ", seen_[section], ")");
      seen_[section] = lines_.line();
      if (cbf_is_structure(s)) {
        if (data_started_ != 0)
          lines_.fail("section ", word, " declares structure and must come before the data "
                      "sections (the first data section starts at line ", data_started_, ")");
      } else if (data_started_ == 0) {
        data_started_ = lines_.line();
        finish_structure();
      }
      section_ = s;
      switch (s) {
        case CbfSection::Ver: read_version(); break;
        case CbfSection::ObjSense: read_objsense(); break;
        case CbfSection::PsdVar: read_psd_orders(psd_var_orders_, "PSDVAR"); break;
        case CbfSection::Var: read_chunks(var_chunks_, scalar_vars_, "VAR"); break;
        case CbfSection::Int: read_int(); break;
        case CbfSection::PsdCon: read_psd_orders(psd_con_orders_, "PSDCON"); break;
        case CbfSection::Con: read_chunks(con_chunks_, cbf_rows_, "CON"); break;
        case CbfSection::ObjFCoord: read_objfcoord(); break;
        case CbfSection::ObjACoord: read_objacoord(); break;
        case CbfSection::ObjBCoord: read_objbcoord(); break;
        case CbfSection::FCoord: read_fcoord(); break;
        case CbfSection::ACoord: read_acoord(); break;
        case CbfSection::BCoord: read_bcoord(); break;
        case CbfSection::HCoord: read_hcoord(); break;
        case CbfSection::DCoord: read_dcoord(); break;
        case CbfSection::Count: break;
      }
    }
    if (first) lines_.fail("unexpected end of file: a CBF file must start with VER");
    if (data_started_ == 0) finish_structure();
    return assemble();
  }

 private:
  // ---- tokens ------------------------------------------------------------------------------

  static int keyword(const std::string& word) {
    for (int i = 0; i < static_cast<int>(CbfSection::Count); ++i)
      if (word == cbf_section_name(static_cast<CbfSection>(i))) return i;
    return -1;
  }

  static bool is_unsupported_keyword(const std::string& word) {
    return word == "POWCONES" || word == "POW*CONES" || word == "CHANGE" || word == "OBJ" ||
           word == "POWCONE" || word == "POW*CONE";
  }

  /// Next line of the current section, which must hold `fields` tokens described by `what`.
  void expect_line(std::size_t fields, const char* what) {
    if (!lines_.next())
      lines_.fail("unexpected end of file in section ", cbf_section_name(section_), ": expected ",
                  what);
    if (lines_.size() != fields) {
      const std::string first = lines_.token(0);
      if (keyword(first) >= 0 || is_unsupported_keyword(first))
        lines_.fail("section ", cbf_section_name(section_), " ended early at keyword ", first,
                    ": expected ", what);
      lines_.fail(cbf_section_name(section_), ": expected ", what, " (", fields,
                  fields == 1 ? " field" : " fields", "), got ", lines_.quoted());
    }
  }

  long long integer(std::size_t i, const char* field) const {
    const char* b = lines_.begin(i);
    const char* e = lines_.end(i);
    if (b != e && *b == '+' && e - b > 1 && b[1] != '-') ++b;
    long long value = 0;
    const auto r = std::from_chars(b, e, value);
    if (r.ec != std::errc() || r.ptr != e)
      lines_.fail(cbf_section_name(section_), ": ", field, " '", lines_.token(i),
                  "' is not an integer");
    return value;
  }

  /// A count in [0, max_size].
  long long count(std::size_t i, const char* field) const {
    const long long v = integer(i, field);
    if (v < 0)
      lines_.fail(cbf_section_name(section_), ": ", field, " = ", v, " must be >= 0");
    if (v > max_size_)
      lines_.fail(cbf_section_name(section_), ": ", field, " = ", v, " exceeds the limit ",
                  max_size_, " (CbfReadOptions::max_size)");
    return v;
  }

  /// An index in [0, bound).
  Index index(std::size_t i, const char* field, long long bound, const char* bound_name) const {
    const long long v = integer(i, field);
    if (v < 0 || v >= bound)
      lines_.fail(cbf_section_name(section_), ": ", field, " = ", v, " is out of range: ",
                  bound == 0 ? std::string("there are no ") + bound_name
                             : concat("it must lie in [0, ", bound - 1, "] (", bound, " ",
                                      bound_name, ")"));
    return static_cast<Index>(v);
  }

  template <class Real>
  Real real(std::size_t i, const char* field) const {
    const char* b = lines_.begin(i);
    const char* e = lines_.end(i);
    if (b != e && *b == '+' && e - b > 1 && b[1] != '-') ++b;
    Real value = 0;
    const auto r = std::from_chars(b, e, value, std::chars_format::general);
    if (r.ec == std::errc::result_out_of_range)
      lines_.fail(cbf_section_name(section_), ": ", field, " '", lines_.token(i),
                  "' is out of the range of double");
    if (r.ec != std::errc() || r.ptr != e)
      lines_.fail(cbf_section_name(section_), ": ", field, " '", lines_.token(i),
                  "' is not a number");
    if (!std::isfinite(value))
      lines_.fail(cbf_section_name(section_), ": ", field, " '", lines_.token(i),
                  "' must be finite");
    return value;
  }

  /// The coefficient of svec entry (k, l) for a symmetric-matrix coordinate v: v on the diagonal,
  /// sqrt(2) v off it (both triangles count in <F, X>). Read and scaled in long double so that
  /// the writer's v = a / sqrt(2) comes back as a to the last bit.
  double svec_coefficient(std::size_t token, Index k, Index l, const char* field) const {
    if (k == l) return real<double>(token, field);
    const long double v = real<long double>(token, field);
    const double scaled = static_cast<double>(v * std::sqrt(2.0L));
    if (!std::isfinite(scaled))
      lines_.fail(cbf_section_name(section_), ": ", field, " '", lines_.token(token),
                  "' times sqrt(2) overflows");
    return scaled;
  }

  /// Matrix coordinate (k, l) of an order-n symmetric matrix, lower triangle (k >= l).
  void matrix_coordinate(std::size_t tk, std::size_t tl, Index n, Index& k, Index& l) const {
    k = index(tk, "row", n, "rows in the matrix");
    l = index(tl, "column", n, "columns in the matrix");
    if (k < l)
      lines_.fail(cbf_section_name(section_), ": coordinate (", k, ", ", l,
                  ") lies above the diagonal: symmetric matrices are given by their lower "
                  "triangle (row >= column)");
  }

  /// Declared entry count of a coordinate section, read from its first line.
  long long entry_count() {
    expect_line(1, "the number of entries");
    return count(0, "number of entries");
  }

  // ---- structure ---------------------------------------------------------------------------

  void read_version() {
    expect_line(1, "the format version");
    const long long v = integer(0, "version");
    if (v < 1 || v > 4)
      lines_.fail("VER: version ", v, " is not supported (versions 1 to 4 are read, with "
                  "version 3 semantics)");
  }

  void read_objsense() {
    expect_line(1, "MIN or MAX");
    const std::string s = lines_.token(0);
    if (s == "MIN") maximize_ = false;
    else if (s == "MAX") maximize_ = true;
    else lines_.fail("OBJSENSE: expected MIN or MAX, got '", s, "'");
  }

  void read_psd_orders(std::vector<Index>& orders, const char* name) {
    expect_line(1, concat("the number of ", name, " matrices").c_str());
    const long long n = count(0, "number of matrices");
    for (long long i = 0; i < n; ++i) {
      expect_line(1, "the order of a PSD matrix");
      const long long order = integer(0, "matrix order");
      if (order < 1) lines_.fail(name, ": matrix order ", order, " must be >= 1");
      if (order > max_size_ || order * (order + 1) / 2 > max_size_)
        lines_.fail(name, ": matrix order ", order, " takes ", order, "(", order,
                    "+1)/2 svec entries, more than the limit ", max_size_,
                    " (CbfReadOptions::max_size)");
      orders.push_back(static_cast<Index>(order));
    }
  }

  void read_chunks(std::vector<CbfChunk>& chunks, long long& total, const char* name) {
    expect_line(2, name == std::string("VAR") ? "the number of variables and of cone lines"
                                             : "the number of constraint rows and of cone lines");
    total = count(0, "number of scalars");
    const long long k = count(1, "number of cone lines");
    if (k > total)
      lines_.fail(name, ": ", k, " cone lines cannot split ", total,
                  " scalars (every cone takes at least one)");
    long long sum = 0;
    for (long long i = 0; i < k; ++i) {
      expect_line(2, "a cone name and its dimension");
      CbfChunk chunk;
      const std::string cone = lines_.token(0);
      if (cone == "F") chunk.free = true;
      else if (cone == "L+") chunk.kind = ConeKind::Nonnegative;
      else if (cone == "L-") chunk.kind = ConeKind::Nonnegative, chunk.negative = true;
      else if (cone == "L=") chunk.kind = ConeKind::Zero;
      else if (cone == "Q") chunk.kind = ConeKind::SecondOrder;
      else if (cone == "QR") chunk.kind = ConeKind::RotatedSecondOrder;
      else if (cone == "EXP" || cone == "EXP*" || cone == "SVECPSD" ||
               cone.find("POW") != std::string::npos)
        lines_.fail(name, ": cone ", cone, " is not supported (supported: F, L+, L-, L=, Q, QR)");
      else
        lines_.fail(name, ": unknown cone '", cone, "' (expected F, L+, L-, L=, Q or QR)");
      const long long dim = integer(1, "cone dimension");
      const long long min_dim = chunk.kind == ConeKind::RotatedSecondOrder ? 2 : 1;
      if (dim < min_dim)
        lines_.fail(name, ": cone ", cone, " of dimension ", dim, ": it must be >= ", min_dim);
      if (dim > total - sum)
        lines_.fail(name, ": cone ", cone, " of dimension ", dim, " makes the cones take ",
                    sum + dim, " scalars, more than the ", total, " declared");
      sum += dim;
      chunk.dim = static_cast<Index>(dim);
      chunks.push_back(chunk);
    }
    if (sum != total)
      lines_.fail(name, ": the cones take ", sum, " scalars but ", total, " were declared");
  }

  void read_int() {
    expect_line(1, "the number of integer variables");
    const long long n = count(0, "number of integer variables");
    if (n > 0)
      lines_.fail("integer variables are not supported (INT declares ", n, ")");
  }

  /// Sizes are fixed once the first data section starts: lay out our variables.
  void finish_structure() {
    long long total = scalar_vars_;
    for (Index order : psd_var_orders_) {
      psd_var_offsets_.push_back(static_cast<Index>(total));
      total += static_cast<long long>(order) * (order + 1) / 2;
      if (total > max_size_)
        lines_.fail("the problem has more than ", max_size_,
                    " variables in all (CbfReadOptions::max_size)");
    }
    long long con_svec = 0;
    for (Index order : psd_con_orders_) {
      psd_con_offsets_.push_back(static_cast<Index>(con_svec));
      con_svec += static_cast<long long>(order) * (order + 1) / 2;
      if (con_svec > max_size_)
        lines_.fail("the PSDCON blocks take more than ", max_size_,
                    " rows in all (CbfReadOptions::max_size)");
    }
    variables_ = static_cast<Index>(total);
    q_.assign(static_cast<std::size_t>(variables_), 0.0);
    b_con_.assign(static_cast<std::size_t>(cbf_rows_), 0.0);
    d_.assign(static_cast<std::size_t>(con_svec), 0.0);
  }

  /// Duplicate coordinates are summed; a sum that overflows is bad data.
  void add(double& target, double value) const {
    target += value;
    if (!std::isfinite(target))
      lines_.fail(cbf_section_name(section_), ": the entries given for this coordinate add up "
                  "to a value that is not finite");
  }

  // ---- data --------------------------------------------------------------------------------

  void read_objfcoord() {
    const long long n = entry_count();
    for (long long e = 0; e < n; ++e) {
      expect_line(4, "an entry 'matrix row column value'");
      const Index j = index(0, "PSD variable", static_cast<long long>(psd_var_orders_.size()),
                            "PSD variables");
      Index k, l;
      matrix_coordinate(1, 2, psd_var_orders_[j], k, l);
      add(q_[psd_var_offsets_[j] + svec_index(psd_var_orders_[j], k, l)],
          svec_coefficient(3, k, l, "value"));
    }
  }

  void read_objacoord() {
    const long long n = entry_count();
    for (long long e = 0; e < n; ++e) {
      expect_line(2, "an entry 'variable value'");
      const Index j = index(0, "variable", scalar_vars_, "scalar variables");
      add(q_[j], real<double>(1, "value"));
    }
  }

  void read_objbcoord() {
    expect_line(1, "the objective constant");
    constant_ = real<double>(0, "objective constant");
  }

  void read_fcoord() {
    const long long n = entry_count();
    for (long long e = 0; e < n; ++e) {
      expect_line(5, "an entry 'constraint matrix row column value'");
      const Index i = index(0, "constraint", cbf_rows_, "CON rows");
      const Index j = index(1, "PSD variable", static_cast<long long>(psd_var_orders_.size()),
                            "PSD variables");
      Index k, l;
      matrix_coordinate(2, 3, psd_var_orders_[j], k, l);
      a_con_.emplace_back(i, psd_var_offsets_[j] + svec_index(psd_var_orders_[j], k, l),
                          svec_coefficient(4, k, l, "value"));
    }
  }

  void read_acoord() {
    const long long n = entry_count();
    for (long long e = 0; e < n; ++e) {
      expect_line(3, "an entry 'constraint variable value'");
      const Index i = index(0, "constraint", cbf_rows_, "CON rows");
      const Index j = index(1, "variable", scalar_vars_, "scalar variables");
      a_con_.emplace_back(i, j, real<double>(2, "value"));
    }
  }

  void read_bcoord() {
    const long long n = entry_count();
    for (long long e = 0; e < n; ++e) {
      expect_line(2, "an entry 'constraint value'");
      const Index i = index(0, "constraint", cbf_rows_, "CON rows");
      add(b_con_[i], real<double>(1, "value"));
    }
  }

  void read_hcoord() {
    const long long n = entry_count();
    for (long long e = 0; e < n; ++e) {
      expect_line(5, "an entry 'psdconstraint variable row column value'");
      const Index i = index(0, "PSD constraint", static_cast<long long>(psd_con_orders_.size()),
                            "PSD constraints");
      const Index j = index(1, "variable", scalar_vars_, "scalar variables");
      Index k, l;
      matrix_coordinate(2, 3, psd_con_orders_[i], k, l);
      h_.emplace_back(psd_con_offsets_[i] + svec_index(psd_con_orders_[i], k, l), j,
                      svec_coefficient(4, k, l, "value"));
    }
  }

  void read_dcoord() {
    const long long n = entry_count();
    for (long long e = 0; e < n; ++e) {
      expect_line(4, "an entry 'psdconstraint row column value'");
      const Index i = index(0, "PSD constraint", static_cast<long long>(psd_con_orders_.size()),
                            "PSD constraints");
      Index k, l;
      matrix_coordinate(1, 2, psd_con_orders_[i], k, l);
      add(d_[psd_con_offsets_[i] + svec_index(psd_con_orders_[i], k, l)],
          svec_coefficient(3, k, l, "value"));
    }
  }

  // ---- assembly ----------------------------------------------------------------------------

  CbfModel assemble() {
    CbfModel model;
    ConicProblem& p = model.problem;
    model.maximize = maximize_;
    model.scalar_variables = static_cast<Index>(scalar_vars_);
    model.psd_variable_orders = psd_var_orders_;
    model.psd_variable_offsets = psd_var_offsets_;

    // Row layout, counted in long long: the total is checked before anything is sized by it.
    long long rows = 0;
    std::vector<Index> con_row(static_cast<std::size_t>(cbf_rows_), -1);
    std::vector<double> con_sign(static_cast<std::size_t>(cbf_rows_), 0.0);
    {
      Index r = 0;
      for (const CbfChunk& c : con_chunks_) {
        for (Index t = 0; t < c.dim; ++t, ++r) {
          if (c.free) continue;
          con_row[r] = static_cast<Index>(rows++);
          con_sign[r] = c.negative ? -1.0 : 1.0;
        }
        if (!c.free) p.cones.push_back({c.kind, c.dim});
      }
    }
    long long var_rows = 0;
    for (const CbfChunk& c : var_chunks_)
      if (!c.free) var_rows += c.dim;
    const long long var_start = rows;
    rows += var_rows;
    const long long psd_con_start = rows;
    rows += static_cast<long long>(d_.size());
    const long long psd_var_start = rows;
    rows += variables_ - scalar_vars_;
    if (rows > max_size_)
      lines_.fail("the problem has ", rows, " rows in all, more than the limit ", max_size_,
                  " (CbfReadOptions::max_size)");

    // Our triplets replace the CBF ones in place: the CON entries are most of a large file.
    std::vector<Triplet> a = std::move(a_con_);
    std::size_t kept = 0;
    for (std::size_t e = 0; e < a.size(); ++e) {
      const Triplet& t = a[e];
      if (con_row[t.row()] >= 0)
        a[kept++] = Triplet(con_row[t.row()], t.col(), -con_sign[t.row()] * t.value());
    }
    a.resize(kept);
    a.reserve(kept + h_.size() + static_cast<std::size_t>(rows - var_start));
    Index r = static_cast<Index>(var_start);
    Index j = 0;
    for (const CbfChunk& c : var_chunks_) {
      if (!c.free) {
        for (Index t = 0; t < c.dim; ++t) a.emplace_back(r++, j + t, c.negative ? 1.0 : -1.0);
        p.cones.push_back({c.kind, c.dim});
      }
      j += c.dim;
    }
    for (const Triplet& t : h_)
      a.emplace_back(static_cast<Index>(psd_con_start) + t.row(), t.col(), -t.value());
    for (Index order : psd_con_orders_) p.cones.push_back(psd_cone(order));
    r = static_cast<Index>(psd_var_start);
    for (std::size_t k = 0; k < psd_var_orders_.size(); ++k) {
      const Index size = psd_var_orders_[k] * (psd_var_orders_[k] + 1) / 2;
      for (Index t = 0; t < size; ++t) a.emplace_back(r++, psd_var_offsets_[k] + t, -1.0);
      p.cones.push_back(psd_cone(psd_var_orders_[k]));
    }

    const Index m = static_cast<Index>(rows);
    p.A.resize(m, variables_);
    p.A.setFromTriplets(a.begin(), a.end());
    p.b = Vector::Zero(m);
    for (std::size_t i = 0; i < con_row.size(); ++i)
      if (con_row[i] >= 0) p.b[con_row[i]] = con_sign[i] * b_con_[i];
    for (std::size_t i = 0; i < d_.size(); ++i)
      p.b[static_cast<Index>(psd_con_start + static_cast<long long>(i))] = d_[i];
    p.q = Vector::Zero(variables_);
    for (Index i = 0; i < variables_; ++i) p.q[i] = maximize_ ? -q_[i] : q_[i];
    p.objective_constant = maximize_ ? -constant_ : constant_;
    p.P.resize(variables_, variables_);

    // Duplicate coordinates are summed, which may overflow to infinity: report it as bad data.
    try {
      p.validate();
    } catch (const Error& e) {
      lines_.fail("the data does not form a valid problem: ", e.what());
    }
    model.constraint_rows = std::move(con_row);
    for (std::size_t k = 0; k < psd_con_offsets_.size(); ++k)
      model.psd_constraint_rows.push_back(static_cast<Index>(psd_con_start) + psd_con_offsets_[k]);
    return model;
  }

  CbfLines lines_;
  long long max_size_;
  CbfSection section_ = CbfSection::Ver;
  long long seen_[static_cast<int>(CbfSection::Count)];
  long long data_started_ = 0;

  bool maximize_ = false;
  long long scalar_vars_ = 0;
  long long cbf_rows_ = 0;
  std::vector<CbfChunk> var_chunks_, con_chunks_;
  std::vector<Index> psd_var_orders_, psd_con_orders_;
  std::vector<Index> psd_var_offsets_, psd_con_offsets_;
  Index variables_ = 0;

  std::vector<double> q_, b_con_, d_;
  double constant_ = 0;
  std::vector<Triplet> a_con_;  ///< (CBF CON row, our variable, CBF coefficient)
  std::vector<Triplet> h_;      ///< (svec row within the PSDCON rows, scalar variable, svec(H))
};

}  // namespace detail

/// Parses a CBF problem from a stream, keeping the objective sense and the row maps.
/// @param in           the CBF text
/// @param source_name  the name used in error messages (e.g. the file path)
/// @param options      limits of the reader (CbfReadOptions::max_size)
/// @throws Error "<source_name>: line N: ..." on any malformed input
inline CbfModel parse_cbf_model(std::istream& in, const std::string& source_name,
                                const CbfReadOptions& options = {}) {
  return detail::CbfParser(in, source_name, options).parse();
}

/// Reads a CBF file, keeping the objective sense and the row maps.
/// @throws Error if the file cannot be opened or is malformed (message names path and line)
inline CbfModel read_cbf_model(const std::string& path, const CbfReadOptions& options = {}) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(detail::concat("cannot open CBF file '", path, "' for reading"));
  return parse_cbf_model(in, path, options);
}

/// Parses a CBF problem from a stream into our minimisation form (an OBJSENSE MAX objective is
/// negated: use parse_cbf_model to know). @throws Error "<source_name>: line N: ..."
inline ConicProblem parse_cbf(std::istream& in, const std::string& source_name,
                              const CbfReadOptions& options = {}) {
  return parse_cbf_model(in, source_name, options).problem;
}

/// Reads a CBF file into our minimisation form (an OBJSENSE MAX objective is negated: use
/// read_cbf_model to know). @throws Error naming the path and line
inline ConicProblem read_cbf(const std::string& path, const CbfReadOptions& options = {}) {
  return read_cbf_model(path, options).problem;
}

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_CONIC_CBF_READER_HPP
// ---- end coneflow/conic/cbf_reader.hpp ----
// ---- begin coneflow/conic/cbf_writer.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_CONIC_CBF_WRITER_HPP
#define CONEFLOW_SINGLE_CONEFLOW_CONIC_CBF_WRITER_HPP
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
#endif  // CONEFLOW_SINGLE_CONEFLOW_CONIC_CBF_WRITER_HPP
// ---- end coneflow/conic/cbf_writer.hpp ----
#endif  // CONEFLOW_SINGLE_CONEFLOW_CONIC_CBF_HPP
// ---- end coneflow/conic/cbf.hpp ----
// ---- begin coneflow/conic/centrality_correction.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_CONIC_CENTRALITY_CORRECTION_HPP
#define CONEFLOW_SINGLE_CONEFLOW_CONIC_CENTRALITY_CORRECTION_HPP
/// @file
/// Gondzio's centrality correction on a product of symmetric cones: the complementarity target
/// that moves the eigenvalues of a trial point's Jordan product back into a band around mu.

#include <algorithm>
#include <cmath>
#include <type_traits>

// ---- begin coneflow/conic/cone_product.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_CONIC_CONE_PRODUCT_HPP
#define CONEFLOW_SINGLE_CONEFLOW_CONIC_CONE_PRODUCT_HPP
/// @file
/// The product cone K = K_1 x ... x K_p over all rows, as the interior-point method sees it.

#include <algorithm>
#include <atomic>
#include <limits>
#include <vector>

// ---- begin coneflow/conic/nonnegative_cone.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_CONIC_NONNEGATIVE_CONE_HPP
#define CONEFLOW_SINGLE_CONEFLOW_CONIC_NONNEGATIVE_CONE_HPP
/// @file
/// The nonnegative orthant R_+^d with its Nesterov-Todd scaling (diagonal).

#include <algorithm>
#include <cmath>
#include <limits>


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
#endif  // CONEFLOW_SINGLE_CONEFLOW_CONIC_NONNEGATIVE_CONE_HPP
// ---- end coneflow/conic/nonnegative_cone.hpp ----
// ---- begin coneflow/conic/psd_cone.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_CONIC_PSD_CONE_HPP
#define CONEFLOW_SINGLE_CONEFLOW_CONIC_PSD_CONE_HPP
/// @file
/// The cone of positive semidefinite n x n matrices in svec form, with its Nesterov-Todd scaling.

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>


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
#endif  // CONEFLOW_SINGLE_CONEFLOW_CONIC_PSD_CONE_HPP
// ---- end coneflow/conic/psd_cone.hpp ----
// ---- begin coneflow/conic/second_order_cone.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_CONIC_SECOND_ORDER_CONE_HPP
#define CONEFLOW_SINGLE_CONEFLOW_CONIC_SECOND_ORDER_CONE_HPP
/// @file
/// The second-order cone {(t, u) : t >= ||u||} with its Nesterov-Todd scaling.

#include <algorithm>
#include <cmath>
#include <limits>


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
#endif  // CONEFLOW_SINGLE_CONEFLOW_CONIC_SECOND_ORDER_CONE_HPP
// ---- end coneflow/conic/second_order_cone.hpp ----

namespace coneflow {
namespace detail {

/// The product of the problem's cones. Zero cones carry no scaling (their s is 0 and their rows
/// enter the KKT matrix as hard equalities); rotated second-order cones must have been mapped to
/// second-order cones beforehand (see interior_point.hpp).
class ConeProduct {
 public:
  ConeProduct() = default;
  explicit ConeProduct(const std::vector<ConeSpec>& cones) {
    Index offset = 0;
    for (const ConeSpec& c : cones) {
      switch (c.kind) {
        case ConeKind::Zero: zero_.push_back({offset, c.dim}); break;
        case ConeKind::Nonnegative: nonneg_.emplace_back(offset, c.dim); break;
        case ConeKind::SecondOrder: soc_.emplace_back(offset, c.dim); break;
        case ConeKind::PositiveSemidefinite: psd_.emplace_back(offset, c.dim); break;
        case ConeKind::RotatedSecondOrder:
          throw Error("internal: rotated cones must be mapped to second-order cones first");
      }
      offset += c.rows();
    }
    rows_ = offset;
    is_zero_row_.assign(static_cast<std::size_t>(rows_), 0);
    for (const auto& z : zero_)
      for (Index i = 0; i < z.dim; ++i) is_zero_row_[static_cast<std::size_t>(z.offset + i)] = 1;
  }

  struct ZeroBlock {
    Index offset, dim;
  };

  Index rows() const { return rows_; }
  bool is_zero_row(Index i) const { return is_zero_row_[static_cast<std::size_t>(i)] != 0; }
  const std::vector<ZeroBlock>& zero_blocks() const { return zero_; }

  /// Calls f(cone) for every cone that has a scaling (nonnegative, second-order, PSD).
  template <class F>
  void for_each(F&& f) {
    for (auto& c : nonneg_) f(c);
    for (auto& c : soc_) f(c);
    for (auto& c : psd_) f(c);
  }
  template <class F>
  void for_each(F&& f) const {
    for (const auto& c : nonneg_) f(c);
    for (const auto& c : soc_) f(c);
    for (const auto& c : psd_) f(c);
  }

  /// From this many cones of one kind on, the per-cone operations below (scalings, products,
  /// step lengths) run over the OpenMP threads; fewer run serially, where a parallel region's
  /// start-up would cost as much as the work. Each cone writes only its own rows and state, so
  /// the results do not depend on the thread count (tests/conic/cone_product.test.cpp).
  static constexpr Index kParallelCones = 1024;

  /// for_each with the cones of each kind split over the threads (f must be safe to call on
  /// different cones at once).
  template <class F>
  void parallel_for_each(F&& f) {
    parallel_over(nonneg_, f);
    parallel_over(soc_, f);
    parallel_over(psd_, f);
  }
  template <class F>
  void parallel_for_each(F&& f) const {
    parallel_over(nonneg_, f);
    parallel_over(soc_, f);
    parallel_over(psd_, f);
  }

  /// Names one scaled cone: its kind (Nonnegative, SecondOrder or PositiveSemidefinite) and its
  /// position among the cones of that kind. Lets a caller (CondensedKkt) reach the cones of one
  /// block from parallel code without visiting all of them.
  struct ConeRef {
    ConeKind kind = ConeKind::Nonnegative;
    Index index = 0;
    Index offset = 0;  ///< first row of the cone
    Index rows = 0;    ///< rows of the cone
  };

  /// The scaled cones in for_each order.
  std::vector<ConeRef> cone_refs() const {
    std::vector<ConeRef> refs;
    for (std::size_t i = 0; i < nonneg_.size(); ++i)
      refs.push_back({ConeKind::Nonnegative, static_cast<Index>(i), nonneg_[i].offset, nonneg_[i].dim});
    for (std::size_t i = 0; i < soc_.size(); ++i)
      refs.push_back({ConeKind::SecondOrder, static_cast<Index>(i), soc_[i].offset, soc_[i].dim});
    for (std::size_t i = 0; i < psd_.size(); ++i)
      refs.push_back({ConeKind::PositiveSemidefinite, static_cast<Index>(i), psd_[i].offset, psd_[i].rows});
    return refs;
  }

  /// Calls f(cone) for the one cone `ref` names (thread-safe for const f).
  template <class F>
  void visit(const ConeRef& ref, F&& f) const {
    switch (ref.kind) {
      case ConeKind::Nonnegative: f(nonneg_[static_cast<std::size_t>(ref.index)]); break;
      case ConeKind::SecondOrder: f(soc_[static_cast<std::size_t>(ref.index)]); break;
      default: f(psd_[static_cast<std::size_t>(ref.index)]); break;
    }
  }

  /// Degree nu of the cone (zero cones contribute nothing): mu = s'z / nu.
  double degree() const {
    double d = 0;
    for_each([&](const auto& c) { d += c.degree(); });
    return d;
  }


  /// Writes the identity element e (zero on zero-cone rows).
  void identity(Vector& e) const {
    e.setZero(rows_);
    for_each([&](const auto& c) { c.identity(e.data() + c.offset); });
  }

  /// Moves x into the interior: x += (1 + max(0, -margin)) e on every cone whose margin is
  /// <= 1e-8 (Clarabel-like shift). Zero-cone rows are set to 0 when `zero_rows_to_zero` (for s),
  /// left alone otherwise (for z, free there).
  void shift_to_interior(Vector& x, bool zero_rows_to_zero) const {
    for_each([&](const auto& c) {
      const double m = c.margin(x.data() + c.offset);
      if (!(m > 1e-8)) c.add_identity(x.data() + c.offset, 1 + std::max(0.0, -m));
    });
    if (zero_rows_to_zero)
      for (const auto& z : zero_) x.segment(z.offset, z.dim).setZero();
  }

  /// Sets every scaling to the identity (H = I), for the starting point's KKT system.
  void set_identity_scaling() {
    for_each([](auto& c) { c.set_identity_scaling(); });
  }

  bool update_scaling(const Vector& s, const Vector& z) {
    // A cone that fails clears the flag; atomic because cones on several threads may.
    std::atomic<bool> ok{true};
    parallel_for_each([&](auto& c) {
      if (!c.update_scaling(s.data() + c.offset, z.data() + c.offset))
        ok.store(false, std::memory_order_relaxed);
    });
    return ok.load();
  }

  void lambda(Vector& out) const {
    prepare_output(out);
    parallel_for_each([&](const auto& c) {
      out.segment(c.offset, rows_of(c)) = c.lambda;
    });
  }

/// Defines `void name(const Vector& x, Vector& y) const`: y = the cones' own map `name` applied
/// to x, cone by cone on each cone's rows (x, y of size rows(); y sized here), the cones in
/// parallel. It writes the five scaling maps below: mul_w (y = W x), mul_wt (W' x), mul_winv
/// (W^-1 x), mul_winvt (W^-T x) for the Nesterov-Todd scaling W of the last update_scaling, and
/// lambda_inv_circ (y solves lambda o y = x, o the cone's Jordan product). A macro because the
/// five differ only in the member they call; undefined again right after them.
#define CONEFLOW_CONE_MAP(name)                                                     \
  void name(const Vector& x, Vector& y) const {                                     \
    prepare_output(y);                                                              \
    parallel_for_each([&](const auto& c) { c.name(x.data() + c.offset, y.data() + c.offset); }); \
  }
  CONEFLOW_CONE_MAP(mul_w)
  CONEFLOW_CONE_MAP(mul_wt)
  CONEFLOW_CONE_MAP(mul_winv)
  CONEFLOW_CONE_MAP(mul_winvt)
  CONEFLOW_CONE_MAP(lambda_inv_circ)
#undef CONEFLOW_CONE_MAP

  /// y = H x = W'W x, cone by cone, with W x in `wx`: mul_w then mul_wt, to the last bit, in one
  /// parallel pass (each cone's rows are still in cache for the second product). Zero-cone rows
  /// of y are 0; those of wx are left as they were.
  void mul_h(const Vector& x, Vector& wx, Vector& y) const {
    wx.resize(rows_);
    prepare_output(y);
    parallel_for_each([&](const auto& c) {
      c.mul_w(x.data() + c.offset, wx.data() + c.offset);
      c.mul_wt(wx.data() + c.offset, y.data() + c.offset);
    });
  }

  void circ(const Vector& x, const Vector& y, Vector& out) const {
    prepare_output(out);
    parallel_for_each([&](const auto& c) {
      c.circ(x.data() + c.offset, y.data() + c.offset, out.data() + c.offset);
    });
  }

  /// Largest alpha keeping x + alpha dx in K (zero-cone rows ignored).
  double step_length(const Vector& x, const Vector& dx) const {
    double a = std::numeric_limits<double>::infinity();
    auto over = [&](const auto& cones) {
      const Index count = static_cast<Index>(cones.size());
      double kind_min = std::numeric_limits<double>::infinity();
#pragma omp parallel for schedule(static) reduction(min : kind_min) if (count >= kParallelCones)
      for (Index i = 0; i < count; ++i) {
        const auto& c = cones[static_cast<std::size_t>(i)];
        kind_min = std::min(kind_min, c.step_length(x.data() + c.offset, dx.data() + c.offset));
      }
      a = std::min(a, kind_min);
    };
    over(nonneg_);
    over(soc_);
    over(psd_);
    return a;
  }

  static Index rows_of(const NonnegativeCone& c) { return c.dim; }
  static Index rows_of(const SecondOrderCone& c) { return c.dim; }
  static Index rows_of(const PsdCone& c) { return c.rows; }

 private:
  // Sizes an output of the per-cone maps above and zeroes its zero-cone rows; every cone writes
  // all of its own rows, so a full setZero would be one more serial pass over the vector.
  void prepare_output(Vector& y) const {
    if (y.size() != rows_) y.resize(rows_);
    for (const auto& z : zero_) y.segment(z.offset, z.dim).setZero();
  }

  template <class Cones, class F>
  static void parallel_over(Cones& cones, F& f) {
    const Index count = static_cast<Index>(cones.size());
#pragma omp parallel for schedule(static) if (count >= kParallelCones)
    for (Index i = 0; i < count; ++i) f(cones[static_cast<std::size_t>(i)]);
  }

  Index rows_ = 0;
  std::vector<ZeroBlock> zero_;
  std::vector<NonnegativeCone> nonneg_;
  std::vector<SecondOrderCone> soc_;
  std::vector<PsdCone> psd_;
  std::vector<char> is_zero_row_;
};

}  // namespace detail
}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_CONIC_CONE_PRODUCT_HPP
// ---- end coneflow/conic/cone_product.hpp ----

namespace coneflow {
namespace detail {

/// The correction of one eigenvalue l of a complementarity product into [lo, hi]: lo - l below
/// the band, hi - l above it but not below -hi (a product far above the band is not pulled all
/// the way down: a large product is harmless, a small one blocks the step), 0 inside.
inline double centrality_clip(double l, double lo, double hi) {
  if (l < lo) return lo - l;
  if (l > hi) return std::max(hi - l, -hi);
  return 0.0;
}

/// t = the centrality correction of the cone-wise Jordan product u (size cones.rows()), band
/// [lo, hi]: on a nonnegative cone entry-wise centrality_clip; on a second-order cone u = l1 c1 +
/// l2 c2 in its spectral frame (l = u0 -+ |u1|, c = (1, -+u1/|u1|)/2), t = clip(l1) c1 +
/// clip(l2) c2. Zero-cone rows and positive semidefinite cones get t = 0 (no correction: the PSD
/// case would need an eigendecomposition per cone, and the solver only uses the correction as an
/// optional extra direction, so leaving a cone uncorrected is safe). Returns max |t_i|.
inline double centrality_correction(const ConeProduct& cones, const Vector& u, double lo,
                                    double hi, Vector& t) {
  t.setZero(cones.rows());
  double worst = 0;
  cones.for_each([&](const auto& c) {
    using C = std::decay_t<decltype(c)>;
    const double* uc = u.data() + c.offset;
    double* tc = t.data() + c.offset;
    if constexpr (std::is_same_v<C, NonnegativeCone>) {
      for (Index i = 0; i < c.dim; ++i) {
        tc[i] = centrality_clip(uc[i], lo, hi);
        worst = std::max(worst, std::abs(tc[i]));
      }
    } else if constexpr (std::is_same_v<C, SecondOrderCone>) {
      double n1 = 0;
      for (Index i = 1; i < c.dim; ++i) n1 += uc[i] * uc[i];
      n1 = std::sqrt(n1);
      const double c1 = centrality_clip(uc[0] - n1, lo, hi);
      const double c2 = centrality_clip(uc[0] + n1, lo, hi);
      tc[0] = 0.5 * (c1 + c2);
      worst = std::max(worst, std::abs(tc[0]));
      if (n1 > 0) {
        const double f = 0.5 * (c2 - c1) / n1;
        for (Index i = 1; i < c.dim; ++i) {
          tc[i] = f * uc[i];
          worst = std::max(worst, std::abs(tc[i]));
        }
      }
    }
  });
  return worst;
}

}  // namespace detail
}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_CONIC_CENTRALITY_CORRECTION_HPP
// ---- end coneflow/conic/centrality_correction.hpp ----
// ---- begin coneflow/conic/equilibration.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_CONIC_EQUILIBRATION_HPP
#define CONEFLOW_SINGLE_CONEFLOW_CONIC_EQUILIBRATION_HPP
/// @file
/// Ruiz equilibration of a conic problem's data, keeping every cone invariant.

#include <algorithm>
#include <cmath>
#include <vector>

// ---- begin coneflow/conic/settings.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_CONIC_SETTINGS_HPP
#define CONEFLOW_SINGLE_CONEFLOW_CONIC_SETTINGS_HPP
/// @file
/// Interior-point settings: each default stands next to its field.

#include <cmath>
#include <limits>


namespace coneflow {

/// Which Newton-system solver the interior-point method uses.
enum class KktMethod {
  Automatic,  ///< Condensed when the problem carries a BlockStructure, Generic otherwise
  Generic,    ///< quasi-definite LDL' of the full sparse KKT matrix: any problem
  Condensed   ///< per-block condensation onto an SPD Schur complement factored by a LinearBackend
};

/// How the condensed path's backend runs its triangular solves (backends with a parallel solve,
/// e.g. backend::Supernodal::set_parallel_solve; others always solve serially).
enum class TriangularSolve {
  Automatic,  ///< time 3 serial and 3 parallel solves of the first factor, keep the faster
  Serial,     ///< always serial
  Parallel    ///< always the subtree-parallel solve (serial on one thread)
};

/// Settings of the interior-point method. Tolerances are relative to the problem's data norms
/// after equilibration, as in Clarabel.
struct Settings {
  int max_iterations = 200;                                      ///< iteration cap
  double time_limit_s = std::numeric_limits<double>::infinity();  ///< wall-clock cap, seconds
  bool verbose = false;                                          ///< print one line per iteration

  double tol_gap_abs = 1e-8;      ///< absolute duality gap |x's + ...| for Solved
  double tol_gap_rel = 1e-8;      ///< duality gap relative to the objective's magnitude
  double tol_feas = 1e-8;         ///< relative primal and dual residuals for Solved
  double tol_infeas_abs = 1e-8;   ///< absolute threshold of infeasibility certificates
  double tol_infeas_rel = 1e-8;   ///< relative threshold of infeasibility certificates
  double tol_ktratio = 1e-6;      ///< kappa/tau below which a solution (not a certificate) is near
  double reduced_tol_gap_abs = 5e-5;     ///< 'Almost' statuses: gap
  double reduced_tol_gap_rel = 5e-5;     ///< 'Almost' statuses: relative gap
  double reduced_tol_feas = 1e-4;        ///< 'Almost' statuses: residuals
  double reduced_tol_infeas_abs = 5e-5;  ///< 'Almost' statuses: certificates
  double reduced_tol_infeas_rel = 5e-5;  ///< 'Almost' statuses: certificates
  double reduced_tol_ktratio = 1e-4;     ///< 'Almost' statuses: kappa/tau

  double max_step_fraction = 0.99;  ///< fraction of the step to the cone boundary taken
  /// Gondzio's multiple centrality correctors per iteration: each is one more KKT solve with the
  /// iteration's factor (refined like the corrector), tried while the step is below 1 and kept
  /// only if it lengthens the step. Pays where a factorisation costs many solves (see
  /// docs/performance.md for the measured trade-off); 0 = Mehrotra's predictor-corrector only.
  int centrality_correctors = 0;
  /// How much longer a step a centrality corrector aims at (Gondzio's delta): the trial point is
  /// at min(1, alpha + this) along the current direction.
  double centrality_step_increase = 0.1;
  double min_step_length = 1e-8;    ///< below this the method stops with InsufficientProgress

  bool equilibrate_enable = true;        ///< Ruiz equilibration of [P A'; A 0]
  int equilibrate_max_iter = 10;         ///< Ruiz passes
  double equilibrate_min_scaling = 1e-4; ///< clamp of a single pass's scaling
  double equilibrate_max_scaling = 1e4;  ///< clamp of a single pass's scaling

  double static_regularization_constant = 1e-8;       ///< delta added to the KKT diagonal
  double static_regularization_proportional = 4.9e-32; ///< extra delta as a multiple of max|diag|^2 (eps^2)
  bool iterative_refinement_enable = true;             ///< refine every KKT solve
  double iterative_refinement_reltol = 1e-13;          ///< stop when |r| <= abstol + reltol |rhs|
  double iterative_refinement_abstol = 1e-12;          ///< stop when |r| <= abstol + reltol |rhs|
  /// Also stop refining when |r| <= this x max(mu, |rx|, |rz|) of the current iterate (scaled
  /// space): early iterations need no more accuracy than that. 0 = the absolute floor only.
  double iterative_refinement_progress_fraction = 1e-4;
  int iterative_refinement_max_iter = 10;              ///< refinement sweeps per solve
  double iterative_refinement_stop_ratio = 5.0;        ///< stop when a sweep gains less than this

  KktMethod kkt_method = KktMethod::Automatic;  ///< Newton-system solver
  /// Triangular solves of the condensed path's backend; Info::triangular_solve says what ran.
  TriangularSolve triangular_solve = TriangularSolve::Automatic;

  /// Throws Error naming the first field outside its allowed range.
  void validate() const {
    auto positive = [](const char* field, double v) {
      if (!(v > 0) || !std::isfinite(v))
        detail::throw_invalid(std::string("Settings.") + field, v, "a finite number > 0");
    };
    if (max_iterations < 1)
      detail::throw_invalid("Settings.max_iterations", max_iterations, "an integer >= 1");
    if (!(time_limit_s > 0))
      detail::throw_invalid("Settings.time_limit_s", time_limit_s, "> 0 (infinity for none)");
    positive("tol_gap_abs", tol_gap_abs);
    positive("tol_gap_rel", tol_gap_rel);
    positive("tol_feas", tol_feas);
    positive("tol_infeas_abs", tol_infeas_abs);
    positive("tol_infeas_rel", tol_infeas_rel);
    positive("tol_ktratio", tol_ktratio);
    positive("reduced_tol_gap_abs", reduced_tol_gap_abs);
    positive("reduced_tol_gap_rel", reduced_tol_gap_rel);
    positive("reduced_tol_feas", reduced_tol_feas);
    positive("reduced_tol_infeas_abs", reduced_tol_infeas_abs);
    positive("reduced_tol_infeas_rel", reduced_tol_infeas_rel);
    positive("reduced_tol_ktratio", reduced_tol_ktratio);
    if (!(max_step_fraction > 0 && max_step_fraction < 1))
      detail::throw_invalid("Settings.max_step_fraction", max_step_fraction, "in (0, 1)");
    positive("min_step_length", min_step_length);
    if (centrality_correctors < 0 || centrality_correctors > 10)
      detail::throw_invalid("Settings.centrality_correctors", centrality_correctors,
                            "an integer in [0, 10]");
    if (!(centrality_step_increase > 0 && centrality_step_increase <= 1))
      detail::throw_invalid("Settings.centrality_step_increase", centrality_step_increase,
                            "in (0, 1]");
    if (equilibrate_max_iter < 0)
      detail::throw_invalid("Settings.equilibrate_max_iter", equilibrate_max_iter, ">= 0");
    positive("equilibrate_min_scaling", equilibrate_min_scaling);
    if (!(equilibrate_max_scaling >= equilibrate_min_scaling) || !std::isfinite(equilibrate_max_scaling))
      detail::throw_invalid("Settings.equilibrate_max_scaling", equilibrate_max_scaling,
                            "finite and >= equilibrate_min_scaling");
    if (!(static_regularization_constant >= 0) || !std::isfinite(static_regularization_constant))
      detail::throw_invalid("Settings.static_regularization_constant",
                            static_regularization_constant, "finite and >= 0");
    if (!(static_regularization_proportional >= 0))
      detail::throw_invalid("Settings.static_regularization_proportional",
                            static_regularization_proportional, ">= 0");
    positive("iterative_refinement_reltol", iterative_refinement_reltol);
    positive("iterative_refinement_abstol", iterative_refinement_abstol);
    if (!(iterative_refinement_progress_fraction >= 0 && iterative_refinement_progress_fraction < 1))
      detail::throw_invalid("Settings.iterative_refinement_progress_fraction",
                            iterative_refinement_progress_fraction, "in [0, 1)");
    if (iterative_refinement_max_iter < 0)
      detail::throw_invalid("Settings.iterative_refinement_max_iter", iterative_refinement_max_iter,
                            ">= 0");
    positive("iterative_refinement_stop_ratio", iterative_refinement_stop_ratio);
  }
};

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_CONIC_SETTINGS_HPP
// ---- end coneflow/conic/settings.hpp ----

namespace coneflow {
namespace detail {

/// Diagonal scalings D (variables), E (rows), a cost scale c and a solution scale beta such that
/// the scaled data Ps = c D P D, qs = c D q / beta, As = E A D, bs = E b / beta have rows and
/// columns of comparable infinity norm and |bs| = 1. Iterates map back as x = beta D xs,
/// s = beta E^{-1} ss, z = (beta / c) E zs. E is constant on every second-order and PSD cone
/// (their mean is taken), so s in K iff ss in K. beta matters for data in physical units: a
/// yield cone's offset in Pa (1e5) would otherwise put the iterates 1e5 away from the unit
/// starting point and leave the last digits of the cone margins to cancellation.
struct Equilibration {
  Vector D, E;
  double c = 1;
  double beta = 1;

  Vector unscale_x(const Vector& xs) const { return beta * D.cwiseProduct(xs); }
  Vector unscale_s(const Vector& ss) const { return beta * ss.cwiseQuotient(E); }
  Vector unscale_z(const Vector& zs) const { return (beta / c) * E.cwiseProduct(zs); }

  /// Scales P (full symmetric), q, A, b in place (P and A are made compressed first).
  void compute(SparseMatrix& P, Vector& q, SparseMatrix& A, Vector& b,
               const std::vector<ConeSpec>& cones, const Settings& settings) {
    const Index n = static_cast<Index>(q.size()), m = static_cast<Index>(b.size());
    D.setOnes(n);
    E.setOnes(m);
    c = 1;
    beta = 1;
    if (!settings.equilibrate_enable) return;
    P.makeCompressed();  // scale_and_measure walks the compressed arrays
    A.makeCompressed();
    const double lo = settings.equilibrate_min_scaling, hi = settings.equilibrate_max_scaling;
    auto clamp_inv_sqrt = [&](double v) {
      if (!(v > 0)) return 1.0;
      return std::clamp(1 / std::sqrt(v), lo, hi);
    };
    // Each pass over P and A scales them by the previous pass's factors and takes the maxima
    // of the scaled entries for the next factors (scale_and_measure): max_iter + 1 passes
    // instead of a norm pass and a scaling pass per iteration, on all threads. The same
    // arithmetic as one after the other, so the result does not depend on the thread count.
    Vector fx = Vector::Ones(n), fz = Vector::Ones(m), dx(n), dz(m), p_max(n);
    std::vector<Vector> dz_thread;
    const int passes = settings.equilibrate_max_iter;
    for (int it = 0; it <= passes; ++it) {
      const bool measure = it < passes;
      scale_and_measure(P, A, fz, fx, it > 0, measure, dx, dz, p_max, dz_thread);
      if (!measure) break;
      for (Index j = 0; j < n; ++j) fx[j] = clamp_inv_sqrt(dx[j]);
      for (Index i = 0; i < m; ++i) fz[i] = clamp_inv_sqrt(dz[i]);
      average_over_cones(fz, cones);
      D.array() *= fx.array();
      E.array() *= fz.array();
    }
    q.array() *= D.array();
    b.array() *= E.array();
    const double b_norm = m > 0 ? b.cwiseAbs().maxCoeff() : 0;
    if (b_norm > 0 && std::isfinite(b_norm)) {
      beta = b_norm;
      b /= beta;
      q /= beta;
    }
    // Cost scaling: bring the objective's typical magnitude to 1 (P's column maxima are the
    // last pass's, summed in column order).
    double p_mean = 0;
    for (Index j = 0; j < n; ++j) p_mean += p_max[j];
    p_mean = n > 0 ? p_mean / n : 0;
    const double q_norm = n > 0 ? q.cwiseAbs().maxCoeff() : 0;
    const double magnitude = std::max(p_mean, q_norm);
    c = magnitude > 0 ? std::clamp(1 / magnitude, lo, hi) : 1.0;
    double* pv = P.valuePtr();
    for_each_range(static_cast<Index>(P.nonZeros()), [&](Index begin, Index end) {
      for (Index k = begin; k < end; ++k) pv[k] *= c;
    });
    q *= c;
  }

  /// One pass over the columns of P and A (compressed), on the threads: with `apply`, each entry
  /// M(i, j) *= row_scale[i] * col_scale[j] (P: col_scale on both sides); then, of the entries
  /// as they are now, p_max[j] = max |P(:, j)| always and, with `measure`, dx[j] = max of
  /// |P(:, j)| and |A(:, j)|, dz[i] = max |A(i, :)| (a NaN entry is passed over, as std::max
  /// does). The row maxima are taken per thread (dz_thread) and merged: a maximum, so the
  /// same for any thread count.
  static void scale_and_measure(SparseMatrix& P, SparseMatrix& A, const Vector& row_scale,
                                const Vector& col_scale, bool apply, bool measure, Vector& dx,
                                Vector& dz, Vector& p_max, std::vector<Vector>& dz_thread) {
    const Index n = static_cast<Index>(A.cols()), m = static_cast<Index>(A.rows());
    int threads = 1;
#ifdef _OPENMP
    threads = std::max(1, omp_get_max_threads());
#endif
    if (measure && dz_thread.size() != static_cast<std::size_t>(threads))
      dz_thread.assign(static_cast<std::size_t>(threads), Vector());
    std::vector<char> used(static_cast<std::size_t>(threads), 0);
    using StorageIndex = SparseMatrix::StorageIndex;
    const StorageIndex* p_outer = P.outerIndexPtr();
    const StorageIndex* p_inner = P.innerIndexPtr();
    double* p_value = P.valuePtr();
    const StorageIndex* a_outer = A.outerIndexPtr();
    const StorageIndex* a_inner = A.innerIndexPtr();
    double* a_value = A.valuePtr();
    for_each_range(n, [&](Index begin, Index end) {
      int t = 0;
#ifdef _OPENMP
      t = omp_get_thread_num();
#endif
      Vector* rows = nullptr;
      if (measure) {
        rows = &dz_thread[static_cast<std::size_t>(t)];
        rows->setZero(m);
        used[static_cast<std::size_t>(t)] = 1;
      }
      for (Index j = begin; j < end; ++j) {
        double col = 0;
        for (StorageIndex k = p_outer[j]; k < p_outer[j + 1]; ++k) {
          if (apply) p_value[k] *= col_scale[p_inner[k]] * col_scale[j];
          col = std::max(col, std::abs(p_value[k]));
        }
        p_max[j] = col;
        if (!measure) {
          if (apply)
            for (StorageIndex k = a_outer[j]; k < a_outer[j + 1]; ++k)
              a_value[k] *= row_scale[a_inner[k]] * col_scale[j];
          continue;
        }
        for (StorageIndex k = a_outer[j]; k < a_outer[j + 1]; ++k) {
          if (apply) a_value[k] *= row_scale[a_inner[k]] * col_scale[j];
          const double v = std::abs(a_value[k]);
          col = std::max(col, v);
          double& r = (*rows)[a_inner[k]];
          r = std::max(r, v);
        }
        dx[j] = col;
      }
    });
    if (!measure) return;
    for_each_range(m, [&](Index begin, Index end) {
      for (Index i = begin; i < end; ++i) {
        double r = 0;
        for (int t = 0; t < threads; ++t)
          if (used[static_cast<std::size_t>(t)])
            r = std::max(r, dz_thread[static_cast<std::size_t>(t)][i]);
        dz[i] = r;
      }
    });
  }

  static void average_over_cones(Vector& dz, const std::vector<ConeSpec>& cones) {
    Index offset = 0;
    for (const ConeSpec& cone : cones) {
      const Index r = cone.rows();
      if (cone.kind != ConeKind::Zero && cone.kind != ConeKind::Nonnegative && r > 0) {
        const double mean = dz.segment(offset, r).mean();
        dz.segment(offset, r).setConstant(mean);
      }
      offset += r;
    }
  }

};

}  // namespace detail
}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_CONIC_EQUILIBRATION_HPP
// ---- end coneflow/conic/equilibration.hpp ----
// ---- begin coneflow/conic/info.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_CONIC_INFO_HPP
#define CONEFLOW_SINGLE_CONEFLOW_CONIC_INFO_HPP
/// @file
/// What an interior-point solve reports: status, iterations, residuals, gap, objective, times.

#include <cstddef>
#include <cstdio>
#include <string>

// ---- begin coneflow/conic/status.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_CONIC_STATUS_HPP
#define CONEFLOW_SINGLE_CONEFLOW_CONIC_STATUS_HPP
/// @file
/// The outcome of an interior-point solve.

#include <string>

namespace coneflow {

/// Why the interior-point method stopped.
enum class Status {
  Unsolved,                ///< solve() has not run
  Solved,                  ///< optimal within Settings' tolerances
  AlmostSolved,            ///< optimal within the reduced tolerances only (progress stalled)
  PrimalInfeasible,        ///< a certificate z: A'z = 0, b'z < 0, z in K* was found
  DualInfeasible,          ///< a certificate x: Px = 0, q'x < 0, -Ax in K was found (unbounded)
  AlmostPrimalInfeasible,  ///< the primal certificate holds to the reduced tolerances only
  AlmostDualInfeasible,    ///< the dual certificate holds to the reduced tolerances only
  MaxIterations,           ///< Settings::max_iterations reached
  MaxTime,                 ///< Settings::time_limit_s reached
  NumericalError,          ///< the KKT system could not be factored or solved accurately
  InsufficientProgress     ///< steps became too short to make progress
};

/// Stable lowercase name of a status, as printed in JSON reports (`optimal` for Solved).
inline std::string to_string(Status status) {
  switch (status) {
    case Status::Unsolved: return "unsolved";
    case Status::Solved: return "optimal";
    case Status::AlmostSolved: return "almost_optimal";
    case Status::PrimalInfeasible: return "primal_infeasible";
    case Status::DualInfeasible: return "dual_infeasible";
    case Status::AlmostPrimalInfeasible: return "almost_primal_infeasible";
    case Status::AlmostDualInfeasible: return "almost_dual_infeasible";
    case Status::MaxIterations: return "max_iterations";
    case Status::MaxTime: return "max_time";
    case Status::NumericalError: return "numerical_error";
    case Status::InsufficientProgress: return "insufficient_progress";
  }
  return "unknown";
}

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_CONIC_STATUS_HPP
// ---- end coneflow/conic/status.hpp ----

namespace coneflow {

/// Report of one solve, measured on the unscaled problem. Residuals are relative to the terms
/// they balance: primal |Ax + s - b| / max(|A||x|, |s|, |b|), dual |Px + A'z + q| /
/// max(|P||x|, |A'||z|, |q|) (infinity norms, |.| entrywise); the gap is |primal - dual| /
/// max(1, min(|primal|, |dual|)).
struct Info {
  Status status = Status::Unsolved;  ///< how the solve ended
  int iterations = 0;                ///< interior-point iterations
  double primal_objective = 0;   ///< 1/2 x'Px + q'x + c (constant included)
  double dual_objective = 0;     ///< -1/2 x'Px - b'z + c
  double primal_residual = 0;    ///< relative primal residual (see above)
  double dual_residual = 0;      ///< relative dual residual (see above)
  double gap = 0;                ///< |primal - dual| / max(1, min(|primal|, |dual|))
  double solve_time_s = 0;       ///< everything inside solve()
  double setup_time_s = 0;       ///< equilibration, pattern and symbolic analysis
  double assemble_time_s = 0;    ///< KKT values (condensation, Schur assembly)
  double factor_time_s = 0;      ///< numeric factorisations
  double kkt_solve_time_s = 0;   ///< the KKT solves with the factor (incl. refinement sweeps), not residuals
  /// Of kkt_solve_time_s, the condensed path's solves with the factor of S (the LinearBackend's
  /// triangular solves); the rest of it is the two passes over the blocks. 0 on the generic path.
  double kkt_triangular_time_s = 0;
  /// KKT residuals (of the solves and their refinement) and termination tests: the passes over
  /// A and P and the arithmetic done in them (conic/product_pass.hpp). Outside the four times
  /// above; the rest of solve_time_s is the cones' operations and the loop's vector arithmetic.
  double residual_time_s = 0;
  int factorizations = 0;        ///< numeric factorisations performed
  /// Newton-system solves with the factor before refinement: 3 per iteration (constant system,
  /// predictor, corrector) + the start. Refinement runs on the start and on the two combined
  /// directions (the constant system only to 1e-4 relative); each sweep is one more solve with
  /// the factor.
  int kkt_solves = 0;
  int refinement_sweeps = 0;     ///< iterative-refinement sweeps (one factor solve each)
  /// Centrality-corrector directions computed (Settings::centrality_correctors), each one more
  /// refined KKT solve with the iteration's factor (also counted in kkt_solves).
  int corrector_solves = 0;
  int correctors_accepted = 0;  ///< of corrector_solves, those whose longer step was kept
  /// Switches from the condensed to the generic KKT path during this solve (0 or 1; only with
  /// KktMethod::Automatic): the condensed factorisation failed, or its refined KKT residual stayed
  /// above 1e-6 relative for 3 iterations. The solve continued from the current iterate.
  int kkt_fallbacks = 0;
  int kkt_fallback_iteration = -1;  ///< iteration at which it switched (-1: none; 0: the start)
  std::string kkt_method;        ///< "generic", "condensed/<backend>" or "condensed/<b> -> generic"
  /// The condensed path's triangular-solve mode (Settings::triangular_solve): "serial (set)",
  /// "parallel (set)", "serial (timed)" / "parallel (timed)" (Automatic: the faster of the
  /// trial solves was kept), "serial (one thread)", "trial unfinished" (fewer than 6 solves),
  /// "serial (backend has no parallel solve)", or "" on the generic path.
  std::string triangular_solve;
  /// Bytes of the condensed path's per-block dense matrices (KktMethod::Condensed or Automatic;
  /// 0 on the generic path). Each of a KKT solve's two passes over the blocks reads about half
  /// of them (the factors, not the copies of P and A); free groups with equal P and E values (a
  /// mass matrix's displacement components) are stored once.
  std::size_t condensed_block_bytes = 0;
  /// Memory traffic in bytes, counted from the sizes of what each pass reads and writes (not
  /// measured): the condensed KKT solves' two passes over the blocks per solve
  /// (`kkt_block_time` = kkt_solve_time_s - kkt_triangular_time_s); the backend's triangular
  /// solves (stored factor, forward and backward; 0 on the generic path and for a backend that
  /// does not report its factor's size); the residual passes over A and P with their vectors
  /// (residual_time_s). Divided by the matching times they give each pass's rate, to set against
  /// the machine's memory read rate (bench/step, docs/performance.md).
  double block_pass_bytes = 0;
  double triangular_bytes = 0;  ///< see block_pass_bytes
  double residual_bytes = 0;    ///< see block_pass_bytes

  /// One line: status, iterations, objective, residuals, gap and the time split.
  std::string brief_report() const {
    char line[512];
    std::snprintf(line, sizeof line,
                  "%s in %d iterations: objective %.10g, primal residual %.2e, dual residual "
                  "%.2e, gap %.2e; %.3f s (setup %.3f, assemble %.3f, factor %.3f, solve %.3f) "
                  "[%s%s%s]",
                  to_string(status).c_str(), iterations, primal_objective, primal_residual,
                  dual_residual, gap, solve_time_s, setup_time_s, assemble_time_s, factor_time_s,
                  kkt_solve_time_s, kkt_method.c_str(), triangular_solve.empty() ? "" : ", ",
                  triangular_solve.c_str());
    return line;
  }
};

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_CONIC_INFO_HPP
// ---- end coneflow/conic/info.hpp ----
// ---- begin coneflow/conic/interior_point.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_CONIC_INTERIOR_POINT_HPP
#define CONEFLOW_SINGLE_CONEFLOW_CONIC_INTERIOR_POINT_HPP
/// @file
/// The primal-dual interior-point method: homogeneous embedding, Nesterov-Todd scaling, Mehrotra
/// predictor-corrector, quadratic objective native.

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <string>
#include <vector>

// ---- begin coneflow/conic/kkt_condensed.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_CONIC_KKT_CONDENSED_HPP
#define CONEFLOW_SINGLE_CONEFLOW_CONIC_KKT_CONDENSED_HPP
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
#endif  // CONEFLOW_SINGLE_CONEFLOW_CONIC_KKT_CONDENSED_HPP
// ---- end coneflow/conic/kkt_condensed.hpp ----
// ---- begin coneflow/conic/kkt_generic.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_CONIC_KKT_GENERIC_HPP
#define CONEFLOW_SINGLE_CONEFLOW_CONIC_KKT_GENERIC_HPP
/// @file
/// The generic Newton-system solver: quasi-definite LDL' of the whole sparse KKT matrix.

#include <Eigen/OrderingMethods>
#include <Eigen/SparseCholesky>
#include <algorithm>
#include <vector>


namespace coneflow {
namespace detail {

/// Factors K = [P + delta I, A'; A, -(H + delta I)] (H = W'W, block diagonal by cone, zero on
/// zero-cone rows). With delta > 0, K is quasi-definite, so an LDL' exists for every symmetric
/// ordering and needs no pivoting: Eigen's simplicial LDL' with AMD suffices. The pattern and the
/// symbolic analysis are built once; each iteration writes H's values into fixed slots.
class GenericKkt {
 public:
  static constexpr const char* name = "generic";

  /// P: full symmetric n x n, A: m x n (both already equilibrated).
  void setup(const SparseMatrix& P, const SparseMatrix& A, ConeProduct& cones) {
    n_ = static_cast<Index>(P.rows());
    m_ = static_cast<Index>(A.rows());
    const Index N = n_ + m_;
    std::vector<Triplet> t;
    t.reserve(static_cast<std::size_t>(P.nonZeros() + A.nonZeros() + N));
    for (Index j = 0; j < n_; ++j) {
      t.emplace_back(j, j, 0.0);
      for (SparseMatrix::InnerIterator e(P, j); e; ++e)
        if (e.row() >= j) t.emplace_back(e.row(), j, e.value());
      for (SparseMatrix::InnerIterator e(A, j); e; ++e) t.emplace_back(n_ + e.row(), j, e.value());
    }
    for (Index i = 0; i < m_; ++i) t.emplace_back(n_ + i, n_ + i, 0.0);
    cones.for_each([&](const auto& c) {
      const Index d = ConeProduct::rows_of(c);
      for (Index jj = 0; jj < d; ++jj)
        for (Index ii = jj + 1; ii < d; ++ii)
          t.emplace_back(n_ + c.offset + ii, n_ + c.offset + jj, 0.0);
    });
    K_.resize(N, N);
    K_.setFromTriplets(t.begin(), t.end());
    K_.makeCompressed();
    base_values_.assign(K_.valuePtr(), K_.valuePtr() + K_.nonZeros());
    diag_slot_.resize(static_cast<std::size_t>(N));
    for (Index j = 0; j < N; ++j) diag_slot_[static_cast<std::size_t>(j)] = slot(j, j);
    // Slots of each cone's lower-triangular H entries, in cone visiting order.
    h_slots_.clear();
    Index max_rows = 0;
    cones.for_each([&](const auto& c) {
      const Index d = ConeProduct::rows_of(c);
      max_rows = std::max(max_rows, d);
      for (Index jj = 0; jj < d; ++jj)
        for (Index ii = jj; ii < d; ++ii)
          h_slots_.push_back(slot(n_ + c.offset + ii, n_ + c.offset + jj));
    });
    hessian_.resize(max_rows, max_rows);
    ldlt_.analyzePattern(K_);
  }

  /// Writes H of the current scaling and the regularisation delta, factors. False on failure.
  bool factor(const ConeProduct& cones, double delta) {
    std::copy(base_values_.begin(), base_values_.end(), K_.valuePtr());
    double* v = K_.valuePtr();
    // On a variable with P_jj > 0 the regularisation is relative to P_jj: finite-element
    // compliance entries are tiny after equilibration and an absolute delta would swamp them.
    for (Index j = 0; j < n_; ++j) {
      const double pjj = base_values_[static_cast<std::size_t>(diag_slot_[static_cast<std::size_t>(j)])];
      v[diag_slot_[static_cast<std::size_t>(j)]] += delta * (pjj > 0 ? std::min(1.0, pjj) : 1.0);
    }
    for (Index i = 0; i < m_; ++i) v[diag_slot_[static_cast<std::size_t>(n_ + i)]] -= delta;
    std::size_t k = 0;
    cones.for_each([&](const auto& c) {
      const Index d = ConeProduct::rows_of(c);
      auto H = hessian_.topLeftCorner(d, d);
      c.hessian(H);
      for (Index jj = 0; jj < d; ++jj)
        for (Index ii = jj; ii < d; ++ii) v[h_slots_[k++]] -= H(ii, jj);
    });
    ldlt_.factorize(K_);
    return ldlt_.info() == Eigen::Success;
  }

  /// Solves the regularised system for (x, z) given (rx, rz).
  void solve(const Vector& rx, const Vector& rz, Vector& x, Vector& z) {
    rhs_.resize(n_ + m_);
    rhs_.head(n_) = rx;
    rhs_.tail(m_) = rz;
    sol_ = ldlt_.solve(rhs_);
    x = sol_.head(n_);
    z = sol_.tail(m_);
  }

 private:
  Index slot(Index row, Index col) const {
    const Index* begin = K_.innerIndexPtr() + K_.outerIndexPtr()[col];
    const Index* end = K_.innerIndexPtr() + K_.outerIndexPtr()[col + 1];
    const Index* it = std::lower_bound(begin, end, row);
    return static_cast<Index>(it - K_.innerIndexPtr());
  }

  Index n_ = 0, m_ = 0;
  SparseMatrix K_;
  std::vector<double> base_values_;
  std::vector<Index> diag_slot_, h_slots_;
  Matrix hessian_;  // one cone's H, in the top-left corner (sized for the largest cone)
  Eigen::SimplicialLDLT<SparseMatrix, Eigen::Lower, Eigen::AMDOrdering<Index>> ldlt_;
  Vector rhs_, sol_;
};

}  // namespace detail
}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_CONIC_KKT_GENERIC_HPP
// ---- end coneflow/conic/kkt_generic.hpp ----
// ---- begin coneflow/conic/product_pass.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_CONIC_PRODUCT_PASS_HPP
#define CONEFLOW_SINGLE_CONEFLOW_CONIC_PRODUCT_PASS_HPP
// One pass over the interior-point method's constraint matrix A (and its symmetric P) for the
// products every residual and termination test needs, with the arithmetic that consumes them
// done in the same pass (docs/performance.md, session 12).
//
// Why: on a finite-element step A is the largest array the iterations read besides the condensed
// blocks (about 270 MB at 22k elements), and each KKT residual used to be one pass over A for
// A x and A'z followed by eight passes of vector arithmetic over the results, each its own loop
// on one thread. Handing every column's and every row's products to a callback lets the caller
// finish ex(j) and ez(i), and their norms, while the values are in registers, on all threads.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>

#ifdef _OPENMP
#include <omp.h>
#endif


namespace coneflow {
namespace detail {

/// Most threads a product pass runs on; the callers' per-thread partial results are fixed-size
/// arrays of this length (no allocation inside the iterations).
constexpr int kMaxPassThreads = 64;

/// Threads a product pass over M uses: one below 200,000 nonzeros (a parallel region would cost
/// as much as the pass), else OpenMP's count, at most kMaxPassThreads.
inline int product_pass_threads(const SparseMatrix& M) {
#ifdef _OPENMP
  if (M.nonZeros() >= 200000) return std::min(omp_get_max_threads(), kMaxPassThreads);
#else
  (void)M;
#endif
  return 1;
}

/// Column j's products, handed to a pass's column callback. With Absolute also the products of
/// the absolute values; without P, px and abs_px are 0.
struct ColumnProducts {
  double atz = 0;      ///< (A'z)_j
  double abs_atz = 0;  ///< (|A|'|z|)_j
  double px = 0;       ///< (P x)_j = (P'x)_j, P symmetric
  double abs_px = 0;   ///< (|P||x|)_j
};

/// One pass over the columns of A (rows x cols, column-major) and, if given, of the symmetric
/// P (cols x cols). Calls on_column(thread, j, ColumnProducts) once for every column j and then
/// on_row(thread, i, (A x)_i, (|A||x|)_i) once for every row i (abs 0 without Absolute), each
/// from the thread numbered `thread` (below product_pass_threads(A)), so that a caller can keep
/// per-thread partial results without locks. All on_column calls finish before the first
/// on_row.
///
/// Columns go to the threads in ranges of equal nonzeros of A; A x (and |A||x|) is added into a
/// per-thread slice of `scratch` (grown once) and the slices are summed row-parallel, in thread
/// order, so the results depend on the thread count only through that sum. Column j's entries
/// are summed in storage order, in the order Eigen's row-major product sums them (P'x with P
/// column-major), so the products equal Eigen's (M.transpose() * z, P.transpose() * x) to the
/// last bit; on one thread A x equals Eigen's too. Works on uncompressed matrices as well.
template <bool Absolute, class OnColumn, class OnRow>
void product_pass(const SparseMatrix& A, const SparseMatrix* P, const Vector& x, const Vector& z,
                  Vector& scratch, OnColumn&& on_column, OnRow&& on_row) {
  const Index rows = A.rows(), cols = A.cols();
  const int threads = product_pass_threads(A);
  constexpr int per_thread = Absolute ? 2 : 1;  // slices per thread: A x, and |A||x|
  const std::ptrdiff_t stride = rows;
  if (scratch.size() < stride * threads * per_thread) scratch.resize(stride * threads * per_thread);
  const Index* a_outer = A.outerIndexPtr();
  const Index* a_count = A.innerNonZeroPtr();  // null when compressed
  const Index* a_inner = A.innerIndexPtr();
  const double* a_value = A.valuePtr();
  const Index* p_outer = P ? P->outerIndexPtr() : nullptr;
  const Index* p_count = P ? P->innerNonZeroPtr() : nullptr;
  const Index* p_inner = P ? P->innerIndexPtr() : nullptr;
  const double* p_value = P ? P->valuePtr() : nullptr;
  const double nnz = static_cast<double>(a_outer[cols]);
  const double* xd = x.data();
  const double* zd = z.data();
  double* slices = scratch.data();
#pragma omp parallel num_threads(threads) if (threads > 1)
  {
    int t = 0, nt = 1;
#ifdef _OPENMP
    t = omp_get_thread_num();
    nt = omp_get_num_threads();
#endif
    auto first_column = [&](int share) {
      const Index target = static_cast<Index>(nnz * share / nt);
      return static_cast<Index>(std::lower_bound(a_outer, a_outer + cols, target) - a_outer);
    };
    const Index c0 = first_column(t), c1 = t + 1 == nt ? cols : first_column(t + 1);
    double* ax = slices + stride * per_thread * t;
    double* abs_ax = Absolute ? ax + stride : nullptr;
    std::fill(ax, ax + rows, 0.0);
    if (Absolute) std::fill(abs_ax, abs_ax + rows, 0.0);
    for (Index j = c0; j < c1; ++j) {
      ColumnProducts c;
      const double xj = xd[j];
      const Index a_end = a_count ? a_outer[j] + a_count[j] : a_outer[j + 1];
      if (Absolute) {
        const double abs_xj = std::abs(xj);
        for (Index p = a_outer[j]; p < a_end; ++p) {
          const Index i = a_inner[p];
          const double v = a_value[p], abs_v = std::abs(v);
          ax[i] += v * xj;
          abs_ax[i] += abs_v * abs_xj;
          c.atz += v * zd[i];
          c.abs_atz += abs_v * std::abs(zd[i]);
        }
      } else {
        for (Index p = a_outer[j]; p < a_end; ++p) {
          const Index i = a_inner[p];
          ax[i] += a_value[p] * xj;
          c.atz += a_value[p] * zd[i];
        }
      }
      if (P) {
        const Index p_end = p_count ? p_outer[j] + p_count[j] : p_outer[j + 1];
        for (Index p = p_outer[j]; p < p_end; ++p) {
          c.px += p_value[p] * xd[p_inner[p]];
          if (Absolute) c.abs_px += std::abs(p_value[p]) * std::abs(xd[p_inner[p]]);
        }
      }
      on_column(t, j, c);
    }
#pragma omp barrier
#pragma omp for schedule(static)
    for (Index i = 0; i < rows; ++i) {
      double sum = 0, abs_sum = 0;
      for (int u = 0; u < nt; ++u) {
        sum += slices[stride * per_thread * u + i];
        if (Absolute) abs_sum += slices[stride * (per_thread * u + 1) + i];
      }
      on_row(t, i, sum, abs_sum);
    }
  }
}

}  // namespace detail
}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_CONIC_PRODUCT_PASS_HPP
// ---- end coneflow/conic/product_pass.hpp ----

namespace coneflow {

/// Primal-dual solution of a ConicProblem: x (size n), slacks s and duals z (size m, in the
/// problem's own cones, rotated cones included), and the report. For a PrimalInfeasible status z
/// is the certificate (A'z = 0, b'z < 0); for DualInfeasible x is (Px = 0, -Ax in K, q'x < 0).
struct Solution {
  /// @var x
  /// The primal variables, size n = problem.variables() (the last iterate; the infeasibility
  /// certificate for DualInfeasible).
  /// @var s
  /// The slacks, size m = problem.rows(): A x + s = b with s in the cones.
  /// @var z
  /// The duals of A x + s = b, size m, in the dual cones (the problem's own: all are self-dual),
  /// the certificate for PrimalInfeasible.
  Vector x, s, z;
  Info info;  ///< the solver's report
};

namespace detail {

/// Huge-page advice (advise_huge_pages) for the index and value arrays of a compressed matrix
/// just sized and not yet written.
inline void advise_fresh_arrays(SparseMatrix& M) {
  const std::size_t nnz = static_cast<std::size_t>(M.nonZeros());
  advise_huge_pages(M.valuePtr(), nnz * sizeof(double));
  advise_huge_pages(M.innerIndexPtr(), nnz * sizeof(Index));
}

/// A copy of the compressed matrix A whose arrays are advised for huge pages before they are
/// written (A's operator= would allocate and copy in one go).
inline SparseMatrix fresh_copy(const SparseMatrix& A) {
  SparseMatrix C(A.rows(), A.cols());
  C.makeCompressed();
  C.resizeNonZeros(static_cast<Index>(A.nonZeros()));
  advise_fresh_arrays(C);
  std::copy(A.outerIndexPtr(), A.outerIndexPtr() + A.outerSize() + 1, C.outerIndexPtr());
  std::copy(A.innerIndexPtr(), A.innerIndexPtr() + A.nonZeros(), C.innerIndexPtr());
  std::copy(A.valuePtr(), A.valuePtr() + A.nonZeros(), C.valuePtr());
  return C;
}

/// Orthogonal, symmetric map taking a rotated second-order cone {2 t v >= ||u||^2} onto the
/// second-order cone: (t, v, u) -> ((t + v)/sqrt2, (t - v)/sqrt2, u). Applied to the rows of A and
/// b before solving, and to s and z after.
inline void rotate_cone_rows(const std::vector<ConeSpec>& cones, Vector& v) {
  Index offset = 0;
  const double r = 1 / std::sqrt(2.0);
  for (const ConeSpec& c : cones) {
    if (c.kind == ConeKind::RotatedSecondOrder) {
      const double a = v[offset], b = v[offset + 1];
      v[offset] = r * (a + b);
      v[offset + 1] = r * (a - b);
    }
    offset += c.rows();
  }
}

inline SparseMatrix rotate_cone_rows(const std::vector<ConeSpec>& cones, const SparseMatrix& A) {
  bool any = false;
  for (const ConeSpec& c : cones) any = any || c.kind == ConeKind::RotatedSecondOrder;
  if (!any) return A.isCompressed() ? fresh_copy(A) : SparseMatrix(A);
  std::vector<Triplet> t;
  Index offset = 0;
  const double r = 1 / std::sqrt(2.0);
  std::vector<char> rotated(static_cast<std::size_t>(A.rows()), 0);
  for (const ConeSpec& c : cones) {
    if (c.kind == ConeKind::RotatedSecondOrder) rotated[static_cast<std::size_t>(offset)] = 1;
    offset += c.rows();
  }
  for (Index i = 0; i < A.rows(); ++i) {
    if (rotated[static_cast<std::size_t>(i)]) {
      t.emplace_back(i, i, r);
      t.emplace_back(i, i + 1, r);
      t.emplace_back(i + 1, i, r);
      t.emplace_back(i + 1, i + 1, -r);
      ++i;
    } else {
      t.emplace_back(i, i, 1.0);
    }
  }
  SparseMatrix T(A.rows(), A.rows());
  T.setFromTriplets(t.begin(), t.end());
  SparseMatrix TA = T * A;
  TA.prune(0.0);
  return TA;
}

inline std::vector<ConeSpec> without_rotated_cones(std::vector<ConeSpec> cones) {
  for (ConeSpec& c : cones)
    if (c.kind == ConeKind::RotatedSecondOrder) c.kind = ConeKind::SecondOrder;
  return cones;
}

/// Full symmetric matrix from its upper triangle (entries below the diagonal of U are ignored,
/// explicit zeros dropped). One counting pass and one filling pass straight into the compressed
/// arrays: the expression form (upper + strict') built three temporaries of P's size, and fresh
/// memory is what setup pays for (docs/performance.md).
inline SparseMatrix symmetric_from_upper(const SparseMatrix& U, Index n) {
  SparseMatrix full(n, n);
  if (U.size() == 0) return full;
  full.makeCompressed();
  std::vector<Index> count(static_cast<std::size_t>(n) + 1, 0);
  for (Index j = 0; j < n; ++j)
    for (SparseMatrix::InnerIterator e(U, j); e; ++e) {
      if (e.row() > j || e.value() == 0) continue;
      ++count[static_cast<std::size_t>(j) + 1];
      if (e.row() < j) ++count[static_cast<std::size_t>(e.row()) + 1];
    }
  for (Index j = 0; j < n; ++j) count[static_cast<std::size_t>(j) + 1] += count[static_cast<std::size_t>(j)];
  full.resizeNonZeros(count[static_cast<std::size_t>(n)]);
  advise_fresh_arrays(full);
  std::copy(count.begin(), count.end(), full.outerIndexPtr());
  // Column j receives its upper entries (rows <= j, in order) while column j is visited, and its
  // mirrored lower entries (rows i > j) from the later columns i, in increasing i: sorted.
  Index* inner = full.innerIndexPtr();
  double* value = full.valuePtr();
  for (Index j = 0; j < n; ++j)
    for (SparseMatrix::InnerIterator e(U, j); e; ++e) {
      if (e.row() > j || e.value() == 0) continue;
      Index& pj = count[static_cast<std::size_t>(j)];
      inner[pj] = e.row();
      value[pj++] = e.value();
      if (e.row() < j) {
        Index& pi = count[static_cast<std::size_t>(e.row())];
        inner[pi] = j;
        value[pi++] = e.value();
      }
    }
  return full;
}

/// max |v_i| (NaN if any entry is NaN), over the threads on long vectors.
inline double inf_norm(const Vector& v) { return parallel_inf_norm(v); }

}  // namespace detail

/// The interior-point solver for one ConicProblem. Construction validates the data, maps rotated
/// cones, equilibrates and performs the symbolic analysis of the KKT system once; solve() runs
/// the iterations. The condensed KKT path factors its Schur complement with `Backend`
/// (docs/concepts/linear_backend.md); the generic path needs no backend.
///
/// The method is the homogeneous embedding of Clarabel (Goulart & Chen): iterates (x, s, z, tau,
/// kappa) with s, z in K, tau, kappa > 0 follow the central path of
///   P x + A'z + q tau = 0,   A x + s - b tau = 0,   q'x + b'z + kappa + x'Px/tau = 0,
/// so that tau -> 0 with kappa > 0 yields an infeasibility certificate instead of a breakdown.
template <class Backend = backend::Default>
class InteriorPointSolver {
 public:
  /// A solver of `problem` (copied and scaled; both it and `settings` are validated).
  InteriorPointSolver(const ConicProblem& problem, const Settings& settings = {})
      : settings_(settings) {
    Timer timer, phase;
    settings_.validate();
    problem.validate();
    setup_phase_s_[0] = phase.seconds();
    phase.restart();
    n_ = problem.variables();
    m_ = problem.rows();
    user_cones_ = problem.cones;
    cones_spec_ = detail::without_rotated_cones(problem.cones);
    // The matrices are kept once, scaled: the residuals and certificates of the original
    // problem are computed from them and the scalings (check_termination). Original q and b
    // (rotated cones mapped) are kept as well.
    // (Swapped in: Eigen 3.4's SparseMatrix has no move assignment, `Ps_ = f()` would copy.)
    {
      SparseMatrix full = detail::symmetric_from_upper(problem.P, n_);
      Ps_.swap(full);
      SparseMatrix rotated = detail::rotate_cone_rows(user_cones_, problem.A);
      As_.swap(rotated);
    }
    q_ = problem.q;
    b_ = problem.b;
    detail::rotate_cone_rows(user_cones_, b_);
    constant_ = problem.objective_constant;
    qs_ = q_;
    bs_ = b_;
    setup_phase_s_[1] = phase.seconds();
    phase.restart();
    use_condensed_ = settings_.kkt_method == KktMethod::Condensed ||
                     (settings_.kkt_method == KktMethod::Automatic && !problem.blocks.empty());
    if (use_condensed_) {
      if (problem.blocks.empty())
        throw Error(
            "Settings.kkt_method = Condensed needs ConicProblem.blocks (a BlockStructure); "
            "use Generic or Automatic for problems without one");
      detail::CondensedKkt<Backend>::check_structure(Ps_, As_, cones_spec_, problem.blocks);
    }
    setup_phase_s_[2] = phase.seconds();
    phase.restart();
    equil_.compute(Ps_, qs_, As_, bs_, cones_spec_, settings_);
    inv_d_ = equil_.D.cwiseInverse();
    inv_e_ = equil_.E.cwiseInverse();
    mq_ = -qs_;
    norm_qs_ = detail::inf_norm(qs_);
    norm_bs_ = detail::inf_norm(bs_);
    cones_ = detail::ConeProduct(cones_spec_);
    setup_phase_s_[3] = phase.seconds();
    phase.restart();

    if (use_condensed_) {
      condensed_ = std::make_unique<detail::CondensedKkt<Backend>>();
      condensed_->setup(Ps_, As_, cones_, problem.blocks);
      condensed_->set_triangular_solve(settings_.triangular_solve);
      // Automatic may leave the condensed path mid-solve (switch_to_generic); Condensed may not.
      may_fall_back_ = settings_.kkt_method == KktMethod::Automatic;
    } else {
      generic_ = std::make_unique<detail::GenericKkt>();
      generic_->setup(Ps_, As_, cones_);
    }
    setup_phase_s_[4] = phase.seconds();
    double max_diag = 0;
    for (Index j = 0; j < n_; ++j) max_diag = std::max(max_diag, std::abs(Ps_.coeff(j, j)));
    delta_ = settings_.static_regularization_constant +
             settings_.static_regularization_proportional * max_diag;
    setup_s_ = timer.seconds();
    if (settings_.verbose) {
      auto range = [](const Vector& v) {
        return v.size() ? std::make_pair(v.minCoeff(), v.maxCoeff()) : std::make_pair(1.0, 1.0);
      };
      const auto [d0, d1] = range(equil_.D);
      const auto [e0, e1] = range(equil_.E);
      std::printf("coneflow ipm: n = %d, m = %d, nnz(A) = %d, nnz(P) = %d, kkt %s\n"
                  "equilibration: D in [%.2e, %.2e], E in [%.2e, %.2e], c = %.2e, beta = %.2e, "
                  "delta = %.2e\n",
                  n_, m_, static_cast<int>(As_.nonZeros()), static_cast<int>(Ps_.nonZeros()),
                  use_condensed_ ? "condensed" : "generic", d0, d1, e0, e1, equil_.c, equil_.beta, delta_);
      std::printf("setup %.3f s: validate %.3f, copies %.3f, structure check %.3f, equilibrate %.3f, "
                  "kkt setup %.3f\n",
                  setup_s_, setup_phase_s_[0], setup_phase_s_[1], setup_phase_s_[2],
                  setup_phase_s_[3], setup_phase_s_[4]);
      if (condensed_) {
        const double* k = condensed_->setup_phase_seconds();
        std::printf("kkt setup: block structure %.3f, block matrices %.3f (%.1f MB), pattern of S "
                    "%.3f, symbolic analysis %.3f\n",
                    k[0], k[1], static_cast<double>(condensed_->block_bytes()) / 1e6, k[2], k[3]);
      }
    }
  }

  /// Runs the interior-point iterations and returns the unscaled solution and its report.
  Solution solve() {
    Timer timer;
    Solution sol;
    Info& info = sol.info;
    const double nu = cones_.degree();

    Vector x(n_), z(m_), s(m_);
    double tau = 1, kappa = 1;
    Vector rx(n_), rz(m_), dx(n_), dz(m_), ds(m_), x2, z2;
    Vector lam, lam2, tmp(m_), tmp2(m_), e, ws(m_), wz(m_), dsa(m_), dza(m_), dxa(n_);
    // Loop work vectors, allocated once (no allocation inside the iterations).
    Vector xi(n_), q2(n_), target_s(m_);
    if (settings_.centrality_correctors > 0) {  // the correctors' work, sized before the loop too
      for (Vector* v : {&cc_u_, &cc_t_, &cc_target_, &cc_dz_, &cc_ds_}) v->resize(m_);
      cc_dx_.resize(n_);
    }
    cones_.identity(e);

    bool started = initialize(x, s, z);
    if (!started && switch_to_generic("the starting point's KKT system failed", 0))
      started = initialize(x, s, z);
    if (!started) return fail(sol, Status::NumericalError, timer);

    struct Iterate {
      double merit = std::numeric_limits<double>::infinity();
      int iteration = -1;
      Vector x, s, z;
      double tau = 1, kappa = 1;
    } best;
    Status status = Status::Unsolved;
    double last_step = 1;
    int iter = 0;
    for (;; ++iter) {
      status = check_termination(x, s, z, tau, kappa, info, false);
      if (status != Status::Unsolved) break;
      // Residuals of the embedding at the current iterate (scaled space), from the products
      // check_termination just formed of this iterate (Ps x, As x, As'z: one pass over As, Ps).
      // The loop's vector arithmetic runs over the threads (parallel_assign: each entry as the
      // serial expression computes it); dot products stay with Eigen.
      const Vector& Px = prod_px_;
      const double xPx = x.dot(Px);
      detail::parallel_assign(rx, prod_atz_ + Px + qs_ * tau);
      detail::parallel_assign(rz, prod_ax_ + s - bs_ * tau);
      const double rtau = qs_.dot(x) + bs_.dot(z) + kappa + xPx / tau;
      // Keep the best iterate: near the optimum an ill-conditioned KKT system can make later
      // iterates worse, and the best one may still meet the reduced tolerances.
      const double merit = std::max({info.primal_residual, info.dual_residual, info.gap});
      if (merit < best.merit) {
        best.merit = merit;
        best.iteration = iter;
        detail::parallel_assign(best.x, x);
        detail::parallel_assign(best.s, s);
        detail::parallel_assign(best.z, z);
        best.tau = tau;
        best.kappa = kappa;
      } else if (iter - best.iteration > 10 && best.merit <= settings_.reduced_tol_feas) {
        break;  // near an optimum, no progress for 10 iterations: decided from the best below
      }
      if (iter >= settings_.max_iterations) {
        status = Status::MaxIterations;
        break;
      }
      if (timer.seconds() > settings_.time_limit_s) {
        status = Status::MaxTime;
        break;
      }
      if (last_step < settings_.min_step_length) {
        status = check_termination(x, s, z, tau, kappa, info, true);
        if (status == Status::Unsolved) status = Status::InsufficientProgress;
        break;
      }

      if (use_condensed_ && stalled_iterations_ >= kStallIterations)
        switch_to_generic("the refined KKT residual stayed above the stall threshold", iter);
      const bool scaled = cones_.update_scaling(s, z);
      bool factored = scaled && factor();
      if (scaled && !factored && switch_to_generic("the condensed factorisation failed", iter))
        factored = factor();
      if (!factored) {
        status = check_termination(x, s, z, tau, kappa, info, true);
        if (status == Status::Unsolved) status = Status::NumericalError;
        break;
      }
      cones_.lambda(lam);
      const double mu = (s.dot(z) + tau * kappa) / (nu + 1);
      // An error e in a Newton solve enters the next residuals as alpha e, and the embedding
      // drives residuals and mu down together: a solve accurate to a small fraction of
      // max(mu, residuals) is as good as an exact one for this iteration (inexact Newton).
      // Late iterations fall back to the absolute floor (iterative_refinement_abstol/reltol).
      refine_progress_tol_ = settings_.iterative_refinement_progress_fraction *
                             std::max({mu, detail::inf_norm(rx), detail::inf_norm(rz)});

      iteration_residual_ = 0;
      // The predictor's right-hand side does not depend on x2: its first solve with the factor
      // and the constant system's are one two-column solve (raw_solve_pair), each column with
      // the operations of a single solve.
      cones_.circ(lam, lam, lam2);
      direction_rhs(1.0, lam2, rx, rz, tmp, tmp2);
      raw_solve_pair(mq_, bs_, x2, z2, dir_bx_, dir_bz_, dir_x1_, dir_z1_);
      kkt_solves_ += 2;
      // Constant system: K [x2; z2] = [-q; b], refined only to kPartReltol: it enters the step
      // through the combined directions below, which are refined against the full embedded
      // system; x2 only has to be good enough for that refinement to converge.
      if (!kkt_solve(mq_, bs_, x2, z2, kPartReltol, true)) {
        if (switch_to_generic("a condensed KKT solve was not finite", iter)) continue;
        status = Status::NumericalError;
        break;
      }
      detail::parallel_assign(xi, x / tau);
      // The tau row of the embedding's Newton system, eliminated through (x2, z2):
      //   q2'dx + b'dz + c_tau dtau = rhs_tau,  q2 = q + 2 P x / tau,  c_tau = -kappa/tau - xi'P xi,
      // and the stable form of its Schur complement, -(xi - x2)'P(xi - x2) - z2'H z2 - kappa/tau
      // (< 0; equal to q2'x2 + b'z2 + c_tau for an exact x2).
      detail::parallel_assign(q2, qs_ + 2 * (Px / tau));
      tau_row_.kappa_over_tau = kappa / tau;
      tau_row_.c_tau = -kappa / tau - xPx / (tau * tau);
      tau_row_.x2_refined = false;
      update_tau_row(xi, q2, x2, z2);

      // One Newton direction for targets (eta, d_s, d_kappa); returns dtau. With `have_raw`,
      // direction_rhs and the first solve (dir_x1_, dir_z1_) were done already.
      auto direction = [&](double eta, const Vector& d_s, double d_kappa, Vector& ddx, Vector& ddz,
                           Vector& dds, double& dtau, double& dkappa, bool have_raw,
                           double part_rel) -> bool {
        if (!have_raw) direction_rhs(eta, d_s, rx, rz, tmp, tmp2);
        if (!embedded_solve(dir_bx_, dir_bz_, -eta * rtau + d_kappa / tau, xi, q2, x2, z2, ddx,
                            ddz, dtau, have_raw, part_rel))
          return false;
        // ds = -W'(lambda \ d_s + W dz)
        cones_.mul_w(ddz, ws);
        detail::parallel_assign(tmp, tmp + ws);
        cones_.mul_wt(tmp, dds);
        detail::parallel_assign(dds, -dds);
        dkappa = -(d_kappa + kappa * dtau) / tau;
        return std::isfinite(dtau) && std::isfinite(dkappa);
      };
      auto max_step = [&](const Vector& dds, const Vector& ddz, double dtau, double dkappa) {
        double a = std::min(cones_.step_length(s, dds), cones_.step_length(z, ddz));
        if (dtau < 0) a = std::min(a, -tau / dtau);
        if (dkappa < 0) a = std::min(a, -kappa / dkappa);
        return a;
      };

      // Predictor (affine scaling); its right-hand side and first solve are above.
      double dtau_a = 0, dkappa_a = 0;
      if (!direction(1.0, lam2, kappa * tau, dxa, dza, dsa, dtau_a, dkappa_a, true,
                     kPredictorReltol)) {
        if (switch_to_generic("the condensed predictor was not finite", iter)) continue;
        status = Status::NumericalError;
        break;
      }
      const double alpha_a = std::min(1.0, max_step(dsa, dza, dtau_a, dkappa_a));
      const double sigma = std::pow(1 - alpha_a, 3);

      // Corrector: d_s = lambda o lambda + (W^{-T} ds_a) o (W dz_a) - sigma mu e.
      cones_.mul_winvt(dsa, ws);
      cones_.mul_w(dza, wz);
      cones_.circ(ws, wz, target_s);
      detail::parallel_assign(target_s, target_s + (lam2 - sigma * mu * e));
      double d_kappa = kappa * tau + dkappa_a * dtau_a - sigma * mu;
      double dtau = 0, dkappa = 0;
      if (!direction(1 - sigma, target_s, d_kappa, dx, dz, ds, dtau, dkappa, false, 0.0)) {
        if (switch_to_generic("the condensed corrector was not finite", iter)) continue;
        status = Status::NumericalError;
        break;
      }
      // Gondzio's multiple centrality correctors (Settings::centrality_correctors): each one more
      // solve with this iteration's factor. Aim at a step longer by centrality_step_increase:
      // at the trial point (s, z, tau, kappa) + alpha_t (ds, dz, dtau, dkappa) the scaled
      // complementarity (W^-T s_t) o (W z_t) and tau_t kappa_t are pulled into
      // [beta_min, beta_max] sigma mu (eigenvalues, centrality_correction), the direction is
      // recomputed with that added to its complementarity target (the Newton system is linear
      // in the targets, so this is the corrector plus the correction's own direction), and kept
      // only if its step grows by at least kCorrectorAcceptance x the increase.
      // Not clamped at 1: with no corrector, alpha = min(1, fraction x the largest step) as
      // before the correctors came in (a largest step beyond 1 / fraction gives a full step).
      double alpha_max = max_step(ds, dz, dtau, dkappa);
      for (int k = 0; k < settings_.centrality_correctors && alpha_max < 1.0; ++k) {
        const double alpha_t = std::min(1.0, alpha_max + settings_.centrality_step_increase);
        const double mu_t = sigma * mu;
        cones_.mul_winvt(ds, ws);
        cones_.mul_w(dz, wz);
        detail::parallel_assign(ws, lam + alpha_t * ws);
        detail::parallel_assign(wz, lam + alpha_t * wz);
        cones_.circ(ws, wz, cc_u_);
        const double lo = kCorrectorBetaMin * mu_t, hi = kCorrectorBetaMax * mu_t;
        const double worst = detail::centrality_correction(cones_, cc_u_, lo, hi, cc_t_);
        const double tk = detail::centrality_clip(
            (tau + alpha_t * dtau) * (kappa + alpha_t * dkappa), lo, hi);
        if (worst == 0 && tk == 0) break;  // the trial point is already in the band
        detail::parallel_assign(cc_target_, target_s - cc_t_);
        const double d_kappa_c = d_kappa - tk;
        double dtau_c = 0, dkappa_c = 0;
        ++corrector_solves_;
        if (!direction(1 - sigma, cc_target_, d_kappa_c, cc_dx_, cc_dz_, cc_ds_, dtau_c, dkappa_c,
                       false, 0.0))
          break;  // keep the Mehrotra direction
        const double alpha_c = max_step(cc_ds_, cc_dz_, dtau_c, dkappa_c);
        if (!(alpha_c >= alpha_max + kCorrectorAcceptance * (alpha_t - alpha_max))) break;
        ++correctors_accepted_;
        dx.swap(cc_dx_);
        dz.swap(cc_dz_);
        ds.swap(cc_ds_);
        target_s.swap(cc_target_);
        dtau = dtau_c;
        dkappa = dkappa_c;
        d_kappa = d_kappa_c;
        alpha_max = alpha_c;
      }
      const double alpha = std::min(1.0, settings_.max_step_fraction * alpha_max);
      last_step = alpha;
      // Stall detector of the condensed path (Automatic only): refined solves that stay
      // inaccurate for kStallIterations iterations in a row switch to the generic path.
      stalled_iterations_ = iteration_residual_ > kStallResidual ? stalled_iterations_ + 1 : 0;
      if (settings_.verbose)
        std::printf("%3d  pobj %+.8e  dobj %+.8e  pres %.2e  dres %.2e  gap %.2e  mu %.2e  "
                    "sigma %.2e  step %.3f\n",
                    iter, info.primal_objective, info.dual_objective, info.primal_residual,
                    info.dual_residual, info.gap, mu, sigma, alpha);
      detail::parallel_assign(x, x + alpha * dx);
      detail::parallel_assign(z, z + alpha * dz);
      detail::parallel_assign(s, s + alpha * ds);
      tau += alpha * dtau;
      kappa += alpha * dkappa;
      if (!(detail::parallel_all_finite(x) && detail::parallel_all_finite(z) &&
            detail::parallel_all_finite(s) && std::isfinite(tau) &&
            std::isfinite(kappa))) {
        status = Status::NumericalError;
        break;
      }
    }
    if (status == Status::Unsolved || status == Status::MaxIterations ||
        status == Status::NumericalError || status == Status::InsufficientProgress ||
        status == Status::MaxTime) {
      if (best.iteration >= 0) {
        const Status reduced = check_termination(best.x, best.s, best.z, best.tau, best.kappa,
                                                 info, true);
        if (reduced == Status::AlmostSolved || status == Status::Unsolved) {
          x = best.x;
          s = best.s;
          z = best.z;
          tau = best.tau;
          kappa = best.kappa;
          status = reduced == Status::Unsolved ? Status::InsufficientProgress : reduced;
        }
      }
      if (status == Status::Unsolved) status = Status::InsufficientProgress;
    }
    info.iterations = iter;
    info.status = status;
    unscale(x, s, z, tau, status, sol);
    record_times(info, timer);
    return sol;
  }

  const Settings& settings() const { return settings_; }  ///< as given

 private:
  // H = I on cone rows, 0 on zero-cone rows: solve [P A'; A -H][x; z] = [-q; b], then
  // s = -z on cone rows, both shifted into the interior (Clarabel-like start).
  bool initialize(Vector& x, Vector& s, Vector& z) {
    cones_.set_identity_scaling();
    // The start is shifted into the interior afterwards; the iterations compute their residuals
    // exactly, so the starting solve needs no more accuracy than an early iteration (mu ~ 1).
    // Without a cone of positive degree (only equality rows: an elastic step) this solve is the
    // answer itself, so it is refined to the absolute floor.
    refine_progress_tol_ =
        cones_.degree() > 0 ? settings_.iterative_refinement_progress_fraction : 0.0;
    if (!factor()) return false;
    if (!kkt_solve(-qs_, bs_, x, z)) return false;
    s = -z;
    cones_.shift_to_interior(s, true);
    cones_.shift_to_interior(z, false);
    return s.allFinite() && z.allFinite();
  }

  // Refined relative KKT residual above which an iteration counts as stalled, and how many such
  // iterations in a row make Automatic leave the condensed path. 1e-6: the refined residual of a
  // healthy condensed solve is 1e-9 or better relative to its right-hand side (docs/performance.md);
  // above 1e-6 the directions cannot reach the default 1e-8 tolerances.
  static constexpr double kStallResidual = 1e-6;
  static constexpr int kStallIterations = 3;
  // Relative KKT residual to which the constant system's (x2, z2) is refined. Unrefined, late
  // condensed solves can be 10% off (tests/conic/condensed.test.cpp, P_e = 0), and x2 is the
  // bordered refinement's preconditioner: it then stalls. 1e-2 sufficed on the tests and the
  // PFEM step (same iterates as refining x2 fully); 1e-4 keeps a margin and costs no sweep there.
  static constexpr double kPartReltol = 1e-4;
  // Relative bordered residual to which the predictor (affine) direction is refined. It only
  // sets the centring sigma (through its step length) and the corrector's second-order term;
  // the step itself is the corrector, refined to the full tolerance against its own right-hand
  // side. An error of 1e-8 changes sigma = (1 - alpha_a)^3 by far less than its own
  // heuristic slack, and saves the late predictors' sweeps (their raw residual is 1e-12 - 1e-9).
  static constexpr double kPredictorReltol = 1e-8;
  // Relative bordered residual above which a direction that missed its refinement tolerance is
  // also computed from separately refined parts (embedded_solve). Below 1e-8 (the default
  // tolerances) the direction is as good as the stopping test can tell; the PFEM step's late
  // directions stall at 1e-11 - 1e-9 and need no second pass, an inaccurate backend (tests:
  // HalvingBackend, 1e-1) or the generic factor near the optimum does.
  static constexpr double kDirectionFallbackResidual = 1e-8;
  // Gondzio's band and acceptance test (Colombo & Gondzio 2008's values): products within
  // [0.1, 10] x the target sigma mu are left alone; a corrected direction is kept if its step
  // grows by at least a tenth of the increase aimed at.
  static constexpr double kCorrectorBetaMin = 0.1;
  static constexpr double kCorrectorBetaMax = 10.0;
  static constexpr double kCorrectorAcceptance = 0.1;

  std::string kkt_method_name() const {
    const std::string condensed = std::string("condensed/") + Backend::name;
    if (kkt_fallbacks_ > 0) return condensed + " -> generic";
    return use_condensed_ ? condensed : "generic";
  }

  // KktMethod::Automatic only: continue the solve from the current iterate with the generic KKT
  // path (any problem, no backend). The generic pattern and symbolic analysis are built here, once.
  // Returns false when no switch is possible (already generic, or Condensed was asked for).
  bool switch_to_generic(const char* why, int iteration) {
    if (!use_condensed_ || !may_fall_back_) return false;
    if (settings_.verbose)
      std::printf("coneflow ipm: %s at iteration %d: switching to the generic KKT path\n", why,
                  iteration);
    generic_ = std::make_unique<detail::GenericKkt>();
    generic_->setup(Ps_, As_, cones_);
    use_condensed_ = false;
    ++kkt_fallbacks_;
    fallback_iteration_ = iteration;
    stalled_iterations_ = 0;
    return true;
  }

  bool factor() {
    Timer t;
    bool ok = false;
    double delta = delta_;
    for (int attempt = 0; attempt < 4 && !ok; ++attempt, delta *= 100) {
      ok = use_condensed_ ? condensed_->factor(cones_, delta) : generic_->factor(cones_, delta);
      ++factorizations_;
    }
    current_delta_ = delta / 100;
    if (!use_condensed_) generic_factor_s_ += t.seconds();
    return ok;
  }

  // Solves the unregularised K [x; z] = [bx; bz] with the regularised factor plus refinement
  // (tolerance at least part_rel |rhs|: the constant system's looser one).
  // A sweep is made only while it pays: the residual is above tolerance and the last sweep cut
  // it by at least iterative_refinement_stop_ratio. Work vectors are members (no allocation).
  // With `have_solve`, x and z already hold the factor's solve (refinement only).
  bool kkt_solve(const Vector& bx, const Vector& bz, Vector& x, Vector& z, double part_rel = 0,
                 bool have_solve = false) {
    if (!have_solve) {
      raw_solve(bx, bz, x, z);
      ++kkt_solves_;
    }
    if (settings_.iterative_refinement_enable) {
      const double norm_b = std::max(detail::inf_norm(bx), detail::inf_norm(bz));
      const double tol = std::max({settings_.iterative_refinement_abstol +
                                      settings_.iterative_refinement_reltol * norm_b,
                                  refine_progress_tol_, part_rel * norm_b});
      double err = kkt_residual(bx, bz, x, z, ref_ex_, ref_ez_);
      const double err0 = err;
      const long sweeps0 = refinement_sweeps_;
      err = refinement_sweeps(x, z, err, tol, [&] {
        detail::parallel_assign(ref_x_, x + ref_cx_);
        detail::parallel_assign(ref_z_, z + ref_cz_);
        return kkt_residual(bx, bz, ref_x_, ref_z_, ref_ex2_, ref_ez2_);
      }, [] {});
      if (settings_.verbose)
        std::printf("    kkt solve: |rhs| %.2e, |residual| %.2e -> %.2e in %ld sweeps\n", norm_b,
                    err0, err, refinement_sweeps_ - sweeps0);
      // Only a solve that missed its own tolerance can stall (early tolerances exceed 1e-6).
      if (!(err <= tol)) {
        const double relative = std::isfinite(err) ? err / std::max(1.0, norm_b) : 1.0;
        iteration_residual_ = std::max(iteration_residual_, relative);
      }
    }
    return detail::parallel_all_finite(x) && detail::parallel_all_finite(z);
  }

  // The refinement loop of kkt_solve and embedded_solve (D19). Starts from (x, z) with residual
  // (ref_ex_, ref_ez_) of size err; each sweep solves for the correction (ref_cx_, ref_cz_),
  // `candidate` forms the corrected iterate in (ref_x_, ref_z_) with its residual in
  // (ref_ex2_, ref_ez2_) and returns its size. A candidate is taken (swapped in, `accept` run for
  // the caller's scalars) only if it is better; the loop ends at the tolerance, after a worse
  // sweep, or once a sweep cut the residual by less than iterative_refinement_stop_ratio.
  // Returns the final residual size.
  template <class Candidate, class Accept>
  double refinement_sweeps(Vector& x, Vector& z, double err, double tol, Candidate&& candidate,
                           Accept&& accept) {
    for (int it = 0; it < settings_.iterative_refinement_max_iter; ++it) {
      if (!std::isfinite(err) || err <= tol) break;
      raw_solve(ref_ex_, ref_ez_, ref_cx_, ref_cz_);
      ++refinement_sweeps_;
      const double next = candidate();
      if (!(next < err)) break;  // the sweep made it worse: keep the previous solution
      x.swap(ref_x_);
      z.swap(ref_z_);
      accept();
      ref_ex_.swap(ref_ex2_);
      ref_ez_.swap(ref_ez2_);
      const bool stalled = next * settings_.iterative_refinement_stop_ratio > err;
      err = next;
      if (stalled) break;
    }
    return err;
  }

  // The Newton system of the embedding with ds, dkappa eliminated (K = [P A'; A -H], unregularised):
  //   K [dx; dz] + dtau [q; -b] = [bx; bz],   q2'dx + b'dz + c_tau dtau = rhs_tau.
  // One solve with the regularised factor gives (x1, z1) = K^{-1}[bx; bz], then dtau from the
  // tau row and d = x1 + dtau x2. Iterative refinement runs on this whole bordered system, with
  // the same elimination as its approximate inverse: one KKT solve per sweep, for the direction
  // the step takes, instead of one refinement per part (x1 and x2). Tolerance and stopping rule
  // as in kkt_solve. Work vectors are members (no allocation).
  // With `have_raw`, dir_x1_, dir_z1_ already hold the factor's solve of [bx; bz].
  bool embedded_solve(const Vector& bx, const Vector& bz, double rhs_tau, const Vector& xi,
                      const Vector& q2, Vector& x2, Vector& z2, Vector& dx, Vector& dz,
                      double& dtau, bool have_raw = false, double part_rel = 0) {
    const double denom = tau_row_.denom;
    if (!have_raw) {
      raw_solve(bx, bz, dir_x1_, dir_z1_);
      ++kkt_solves_;
    }
    dtau = (rhs_tau - q2.dot(dir_x1_) - bs_.dot(dir_z1_)) / denom;
    detail::parallel_assign(dx, dir_x1_ + dtau * x2);
    detail::parallel_assign(dz, dir_z1_ + dtau * z2);
    if (settings_.iterative_refinement_enable) {
      const double norm_b = std::max({detail::inf_norm(bx), detail::inf_norm(bz), std::abs(rhs_tau),
                                      std::abs(dtau) * std::max(norm_qs_, norm_bs_)});
      const double tol = std::max({settings_.iterative_refinement_abstol +
                                       settings_.iterative_refinement_reltol * norm_b,
                                   refine_progress_tol_, part_rel * norm_b});
      double et = 0;
      double err = embedded_residual(bx, bz, rhs_tau, q2, dx, dz, dtau, ref_ex_, ref_ez_, et);
      const double err0 = err;
      const long sweeps0 = refinement_sweeps_;
      double next_tau = 0, next_et = 0;
      err = refinement_sweeps(dx, dz, err, tol, [&] {
        const double ctau = (et - q2.dot(ref_cx_) - bs_.dot(ref_cz_)) / tau_row_.denom_factor;
        detail::parallel_assign(ref_x_, dx + ref_cx_ + ctau * x2);
        detail::parallel_assign(ref_z_, dz + ref_cz_ + ctau * z2);
        next_tau = dtau + ctau;
        return embedded_residual(bx, bz, rhs_tau, q2, ref_x_, ref_z_, next_tau, ref_ex2_,
                                 ref_ez2_, next_et);
      }, [&] {
        dtau = next_tau;
        et = next_et;
      });
      if (settings_.verbose)
        std::printf("    direction: |rhs| %.2e, |residual| %.2e -> %.2e in %ld sweeps\n", norm_b,
                    err0, err, refinement_sweeps_ - sweeps0);
      if (!(err <= tol) &&
          !(err <= kDirectionFallbackResidual * std::max(1.0, norm_b))) {
        // The bordered refinement converges at the factor's accuracy times the amplification
        // |x2| |(q2, b)| / |denom| of the tau row, which grows as the complement shrinks late in
        // a solve or when the factor is poor (generic path near the optimum, an inaccurate
        // backend). When it misses its tolerance: the parts refined on their own as well (x2
        // fully, once per iteration; the KKT rows' refinement does not see the amplification),
        // combined, and the better of the two directions (bordered residual) is kept.
        if (!tau_row_.x2_refined) {
          if (!kkt_solve(mq_, bs_, x2, z2, 0.0, true)) return false;
          tau_row_.x2_refined = true;
          update_tau_row(xi, q2, x2, z2);
        }
        if (!kkt_solve(bx, bz, dir_x1_, dir_z1_, 0.0, true)) return false;
        const double t2 = (rhs_tau - q2.dot(dir_x1_) - bs_.dot(dir_z1_)) / tau_row_.denom;
        detail::parallel_assign(ref_x_, dir_x1_ + t2 * x2);
        detail::parallel_assign(ref_z_, dir_z1_ + t2 * z2);
        double et2 = 0;
        const double err2 = embedded_residual(bx, bz, rhs_tau, q2, ref_x_, ref_z_, t2, ref_ex2_,
                                              ref_ez2_, et2);
        if (!(err2 >= err)) {
          dx.swap(ref_x_);
          dz.swap(ref_z_);
          dtau = t2;
        }
        ++direction_fallbacks_;
      }
    }
    return detail::parallel_all_finite(dx) && detail::parallel_all_finite(dz) &&
           std::isfinite(dtau);
  }

  // The tau row's Schur complement, stable form (denom) and the factor's (denom_factor), from
  // the current x2. denom_factor: a sweep must apply the inverse of the regularised bordered
  // matrix, else the mismatch (large relative to a small complement late in the solve) stalls
  // the refinement.
  void update_tau_row(const Vector& xi, const Vector& q2, const Vector& x2, const Vector& z2) {
    detail::parallel_assign(tr_xi_x2_, xi - x2);
    tr_p_.noalias() = Ps_.transpose() * tr_xi_x2_;
    cones_.mul_w(z2, tr_w_);
    tau_row_.denom = -tr_xi_x2_.dot(tr_p_) - tr_w_.squaredNorm() - tau_row_.kappa_over_tau;
    tau_row_.denom_factor = tau_row_.c_tau + q2.dot(x2) + bs_.dot(z2);
    if (!(tau_row_.denom_factor < 0)) tau_row_.denom_factor = tau_row_.denom;
  }

  // Residual of the bordered system of embedded_solve: (ex, ez) on the K rows, et on the tau
  // row; returns max(|ex|, |ez|, |et|).
  double embedded_residual(const Vector& bx, const Vector& bz, double rhs_tau, const Vector& q2,
                           const Vector& dx, const Vector& dz, double dtau, Vector& ex, Vector& ez,
                           double& et) {
    const double err = kkt_rows_residual(bx, bz, dx, dz, ex, ez, dtau);
    et = rhs_tau - q2.dot(dx) - bs_.dot(dz) - tau_row_.c_tau * dtau;
    if (std::isnan(et)) return et;  // std::max would drop it
    return std::isnan(err) ? err : std::max(err, std::abs(et));
  }

  // One solve with the current (regularised) factor; the generic path's time is counted here,
  // the condensed path counts its own (Info::kkt_solve_time_s: these solves only).
  void raw_solve(const Vector& bx, const Vector& bz, Vector& x, Vector& z) {
    if (use_condensed_) {
      condensed_->solve(bx, bz, x, z);
    } else {
      Timer t;
      generic_->solve(bx, bz, x, z);
      generic_solve_s_ += t.seconds();
    }
  }

  // Two independent solves with the current factor: one pass of the condensed path over its
  // blocks (CondensedKkt's two-column solve), two solves on the generic path.
  void raw_solve_pair(const Vector& bx0, const Vector& bz0, Vector& x0, Vector& z0,
                      const Vector& bx1, const Vector& bz1, Vector& x1, Vector& z1) {
    if (use_condensed_) {
      condensed_->solve(bx0, bz0, x0, z0, bx1, bz1, x1, z1);
    } else {
      raw_solve(bx0, bz0, x0, z0);
      raw_solve(bx1, bz1, x1, z1);
    }
  }

  // A direction's K-row right-hand side for targets (eta, d_s): t = lambda \ d_s, t2 = W't,
  // dir_bx_ = -eta rx, dir_bz_ = t2 - eta rz.
  void direction_rhs(double eta, const Vector& d_s, const Vector& rx, const Vector& rz, Vector& t,
                     Vector& t2) {
    cones_.lambda_inv_circ(d_s, t);   // lambda \ d_s
    cones_.mul_wt(t, t2);             // W'(lambda \ d_s)
    detail::parallel_assign(dir_bx_, -eta * rx);
    detail::parallel_assign(dir_bz_, t2 - eta * rz);
  }

  // e = b - K [x; z] with K = [P A'; A -H] unregularised; returns max(|ex|, |ez|).
  double kkt_residual(const Vector& bx, const Vector& bz, const Vector& x, const Vector& z,
                      Vector& ex, Vector& ez) {
    return kkt_rows_residual(bx, bz, x, z, ex, ez, 0.0);
  }

  // The K rows of the residuals above, with the tau column's terms when dtau != 0:
  //   ex = bx - dtau q - P x - A'z,   ez = bz + dtau b + H z - A x,
  // in one product_pass over A and P (H z before it, cone by cone); returns max(|ex|, |ez|),
  // NaN if either has a NaN. Each entry is formed in the order of the vector expressions it
  // replaces ((bx - dtau q) - P x) - A'z, so the residuals are those of separate Eigen passes.
  double kkt_rows_residual(const Vector& bx, const Vector& bz, const Vector& x, const Vector& z,
                           Vector& ex, Vector& ez, double dtau) {
    const Timer timer;
    cones_.mul_h(z, res_wz_, res_hz_);
    ex.resize(n_);
    ez.resize(m_);
    std::array<detail::MaxAbs, detail::kMaxPassThreads> max_x{}, max_z{};
    const bool border = dtau != 0;
    detail::product_pass<false>(
        As_, &Ps_, x, z, spmv_scratch_,
        [&](int t, Index j, const detail::ColumnProducts& c) {
          const double b = border ? bx[j] - dtau * qs_[j] : bx[j];
          ex[j] = (b - c.px) - c.atz;
          max_x[static_cast<std::size_t>(t)].add(ex[j]);
        },
        [&](int t, Index i, double ax, double) {
          const double b = border ? bz[i] + dtau * bs_[i] : bz[i];
          ez[i] = (b + res_hz_[i]) - ax;
          max_z[static_cast<std::size_t>(t)].add(ez[i]);
        });
    // x, bx, ex and z, bz, H z, ez; mul_h's pass over the cones before it: z in, W z and H z out.
    count_residual_pass(3.0 * n_ + 7.0 * m_);
    detail::MaxAbs all;
    for (std::size_t t = 0; t < max_x.size(); ++t) {
      all.merge(max_x[t]);
      all.merge(max_z[t]);
    }
    residual_s_ += timer.seconds();
    return all.result();
  }

  // Termination tests on the unscaled iterate. With `reduced`, the looser tolerances apply and
  // the 'Almost' statuses are returned.
  Status check_termination(const Vector& xs, const Vector& ss, const Vector& zs, double tau,
                           double kappa, Info& info, bool reduced) {
    const Timer timer;
    // The products of the scaled iterate, kept (prod_*) for the iteration's residuals: Ps xs,
    // As xs, As'zs. Products with the unscaled P and A come from the scaled ones (P = D^-1 Ps
    // D^-1 / c, A = E^-1 As D^-1) on the scaled iterate: P xb = beta/(c tau) D^-1 Ps xs,
    // A xb = beta/tau E^-1 As xs, A'zb = beta/(c tau) D^-1 As'zs; the same for |P|, |A|. All of
    // it, and the sums and norms below, in one product_pass over As and Ps: this runs every
    // iteration, on vectors of the problem's size.
    //
    // Residuals relative to the size of the terms they balance, |A||x| rather than |Ax|: the
    // variables of a finite-element step mix units (stresses in Pa, multipliers in m), so a norm
    // that adds |x| to |q| (Clarabel's) would hide a residual that is large against the physics,
    // and |A||x| keeps rows whose terms cancel exactly (b = 0) from reading as relative noise.
    const double bt = equil_.beta / tau, bct = equil_.beta / (equil_.c * tau);
    const double beta = equil_.beta, beta_c = equil_.beta / equil_.c;
    struct alignas(64) Partial {
      double xPx = 0, qx = 0, bz = 0;  // xb'P xb, q'xb, b'zb
      detail::MaxAbs res_d, norm_d, res_p, norm_p;
    };
    std::array<Partial, detail::kMaxPassThreads> part{};
    prod_px_.resize(n_);
    prod_atz_.resize(n_);
    prod_ax_.resize(m_);
    detail::product_pass<true>(
        As_, &Ps_, xs, zs, spmv_scratch_,
        [&](int t, Index j, const detail::ColumnProducts& c) {
          Partial& p = part[static_cast<std::size_t>(t)];
          prod_px_[j] = c.px;
          prod_atz_[j] = c.atz;
          const double scale = bct * inv_d_[j];
          const double xb = beta * (equil_.D[j] * xs[j]) / tau;
          const double pxb = c.px * scale;
          p.xPx += xb * pxb;
          p.qx += q_[j] * xb;
          p.res_d.add((pxb + c.atz * scale) + q_[j]);
          p.norm_d.add(q_[j]);
          p.norm_d.add(c.abs_px * scale);
          p.norm_d.add(c.abs_atz * scale);
        },
        [&](int t, Index i, double ax, double abs_ax) {
          Partial& p = part[static_cast<std::size_t>(t)];
          prod_ax_[i] = ax;
          const double scale = bt * inv_e_[i];
          const double sb = beta * (ss[i] / equil_.E[i]) / tau;
          const double zb = beta_c * (equil_.E[i] * zs[i]) / tau;
          p.bz += b_[i] * zb;
          p.res_p.add((ax * scale + sb) - b_[i]);
          p.norm_p.add(b_[i]);
          p.norm_p.add(abs_ax * scale);
          p.norm_p.add(sb);
        });
    // xs, D, 1/D, q and the kept P xs, A'zs; zs, ss, E, 1/E, b and the kept A xs.
    count_residual_pass(6.0 * n_ + 6.0 * m_);
    double xPx = 0, qx = 0, bz = 0;
    detail::MaxAbs res_d_max, norm_d_max, res_p_max, norm_p_max;
    for (const Partial& p : part) {  // in thread order: the same sums for the same thread count
      xPx += p.xPx;
      qx += p.qx;
      bz += p.bz;
      res_d_max.merge(p.res_d);
      norm_d_max.merge(p.norm_d);
      res_p_max.merge(p.res_p);
      norm_p_max.merge(p.norm_p);
    }
    const double pobj = 0.5 * xPx + qx;
    const double dobj = -0.5 * xPx - bz;
    const double res_p = res_p_max.result(), res_d = res_d_max.result();
    const double norm_p = std::max(norm_p_max.result(), 1e-300);
    const double norm_d = std::max(norm_d_max.result(), 1e-300);
    residual_s_ += timer.seconds();
    const double gap_abs = std::abs(pobj - dobj);
    const double gap_rel = gap_abs / std::max(1e-300, std::min(std::abs(pobj), std::abs(dobj)));
    info.primal_objective = pobj + constant_;
    info.dual_objective = dobj + constant_;
    info.primal_residual = res_p / norm_p;
    info.dual_residual = res_d / norm_d;
    info.gap = gap_abs / std::max(1.0, std::min(std::abs(pobj), std::abs(dobj)));

    const double tol_feas = reduced ? settings_.reduced_tol_feas : settings_.tol_feas;
    const double tol_gap_abs = reduced ? settings_.reduced_tol_gap_abs : settings_.tol_gap_abs;
    const double tol_gap_rel = reduced ? settings_.reduced_tol_gap_rel : settings_.tol_gap_rel;
    const double tol_inf_abs = reduced ? settings_.reduced_tol_infeas_abs : settings_.tol_infeas_abs;
    const double tol_inf_rel = reduced ? settings_.reduced_tol_infeas_rel : settings_.tol_infeas_rel;
    const double tol_kt = reduced ? settings_.reduced_tol_ktratio : settings_.tol_ktratio;

    if (info.primal_residual <= tol_feas && info.dual_residual <= tol_feas &&
        (gap_abs <= tol_gap_abs || gap_rel <= tol_gap_rel) && kappa / tau <= std::max(1.0, tol_kt))
      return reduced ? Status::AlmostSolved : Status::Solved;

    // Certificates only once tau is small against kappa (the embedding's sign of infeasibility):
    // at the start (tau = kappa = 1) a solvable step in SI units can pass the ratio tests below.
    if (kappa > tau) {
      // The unscaled iterate (not divided by tau): a certificate's scale is its own.
      Vector& x = ct_x_;
      Vector& s = ct_s_;
      Vector& z = ct_z_;
      x = beta * equil_.D.cwiseProduct(xs);
      s = beta * ss.cwiseQuotient(equil_.E);
      z = beta_c * equil_.E.cwiseProduct(zs);
      auto max_abs = [](const auto& expr) { return expr.size() ? expr.abs().maxCoeff() : 0.0; };
      // Primal infeasibility: A'z = 0, b'z < 0.
      const double b_z = b_.dot(z);
      const double z_norm = detail::inf_norm(z);
      if (b_z < 0 && -b_z > tol_inf_abs * std::max(1e-300, z_norm) &&
          max_abs(beta_c * inv_d_.array() * prod_atz_.array()) <= -tol_inf_rel * b_z)
        return reduced ? Status::AlmostPrimalInfeasible : Status::PrimalInfeasible;
      // Dual infeasibility: Px = 0, Ax + s = 0, q'x < 0.
      const double q_x = q_.dot(x);
      const double x_norm = detail::inf_norm(x);
      if (q_x < 0 && -q_x > tol_inf_abs * std::max(1e-300, x_norm) &&
          max_abs(beta_c * inv_d_.array() * prod_px_.array()) <= -tol_inf_rel * q_x &&
          max_abs(beta * inv_e_.array() * prod_ax_.array() + s.array()) <= -tol_inf_rel * q_x)
        return reduced ? Status::AlmostDualInfeasible : Status::DualInfeasible;
    }
    return Status::Unsolved;
  }

  void unscale(const Vector& xs, const Vector& ss, const Vector& zs, double tau, Status status,
               Solution& sol) {
    const bool certificate = status == Status::PrimalInfeasible ||
                             status == Status::DualInfeasible ||
                             status == Status::AlmostPrimalInfeasible ||
                             status == Status::AlmostDualInfeasible;
    const double scale = certificate ? 1.0 : 1.0 / tau;
    sol.x = equil_.unscale_x(xs) * scale;
    sol.s = equil_.unscale_s(ss) * scale;
    sol.z = equil_.unscale_z(zs) * scale;
    if (certificate) {
      // Normalise certificates so that the decisive inner product is -1.
      if (status == Status::PrimalInfeasible || status == Status::AlmostPrimalInfeasible) {
        const double bz = -b_.dot(sol.z);
        if (bz > 0) sol.z /= bz;
      } else {
        const double qx = -q_.dot(sol.x);
        if (qx > 0) {
          sol.x /= qx;
          sol.s /= qx;
        }
      }
    }
    detail::rotate_cone_rows(user_cones_, sol.s);
    detail::rotate_cone_rows(user_cones_, sol.z);
  }

  Solution& fail(Solution& sol, Status status, const Timer& timer) {
    sol.info.status = status;
    sol.x = Vector::Zero(n_);
    sol.s = Vector::Zero(m_);
    sol.z = Vector::Zero(m_);
    record_times(sol.info, timer);
    return sol;
  }

  // Adds one product_pass's bytes to residual_bytes_: A and P (values, row indices, column
  // starts) and `vectors` doubles of vectors (Info::residual_bytes).
  void count_residual_pass(double vectors) {
    auto matrix = [](const SparseMatrix& M) {
      return static_cast<double>(M.nonZeros()) * (sizeof(double) + sizeof(Index)) +
             static_cast<double>(M.outerSize() + 1) * sizeof(Index);
    };
    residual_bytes_ += matrix(As_) + matrix(Ps_) + vectors * sizeof(double);
  }

  void record_times(Info& info, const Timer& timer) {
    info.solve_time_s = timer.seconds();
    info.setup_time_s = setup_s_;
    info.factorizations = factorizations_;
    info.kkt_solves = static_cast<int>(kkt_solves_);
    info.refinement_sweeps = static_cast<int>(refinement_sweeps_);
    info.corrector_solves = corrector_solves_;
    info.correctors_accepted = correctors_accepted_;
    info.kkt_fallbacks = kkt_fallbacks_;
    info.kkt_fallback_iteration = fallback_iteration_;
    info.kkt_method = kkt_method_name();
    info.triangular_solve = condensed_ ? condensed_->triangular_solve_report() : std::string();
    info.condensed_block_bytes = condensed_ ? condensed_->block_bytes() : 0;
    // After a fall-back both paths have run: their times add up.
    info.assemble_time_s = condensed_ ? condensed_->assemble_seconds() : 0.0;
    info.factor_time_s = (condensed_ ? condensed_->factor_seconds() : 0.0) + generic_factor_s_;
    info.kkt_solve_time_s = (condensed_ ? condensed_->solve_seconds() : 0.0) + generic_solve_s_;
    info.kkt_triangular_time_s = condensed_ ? condensed_->triangular_seconds() : 0.0;
    info.residual_time_s = residual_s_;
    info.residual_bytes = residual_bytes_;
    if (condensed_) {
      info.block_pass_bytes = condensed_->traffic().blocks;
      info.triangular_bytes = condensed_->traffic().triangular;
    }
  }

  Settings settings_;
  Index n_ = 0, m_ = 0;
  std::vector<ConeSpec> user_cones_, cones_spec_;
  SparseMatrix Ps_, As_;  // the equilibrated P (full symmetric) and A; no unscaled copies
  Vector inv_d_, inv_e_;  // 1 / equil_.D, 1 / equil_.E (check_termination)
  Vector spmv_scratch_;  // product_pass's per-thread slices of A x (grown once)
  // Products of the iterate of the last check_termination (scaled space), reused by the loop.
  Vector prod_px_, prod_ax_, prod_atz_;

  Vector q_, b_, qs_, bs_;
  double constant_ = 0;
  detail::Equilibration equil_;
  detail::ConeProduct cones_;
  bool use_condensed_ = false;
  bool may_fall_back_ = false;      // Automatic with a BlockStructure: condensed, generic if it stalls
  int kkt_fallbacks_ = 0, fallback_iteration_ = -1, stalled_iterations_ = 0;
  double iteration_residual_ = 0;   // worst refined relative KKT residual of this iteration
  std::unique_ptr<detail::CondensedKkt<Backend>> condensed_;
  std::unique_ptr<detail::GenericKkt> generic_;
  double delta_ = 1e-8, current_delta_ = 1e-8;
  double refine_progress_tol_ = 0;  // this iteration's refinement tolerance from mu, residuals
  double setup_s_ = 0, generic_factor_s_ = 0, generic_solve_s_ = 0;
  double residual_s_ = 0;  // kkt_rows_residual and check_termination (Info::residual_time_s)
  double residual_bytes_ = 0;  // their passes' bytes (Info::residual_bytes)
  // Constructor phases in order (validate, copies, structure check, equilibrate, kkt setup),
  // for the verbose report.
  double setup_phase_s_[5] = {0, 0, 0, 0, 0};
  int factorizations_ = 0;
  long kkt_solves_ = 0, refinement_sweeps_ = 0;
  int corrector_solves_ = 0, correctors_accepted_ = 0;  // Info::corrector_solves, correctors_accepted
  Vector cc_u_, cc_t_, cc_target_, cc_dx_, cc_dz_, cc_ds_;  // the centrality correctors' work
  Vector ct_x_, ct_s_, ct_z_;  // check_termination: the unscaled iterate (certificates only)
  Vector ref_ex_, ref_ez_, ref_ex2_, ref_ez2_, ref_cx_, ref_cz_, ref_x_, ref_z_, res_wz_, res_hz_;
  Vector mq_, dir_bx_, dir_bz_;  // -q (scaled) and a direction's K-row right-hand side
  double norm_qs_ = 0, norm_bs_ = 0;  // |qs|_inf, |bs|_inf (embedded_solve's tolerance)
  Vector dir_x1_, dir_z1_;       // a direction's part K^{-1} [bx; bz]
  Vector tr_xi_x2_, tr_p_, tr_w_;
  long direction_fallbacks_ = 0; // directions whose bordered refinement missed its tolerance
  struct TauRow {
    double c_tau = 0, denom = -1, denom_factor = -1;  // see solve(): the tau row's coefficient,
                                                      // its Schur complement, stable and regularised
    double kappa_over_tau = 1;
    bool x2_refined = false;  // x2 refined to the absolute floor this iteration (a fall-back)
  } tau_row_;
};

/// Solves `problem` with the interior-point method; see InteriorPointSolver.
template <class Backend = backend::Default>
Solution solve(const ConicProblem& problem, const Settings& settings = {}) {
  InteriorPointSolver<Backend> solver(problem, settings);
  return solver.solve();
}

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_CONIC_INTERIOR_POINT_HPP
// ---- end coneflow/conic/interior_point.hpp ----
// END generated include list
#endif  // CONEFLOW_SINGLE_CONEFLOW_SOLVER_HPP
// ---- end coneflow/solver.hpp ----
