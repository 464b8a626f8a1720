// SPDX-License-Identifier: GPL-3.0-or-later
// coneflow 0.1.0: single-header distribution of coneflow/fem.hpp.
// Copyright the coneflow authors; GNU General Public License version 3 or later (LICENSE).
//
// GENERATED FILE, DO NOT EDIT. Made by tools/amalgamate.py from include/coneflow/
// fem.hpp and the 77 headers it reaches; edit those and rerun the script.
// Needs Eigen 3.4 (no CGAL) on the include path.
// The opt-in backends (coneflow/backends/*.hpp) are not part of it.
#pragma once

// ---- begin coneflow/fem.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_FEM_HPP
#define CONEFLOW_SINGLE_CONEFLOW_FEM_HPP
/// @file
/// The finite elements: everything of coneflow/solver.hpp plus tetrahedral meshes and
/// readers (mesh/), the yield cones (material/) and the Hellinger-Reissner step with its
/// incremental solver, loads, supports and contact (fem/). Needs Eigen 3.4 only (no CGAL).
///
/// The list below is maintained by tools/update_umbrella.py and checked in CI; the amalgamated
/// single_include/coneflow/fem.hpp is generated from this file by tools/amalgamate.py.

// BEGIN generated include list (tools/update_umbrella.py)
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

// mesh
// ---- begin coneflow/mesh/boundary_faces.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_MESH_BOUNDARY_FACES_HPP
#define CONEFLOW_SINGLE_CONEFLOW_MESH_BOUNDARY_FACES_HPP
/// @file
/// Extraction of the boundary triangles (faces that belong to exactly one tetrahedron).

#include <algorithm>
#include <array>
#include <map>
#include <vector>

// ---- begin coneflow/mesh/tetra_mesh.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_MESH_TETRA_MESH_HPP
#define CONEFLOW_SINGLE_CONEFLOW_MESH_TETRA_MESH_HPP
/// @file
/// The tetrahedral mesh container of coneflow, its validation, volumes and orientation fix.

#include <array>
#include <cmath>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>  // cross(): declared in Core, defined here


namespace coneflow {

/// A linear tetrahedral mesh: vertex coordinates, 4 vertex indices per tetrahedron, optional
/// region tags per tetrahedron and optional tagged boundary triangles.
///
/// A valid mesh has positively oriented tetrahedra (signed volume > 0, the reference order
/// 0 (0,0,0), 1 (1,0,0), 2 (0,1,0), 3 (0,0,1)). Quadratic (P2) nodes are not stored: they sit
/// at edge midpoints and are numbered by p2_numbering().
struct TetraMesh {
  /// N x 3 vertex coordinates [m].
  Eigen::Matrix<Scalar, Eigen::Dynamic, 3> vertices;
  /// Vertex indices (0-based) of each tetrahedron.
  std::vector<std::array<Index, 4>> tetrahedra;
  /// Optional region (material) tag per tetrahedron: empty, or one per tetrahedron.
  std::vector<Index> tetrahedron_tags;
  /// Optional tagged boundary triangles (vertex indices); orientation not significant.
  std::vector<std::array<Index, 3>> boundary_faces;
  /// Tag of each boundary face: one per entry of boundary_faces.
  std::vector<Index> boundary_tags;

  Index num_vertices() const { return static_cast<Index>(vertices.rows()); }  ///< vertices
  Index num_tetrahedra() const { return static_cast<Index>(tetrahedra.size()); }  ///< elements

  /// Vertex coordinates of tetrahedron t, row i = vertex i (4 x 3) [m].
  Eigen::Matrix<double, 4, 3> tet_vertices(Index t) const {
    Eigen::Matrix<double, 4, 3> x;
    for (int i = 0; i < 4; ++i) x.row(i) = vertices.row(tetrahedra[static_cast<std::size_t>(t)][i]);
    return x;
  }

  /// Checks finiteness of coordinates, index ranges, repeated vertices in a tetrahedron and the
  /// sizes of the tag arrays; throws Error naming the first offending entry.
  void validate() const {
    for (Index v = 0; v < num_vertices(); ++v)
      if (!vertices.row(v).allFinite())
        throw Error(detail::concat("TetraMesh.vertices row ", v, " = (", vertices.row(v),
                                   "): coordinates must be finite"));
    const Index n = num_vertices();
    for (std::size_t t = 0; t < tetrahedra.size(); ++t) {
      const auto& tet = tetrahedra[t];
      for (int i = 0; i < 4; ++i) {
        if (tet[i] < 0 || tet[i] >= n)
          throw Error(detail::concat("TetraMesh.tetrahedra[", t, "][", i, "] = ", tet[i],
                                     ": vertex indices must be in 0..", n - 1));
        for (int j = 0; j < i; ++j)
          if (tet[i] == tet[j])
            throw Error(detail::concat("TetraMesh.tetrahedra[", t, "] repeats vertex ", tet[i]));
      }
    }
    if (!tetrahedron_tags.empty() && tetrahedron_tags.size() != tetrahedra.size())
      throw Error(detail::concat("TetraMesh.tetrahedron_tags has ", tetrahedron_tags.size(),
                                 " entries: it must be empty or have one per tetrahedron (",
                                 tetrahedra.size(), ")"));
    if (boundary_tags.size() != boundary_faces.size())
      throw Error(detail::concat("TetraMesh.boundary_tags has ", boundary_tags.size(),
                                 " entries: it must have one per boundary face (",
                                 boundary_faces.size(), ")"));
    for (std::size_t f = 0; f < boundary_faces.size(); ++f)
      for (int i = 0; i < 3; ++i)
        if (boundary_faces[f][i] < 0 || boundary_faces[f][i] >= n)
          throw Error(detail::concat("TetraMesh.boundary_faces[", f, "][", i,
                                     "] = ", boundary_faces[f][i],
                                     ": vertex indices must be in 0..", n - 1));
  }
};

/// Signed volume of the tetrahedron (p0, p1, p2, p3) [m^3]: positive for the reference order.
inline double signed_volume(const Eigen::Vector3d& p0, const Eigen::Vector3d& p1,
                            const Eigen::Vector3d& p2, const Eigen::Vector3d& p3) {
  return (p1 - p0).dot((p2 - p0).cross(p3 - p0)) / 6.0;
}

/// Signed volume of tetrahedron t of the mesh [m^3].
inline double tetra_volume(const TetraMesh& mesh, Index t) {
  const auto& tet = mesh.tetrahedra[static_cast<std::size_t>(t)];
  return signed_volume(mesh.vertices.row(tet[0]).transpose(), mesh.vertices.row(tet[1]).transpose(),
                       mesh.vertices.row(tet[2]).transpose(), mesh.vertices.row(tet[3]).transpose());
}

/// Signed volumes of all tetrahedra [m^3] (negative = inverted).
inline std::vector<double> tetra_volumes(const TetraMesh& mesh) {
  std::vector<double> v(mesh.tetrahedra.size());
  for (std::size_t t = 0; t < v.size(); ++t) v[t] = tetra_volume(mesh, static_cast<Index>(t));
  return v;
}

/// Makes every tetrahedron positively oriented by swapping its vertices 1 and 2 where the signed
/// volume is negative; returns how many were flipped. Zero-volume tetrahedra are left alone
/// (orientation is undefined for them); mesh_quality() reports them.
inline Index fix_orientation(TetraMesh& mesh) {
  Index flipped = 0;
  for (std::size_t t = 0; t < mesh.tetrahedra.size(); ++t)
    if (tetra_volume(mesh, static_cast<Index>(t)) < 0) {
      std::swap(mesh.tetrahedra[t][1], mesh.tetrahedra[t][2]);
      ++flipped;
    }
  return flipped;
}

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_MESH_TETRA_MESH_HPP
// ---- end coneflow/mesh/tetra_mesh.hpp ----

namespace coneflow {

/// Local vertices of face f of a tetrahedron (face f is opposite vertex f), ordered so that
/// (b - a) x (c - a) points outward for a positively oriented tetrahedron. The one face table of
/// coneflow: boundary extraction here and face loads in fem (fem/face_load.hpp) both use it.
inline constexpr std::array<std::array<int, 3>, 4> kTetrahedronFaces = {
    {{{1, 2, 3}}, {{0, 3, 2}}, {{0, 1, 3}}, {{0, 2, 1}}}};

/// One boundary triangle: its vertices in outward orientation (for a positively oriented
/// element), the element it belongs to, its local face in that element (0..3, opposite that
/// local vertex) and its tag (from TetraMesh::boundary_faces/boundary_tags, 0 if untagged).
struct BoundaryFace {
  std::array<Index, 3> vertices{};  ///< mesh vertices, outward orientation
  Index element = -1;  ///< the tetrahedron it belongs to
  int local_face = -1;  ///< 0..3, the face opposite that local vertex
  Index tag = 0;  ///< boundary tag (box side, Gmsh physical group)
};

/// All faces belonging to exactly one tetrahedron, sorted by (element, local face). Throws
/// Error if a face is shared by more than two tetrahedra (non-manifold mesh), naming the face's
/// vertices. Tags come from the mesh's tagged boundary faces matched by vertex set.
inline std::vector<BoundaryFace> extract_boundary_faces(const TetraMesh& mesh) {
  using Key = std::array<Index, 3>;
  auto key_of = [](Key k) {
    std::sort(k.begin(), k.end());
    return k;
  };
  struct Entry {
    Key key;
    Index element;
    int local_face;
    bool operator<(const Entry& o) const {
      return key != o.key ? key < o.key
                          : (element != o.element ? element < o.element : local_face < o.local_face);
    }
  };
  std::vector<Entry> all;
  all.reserve(4 * mesh.tetrahedra.size());
  for (std::size_t t = 0; t < mesh.tetrahedra.size(); ++t)
    for (int f = 0; f < 4; ++f) {
      const auto& lf = kTetrahedronFaces[f];
      const Key k = {mesh.tetrahedra[t][lf[0]], mesh.tetrahedra[t][lf[1]], mesh.tetrahedra[t][lf[2]]};
      all.push_back({key_of(k), static_cast<Index>(t), f});
    }
  std::sort(all.begin(), all.end());
  std::map<Key, Index> tags;
  for (std::size_t f = 0; f < mesh.boundary_faces.size() && f < mesh.boundary_tags.size(); ++f)
    tags[key_of(mesh.boundary_faces[f])] = mesh.boundary_tags[f];
  std::vector<BoundaryFace> out;
  for (std::size_t i = 0; i < all.size();) {
    std::size_t j = i;
    while (j < all.size() && all[j].key == all[i].key) ++j;
    if (j - i > 2)
      throw Error(detail::concat("mesh face (", all[i].key[0], ", ", all[i].key[1], ", ",
                                 all[i].key[2], ") is shared by ", j - i,
                                 " tetrahedra: at most 2 are allowed (non-manifold mesh)"));
    if (j - i == 1) {
      BoundaryFace b;
      b.element = all[i].element;
      b.local_face = all[i].local_face;
      const auto& lf = kTetrahedronFaces[b.local_face];
      for (int k = 0; k < 3; ++k) b.vertices[k] = mesh.tetrahedra[b.element][lf[k]];
      const auto it = tags.find(all[i].key);
      if (it != tags.end()) b.tag = it->second;
      out.push_back(b);
    }
    i = j;
  }
  std::sort(out.begin(), out.end(), [](const BoundaryFace& a, const BoundaryFace& b) {
    return a.element != b.element ? a.element < b.element : a.local_face < b.local_face;
  });
  return out;
}

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_MESH_BOUNDARY_FACES_HPP
// ---- end coneflow/mesh/boundary_faces.hpp ----
// ---- begin coneflow/mesh/box.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_MESH_BOX_HPP
#define CONEFLOW_SINGLE_CONEFLOW_MESH_BOX_HPP
/// @file
/// Structured tetrahedral mesh of a box.

#include <array>
#include <cmath>


namespace coneflow {

/// Boundary tags of box_mesh(): the side of the box a boundary face lies on.
enum BoxSide : Index { kBoxXMin = 1, kBoxXMax = 2, kBoxYMin = 3, kBoxYMax = 4, kBoxZMin = 5, kBoxZMax = 6 };

/// Mesh of the box [lo.x, hi.x] x [lo.y, hi.y] x [lo.z, hi.z] [m] with nx x ny x nz cells, each
/// cube split into 6 tetrahedra around its main diagonal (Kuhn/Freudenthal split, which is
/// conforming across cells because every cube face is cut along the diagonal through its
/// lowest corner). Vertex (i, j, k) has index i + (nx+1) (j + (ny+1) k). All tetrahedra are
/// positively oriented; the boundary faces are filled in and tagged xmin = 1, xmax = 2,
/// ymin = 3, ymax = 4, zmin = 5, zmax = 6 (BoxSide). Throws Error for n < 1, non-finite
/// bounds or hi <= lo.
inline TetraMesh box_mesh(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, Index nx, Index ny,
                          Index nz) {
  const Index n[3] = {nx, ny, nz};
  const char* names[3] = {"nx", "ny", "nz"};
  for (int d = 0; d < 3; ++d) {
    if (n[d] < 1) detail::throw_invalid(std::string("box_mesh ") + names[d], n[d], ">= 1");
    if (!(std::isfinite(lo(d)) && std::isfinite(hi(d)) && hi(d) > lo(d)))
      throw Error(detail::concat("box_mesh bounds [", lo(d), ", ", hi(d), "] in direction ", d,
                                 ": they must be finite with hi > lo"));
  }
  if (static_cast<double>(nx) * ny * nz * 6 > 2e9)
    throw Error(detail::concat("box_mesh with ", nx, " x ", ny, " x ", nz,
                               " cells exceeds the index range"));
  TetraMesh mesh;
  mesh.vertices.resize((nx + 1) * (ny + 1) * (nz + 1), 3);
  auto id = [&](Index i, Index j, Index k) { return i + (nx + 1) * (j + (ny + 1) * k); };
  for (Index k = 0; k <= nz; ++k)
    for (Index j = 0; j <= ny; ++j)
      for (Index i = 0; i <= nx; ++i) {
        // Exact end points (no lo + n h rounding) so side classification below is robust.
        const Index c[3] = {i, j, k};
        for (int d = 0; d < 3; ++d)
          mesh.vertices(id(i, j, k), d) =
              c[d] == n[d] ? hi(d) : lo(d) + (hi(d) - lo(d)) * static_cast<double>(c[d]) / n[d];
      }
  static constexpr int perms[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2},
                                      {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  mesh.tetrahedra.reserve(static_cast<std::size_t>(6 * nx * ny * nz));
  for (Index k = 0; k < nz; ++k)
    for (Index j = 0; j < ny; ++j)
      for (Index i = 0; i < nx; ++i)
        for (const auto& p : perms) {
          // Monotone lattice path from the cell's lowest to its highest corner.
          Index c[3] = {i, j, k};
          std::array<Index, 4> tet{};
          tet[0] = id(c[0], c[1], c[2]);
          for (int s = 0; s < 3; ++s) {
            ++c[p[s]];
            tet[s + 1] = id(c[0], c[1], c[2]);
          }
          // Odd permutations of the axes give negative orientation.
          const bool odd = (p[0] == 0 && p[1] == 2) || (p[0] == 1 && p[1] == 0) ||
                           (p[0] == 2 && p[1] == 1);
          if (odd) std::swap(tet[1], tet[2]);
          mesh.tetrahedra.push_back(tet);
        }
  for (const BoundaryFace& f : extract_boundary_faces(mesh)) {
    Index tag = 0;
    for (int d = 0; d < 3 && tag == 0; ++d) {
      bool at_lo = true, at_hi = true;
      for (Index v : f.vertices) {
        at_lo = at_lo && mesh.vertices(v, d) == lo(d);
        at_hi = at_hi && mesh.vertices(v, d) == hi(d);
      }
      if (at_lo) tag = 2 * d + 1;
      if (at_hi) tag = 2 * d + 2;
    }
    mesh.boundary_faces.push_back(f.vertices);
    mesh.boundary_tags.push_back(tag);
  }
  return mesh;
}

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_MESH_BOX_HPP
// ---- end coneflow/mesh/box.hpp ----
// ---- begin coneflow/mesh/box_shape.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_MESH_BOX_SHAPE_HPP
#define CONEFLOW_SINGLE_CONEFLOW_MESH_BOX_SHAPE_HPP
/// @file
/// A rigid rectangular box (a footing, a plate, a gate) for contact: closest point, outward
/// normal and signed gap in closed form.

#include <cmath>
#include <string>

#include <Eigen/Core>
#include <Eigen/Geometry>

// ---- begin coneflow/mesh/rigid_shape.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_MESH_RIGID_SHAPE_HPP
#define CONEFLOW_SINGLE_CONEFLOW_MESH_RIGID_SHAPE_HPP
/// @file
/// The closed rigid bodies a simulation's material can touch (a box, a cylinder, a triangulated
/// surface), seen through the one query contact needs: for a point, the nearest point of the
/// body's surface, the unit normal there and the signed gap. Pure geometry: which nodes are in
/// contact and what the contact does is decided above (pfem/rigid_wall.hpp, fem/contact.hpp).

#include <string>

#include <Eigen/Core>
#include <Eigen/Geometry>  // cross

namespace coneflow {

/// The answer of RigidShape::closest for a point x: the gap is the signed distance of x from
/// the body's surface, positive outside the body (on the material's side), negative inside;
/// `normal` is the unit outward normal of the surface at `point` (from the body into the
/// material), so that x = point + gap * normal whenever x is off an edge or corner, and moving x
/// by (e - gap) * normal for e >= 0 puts it outside (that is what makes a crossed node
/// recoverable: the normal of a point inside always points the short way out).
struct SurfacePoint {
  double gap = 0;                                    ///< signed distance, > 0 outside [m]
  Eigen::Vector3d point = Eigen::Vector3d::Zero();   ///< nearest surface point [m]
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ(); ///< unit outward normal there [-]
};

/// A rigid body's shape in its position at t = 0 (a motion translates it: see RigidWall).
/// Implementations: BoxShape, CylinderShape (analytic), SurfaceShape (a triangulated closed or
/// open surface). Immutable after construction, so one shape can be shared by several walls
/// and threads.
class RigidShape {
 public:
  virtual ~RigidShape() = default;
  /// The nearest surface point of x [m], its outward normal and x's signed gap.
  virtual SurfacePoint closest(const Eigen::Vector3d& x) const = 0;
  /// A one-line description with every parameter at full precision (part of a run's
  /// configuration string: a resumed run must find the same shape).
  virtual std::string describe() const = 0;
};

namespace detail {
/// A unit vector orthogonal to unit `a`: a pure function of a (the cross product with the
/// coordinate axis least aligned with it), for the degenerate directions of the queries.
inline Eigen::Vector3d any_orthogonal(const Eigen::Vector3d& a) {
  int axis = 0;
  a.cwiseAbs().minCoeff(&axis);
  return a.cross(Eigen::Vector3d::Unit(axis)).normalized();
}
}  // namespace detail

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_MESH_RIGID_SHAPE_HPP
// ---- end coneflow/mesh/rigid_shape.hpp ----

namespace coneflow {

/// A box with centre `center`, orthonormal right-handed axes (the columns of `axes`) and half
/// extents `half_extents` along them [m]; a half extent may be +infinity (a strip footing
/// infinite in y, a wall infinite in depth), at least one must be finite.
///
/// Outside the box the nearest point is the clamp of x into the box in the box's frame, and
/// the normal is the unit direction from it to x: on a face that is the face normal, at an edge
/// or corner it turns continuously between the faces', so a node approaching a corner is pushed
/// the short way round it. Inside, the nearest face (smallest slack) gives the gap (minus the
/// slack) and the normal (that face's), ties going to the first axis: the normal always leads
/// out by the shortest way, which is what lets a crossed node be put back.
class BoxShape final : public RigidShape {
 public:
  /// Throws Error for a non-finite centre, axes that are not orthonormal and right-handed (to
  /// 1e-9) or half extents that are not > 0 (NaN, <= 0) or all infinite.
  BoxShape(const Eigen::Vector3d& center, const Eigen::Vector3d& half_extents,
           const Eigen::Matrix3d& axes = Eigen::Matrix3d::Identity())
      : center_(center), half_(half_extents), axes_(axes) {
    if (!center.allFinite())
      throw Error(detail::concat("BoxShape: center = (", center.transpose(), ") is invalid: finite [m]"));
    for (int i = 0; i < 3; ++i)
      if (!(half_[i] > 0))
        detail::throw_invalid(detail::concat("BoxShape: half_extents[", i, "]"), half_[i],
                              "> 0 (+inf allowed) [m]");
    if (std::isinf(half_[0]) && std::isinf(half_[1]) && std::isinf(half_[2]))
      throw Error("BoxShape: half_extents are all infinite: at least one must be finite");
    if (!axes.allFinite() || !((axes.transpose() * axes - Eigen::Matrix3d::Identity()).norm() <= 1e-9) ||
        !(axes.determinant() > 0))
      throw Error(detail::concat("BoxShape: axes = [", axes, "] are invalid: the columns must be "
                                 "orthonormal and right-handed (to 1e-9)"));
  }

  /// The box's centre [m], axes (columns) and half extents [m].
  const Eigen::Vector3d& center() const { return center_; }
  const Eigen::Matrix3d& axes() const { return axes_; }            ///< orthonormal columns
  const Eigen::Vector3d& half_extents() const { return half_; }    ///< [m], +inf allowed

  SurfacePoint closest(const Eigen::Vector3d& x) const override {
    const Eigen::Vector3d y = axes_.transpose() * (x - center_);  // box frame
    const Eigen::Vector3d q = y.cwiseMax(-half_).cwiseMin(half_);
    SurfacePoint s;
    const Eigen::Vector3d d = y - q;
    const double dist = d.norm();
    if (dist > 0) {  // outside: clamp, normal towards x
      s.gap = dist;
      s.point = center_ + axes_ * q;
      s.normal = axes_ * (d / dist);
      return s;
    }
    int k = -1;  // inside or on the surface: the face with the least slack
    double slack = 0;
    for (int i = 0; i < 3; ++i) {
      const double si = half_[i] - std::abs(y[i]);
      if (k < 0 || si < slack) k = i, slack = si;
    }
    const double side = y[k] >= 0 ? 1.0 : -1.0;
    Eigen::Vector3d p = y;
    p[k] = side * half_[k];
    s.gap = -slack;
    s.point = center_ + axes_ * p;
    s.normal = side * axes_.col(k);
    return s;
  }

  std::string describe() const override {
    return detail::concat("box(c=", center_.transpose(), " h=", half_.transpose(), " R=",
                          Eigen::Map<const Eigen::Matrix<double, 1, 9>>(axes_.data()), ")");
  }

 private:
  Eigen::Vector3d center_, half_;
  Eigen::Matrix3d axes_;
};

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_MESH_BOX_SHAPE_HPP
// ---- end coneflow/mesh/box_shape.hpp ----
// ---- begin coneflow/mesh/cylinder_shape.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_MESH_CYLINDER_SHAPE_HPP
#define CONEFLOW_SINGLE_CONEFLOW_MESH_CYLINDER_SHAPE_HPP
/// @file
/// A rigid capped circular cylinder (a pile, a roller, a pipe) for contact: closest point,
/// outward normal and signed gap in closed form.

#include <cmath>
#include <string>

#include <Eigen/Core>


namespace coneflow {

/// A solid cylinder: axis through `center` along unit `axis`, radius `radius`, extending
/// `half_length` either side of the centre along the axis (flat caps) [m]; half_length may be
/// +infinity (an endless cylinder).
///
/// With z the axial and r the radial coordinate of x: outside, the nearest point is on the
/// mantle (|z| <= half_length), on a cap (r <= radius) or on a rim circle (both exceeded, the
/// normal then the direction from the rim point to x); inside, the nearer of the mantle
/// (slack radius - r) and the nearer cap (slack half_length - |z|), ties to the mantle. On the
/// axis itself the radial direction is a fixed orthogonal of the axis.
class CylinderShape final : public RigidShape {
 public:
  /// Throws Error for a non-finite centre, an axis not of unit length (to 1e-9), a radius not
  /// finite and > 0, or a half length not > 0.
  CylinderShape(const Eigen::Vector3d& center, const Eigen::Vector3d& axis, double radius,
                double half_length)
      : center_(center), axis_(axis), radius_(radius), half_length_(half_length) {
    if (!center.allFinite())
      throw Error(detail::concat("CylinderShape: center = (", center.transpose(), ") is invalid: finite [m]"));
    if (!axis.allFinite() || !(std::abs(axis.norm() - 1) <= 1e-9))
      throw Error(detail::concat("CylinderShape: axis = (", axis.transpose(),
                                 ") is invalid: a finite unit vector (to 1e-9)"));
    if (!(radius > 0 && std::isfinite(radius)))
      detail::throw_invalid("CylinderShape: radius", radius, "finite and > 0 [m]");
    if (!(half_length > 0)) detail::throw_invalid("CylinderShape: half_length", half_length, "> 0 (+inf allowed) [m]");
  }

  SurfacePoint closest(const Eigen::Vector3d& x) const override {
    const Eigen::Vector3d rel = x - center_;
    const double z = axis_.dot(rel);
    const Eigen::Vector3d radial = rel - z * axis_;
    const double r = radial.norm();
    const Eigen::Vector3d u = r > 0 ? Eigen::Vector3d(radial / r) : detail::any_orthogonal(axis_);
    const double zs = z >= 0 ? 1.0 : -1.0;
    const bool beyond_cap = std::abs(z) > half_length_, beyond_mantle = r > radius_;
    SurfacePoint s;
    if (beyond_cap && beyond_mantle) {  // nearest to a rim circle
      s.point = center_ + zs * half_length_ * axis_ + radius_ * u;
      const Eigen::Vector3d d = x - s.point;
      s.gap = d.norm();
      s.normal = d / s.gap;
    } else if (beyond_cap) {
      s.gap = std::abs(z) - half_length_;
      s.normal = zs * axis_;
      s.point = center_ + zs * half_length_ * axis_ + radial;
    } else if (beyond_mantle) {
      s.gap = r - radius_;
      s.normal = u;
      s.point = center_ + z * axis_ + radius_ * u;
    } else {  // inside or on the surface: the nearer of mantle and cap
      const double mantle = radius_ - r, cap = half_length_ - std::abs(z);
      if (cap < mantle) {
        s.gap = -cap;
        s.normal = zs * axis_;
        s.point = center_ + zs * half_length_ * axis_ + radial;
      } else {
        s.gap = -mantle;
        s.normal = u;
        s.point = center_ + z * axis_ + radius_ * u;
      }
    }
    return s;
  }

  std::string describe() const override {
    return detail::concat("cylinder(c=", center_.transpose(), " a=", axis_.transpose(),
                          " r=", radius_, " h=", half_length_, ")");
  }

 private:
  Eigen::Vector3d center_, axis_;
  double radius_, half_length_;
};

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_MESH_CYLINDER_SHAPE_HPP
// ---- end coneflow/mesh/cylinder_shape.hpp ----
// ---- begin coneflow/mesh/gmsh_reader.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_MESH_GMSH_READER_HPP
#define CONEFLOW_SINGLE_CONEFLOW_MESH_GMSH_READER_HPP
/// @file
/// Reader of Gmsh .msh version 4.1 ASCII files (tetrahedral volume meshes with tagged boundary
/// triangles).

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <fstream>
#include <istream>
#include <map>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>


namespace coneflow {

/// Options of read_gmsh().
struct GmshReadOptions {
  /// Inverted tetrahedra (negative volume) are an error by default (they usually mean a broken
  /// export); with true they are reoriented by swapping their vertices 1 and 2.
  bool reorient_inverted = false;
  /// A 10-node tetrahedron's mid-edge node must lie within this distance, relative to the
  /// element's longest edge, of its edge's midpoint (coneflow's P2 elements are straight-sided).
  double midpoint_tolerance = 1e-6;
};

/// What read_gmsh() returns: the mesh plus the Gmsh bookkeeping needed to map results back.
///
/// mesh.tetrahedron_tags holds the first physical tag of each tetrahedron's volume entity (the
/// entity tag if the entity has no physical tag); mesh.boundary_faces/boundary_tags hold the
/// 3- and 6-node triangles with the same rule for surface entities. Only nodes used by
/// tetrahedra become mesh vertices, in file order; 10-node tetrahedra keep their 4 vertices.
struct GmshMesh {
  TetraMesh mesh;  ///< the tetrahedra, their vertices and tagged boundary faces
  /// (dimension, physical tag) -> name, from $PhysicalNames.
  std::map<std::pair<int, int>, std::string> physical_names;
  /// Gmsh node tag of each mesh vertex.
  std::vector<long long> vertex_node_tags;
  /// Gmsh element tag of each tetrahedron.
  std::vector<long long> element_tags;
  /// Number of tetrahedra reoriented (only with GmshReadOptions::reorient_inverted).
  Index reoriented = 0;
};

namespace detail {

class GmshParser {
 public:
  GmshParser(std::istream& in, std::string source) : in_(in), source_(std::move(source)) {}

  [[noreturn]] void fail(const std::string& what) const {
    throw Error(concat(source_, ":", line_number_, ": ", what));
  }
  [[noreturn]] void fail_at(long long line, const std::string& what) const {
    throw Error(concat(source_, ":", line, ": ", what));
  }

  /// Next non-blank line split into tokens; false at end of file.
  bool next(std::vector<std::string>& tokens) {
    std::string line;
    while (std::getline(in_, line)) {
      ++line_number_;
      tokens.clear();
      std::size_t i = 0;
      while (i < line.size()) {
        while (i < line.size() && is_space(line[i])) ++i;
        if (i >= line.size()) break;
        std::size_t j = i;
        if (line[i] == '"') {  // quoted name, may contain spaces
          j = line.find('"', i + 1);
          if (j == std::string::npos) fail("unterminated quoted string");
          ++j;
        } else {
          while (j < line.size() && !is_space(line[j])) ++j;
        }
        tokens.push_back(line.substr(i, j - i));
        i = j;
      }
      if (!tokens.empty()) return true;
    }
    return false;
  }

  /// Next line inside section `section`; end of file is an error.
  void require(std::vector<std::string>& tokens, const char* section, const char* expecting) {
    if (!next(tokens))
      fail(concat("unexpected end of file in section $", section, " (expecting ", expecting, ")"));
    if (tokens[0].size() > 0 && tokens[0][0] == '$')
      fail(concat("found '", tokens[0], "' inside section $", section, " while expecting ",
                  expecting, " (section too short)"));
  }

  void expect_count(const std::vector<std::string>& tokens, std::size_t min, std::size_t max,
                    const char* what) const {
    if (tokens.size() < min || tokens.size() > max)
      fail(concat(what, ": found ", tokens.size(), " fields, expected ",
                  min == max ? concat(min) : concat(min, " to ", max)));
  }

  long long integer(const std::string& token, const char* what) const {
    long long v = 0;
    const char* end = token.data() + token.size();
    const auto r = std::from_chars(token.data(), end, v);
    if (r.ec != std::errc() || r.ptr != end)
      fail(concat(what, " = '", token, "' is not an integer"));
    return v;
  }
  long long count(const std::string& token, const char* what) const {
    const long long v = integer(token, what);
    if (v < 0) fail(concat(what, " = ", v, " must be >= 0"));
    return v;
  }
  double real(const std::string& token, const char* what) const {
    double v = 0;
    const char* end = token.data() + token.size();
    const auto r = std::from_chars(token.data(), end, v);
    if (r.ec != std::errc() || r.ptr != end) fail(concat(what, " = '", token, "' is not a number"));
    if (!std::isfinite(v)) fail(concat(what, " = ", token, " is not finite"));
    return v;
  }

  void end_section(const char* section) {
    std::vector<std::string> t;
    if (!next(t)) fail(concat("unexpected end of file: missing $End", section));
    if (t.size() != 1 || t[0] != std::string("$End") + section)
      fail(concat("expected $End", section, ", found '", t[0], "' (section longer than its counts)"));
  }

  long long line() const { return line_number_; }

 private:
  static bool is_space(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n'; }
  std::istream& in_;
  std::string source_;
  long long line_number_ = 0;
};

struct GmshElement {
  long long tag;
  long long line;
  int entity_dim;
  long long entity_tag;
  std::vector<long long> nodes;
};

}  // namespace detail

/// Parses a Gmsh 4.1 ASCII mesh from a stream. `source` names the input in error messages.
///
/// Reads $MeshFormat (must be 4.1, ASCII), $PhysicalNames, $Entities, $Nodes and $Elements; other
/// sections are skipped. Element types 4 (4-node tet), 11 (10-node tet), 2 (3-node triangle) and
/// 9 (6-node triangle) are used; other element types are ignored. Every malformed input throws
/// Error as "<source>:<line>: <what was wrong>"; inverted tetrahedra throw with their element tag
/// unless options.reorient_inverted; degenerate (zero-volume) ones always throw.
inline GmshMesh parse_gmsh(std::istream& in, const GmshReadOptions& options = {},
                           const std::string& source = "<gmsh>") {
  using detail::concat;
  detail::GmshParser p(in, source);
  GmshMesh out;
  std::vector<std::string> t;
  bool have_format = false, have_nodes = false, have_elements = false, have_entities = false;
  // Physical tags of surface (dim 2) and volume (dim 3) entities.
  std::map<std::pair<int, long long>, std::vector<long long>> entity_physicals;
  std::unordered_map<long long, std::size_t> node_index;  // node tag -> position in node_xyz
  std::vector<Eigen::Vector3d> node_xyz;
  std::vector<long long> node_tags;
  std::vector<detail::GmshElement> tets, tris;

  while (p.next(t)) {
    const std::string head = t[0];
    if (head.empty() || head[0] != '$' || t.size() != 1)
      p.fail(concat("expected a section header such as $MeshFormat, found '", head, "'"));
    const std::string name = head.substr(1);
    if (name == "MeshFormat") {
      p.require(t, "MeshFormat", "'version file-type data-size'");
      p.expect_count(t, 3, 3, "$MeshFormat line");
      if (t[0] != "4.1")
        p.fail(concat("mesh format version ", t[0], " is not supported: only 4.1 is (gmsh -format msh41)"));
      if (t[1] != "0")
        p.fail(concat("file-type ", t[1], " is not supported: only ASCII (0) is (gmsh -bin 0)"));
      p.end_section("MeshFormat");
      have_format = true;
      continue;
    }
    if (!have_format) p.fail(concat("section ", head, " before $MeshFormat"));
    if (name == "PhysicalNames") {
      p.require(t, "PhysicalNames", "the number of names");
      p.expect_count(t, 1, 1, "$PhysicalNames count line");
      const long long n = p.count(t[0], "numPhysicalNames");
      for (long long i = 0; i < n; ++i) {
        p.require(t, "PhysicalNames", "'dimension physicalTag \"name\"'");
        p.expect_count(t, 3, 3, "physical name line");
        const long long dim = p.integer(t[0], "physical name dimension");
        const long long tag = p.integer(t[1], "physical tag");
        if (dim < 0 || dim > 3) p.fail(concat("physical name dimension = ", dim, " must be 0..3"));
        std::string nm = t[2];
        if (nm.size() >= 2 && nm.front() == '"' && nm.back() == '"') nm = nm.substr(1, nm.size() - 2);
        out.physical_names[{static_cast<int>(dim), static_cast<int>(tag)}] = nm;
      }
      p.end_section("PhysicalNames");
    } else if (name == "Entities") {
      if (have_entities) p.fail("a second $Entities section");
      have_entities = true;
      p.require(t, "Entities", "'numPoints numCurves numSurfaces numVolumes'");
      p.expect_count(t, 4, 4, "$Entities count line");
      long long counts[4];
      for (int d = 0; d < 4; ++d) counts[d] = p.count(t[static_cast<std::size_t>(d)], "entity count");
      for (int d = 0; d < 4; ++d)
        for (long long i = 0; i < counts[d]; ++i) {
          p.require(t, "Entities", d == 0 ? "a point entity" : "a curve/surface/volume entity");
          // point: tag x y z nphys phys...; others: tag 6 bounds nphys phys... nbound bound...
          const std::size_t first_phys = d == 0 ? 5 : 8;
          if (t.size() < first_phys)
            p.fail(concat("entity line has ", t.size(), " fields, expected at least ", first_phys));
          const long long tag = p.integer(t[0], "entity tag");
          for (std::size_t k = 1; k + 1 < first_phys; ++k) p.real(t[k], "entity coordinate");
          const long long nphys = p.count(t[first_phys - 1], "numPhysicalTags");
          if (static_cast<long long>(t.size()) < static_cast<long long>(first_phys) + nphys)
            p.fail(concat("entity ", tag, " announces ", nphys, " physical tags but the line has only ",
                          static_cast<long long>(t.size()) - static_cast<long long>(first_phys)));
          std::vector<long long> phys;
          for (long long k = 0; k < nphys; ++k)
            phys.push_back(p.integer(t[first_phys + static_cast<std::size_t>(k)], "physical tag"));
          std::size_t used = first_phys + static_cast<std::size_t>(nphys);
          if (d > 0) {
            if (t.size() <= used) p.fail(concat("entity ", tag, ": missing numBounding count"));
            const long long nb = p.count(t[used], "numBounding");
            if (static_cast<long long>(t.size()) != static_cast<long long>(used) + 1 + nb)
              p.fail(concat("entity ", tag, " announces ", nb, " bounding entities but the line has ",
                            static_cast<long long>(t.size()) - static_cast<long long>(used) - 1));
            for (std::size_t k = used + 1; k < t.size(); ++k) p.integer(t[k], "bounding entity tag");
          } else if (t.size() != used) {
            p.fail(concat("point entity ", tag, " has ", t.size() - used, " extra fields"));
          }
          if (d >= 2) entity_physicals[{d, tag}] = std::move(phys);
        }
      p.end_section("Entities");
    } else if (name == "Nodes") {
      if (have_nodes) p.fail("a second $Nodes section");
      have_nodes = true;
      p.require(t, "Nodes", "'numEntityBlocks numNodes minNodeTag maxNodeTag'");
      p.expect_count(t, 4, 4, "$Nodes header");
      const long long blocks = p.count(t[0], "numEntityBlocks");
      const long long total = p.count(t[1], "numNodes");
      long long seen = 0;
      for (long long b = 0; b < blocks; ++b) {
        p.require(t, "Nodes", "'entityDim entityTag parametric numNodesInBlock'");
        p.expect_count(t, 4, 4, "node block header");
        const long long dim = p.integer(t[0], "entityDim");
        if (dim < 0 || dim > 3) p.fail(concat("entityDim = ", dim, " must be 0..3"));
        p.integer(t[1], "entityTag");
        const long long parametric = p.integer(t[2], "parametric");
        if (parametric != 0 && parametric != 1) p.fail(concat("parametric = ", parametric, " must be 0 or 1"));
        const long long n = p.count(t[3], "numNodesInBlock");
        if (seen + n > total)
          p.fail(concat("node blocks hold more than the ", total, " nodes announced in the header"));
        for (long long i = 0; i < n; ++i) {
          p.require(t, "Nodes", "a node tag");
          p.expect_count(t, 1, 1, "node tag line");
          const long long tag = p.integer(t[0], "node tag");
          if (tag <= 0) p.fail(concat("node tag = ", tag, " must be > 0"));
          if (!node_index.emplace(tag, node_tags.size()).second)
            p.fail(concat("node tag ", tag, " appears twice"));
          node_tags.push_back(tag);
        }
        const std::size_t want = parametric ? static_cast<std::size_t>(3 + dim) : 3;
        for (long long i = 0; i < n; ++i) {
          p.require(t, "Nodes", "node coordinates 'x y z'");
          p.expect_count(t, want, want, "node coordinate line");
          node_xyz.emplace_back(p.real(t[0], "x"), p.real(t[1], "y"), p.real(t[2], "z"));
        }
        seen += n;
      }
      if (seen != total)
        p.fail(concat("node blocks hold ", seen, " nodes but the header announced ", total));
      p.end_section("Nodes");
    } else if (name == "Elements") {
      if (have_elements) p.fail("a second $Elements section");
      have_elements = true;
      p.require(t, "Elements", "'numEntityBlocks numElements minElementTag maxElementTag'");
      p.expect_count(t, 4, 4, "$Elements header");
      const long long blocks = p.count(t[0], "numEntityBlocks");
      const long long total = p.count(t[1], "numElements");
      long long seen = 0;
      for (long long b = 0; b < blocks; ++b) {
        p.require(t, "Elements", "'entityDim entityTag elementType numElementsInBlock'");
        p.expect_count(t, 4, 4, "element block header");
        const long long dim = p.integer(t[0], "entityDim");
        if (dim < 0 || dim > 3) p.fail(concat("entityDim = ", dim, " must be 0..3"));
        const long long entity = p.integer(t[1], "entityTag");
        const long long type = p.integer(t[2], "elementType");
        const long long n = p.count(t[3], "numElementsInBlock");
        if (seen + n > total)
          p.fail(concat("element blocks hold more than the ", total, " elements announced"));
        const int nodes = type == 4 ? 4 : type == 11 ? 10 : type == 2 ? 3 : type == 9 ? 6 : -1;
        const int expected_dim = (type == 4 || type == 11) ? 3 : 2;
        if (nodes > 0 && dim != expected_dim)
          p.fail(concat("element type ", type, " in a block of entity dimension ", dim,
                        ": it must be ", expected_dim));
        for (long long i = 0; i < n; ++i) {
          p.require(t, "Elements", "'elementTag nodeTag...'");
          if (nodes < 0) continue;  // element type we do not use (points, lines, ...)
          p.expect_count(t, static_cast<std::size_t>(nodes) + 1, static_cast<std::size_t>(nodes) + 1,
                         concat("element of type ", type, " line").c_str());
          detail::GmshElement e{p.integer(t[0], "element tag"), p.line(), static_cast<int>(dim),
                                entity, {}};
          for (int k = 1; k <= nodes; ++k) e.nodes.push_back(p.integer(t[static_cast<std::size_t>(k)], "node tag"));
          (expected_dim == 3 ? tets : tris).push_back(std::move(e));
        }
        seen += n;
      }
      if (seen != total)
        p.fail(concat("element blocks hold ", seen, " elements but the header announced ", total));
      p.end_section("Elements");
    } else {
      // Unknown section: skip to its end marker.
      const std::string end = "$End" + name;
      const long long start = p.line();
      bool closed = false;
      while (p.next(t))
        if (t[0] == end) {
          closed = true;
          break;
        }
      if (!closed) p.fail_at(start, concat("section ", head, " is never closed by ", end));
    }
  }
  if (!have_format) p.fail("no $MeshFormat section (not a Gmsh file?)");
  if (!have_nodes) p.fail("no $Nodes section");
  if (!have_elements) p.fail("no $Elements section");
  if (tets.empty()) p.fail("the file has no tetrahedra (element types 4 or 11)");

  auto lookup = [&](const detail::GmshElement& e, long long tag) -> std::size_t {
    const auto it = node_index.find(tag);
    if (it == node_index.end())
      p.fail_at(e.line, concat("element ", e.tag, " references node ", tag,
                               ", which is not in $Nodes"));
    return it->second;
  };
  auto region_tag = [&](int dim, long long entity) -> Index {
    const auto it = entity_physicals.find({dim, entity});
    const long long v = (it != entity_physicals.end() && !it->second.empty()) ? it->second[0] : entity;
    return static_cast<Index>(v);
  };
  // Vertices: nodes used as tetrahedron vertices, in file order.
  std::vector<char> used(node_xyz.size(), 0);
  for (const auto& e : tets)
    for (int k = 0; k < 4; ++k) used[lookup(e, e.nodes[static_cast<std::size_t>(k)])] = 1;
  std::vector<Index> vertex_of(node_xyz.size(), -1);
  Index nv = 0;
  for (std::size_t i = 0; i < node_xyz.size(); ++i)
    if (used[i]) vertex_of[i] = nv++;
  out.mesh.vertices.resize(nv, 3);
  out.vertex_node_tags.resize(static_cast<std::size_t>(nv));
  for (std::size_t i = 0; i < node_xyz.size(); ++i)
    if (used[i]) {
      out.mesh.vertices.row(vertex_of[i]) = node_xyz[i].transpose();
      out.vertex_node_tags[static_cast<std::size_t>(vertex_of[i])] = node_tags[i];
    }
  static constexpr int edges[6][2] = {{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {2, 3}};
  for (const auto& e : tets) {
    std::array<Index, 4> tet{};
    Eigen::Vector3d x[4];
    for (int k = 0; k < 4; ++k) {
      const std::size_t i = lookup(e, e.nodes[static_cast<std::size_t>(k)]);
      tet[k] = vertex_of[i];
      x[k] = node_xyz[i];
    }
    for (int k = 0; k < 4; ++k)
      for (int j = 0; j < k; ++j)
        if (tet[k] == tet[j])
          p.fail_at(e.line, concat("tetrahedron ", e.tag, " repeats node ", e.nodes[static_cast<std::size_t>(k)]));
    double longest = 0;
    for (const auto& ed : edges) longest = std::max(longest, (x[ed[0]] - x[ed[1]]).norm());
    if (e.nodes.size() == 10) {
      // Match each mid-node to an edge midpoint by position (independent of the node order).
      bool matched[6] = {false, false, false, false, false, false};
      for (int k = 4; k < 10; ++k) {
        const Eigen::Vector3d m = node_xyz[lookup(e, e.nodes[static_cast<std::size_t>(k)])];
        int hit = -1;
        for (int ed = 0; ed < 6; ++ed)
          if (!matched[ed] && (m - 0.5 * (x[edges[ed][0]] + x[edges[ed][1]])).norm() <=
                                  options.midpoint_tolerance * longest)
            hit = ed;
        if (hit < 0)
          p.fail_at(e.line, concat("10-node tetrahedron ", e.tag, ": node ", e.nodes[static_cast<std::size_t>(k)],
                                   " at (", m.transpose(), ") is not at an edge midpoint",
                                   " (curved elements are not supported)"));
        matched[hit] = true;
      }
    }
    const double vol = signed_volume(x[0], x[1], x[2], x[3]);
    if (std::abs(vol) <= 1e-12 * longest * longest * longest)
      p.fail_at(e.line, concat("tetrahedron ", e.tag, " is degenerate: volume ", vol, " [m^3]"));
    if (vol < 0) {
      if (!options.reorient_inverted)
        p.fail_at(e.line, concat("tetrahedron ", e.tag, " is inverted: volume ", vol,
                                 " [m^3] < 0 (set GmshReadOptions::reorient_inverted to fix)"));
      std::swap(tet[1], tet[2]);
      ++out.reoriented;
    }
    out.mesh.tetrahedra.push_back(tet);
    out.mesh.tetrahedron_tags.push_back(region_tag(3, e.entity_tag));
    out.element_tags.push_back(e.tag);
  }
  for (const auto& e : tris) {
    std::array<Index, 3> f{};
    for (int k = 0; k < 3; ++k) {
      const std::size_t i = lookup(e, e.nodes[static_cast<std::size_t>(k)]);
      if (vertex_of[i] < 0)
        p.fail_at(e.line, concat("triangle ", e.tag, " uses node ", e.nodes[static_cast<std::size_t>(k)],
                                 ", which is not a vertex of any tetrahedron"));
      f[k] = vertex_of[i];
    }
    out.mesh.boundary_faces.push_back(f);
    out.mesh.boundary_tags.push_back(region_tag(2, e.entity_tag));
  }
  return out;
}

/// Reads a Gmsh 4.1 ASCII file; see parse_gmsh(). Throws Error if the file cannot be opened.
inline GmshMesh read_gmsh(const std::string& path, const GmshReadOptions& options = {}) {
  std::ifstream in(path);
  if (!in) throw Error(detail::concat("cannot open Gmsh file '", path, "'"));
  return parse_gmsh(in, options, path);
}

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_MESH_GMSH_READER_HPP
// ---- end coneflow/mesh/gmsh_reader.hpp ----
// ---- begin coneflow/mesh/mesh_quality.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_MESH_MESH_QUALITY_HPP
#define CONEFLOW_SINGLE_CONEFLOW_MESH_MESH_QUALITY_HPP
/// @file
/// Element quality of a tetrahedral mesh: dihedral angles and volumes.

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include <Eigen/Geometry>


namespace coneflow {

/// The six dihedral angles [degrees] of tetrahedron (p0..p3), one per edge in the order
/// (0,1), (0,2), (0,3), (1,2), (1,3), (2,3). A regular tetrahedron has 70.53 degrees everywhere;
/// slivers have angles near 0 and 180. Degenerate faces give NaN.
inline std::array<double, 6> dihedral_angles(const Eigen::Vector3d& p0, const Eigen::Vector3d& p1,
                                             const Eigen::Vector3d& p2, const Eigen::Vector3d& p3) {
  const Eigen::Vector3d p[4] = {p0, p1, p2, p3};
  // Unit normal of the face opposite vertex k, pointing away from vertex k.
  Eigen::Vector3d n[4];
  for (int k = 0; k < 4; ++k) {
    const int a = (k + 1) % 4, b = (k + 2) % 4, c = (k + 3) % 4;
    Eigen::Vector3d m = (p[b] - p[a]).cross(p[c] - p[a]);
    if (m.dot(p[k] - p[a]) > 0) m = -m;
    n[k] = m / m.norm();
  }
  // The edge (i, j) is shared by the faces opposite the two other vertices k, l.
  const int edges[6][4] = {{0, 1, 2, 3}, {0, 2, 1, 3}, {0, 3, 1, 2},
                           {1, 2, 0, 3}, {1, 3, 0, 2}, {2, 3, 0, 1}};
  std::array<double, 6> angles{};
  const double pi = 3.14159265358979323846;
  for (int e = 0; e < 6; ++e) {
    const double c = std::clamp(n[edges[e][2]].dot(n[edges[e][3]]), -1.0, 1.0);
    angles[e] = (pi - std::acos(c)) * 180.0 / pi;
  }
  return angles;
}

/// Summary quality of a mesh.
struct MeshQuality {
  double min_dihedral = 0;  ///< smallest dihedral angle over all elements [degrees]
  double max_dihedral = 0;  ///< largest dihedral angle over all elements [degrees]
  double min_volume = 0;    ///< smallest signed volume [m^3] (<= 0: inverted/degenerate)
  double max_volume = 0;    ///< largest signed volume [m^3]
  double total_volume = 0;  ///< sum of signed volumes [m^3]
  Index worst_element = -1; ///< element with the smallest dihedral angle
};

/// Dihedral-angle and volume summary of all tetrahedra. An empty mesh gives zeros and
/// worst_element = -1.
inline MeshQuality mesh_quality(const TetraMesh& mesh) {
  MeshQuality q;
  if (mesh.tetrahedra.empty()) return q;
  q.min_dihedral = std::numeric_limits<double>::infinity();
  q.max_dihedral = -q.min_dihedral;
  q.min_volume = q.min_dihedral;
  q.max_volume = -q.min_dihedral;
  for (Index t = 0; t < mesh.num_tetrahedra(); ++t) {
    const auto x = mesh.tet_vertices(t);
    const auto a = dihedral_angles(x.row(0).transpose(), x.row(1).transpose(),
                                   x.row(2).transpose(), x.row(3).transpose());
    for (double angle : a) {
      const double v = std::isnan(angle) ? 0.0 : angle;  // degenerate counts as the worst
      if (v < q.min_dihedral) {
        q.min_dihedral = v;
        q.worst_element = t;
      }
      q.max_dihedral = std::max(q.max_dihedral, std::isnan(angle) ? 180.0 : angle);
    }
    const double vol = tetra_volume(mesh, t);
    q.min_volume = std::min(q.min_volume, vol);
    q.max_volume = std::max(q.max_volume, vol);
    q.total_volume += vol;
  }
  return q;
}

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_MESH_MESH_QUALITY_HPP
// ---- end coneflow/mesh/mesh_quality.hpp ----
// ---- begin coneflow/mesh/p2_numbering.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_MESH_P2_NUMBERING_HPP
#define CONEFLOW_SINGLE_CONEFLOW_MESH_P2_NUMBERING_HPP
/// @file
/// Numbering of the quadratic (mid-edge) nodes of a tetrahedral mesh.

#include <algorithm>
#include <array>
#include <tuple>
#include <vector>


namespace coneflow {

/// The P2 node numbering of a mesh: node ids 0..num_vertices-1 are the vertices, node
/// num_vertices + e is the midpoint of edge e. Edges are the unique vertex pairs (lo < hi)
/// sorted lexicographically, so the numbering depends only on the set of tetrahedra, not on
/// their order (deterministic across runs and platforms).
struct P2Numbering {
  Index num_vertices = 0;  ///< P2 nodes 0 .. num_vertices - 1 are the vertices
  /// Edge e as its vertex pair (lo < hi).
  std::vector<std::array<Index, 2>> edges;
  /// Per tetrahedron: its 10 node ids in the paper's Fig. 1 order (vertices 0..3, then the
  /// mid-edge nodes of edges [0-1], [0-2], [0-3], [1-2], [1-3], [2-3] of the element).
  std::vector<std::array<Index, 10>> element_nodes;

  /// Vertices + edges.
  Index num_nodes() const { return num_vertices + static_cast<Index>(edges.size()); }
};

/// Builds the P2 numbering of a mesh in O(n log n). The element's local edges follow
/// kTetrahedronEdges of fem/reference_tetrahedron.hpp (same pairs, repeated here because mesh
/// does not depend on fem).
inline P2Numbering p2_numbering(const TetraMesh& mesh) {
  static constexpr int local_edges[6][2] = {{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {2, 3}};
  P2Numbering p;
  p.num_vertices = mesh.num_vertices();
  const std::size_t nt = mesh.tetrahedra.size();
  std::vector<std::tuple<Index, Index, Index>> all;  // (lo, hi, 6 t + local edge)
  all.reserve(6 * nt);
  for (std::size_t t = 0; t < nt; ++t)
    for (int e = 0; e < 6; ++e) {
      Index a = mesh.tetrahedra[t][local_edges[e][0]], b = mesh.tetrahedra[t][local_edges[e][1]];
      if (a > b) std::swap(a, b);
      all.emplace_back(a, b, static_cast<Index>(6 * t + static_cast<std::size_t>(e)));
    }
  std::sort(all.begin(), all.end());
  p.element_nodes.resize(nt);
  for (std::size_t t = 0; t < nt; ++t)
    for (int i = 0; i < 4; ++i) p.element_nodes[t][i] = mesh.tetrahedra[t][i];
  for (std::size_t k = 0; k < all.size(); ++k) {
    const auto [a, b, slot] = all[k];
    if (k == 0 || std::get<0>(all[k - 1]) != a || std::get<1>(all[k - 1]) != b)
      p.edges.push_back({a, b});
    p.element_nodes[static_cast<std::size_t>(slot / 6)][4 + slot % 6] =
        p.num_vertices + static_cast<Index>(p.edges.size()) - 1;
  }
  return p;
}

/// Coordinates of all P2 nodes (num_nodes x 3) [m]: the vertices, then the edge midpoints.
inline Eigen::Matrix<Scalar, Eigen::Dynamic, 3> p2_node_coordinates(const TetraMesh& mesh,
                                                                    const P2Numbering& p2) {
  Eigen::Matrix<Scalar, Eigen::Dynamic, 3> x(p2.num_nodes(), 3);
  x.topRows(mesh.num_vertices()) = mesh.vertices;
  for (std::size_t e = 0; e < p2.edges.size(); ++e)
    x.row(p2.num_vertices + static_cast<Index>(e)) =
        0.5 * (mesh.vertices.row(p2.edges[e][0]) + mesh.vertices.row(p2.edges[e][1]));
  return x;
}

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_MESH_P2_NUMBERING_HPP
// ---- end coneflow/mesh/p2_numbering.hpp ----
// ---- begin coneflow/mesh/slope.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_MESH_SLOPE_HPP
#define CONEFLOW_SINGLE_CONEFLOW_MESH_SLOPE_HPP
/// @file
/// Structured, graded tetrahedral meshes of soil slopes: a prismatic (plane-strain) slope and a
/// 3D slope with a turning corner (convex or concave), built by mapping a Kuhn-split box mesh.

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>


namespace coneflow {

/// Boundary tags of slope_mesh(): the base (fixed), the four lateral planes (rollers) and the
/// ground surface (toe, face and crest: free).
enum SlopeTag : Index {
  kSlopeBase = 1,    ///< z = -foundation_depth
  kSlopeXMin = 2,    ///< x = -toe_extent (in front of the toe)
  kSlopeXMax = 3,    ///< x = gradient height + crest_extent (behind the crest)
  kSlopeYMin = 4,    ///< y = 0 (plane) or y = -toe_extent (corner)
  kSlopeYMax = 5,    ///< y = width (plane) or y = gradient height + arm_length (corner)
  kSlopeSurface = 6  ///< the ground surface: toe, slope face(s), crest
};

/// Which slope slope_mesh() builds.
enum class SlopeKind {
  Plane,         ///< prismatic slope, one layer of cells across the width (plane strain)
  ConvexCorner,  ///< two faces meeting at 90 deg in plan, the high ground a quadrant (a nose)
  ConcaveCorner  ///< two faces meeting at 90 deg in plan, the low ground a quadrant (a bay)
};

/// Stable lowercase name of a kind ("plane", "convex", "concave").
inline const char* to_string(SlopeKind k) {
  switch (k) {
    case SlopeKind::Plane:
      return "plane";
    case SlopeKind::ConvexCorner:
      return "convex";
    case SlopeKind::ConcaveCorner:
      return "concave";
  }
  return "unknown";
}

/// Geometry of a slope [m]. Coordinates: z up, the toe line of the face through the origin, the
/// ground z = 0 in front of the toe, the crest z = height behind it.
///
/// Plane: the face is z = x / gradient for 0 <= x <= gradient * height (gradient = horizontal
/// per vertical: 2 is a 1:2 slope, 0 a vertical cut); the domain is x in [-toe_extent,
/// gradient*height + crest_extent], y in [0, width], z from -foundation_depth to the ground.
///
/// Corner (gradient > 0): two faces z = x / gradient and z = y / gradient (0 <= x, y <=
/// gradient*height) meet at 90 deg in plan. Convex: the ground is z = clamp(min(x, y)/gradient,
/// 0, height), the high ground the quadrant x, y > gradient*height. Concave: z = clamp(max(x, y)
/// / gradient, 0, height), the low ground the quadrant x, y < 0. The plan is x in [-toe_extent,
/// gradient*height + crest_extent], y in [-toe_extent, gradient*height + arm_length]. Convex:
/// the face x = gradient z runs along y as an arm of length arm_length past the corner's crest,
/// the face y = gradient z along x for crest_extent (one face's arm is the other's crest).
/// Concave: both faces run toe_extent past the corner's toe (the arms lie over y < 0 and x < 0),
/// the high ground behind them is crest_extent and arm_length deep. The model's ends cut the
/// arms with planes on which slope_mesh's users put rollers (mirror planes). `width` is not used.
///
/// Defaults near the paper's Fig. 10a (height 10 m, 1:2).
struct SlopeGeometry {
  SlopeKind kind = SlopeKind::Plane;  ///< plane strain, or a convex or concave corner
  double height = 10;            ///< H [m], > 0
  double gradient = 2;           ///< horizontal per vertical of the face(s), >= 0 (> 0 corner)
  double foundation_depth = 10;  ///< soil below the toe [m], > 0
  double toe_extent = 20;        ///< ground in front of the toe [m], > 0
  double crest_extent = 20;      ///< ground behind the crest [m], > 0
  double arm_length = 20;        ///< corner: length of the y arm past the crest [m], > 0
  double width = 1;              ///< plane: thickness of the prism in y [m], > 0

  /// Throws Error naming the first invalid field.
  void validate() const {
    auto positive = [](const char* name, double v) {
      if (!(std::isfinite(v) && v > 0)) detail::throw_invalid(name, v, "finite and > 0 [m]");
    };
    positive("SlopeGeometry.height", height);
    positive("SlopeGeometry.foundation_depth", foundation_depth);
    positive("SlopeGeometry.toe_extent", toe_extent);
    positive("SlopeGeometry.crest_extent", crest_extent);
    positive("SlopeGeometry.arm_length", arm_length);
    positive("SlopeGeometry.width", width);
    const bool corner = kind != SlopeKind::Plane;
    if (!(std::isfinite(gradient) && (corner ? gradient > 0 : gradient >= 0) && gradient <= 20))
      detail::throw_invalid("SlopeGeometry.gradient", gradient,
                            corner ? "in (0, 20] (horizontal per vertical) for a corner slope"
                                   : "in [0, 20] (horizontal per vertical; 0: a vertical cut)");
  }
  /// Horizontal run of a face, gradient * height [m].
  double run() const { return gradient * height; }
};

namespace detail {

/// Power-graded coordinates of n + 1 lines from `a` (fine end) to `b`: a + (b - a) (i/n)^p.
inline std::vector<double> graded_lines(double a, double b, Index n, double p) {
  std::vector<double> x(static_cast<std::size_t>(n + 1));
  for (Index i = 0; i <= n; ++i)
    x[static_cast<std::size_t>(i)] =
        i == n ? b : a + (b - a) * std::pow(static_cast<double>(i) / static_cast<double>(n), p);
  return x;
}

/// Cells of a graded region of length `extent` whose first cell is about `h`.
inline Index graded_cells(double extent, double h, double p) {
  return std::max<Index>(1, static_cast<Index>(std::ceil(std::pow(extent / h, 1.0 / p) - 1e-9)));
}

/// Lines of an axis: [-front, 0] graded towards 0, [0, run] uniform (n_run cells), [run, run +
/// back] graded towards run. Returns the coordinates; `first_run` gets the index of the line 0.
inline std::vector<double> slope_axis(double front, double run, Index n_run, double back, double h,
                                      double p, Index& first_run) {
  std::vector<double> lines;
  const std::vector<double> f = graded_lines(0.0, -front, graded_cells(front, h, p), p);
  for (auto it = f.rbegin(); it != f.rend(); ++it) lines.push_back(*it);
  first_run = static_cast<Index>(lines.size()) - 1;
  for (Index i = 1; i <= n_run; ++i)
    lines.push_back(i == n_run ? run : run * static_cast<double>(i) / static_cast<double>(n_run));
  const std::vector<double> g = graded_lines(run, run + back, graded_cells(back, h, p), p);
  for (std::size_t i = 1; i < g.size(); ++i) lines.push_back(g[i]);
  return lines;
}

/// Keeps the tetrahedra `keep` selects, drops unused vertices, and tags the boundary faces by
/// position (exact coordinates: every boundary vertex was placed on its plane exactly).
template <class Keep>
TetraMesh finish_slope_mesh(const TetraMesh& full, Keep keep, double xmin, double xmax, double ymin,
                            double ymax, double zmin) {
  TetraMesh mesh;
  std::vector<Index> renumber(static_cast<std::size_t>(full.num_vertices()), -1);
  Index nv = 0;
  for (std::size_t t = 0; t < full.tetrahedra.size(); ++t) {
    if (!keep(full.tetrahedra[t])) continue;
    std::array<Index, 4> tet = full.tetrahedra[t];
    for (Index& v : tet) {
      Index& r = renumber[static_cast<std::size_t>(v)];
      if (r < 0) r = nv++;
      v = r;
    }
    mesh.tetrahedra.push_back(tet);
  }
  mesh.vertices.resize(nv, 3);
  for (Index v = 0; v < full.num_vertices(); ++v)
    if (renumber[static_cast<std::size_t>(v)] >= 0)
      mesh.vertices.row(renumber[static_cast<std::size_t>(v)]) = full.vertices.row(v);
  for (const BoundaryFace& f : extract_boundary_faces(mesh)) {
    auto all = [&](int d, double value) {
      for (Index v : f.vertices)
        if (mesh.vertices(v, d) != value) return false;
      return true;
    };
    Index tag = kSlopeSurface;
    if (all(2, zmin))
      tag = kSlopeBase;
    else if (all(0, xmin))
      tag = kSlopeXMin;
    else if (all(0, xmax))
      tag = kSlopeXMax;
    else if (all(1, ymin))
      tag = kSlopeYMin;
    else if (all(1, ymax))
      tag = kSlopeYMax;
    mesh.boundary_faces.push_back(f.vertices);
    mesh.boundary_tags.push_back(tag);
  }
  return mesh;
}

}  // namespace detail

/// Tetrahedral mesh of the slope `g` with about `cells_per_height` cells over the height H near
/// the face (cell size h = H / cells_per_height there), graded (power 1.5) to coarser cells
/// towards the far ends and the base. Boundary faces are tagged by SlopeTag.
///
/// Why a mapped structured mesh and not CGAL Mesh_3: it is deterministic (the same mesh on every
/// machine and run, so FOS tables are reproducible), fast (milliseconds), needs no CGAL, and its
/// faces are exact planes, so the mesh's volume is the domain's. Construction: a box mesh of
/// logical cells (box_mesh's Kuhn split, conforming) whose vertices are moved:
///
/// Plane: logical columns over x at z <= 0 (toe region graded towards the toe, round(gradient *
/// cells_per_height) uniform cells under the face, the crest region graded towards the crest),
/// rows over z (foundation graded towards z = 0, cells_per_height uniform rows over the height).
/// Above z = 0 a column at x0 (its position at z = 0, x0 >= 0) sits at x = g z + (X - g z) x0 / X,
/// X the far end: the rows shear with the face (a vertical cut included). Cells of the toe
/// columns above z = 0 are dropped. One cell layer in y.
///
/// Corner: a plan grid (x and y lines as the plane's x lines, the same uniform lines under both
/// faces, so the crease x = y of the ground lies on the Kuhn split's diagonals) and vertical
/// lines from the base to the ground, each with nz uniform cells, nz = round((H + D)/h). The
/// ground is linear on every top triangle, so the mesh surface is the exact ground.
///
/// Throws Error for invalid geometry or cells_per_height outside 1..200.
inline TetraMesh slope_mesh(const SlopeGeometry& g, Index cells_per_height) {
  g.validate();
  if (cells_per_height < 1 || cells_per_height > 200)
    detail::throw_invalid("slope_mesh cells_per_height", cells_per_height, "1..200");
  constexpr double p = 1.5;
  const double H = g.height, D = g.foundation_depth, run = g.run();
  const double h = H / static_cast<double>(cells_per_height);
  const Index n_run = static_cast<Index>(std::lround(g.gradient * cells_per_height));
  Index x0 = 0;
  const std::vector<double> xs =
      detail::slope_axis(g.toe_extent, run, n_run, g.crest_extent, h, p, x0);
  const Index nx = static_cast<Index>(xs.size()) - 1;
  const double xmin = xs.front(), xmax = xs.back();

  if (g.kind == SlopeKind::Plane) {
    const Index nd = detail::graded_cells(D, h, p), nh = cells_per_height, nz = nd + nh;
    const std::vector<double> zd = detail::graded_lines(0.0, -D, nd, p);
    TetraMesh full =
        box_mesh(Eigen::Vector3d::Zero(),
                 Eigen::Vector3d(static_cast<double>(nx), 1.0, static_cast<double>(nz)), nx, 1, nz);
    for (Index v = 0; v < full.num_vertices(); ++v) {
      const Index i = static_cast<Index>(std::lround(full.vertices(v, 0)));
      const Index k = static_cast<Index>(std::lround(full.vertices(v, 2)));
      const double x_base = xs[static_cast<std::size_t>(i)];
      double x = x_base, z = 0;
      if (k <= nd) {
        z = zd[static_cast<std::size_t>(nd - k)];
      } else {
        z = k == nz ? H : H * static_cast<double>(k - nd) / static_cast<double>(nh);
        if (i >= x0 && i < nx) x = g.gradient * z + (xmax - g.gradient * z) * (x_base / xmax);
      }
      full.vertices(v, 0) = x;
      full.vertices(v, 1) = full.vertices(v, 1) == 0 ? 0.0 : g.width;
      full.vertices(v, 2) = z;
    }
    // The logical cell of a Kuhn tetrahedron is at its lowest vertex (index-wise): drop the toe
    // columns' cells above z = 0 (logical i < x0, k >= nd). Decided on the logical indices,
    // recovered from the vertex numbering i + (nx+1)(j + 2k).
    auto keep = [&](const std::array<Index, 4>& tet) {
      Index imin = nx, kmin = nz;
      for (Index v : tet) {
        imin = std::min(imin, v % (nx + 1));
        kmin = std::min(kmin, v / (2 * (nx + 1)));
      }
      return !(imin < x0 && kmin >= nd);
    };
    return detail::finish_slope_mesh(full, keep, xmin, xmax, 0.0, g.width, -D);
  }

  Index y0 = 0;
  const std::vector<double> ys =
      detail::slope_axis(g.toe_extent, run, n_run, g.arm_length, h, p, y0);
  const Index ny = static_cast<Index>(ys.size()) - 1;
  const Index nz = std::max<Index>(2, static_cast<Index>(std::lround((H + D) / h)));
  const bool convex = g.kind == SlopeKind::ConvexCorner;
  auto ground = [&](double x, double y) {
    const double s = convex ? std::min(x, y) : std::max(x, y);
    return std::clamp(s / g.gradient, 0.0, H);
  };
  TetraMesh full = box_mesh(
      Eigen::Vector3d::Zero(),
      Eigen::Vector3d(static_cast<double>(nx), static_cast<double>(ny), static_cast<double>(nz)),
      nx, ny, nz);
  for (Index v = 0; v < full.num_vertices(); ++v) {
    const Index i = static_cast<Index>(std::lround(full.vertices(v, 0)));
    const Index j = static_cast<Index>(std::lround(full.vertices(v, 1)));
    const Index k = static_cast<Index>(std::lround(full.vertices(v, 2)));
    const double x = xs[static_cast<std::size_t>(i)], y = ys[static_cast<std::size_t>(j)];
    const double top = ground(x, y);
    full.vertices(v, 0) = x;
    full.vertices(v, 1) = y;
    full.vertices(v, 2) =
        k == 0 ? -D : (k == nz ? top : -D + (top + D) * static_cast<double>(k) / nz);
  }
  return detail::finish_slope_mesh(
      full, [](const std::array<Index, 4>&) { return true; }, xmin, xmax, ys.front(), ys.back(),
      -D);
}

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_MESH_SLOPE_HPP
// ---- end coneflow/mesh/slope.hpp ----
// ---- begin coneflow/mesh/surface_mesh.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_MESH_SURFACE_MESH_HPP
#define CONEFLOW_SINGLE_CONEFLOW_MESH_SURFACE_MESH_HPP
/// @file
/// A triangulated surface (vertices and triangles), as read from an STL or OBJ file
/// (io/surface_reader.hpp) and turned into a rigid body by SurfaceShape.

#include <cmath>
#include <string>

#include <Eigen/Core>


namespace coneflow {

/// Vertices (rows, [m]) and triangles (rows of three vertex indices, counter-clockwise seen
/// from the side the outward normal points to: the right-hand rule gives the normal).
struct SurfaceMesh {
  Eigen::Matrix<double, Eigen::Dynamic, 3> vertices;  ///< num_vertices x 3 [m]
  Eigen::Matrix<Index, Eigen::Dynamic, 3> triangles;  ///< num_triangles x 3 vertex indices

  Index num_vertices() const { return static_cast<Index>(vertices.rows()); }   ///< rows
  Index num_triangles() const { return static_cast<Index>(triangles.rows()); } ///< rows

  /// Throws Error (naming `source`, e.g. the file) for a non-finite vertex, a vertex index out
  /// of range or a triangle that repeats a vertex. Degenerate (zero-area) and non-manifold
  /// triangles are SurfaceShape's concern: a reader may return them.
  void validate(const std::string& source = "SurfaceMesh") const {
    for (Index v = 0; v < num_vertices(); ++v)
      if (!vertices.row(v).allFinite())
        throw Error(detail::concat(source, ": vertex ", v, " = (", vertices.row(v),
                                   ") is not finite"));
    for (Index t = 0; t < num_triangles(); ++t) {
      for (int k = 0; k < 3; ++k)
        if (triangles(t, k) < 0 || triangles(t, k) >= num_vertices())
          throw Error(detail::concat(source, ": triangle ", t, " has vertex index ", triangles(t, k),
                                     ": allowed 0..", num_vertices() - 1));
      if (triangles(t, 0) == triangles(t, 1) || triangles(t, 1) == triangles(t, 2) ||
          triangles(t, 0) == triangles(t, 2))
        throw Error(detail::concat(source, ": triangle ", t, " = (", triangles.row(t),
                                   ") repeats a vertex: three distinct vertices needed"));
    }
  }
};

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_MESH_SURFACE_MESH_HPP
// ---- end coneflow/mesh/surface_mesh.hpp ----
// ---- begin coneflow/mesh/surface_shape.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_MESH_SURFACE_SHAPE_HPP
#define CONEFLOW_SINGLE_CONEFLOW_MESH_SURFACE_SHAPE_HPP
/// @file
/// A rigid body given by a triangulated surface (an STL or OBJ file, a plane made of two
/// triangles): closest point, outward normal and signed gap with a sign that is right at edges
/// and corners too.

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>


namespace coneflow {

/// A triangulated surface as a rigid body: the material is on the side the triangles' normals
/// point to (right-hand rule; outward for a closed body). The surface may be open (a plane, a
/// slope face): then "inside" is the half-space behind the nearest triangle.
///
/// Why pseudo-normals: the sign of the gap of a point whose nearest surface point is on an edge
/// or a vertex is ambiguous with either adjacent face normal (at a convex edge a point outside
/// can be behind one of them). The sign is taken against the nearest feature's pseudo-normal:
/// the face normal for a face, the sum of the two face normals for an edge, the angle-weighted
/// sum of the face normals for a vertex; for a closed, consistently oriented surface this sign
/// is exact (angle-weighted pseudo-normal theorem of Baerentzen and Aanaes). The returned
/// normal is the face normal on a face and the unit direction between x and its nearest point
/// on an edge or vertex (the pseudo-normal when x is within 1e-9 of the surface's size of it).
///
/// The query is a linear scan over the triangles with a bounding-sphere cut: fine for bodies of
/// hundreds to a few thousand triangles (a footing, a pile); larger surfaces need a tree.
class SurfaceShape final : public RigidShape {
 public:
  /// Builds the shape of `mesh` (`source` names it in messages). Throws Error for what
  /// SurfaceMesh::validate rejects, an empty mesh, a degenerate triangle (area below 1e-12 of
  /// the bounding box diagonal squared), an edge shared by more than two triangles
  /// (non-manifold) and two triangles that run through a shared edge in the same direction
  /// (inconsistent orientation: the inside would be undefined).
  explicit SurfaceShape(SurfaceMesh mesh, std::string source = "SurfaceShape")
      : mesh_(std::move(mesh)), source_(std::move(source)) {
    mesh_.validate(source_);
    const Index nt = mesh_.num_triangles();
    if (nt == 0) throw Error(source_ + ": the surface has no triangles");
    const Eigen::Vector3d lo = mesh_.vertices.colwise().minCoeff().transpose();
    const Eigen::Vector3d hi = mesh_.vertices.colwise().maxCoeff().transpose();
    scale_ = (hi - lo).norm();
    face_normal_.resize(static_cast<std::size_t>(nt));
    center_.resize(static_cast<std::size_t>(nt));
    radius_.resize(static_cast<std::size_t>(nt));
    vertex_normal_.assign(static_cast<std::size_t>(mesh_.num_vertices()), Eigen::Vector3d::Zero());
    for (Index t = 0; t < nt; ++t) {
      const auto& [a, b, c] = corners(t);
      const Eigen::Vector3d n = (b - a).cross(c - a);
      if (!(n.norm() > 2e-12 * scale_ * scale_))
        throw Error(detail::concat(source_, ": triangle ", t, " (vertices ", mesh_.triangles.row(t),
                                   ") is degenerate: area ", n.norm() / 2,
                                   " m^2, allowed > 1e-12 of the bounding box diagonal squared"));
      const auto ts = static_cast<std::size_t>(t);
      face_normal_[ts] = n.normalized();
      center_[ts] = (a + b + c) / 3;
      radius_[ts] = std::max({(a - center_[ts]).norm(), (b - center_[ts]).norm(),
                              (c - center_[ts]).norm()});
      const std::array<Eigen::Vector3d, 3> x{a, b, c};
      for (int k = 0; k < 3; ++k) {  // angle-weighted vertex pseudo-normal
        const Eigen::Vector3d e1 = (x[(k + 1) % 3] - x[k]).normalized();
        const Eigen::Vector3d e2 = (x[(k + 2) % 3] - x[k]).normalized();
        const double angle = std::acos(std::clamp(e1.dot(e2), -1.0, 1.0));
        vertex_normal_[static_cast<std::size_t>(mesh_.triangles(t, k))] += angle * face_normal_[ts];
      }
    }
    // A sum that cancels (two triangles back to back: a surface folded onto itself) has no
    // direction: the vertex's first face normal stands in, so every normal stays a unit vector.
    std::vector<bool> cancelled(vertex_normal_.size());
    for (std::size_t v = 0; v < vertex_normal_.size(); ++v) {
      cancelled[v] = !(vertex_normal_[v].norm() > 1e-12);
      if (!cancelled[v]) vertex_normal_[v].normalize();
    }
    for (Index t = 0; t < nt; ++t)
      for (int k = 0; k < 3; ++k) {
        const auto v = static_cast<std::size_t>(mesh_.triangles(t, k));
        if (cancelled[v]) vertex_normal_[v] = face_normal_[static_cast<std::size_t>(t)], cancelled[v] = false;
      }
    // Edges: at most two triangles each, running through it in opposite directions.
    std::map<std::pair<Index, Index>, std::vector<std::pair<Index, int>>> edges;  // -> (t, +-1)
    for (Index t = 0; t < nt; ++t)
      for (int k = 0; k < 3; ++k) {
        const Index u = mesh_.triangles(t, k), v = mesh_.triangles(t, (k + 1) % 3);
        edges[{std::min(u, v), std::max(u, v)}].push_back({t, u < v ? 1 : -1});
      }
    for (const auto& [key, users] : edges) {
      if (users.size() > 2)
        throw Error(detail::concat(source_, ": edge (", key.first, ", ", key.second, ") is shared by ",
                                   users.size(), " triangles (", users[0].first, ", ",
                                   users[1].first, ", ", users[2].first,
                                   ", ...): non-manifold, allowed at most 2"));
      if (users.size() == 2 && users[0].second == users[1].second)
        throw Error(detail::concat(source_, ": triangles ", users[0].first, " and ", users[1].first,
                                   " run through their shared edge (", key.first, ", ", key.second,
                                   ") in the same direction: inconsistent orientation (flip one)"));
      Eigen::Vector3d n = Eigen::Vector3d::Zero();
      for (const auto& tu : users) n += face_normal_[static_cast<std::size_t>(tu.first)];
      edge_normal_[key] = n.norm() > 0 ? Eigen::Vector3d(n.normalized())
                                       : face_normal_[static_cast<std::size_t>(users[0].first)];
    }
  }

  /// The surface, as given.
  const SurfaceMesh& mesh() const { return mesh_; }

  SurfacePoint closest(const Eigen::Vector3d& x) const override {
    double best = std::numeric_limits<double>::infinity();
    Index best_t = -1;
    int best_feature = 0;
    Eigen::Vector3d best_point = Eigen::Vector3d::Zero();
    for (Index t = 0; t < mesh_.num_triangles(); ++t) {
      const auto ts = static_cast<std::size_t>(t);
      const double lower = (x - center_[ts]).norm() - radius_[ts];
      if (lower > 0 && lower * lower > best) continue;
      int feature = 0;
      const auto& [a, b, c] = corners(t);
      const Eigen::Vector3d p = closest_on_triangle(x, a, b, c, feature);
      const double d2 = (x - p).squaredNorm();
      if (d2 < best) best = d2, best_t = t, best_feature = feature, best_point = p;
    }
    const Eigen::Vector3d pseudo = pseudo_normal(best_t, best_feature);
    const Eigen::Vector3d d = x - best_point;
    const double dist = std::sqrt(best);
    const double sign = d.dot(pseudo) >= 0 ? 1.0 : -1.0;
    SurfacePoint s;
    s.point = best_point;
    s.gap = sign * dist;
    if (best_feature == 0 || !(dist > 1e-9 * scale_))
      s.normal = best_feature == 0 ? face_normal_[static_cast<std::size_t>(best_t)] : pseudo;
    else
      s.normal = sign * d / dist;
    return s;
  }

  std::string describe() const override {
    // The whole surface is part of a run's configuration: a checksum of its coordinates.
    std::uint64_t h = 1469598103934665603ull;
    auto mix = [&h](std::uint64_t v) { h = (h ^ v) * 1099511628211ull; };
    for (Index v = 0; v < mesh_.num_vertices(); ++v)
      for (int k = 0; k < 3; ++k) {
        std::uint64_t bits = 0;
        const double c = mesh_.vertices(v, k);
        std::memcpy(&bits, &c, sizeof bits);
        mix(bits);
      }
    for (Index t = 0; t < mesh_.num_triangles(); ++t)
      for (int k = 0; k < 3; ++k) mix(static_cast<std::uint64_t>(mesh_.triangles(t, k)));
    return detail::concat("surface(", source_, " ", mesh_.num_vertices(), "v ",
                          mesh_.num_triangles(), "t #", h, ")");
  }

 private:
  std::array<Eigen::Vector3d, 3> corners(Index t) const {
    return {mesh_.vertices.row(mesh_.triangles(t, 0)).transpose(),
            mesh_.vertices.row(mesh_.triangles(t, 1)).transpose(),
            mesh_.vertices.row(mesh_.triangles(t, 2)).transpose()};
  }

  /// The pseudo-normal of feature `f` of triangle t: 0 the face, 1..3 vertex f-1, 4..6 the edge
  /// from local vertex f-4 to the next.
  Eigen::Vector3d pseudo_normal(Index t, int f) const {
    if (f == 0) return face_normal_[static_cast<std::size_t>(t)];
    if (f <= 3) return vertex_normal_[static_cast<std::size_t>(mesh_.triangles(t, f - 1))];
    const Index u = mesh_.triangles(t, f - 4), v = mesh_.triangles(t, (f - 3) % 3);
    return edge_normal_.at({std::min(u, v), std::max(u, v)});
  }

  /// The nearest point of triangle (a, b, c) to p, by the Voronoi region of p (vertex, edge or
  /// face, in barycentric terms), and which feature it is on (see pseudo_normal).
  static Eigen::Vector3d closest_on_triangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                                             const Eigen::Vector3d& b, const Eigen::Vector3d& c,
                                             int& feature) {
    const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
    const double d1 = ab.dot(ap), d2 = ac.dot(ap);
    if (d1 <= 0 && d2 <= 0) return feature = 1, a;
    const Eigen::Vector3d bp = p - b;
    const double d3 = ab.dot(bp), d4 = ac.dot(bp);
    if (d3 >= 0 && d4 <= d3) return feature = 2, b;
    const double vc = d1 * d4 - d3 * d2;
    if (vc <= 0 && d1 >= 0 && d3 <= 0) return feature = 4, Eigen::Vector3d(a + d1 / (d1 - d3) * ab);
    const Eigen::Vector3d cp = p - c;
    const double d5 = ab.dot(cp), d6 = ac.dot(cp);
    if (d6 >= 0 && d5 <= d6) return feature = 3, c;
    const double vb = d5 * d2 - d1 * d6;
    if (vb <= 0 && d2 >= 0 && d6 <= 0) return feature = 6, Eigen::Vector3d(a + d2 / (d2 - d6) * ac);
    const double va = d3 * d6 - d5 * d4;
    if (va <= 0 && d4 - d3 >= 0 && d5 - d6 >= 0)
      return feature = 5, Eigen::Vector3d(b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b));
    const double s = 1 / (va + vb + vc);
    feature = 0;
    return a + ab * (vb * s) + ac * (vc * s);
  }

  SurfaceMesh mesh_;
  std::string source_;
  double scale_ = 0;
  std::vector<Eigen::Vector3d> face_normal_, center_, vertex_normal_;
  std::vector<double> radius_;
  std::map<std::pair<Index, Index>, Eigen::Vector3d> edge_normal_;
};

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_MESH_SURFACE_SHAPE_HPP
// ---- end coneflow/mesh/surface_shape.hpp ----

// material
// ---- begin coneflow/material/bingham.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_MATERIAL_BINGHAM_HPP
#define CONEFLOW_SINGLE_CONEFLOW_MATERIAL_BINGHAM_HPP
/// @file
/// Bingham viscoplastic fluid as a yield cone plus a viscous cost.

#include <array>
#include <cmath>
#include <limits>

#include <Eigen/Core>

// ---- begin coneflow/material/isotropic_compliance.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_MATERIAL_ISOTROPIC_COMPLIANCE_HPP
#define CONEFLOW_SINGLE_CONEFLOW_MATERIAL_ISOTROPIC_COMPLIANCE_HPP
/// @file
/// Validated isotropic elastic constants and their Voigt compliance (yield cones and fem).

#include <cmath>

#include <Eigen/Core>


namespace coneflow {

namespace detail {
/// Throws Error naming `field` unless `value` is finite and > 0.
inline void require_positive(const char* field, double value, const char* unit) {
  if (!(std::isfinite(value) && value > 0))
    throw_invalid(field, value, concat("finite and > 0 ", unit));
}
}  // namespace detail

/// Compliance C with eps = C sigma for Voigt stress (xx, yy, zz, xy, xz, yz) and engineering shear
/// strain [1/Pa] (the paper's eq. 7): 1/E on the normal diagonal, -nu/E off it, 2(1 + nu)/E on
/// the shear diagonal. E > 0 [Pa], -1 < nu <= 0.5; throws Error naming the field otherwise.
/// The incompressible limit nu = 0.5 is allowed: C is then singular (C m = (1 - 2 nu)/E m = 0
/// for a mean stress m = (1, 1, 1, 0, 0, 0)) but finite, and the mixed (Hellinger-Reissner) step
/// needs only C, with the mean stress acting as the multiplier of zero volume change. The
/// stiffness D = C^-1 (fem/elasticity.hpp) does not exist there. The one implementation:
/// fem's compliance_matrix() forwards here.
inline Eigen::Matrix<double, 6, 6> isotropic_compliance(double young, double poisson) {
  detail::require_positive("Young's modulus E", young, "[Pa]");
  if (!(std::isfinite(poisson) && poisson > -1.0 && poisson <= 0.5))
    detail::throw_invalid("Poisson's ratio nu", poisson, "-1 < nu <= 0.5");
  Eigen::Matrix<double, 6, 6> c = Eigen::Matrix<double, 6, 6>::Zero();
  c.topLeftCorner<3, 3>().setConstant(-poisson / young);
  for (int i = 0; i < 3; ++i) {
    c(i, i) = 1.0 / young;
    c(3 + i, 3 + i) = 2.0 * (1.0 + poisson) / young;
  }
  return c;
}

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_MATERIAL_ISOTROPIC_COMPLIANCE_HPP
// ---- end coneflow/material/isotropic_compliance.hpp ----
// ---- begin coneflow/material/node_context.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_MATERIAL_NODE_CONTEXT_HPP
#define CONEFLOW_SINGLE_CONEFLOW_MATERIAL_NODE_CONTEXT_HPP
/// @file
/// What a yield cone may know about the stress node it is applied to.

#include <Eigen/Core>

namespace coneflow {

/// Per-node data the step builder hands to a YieldCone: the state of the last step and the node's
/// share of the element. Stress in Voigt order (xx, yy, zz, xy, xz, yz), tension positive.
struct NodeContext {
  /// Stress at this node at the end of the last step [Pa]; non-associated cones read I1 from it.
  Eigen::Matrix<double, 6, 1> sigma_previous = Eigen::Matrix<double, 6, 1>::Zero();
  double weight = 1;  ///< integration weight of the node [m^3]: element volume / stress nodes
  double dt = 1;      ///< time step [s]
};

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_MATERIAL_NODE_CONTEXT_HPP
// ---- end coneflow/material/node_context.hpp ----
// ---- begin coneflow/material/stress_invariants.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_MATERIAL_STRESS_INVARIANTS_HPP
#define CONEFLOW_SINGLE_CONEFLOW_MATERIAL_STRESS_INVARIANTS_HPP
/// @file
/// Stress invariants in Voigt form (xx, yy, zz, xy, xz, yz; tension positive) and the rows that
/// write sqrt(J2) as a Euclidean norm, shared by every cone built on J2.

#include <cmath>
#include <limits>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>

namespace coneflow {

/// First invariant I1 = sxx + syy + szz [Pa] of a Voigt stress.
inline double stress_i1(const Eigen::Matrix<double, 6, 1>& sigma) {
  return sigma[0] + sigma[1] + sigma[2];
}

/// Second invariant of the deviator, J2 = [(sxx-syy)^2 + (syy-szz)^2 + (szz-sxx)^2]/6 + sxy^2 +
/// sxz^2 + syz^2 [Pa^2] (the paper's eq. 38). Voigt shears are tensor components.
inline double stress_j2(const Eigen::Matrix<double, 6, 1>& sigma) {
  const double a = sigma[0] - sigma[1], b = sigma[1] - sigma[2], c = sigma[2] - sigma[0];
  return (a * a + b * b + c * c) / 6.0 + sigma[3] * sigma[3] + sigma[4] * sigma[4] +
         sigma[5] * sigma[5];
}

/// The symmetric 3x3 stress tensor of a Voigt stress [Pa].
inline Eigen::Matrix3d stress_tensor(const Eigen::Matrix<double, 6, 1>& sigma) {
  Eigen::Matrix3d s;
  s << sigma[0], sigma[3], sigma[4],  //
      sigma[3], sigma[1], sigma[5],   //
      sigma[4], sigma[5], sigma[2];
  return s;
}

/// Principal stresses in ascending order (lambda_min, lambda_mid, lambda_max) [Pa]. Closed-form
/// 3x3 eigenvalues: no allocation, suitable per node.
inline Eigen::Vector3d principal_stresses(const Eigen::Matrix<double, 6, 1>& sigma) {
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig;
  eig.computeDirect(stress_tensor(sigma), Eigen::EigenvaluesOnly);
  return eig.eigenvalues();
}

namespace detail {

/// Utilisation of a cone "shear <= capacity" (e.g. sqrt(J2) <= k - alpha I1): shear / capacity,
/// so 0 at no shear and 1 on the surface; +infinity where the capacity is negative (beyond a
/// cone's apex: inadmissible whatever the shear) or zero with shear.
inline double cone_utilisation(double shear, double capacity) {
  if (capacity > 0) return shear / capacity;
  if (capacity == 0 && shear == 0) return 0;  // at the apex, no shear
  return std::numeric_limits<double>::infinity();
}

/// Writes into rows [first, first + 6) of H the paper's eq. 41 rows 2..7: (sxx - syy)/sqrt6,
/// (syy - szz)/sqrt6, (szz - sxx)/sqrt6, sxy, sxz, syz, times `sign`. Their squared norm is
/// J2(sigma); only stress differences enter, so a hydrostatic stress maps to zero.
template <class Derived>
void write_sqrt_j2_rows(Eigen::MatrixBase<Derived>& H, int first, double sign) {
  const double r = sign / std::sqrt(6.0);
  H(first + 0, 0) = r;
  H(first + 0, 1) = -r;
  H(first + 1, 1) = r;
  H(first + 1, 2) = -r;
  H(first + 2, 2) = r;
  H(first + 2, 0) = -r;
  for (int i = 0; i < 3; ++i) H(first + 3 + i, 3 + i) = sign;
}

}  // namespace detail
}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_MATERIAL_STRESS_INVARIANTS_HPP
// ---- end coneflow/material/stress_invariants.hpp ----

namespace coneflow {

/// Bingham fluid: yield stress tau_y [Pa] (in sqrt(J2), so simple shear flows at tau = tau_y +
/// eta gamma_dot), viscosity eta [Pa s], and an elastic bulk modulus K [Pa] for the volumetric part.
///
/// The deviator is split as dev(sigma) = s_y + s_v. The extra variables xi = s_v (6 Voigt
/// components, tensor shears) are the viscous stress; the cone bounds the plastic part,
/// sqrt(J2(sigma - s_v)) <= tau_y, as SOC(7) with d_0 = tau_y and rows 1..6 the eq. 41 rows
/// applied to sigma - s_v (H_extra = -those rows). The viscous dissipation potential
/// (dt/(4 eta)) s_v:s_v, s:s = sum of normal^2 + 2 sum of shear^2, is the cost 1/2 xi'P xi with
/// P = weight dt/(2 eta) diag(1, 1, 1, 2, 2, 2): its gradient P xi is the viscous strain increment
/// dt s_v/(2 eta) in Voigt (engineering shear). The cone sees only the deviator of s_v, so the
/// cost drives trace(s_v) to 0.
class Bingham {
 public:
  static constexpr int rows = 7;   ///< cone rows per stress node (YieldCone)
  static constexpr int extra = 6;  ///< extra variables per stress node (YieldCone)
  static constexpr const char* name = "Bingham";  ///< the model in reports
  /// The cones of one stress node, in row order (YieldCone).
  static constexpr std::array<ConeSpec, 1> cone_layout() {
    return {{ConeSpec{ConeKind::SecondOrder, 7}}};
  }

  /// tau_y [Pa] >= 0, eta [Pa s] > 0, K [Pa] > 0; throws Error on invalid input.
  Bingham(double yield_stress, double viscosity, double bulk_modulus)
      : tau_y_(yield_stress), eta_(viscosity), bulk_(bulk_modulus) {
    if (!(std::isfinite(yield_stress) && yield_stress >= 0))
      detail::throw_invalid("Bingham yield stress tau_y", yield_stress, "finite and >= 0 [Pa]");
    detail::require_positive("viscosity eta", viscosity, "[Pa s]");
    detail::require_positive("bulk modulus K", bulk_modulus, "[Pa]");
  }

  /// Volumetric compliance only, (1/(9K)) m m' with m = (1, 1, 1, 0, 0, 0) [1/Pa]: the deviatoric
  /// response is rigid-viscoplastic.
  Eigen::Matrix<double, 6, 6> compliance() const {
    Eigen::Matrix<double, 6, 6> c = Eigen::Matrix<double, 6, 6>::Zero();
    c.topLeftCorner<3, 3>().setConstant(1.0 / (9.0 * bulk_));
    return c;
  }

  /// s = (tau_y, J2 rows of sigma - s_v) in SOC(7).
  void node_map(const NodeContext&, Eigen::Matrix<double, rows, 6>& H_stress,
                Eigen::Matrix<double, rows, extra>& H_extra,
                Eigen::Matrix<double, rows, 1>& d) const {
    H_stress.setZero();
    H_extra.setZero();
    detail::write_sqrt_j2_rows(H_stress, 1, 1.0);
    detail::write_sqrt_j2_rows(H_extra, 1, -1.0);
    d.setZero();
    d[0] = tau_y_;
  }

  /// P = weight dt/(2 eta) diag(1, 1, 1, 2, 2, 2) [m^3 s/(Pa s) = m^3/Pa], q = 0.
  void extra_cost(const NodeContext& node, Eigen::Matrix<double, extra, extra>& P,
                  Eigen::Matrix<double, extra, 1>& q) const {
    const double f = node.weight * node.dt / (2 * eta_);
    P.setZero();
    for (int i = 0; i < 3; ++i) {
      P(i, i) = f;
      P(3 + i, 3 + i) = 2 * f;
    }
    q.setZero();
  }

  /// sqrt(J2(sigma)) - tau_y [Pa]: > 0 where the fluid flows.
  double yield_function(const Eigen::Matrix<double, 6, 1>& sigma) const {
    return std::sqrt(stress_j2(sigma)) - tau_y_;
  }
  /// sqrt(J2(sigma)) / tau_y: > 1 where the fluid flows (for tau_y = 0: 0 at no shear, +infinity
  /// with shear).
  double utilisation(const Eigen::Matrix<double, 6, 1>& sigma) const {
    return detail::cone_utilisation(std::sqrt(stress_j2(sigma)), tau_y_);
  }

  double yield_stress() const { return tau_y_; }   ///< tau_y [Pa]
  double viscosity() const { return eta_; }        ///< eta [Pa s]
  double bulk_modulus() const { return bulk_; }    ///< K [Pa]

 private:
  double tau_y_, eta_, bulk_;
};

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_MATERIAL_BINGHAM_HPP
// ---- end coneflow/material/bingham.hpp ----
// ---- begin coneflow/material/drucker_prager.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_MATERIAL_DRUCKER_PRAGER_HPP
#define CONEFLOW_SINGLE_CONEFLOW_MATERIAL_DRUCKER_PRAGER_HPP
/// @file
/// Drucker-Prager yield cone, the paper's eqs. 38-47: one SOC(7) per stress node.

#include <array>
#include <cmath>

#include <Eigen/Core>

// ---- begin coneflow/material/drucker_prager_fit.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_MATERIAL_DRUCKER_PRAGER_FIT_HPP
#define CONEFLOW_SINGLE_CONEFLOW_MATERIAL_DRUCKER_PRAGER_FIT_HPP
/// @file
/// Drucker-Prager cones fitted to a Mohr-Coulomb material (c, phi): the choice of fit and the
/// resulting (alpha, k) of F = alpha I1 + sqrt(J2) - k <= 0 (tension positive).

#include <cmath>

namespace coneflow {

/// How a Drucker-Prager cone is matched to Mohr-Coulomb (c, phi). With tension positive, MC reads
/// lambda_max (1 + sin phi) - lambda_min (1 - sin phi) <= 2 c cos phi; on the triaxial meridians
/// q = (2 c cos phi - 2 p0 sin phi) / (1 -+ sin phi) (compression: -, extension: +; p0 the
/// confining stress, negative in compression). Each fit below is derived in
/// docs/concepts/yield_cone.md and checked against those closed forms in tests/material.
enum class DruckerPragerFit {
  /// Through the triaxial-extension vertices (the inner vertices of the MC hexagon), so it cuts
  /// the hexagon ("middle circumscribed"): alpha = 2 sin phi / (sqrt3 (3 + sin phi)),
  /// k = 6 c cos phi / (sqrt3 (3 + sin phi)). The paper's eq. 39 (Wang et al. 2022).
  Extension,
  /// Through the triaxial-compression vertices (outer vertices: circumscribes the hexagon):
  /// alpha = 2 sin phi / (sqrt3 (3 - sin phi)), k = 6 c cos phi / (sqrt3 (3 - sin phi)).
  Compression,
  /// Inscribed: touches the sides of the hexagon, inside MC everywhere:
  /// alpha = sin phi / (sqrt3 sqrt(3 + sin^2 phi)), k = sqrt3 c cos phi / sqrt(3 + sin^2 phi).
  Inscribed,
  /// Plane-strain match for associated flow (zero out-of-plane plastic strain gives the MC
  /// in-plane strength): alpha = tan phi / sqrt(9 + 12 tan^2 phi), k = 3 c / sqrt(9 + 12 tan^2 phi).
  /// The fit of Bui et al. (2008).
  PlaneStrain,
  /// The paper's choice, eq. 39 (= Extension).
  Paper = Extension
};

/// Stable lowercase name of a fit, for messages and reports.
constexpr const char* to_string(DruckerPragerFit fit) {
  switch (fit) {
    case DruckerPragerFit::Extension: return "extension";
    case DruckerPragerFit::Compression: return "compression";
    case DruckerPragerFit::Inscribed: return "inscribed";
    case DruckerPragerFit::PlaneStrain: return "plane_strain";
  }
  return "unknown";
}

/// Drucker-Prager (alpha, k): alpha [-] multiplies I1, k [Pa] is sqrt(J2) at I1 = 0.
struct DruckerPragerParameters {
  double alpha = 0;  ///< friction coefficient on I1 [-]
  double k = 0;  ///< strength in pure shear [Pa]
};

/// (alpha, k) of `fit` for cohesion c [Pa] and friction angle phi [rad]. No validation here (the
/// models validate their inputs); the formulas are those listed at DruckerPragerFit.
inline DruckerPragerParameters drucker_prager_parameters(DruckerPragerFit fit, double c,
                                                         double phi) {
  const double s = std::sin(phi), co = std::cos(phi), r3 = std::sqrt(3.0);
  switch (fit) {
    case DruckerPragerFit::Extension:
      return {2 * s / (r3 * (3 + s)), 6 * c * co / (r3 * (3 + s))};
    case DruckerPragerFit::Compression:
      return {2 * s / (r3 * (3 - s)), 6 * c * co / (r3 * (3 - s))};
    case DruckerPragerFit::Inscribed: {
      const double root = std::sqrt(3 + s * s);
      return {s / (r3 * root), r3 * c * co / root};
    }
    case DruckerPragerFit::PlaneStrain: {
      // tan phi / sqrt(9 + 12 tan^2) = sin phi / sqrt(9 + 3 sin^2): the second form stays finite
      // for every phi < 90 degrees without forming tan.
      const double root = std::sqrt(9 + 3 * s * s);
      return {s / root, 3 * c * co / root};
    }
  }
  return {};
}

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_MATERIAL_DRUCKER_PRAGER_FIT_HPP
// ---- end coneflow/material/drucker_prager_fit.hpp ----
// ---- begin coneflow/material/frictional_strength.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_MATERIAL_FRICTIONAL_STRENGTH_HPP
#define CONEFLOW_SINGLE_CONEFLOW_MATERIAL_FRICTIONAL_STRENGTH_HPP
/// @file
/// Validated Mohr-Coulomb strength parameters (c, phi, psi), shared by the frictional cones, and
/// the elastic-frictional part the frictional cones' constructors share.

#include <cmath>

#include <Eigen/Core>


namespace coneflow {

/// Cohesion c [Pa], friction angle phi [rad] and dilation angle psi [rad] of a frictional
/// material. The constructor validates: c >= 0 and finite, 0 <= phi < pi/2, 0 <= psi <= phi,
/// and c > 0 when phi = 0 (a cone with neither cohesion nor friction has no strength and no
/// interior). Throws Error naming the field, the value and the allowed range.
struct FrictionalStrength {
  double cohesion = 0;  ///< c [Pa]
  double friction = 0;  ///< phi [rad]
  double dilation = 0;  ///< psi [rad]; psi < phi is non-associated flow

  /// c [Pa], phi and psi [rad], checked as said above.
  FrictionalStrength(double c, double phi, double psi) : cohesion(c), friction(phi), dilation(psi) {
    const double half_pi = std::acos(-1.0) / 2;
    if (!(std::isfinite(c) && c >= 0)) detail::throw_invalid("cohesion c", c, "finite and >= 0 [Pa]");
    if (!(phi >= 0 && phi < half_pi))
      detail::throw_invalid("friction angle phi", phi,
                            "0 <= phi < pi/2 [rad] (0 to 90 degrees, 90 excluded)");
    if (!(psi >= 0 && psi <= phi))
      detail::throw_invalid("dilation angle psi", psi,
                            detail::concat("0 <= psi <= phi = ", phi, " [rad]"));
    if (c == 0 && phi == 0)
      throw Error("cohesion c = 0 with friction angle phi = 0 is invalid: the material has no "
                  "strength; c > 0 is required when phi = 0");
  }

  /// Whether the flow is associated (psi = phi, compared exactly): the plastic strain rate is
  /// then normal to the yield surface and the materials skip their non-associated terms (a
  /// separate flow cone of angle psi).
  bool associated() const { return dilation == friction; }
};

namespace detail {

/// What DruckerPrager and MohrCoulomb (and so Tresca) hold alike: isotropic elasticity (E, nu)
/// with its compliance, built once, and the strength (c, phi, psi); the constructor validates
/// all five (E, nu first, as isotropic_compliance does) and throws Error.
class FrictionalElasticity {
 public:
  FrictionalElasticity(double young, double poisson, double cohesion, double friction,
                       double dilation)
      : compliance_(isotropic_compliance(young, poisson)),
        young_(young),
        poisson_(poisson),
        strength_(cohesion, friction, dilation) {}

  /// Elastic compliance [1/Pa], Voigt with engineering shear.
  Eigen::Matrix<double, 6, 6> compliance() const { return compliance_; }
  double young() const { return young_; }                           ///< E [Pa]
  double poisson() const { return poisson_; }                       ///< nu [-]
  const FrictionalStrength& strength() const { return strength_; }  ///< c, phi, psi

 private:
  Eigen::Matrix<double, 6, 6> compliance_;
  double young_, poisson_;
  FrictionalStrength strength_;
};

}  // namespace detail

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_MATERIAL_FRICTIONAL_STRENGTH_HPP
// ---- end coneflow/material/frictional_strength.hpp ----

namespace coneflow {

namespace detail {
constexpr const char* drucker_prager_name(DruckerPragerFit fit) {
  switch (fit) {
    case DruckerPragerFit::Extension: return "DruckerPrager(extension)";
    case DruckerPragerFit::Compression: return "DruckerPrager(compression)";
    case DruckerPragerFit::Inscribed: return "DruckerPrager(inscribed)";
    case DruckerPragerFit::PlaneStrain: return "DruckerPrager(plane_strain)";
  }
  return "DruckerPrager";
}
}  // namespace detail

/// Drucker-Prager material F = alpha I1 + sqrt(J2) - k <= 0 (tension positive), elastic (E, nu)
/// inside, with (alpha, k) fitted to Mohr-Coulomb (c, phi) by `Fit` (default: the paper's eq. 39,
/// the triaxial-extension fit).
///
/// Cone (eqs. 40-43): s = H sigma + d in SOC(7), s_0 = -alpha' I1 + k_tilde and s_1..6 =
/// ((sxx - syy)/sqrt6, (syy - szz)/sqrt6, (szz - sxx)/sqrt6, sxy, sxz, syz), whose norm is
/// sqrt(J2). Associated (psi = phi): alpha' = alpha, k_tilde = k. Non-associated (psi < phi, eqs.
/// 45-47, Krabbenhoft et al. 2012): alpha' is the same fit evaluated at psi and k_tilde = k -
/// (alpha - alpha') I1_previous with I1 of NodeContext::sigma_previous, so that the cone's normal
/// is the plastic potential's gradient and the cone agrees with F at the last step's I1.
///
/// Apex (a departure from the paper, which does not treat it): with psi < phi the step cone's
/// mean-stress slope is alpha' < alpha, so a node pulled into tension can end a step with I1
/// beyond the apex k / alpha of F, and the next step's k_tilde = k - (alpha - alpha') I1 is then
/// negative: an empty cone, the whole step infeasible (seen in the soil column at the crest).
/// Nodes whose previous stress is within apex_margin k of the apex (k - alpha I1 <= apex_margin
/// k) therefore use the associated cone (alpha, k) for the step: it contains the apex, so the
/// step is feasible, and its normal there is a pure volumetric expansion (the tensile separation
/// of a cohesive soil), after which the node is back on F.
template <DruckerPragerFit Fit = DruckerPragerFit::Paper>
class DruckerPrager : public detail::FrictionalElasticity {
 public:
  static constexpr int rows = 7;   ///< cone rows per stress node (YieldCone)
  static constexpr int extra = 0;  ///< extra variables per stress node (YieldCone)
  static constexpr DruckerPragerFit fit = Fit;  ///< the fit of (alpha, k) to (c, phi)
  static constexpr const char* name = detail::drucker_prager_name(Fit);  ///< the model in reports
  /// The cones of one stress node, in row order (YieldCone).
  static constexpr std::array<ConeSpec, 1> cone_layout() {
    return {{ConeSpec{ConeKind::SecondOrder, 7}}};
  }

  /// Associated flow (psi = phi). E [Pa], nu, c [Pa], phi [rad]; throws Error on invalid input.
  DruckerPrager(double young, double poisson, double cohesion, double friction)
      : DruckerPrager(young, poisson, cohesion, friction, friction) {}

  /// Non-associated flow with dilation angle psi [rad], 0 <= psi <= phi.
  DruckerPrager(double young, double poisson, double cohesion, double friction, double dilation)
      : FrictionalElasticity(young, poisson, cohesion, friction, dilation) {
    const DruckerPragerParameters yield = drucker_prager_parameters(Fit, cohesion, friction);
    alpha_ = yield.alpha;
    k_ = yield.k;
    alpha_flow_ = strength().associated()
                      ? alpha_
                      : drucker_prager_parameters(Fit, cohesion, dilation).alpha;
  }

  /// Fills the node's cone map (see the class comment); H_extra is empty (no extra variables).
  void node_map(const NodeContext& node, Eigen::Matrix<double, rows, 6>& H_stress,
                Eigen::Matrix<double, rows, extra>& /*H_extra*/,
                Eigen::Matrix<double, rows, 1>& d) const {
    // One apex test per node for both alpha' and k_tilde.
    const bool associated = associated_at(node);
    H_stress.setZero();
    H_stress.template block<1, 3>(0, 0).setConstant(-flow_alpha(associated));
    detail::write_sqrt_j2_rows(H_stress, 1, 1.0);
    d.setZero();
    d[0] = k_tilde(node, associated);
  }

  /// No extra variables, no cost.
  void extra_cost(const NodeContext&, Eigen::Matrix<double, extra, extra>&,
                  Eigen::Matrix<double, extra, 1>&) const {}

  /// The material's yield function alpha I1 + sqrt(J2) - k [Pa] (with phi, also when psi < phi).
  double yield_function(const Eigen::Matrix<double, 6, 1>& sigma) const {
    return alpha_ * stress_i1(sigma) + std::sqrt(stress_j2(sigma)) - k_;
  }

  /// sqrt(J2) / (k - alpha I1): 0 at no shear, 1 on the yield surface, > 1 outside (+infinity
  /// beyond the apex).
  double utilisation(const Eigen::Matrix<double, 6, 1>& sigma) const {
    return detail::cone_utilisation(std::sqrt(stress_j2(sigma)), k_ - alpha_ * stress_i1(sigma));
  }

  /// Relative distance from the apex below which a non-associated node uses the associated
  /// cone (see the class comment). Small enough not to matter away from tension (2% of k), large
  /// enough that the step cone keeps an interior (radius >= apex_margin k at I1_previous).
  static constexpr double apex_margin = 0.02;

  /// Whether the node's previous stress is at (or beyond) the apex of F in the sense above.
  bool near_apex(const NodeContext& node) const {
    return k_ - alpha_ * stress_i1(node.sigma_previous) <= apex_margin * k_;
  }

  /// alpha' of this node's step cone [-]: alpha_flow(), or alpha near the apex.
  double flow_alpha(const NodeContext& node) const { return flow_alpha(associated_at(node)); }

  /// k_tilde of eq. 46 for this node [Pa] (= k when associated or near the apex).
  double k_tilde(const NodeContext& node) const { return k_tilde(node, associated_at(node)); }

  double alpha() const { return alpha_; }            ///< alpha of F [-]
  double k() const { return k_; }                    ///< k of F [Pa]
  double alpha_flow() const { return alpha_flow_; }  ///< alpha' of the plastic potential [-]

 private:
  /// Whether this node's step cone is the associated one (alpha, k): psi = phi, or near the apex.
  bool associated_at(const NodeContext& node) const {
    return strength().associated() || near_apex(node);
  }
  double flow_alpha(bool associated) const { return associated ? alpha_ : alpha_flow_; }
  double k_tilde(const NodeContext& node, bool associated) const {
    if (associated) return k_;
    return k_ - (alpha_ - alpha_flow_) * stress_i1(node.sigma_previous);
  }

  double alpha_ = 0, k_ = 0, alpha_flow_ = 0;
};

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_MATERIAL_DRUCKER_PRAGER_HPP
// ---- end coneflow/material/drucker_prager.hpp ----
// ---- begin coneflow/material/elastic.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_MATERIAL_ELASTIC_HPP
#define CONEFLOW_SINGLE_CONEFLOW_MATERIAL_ELASTIC_HPP
/// @file
/// Linear elasticity as a (trivial) yield cone: no cone rows, for elastic analyses.

#include <array>
#include <limits>

#include <Eigen/Core>


namespace coneflow {

/// Isotropic linear elastic material (E [Pa], nu): rows = extra = 0, so the step builder adds no
/// cone at its stress nodes; only compliance() matters.
class Elastic {
 public:
  static constexpr int rows = 0;   ///< cone rows per stress node (YieldCone)
  static constexpr int extra = 0;  ///< extra variables per stress node (YieldCone)
  static constexpr const char* name = "Elastic";  ///< the model in reports
  /// The cones of one stress node, in row order (YieldCone).
  static constexpr std::array<ConeSpec, 0> cone_layout() { return {}; }

  /// E [Pa] > 0, -1 < nu < 0.5; throws Error otherwise.
  Elastic(double young, double poisson)
      : compliance_(isotropic_compliance(young, poisson)), young_(young), poisson_(poisson) {}

  Eigen::Matrix<double, 6, 6> compliance() const { return compliance_; }  ///< [1/Pa]

  /// The node's cone map s = H_stress sigma + H_extra xi + d (YieldCone).
  void node_map(const NodeContext&, Eigen::Matrix<double, rows, 6>&,
                Eigen::Matrix<double, rows, extra>&, Eigen::Matrix<double, rows, 1>&) const {}
  /// The extra variables' quadratic cost (YieldCone): none here.
  void extra_cost(const NodeContext&, Eigen::Matrix<double, extra, extra>&,
                  Eigen::Matrix<double, extra, 1>&) const {}

  /// No yield surface: -infinity (every stress is admissible).
  double yield_function(const Eigen::Matrix<double, 6, 1>&) const {
    return -std::numeric_limits<double>::infinity();
  }
  /// Always 0: an elastic material is never at yield.
  double utilisation(const Eigen::Matrix<double, 6, 1>&) const { return 0; }

  double young() const { return young_; }      ///< E [Pa]
  double poisson() const { return poisson_; }  ///< nu [-]

 private:
  Eigen::Matrix<double, 6, 6> compliance_;
  double young_, poisson_;
};

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_MATERIAL_ELASTIC_HPP
// ---- end coneflow/material/elastic.hpp ----
// ---- begin coneflow/material/mohr_coulomb.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_MATERIAL_MOHR_COULOMB_HPP
#define CONEFLOW_SINGLE_CONEFLOW_MATERIAL_MOHR_COULOMB_HPP
/// @file
/// Exact 3D Mohr-Coulomb as a conic constraint: two 3x3 PSD cones and one linear inequality per
/// stress node.

#include <array>
#include <cmath>

#include <Eigen/Core>


namespace coneflow {

/// Mohr-Coulomb material, tension positive: lambda_max(sigma)(1 + sin phi) - lambda_min(sigma)
/// (1 - sin phi) <= 2 c cos phi, elastic (E, nu) inside.
///
/// Cone: extra variables xi = (a, b) bound the principal stresses, a >= lambda_max and b <=
/// lambda_min, written as a I - sigma >= 0 and sigma - b I >= 0 (PSD 3x3, rows 0-5 and 6-11 in the
/// svec order of conic/cone.hpp: lower triangle by columns, off-diagonals times sqrt2; the Voigt
/// shears are tensor components), and k_tilde - a (1 + sin psi) + b (1 - sin psi) >= 0 (row 12).
/// For psi = phi, k_tilde = 2 c cos phi and the set of admissible sigma is exactly MC (take a =
/// lambda_max, b = lambda_min; any other feasible (a, b) makes row 12 smaller).
///
/// Non-associated flow (psi < phi), the same construction as the paper's eq. 46 for
/// Drucker-Prager: writing MC as (lambda_max - lambda_min) + (lambda_max + lambda_min) sin phi <=
/// 2 c cos phi, the friction term is split into sin psi (kept in the cone, so that the cone's
/// normal is the gradient of the MC plastic potential with psi) and (sin phi - sin psi) times
/// (lambda_max + lambda_min) of NodeContext::sigma_previous, moved into k_tilde = 2 c cos phi -
/// (sin phi - sin psi)(lambda_max + lambda_min)_previous. At sigma = sigma_previous the cone
/// coincides with MC.
///
/// Apex: as for DruckerPrager, a node whose previous stress is within apex_margin 2 c cos phi of
/// the apex (2 c cos phi - (lambda_max + lambda_min) sin phi <= apex_margin 2 c cos phi, or
/// beyond it in tension) uses the associated cone for the step; otherwise k_tilde could be
/// negative and the step infeasible.
class MohrCoulomb : public detail::FrictionalElasticity {
 public:
  static constexpr int rows = 13;   ///< cone rows per stress node (YieldCone)
  static constexpr int extra = 2;  ///< extra variables per stress node (YieldCone)
  static constexpr const char* name = "MohrCoulomb";  ///< the model in reports
  /// The cones of one stress node, in row order (YieldCone).
  static constexpr std::array<ConeSpec, 3> cone_layout() {
    return {{ConeSpec{ConeKind::PositiveSemidefinite, 3},
             ConeSpec{ConeKind::PositiveSemidefinite, 3}, ConeSpec{ConeKind::Nonnegative, 1}}};
  }

  /// Associated flow. E [Pa], nu, c [Pa], phi [rad]; throws Error on invalid input.
  MohrCoulomb(double young, double poisson, double cohesion, double friction)
      : MohrCoulomb(young, poisson, cohesion, friction, friction) {}

  /// Non-associated flow with dilation angle psi [rad], 0 <= psi <= phi.
  MohrCoulomb(double young, double poisson, double cohesion, double friction, double dilation)
      : FrictionalElasticity(young, poisson, cohesion, friction, dilation),
        sin_phi_(std::sin(friction)),
        sin_psi_(strength().associated() ? sin_phi_ : std::sin(dilation)),
        two_c_cos_phi_(2 * cohesion * std::cos(friction)) {
    // The constant part of the map, built once: Voigt component v is tensor entry (i, j).
    constexpr int ti[6] = {0, 1, 2, 1, 2, 2}, tj[6] = {0, 1, 2, 0, 0, 1};
    H_stress_.setZero();
    H_extra_.setZero();
    for (int v = 0; v < 6; ++v) {
      const int r = svec_index(3, ti[v], tj[v]);
      const double scale = v < 3 ? 1.0 : std::sqrt(2.0);
      H_stress_(r, v) = -scale;      // svec(a I - sigma)
      H_stress_(6 + r, v) = scale;   // svec(sigma - b I)
      if (v < 3) {
        H_extra_(r, 0) = 1;
        H_extra_(6 + r, 1) = -1;
      }
    }
    H_extra_(12, 0) = -(1 + sin_psi_);
    H_extra_(12, 1) = 1 - sin_psi_;
  }

  /// Fills the node's map (see the class comment); xi = (a, b) [Pa].
  void node_map(const NodeContext& node, Eigen::Matrix<double, rows, 6>& H_stress,
                Eigen::Matrix<double, rows, extra>& H_extra,
                Eigen::Matrix<double, rows, 1>& d) const {
    H_stress = H_stress_;
    H_extra = H_extra_;
    d.setZero();
    d[12] = two_c_cos_phi_;
    if (strength().associated()) return;
    // The eigenvalues of sigma_previous once per node, for both the apex test and k_tilde.
    const Eigen::Vector3d l = principal_stresses(node.sigma_previous);
    if (near_apex(l)) {
      H_extra(12, 0) = -(1 + sin_phi_);
      H_extra(12, 1) = 1 - sin_phi_;
    } else {
      d[12] = k_tilde(l);
    }
  }

  /// (a, b) carry no cost.
  void extra_cost(const NodeContext&, Eigen::Matrix<double, extra, extra>& P,
                  Eigen::Matrix<double, extra, 1>& q) const {
    P.setZero();
    q.setZero();
  }

  /// lambda_max (1 + sin phi) - lambda_min (1 - sin phi) - 2 c cos phi [Pa] (twice the usual
  /// tau-form).
  double yield_function(const Eigen::Matrix<double, 6, 1>& sigma) const {
    const Eigen::Vector3d l = principal_stresses(sigma);
    return l[2] * (1 + sin_phi_) - l[0] * (1 - sin_phi_) - two_c_cos_phi_;
  }

  /// (lambda_max - lambda_min) / (2 c cos phi - (lambda_max + lambda_min) sin phi): 0 at no
  /// shear, 1 on the surface (+infinity beyond the apex).
  double utilisation(const Eigen::Matrix<double, 6, 1>& sigma) const {
    const Eigen::Vector3d l = principal_stresses(sigma);
    return detail::cone_utilisation(l[2] - l[0], two_c_cos_phi_ - (l[2] + l[0]) * sin_phi_);
  }

  /// See the class comment (apex).
  static constexpr double apex_margin = 0.02;

  /// Whether the node's previous stress is within apex_margin of the apex of MC, or beyond it.
  bool near_apex(const NodeContext& node) const {
    return near_apex(principal_stresses(node.sigma_previous));
  }

  /// k_tilde of row 12 for this node [Pa] (= 2 c cos phi when associated or near the apex).
  double k_tilde(const NodeContext& node) const {
    if (strength().associated()) return two_c_cos_phi_;
    const Eigen::Vector3d l = principal_stresses(node.sigma_previous);
    return near_apex(l) ? two_c_cos_phi_ : k_tilde(l);
  }

 private:
  /// near_apex and k_tilde (non-associated, away from the apex) of the previous stress's
  /// principal values l (ascending) [Pa].
  bool near_apex(const Eigen::Vector3d& l) const {
    return two_c_cos_phi_ - (l[2] + l[0]) * sin_phi_ <= apex_margin * two_c_cos_phi_;
  }
  double k_tilde(const Eigen::Vector3d& l) const {
    return two_c_cos_phi_ - (sin_phi_ - sin_psi_) * (l[2] + l[0]);
  }

  double sin_phi_, sin_psi_, two_c_cos_phi_;
  Eigen::Matrix<double, rows, 6> H_stress_;
  Eigen::Matrix<double, rows, extra> H_extra_;
};

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_MATERIAL_MOHR_COULOMB_HPP
// ---- end coneflow/material/mohr_coulomb.hpp ----
// ---- begin coneflow/material/newtonian.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_MATERIAL_NEWTONIAN_HPP
#define CONEFLOW_SINGLE_CONEFLOW_MATERIAL_NEWTONIAN_HPP
/// @file
/// Newtonian fluid: the Bingham cone with zero yield stress.


namespace coneflow {

/// Newtonian fluid, viscosity eta [Pa s], bulk modulus K [Pa]: Bingham with tau_y = 0. The node
/// keeps Bingham's SOC(7) with d = 0, which forces dev(sigma) = dev(s_v): the whole deviator is
/// viscous. (That cone has no interior; the interior-point method still solves it, see
/// tests/material. It keeps one code path for both fluids and lets the step builder treat the
/// viscous stress as an ordinary extra variable.)
class Newtonian : public Bingham {
 public:
  static constexpr const char* name = "Newtonian";  ///< the model in reports
  /// No yield stress: utilisation() is +infinity for any shear, not a bound (yield_cone.hpp).
  static constexpr bool has_strength = false;

  /// eta [Pa s] > 0, K [Pa] > 0; throws Error on invalid input.
  Newtonian(double viscosity, double bulk_modulus) : Bingham(0.0, viscosity, bulk_modulus) {}
};

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_MATERIAL_NEWTONIAN_HPP
// ---- end coneflow/material/newtonian.hpp ----
// ---- begin coneflow/material/tresca.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_MATERIAL_TRESCA_HPP
#define CONEFLOW_SINGLE_CONEFLOW_MATERIAL_TRESCA_HPP
/// @file
/// Tresca yield cone: Mohr-Coulomb at phi = 0.


namespace coneflow {

/// Tresca material lambda_max - lambda_min <= 2 s_u, with s_u [Pa] the undrained shear strength
/// (for a weightless strip footing in plane strain: N_c = 2 + pi). The Mohr-Coulomb cone at
/// phi = 0: two PSD(3) cones and one linear row per node, extra (a, b).
class Tresca : public MohrCoulomb {
 public:
  static constexpr const char* name = "Tresca";  ///< the model in reports

  /// E [Pa], nu, s_u [Pa] > 0; throws Error on invalid input.
  Tresca(double young, double poisson, double undrained_strength)
      : MohrCoulomb(young, poisson, checked(undrained_strength), 0.0) {}

  double undrained_strength() const { return strength().cohesion; }  ///< s_u [Pa]

 private:
  static double checked(double su) {
    detail::require_positive("undrained shear strength s_u", su, "[Pa]");
    return su;
  }
};

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_MATERIAL_TRESCA_HPP
// ---- end coneflow/material/tresca.hpp ----
// ---- begin coneflow/material/von_mises.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_MATERIAL_VON_MISES_HPP
#define CONEFLOW_SINGLE_CONEFLOW_MATERIAL_VON_MISES_HPP
/// @file
/// von Mises yield cone: sqrt(J2) <= k, one SOC(7) per stress node.

#include <array>
#include <cmath>

#include <Eigen/Core>


namespace coneflow {

/// von Mises material sqrt(J2) <= k, elastic (E, nu) inside. k [Pa] is the strength in pure
/// shear: the footing benchmark's "sqrt(J2) <= c" takes k = c (the undrained strength, for which
/// a weightless strip footing in plane strain gives N_c = 2 + pi); the uniaxial yield stress is
/// sqrt(3) k (use from_uniaxial). Cone: Drucker-Prager's eq. 41 rows with alpha = 0, d_0 = k.
class VonMises {
 public:
  static constexpr int rows = 7;   ///< cone rows per stress node (YieldCone)
  static constexpr int extra = 0;  ///< extra variables per stress node (YieldCone)
  static constexpr const char* name = "VonMises";  ///< the model in reports
  /// The cones of one stress node, in row order (YieldCone).
  static constexpr std::array<ConeSpec, 1> cone_layout() {
    return {{ConeSpec{ConeKind::SecondOrder, 7}}};
  }

  /// E [Pa], nu, k = shear strength [Pa] (> 0); throws Error on invalid input.
  VonMises(double young, double poisson, double k)
      : compliance_(isotropic_compliance(young, poisson)), k_(k) {
    detail::require_positive("von Mises shear strength k", k, "[Pa]");
  }

  /// From the uniaxial yield stress sigma_y [Pa]: k = sigma_y / sqrt3.
  static VonMises from_uniaxial(double young, double poisson, double sigma_y) {
    detail::require_positive("uniaxial yield stress sigma_y", sigma_y, "[Pa]");
    return VonMises(young, poisson, sigma_y / std::sqrt(3.0));
  }

  Eigen::Matrix<double, 6, 6> compliance() const { return compliance_; }  ///< [1/Pa]

  /// s = (k, sqrt(J2) rows of eq. 41) in SOC(7).
  void node_map(const NodeContext&, Eigen::Matrix<double, rows, 6>& H_stress,
                Eigen::Matrix<double, rows, extra>&, Eigen::Matrix<double, rows, 1>& d) const {
    H_stress.setZero();
    detail::write_sqrt_j2_rows(H_stress, 1, 1.0);
    d.setZero();
    d[0] = k_;
  }

  /// The extra variables' quadratic cost (YieldCone): none here.
  void extra_cost(const NodeContext&, Eigen::Matrix<double, extra, extra>&,
                  Eigen::Matrix<double, extra, 1>&) const {}

  /// sqrt(J2) - k [Pa].
  double yield_function(const Eigen::Matrix<double, 6, 1>& sigma) const {
    return std::sqrt(stress_j2(sigma)) - k_;
  }
  /// sqrt(J2) / k.
  double utilisation(const Eigen::Matrix<double, 6, 1>& sigma) const {
    return std::sqrt(stress_j2(sigma)) / k_;
  }

  double k() const { return k_; }  ///< shear strength [Pa]

 private:
  Eigen::Matrix<double, 6, 6> compliance_;
  double k_;
};

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_MATERIAL_VON_MISES_HPP
// ---- end coneflow/material/von_mises.hpp ----
// ---- begin coneflow/material/yield_cone.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_MATERIAL_YIELD_CONE_HPP
#define CONEFLOW_SINGLE_CONEFLOW_MATERIAL_YIELD_CONE_HPP
/// @file
/// The YieldCone concept: what a material type must provide so that the step builder can impose
/// its yield condition at every stress node as a conic constraint. See docs/concepts/yield_cone.md.
///
/// A model Y provides (one stress node; fixed sizes, so nothing allocates per node):
///
///     static constexpr int rows;          // cone rows per node (>= 0)
///     static constexpr int extra;         // extra local variables xi per node (>= 0; > 0 only
///                                          // with rows > 0)
///     static constexpr std::array<ConeSpec, N> cone_layout();   // the node's cones in row order,
///                                          // rows summing to `rows`
///     static constexpr const char* name;
///     Eigen::Matrix<double, 6, 6> compliance() const;           // elastic, 1/Pa
///     void node_map(const NodeContext&, Eigen::Matrix<double, rows, 6>& H_stress,
///                   Eigen::Matrix<double, rows, extra>& H_extra,
///                   Eigen::Matrix<double, rows, 1>& d) const;
///     void extra_cost(const NodeContext&, Eigen::Matrix<double, extra, extra>& P,
///                     Eigen::Matrix<double, extra, 1>& q) const;
///     double yield_function(const Eigen::Matrix<double, 6, 1>& sigma) const;   // <= 0 admissible
///     double utilisation(const Eigen::Matrix<double, 6, 1>& sigma) const;      // 0 .. 1 on surface
///
/// The node's condition is s = H_stress sigma + H_extra xi + d in K(cone_layout()), with the
/// objective term 1/2 xi' P xi + q' xi (already multiplied by the node's weight).
///
/// Optional: `static constexpr bool has_strength;` whether utilisation() is a meaningful bound
/// (yield_cone_has_strength; default rows > 0). A type whose cone bounds no stress declares it
/// false (Newtonian: its utilisation is +infinity for any shear).

#include <array>
#include <iterator>
#include <type_traits>
#include <utility>

#include <Eigen/Core>


namespace coneflow {

namespace detail {

/// ConeSpec::rows() as a constant expression (ConeSpec's own member is not constexpr).
constexpr Index constexpr_cone_rows(const ConeSpec& c) {
  return c.kind == ConeKind::PositiveSemidefinite ? c.dim * (c.dim + 1) / 2 : c.dim;
}

/// Rows taken by a cone layout (any range of ConeSpec), usable in constant expressions.
template <class Layout>
constexpr Index constexpr_layout_rows(const Layout& layout) {
  Index total = 0;
  for (const ConeSpec& c : layout) total += constexpr_cone_rows(c);
  return total;
}

template <class T>
using remove_cvref_t = std::remove_cv_t<std::remove_reference_t<T>>;

template <class Y, class = void>
struct yc_has_rows : std::false_type {};
template <class Y>
struct yc_has_rows<Y, std::void_t<decltype(Y::rows)>>
    : std::bool_constant<std::is_same_v<remove_cvref_t<decltype(Y::rows)>, int>> {};

template <class Y, class = void>
struct yc_has_extra : std::false_type {};
template <class Y>
struct yc_has_extra<Y, std::void_t<decltype(Y::extra)>>
    : std::bool_constant<std::is_same_v<remove_cvref_t<decltype(Y::extra)>, int>> {};

template <class Y, bool = yc_has_rows<Y>::value && yc_has_extra<Y>::value>
struct yc_sizes_valid : std::false_type {};
template <class Y>
struct yc_sizes_valid<Y, true>
    : std::bool_constant<(Y::rows >= 0 && Y::extra >= 0 && (Y::extra == 0 || Y::rows > 0))> {};

// cone_layout() must be a constant expression whose elements are ConeSpec.
template <class Y, class = void>
struct yc_has_layout : std::false_type {};
template <class Y>
struct yc_has_layout<
    Y, std::void_t<std::integral_constant<Index, constexpr_layout_rows(Y::cone_layout())>,
                   std::enable_if_t<std::is_same_v<
                       remove_cvref_t<decltype(*std::begin(Y::cone_layout()))>, ConeSpec>>>>
    : std::true_type {};

template <class Y, bool = yc_has_layout<Y>::value && yc_sizes_valid<Y>::value>
struct yc_layout_matches_rows : std::false_type {};
template <class Y>
struct yc_layout_matches_rows<Y, true>
    : std::bool_constant<constexpr_layout_rows(Y::cone_layout()) == Y::rows> {};

template <class Y, class = void>
struct yc_has_compliance : std::false_type {};
template <class Y>
struct yc_has_compliance<Y, std::void_t<decltype(std::declval<const Y&>().compliance())>>
    : std::is_convertible<decltype(std::declval<const Y&>().compliance()),
                          Eigen::Matrix<double, 6, 6>> {};

template <class Y, class = void>
struct yc_node_map_call : std::false_type {};
template <class Y>
struct yc_node_map_call<
    Y, std::void_t<decltype(std::declval<const Y&>().node_map(
           std::declval<const NodeContext&>(), std::declval<Eigen::Matrix<double, Y::rows, 6>&>(),
           std::declval<Eigen::Matrix<double, Y::rows, Y::extra>&>(),
           std::declval<Eigen::Matrix<double, Y::rows, 1>&>()))>> : std::true_type {};
// Only form Eigen types of the declared sizes once they are known to be valid (a negative size
// would be a hard error inside Eigen, not a clean `false`).
template <class Y, bool = yc_sizes_valid<Y>::value>
struct yc_has_node_map : std::false_type {};
template <class Y>
struct yc_has_node_map<Y, true> : yc_node_map_call<Y> {};

template <class Y, class = void>
struct yc_extra_cost_call : std::false_type {};
template <class Y>
struct yc_extra_cost_call<
    Y, std::void_t<decltype(std::declval<const Y&>().extra_cost(
           std::declval<const NodeContext&>(),
           std::declval<Eigen::Matrix<double, Y::extra, Y::extra>&>(),
           std::declval<Eigen::Matrix<double, Y::extra, 1>&>()))>> : std::true_type {};
template <class Y, bool = yc_sizes_valid<Y>::value>
struct yc_has_extra_cost : std::false_type {};
template <class Y>
struct yc_has_extra_cost<Y, true> : yc_extra_cost_call<Y> {};

template <class Y, class = void>
struct yc_has_yield_function : std::false_type {};
template <class Y>
struct yc_has_yield_function<Y, std::void_t<decltype(std::declval<const Y&>().yield_function(
                                    std::declval<const Eigen::Matrix<double, 6, 1>&>()))>>
    : std::is_convertible<decltype(std::declval<const Y&>().yield_function(
                              std::declval<const Eigen::Matrix<double, 6, 1>&>())),
                          double> {};

template <class Y, class = void>
struct yc_has_utilisation : std::false_type {};
template <class Y>
struct yc_has_utilisation<Y, std::void_t<decltype(std::declval<const Y&>().utilisation(
                                 std::declval<const Eigen::Matrix<double, 6, 1>&>()))>>
    : std::is_convertible<decltype(std::declval<const Y&>().utilisation(
                              std::declval<const Eigen::Matrix<double, 6, 1>&>())),
                          double> {};

template <class Y, class = void>
struct yc_has_name : std::false_type {};
template <class Y>
struct yc_has_name<Y, std::void_t<decltype(Y::name)>>
    : std::is_convertible<decltype(Y::name), const char*> {};

}  // namespace detail

/// True when Y models YieldCone (C++17 detection idiom): every member of the contract above is
/// present with the right signature, the sizes are >= 0 and cone_layout() is a constant
/// expression whose cones take exactly `rows` rows.
template <class Y>
struct is_yield_cone
    : std::bool_constant<
          detail::yc_sizes_valid<Y>::value && detail::yc_layout_matches_rows<Y>::value &&
          detail::yc_has_compliance<Y>::value && detail::yc_has_node_map<Y>::value &&
          detail::yc_has_extra_cost<Y>::value && detail::yc_has_yield_function<Y>::value &&
          detail::yc_has_utilisation<Y>::value && detail::yc_has_name<Y>::value> {};

/// is_yield_cone<Y>::value.
template <class Y>
inline constexpr bool is_yield_cone_v = is_yield_cone<Y>::value;

namespace detail {
template <class Y, class = void>
struct yc_declared_strength : std::bool_constant<(Y::rows > 0)> {};
template <class Y>
struct yc_declared_strength<Y, std::void_t<decltype(Y::has_strength)>>
    : std::bool_constant<Y::has_strength> {};
}  // namespace detail

/// True when yield cone Y has a strength at all, i.e. utilisation() (0 at no shear, 1 on the yield
/// surface) means something: Y::has_strength where Y declares it, otherwise Y::rows > 0. False
/// for Elastic (no cone rows) and Newtonian (a fluid without yield stress, which declares it).
/// A compile-time property of the type: a Bingham built with tau_y = 0 still counts as having
/// one (use Newtonian for that fluid).
template <class Y>
struct yield_cone_has_strength : detail::yc_declared_strength<Y> {};

/// yield_cone_has_strength<Y>::value.
template <class Y>
inline constexpr bool yield_cone_has_strength_v = yield_cone_has_strength<Y>::value;

/// Compile-time check with one readable message per missing piece:
/// `static_assert(coneflow::check_yield_cone<MyCone>());` (also usable inside templates that take
/// a yield cone, to turn a wall of substitution errors into a sentence).
template <class Y>
constexpr bool check_yield_cone() {
  static_assert(detail::yc_has_rows<Y>::value,
                "YieldCone: the type must declare `static constexpr int rows` (cone rows per node)");
  static_assert(detail::yc_has_extra<Y>::value,
                "YieldCone: the type must declare `static constexpr int extra` (extra local "
                "variables per node, may be 0)");
  static_assert(detail::yc_sizes_valid<Y>::value,
                "YieldCone: rows and extra must be >= 0, and extra variables need cone rows "
                "(extra > 0 requires rows > 0: a variable in no cone never meets the stress)");
  static_assert(detail::yc_has_layout<Y>::value,
                "YieldCone: the type must provide `static constexpr std::array<ConeSpec, N> "
                "cone_layout()` (a constant expression)");
  static_assert(detail::yc_layout_matches_rows<Y>::value,
                "YieldCone: the cones of cone_layout() must take exactly `rows` rows");
  static_assert(detail::yc_has_compliance<Y>::value,
                "YieldCone: the type must provide `Eigen::Matrix<double, 6, 6> compliance() const`");
  static_assert(detail::yc_has_node_map<Y>::value,
                "YieldCone: the type must provide `void node_map(const NodeContext&, "
                "Eigen::Matrix<double, rows, 6>& H_stress, Eigen::Matrix<double, rows, extra>& "
                "H_extra, Eigen::Matrix<double, rows, 1>& d) const`");
  static_assert(detail::yc_has_extra_cost<Y>::value,
                "YieldCone: the type must provide `void extra_cost(const NodeContext&, "
                "Eigen::Matrix<double, extra, extra>& P, Eigen::Matrix<double, extra, 1>& q) const`");
  static_assert(detail::yc_has_yield_function<Y>::value,
                "YieldCone: the type must provide `double yield_function(const "
                "Eigen::Matrix<double, 6, 1>& sigma) const`");
  static_assert(detail::yc_has_utilisation<Y>::value,
                "YieldCone: the type must provide `double utilisation(const Eigen::Matrix<double, "
                "6, 1>& sigma) const`");
  static_assert(detail::yc_has_name<Y>::value,
                "YieldCone: the type must declare `static constexpr const char* name`");
  return is_yield_cone_v<Y>;
}

#if defined(__cpp_concepts) && __cpp_concepts >= 201907L
/// C++20 spelling of is_yield_cone: `template <coneflow::YieldCone Y> ...`.
template <class Y>
concept YieldCone = is_yield_cone_v<Y>;
#endif

/// Fixed-size per-node blocks of a yield cone Y, as node_map and extra_cost fill them.
/// @{
template <class Y>
using NodeStressMap = Eigen::Matrix<double, Y::rows, 6>;
template <class Y>
using NodeExtraMap = Eigen::Matrix<double, Y::rows, Y::extra>;
template <class Y>
using NodeOffset = Eigen::Matrix<double, Y::rows, 1>;
template <class Y>
using NodeExtraHessian = Eigen::Matrix<double, Y::extra, Y::extra>;
template <class Y>
using NodeExtraGradient = Eigen::Matrix<double, Y::extra, 1>;
/// @}

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_MATERIAL_YIELD_CONE_HPP
// ---- end coneflow/material/yield_cone.hpp ----

// fem
// ---- begin coneflow/fem/contact.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_FEM_CONTACT_HPP
#define CONEFLOW_SINGLE_CONEFLOW_FEM_CONTACT_HPP
/// @file
/// Contact of displacement nodes with rigid walls in the step problem: the contact candidates a
/// step receives (NodeContact: unilateral, no-slip approach, Coulomb friction; walls at rest or
/// moving), where their variables and cone rows sit in the conic problem (ContactLayout), the
/// forces read back from the solution, and the nodes a no-slip wall holds (HeldNode, as
/// Dirichlet conditions). The blocks themselves are appended by append_contact_blocks
/// (fem/contact_blocks.hpp).
///
/// How a wall enters the step. The step problem minimises the complementary energy over the
/// stresses; its equilibrium rows' multipliers are -du. A candidate node a with the wall's unit
/// normal n (pointing from the wall into the body), gap g_a = n.(x_a - p0) at the start of the
/// step and the wall's displacement w over the step gets one variable, the contact pressure
/// p_a >= 0 (a one-row nonnegative cone), its force on the body p_a n in the node's equilibrium
/// rows and the cost (g_a - n.w) p_a:
///
///     B'sigma + A'r - n p_a = f~     (the node's rows)
///
/// Stationarity in p_a reads g_a - n.w + n.du_a = z_a, z_a the multiplier of the cone row: z_a
/// is the gap at the end of the step, z_a >= 0 and p_a z_a = 0. Non-penetration and no adhesion
/// hold exactly, without penalty or regularisation; tangential motion is free (frictionless).
/// Each candidate is its own block of the BlockStructure (one variable, one cone row, Q = P +
/// w^-2 = w^-2 > 0), appended after the element blocks, so the condensed Newton-system path
/// applies unchanged.
///
/// Coulomb friction (ContactKind::Coulomb, friction coefficient mu = tan(delta) > 0). The
/// candidate's block is [p, t1, t2]: the force on the body is p n + t1 e1 + t2 e2 (e1, e2 unit
/// tangents of the wall, tangent_basis), and the three cone rows are the second-order cone
///
///     s = (mu p, t1, t2) in SOC3,   i.e. |t| <= mu p (p >= 0 implied).
///
/// With costs q_p = g - n.w + mu s^, q_tk = -e_k.w (s^ >= 0 a slip estimate, below), the
/// stationarity of the Lagrangian in p and t_k gives the cone rows' multipliers z = (z0, z1, z2):
///
///     mu z0 = (g - n.w + n.du) + mu s^ = g_end + mu s^,      z_k = e_k.(du - w) = slip_k,
///
/// i.e. the dual of the friction cone is (end gap / mu + s^, relative tangential slip), and
/// z in SOC3 (the cone is self-dual) reads g_end >= mu (|slip| - s^). Complementarity s'z = 0
/// with s, z in SOC3: either s is inside (|t| < mu p, stick: z = 0, so slip = 0 and g_end =
/// -mu s^), or z = 0 (no force: s = 0, separation g_end = mu(z0 - s^) >= mu(|slip| - s^)), or
/// both on the boundary: slip, |t| = mu p, t = -mu p slip / |slip| (the force opposes the slip,
/// maximal dissipation) and z0 = |slip|, so g_end = mu (|slip| - s^).
/// With s^ = |slip| (and s^ = 0 in stick) every case is Coulomb's law exactly: g_end >= 0,
/// p g_end = 0, |t| <= mu p, stick or slip against the force. Why the estimate: with s^ = 0 the
/// cone alone is the associated law, whose slip lifts the node off the wall by mu |slip| (a
/// dilatant contact: a sliding block would fly off its incline); Coulomb's law is not
/// associated and not convex, so no single conic problem has it as optimality conditions.
/// IncrementalSolver solves the step again with s^ = |slip| of the last solve until the slips
/// change by less than a tolerance (a fixed point of convex problems, contracting like ~mu^2
/// for a rigid block; a few solves per sliding step, one in stick and separation). Q of the
/// block is diag(mu, 1, 1) W^-2 diag(mu, 1, 1), W the cone's scaling: SPD for mu > 0, so the
/// condensed path applies.
///
/// Moving walls. A wall translated by w over the step enters through the costs (g - n.w) and
/// -e_k.w: the end gap and the slip are relative to the wall. Held no-slip nodes move with it
/// (their Dirichlet increment is w: HeldNode::displacement).
///
/// No-slip walls. A node in contact with a no-slip wall (gap within a contact tolerance) is
/// held: its three displacement components are prescribed (du = w, the wall's displacement,
/// zero at rest; a HeldNode turned into Dirichlet conditions by hold_nodes), and the wall's
/// force on it is the support reaction, internal minus external forces at its dofs
/// (support_forces.hpp). No slip and no penetration are then exact. Lift-off: a reaction that
/// pulls the node towards the wall would be adhesion; IncrementalSolver releases such a node
/// within the step (it becomes a unilateral candidate) and solves the step again. Nodes
/// approaching a no-slip wall are unilateral candidates within the step they arrive in and are
/// held from the next step on.
/// Why not the convex law with a free tangential force (|t| unbounded, the mu -> infinity
/// Coulomb cone): a free variable without a cone or a quadratic cost makes the contact block's
/// Q singular, which the condensed path cannot factor; the held set keeps every block SPD.
///
/// P2 nodal contact: the condition is imposed node by node, and the consistent nodal forces of
/// a pressure on a quadratic triangle are zero at its vertices for a uniform pressure and
/// negative at some vertex for a varying one, which a nodal p >= 0 cannot supply: those
/// vertices lift by a fraction of the elastic displacement. Sums over the nodes (the wall's
/// resultant, and |T| = mu N when every loaded node slides the same way) are exact regardless.

#include <cmath>
#include <utility>
#include <vector>

#include <Eigen/Core>

// ---- begin coneflow/fem/dirichlet.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_FEM_DIRICHLET_HPP
#define CONEFLOW_SINGLE_CONEFLOW_FEM_DIRICHLET_HPP
/// @file
/// Dirichlet conditions per dof: fixed, rollers on axis-aligned planes, prescribed increments.

#include <array>
#include <cmath>
#include <vector>

// ---- begin coneflow/fem/fe_space.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_FEM_FE_SPACE_HPP
#define CONEFLOW_SINGLE_CONEFLOW_FEM_FE_SPACE_HPP
/// @file
/// The displacement space of a tetrahedral mesh for one element order: node coordinates, element
/// connectivity and boundary faces.

#include <array>
#include <string>
#include <vector>

// ---- begin coneflow/fem/element_order.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_FEM_ELEMENT_ORDER_HPP
#define CONEFLOW_SINGLE_CONEFLOW_FEM_ELEMENT_ORDER_HPP
/// @file
/// Element-order policies: which interpolation the displacement/inertia and the stress use.
/// Element code is written once against these compile-time constants.

// ---- begin coneflow/fem/reference_tetrahedron.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_FEM_REFERENCE_TETRAHEDRON_HPP
#define CONEFLOW_SINGLE_CONEFLOW_FEM_REFERENCE_TETRAHEDRON_HPP
/// @file
/// Lagrange shape functions of degree 0, 1 and 2 on the reference tetrahedron
/// {xi, eta, zeta >= 0, xi + eta + zeta <= 1} (volume 1/6).
///
/// Node order is the paper's Fig. 1 (0-based here):
///   vertices 0 (0,0,0), 1 (1,0,0), 2 (0,1,0), 3 (0,0,1);
///   mid-edge 4 [0-1], 5 [0-2], 6 [0-3], 7 [1-2], 8 [1-3], 9 [2-3].
/// Degree 0 has one node at the centroid (the constant stress of P1P0).

#include <array>

#include <Eigen/Core>

// ---- begin coneflow/fem/reference_triangle.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_FEM_REFERENCE_TRIANGLE_HPP
#define CONEFLOW_SINGLE_CONEFLOW_FEM_REFERENCE_TRIANGLE_HPP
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
#endif  // CONEFLOW_SINGLE_CONEFLOW_FEM_REFERENCE_TRIANGLE_HPP
// ---- end coneflow/fem/reference_triangle.hpp ----

namespace coneflow {

/// The six edges of a tetrahedron as local vertex pairs, in the order of the mid-edge nodes
/// 4..9 of the quadratic element (paper Fig. 1).
inline constexpr std::array<std::array<int, 2>, 6> kTetrahedronEdges = {
    {{{0, 1}}, {{0, 2}}, {{0, 3}}, {{1, 2}}, {{1, 3}}, {{2, 3}}}};

/// Lagrange shape functions of the given degree (0, 1 or 2) on the reference tetrahedron.
///
/// `values(xi)` is the vector N (nodes x 1) at reference point xi; `gradients(xi)` is dN/dxi
/// (nodes x 3, row a = gradient of N_a with respect to (xi, eta, zeta)); `node(a)` is the
/// reference position of node a.
template <int Degree>
struct LagrangeTetrahedron;

/// Degree 0: one node at the centroid, N = 1.
template <>
struct LagrangeTetrahedron<0> {
  static constexpr int degree = 0;  ///< polynomial degree
  static constexpr int nodes = 1;  ///< number of nodes (shape functions)
  using Values = Eigen::Matrix<double, 1, 1>;  ///< N at one point: nodes x 1
  using Gradients = Eigen::Matrix<double, 1, 3>;  ///< dN/dxi at one point: nodes x 3
  /// The shape functions N at reference point xi.
  static Values values(const Eigen::Vector3d& /*xi*/) { return Values::Ones(); }
  /// Their gradients at xi, row a = dN_a/dxi.
  static Gradients gradients(const Eigen::Vector3d& /*xi*/) { return Gradients::Zero(); }
  /// The reference coordinates of node a.
  static Eigen::Vector3d node(int /*a*/) { return Eigen::Vector3d::Constant(0.25); }
};

/// Degree 1: the barycentric coordinates, N_0 = 1 - xi - eta - zeta, N_1 = xi, N_2 = eta,
/// N_3 = zeta.
template <>
struct LagrangeTetrahedron<1> {
  static constexpr int degree = 1;  ///< polynomial degree
  static constexpr int nodes = 4;  ///< number of nodes (shape functions)
  using Values = Eigen::Matrix<double, 4, 1>;  ///< N at one point: nodes x 1
  using Gradients = Eigen::Matrix<double, 4, 3>;  ///< dN/dxi at one point: nodes x 3
  /// The shape functions N at reference point xi.
  static Values values(const Eigen::Vector3d& xi) {
    Values n;
    n << 1.0 - xi(0) - xi(1) - xi(2), xi(0), xi(1), xi(2);
    return n;
  }
  /// Their gradients at xi, row a = dN_a/dxi.
  static Gradients gradients(const Eigen::Vector3d& /*xi*/) {
    Gradients g;
    g << -1, -1, -1,  //
        1, 0, 0,      //
        0, 1, 0,      //
        0, 0, 1;
    return g;
  }
  /// The reference coordinates of node a.
  static Eigen::Vector3d node(int a) {
    Eigen::Vector3d p = Eigen::Vector3d::Zero();
    if (a > 0) p(a - 1) = 1.0;
    return p;
  }
};

/// Degree 2: vertex functions L_i (2 L_i - 1), edge functions 4 L_i L_j (L = barycentric).
template <>
struct LagrangeTetrahedron<2> {
  static constexpr int degree = 2;  ///< polynomial degree
  static constexpr int nodes = 10;  ///< number of nodes (shape functions)
  using Values = Eigen::Matrix<double, 10, 1>;  ///< N at one point: nodes x 1
  using Gradients = Eigen::Matrix<double, 10, 3>;  ///< dN/dxi at one point: nodes x 3
  /// The shape functions N at reference point xi.
  static Values values(const Eigen::Vector3d& xi) {
    return detail::quadratic_simplex_values<4, 6>(LagrangeTetrahedron<1>::values(xi),
                                                  kTetrahedronEdges);
  }
  /// Their gradients at xi, row a = dN_a/dxi.
  static Gradients gradients(const Eigen::Vector3d& xi) {
    return detail::quadratic_simplex_gradients<4, 6, 3>(LagrangeTetrahedron<1>::values(xi),
                                                        LagrangeTetrahedron<1>::gradients(xi),
                                                        kTetrahedronEdges);
  }
  /// The reference coordinates of node a.
  static Eigen::Vector3d node(int a) {
    if (a < 4) return LagrangeTetrahedron<1>::node(a);
    const auto& e = kTetrahedronEdges[a - 4];
    return 0.5 * (LagrangeTetrahedron<1>::node(e[0]) + LagrangeTetrahedron<1>::node(e[1]));
  }
};

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_FEM_REFERENCE_TETRAHEDRON_HPP
// ---- end coneflow/fem/reference_tetrahedron.hpp ----

namespace coneflow {

/// Mixed tetrahedron with Lagrange displacement/inertia of degree DisplacementDegree and
/// element-wise (discontinuous) Lagrange stress of degree StressDegree = DisplacementDegree - 1.
///
/// Dof counts are per element: displacement/inertia 3 * displacement_nodes (node-major,
/// (x, y, z) per node), stress 6 * stress_nodes (node-major, Voigt (xx, yy, zz, xy, xz, yz)).
/// The quadrature degrees are those that integrate the element matrices exactly on a
/// straight-sided tetrahedron (affine map, constant Jacobian).
template <int DisplacementDegree, int StressDegree>
struct ElementOrder {
  static_assert(DisplacementDegree >= 1 && DisplacementDegree <= 2, "P1 or P2 displacement");
  static_assert(StressDegree == DisplacementDegree - 1, "stress one degree below displacement");

  /// Displacement shape functions.
  using DisplacementShape = LagrangeTetrahedron<DisplacementDegree>;
  using StressShape = LagrangeTetrahedron<StressDegree>;  ///< stress shape functions (per element)
  /// Shape functions of the displacement trace on a face (3- or 6-node triangle).
  using FaceShape = LagrangeTriangle<DisplacementDegree>;

  static constexpr int displacement_degree = DisplacementDegree;  ///< 1 or 2
  static constexpr int stress_degree = StressDegree;  ///< 0 or 1 (discontinuous)
  static constexpr int displacement_nodes = DisplacementShape::nodes;  ///< 10 or 4
  static constexpr int stress_nodes = StressShape::nodes;              ///< 4 or 1
  static constexpr int face_nodes = FaceShape::nodes;                  ///< 6 or 3
  static constexpr int displacement_dofs = 3 * displacement_nodes;     ///< 30 or 12
  static constexpr int inertia_dofs = displacement_dofs;               ///< r uses N_u
  static constexpr int stress_dofs = 6 * stress_nodes;                 ///< 24 or 6
  /// B_e = int N_sigma' B_u: degree stress + (displacement - 1).
  static constexpr int coupling_quadrature_degree = StressDegree + DisplacementDegree - 1;
  /// C_e = int N_sigma' Cmat N_sigma.
  static constexpr int compliance_quadrature_degree = 2 * StressDegree;
  /// M_e, A_e, D_e = int N_u' N_u (constant density).
  static constexpr int mass_quadrature_degree = 2 * DisplacementDegree;
  /// Body force / traction that is linear in space against N_u.
  static constexpr int load_quadrature_degree = DisplacementDegree + 1;

  /// On a curved (isoparametric, CurvedTetGeometry) element J is of degree D - 1 in xi, det J of
  /// degree 3 (D - 1), and grad_x N det J = grad_xi N adj(J) of degree (D - 1) + 2 (D - 1): the
  /// integrands times det J stay polynomials. Degrees capped at 5, the highest stored rule.
  static constexpr int curved_degree(int degree) { return degree < 5 ? degree : 5; }
  /// B_e on a curved element: N_sigma (S) grad_xi N (D - 1) adj J (2 (D - 1)); exact (4 for P2P1).
  static constexpr int curved_coupling_quadrature_degree =
      curved_degree(StressDegree + 3 * (DisplacementDegree - 1));
  /// C_e on a curved element: 2 S + 3 (D - 1); exact (5 for P2P1).
  static constexpr int curved_compliance_quadrature_degree =
      curved_degree(2 * StressDegree + 3 * (DisplacementDegree - 1));
  /// M_e on a curved element: 2 D + 3 (D - 1) = 7 for P2, integrated with the degree-5 rule (not
  /// exact: the mass of a curved element is off by the curvature's square, a small term).
  static constexpr int curved_mass_quadrature_degree =
      curved_degree(2 * DisplacementDegree + 3 * (DisplacementDegree - 1));
  /// A constant body force against N_u on a curved element: D + 3 (D - 1); exact (5 for P2).
  static constexpr int curved_body_force_quadrature_degree =
      curved_degree(DisplacementDegree + 3 * (DisplacementDegree - 1));
};

/// The paper's element: quadratic displacement and inertia (10 nodes), linear discontinuous
/// stress (4 stress nodes at the vertices).
using P2P1 = ElementOrder<2, 1>;
/// The cheap element: linear displacement and inertia (4 nodes), constant stress (1 node).
using P1P0 = ElementOrder<1, 0>;

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_FEM_ELEMENT_ORDER_HPP
// ---- end coneflow/fem/element_order.hpp ----
// ---- begin coneflow/fem/curved_tet_geometry.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_FEM_CURVED_TET_GEOMETRY_HPP
#define CONEFLOW_SINGLE_CONEFLOW_FEM_CURVED_TET_GEOMETRY_HPP
/// @file
/// The isoparametric (curved) map of a 10-node tetrahedron, x(xi) = sum_a N_a(xi) x_a over the
/// quadratic shape functions, and its validity check.
///
/// Why: in an updated-Lagrangian P2 step the mid-edge nodes move with the quadratic displacement.
/// A straight-sided element (TetGeometry) keeps only the chord of each curved edge, so every step
/// drops the part of the deformation that curved the element; in bending, where each element
/// turns by a different angle at its two ends, that is a geometric error of first order in the
/// element length that the next step's strains inherit. The curved map keeps it.

#include <cmath>

#include <Eigen/Core>
#include <Eigen/LU>

// ---- begin coneflow/fem/quadrature.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_FEM_QUADRATURE_HPP
#define CONEFLOW_SINGLE_CONEFLOW_FEM_QUADRATURE_HPP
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
#endif  // CONEFLOW_SINGLE_CONEFLOW_FEM_QUADRATURE_HPP
// ---- end coneflow/fem/quadrature.hpp ----
// ---- begin coneflow/fem/tet_geometry.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_FEM_TET_GEOMETRY_HPP
#define CONEFLOW_SINGLE_CONEFLOW_FEM_TET_GEOMETRY_HPP
/// @file
/// The affine map of a straight-sided tetrahedron and its validity check.

#include <algorithm>
#include <cmath>
#include <string>

#include <Eigen/Core>
#include <Eigen/LU>


namespace coneflow {

/// Vertex coordinates of one tetrahedron, row i = vertex i (x, y, z) [m].
using TetVertices = Eigen::Matrix<double, 4, 3>;

/// The affine map x(xi) = x_0 + J xi of a straight-sided tetrahedron (mid-edge nodes at edge
/// midpoints). J's column k is x_{k+1} - x_0; det J = 6 * volume > 0 for a valid element.
/// Physical gradients of shape functions are G_x = G_xi * J^-1 (rows = nodes).
struct TetGeometry {
  /// The map is affine: J is the same at every point (CurvedTetGeometry is not).
  static constexpr bool affine = true;

  TetVertices vertices;  ///< the 4 vertices' positions [m]
  Eigen::Matrix3d jacobian;  ///< dx/dxi (constant)
  Eigen::Matrix3d inverse_jacobian;  ///< its inverse
  double det_jacobian = 0;  ///< 6 * volume [m^3]
  double volume = 0;        ///< [m^3]

  /// Physical point of reference point xi.
  Eigen::Vector3d map(const Eigen::Vector3d& xi) const {
    return vertices.row(0).transpose() + jacobian * xi;
  }
  /// The interface shared with CurvedTetGeometry (constant here).
  double det_jacobian_at(const Eigen::Vector3d& /*xi*/) const { return det_jacobian; }
  /// (dx/dxi)^-1 (3 x 3 [1/m]), the same at every xi of a straight tetrahedron: the interface
  /// shared with CurvedTetGeometry, returned by reference since nothing is computed.
  const Eigen::Matrix3d& inverse_jacobian_at(const Eigen::Vector3d& /*xi*/) const {
    return inverse_jacobian;
  }
};

namespace detail {
inline std::string describe_vertices(const TetVertices& x) {
  std::string s;
  for (int i = 0; i < 4; ++i)
    s += concat(i ? ", " : "", "(", x(i, 0), ", ", x(i, 1), ", ", x(i, 2), ")");
  return s;
}
}  // namespace detail

/// Builds the affine map of a tetrahedron and checks it. Throws Error naming the element (when
/// `element` >= 0), its vertices and its signed volume if a coordinate is not finite, the volume
/// is negative (inverted: vertex order not positively oriented) or the volume is below
/// `relative_tolerance` * (longest edge)^3 (degenerate: J cannot be inverted reliably).
inline TetGeometry tet_geometry(const TetVertices& x, Index element = -1,
                                double relative_tolerance = 1e-12) {
  TetGeometry g;
  g.vertices = x;
  if (!x.allFinite())
    throw Error(detail::concat("tetrahedron ", element, " has a non-finite vertex coordinate: ",
                               detail::describe_vertices(x)));
  for (int k = 0; k < 3; ++k) g.jacobian.col(k) = (x.row(k + 1) - x.row(0)).transpose();
  g.det_jacobian = g.jacobian.determinant();
  g.volume = g.det_jacobian / 6.0;
  double longest = 0;
  for (int i = 0; i < 4; ++i)
    for (int j = i + 1; j < 4; ++j) longest = std::max(longest, (x.row(i) - x.row(j)).norm());
  const double min_volume = relative_tolerance * longest * longest * longest;
  if (g.volume < 0)
    throw Error(detail::concat("tetrahedron ", element, " is inverted: vertices ",
                               detail::describe_vertices(x), " give volume ", g.volume,
                               " [m^3]; it must be > 0 (reorder the vertices)"));
  if (!(g.volume > min_volume))
    throw Error(detail::concat("tetrahedron ", element, " is degenerate: vertices ",
                               detail::describe_vertices(x), " give volume ", g.volume,
                               " [m^3]; it must exceed ", min_volume,
                               " (relative tolerance times longest edge cubed)"));
  g.inverse_jacobian = g.jacobian.inverse();
  return g;
}

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_FEM_TET_GEOMETRY_HPP
// ---- end coneflow/fem/tet_geometry.hpp ----

namespace coneflow {

/// Node coordinates of one 10-node tetrahedron, row a = node a (reference_tetrahedron.hpp order:
/// vertices 0..3, then mid-edge nodes 4..9) [m].
using Tet10Nodes = Eigen::Matrix<double, 10, 3>;

/// The quadratic map of a 10-node tetrahedron. J(xi) = X' dN/dxi is linear in xi, det J cubic,
/// so volume and the element matrices of P2P1 stay polynomial integrands up to degree 5 once
/// multiplied by det J (see ElementOrder's curved_* quadrature degrees).
struct CurvedTetGeometry {
  static constexpr bool affine = false;  ///< the Jacobian varies over the element

  Tet10Nodes nodes;  ///< the 10 nodes' positions [m]
  double volume = 0;  ///< int det J dxi [m^3] (exact: degree-3 rule)

  /// dx/dxi at reference point xi (column k = dx/dxi_k).
  Eigen::Matrix3d jacobian_at(const Eigen::Vector3d& xi) const {
    return nodes.transpose() * LagrangeTetrahedron<2>::gradients(xi);
  }
  /// det(dx/dxi) at reference point xi: the local volume ratio (x 6 for the reference
  /// tetrahedron's volume 1/6), > 0 on a valid element, varying over a curved one.
  double det_jacobian_at(const Eigen::Vector3d& xi) const { return jacobian_at(xi).determinant(); }
  /// (dx/dxi)^-1 at reference point xi (3 x 3, row k = dxi_k/dx [1/m]): maps the shape functions'
  /// reference gradients to physical ones. Recomputed at every point (a curved element's
  /// Jacobian varies).
  Eigen::Matrix3d inverse_jacobian_at(const Eigen::Vector3d& xi) const {
    return jacobian_at(xi).inverse();
  }
  /// Physical point of reference point xi.
  Eigen::Vector3d map(const Eigen::Vector3d& xi) const {
    return nodes.transpose() * LagrangeTetrahedron<2>::values(xi);
  }
};

/// Builds the curved map of a 10-node tetrahedron and checks it. Throws Error naming the element
/// (when `element` >= 0) if a coordinate is not finite, the chord tetrahedron of its vertices is
/// inverted or degenerate (tet_geometry()), or det J is not positive at a vertex, at the
/// centroid or at a point of the degree-5 rule (the element folds over itself: its mid-edge
/// nodes moved too far from the chords). det J > `relative_tolerance` * (chord det J) is asked
/// for, so that J can be inverted reliably.
inline CurvedTetGeometry curved_tet_geometry(const Tet10Nodes& x, Index element = -1,
                                             double relative_tolerance = 1e-3) {
  if (!x.allFinite())
    throw Error(detail::concat("tetrahedron ", element,
                               " has a non-finite node coordinate (10-node element)"));
  const TetGeometry chord = tet_geometry(x.topRows<4>(), element);
  CurvedTetGeometry g;
  g.nodes = x;
  const double floor = relative_tolerance * chord.det_jacobian;
  auto check = [&](const Eigen::Vector3d& xi) {
    const double d = g.det_jacobian_at(xi);
    if (!(d > floor))
      throw Error(detail::concat(
          "tetrahedron ", element, " (curved, 10 nodes) has det J = ", d, " at reference point (",
          xi.transpose(), "), against ", chord.det_jacobian,
          " for the chord of its vertices; it must exceed ", floor,
          " (the mid-edge nodes have moved so far off the chords that the element folds)"));
  };
  for (int a = 0; a < 4; ++a) check(LagrangeTetrahedron<2>::node(a));
  check(Eigen::Vector3d::Constant(0.25));
  const auto& rule5 = tetrahedron_quadrature(5);
  for (int q = 0; q < rule5.size(); ++q) check(rule5.points[q]);
  const auto& rule3 = tetrahedron_quadrature(3);
  for (int q = 0; q < rule3.size(); ++q) g.volume += rule3.weights[q] * g.det_jacobian_at(rule3.points[q]);
  return g;
}

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_FEM_CURVED_TET_GEOMETRY_HPP
// ---- end coneflow/fem/curved_tet_geometry.hpp ----

namespace coneflow {

/// How an element's geometry follows its nodes.
enum class ElementMap {
  /// The affine map of the four vertices (TetGeometry); mid-edge nodes carry displacement and
  /// move with it (for output) but do not curve the element. The paper's choice, and what a
  /// PFEM remeshing gives anyway (new mid-edge nodes sit on the chords).
  Straight,
  /// The isoparametric map of all ten nodes (CurvedTetGeometry, P2 only; P1 elements are affine
  /// either way): the geometry keeps the curvature the quadratic displacement gave the element.
  /// Needed where elements bend through large rotations on a fixed mesh (the paper's beams,
  /// docs/examples/cantilever.md): with Straight, every step drops that curvature, an error of
  /// first order in the element length.
  Curved,
};

/// Displacement nodes of a mesh for element order `Order`: the mesh vertices first, then (P2)
/// one node per edge. Global dof of node a, component k is 3a + k. An element's geometry is the
/// map chosen by `element_map` (Straight by default): use with_geometry() to get it.
template <class Order>
struct FeSpace {
  /// Displacement nodes of one element.
  static constexpr int nodes_per_element = Order::displacement_nodes;
  /// One element's node positions [m].
  using ElementNodes = Eigen::Matrix<double, nodes_per_element, 3>;

  TetraMesh mesh;                                     ///< topology and tags (vertices kept in sync)
  Eigen::Matrix<Scalar, Eigen::Dynamic, 3> nodes;     ///< current node coordinates [m]
  std::vector<std::array<Index, nodes_per_element>> elements;  ///< element node ids
  std::vector<BoundaryFace> boundary;                 ///< boundary faces with their tags
  ElementMap element_map = ElementMap::Straight;      ///< straight or curved elements (P2)

  Index num_nodes() const { return static_cast<Index>(nodes.rows()); }  ///< displacement nodes
  Index num_dofs() const { return 3 * num_nodes(); }  ///< 3 per node
  Index num_elements() const { return static_cast<Index>(elements.size()); }  ///< tetrahedra
  Index num_vertices() const { return mesh.num_vertices(); }  ///< mesh vertices

  /// Current vertex coordinates of element e (4 x 3) [m].
  TetVertices element_vertices(Index e) const {
    TetVertices x;
    for (int i = 0; i < 4; ++i) x.row(i) = nodes.row(elements[static_cast<std::size_t>(e)][i]);
    return x;
  }

  /// Current coordinates of all nodes of element e (nodes_per_element x 3) [m].
  ElementNodes element_nodes(Index e) const {
    ElementNodes x;
    for (int a = 0; a < nodes_per_element; ++a)
      x.row(a) = nodes.row(elements[static_cast<std::size_t>(e)][a]);
    return x;
  }

  /// Whether elements use the curved map (element_map == Curved and quadratic elements).
  bool curved() const { return nodes_per_element == 10 && element_map == ElementMap::Curved; }

  /// Calls f(geometry) with element e's map, a TetGeometry or (curved()) a CurvedTetGeometry,
  /// validated (tet_geometry(), curved_tet_geometry() throw Error for an inverted, degenerate or
  /// folded element), and returns what f returns. f is typically a generic lambda: element code
  /// is written once for both maps.
  template <class F>
  decltype(auto) with_geometry(Index e, F&& f) const {
    if constexpr (nodes_per_element == 10) {
      if (element_map == ElementMap::Curved) return f(curved_tet_geometry(element_nodes(e), e));
    }
    return f(tet_geometry(element_vertices(e), e));
  }

  /// Volume of element e on its map [m^3].
  double element_volume(Index e) const {
    return with_geometry(e, [](const auto& g) { return g.volume; });
  }

  /// Moves every node by its displacement increment (size num_dofs(), node-major) [m].
  void displace(const Vector& du) {
    for (Index a = 0; a < num_nodes(); ++a) nodes.row(a) += du.segment<3>(3 * a).transpose();
    mesh.vertices = nodes.topRows(mesh.num_vertices());
  }
};

/// The first element that the displacement increment `du` (size num_dofs()) would leave inverted,
/// degenerate or folded, with with_geometry()'s message for it; element -1 and an empty message
/// if every element stays valid. Serial, one geometry per element: cheap next to a step's solve.
struct InvalidElement {
  Index element = -1;   ///< the element, or -1 if none
  std::string message;  ///< why (with_geometry()'s Error text)
};

/// See InvalidElement.
template <class Order>
InvalidElement first_invalid_element(const FeSpace<Order>& space, const Vector& du) {
  if (du.size() != space.num_dofs())
    detail::throw_invalid("first_invalid_element: du size", du.size(),
                          detail::concat(space.num_dofs(), " (3 per node)"));
  FeSpace<Order> moved;
  moved.element_map = space.element_map;
  moved.elements = space.elements;
  moved.nodes = space.nodes;
  for (Index a = 0; a < moved.num_nodes(); ++a)
    moved.nodes.row(a) += du.template segment<3>(3 * a).transpose();
  for (Index e = 0; e < moved.num_elements(); ++e) {
    try {
      moved.with_geometry(e, [](const auto&) { return 0; });
    } catch (const Error& error) {
      return InvalidElement{e, error.what()};
    }
  }
  return {};
}

/// Builds the space of `mesh` (validated, positively oriented) for element order `Order`.
template <class Order>
FeSpace<Order> make_fe_space(const TetraMesh& mesh) {
  mesh.validate();
  FeSpace<Order> space;
  space.mesh = mesh;
  space.boundary = extract_boundary_faces(mesh);
  if constexpr (Order::displacement_nodes == 10) {
    const P2Numbering p2 = p2_numbering(mesh);
    space.nodes = p2_node_coordinates(mesh, p2);
    space.elements = p2.element_nodes;
  } else {
    space.nodes = mesh.vertices;
    space.elements = mesh.tetrahedra;
  }
  for (Index e = 0; e < space.num_elements(); ++e) tet_geometry(space.element_vertices(e), e);
  return space;
}

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_FEM_FE_SPACE_HPP
// ---- end coneflow/fem/fe_space.hpp ----

namespace coneflow {

/// Which dofs (3 node + component) are prescribed and by how much they move in the coming step.
/// Prescribed dofs carry no equilibrium row; their increment enters the step's objective.
struct DirichletConditions {
  std::vector<char> fixed;  ///< 1 if prescribed
  Vector increment;         ///< prescribed displacement increment of the coming step [m]

  DirichletConditions() = default;
  /// `dofs` dofs, none prescribed.
  explicit DirichletConditions(Index dofs)
      : fixed(static_cast<std::size_t>(dofs), 0), increment(Vector::Zero(dofs)) {}

  Index num_dofs() const { return static_cast<Index>(fixed.size()); }  ///< all dofs
  /// Prescribed dofs.
  Index num_fixed() const {
    Index n = 0;
    for (char f : fixed) n += f;
    return n;
  }

  /// Prescribes dof 3 node + component with the given increment per step [m].
  void fix(Index node, int component, double step_increment = 0) {
    if (component < 0 || component > 2) detail::throw_invalid("component", component, "0, 1 or 2");
    // The node is checked before 3 node + component is formed: a huge node number overflowed it.
    if (node < 0 || node >= num_dofs() / 3)
      detail::throw_invalid("node", node, detail::concat("0..", num_dofs() / 3 - 1));
    const Index dof = 3 * node + component;
    if (!std::isfinite(step_increment))
      detail::throw_invalid("prescribed increment", step_increment, "finite [m]");
    fixed[static_cast<std::size_t>(dof)] = 1;
    increment[dof] = step_increment;
  }
};

/// Prescribes the given components of every node for which `where(x)` is true; returns how many
/// nodes matched. `increment` is the per-step displacement of those components [m].
template <class Order, class Predicate>
Index fix_nodes(DirichletConditions& bc, const FeSpace<Order>& space, Predicate where,
                std::array<bool, 3> components = {true, true, true},
                const Eigen::Vector3d& increment = Eigen::Vector3d::Zero()) {
  Index matched = 0;
  for (Index a = 0; a < space.num_nodes(); ++a) {
    const Eigen::Vector3d x = space.nodes.row(a).transpose();
    if (!where(x)) continue;
    ++matched;
    for (int k = 0; k < 3; ++k)
      if (components[static_cast<std::size_t>(k)]) bc.fix(a, k, increment[k]);
  }
  return matched;
}

/// Roller on the plane x_axis = value: fixes the normal component `axis` of the nodes within
/// `tolerance` of the plane. Throws Error if no node lies on it (a misplaced plane).
template <class Order>
Index add_roller(DirichletConditions& bc, const FeSpace<Order>& space, int axis, double value,
                 double tolerance = 1e-9) {
  if (axis < 0 || axis > 2) detail::throw_invalid("roller axis", axis, "0 (x), 1 (y) or 2 (z)");
  std::array<bool, 3> comp{false, false, false};
  comp[static_cast<std::size_t>(axis)] = true;
  const Index n = fix_nodes(
      bc, space, [&](const Eigen::Vector3d& x) { return std::abs(x[axis] - value) <= tolerance; },
      comp);
  if (n == 0)
    throw Error(detail::concat("roller plane x_", axis, " = ", value,
                               " contains no node (tolerance ", tolerance, ")"));
  return n;
}

/// Clamp on the plane x_axis = value: all three components of the nodes on it are fixed.
template <class Order>
Index add_clamp(DirichletConditions& bc, const FeSpace<Order>& space, int axis, double value,
                double tolerance = 1e-9) {
  if (axis < 0 || axis > 2) detail::throw_invalid("clamp axis", axis, "0 (x), 1 (y) or 2 (z)");
  const Index n = fix_nodes(bc, space, [&](const Eigen::Vector3d& x) {
    return std::abs(x[axis] - value) <= tolerance;
  });
  if (n == 0)
    throw Error(detail::concat("clamp plane x_", axis, " = ", value,
                               " contains no node (tolerance ", tolerance, ")"));
  return n;
}

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_FEM_DIRICHLET_HPP
// ---- end coneflow/fem/dirichlet.hpp ----

namespace coneflow {

/// What a wall does to a node in contact with it.
///
/// `Frictionless`: unilateral normal contact, tangential motion free.
/// `NoSlip`: a node in contact is held (no slip, no penetration). In the step problem a
/// NodeContact of this kind is a node approaching the wall: within the step it is unilateral and
/// frictionless like a Frictionless one (it reaches the wall during the step), and it is held
/// from the next step on, by a HeldNode (Dirichlet du = 0 on its three components), or a held
/// node released because its wall pulled it.
///
/// `Coulomb`: unilateral contact with Coulomb friction |t| <= mu p, mu = NodeContact::friction
/// > 0: block [p, t1, t2] with the second-order cone (mu p, t1, t2) (see the file comment).
enum class ContactKind { Frictionless, NoSlip, Coulomb };

/// The readable name of a contact kind ("frictionless", "no-slip", "coulomb").
inline const char* to_string(ContactKind kind) {
  switch (kind) {
    case ContactKind::Frictionless: return "frictionless";
    case ContactKind::NoSlip: return "no-slip";
    case ContactKind::Coulomb: return "coulomb";
  }
  return "?";
}

/// Two unit tangents (e1, e2) of the plane with unit normal n, (e1, e2, n) right-handed. e1 is
/// n x a normalised, a the coordinate axis least aligned with n: a pure function of n, so every
/// node of one wall gets the same basis.
inline std::pair<Eigen::Vector3d, Eigen::Vector3d> tangent_basis(const Eigen::Vector3d& n) {
  Eigen::Index axis = 0;
  n.cwiseAbs().minCoeff(&axis);
  const Eigen::Vector3d e1 = n.cross(Eigen::Vector3d::Unit(axis)).normalized();
  return {e1, n.cross(e1)};
}

/// One contact candidate of a step: displacement node `node`, the wall's unit normal `normal`
/// (from the wall into the body), the gap `gap` = normal.(x_node - wall point) at the start of
/// the step [m] and the index `wall` of the wall it belongs to (for the per-wall force sums).
///
/// A gap slightly below zero (a node that crossed within round-off or a tolerance) is allowed:
/// the step then moves the node back onto the wall (end gap >= 0). A moving wall's translation
/// over the step is `wall_displacement` [m]: its normal advance is subtracted from the gap and
/// the slip is measured relative to it.
struct NodeContact {
  Index node = 0;                                     ///< displacement node
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();  ///< wall's unit normal, into the body
  double gap = 0;                                     ///< at the start of the step [m]
  ContactKind kind = ContactKind::Frictionless;       ///< what the wall does to the node
  Index wall = 0;                                     ///< index of the wall it belongs to
  /// Coulomb only: the friction coefficient mu = tan(delta), > 0 [-].
  double friction = 0;
  /// The wall's displacement over the coming step [m] (zero for a wall at rest).
  Eigen::Vector3d wall_displacement = Eigen::Vector3d::Zero();
  /// Coulomb only: the estimate s^ >= 0 of the node's tangential slip over the step [m] (the
  /// cost term mu s^ of the file comment); IncrementalSolver iterates it to the slip solved.
  double slip = 0;
};

/// A node held by a no-slip wall during the coming step: all three displacement components
/// prescribed to `displacement`, the wall's displacement over the step (zero at rest), the
/// wall's force on it being the support reaction. `normal` is the wall's unit normal (from the wall into the body), used to
/// tell a pressing reaction from a pulling one (IncrementalSolver::set_release_pulling); `gap`
/// its gap [m] (within the contact tolerance of zero), kept for the node's release into a
/// NoSlip candidate.
struct HeldNode {
  Index node = 0;                                     ///< displacement node
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();  ///< wall's unit normal, into the body
  Index wall = 0;                                     ///< index of the wall holding it
  double gap = 0;                                     ///< its gap [m], within the tolerance of 0
  Eigen::Vector3d displacement = Eigen::Vector3d::Zero();  ///< the wall's over the step [m]
};

/// Where the contact candidates sit in the step's conic problem. Contact c owns the variables
/// [variable[c], variable[c] + size[c]) and the cone rows [row[c], row[c] + size[c]): one
/// variable (p) and one nonnegative row for Frictionless and NoSlip, three variables (p, t1,
/// t2) and a 3-row second-order cone for Coulomb. A candidate whose node has every component of
/// the normal on Dirichlet-fixed dofs has no equilibrium entry and is skipped (variable = row =
/// -1, size 0): the supports carry its wall's force.
struct ContactLayout {
  Index first_variable = 0;       ///< first contact variable (after the element blocks)
  Index first_row = 0;            ///< first contact cone row (after the element cone rows)
  std::vector<Index> variable;    ///< per candidate: its first variable, -1 if skipped
  std::vector<Index> row;         ///< per candidate: its first cone row, -1 if skipped
  /// Per candidate: the direction of p in the node's equilibrium rows, the normal with its
  /// components on fixed dofs removed (on those the support reaction takes the force).
  std::vector<Eigen::Vector3d> direction;
  /// Per candidate: its variables (and cone rows): 0 skipped, 1 unilateral, 3 Coulomb.
  std::vector<int> size;
  /// Per Coulomb candidate: the directions of t1 and t2 in the node's equilibrium rows (the wall
  /// tangents with components on fixed dofs removed); zero for the other kinds.
  /// @{
  std::vector<Eigen::Vector3d> tangent1, tangent2;
  /// @}
  /// The step's theta1: the force of p on the body over the step is theta1 p direction.
  double theta1 = 1;

  /// Candidates, skipped ones included.
  Index num_contacts() const { return static_cast<Index>(variable.size()); }
  /// Variables of the candidates that are not skipped.
  Index num_variables() const {
    Index n = 0;
    if (size.empty()) {  // a layout without sizes: one variable per candidate kept
      for (Index v : variable) n += v >= 0 ? 1 : 0;
    } else {
      for (int k : size) n += k;
    }
    return n;
  }
};

/// Checks a candidate list against a space of `num_nodes` displacement nodes: node in range,
/// finite gap, finite unit normal (|n| = 1 to 1e-9), wall >= 0. Throws Error naming the entry.
inline void validate_contacts(const std::vector<NodeContact>& contacts, Index num_nodes) {
  for (std::size_t c = 0; c < contacts.size(); ++c) {
    const NodeContact& k = contacts[c];
    const std::string at = detail::concat("NodeContact[", c, "]");
    if (k.node < 0 || k.node >= num_nodes)
      detail::throw_invalid(at + ".node", k.node, detail::concat("0..", num_nodes - 1));
    if (!std::isfinite(k.gap)) detail::throw_invalid(at + ".gap", k.gap, "finite [m]");
    if (!k.normal.allFinite() || !(std::abs(k.normal.norm() - 1) <= 1e-9))
      detail::throw_invalid(at + ".normal norm", k.normal.norm(), "1 (a finite unit vector)");
    if (k.wall < 0) detail::throw_invalid(at + ".wall", k.wall, ">= 0");
    if (!k.wall_displacement.allFinite())
      throw Error(detail::concat(at, ".wall_displacement = (", k.wall_displacement.transpose(),
                                 ") is invalid: finite [m]"));
    if (k.kind == ContactKind::Coulomb && !(k.friction > 0 && std::isfinite(k.friction)))
      detail::throw_invalid(at + ".friction", k.friction,
                            "finite and > 0 for a Coulomb contact (mu = 0: Frictionless)");
    if (!(k.slip >= 0 && std::isfinite(k.slip)))
      detail::throw_invalid(at + ".slip", k.slip, "finite and >= 0 [m]");
  }
}

/// Checks a held-node list like validate_contacts (node in range, unit normal, wall >= 0).
inline void validate_held_nodes(const std::vector<HeldNode>& held, Index num_nodes) {
  for (std::size_t c = 0; c < held.size(); ++c) {
    const HeldNode& k = held[c];
    const std::string at = detail::concat("HeldNode[", c, "]");
    if (k.node < 0 || k.node >= num_nodes)
      detail::throw_invalid(at + ".node", k.node, detail::concat("0..", num_nodes - 1));
    if (!k.normal.allFinite() || !(std::abs(k.normal.norm() - 1) <= 1e-9))
      detail::throw_invalid(at + ".normal norm", k.normal.norm(), "1 (a finite unit vector)");
    if (k.wall < 0) detail::throw_invalid(at + ".wall", k.wall, ">= 0");
    if (!std::isfinite(k.gap)) detail::throw_invalid(at + ".gap", k.gap, "finite [m]");
    if (!k.displacement.allFinite())
      throw Error(detail::concat(at, ".displacement = (", k.displacement.transpose(),
                                 ") is invalid: finite [m]"));
  }
}

/// Prescribes du = the wall's displacement (HeldNode::displacement, zero at rest) on the three
/// components of every held node.
inline void hold_nodes(DirichletConditions& bc, const std::vector<HeldNode>& held) {
  validate_held_nodes(held, bc.num_dofs() / 3);
  for (const HeldNode& h : held)
    for (int k = 0; k < 3; ++k) bc.fix(h.node, k, h.displacement[k]);
}

/// The force each candidate's wall takes from the body over the solved step, -theta1 (p
/// direction + t1 tangent1 + t2 tangent2) [N] (one 3-vector per candidate, zero for skipped
/// ones and for p = 0), from the solution's x.
///
/// Why theta1: the equilibrium rows are the theta-method's balance divided by theta1 (f~ holds
/// f_ext / theta1), so p n stands for a force / theta1. Summing the rows over a body gives
/// rho M (v_{n+1} - v_n) / dt = f_ext + theta1 p n: theta1 p n is the step's mean contact force
/// (its impulse over dt) for every theta1; for theta1 = 1 it is p n itself.
inline std::vector<Eigen::Vector3d> contact_forces(const ContactLayout& layout, const Vector& x) {
  std::vector<Eigen::Vector3d> out(static_cast<std::size_t>(layout.num_contacts()),
                                   Eigen::Vector3d::Zero());
  for (Index c = 0; c < layout.num_contacts(); ++c) {
    const Index v = layout.variable[static_cast<std::size_t>(c)];
    if (v < 0) continue;
    const auto k = static_cast<std::size_t>(c);
    const int size = layout.size.empty() ? 1 : layout.size[k];
    if (v + size > x.size())
      throw Error(detail::concat("contact_forces: the solution has ", x.size(),
                                 " variables, contact ", c, " is variables ", v, "..", v + size - 1));
    Eigen::Vector3d f = x[v] * layout.direction[k];
    if (size == 3) f += x[v + 1] * layout.tangent1[k] + x[v + 2] * layout.tangent2[k];
    out[k] = -layout.theta1 * f;
  }
  return out;
}

/// Sums per-candidate forces (forces[c] belongs to wall walls_of[c]) into one 3-vector per wall
/// index 0..num_walls-1 [N]; num_walls is raised to cover the largest index seen.
inline std::vector<Eigen::Vector3d> sum_per_wall(const std::vector<Eigen::Vector3d>& forces,
                                                 const std::vector<Index>& walls_of,
                                                 Index num_walls = 0) {
  if (forces.size() != walls_of.size())
    throw Error(detail::concat("sum_per_wall: ", forces.size(), " forces for ", walls_of.size(),
                               " wall indices"));
  for (Index w : walls_of) num_walls = std::max(num_walls, w + 1);
  std::vector<Eigen::Vector3d> out(static_cast<std::size_t>(num_walls), Eigen::Vector3d::Zero());
  for (std::size_t c = 0; c < forces.size(); ++c) {
    if (walls_of[c] < 0) detail::throw_invalid("sum_per_wall: wall index", walls_of[c], ">= 0");
    out[static_cast<std::size_t>(walls_of[c])] += forces[c];
  }
  return out;
}

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_FEM_CONTACT_HPP
// ---- end coneflow/fem/contact.hpp ----
// ---- begin coneflow/fem/contact_blocks.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_FEM_CONTACT_BLOCKS_HPP
#define CONEFLOW_SINGLE_CONEFLOW_FEM_CONTACT_BLOCKS_HPP
/// @file
/// Appends the rigid-wall contact candidates (fem/contact.hpp) to a step problem built without
/// them: one block per candidate after the element blocks, unilateral (p >= 0) or Coulomb
/// ((mu p, t1, t2) in a second-order cone), with the costs that make the cone rows' multipliers
/// the end-of-step gap and the slip relative to the wall (derivation in fem/contact.hpp).

#include <algorithm>
#include <vector>

// ---- begin coneflow/fem/step_problem.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_FEM_STEP_PROBLEM_HPP
#define CONEFLOW_SINGLE_CONEFLOW_FEM_STEP_PROBLEM_HPP
/// @file
/// One time step of the generalised Hellinger-Reissner principle (paper eqs. 26-35) as a
/// block-separable conic problem, and the extraction of its solution.

#include <array>
#include <cmath>
#include <vector>

// ---- begin coneflow/fem/element_matrices.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_FEM_ELEMENT_MATRICES_HPP
#define CONEFLOW_SINGLE_CONEFLOW_FEM_ELEMENT_MATRICES_HPP
/// @file
/// Element matrices of the mixed (Hellinger-Reissner) tetrahedron, the paper's eqs. (27)-(31).
///
/// Dof ordering (all per element, node order of reference_tetrahedron.hpp):
///  - displacement / inertia r: node-major, index 3a + k for node a, component k in (x, y, z);
///  - stress: node-major, index 6s + c for stress node s, Voigt component c in
///    (xx, yy, zz, xy, xz, yz).
/// Every function takes the element's map: a straight-sided TetGeometry (mid-edge nodes at edge
/// midpoints; every matrix integrated exactly by the rule of degree given in the ElementOrder
/// policy) or a CurvedTetGeometry (the isoparametric 10-node map; the curved_* degrees, exact but
/// for the mass, see ElementOrder).

#include <Eigen/Core>

// ---- begin coneflow/fem/elasticity.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_FEM_ELASTICITY_HPP
#define CONEFLOW_SINGLE_CONEFLOW_FEM_ELASTICITY_HPP
/// @file
/// Isotropic linear elasticity in Voigt form: stress (xx, yy, zz, xy, xz, yz), strain with
/// engineering shears (exx, eyy, ezz, 2exy, 2exz, 2eyz), the paper's eqs. (2)-(3).

#include <cmath>

#include <Eigen/Core>


namespace coneflow {

/// 6x6 symmetric matrix acting on Voigt stress/strain vectors.
using VoigtMatrix = Eigen::Matrix<double, 6, 6>;
/// Voigt stress (xx, yy, zz, xy, xz, yz) [Pa] or engineering strain [-].
using VoigtVector = Eigen::Matrix<double, 6, 1>;

/// Elasticity (stiffness) matrix D with sigma = D eps (engineering shear strains): normal block
/// lambda + 2 mu on the diagonal and lambda off it, mu on the shear diagonal. E [Pa], nu in
/// (-1, 0.5). Throws Error otherwise.
inline VoigtMatrix elasticity_matrix(double young, double poisson) {
  detail::require_positive("Young's modulus E", young, "[Pa]");
  if (!(std::isfinite(poisson) && poisson > -1.0 && poisson < 0.5))
    detail::throw_invalid("Poisson's ratio nu", poisson, "-1 < nu < 0.5 (D is infinite at 0.5)");
  const double mu = young / (2.0 * (1.0 + poisson));
  const double lambda = young * poisson / ((1.0 + poisson) * (1.0 - 2.0 * poisson));
  VoigtMatrix d = VoigtMatrix::Zero();
  d.topLeftCorner<3, 3>().setConstant(lambda);
  for (int i = 0; i < 3; ++i) {
    d(i, i) = lambda + 2.0 * mu;
    d(3 + i, 3 + i) = mu;
  }
  return d;
}

/// Compliance matrix Cmat = D^-1 with eps = Cmat sigma (the paper's eq. 7), E [Pa], nu in
/// (-1, 0.5]: material's isotropic_compliance() (material/isotropic_compliance.hpp), under the
/// name fem has always used. Finite and singular at nu = 0.5 (unlike D), which is why the mixed
/// formulation works with it. Throws Error otherwise.
inline VoigtMatrix compliance_matrix(double young, double poisson) {
  return isotropic_compliance(young, poisson);
}

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_FEM_ELASTICITY_HPP
// ---- end coneflow/fem/elasticity.hpp ----
// ---- begin coneflow/fem/strain_displacement.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_FEM_STRAIN_DISPLACEMENT_HPP
#define CONEFLOW_SINGLE_CONEFLOW_FEM_STRAIN_DISPLACEMENT_HPP
/// @file
/// The strain-displacement matrix B_u of the paper's eq. (25).

#include <Eigen/Core>


namespace coneflow {

/// B_u (6 x 3n) from physical shape-function gradients G (n x 3, row a = grad N_a [1/m]):
/// eps = B_u u_hat with u_hat node-major (u_x, u_y, u_z of node 0, then node 1, ...) and eps in
/// Voigt order with engineering shears (exx, eyy, ezz, 2exy, 2exz, 2eyz).
template <int N>
Eigen::Matrix<double, 6, 3 * N> strain_displacement(const Eigen::Matrix<double, N, 3>& grad) {
  Eigen::Matrix<double, 6, 3 * N> b = Eigen::Matrix<double, 6, 3 * N>::Zero();
  for (int a = 0; a < N; ++a) {
    const double gx = grad(a, 0), gy = grad(a, 1), gz = grad(a, 2);
    b(0, 3 * a) = gx;
    b(1, 3 * a + 1) = gy;
    b(2, 3 * a + 2) = gz;
    b(3, 3 * a) = gy;  // 2 eps_xy = du_x/dy + du_y/dx
    b(3, 3 * a + 1) = gx;
    b(4, 3 * a) = gz;  // 2 eps_xz = du_x/dz + du_z/dx
    b(4, 3 * a + 2) = gx;
    b(5, 3 * a + 1) = gz;  // 2 eps_yz = du_y/dz + du_z/dy
    b(5, 3 * a + 2) = gy;
  }
  return b;
}

/// Physical gradients (displacement_nodes x 3) [1/m] of the displacement shape functions at
/// reference point xi of a TetGeometry or CurvedTetGeometry.
template <class Order, class Geometry>
Eigen::Matrix<double, Order::displacement_nodes, 3> displacement_gradients(
    const Geometry& geometry, const Eigen::Vector3d& xi) {
  return Order::DisplacementShape::gradients(xi) * geometry.inverse_jacobian_at(xi);
}

/// B_u (6 x displacement_dofs) [1/m] of element order `Order` at reference point xi.
template <class Order, class Geometry>
Eigen::Matrix<double, 6, Order::displacement_dofs> strain_displacement(
    const Geometry& geometry, const Eigen::Vector3d& xi) {
  return strain_displacement<Order::displacement_nodes>(
      displacement_gradients<Order>(geometry, xi));
}

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_FEM_STRAIN_DISPLACEMENT_HPP
// ---- end coneflow/fem/strain_displacement.hpp ----

namespace coneflow {

namespace detail {
/// The quadrature degree for a map: the straight one when it is affine, else the curved one.
template <class Geometry>
constexpr int degree_for(int straight, int curved) {
  return Geometry::affine ? straight : curved;
}
}  // namespace detail

/// B_e = int N_sigma' B_u dV, (stress_dofs x displacement_dofs) [m^2]. B_e' sigma_hat are the
/// internal nodal forces of the (discontinuous) element stress sigma_hat.
template <class Order, class Geometry>
Eigen::Matrix<double, Order::stress_dofs, Order::displacement_dofs> element_coupling(
    const Geometry& g) {
  Eigen::Matrix<double, Order::stress_dofs, Order::displacement_dofs> b;
  b.setZero();
  const auto& rule = tetrahedron_quadrature(detail::degree_for<Geometry>(
      Order::coupling_quadrature_degree, Order::curved_coupling_quadrature_degree));
  for (int q = 0; q < rule.size(); ++q) {
    const auto bu = strain_displacement<Order>(g, rule.points[q]);
    const auto ns = Order::StressShape::values(rule.points[q]);
    const double w = rule.weights[q] * g.det_jacobian_at(rule.points[q]);
    for (int s = 0; s < Order::stress_nodes; ++s)
      b.template middleRows<6>(6 * s) += (w * ns(s)) * bu;
  }
  return b;
}

/// Scalar stress-node mass int N_sigma_s N_sigma_t dV, (stress_nodes x stress_nodes) [m^3].
template <class Order, class Geometry>
Eigen::Matrix<double, Order::stress_nodes, Order::stress_nodes> element_stress_mass(
    const Geometry& g) {
  Eigen::Matrix<double, Order::stress_nodes, Order::stress_nodes> m;
  m.setZero();
  const auto& rule = tetrahedron_quadrature(detail::degree_for<Geometry>(
      Order::compliance_quadrature_degree, Order::curved_compliance_quadrature_degree));
  for (int q = 0; q < rule.size(); ++q) {
    const auto n = Order::StressShape::values(rule.points[q]);
    m += (rule.weights[q] * g.det_jacobian_at(rule.points[q])) * (n * n.transpose());
  }
  return m;
}

/// C_e = int N_sigma' Cmat N_sigma dV (stress_dofs x stress_dofs) [m^3/Pa], Cmat the 6x6
/// compliance (compliance_matrix()); equals (stress mass) kron Cmat for a constant Cmat.
template <class Order, class Geometry>
Eigen::Matrix<double, Order::stress_dofs, Order::stress_dofs> element_compliance(
    const Geometry& g, const VoigtMatrix& compliance) {
  const auto ms = element_stress_mass<Order>(g);
  Eigen::Matrix<double, Order::stress_dofs, Order::stress_dofs> c;
  for (int s = 0; s < Order::stress_nodes; ++s)
    for (int t = 0; t < Order::stress_nodes; ++t)
      c.template block<6, 6>(6 * s, 6 * t) = ms(s, t) * compliance;
  return c;
}

/// Scalar consistent mass int N_a N_b dV (displacement_nodes x displacement_nodes) [m^3],
/// without density.
template <class Order, class Geometry>
Eigen::Matrix<double, Order::displacement_nodes, Order::displacement_nodes> element_scalar_mass(
    const Geometry& g) {
  Eigen::Matrix<double, Order::displacement_nodes, Order::displacement_nodes> m;
  m.setZero();
  const auto& rule = tetrahedron_quadrature(detail::degree_for<Geometry>(
      Order::mass_quadrature_degree, Order::curved_mass_quadrature_degree));
  for (int q = 0; q < rule.size(); ++q) {
    const auto n = Order::DisplacementShape::values(rule.points[q]);
    m += (rule.weights[q] * g.det_jacobian_at(rule.points[q])) * (n * n.transpose());
  }
  return m;
}

/// Expands a scalar nodal matrix (n x n) to the 3-component node-major form (3n x 3n):
/// entry (3a + k, 3b + k) = s(a, b).
template <int N>
Eigen::Matrix<double, 3 * N, 3 * N> expand_to_vector(const Eigen::Matrix<double, N, N>& s) {
  Eigen::Matrix<double, 3 * N, 3 * N> v;
  v.setZero();
  for (int a = 0; a < N; ++a)
    for (int b = 0; b < N; ++b)
      for (int k = 0; k < 3; ++k) v(3 * a + k, 3 * b + k) = s(a, b);
  return v;
}

/// Vector consistent mass M_e = int N_u' N_u dV (displacement_dofs square) [m^3], no density.
template <class Order, class Geometry>
Eigen::Matrix<double, Order::displacement_dofs, Order::displacement_dofs> element_mass(
    const Geometry& g) {
  return expand_to_vector<Order::displacement_nodes>(element_scalar_mass<Order>(g));
}

/// A_e = int N_r' N_u dV (inertia_dofs x displacement_dofs) [m^3]. r is interpolated with the
/// displacement shape functions, discontinuous per element, so A_e = M_e.
template <class Order, class Geometry>
Eigen::Matrix<double, Order::inertia_dofs, Order::displacement_dofs> element_inertia_coupling(
    const Geometry& g) {
  return element_mass<Order>(g);
}

/// D_e = int N_r' (1/density) N_r dV (inertia_dofs square) [m^3 / (kg/m^3)] for a density
/// constant in the element (pass the step's rho~ = rho / (theta1 theta2)). Throws Error if
/// density is not finite and > 0.
template <class Order, class Geometry>
Eigen::Matrix<double, Order::inertia_dofs, Order::inertia_dofs> element_inertia_compliance(
    const Geometry& g, double density) {
  if (!(std::isfinite(density) && density > 0))
    detail::throw_invalid("density", density, "finite and > 0 [kg/m^3]");
  return element_mass<Order>(g) / density;
}

/// Body-force load int N_u' b dV (displacement_dofs) [N] of a constant body force b [N/m^3].
/// For P2 the vertex entries are -V/20 b and the mid-edge entries V/5 b (they sum to V b).
template <class Order, class Geometry>
Eigen::Matrix<double, Order::displacement_dofs, 1> element_body_force(const Geometry& g,
                                                                       const Eigen::Vector3d& b) {
  Eigen::Matrix<double, Order::displacement_dofs, 1> f;
  f.setZero();
  const auto& rule = tetrahedron_quadrature(detail::degree_for<Geometry>(
      Order::displacement_degree, Order::curved_body_force_quadrature_degree));
  for (int q = 0; q < rule.size(); ++q) {
    const auto n = Order::DisplacementShape::values(rule.points[q]);
    const double w = rule.weights[q] * g.det_jacobian_at(rule.points[q]);
    for (int a = 0; a < Order::displacement_nodes; ++a) f.template segment<3>(3 * a) += w * n(a) * b;
  }
  return f;
}

/// Body-force load int N_u' b(x) dV for a position-dependent body force: `body(x)` returns the
/// force density [N/m^3] at physical point x; the rule is exact when b is a polynomial of degree
/// <= quadrature_degree - displacement_degree (on a curved element, minus 3 (D - 1) more).
template <class Order, class Geometry, class BodyForce>
Eigen::Matrix<double, Order::displacement_dofs, 1> element_body_force(const Geometry& g,
                                                                       const BodyForce& body,
                                                                       int quadrature_degree) {
  Eigen::Matrix<double, Order::displacement_dofs, 1> f;
  f.setZero();
  const auto& rule = tetrahedron_quadrature(quadrature_degree);
  for (int q = 0; q < rule.size(); ++q) {
    const auto n = Order::DisplacementShape::values(rule.points[q]);
    const Eigen::Vector3d b = body(g.map(rule.points[q]));
    const double w = rule.weights[q] * g.det_jacobian_at(rule.points[q]);
    for (int a = 0; a < Order::displacement_nodes; ++a) f.template segment<3>(3 * a) += w * n(a) * b;
  }
  return f;
}

/// All element matrices of one tetrahedron for one element order, computed together.
template <class Order>
struct ElementMatrices {
  double volume = 0;  ///< [m^3]
  Eigen::Matrix<double, Order::stress_dofs, Order::displacement_dofs> coupling;    ///< B_e
  Eigen::Matrix<double, Order::stress_dofs, Order::stress_dofs> compliance;        ///< C_e
  Eigen::Matrix<double, Order::displacement_nodes, Order::displacement_nodes> mass;  ///< scalar M_e
};

/// Computes B_e, C_e and the scalar M_e (A_e = expand_to_vector(M_e), D_e = A_e / rho~) on the
/// element map g (TetGeometry or CurvedTetGeometry) with compliance Cmat. A step that needs no
/// compliance (rigid-plastic) or no mass (static) passes false for it: that matrix is then zero.
template <class Order, class Geometry>
ElementMatrices<Order> element_matrices_on(const Geometry& g, const VoigtMatrix& compliance,
                                           bool with_compliance = true, bool with_mass = true) {
  ElementMatrices<Order> m;
  m.volume = g.volume;
  m.coupling = element_coupling<Order>(g);
  if (with_compliance)
    m.compliance = element_compliance<Order>(g, compliance);
  else
    m.compliance.setZero();
  if (with_mass)
    m.mass = element_scalar_mass<Order>(g);
  else
    m.mass.setZero();
  return m;
}

/// The same for the straight tetrahedron with vertices x (row i = vertex i). Throws Error for an
/// inverted or degenerate element (see tet_geometry()).
template <class Order>
ElementMatrices<Order> element_matrices(const TetVertices& x, const VoigtMatrix& compliance,
                                        Index element = -1) {
  return element_matrices_on<Order>(tet_geometry(x, element), compliance);
}

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_FEM_ELEMENT_MATRICES_HPP
// ---- end coneflow/fem/element_matrices.hpp ----

namespace coneflow {

/// The configuration on which IncrementalSolver builds a step (B, element volumes, loads).
///
/// `Start`: the geometry x_n at the start of the step (the paper's scheme). A rigid rotation by
/// dtheta then shows a strain sym(grad_{x_n} du) = (cos dtheta - 1) ~ -dtheta^2/2, so every
/// step creates a spurious stretch (K steps to an angle theta: ~theta^2 / (2K), first order in
/// the step size).
/// `Midpoint`: a predictor on x_n, then correctors on x_n + du/2 with du from the previous pass
/// (Hughes-Winget): the gradient of a rigid rotation on the midpoint configuration is exactly
/// skew (Cayley transform), so it gives no strain, and equilibrium on the midpoint lags the
/// load by half a step instead of a whole one. Costs 1 + corrector_passes solves per step.
enum class StepGeometry { Start, Midpoint };

/// Time-integration settings of a step (paper section 2.2).
struct StepSettings {
  double dt = 1;          ///< time step [s]
  double theta1 = 1;      ///< stress weight in the theta-method, in [0.5, 1] for stability
  double theta2 = 1;      ///< velocity weight, in [0.5, 1]
  bool inertia = true;    ///< false: static step (no r, no velocity), theta1 = theta2 = 1 implied
  bool elastic = true;    ///< false: rigid-plastic (no compliance term), as in limit analysis
  /// Configuration of the step (IncrementalSolver::step; build_step_problem uses the geometry
  /// it is given).
  StepGeometry geometry = StepGeometry::Start;
  /// Midpoint only: the most solves on the midpoint after the predictor, 1..50.
  int corrector_passes = 1;
  /// Midpoint only: the passes stop once the largest change of du between two passes is at
  /// most this fraction of du's largest entry; 0: always run all corrector_passes. The passes
  /// solve a fixed point (du places the midpoint and turns sigma_n); a pass short of it leaves
  /// each step the change of the internal forces with the geometry one pass late, an explicit
  /// initial-stress (geometric) stiffness whose gain does not shrink with the step: a bar
  /// pulled by a follower traction to 15% strain inverts an element after 100 one-pass steps
  /// (tests/fem/step.test.cpp). Converged passes are the implicit midpoint rule.
  double corrector_tolerance = 1e-4;
  /// Midpoint only: Anderson acceleration of the passes over the last m of them (0: plain
  /// passes, each guess the previous output), 0..10. Plain passes stall or alternate between
  /// two iterates when the stress that turns is large (a slender beam bent to a circle, a
  /// stretched bar); remembering 2-3 passes makes them converge in a few.
  int corrector_acceleration = 3;

  /// Throws Error naming the first field outside its allowed range.
  void validate() const {
    if (!(dt > 0) || !std::isfinite(dt)) detail::throw_invalid("StepSettings.dt", dt, "> 0 [s]");
    if (!(theta1 > 0 && theta1 <= 1))
      detail::throw_invalid("StepSettings.theta1", theta1, "in (0, 1]; >= 0.5 for stability");
    if (!(theta2 > 0 && theta2 <= 1))
      detail::throw_invalid("StepSettings.theta2", theta2, "in (0, 1]; >= 0.5 for stability");
    if (corrector_passes < 1 || corrector_passes > 50)
      detail::throw_invalid("StepSettings.corrector_passes", corrector_passes, "1..50");
    if (!(corrector_tolerance >= 0 && corrector_tolerance < 1))
      detail::throw_invalid("StepSettings.corrector_tolerance", corrector_tolerance, "in [0, 1)");
    if (corrector_acceleration < 0 || corrector_acceleration > 10)
      detail::throw_invalid("StepSettings.corrector_acceleration", corrector_acceleration, "0..10");
  }
};

/// The state a step starts from: stresses at the stress nodes of every element (discontinuous,
/// node-major Voigt, 6 * stress_nodes per element) [Pa] and nodal velocities (num_dofs) [m/s].
template <class Order>
struct StepState {
  /// One element's stresses: 6 per stress node, node-major Voigt [Pa].
  using ElementStress = Eigen::Matrix<double, Order::stress_dofs, 1>;
  std::vector<ElementStress> stress;  ///< per element
  Vector velocity;                    ///< per dof [m/s]

  /// At rest and stress-free, for `elements` elements and `dofs` dofs.
  static StepState zero(Index elements, Index dofs) {
    StepState s;
    s.stress.assign(static_cast<std::size_t>(elements), ElementStress::Zero());
    s.velocity = Vector::Zero(dofs);
    return s;
  }
};

/// Where each unknown of the step lives in the conic problem. Per element block e, variables are
/// [sigma_e (stress_dofs) | r_e (inertia_dofs, dynamic only) | xi_e (Yield::extra per stress
/// node)], cone rows are Yield::rows per stress node; the leading rows are equilibrium, one per
/// free dof, whose multipliers are -du. Contact candidates (fem/contact.hpp) follow the element
/// blocks, one block each: `contact`.
struct StepLayout {
  std::vector<Index> dof_row;  ///< equilibrium row of each dof, -1 for prescribed dofs
  /// Per element block: stress variables, inertia variables (0 in a static step), the yield
  /// cone's extra variables per stress node, and cone rows per stress node.
  /// @{
  Index stress_dofs = 0, inertia_dofs = 0, extra_per_node = 0, rows_per_node = 0;
  /// @}
  Index block_variables = 0;   ///< variables of one element block (all of the above)
  Index equilibrium_rows = 0;  ///< leading rows of the problem: one per free dof
  bool inertia = false;        ///< whether the step is dynamic (r_e in the blocks)
  ContactLayout contact;  ///< the contact candidates' variables and rows (none by default)
};

/// The step's conic problem and its layout.
struct StepProblem {
  ConicProblem problem;  ///< minimise 1/2 x'Px + q'x s.t. Ax + s = b, s in K
  StepLayout layout;     ///< where each unknown lives in it
};

/// Builds the step problem (35) as a minimisation:
///
///   min  sum_e 1/2 (sigma_e - sigma_n,e)' C_e (sigma_e - sigma_n,e) + (dt^2/2) r_e' D_e r_e
///          - (B_p du_p)' sigma - (A_p du_p)' r + extra costs
///   s.t. sum_e L_e' (B_e' sigma_e + A_e' r_e) = f~     (free dofs; multiplier -du)
///        H sigma_e(v) + H_x xi_e(v) + d in K           (every stress node v: the yield cone)
///
/// with D_e = M_e / rho~, rho~ = rho/(theta1 theta2), f~ from (31):
///   f~ = f_ext/theta1 + M_rho~ v_n/dt - (1 - theta1)/theta1 B' sigma_n,
/// f_ext the external nodal forces (body forces and tractions) [N]. Prescribed increments du_p
/// enter through the linear terms (their virtual work). The compliance is the material's unless
/// `settings.elastic` is false. The constant 1/2 sigma_n'C sigma_n is kept in objective_constant
/// so the objective is the step's complementary energy.
///
/// Rigid-wall contact candidates are added to the result by append_contact_blocks
/// (fem/contact_blocks.hpp), one block each after the element blocks.
template <class Order, class Yield>
StepProblem build_step_problem(const FeSpace<Order>& space, const Yield& material, double density,
                               const StepState<Order>& state, const DirichletConditions& bc,
                               const Vector& external_forces, const StepSettings& settings) {
  settings.validate();
  constexpr int SD = Order::stress_dofs, UD = Order::displacement_dofs, SN = Order::stress_nodes;
  constexpr int NR = Yield::rows, NX = Yield::extra;
  const Index ne = space.num_elements(), nd = space.num_dofs();
  if (bc.num_dofs() != nd)
    throw Error(detail::concat("DirichletConditions cover ", bc.num_dofs(),
                               " dofs: the space has ", nd));
  if (external_forces.size() != nd || !external_forces.allFinite())
    throw Error(detail::concat("external_forces has ", external_forces.size(),
                               " entries (or a non-finite one): it needs ", nd, " finite values"));
  if (static_cast<Index>(state.stress.size()) != ne)
    throw Error(detail::concat("StepState.stress has ", state.stress.size(), " elements: the space has ", ne));
  const bool inertia = settings.inertia;
  if (inertia && !(density > 0 && std::isfinite(density)))
    detail::throw_invalid("density", density, "finite and > 0 [kg/m^3] for a dynamic step");
  if (inertia && state.velocity.size() != nd)
    throw Error(detail::concat("StepState.velocity has ", state.velocity.size(),
                               " entries: it needs ", nd));
  const double theta1 = inertia ? settings.theta1 : 1.0;
  const double theta2 = inertia ? settings.theta2 : 1.0;
  const double dt = settings.dt;
  const double rho_tilde = inertia ? density / (theta1 * theta2) : 0;

  StepProblem out;
  StepLayout& L = out.layout;
  L.inertia = inertia;
  L.stress_dofs = SD;
  L.inertia_dofs = inertia ? UD : 0;
  L.extra_per_node = NX;
  L.rows_per_node = NR;
  L.block_variables = SD + L.inertia_dofs + SN * NX;
  L.dof_row.assign(static_cast<std::size_t>(nd), -1);
  Index rows = 0;
  for (Index d = 0; d < nd; ++d)
    if (!bc.fixed[static_cast<std::size_t>(d)]) L.dof_row[static_cast<std::size_t>(d)] = rows++;
  L.equilibrium_rows = rows;

  ConicProblem& p = out.problem;
  const Index nv = ne * L.block_variables;
  const Index nrows = rows + ne * SN * NR;
  p.q = Vector::Zero(nv);
  p.b = Vector::Zero(nrows);
  p.cones.clear();
  p.cones.push_back(zero_cone(rows));
  const auto layout = Yield::cone_layout();
  for (Index e = 0; e < ne * SN; ++e)
    for (const ConeSpec& c : layout) p.cones.push_back(c);
  if (rows == 0) p.cones.erase(p.cones.begin());

  // Right-hand side f~ on the free dofs: external forces and the theta-terms.
  Vector rhs = external_forces / theta1;
  std::vector<Triplet> a_trip, p_trip;
  a_trip.reserve(static_cast<std::size_t>(ne) * (SD + L.inertia_dofs) * UD / 2 +
                 static_cast<std::size_t>(ne * SN * NR * (6 + NX)));
  p_trip.reserve(static_cast<std::size_t>(ne) * (SD * SD + L.inertia_dofs * L.inertia_dofs) / 2);
  const Eigen::Matrix<double, 6, 6> compliance =
      settings.elastic ? Eigen::Matrix<double, 6, 6>(material.compliance())
                       : Eigen::Matrix<double, 6, 6>::Zero();
  double constant = 0;

  Eigen::Matrix<double, NR, 6> Hs;
  Eigen::Matrix<double, NR, NX> Hx;
  Eigen::Matrix<double, NR, 1> dv;
  Eigen::Matrix<double, NX, NX> Px;
  Eigen::Matrix<double, NX, 1> qx;

  for (Index e = 0; e < ne; ++e) {
    // B_e, C_e, M_e on the element's map (straight or curved: FeSpace::element_map).
    const ElementMatrices<Order> em = space.with_geometry(e, [&](const auto& g) {
      return element_matrices_on<Order>(g, compliance, settings.elastic, inertia);
    });
    const auto& nodes = space.elements[static_cast<std::size_t>(e)];
    const Index v0 = e * L.block_variables;
    const Index sigma0 = v0, r0 = v0 + SD, xi0 = v0 + SD + L.inertia_dofs;
    const auto& Be = em.coupling;  // SD x UD
    const auto& sn = state.stress[static_cast<std::size_t>(e)];
    if (!sn.allFinite())
      throw Error(detail::concat("StepState.stress of element ", e, " is not finite"));

    // Compliance term.
    if (settings.elastic) {
      const auto& Ce = em.compliance;
      const Eigen::Matrix<double, SD, 1> Csn = Ce * sn;
      p.q.segment<SD>(sigma0) -= Csn;
      constant += 0.5 * sn.dot(Csn);
      for (int j = 0; j < SD; ++j)
        for (int i = 0; i <= j; ++i)
          if (Ce(i, j) != 0) p_trip.emplace_back(sigma0 + i, sigma0 + j, Ce(i, j));
    }
    // Equilibrium columns of sigma_e: B_e' (UD x SD); prescribed dofs go to the objective.
    Eigen::Matrix<double, UD, 1> du_p;
    for (int a = 0; a < UD; ++a)
      du_p[a] = bc.increment[3 * nodes[a / 3] + a % 3] *
                (bc.fixed[static_cast<std::size_t>(3 * nodes[a / 3] + a % 3)] ? 1.0 : 0.0);
    for (int a = 0; a < UD; ++a) {
      const Index row = L.dof_row[static_cast<std::size_t>(3 * nodes[a / 3] + a % 3)];
      if (row < 0) continue;
      for (int i = 0; i < SD; ++i)
        if (Be(i, a) != 0) a_trip.emplace_back(row, sigma0 + i, Be(i, a));
    }
    p.q.segment<SD>(sigma0) -= Be * du_p;
    if (theta1 != 1) {
      const Eigen::Matrix<double, UD, 1> Bsn = Be.transpose() * sn;
      for (int a = 0; a < UD; ++a)
        rhs[3 * nodes[a / 3] + a % 3] -= (1 - theta1) / theta1 * Bsn[a];
    }
    // Inertia: r_e (discontinuous, N_u interpolation), A_e = M_e, D_e = M_e / rho~.
    if (inertia) {
      const auto Me = expand_to_vector<Order::displacement_nodes>(em.mass);
      const double dscale = dt * dt / rho_tilde;
      for (int j = 0; j < UD; ++j)
        for (int i = 0; i <= j; ++i)
          if (Me(i, j) != 0) p_trip.emplace_back(r0 + i, r0 + j, dscale * Me(i, j));
      for (int a = 0; a < UD; ++a) {
        const Index row = L.dof_row[static_cast<std::size_t>(3 * nodes[a / 3] + a % 3)];
        if (row < 0) continue;
        for (int i = 0; i < UD; ++i)
          if (Me(i, a) != 0) a_trip.emplace_back(row, r0 + i, Me(i, a));
      }
      p.q.segment<UD>(r0) -= Me * du_p;
      Eigen::Matrix<double, UD, 1> ve;
      for (int a = 0; a < UD; ++a) ve[a] = state.velocity[3 * nodes[a / 3] + a % 3];
      const Eigen::Matrix<double, UD, 1> mv = (rho_tilde / dt) * (Me * ve);
      for (int a = 0; a < UD; ++a) rhs[3 * nodes[a / 3] + a % 3] += mv[a];
    }
    // Yield cones at the stress nodes: s = Hs sigma_v + Hx xi_v + d in K.
    if constexpr (NR > 0) {
      NodeContext ctx;
      ctx.weight = em.volume / SN;
      ctx.dt = dt;
      for (int v = 0; v < SN; ++v) {
        ctx.sigma_previous = sn.template segment<6>(6 * v);
        material.node_map(ctx, Hs, Hx, dv);
        const Index row0 = rows + (e * SN + v) * NR;
        for (int r = 0; r < NR; ++r) {
          p.b[row0 + r] = dv[r];
          for (int c = 0; c < 6; ++c)
            if (Hs(r, c) != 0) a_trip.emplace_back(row0 + r, sigma0 + 6 * v + c, -Hs(r, c));
          for (int c = 0; c < NX; ++c)
            if (Hx(r, c) != 0) a_trip.emplace_back(row0 + r, xi0 + NX * v + c, -Hx(r, c));
        }
        if constexpr (NX > 0) {
          material.extra_cost(ctx, Px, qx);
          p.q.segment<NX>(xi0 + NX * v) += qx;
          for (int j = 0; j < NX; ++j)
            for (int i = 0; i <= j; ++i)
              if (Px(i, j) != 0) p_trip.emplace_back(xi0 + NX * v + i, xi0 + NX * v + j, Px(i, j));
        }
      }
    }
  }
  for (Index d = 0; d < nd; ++d) {
    const Index row = L.dof_row[static_cast<std::size_t>(d)];
    if (row >= 0) p.b[row] = rhs[d];
  }
  p.A.resize(nrows, nv);
  p.A.setFromTriplets(a_trip.begin(), a_trip.end());
  p.A.makeCompressed();
  p.P.resize(nv, nv);
  p.P.setFromTriplets(p_trip.begin(), p_trip.end());
  p.P.makeCompressed();
  p.objective_constant = constant;
  p.blocks.global_rows = rows;
  p.blocks.variable_offsets.resize(static_cast<std::size_t>(ne + 1));
  p.blocks.row_offsets.resize(static_cast<std::size_t>(ne + 1));
  for (Index e = 0; e <= ne; ++e) {
    p.blocks.variable_offsets[static_cast<std::size_t>(e)] = e * L.block_variables;
    p.blocks.row_offsets[static_cast<std::size_t>(e)] = rows + e * SN * NR;
  }
  return out;
}

/// The displacement increment of every dof from the step's solution: -z on free dofs, the
/// prescribed increment on the others [m].
inline Vector step_displacement(const StepLayout& layout, const DirichletConditions& bc,
                                const Vector& z) {
  const Index nd = static_cast<Index>(layout.dof_row.size());
  Vector du(nd);
  for (Index d = 0; d < nd; ++d) {
    const Index row = layout.dof_row[static_cast<std::size_t>(d)];
    du[d] = row >= 0 ? -z[row] : bc.increment[d];
  }
  return du;
}

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_FEM_STEP_PROBLEM_HPP
// ---- end coneflow/fem/step_problem.hpp ----

namespace coneflow {

/// Adds `contacts` to `sp`, a step problem built by build_step_problem with no contacts, on the
/// Dirichlet conditions `bc` it was built with (prescribed components: their rows do not exist,
/// the force directions lose those components and the cost takes their prescribed increment,
/// as for the normal). Fills sp.layout.contact (theta1 as the problem was built with). For each
/// kept candidate c with force directions d (the normal n, and for Coulomb the tangents e1, e2 of
/// tangent_basis(n)):
///
///   - columns: -d_j in the node's free equilibrium row j (the force p n + t e on the body);
///   - cone rows: -p in a nonnegative row (Frictionless, NoSlip); -(mu p, t1, t2) in a
///     second-order cone of 3 rows (Coulomb), b = 0;
///   - costs: q_p = gap - n.w + sum_{fixed j} n_j du_p,j (+ mu slip for Coulomb),
///     q_tk = -e_k.w + sum_{fixed j} e_k,j du_p,j, w = NodeContact::wall_displacement.
///
/// A candidate whose normal lies wholly on fixed dofs is skipped (the supports take its force).
/// Throws Error if sp already has contacts or its sizes do not match bc.
inline void append_contact_blocks(StepProblem& sp, const DirichletConditions& bc,
                                  const std::vector<NodeContact>& contacts, double theta1) {
  StepLayout& L = sp.layout;
  ConicProblem& p = sp.problem;
  const Index nd = static_cast<Index>(L.dof_row.size());
  if (bc.num_dofs() != nd)
    throw Error(detail::concat("append_contact_blocks: DirichletConditions cover ", bc.num_dofs(),
                               " dofs, the step problem ", nd));
  if (L.contact.num_contacts() != 0)
    throw Error("append_contact_blocks: the step problem already has contact candidates");
  validate_contacts(contacts, nd / 3);
  ContactLayout& CL = L.contact;
  const Index nv0 = p.variables(), nr0 = p.rows();
  CL.theta1 = theta1;
  CL.first_variable = nv0;
  CL.first_row = nr0;
  const std::size_t ncand = contacts.size();
  CL.variable.assign(ncand, -1);
  CL.row.assign(ncand, -1);
  CL.size.assign(ncand, 0);
  CL.direction.assign(ncand, Eigen::Vector3d::Zero());
  CL.tangent1.assign(ncand, Eigen::Vector3d::Zero());
  CL.tangent2.assign(ncand, Eigen::Vector3d::Zero());
  auto free_part = [&](Index node, const Eigen::Vector3d& d) {
    Eigen::Vector3d out = Eigen::Vector3d::Zero();
    for (int k = 0; k < 3; ++k)
      if (L.dof_row[static_cast<std::size_t>(3 * node + k)] >= 0) out[k] = d[k];
    return out;
  };
  // The cost of a force along d at `node`: the prescribed components' work and the wall's.
  auto cost_of = [&](Index node, const Eigen::Vector3d& d, const Eigen::Vector3d& w) {
    double c = -d.dot(w);
    for (int k = 0; k < 3; ++k)
      if (L.dof_row[static_cast<std::size_t>(3 * node + k)] < 0)
        c += d[k] * bc.increment[3 * node + k];
    return c;
  };
  Index nv = nv0, nr = nr0;
  for (std::size_t c = 0; c < ncand; ++c) {
    const NodeContact& k = contacts[c];
    const Eigen::Vector3d dir = free_part(k.node, k.normal);
    if (dir.isZero(0)) continue;
    CL.direction[c] = dir;
    CL.variable[c] = nv;
    CL.row[c] = nr;
    CL.size[c] = k.kind == ContactKind::Coulomb ? 3 : 1;
    if (CL.size[c] == 3) {
      const auto basis = tangent_basis(k.normal);
      CL.tangent1[c] = free_part(k.node, basis.first);
      CL.tangent2[c] = free_part(k.node, basis.second);
    }
    nv += CL.size[c];
    nr += CL.size[c];
  }
  if (nv == nv0) return;  // no candidate kept: the problem stays as it is
  // Every entry of the contact blocks lies in their own (new) columns: A gains columns and rows
  // by appending, the existing entries copied as they are (not re-sorted through triplets).
  std::vector<Triplet> trip;  // the new columns' entries, column index relative to nv0
  trip.reserve(static_cast<std::size_t>(7 * (nv - nv0)));
  p.q.conservativeResize(nv);
  p.b.conservativeResize(nr);
  p.q.tail(nv - nv0).setZero();
  p.b.tail(nr - nr0).setZero();
  for (std::size_t c = 0; c < ncand; ++c) {
    const Index v = CL.variable[c];
    if (v < 0) continue;
    const NodeContact& k = contacts[c];
    const Index r = CL.row[c];
    auto columns = [&](Index var, const Eigen::Vector3d& d) {
      for (int j = 0; j < 3; ++j) {
        const Index row = L.dof_row[static_cast<std::size_t>(3 * k.node + j)];
        if (row >= 0 && d[j] != 0) trip.emplace_back(row, var - nv0, -d[j]);
      }
    };
    columns(v, k.normal);
    p.q[v] = k.gap + cost_of(k.node, k.normal, k.wall_displacement);
    if (CL.size[c] == 1) {
      trip.emplace_back(r, v - nv0, -1.0);
      p.cones.push_back(nonnegative_cone(1));
    } else {
      const auto basis = tangent_basis(k.normal);
      columns(v + 1, basis.first);
      columns(v + 2, basis.second);
      p.q[v] += k.friction * k.slip;
      p.q[v + 1] = cost_of(k.node, basis.first, k.wall_displacement);
      p.q[v + 2] = cost_of(k.node, basis.second, k.wall_displacement);
      trip.emplace_back(r, v - nv0, -k.friction);
      trip.emplace_back(r + 1, v + 1 - nv0, -1.0);
      trip.emplace_back(r + 2, v + 2 - nv0, -1.0);
      p.cones.push_back(second_order_cone(3));
    }
  }
  SparseMatrix added(nr, nv - nv0);
  added.setFromTriplets(trip.begin(), trip.end());
  added.makeCompressed();
  p.A.makeCompressed();
  const Index nnz0 = static_cast<Index>(p.A.nonZeros());
  SparseMatrix A(nr, nv);
  A.resizeNonZeros(nnz0 + static_cast<Index>(added.nonZeros()));
  std::copy(p.A.outerIndexPtr(), p.A.outerIndexPtr() + nv0 + 1, A.outerIndexPtr());
  for (Index j = 1; j <= nv - nv0; ++j) A.outerIndexPtr()[nv0 + j] = nnz0 + added.outerIndexPtr()[j];
  std::copy(p.A.innerIndexPtr(), p.A.innerIndexPtr() + nnz0, A.innerIndexPtr());
  std::copy(p.A.valuePtr(), p.A.valuePtr() + nnz0, A.valuePtr());
  std::copy(added.innerIndexPtr(), added.innerIndexPtr() + added.nonZeros(), A.innerIndexPtr() + nnz0);
  std::copy(added.valuePtr(), added.valuePtr() + added.nonZeros(), A.valuePtr() + nnz0);
  p.A = std::move(A);
  p.P.conservativeResize(nv, nv);  // the contact blocks have no quadratic cost
  p.P.makeCompressed();
  if (!p.blocks.empty()) {
    for (std::size_t c = 0; c < ncand; ++c) {
      if (CL.variable[c] < 0) continue;
      p.blocks.variable_offsets.push_back(CL.variable[c] + CL.size[c]);
      p.blocks.row_offsets.push_back(CL.row[c] + CL.size[c]);
    }
  }
}

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_FEM_CONTACT_BLOCKS_HPP
// ---- end coneflow/fem/contact_blocks.hpp ----
// ---- begin coneflow/fem/face_load.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_FEM_FACE_LOAD_HPP
#define CONEFLOW_SINGLE_CONEFLOW_FEM_FACE_LOAD_HPP
/// @file
/// Face (traction) loads int_face N_u' t dS on a triangular face of a tetrahedron (straight or,
/// for P2, curved through its mid-edge nodes),
/// and the map from a tetrahedron's local faces to its element nodes.
///
/// Face node order: vertices 0, 1, 2 then mid-edge nodes [0-1], [1-2], [2-0] (P2 only), dofs
/// node-major (x, y, z per node). The unit normal of a face (a, b, c) is
/// (b - a) x (c - a) / |...|; for the faces returned by tet_face_nodes() it points outward.

#include <algorithm>
#include <array>
#include <cmath>

#include <Eigen/Core>
#include <Eigen/Geometry>


namespace coneflow {

/// Element-local node indices (into the displacement nodes of Order) of local face f (0..3) in
/// face node order: the vertices of kTetrahedronFaces[f] (mesh/boundary_faces.hpp, so that a
/// BoundaryFace's local_face and its load agree by construction), then its edge midpoints. Throws Error for f outside 0..3.
template <class Order>
std::array<int, Order::face_nodes> tet_face_nodes(int face) {
  if (face < 0 || face > 3) detail::throw_invalid("local face", face, "0..3");
  std::array<int, Order::face_nodes> nodes{};
  const auto& v = kTetrahedronFaces[face];
  for (int i = 0; i < 3; ++i) nodes[i] = v[i];
  if constexpr (Order::face_nodes == 6) {
    for (int e = 0; e < 3; ++e) {
      const int a = v[kTriangleEdges[e][0]], b = v[kTriangleEdges[e][1]];
      for (int k = 0; k < 6; ++k) {
        const auto& te = kTetrahedronEdges[k];
        if ((te[0] == a && te[1] == b) || (te[0] == b && te[1] == a)) nodes[3 + e] = 4 + k;
      }
    }
  }
  return nodes;
}

/// Face load int_face N_u' t(x, n) dS (3 * face_nodes) [N] on the face whose nodes (face node
/// order, rows = current coordinates [m]) are `nodes`, mapped isoparametrically: x(s) =
/// sum N_a(s) x_a, so a P2 face with mid-edge nodes off its chords is curved, and the unit normal
/// n(s) = x_s x x_t / |x_s x x_t| turns over it. `traction(x, n)` returns the traction [Pa] at
/// physical point x given the unit normal n there (follower loads such as pressure use the
/// current orientation). Exact for a flat face and t a polynomial of degree <=
/// quadrature_degree - degree. Throws Error for a degenerate face (zero area element at a
/// quadrature point) or a non-finite traction.
template <class Order, class Traction>
Eigen::Matrix<double, 3 * Order::face_nodes, 1> curved_face_traction_load(
    const Eigen::Matrix<double, Order::face_nodes, 3>& nodes, const Traction& traction,
    int quadrature_degree) {
  const double scale = std::max((nodes.row(1) - nodes.row(0)).squaredNorm(),
                                (nodes.row(2) - nodes.row(0)).squaredNorm());
  Eigen::Matrix<double, 3 * Order::face_nodes, 1> f;
  f.setZero();
  const auto& rule = triangle_quadrature(quadrature_degree);
  for (int q = 0; q < rule.size(); ++q) {
    const Eigen::Vector2d& s = rule.points[q];
    const auto nv = Order::FaceShape::values(s);
    const Eigen::Matrix<double, 3, 2> tangents =
        nodes.transpose() * Order::FaceShape::gradients(s);
    const Eigen::Vector3d cross = tangents.col(0).cross(tangents.col(1));
    const double area2 = cross.norm();  // |dx/ds x dx/dt|: twice the area for a flat face
    if (!(area2 > 1e-14 * scale))
      throw Error(detail::concat("face traction load: face (", nodes.row(0), "), (", nodes.row(1),
                                 "), (", nodes.row(2), ") has area element ", 0.5 * area2,
                                 " [m^2] at reference point (", s.transpose(),
                                 "); it must be > 0"));
    const Eigen::Vector3d x = nodes.transpose() * nv;
    const Eigen::Vector3d t = traction(x, Eigen::Vector3d(cross / area2));
    if (!t.allFinite())
      throw Error(detail::concat("face traction load: traction at (", x.transpose(), ") is (",
                                 t.transpose(), "): it must be finite"));
    const double w = rule.weights[q] * area2;
    for (int i = 0; i < Order::face_nodes; ++i) f.template segment<3>(3 * i) += w * nv(i) * t;
  }
  return f;
}

/// The face nodes (face node order, rows [m]) of the straight triangle with vertex rows `face`:
/// the vertices, then (P2) the mid-edge points on the chords.
template <class Order>
Eigen::Matrix<double, Order::face_nodes, 3> straight_face_nodes(const Eigen::Matrix3d& face) {
  Eigen::Matrix<double, Order::face_nodes, 3> nodes;
  nodes.template topRows<3>() = face;
  if constexpr (Order::face_nodes == 6)
    for (int e = 0; e < 3; ++e)
      nodes.row(3 + e) = 0.5 * (face.row(kTriangleEdges[e][0]) + face.row(kTriangleEdges[e][1]));
  return nodes;
}

/// Face load int_face N_u' t(x, n) dS (3 * face_nodes) [N] on the straight triangle with vertex
/// rows `face` (3x3, current geometry [m]) and the unit normal of its plane; otherwise as
/// curved_face_traction_load (which it calls with the mid-edge nodes on the chords).
template <class Order, class Traction>
Eigen::Matrix<double, 3 * Order::face_nodes, 1> face_traction_load(
    const Eigen::Matrix3d& face, const Traction& traction, int quadrature_degree) {
  return curved_face_traction_load<Order>(straight_face_nodes<Order>(face), traction,
                                          quadrature_degree);
}

/// Face load of a constant traction t [Pa] (exact). For P2 the vertex entries are zero and the
/// mid-edge entries A/3 t.
template <class Order>
Eigen::Matrix<double, 3 * Order::face_nodes, 1> face_traction_load(const Eigen::Matrix3d& face,
                                                                  const Eigen::Vector3d& t) {
  return face_traction_load<Order>(
      face, [&t](const Eigen::Vector3d&, const Eigen::Vector3d&) { return t; },
      Order::displacement_degree);
}

/// Follower pressure load: traction -p n with n the unit normal of the current face geometry
/// (p > 0 pushes against the normal, i.e. into the body for an outward face) [Pa].
template <class Order>
Eigen::Matrix<double, 3 * Order::face_nodes, 1> face_pressure_load(const Eigen::Matrix3d& face,
                                                                  double pressure) {
  return face_traction_load<Order>(
      face,
      [pressure](const Eigen::Vector3d&, const Eigen::Vector3d& n) -> Eigen::Vector3d {
        return -pressure * n;
      },
      Order::displacement_degree);
}

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_FEM_FACE_LOAD_HPP
// ---- end coneflow/fem/face_load.hpp ----
// ---- begin coneflow/fem/incremental_solver.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_FEM_INCREMENTAL_SOLVER_HPP
#define CONEFLOW_SINGLE_CONEFLOW_FEM_INCREMENTAL_SOLVER_HPP
/// @file
/// A body advanced step by step with the Hellinger-Reissner step problem: loads, solve, velocity
/// and stress updates, objective stress rotation, updated geometry.

#include <array>
#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Geometry>

// ---- begin coneflow/fem/loads.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_FEM_LOADS_HPP
#define CONEFLOW_SINGLE_CONEFLOW_FEM_LOADS_HPP
/// @file
/// Assembled load vectors: body forces over the elements, tractions over tagged boundary faces.

#include <cmath>
#include <functional>

#include <Eigen/Cholesky>
#include <Eigen/Geometry>


namespace coneflow {

/// A traction on the boundary faces carrying `tag`: `traction(x, n)` [Pa] at point x with unit
/// outward normal n. A dead load is integrated once on the initial geometry and keeps its nodal
/// forces; a follower load is integrated on the current geometry every step, so it turns and
/// stretches with the face (pressure, an end moment that follows the section).
struct SurfaceLoad {
  /// The boundary tag of the loaded faces (BoundaryFace::tag; e.g. a box mesh's side number).
  Index tag = 0;
  /// traction(x, n): the traction [Pa] at point x [m] of a loaded face with unit outward normal
  /// n (evaluated at the quadrature points; a dead load on the initial faces, a follower load on
  /// the current ones). Must be set: an empty function is an error at assembly.
  std::function<Eigen::Vector3d(const Eigen::Vector3d&, const Eigen::Vector3d&)> traction;
  bool follower = false;  ///< true: the traction turns with the face (a pressure)
  int quadrature_degree = 4;  ///< exact for tractions of degree <= 4 - displacement degree
};

/// Nodal forces [N] of a constant body force b [N/m^3] on the current geometry (size num_dofs).
template <class Order>
Vector assemble_body_force(const FeSpace<Order>& space, const Eigen::Vector3d& b) {
  if (!b.allFinite()) throw Error("body force has a non-finite component");
  Vector f = Vector::Zero(space.num_dofs());
  for (Index e = 0; e < space.num_elements(); ++e) {
    const auto fe = space.with_geometry(
        e, [&b](const auto& g) { return element_body_force<Order>(g, b); });
    const auto& nodes = space.elements[static_cast<std::size_t>(e)];
    for (int a = 0; a < Order::displacement_nodes; ++a)
      f.segment<3>(3 * nodes[a]) += fe.template segment<3>(3 * a);
  }
  return f;
}

namespace detail {

/// The current nodes of boundary face `face` in face node order (rows [m]): all of them for a
/// curved space; for a straight one the vertices with the mid-edge points on the chords (the
/// face the affine element map sees).
template <class Order>
Eigen::Matrix<double, Order::face_nodes, 3> current_face_nodes(const FeSpace<Order>& space,
                                                               const BoundaryFace& face) {
  const auto& element = space.elements[static_cast<std::size_t>(face.element)];
  const auto local = tet_face_nodes<Order>(face.local_face);
  if (space.curved()) {
    Eigen::Matrix<double, Order::face_nodes, 3> nodes;
    for (int i = 0; i < Order::face_nodes; ++i) nodes.row(i) = space.nodes.row(element[local[i]]);
    return nodes;
  }
  Eigen::Matrix3d corners;
  for (int i = 0; i < 3; ++i) corners.row(i) = space.nodes.row(element[local[i]]);
  return straight_face_nodes<Order>(corners);
}

inline Error no_face_with_tag(const char* what, Index tag) {
  return Error(concat(what, ".tag = ", tag, ": no boundary face carries this tag"));
}

}  // namespace detail

/// Nodal forces [N] of a surface load on the current geometry (size num_dofs). Throws Error if
/// no boundary face carries the load's tag.
template <class Order>
Vector assemble_surface_load(const FeSpace<Order>& space, const SurfaceLoad& load) {
  if (!load.traction) throw Error("SurfaceLoad.traction is empty: give a function (x, n) -> t");
  Vector f = Vector::Zero(space.num_dofs());
  Index faces = 0;
  for (const BoundaryFace& face : space.boundary) {
    if (face.tag != load.tag) continue;
    ++faces;
    const auto& element = space.elements[static_cast<std::size_t>(face.element)];
    const auto local = tet_face_nodes<Order>(face.local_face);
    const Eigen::Matrix<double, 3 * Order::face_nodes, 1> fe = curved_face_traction_load<Order>(
        detail::current_face_nodes(space, face), load.traction, load.quadrature_degree);
    for (int a = 0; a < Order::face_nodes; ++a)
      f.segment<3>(3 * element[local[a]]) += fe.template segment<3>(3 * a);
  }
  if (faces == 0) throw detail::no_face_with_tag("SurfaceLoad", load.tag);
  return f;
}

/// Area, centroid, mean normal and second moment of the boundary faces carrying one tag, on the
/// current geometry, integrated over the same face maps and quadrature points as the loads.
struct FaceSection {
  double area = 0;                                          ///< [m^2]
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();       ///< area centroid [m]
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();         ///< int n dS / |int n dS| (outward)
  Eigen::Matrix3d second_moment = Eigen::Matrix3d::Zero();  ///< int (x-c)(x-c)' dS [m^4]
};

/// The FaceSection of the faces carrying `tag` (quadrature of `degree` on each face; the same
/// rule as a SurfaceLoad of that quadrature_degree). Throws Error if no face carries the tag.
template <class Order>
FaceSection face_section(const FeSpace<Order>& space, Index tag, int degree = 4) {
  const auto& rule = triangle_quadrature(degree);
  FaceSection s;
  Eigen::Vector3d first = Eigen::Vector3d::Zero(), normal = Eigen::Vector3d::Zero();
  Eigen::Matrix3d second = Eigen::Matrix3d::Zero();
  Index faces = 0;
  for (const BoundaryFace& face : space.boundary) {
    if (face.tag != tag) continue;
    ++faces;
    const auto nodes = detail::current_face_nodes(space, face);
    for (int q = 0; q < rule.size(); ++q) {
      const Eigen::Vector2d& p = rule.points[q];
      const Eigen::Vector3d x = nodes.transpose() * Order::FaceShape::values(p);
      const Eigen::Matrix<double, 3, 2> tangents =
          nodes.transpose() * Order::FaceShape::gradients(p);
      const Eigen::Vector3d da = rule.weights[q] * tangents.col(0).cross(tangents.col(1));
      const double w = da.norm();
      s.area += w;
      first += w * x;
      second += w * x * x.transpose();
      normal += da;
    }
  }
  if (faces == 0) throw detail::no_face_with_tag("face_section", tag);
  if (!(s.area > 0) || !(normal.norm() > 0))
    throw Error(detail::concat("face_section: the faces of tag ", tag, " have area ", s.area,
                               " [m^2] and mean normal ", normal.norm(), "; both must be > 0"));
  s.centroid = first / s.area;
  s.normal = normal.normalized();
  s.second_moment = second - s.area * s.centroid * s.centroid.transpose();
  return s;
}

/// A couple that follows the faces carrying `tag` (an end moment on a beam's section): on the
/// current faces, the traction sigma(x) nbar with nbar their mean unit normal and sigma linear
/// in x about their area centroid, sigma = k.(x - c), k in the faces' plane chosen from their
/// second moment so that the traction's resultant is exactly `moment` and no force, however
/// the faces warp or thin. `moment` [N m] is a fixed vector (the bending axis of a planar
/// problem); a linear normal traction makes no torque, so its component along nbar must be
/// negligible (it is dropped; follower_couple_gradient).
struct FollowerCouple {
  /// The boundary tag of the faces carrying the couple (the beam's end section).
  Index tag = 0;
  Eigen::Vector3d moment = Eigen::Vector3d::Zero();  ///< the couple [N m]
  /// Degree of the face quadrature (as SurfaceLoad::quadrature_degree): the traction is linear
  /// in x, so its product with a P2 test function is of degree 3 on a straight face and 4 is
  /// exact there, with one degree to spare for a curved face.
  int quadrature_degree = 4;
};

/// The stress gradient k [Pa/m] of a FollowerCouple on section `s`: k in the plane normal to
/// s.normal with (P J P) k = nbar x moment, J the second moment, P the projector on the plane.
/// The component of `moment` along the normal is dropped (a mesh that is not exactly symmetric
/// tilts the faces by ~1e-4); Error if it exceeds 1e-2 of the norm
/// (a torque the traction cannot make).
inline Eigen::Vector3d follower_couple_gradient(const FaceSection& s,
                                                const Eigen::Vector3d& moment) {
  const Eigen::Vector3d& n = s.normal;
  if (std::abs(moment.dot(n)) > 1e-2 * moment.norm())
    throw Error(detail::concat("FollowerCouple.moment = (", moment.transpose(),
                               ") has a component ", moment.dot(n), " along the faces' normal (",
                               n.transpose(), "): a linear normal traction makes no torque; ",
                               "the moment must lie in the faces' plane"));
  // An orthonormal basis (e1, e2) of the plane.
  const Eigen::Vector3d e1 = n.unitOrthogonal(), e2 = n.cross(e1);
  Eigen::Matrix<double, 3, 2> basis;
  basis << e1, e2;
  const Eigen::Matrix2d j = basis.transpose() * s.second_moment * basis;
  const Eigen::Vector2d k = j.ldlt().solve(basis.transpose() * n.cross(moment - moment.dot(n) * n));
  if (!k.allFinite() || j.determinant() <= 0)
    throw Error(detail::concat("FollowerCouple: the faces' second moment in their plane is "
                               "singular (det ", j.determinant(), " [m^8]): a couple needs "
                               "faces spread in two directions"));
  return basis * k;
}

/// Nodal forces [N] of a FollowerCouple on the current geometry (size num_dofs).
template <class Order>
Vector assemble_follower_couple(const FeSpace<Order>& space, const FollowerCouple& couple) {
  if (!couple.moment.allFinite())
    detail::throw_invalid("FollowerCouple.moment", couple.moment.transpose(), "finite values");
  if (couple.moment.isZero()) return Vector::Zero(space.num_dofs());
  const FaceSection s = face_section(space, couple.tag, couple.quadrature_degree);
  const Eigen::Vector3d k = follower_couple_gradient(s, couple.moment);
  SurfaceLoad load;
  load.tag = couple.tag;
  load.quadrature_degree = couple.quadrature_degree;
  load.traction = [&](const Eigen::Vector3d& x, const Eigen::Vector3d&) {
    return Eigen::Vector3d(k.dot(x - s.centroid) * s.normal);
  };
  return assemble_surface_load(space, load);
}

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_FEM_LOADS_HPP
// ---- end coneflow/fem/loads.hpp ----
// ---- begin coneflow/fem/support_forces.hpp ----
#ifndef CONEFLOW_SINGLE_CONEFLOW_FEM_SUPPORT_FORCES_HPP
#define CONEFLOW_SINGLE_CONEFLOW_FEM_SUPPORT_FORCES_HPP
/// @file
/// The force the supports (Dirichlet conditions, held no-slip nodes) and the walls exert on the
/// body over a solved step, at every dof, from the step's solution.

#include <vector>


namespace coneflow {

/// theta1 (B'sigma + A'r - f~) at every dof (size num_dofs) [N]: internal minus external forces
/// of the solved step, in the theta-method's balance. At a prescribed dof this is the support's
/// reaction on the body, at a contact candidate's free dofs its wall's force theta1 p n, at
/// every other dof the equilibrium residual (zero to the solver's tolerance). As for the contact
/// forces (contact_forces), it is the step's mean force (impulse over dt) for every theta1:
/// summed over a body, rho M (v_{n+1} - v_n) / dt = f_ext + these forces.
///
/// The arguments are those the step problem was built with (geometry `space`, the start state,
/// the external forces on that geometry, the settings) and its solution's x with the layout.
template <class Order>
Vector support_forces(const FeSpace<Order>& space, double density, const StepState<Order>& state,
                      const Vector& external_forces, const StepSettings& settings,
                      const StepLayout& layout, const Vector& x) {
  constexpr int SD = Order::stress_dofs, UD = Order::displacement_dofs;
  const Index ne = space.num_elements(), nd = space.num_dofs();
  if (external_forces.size() != nd)
    throw Error(detail::concat("support_forces: external_forces has ", external_forces.size(),
                               " entries, the space ", nd, " dofs"));
  if (x.size() < ne * layout.block_variables)
    throw Error(detail::concat("support_forces: the solution has ", x.size(),
                               " variables, the elements need ", ne * layout.block_variables));
  if (static_cast<Index>(state.stress.size()) != ne)
    throw Error(detail::concat("support_forces: StepState.stress has ", state.stress.size(),
                               " elements: the space has ", ne));
  const bool inertia = settings.inertia;
  if (inertia && state.velocity.size() != nd)
    throw Error(detail::concat("support_forces: StepState.velocity has ", state.velocity.size(),
                               " entries: it needs ", nd));
  const double theta1 = inertia ? settings.theta1 : 1.0;
  const double theta2 = inertia ? settings.theta2 : 1.0;
  const double rho_tilde = inertia ? density / (theta1 * theta2) : 0;
  // residual = B'sigma + A'r - f~, f~ = f_ext / theta1 + rho~ M v_n / dt - (1 - theta1) /
  // theta1 B'sigma_n, as build_step_problem assembles it.
  Vector residual = -external_forces / theta1;
  const Eigen::Matrix<double, 6, 6> no_compliance = Eigen::Matrix<double, 6, 6>::Zero();
  for (Index e = 0; e < ne; ++e) {
    const ElementMatrices<Order> em = space.with_geometry(e, [&](const auto& g) {
      return element_matrices_on<Order>(g, no_compliance, false, inertia);
    });
    const auto& nodes = space.elements[static_cast<std::size_t>(e)];
    const Index v0 = e * layout.block_variables;
    Eigen::Matrix<double, SD, 1> sigma = x.segment<SD>(v0);
    if (theta1 != 1) sigma += (1 - theta1) / theta1 * state.stress[static_cast<std::size_t>(e)];
    Eigen::Matrix<double, UD, 1> fe = em.coupling.transpose() * sigma;
    if (inertia) {
      const auto Me = expand_to_vector<Order::displacement_nodes>(em.mass);
      Eigen::Matrix<double, UD, 1> ve;
      for (int a = 0; a < UD; ++a) ve[a] = state.velocity[3 * nodes[a / 3] + a % 3];
      fe += Me * (x.segment<UD>(v0 + SD) - (rho_tilde / settings.dt) * ve);
    }
    for (int a = 0; a < UD; ++a) residual[3 * nodes[a / 3] + a % 3] += fe[a];
  }
  return theta1 * residual;
}

/// The force each held node's wall takes from the body over the solved step [N]: minus the
/// support force (support_forces) at its three dofs.
inline std::vector<Eigen::Vector3d> held_node_forces(const std::vector<HeldNode>& held,
                                                     const Vector& support) {
  std::vector<Eigen::Vector3d> out;
  out.reserve(held.size());
  for (const HeldNode& h : held) {
    if (3 * h.node + 2 >= support.size())
      detail::throw_invalid("held_node_forces: HeldNode.node", h.node,
                            detail::concat("0..", support.size() / 3 - 1));
    out.push_back(-support.segment<3>(3 * h.node));
  }
  return out;
}

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_FEM_SUPPORT_FORCES_HPP
// ---- end coneflow/fem/support_forces.hpp ----

namespace coneflow {

namespace detail {

inline Eigen::Matrix3d voigt_to_tensor(const Eigen::Matrix<double, 6, 1>& s) {
  Eigen::Matrix3d t;
  t << s[0], s[3], s[4], s[3], s[1], s[5], s[4], s[5], s[2];
  return t;
}
inline Eigen::Matrix<double, 6, 1> tensor_to_voigt(const Eigen::Matrix3d& t) {
  Eigen::Matrix<double, 6, 1> s;
  s << t(0, 0), t(1, 1), t(2, 2), 0.5 * (t(0, 1) + t(1, 0)), 0.5 * (t(0, 2) + t(2, 0)),
      0.5 * (t(1, 2) + t(2, 1));
  return s;
}

/// The rotation of angle `fraction` * 2 atan(|w|/2) about w, w the axial vector of the skew
/// matrix W. fraction = 1 is the Cayley transform (I - W/2)^{-1} (I + W/2) (Hughes-Winget);
/// fraction = 1/2 its exact square root (the rotation to the step's midpoint).
inline Eigen::Matrix3d cayley_rotation(const Eigen::Matrix3d& W, double fraction) {
  const Eigen::Vector3d w(W(2, 1), W(0, 2), W(1, 0));
  const double n = w.norm();
  if (!(n > 0)) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(fraction * 2 * std::atan(0.5 * n), w / n).toRotationMatrix();
}

}  // namespace detail

/// The outcome of one step: the solver report, the displacement increment (num_dofs) [m] and
/// whether the state was advanced (only when the step problem was solved).
struct StepReport {
  Info info;                      ///< the interior-point method's report of the accepted solve
  Vector displacement_increment;  ///< du of the step, per dof [m]
  bool advanced = false;          ///< whether the state moved on (the solve succeeded)
  /// Solves (passes) of this step in which the interior-point method left the condensed
  /// Newton-system path for the generic one (Info::kkt_fallbacks; KktMethod::Automatic).
  int kkt_fallbacks = 0;
  /// Midpoint steps: corrector passes solved, and the last pass's largest change of du over
  /// du's largest entry (StepSettings::corrector_tolerance) [-]; 0 for a Start step.
  int corrector_passes = 0;
  double corrector_change = 0;  ///< see corrector_passes
  /// Per contact candidate (IncrementalSolver::set_contacts, in its order): the force its wall
  /// took from the body over the step, -theta1 p n (the step's mean force: fem/contact.hpp) [N].
  std::vector<Eigen::Vector3d> contact_forces;
  /// Per held no-slip node: the force its wall took from the body, minus the support reaction
  /// at its three dofs (support_forces) [N].
  std::vector<Eigen::Vector3d> held_forces;
  /// Per wall index 0..(largest index of a candidate or held node): the sum of both [N].
  std::vector<Eigen::Vector3d> wall_forces;
  /// Held nodes whose wall pulled them, released within this step (the step was solved again
  /// with them as NoSlip candidates): IncrementalSolver::set_release_pulling.
  std::vector<Index> released_nodes;
  /// Solves of the accepted step's contact set for Coulomb friction's slip estimate (1 when no
  /// Coulomb candidate slips; IncrementalSolver::set_friction_iteration), and the last pass's
  /// largest change of a candidate's slip estimate [m].
  int friction_passes = 1;
  double friction_change = 0;  ///< the last pass's largest change of a slip estimate [m]
  /// A solved step whose displacement increment would invert, flatten or fold an element is not
  /// taken (advanced is false): the element, or -1, and why. A smaller step usually avoids it.
  Index invalid_element = -1;
  std::string invalid_reason;  ///< see invalid_element
};

/// A solid body discretised with element order `Order`, material `Yield` (a YieldCone) and
/// linear-algebra backend `Backend`, advanced by load or time steps. Each step builds the step
/// problem on the current geometry, solves it with the interior-point method (condensed path,
/// which itself switches to the generic path when the condensed solves fail:
/// StepReport::kkt_fallbacks), then updates velocity (15), stress and geometry.
///
/// Large rotations: the paper's updated-geometry small-strain scheme carries the stress
/// unrotated and loses accuracy when the body turns. With `objective_stress_update` (default),
/// every stress node's stress is rotated by the Hughes-Winget incremental rotation
/// R = (I - W/2)^{-1}(I + W/2) of the step, W the skew part of grad(du) at the node.
/// StepSettings.geometry = Start: grad on x_n, sigma_{n+1} rotated by R (rotating the whole
/// sigma_{n+1} keeps its invariants, so a stress on the yield surface stays admissible).
/// Midpoint: grad on the midpoint x_n + du/2; sigma_n is rotated by R^{1/2} into the midpoint
/// frame before the step (the strain increment is measured there) and sigma_{n+1} by R^{1/2}
/// after it, so a rigid rotation turns the stress exactly and strains nothing.
template <class Order, class Yield, class Backend = backend::Default>
class IncrementalSolver {
 public:
  /// A body on `space` made of `material`, with density [kg/m^3] (0: static steps only), at
  /// rest, stress-free and unconstrained.
  IncrementalSolver(FeSpace<Order> space, Yield material, double density = 0)
      : space_(std::move(space)), material_(std::move(material)), density_(density),
        dirichlet_(space_.num_dofs()),
        state_(StepState<Order>::zero(space_.num_elements(), space_.num_dofs())),
        displacement_(Vector::Zero(space_.num_dofs())),
        body_force_(Eigen::Vector3d::Zero()) {}

  /// The mesh and its numbering (current geometry).
  /// @{
  FeSpace<Order>& space() { return space_; }
  const FeSpace<Order>& space() const { return space_; }
  /// @}
  /// Stress and velocity now; writable to set an initial state.
  /// @{
  StepState<Order>& state() { return state_; }
  const StepState<Order>& state() const { return state_; }
  /// @}
  DirichletConditions& dirichlet() { return dirichlet_; }  ///< prescribed increments, to edit
  const Yield& material() const { return material_; }      ///< the yield cone as given
  /// Total displacement since construction (num_dofs) [m].
  const Vector& displacement() const { return displacement_; }

  /// Constant body force [N/m^3] (e.g. rho g), integrated on the current geometry each step.
  void set_body_force(const Eigen::Vector3d& b) { body_force_ = b; }
  /// Adds a traction; dead loads are integrated now, on the current geometry, once.
  void add_surface_load(const SurfaceLoad& load) {
    if (load.follower) {
      followers_.push_back(load);
    } else {
      const Vector f = assemble_surface_load(space_, load);
      dead_ = dead_.size() ? Vector(dead_ + f) : f;
    }
  }
  /// Adds a follower couple (fem/loads.hpp): its traction is rebuilt on every configuration the
  /// loads are integrated on (x_n, or a Midpoint step's x_n + du/2), scaled by the load factor.
  void add_follower_couple(const FollowerCouple& couple) {
    assemble_follower_couple(space_, couple);  // validates tag and moment now, not mid-run
    couples_.push_back(couple);
  }
  /// Sets the rigid-wall contacts of the coming steps (fem/contact.hpp): unilateral candidates
  /// (one contact pressure each in the step problem) and nodes held by no-slip walls (their three
  /// components prescribed to zero on top of dirichlet(), which is not changed). Both lists stay
  /// until set again; after each advanced step every candidate's gap is advanced by n.du of its
  /// node, exact for a plane at rest, so on a fixed mesh the list need not be rebuilt (a PFEM
  /// loop rebuilds it from the walls every step anyway). Throws Error for an invalid entry.
  void set_contacts(std::vector<NodeContact> contacts, std::vector<HeldNode> held = {}) {
    validate_contacts(contacts, space_.num_nodes());
    validate_held_nodes(held, space_.num_nodes());
    contacts_ = std::move(contacts);
    held_ = std::move(held);
  }
  /// Lift-off of held nodes (default on): when a solved step's support reaction at a held node
  /// pulls it towards the wall (its force on the wall has a normal component above `tolerance`
  /// times the largest held force), the node is released, i.e. moved to the candidates as a
  /// NoSlip one (unilateral and frictionless within the step), and the step is solved again,
  /// until no held node is pulled: a no-slip wall never holds a node by adhesion. Each release
  /// costs a solve. Off: held nodes stay held whatever their reaction (a glued base).
  void set_release_pulling(bool on, double tolerance = 1e-6) {
    if (!(tolerance >= 0 && tolerance < 1))
      detail::throw_invalid("release tolerance", tolerance, "in [0, 1) (of the largest held force)");
    release_pulling_ = on;
    release_tolerance_ = tolerance;
  }
  const std::vector<NodeContact>& contacts() const { return contacts_; }  ///< the candidates set
  const std::vector<HeldNode>& held_nodes() const { return held_; }       ///< the held nodes set

  /// The Dirichlet conditions of the coming step: dirichlet() plus the held nodes.
  DirichletConditions step_conditions() const {
    if (held_.empty()) return dirichlet_;
    DirichletConditions bc = dirichlet_;
    hold_nodes(bc, held_);
    return bc;
  }

  /// Toggles the objective (Hughes-Winget) stress rotation.
  void set_objective_stress_update(bool on) { objective_ = on; }

  /// External nodal forces of the coming step on the current geometry [N]: body force +
  /// load_factor * surface loads.
  Vector external_forces(double load_factor) const { return forces_on(space_, load_factor); }

  /// Builds the coming step's conic problem on the current geometry (for export or an external
  /// solver; a Midpoint step's predictor).
  StepProblem build(const StepSettings& step, double load_factor) const {
    const DirichletConditions bc = step_conditions();
    StepProblem sp = build_step_problem(space_, material_, density_, state_, bc,
                                        external_forces(load_factor), step);
    append_contact_blocks(sp, bc, contacts_, step.inertia ? step.theta1 : 1.0);
    return sp;
  }

  /// Coulomb friction's fixed point (fem/contact.hpp): a solved step is solved again with each
  /// Coulomb candidate's slip estimate set to the slip just solved until no estimate changes by
  /// more than `tolerance` times the largest of (slip, |du| entry) of the step plus `floor`
  /// times the body's extent (its bounding-box diagonal: at rest du is the solver's noise), at
  /// most `max_passes` solves (then the step is accepted with the last pass; the end gaps are
  /// then off by at most mu times the last change: StepReport::friction_change). Defaults
  /// 1e-7, 30, 1e-10: a sliding step then takes 5-13 solves on tests/fem/contact_friction.test.cpp's
  /// incline (mu = 0.1-0.3; roughly a factor 10 a pass, inferred from those counts).
  void set_friction_iteration(double tolerance, int max_passes = 30, double floor = 1e-10) {
    if (!(tolerance >= 0 && tolerance < 1))
      detail::throw_invalid("friction iteration tolerance", tolerance, "in [0, 1)");
    if (!(floor >= 0 && floor < 1))
      detail::throw_invalid("friction iteration floor", floor, "in [0, 1) (of the body's extent)");
    if (max_passes < 1 || max_passes > 1000)
      detail::throw_invalid("friction iteration max_passes", max_passes, "1..1000");
    friction_floor_ = floor;
    friction_tolerance_ = tolerance;
    friction_max_passes_ = max_passes;
  }

  /// Advances one step at `load_factor` on the surface loads. The state is changed only if the
  /// step problem is solved (Solved or AlmostSolved; every pass of a Midpoint step) and its
  /// displacement leaves every element valid (StepReport::invalid_element); otherwise the report
  /// tells why. The report's info is the last pass's, its iterations and times the
  /// sums over the passes. With contacts (set_contacts) the report has the walls' forces; a
  /// held node its wall pulls is released and the step solved again (set_release_pulling).
  StepReport step(const StepSettings& step, double load_factor = 1,
                  const Settings& ipm = Settings{}) {
    StepReport report;
    const bool midpoint = step.geometry == StepGeometry::Midpoint;
    StepProblem sp;
    Solution sol;
    FeSpace<Order> mid;
    StepState<Order> start;
    // Lift-off changes the lists within the step; a step that fails leaves them as they were.
    const std::vector<NodeContact> contacts_before = contacts_;
    const std::vector<HeldNode> held_before = held_;
    for (;;) {
      if (!solve_passes(step, load_factor, ipm, report, sp, sol, mid, start)) {
        contacts_ = contacts_before;
        held_ = held_before;
        return report;
      }
      if (update_slips(report)) continue;
      // Wall forces, from the pass that was accepted (its geometry and start state).
      report.contact_forces = contact_forces(sp.layout.contact, sol.x);
      report.held_forces.clear();
      if (held_.empty()) break;
      const FeSpace<Order>& geometry = midpoint ? mid : space_;
      report.held_forces = held_node_forces(
          held_, support_forces(geometry, density_, midpoint ? start : state_,
                                forces_on(geometry, load_factor), step, sp.layout, sol.x));
      if (!release_pulling_ || !release_pulling(report)) break;
    }
    const Vector& du = report.displacement_increment;
    // A configuration with an inverted element cannot be gone on from (its Jacobian changes sign,
    // every later integral is wrong): such a step is refused like an unsolved one.
    {
      InvalidElement bad = first_invalid_element(space_, du);
      if (bad.element >= 0) {
        contacts_ = contacts_before;
        held_ = held_before;
        report.invalid_element = bad.element;
        report.invalid_reason = std::move(bad.message);
        return report;
      }
    }
    constexpr int SD = Order::stress_dofs;
    {
      std::vector<Eigen::Vector3d> forces = report.contact_forces;
      forces.insert(forces.end(), report.held_forces.begin(), report.held_forces.end());
      std::vector<Index> walls;
      for (const NodeContact& c : contacts_) walls.push_back(c.wall);
      for (const HeldNode& h : held_) walls.push_back(h.wall);
      report.wall_forces = sum_per_wall(forces, walls);
    }
    for (NodeContact& c : contacts_)
      c.gap += c.normal.dot(du.segment<3>(3 * c.node) - c.wall_displacement);
    accumulate_plastic_strain(midpoint ? mid : space_, midpoint ? start : state_, sp, sol);
    for (Index e = 0; e < space_.num_elements(); ++e)
      state_.stress[static_cast<std::size_t>(e)] = sol.x.segment<SD>(e * sp.layout.block_variables);
    if (step.inertia)
      state_.velocity = (du / step.dt - (1 - step.theta2) * state_.velocity) / step.theta2;
    if (objective_) {
      if (midpoint) {
        rotate_stresses(node_rotations(mid, du, 0.5), state_.stress);
      } else {
        rotate_stresses(node_rotations(space_, du, 1.0), state_.stress);
      }
    }
    space_.displace(du);
    displacement_ += du;
    last_solution_ = std::move(sol);
    last_layout_ = sp.layout;
    report.advanced = true;
    return report;
  }

  /// Restores the accumulated history of a checkpointed run (sizes as returned by
  /// displacement(), plastic_strain(), equivalent_plastic_strain(); empty plastic vectors mean
  /// none accumulated yet). Geometry (space().nodes) and state() are restored directly.
  void restore_history(
      Vector displacement,
      std::vector<Eigen::Matrix<double, Order::stress_dofs, 1>> plastic_strain,
      std::vector<Eigen::Matrix<double, Order::stress_nodes, 1>> equivalent_plastic_strain) {
    const auto ne = static_cast<std::size_t>(space_.num_elements());
    if (displacement.size() != space_.num_dofs() || !displacement.allFinite())
      detail::throw_invalid("restore_history: displacement size", displacement.size(),
                            detail::concat(space_.num_dofs(), " finite values"));
    if (plastic_strain.size() != equivalent_plastic_strain.size() ||
        (!plastic_strain.empty() && plastic_strain.size() != ne))
      detail::throw_invalid("restore_history: plastic strain elements", plastic_strain.size(),
                            detail::concat("0 or ", ne, " (equal for both plastic fields)"));
    displacement_ = std::move(displacement);
    plastic_strain_ = std::move(plastic_strain);
    equivalent_plastic_strain_ = std::move(equivalent_plastic_strain);
  }

  /// Nodal forces [N] of body force + load_factor * surface loads on configuration `geometry`
  /// (dead loads keep the forces integrated when they were added).
  Vector forces_on(const FeSpace<Order>& geometry, double load_factor) const {
    Vector f = body_force_.isZero() ? Vector(Vector::Zero(geometry.num_dofs()))
                                    : assemble_body_force(geometry, body_force_);
    if (dead_.size()) f += load_factor * dead_;
    for (const SurfaceLoad& l : followers_) f += load_factor * assemble_surface_load(geometry, l);
    for (const FollowerCouple& c : couples_) f += load_factor * assemble_follower_couple(geometry, c);
    return f;
  }

  /// The last solved step's solution and layout (duals of the cone rows are plastic multipliers).
  /// @{
  const Solution& last_solution() const { return last_solution_; }
  const StepLayout& last_layout() const { return last_layout_; }
  /// @}

  /// Accumulated plastic strain per element (stress_dofs: node-major Voigt, engineering shear)
  /// [-], from the yield cones' duals: the step's stationarity in sigma reads
  /// C (sigma - sigma_n) = B du + H' z, so the plastic part of the node's strain increment is
  /// -H' z divided by the node's weight (volume / stress nodes). For Bingham it includes the
  /// viscous strain.
  const std::vector<Eigen::Matrix<double, Order::stress_dofs, 1>>& plastic_strain() const {
    return plastic_strain_;
  }
  /// Accumulated equivalent plastic strain per element and stress node (sum over steps of
  /// sqrt(2/3 de:de) with de the tensor plastic strain increment) [-].
  const std::vector<Eigen::Matrix<double, Order::stress_nodes, 1>>& equivalent_plastic_strain()
      const {
    return equivalent_plastic_strain_;
  }

 private:
  /// The solves of one step on the current contacts (a Start step's one pass, a Midpoint step's
  /// predictor and correctors); false if a pass was not solved. `mid` and `start` are the
  /// accepted pass's geometry and start state (Midpoint only).
  bool solve_passes(const StepSettings& step, double load_factor, const Settings& ipm,
                    StepReport& report, StepProblem& sp, Solution& sol, FeSpace<Order>& mid,
                    StepState<Order>& start) {
    const bool midpoint = step.geometry == StepGeometry::Midpoint;
    const DirichletConditions bc = step_conditions();
    report.corrector_passes = 0;
    report.corrector_change = 0;
    const double theta1 = step.inertia ? step.theta1 : 1.0;
    sp = build_step_problem(space_, material_, density_, state_, bc,
                            external_forces(load_factor), step);
    append_contact_blocks(sp, bc, contacts_, theta1);
    if (!solve_pass(sp, bc, ipm, report, sol)) return false;
    // Midpoint correctors: the step rebuilt on x_n + du/2 (B, volumes, loads) with sigma_n
    // turned into the midpoint frame, du from the previous pass.
    if (midpoint) {
      step.validate();
      // The passes solve the fixed point du = Phi(du) (Phi: the step built on x_n + du/2 with
      // sigma_n turned by du's half rotation). With corrector_acceleration = m > 0 the next
      // guess is Anderson's mixture of the last m + 1 passes: the combination of their outputs
      // whose residuals Phi(x) - x combine to the least-squares smallest one. The accepted du
      // is always a pass's own output, so state and solution stay one solve's.
      Vector guess = report.displacement_increment;
      Vector residual_previous, output_previous;
      std::vector<Vector> residual_changes, output_changes;
      for (int pass = 0; pass < step.corrector_passes; ++pass) {
        mid = space_;
        mid.displace(0.5 * guess);
        start = state_;
        if (objective_) rotate_stresses(node_rotations(mid, guess, 0.5), start.stress);
        sp = build_step_problem(mid, material_, density_, start, bc,
                                forces_on(mid, load_factor), step);
        append_contact_blocks(sp, bc, contacts_, theta1);
        if (!solve_pass(sp, bc, ipm, report, sol)) return false;
        ++report.corrector_passes;
        const Vector& output = report.displacement_increment;
        const Vector residual = output - guess;
        const double scale = output.cwiseAbs().maxCoeff();
        report.corrector_change = scale > 0 ? residual.cwiseAbs().maxCoeff() / scale : 0;
        if (report.corrector_change <= step.corrector_tolerance) break;
        guess = output;
        if (step.corrector_acceleration > 0) {
          if (pass > 0) {
            residual_changes.push_back(residual - residual_previous);
            output_changes.push_back(output - output_previous);
            if (static_cast<int>(residual_changes.size()) > step.corrector_acceleration) {
              residual_changes.erase(residual_changes.begin());
              output_changes.erase(output_changes.begin());
            }
            const Index m = static_cast<Index>(residual_changes.size());
            Matrix dr(residual.size(), m);
            for (Index j = 0; j < m; ++j) dr.col(j) = residual_changes[static_cast<std::size_t>(j)];
            const Vector gamma = dr.colPivHouseholderQr().solve(residual);
            if (gamma.allFinite())
              for (Index j = 0; j < m; ++j)
                guess -= gamma[j] * output_changes[static_cast<std::size_t>(j)];
          }
          residual_previous = residual;
          output_previous = output;
        }
      }
    }
    return true;
  }

  /// Coulomb friction's fixed point: sets every Coulomb candidate's slip estimate to the slip
  /// of the step just solved (report's du, relative to the wall, tangential part) and returns
  /// whether any changed by more than the tolerance and a pass is left (solve again).
  bool update_slips(StepReport& report) {
    const Vector& du = report.displacement_increment;
    double change = 0, scale = du.size() ? du.cwiseAbs().maxCoeff() : 0.0;
    bool any = false;
    for (NodeContact& c : contacts_) {
      if (c.kind != ContactKind::Coulomb) continue;
      any = true;
      const Eigen::Vector3d rel = du.segment<3>(3 * c.node) - c.wall_displacement;
      const double slip = (rel - c.normal.dot(rel) * c.normal).norm();
      change = std::max(change, std::abs(slip - c.slip));
      scale = std::max(scale, slip);
      c.slip = slip;
    }
    report.friction_change = change;
    // The floor, friction_floor_ of the body's extent: at rest du is the solver's noise, which
    // no relative test can settle.
    const double extent = space_.num_nodes() > 0 ? (space_.nodes.colwise().maxCoeff() -
                                                    space_.nodes.colwise().minCoeff()).norm()
                                                 : 0.0;
    if (!any || change <= friction_tolerance_ * scale + friction_floor_ * extent ||
        report.friction_passes >= friction_max_passes_)
      return false;
    ++report.friction_passes;
    return true;
  }

  /// Moves the held nodes whose wall pulled them in the step just solved (force on the wall
  /// along +n above release_tolerance_ times the largest held force) to the candidates, as
  /// NoSlip ones with their gap; returns whether any moved (the step is then solved again).
  bool release_pulling(StepReport& report) {
    double scale = 0;
    for (const Eigen::Vector3d& f : report.held_forces) scale = std::max(scale, f.norm());
    std::vector<HeldNode> kept;
    bool any = false;
    for (std::size_t i = 0; i < held_.size(); ++i) {
      const HeldNode& h = held_[i];
      if (report.held_forces[i].dot(h.normal) > release_tolerance_ * scale) {
        NodeContact c{h.node, h.normal, h.gap, ContactKind::NoSlip, h.wall};
        c.wall_displacement = h.displacement;
        contacts_.push_back(c);
        report.released_nodes.push_back(h.node);
        any = true;
      } else {
        kept.push_back(h);
      }
    }
    held_ = std::move(kept);
    return any;
  }

  /// Solves one pass; on success stores its du in the report and adds its iterations/times.
  bool solve_pass(const StepProblem& sp, const DirichletConditions& bc, const Settings& ipm,
                  StepReport& report, Solution& sol) {
    {
      InteriorPointSolver<Backend> solver(sp.problem, ipm);
      sol = solver.solve();
    }
    report.kkt_fallbacks += sol.info.kkt_fallbacks;
    const int iterations = report.info.iterations + sol.info.iterations;
    const double solve_time = report.info.solve_time_s + sol.info.solve_time_s;
    report.info = sol.info;
    report.info.iterations = iterations;
    report.info.solve_time_s = solve_time;
    if (sol.info.status != Status::Solved && sol.info.status != Status::AlmostSolved)
      return false;
    report.displacement_increment = step_displacement(sp.layout, bc, sol.z);
    return true;
  }

  /// Adds the plastic strain of the solved step (problem sp built on `geometry` from `start`).
  void accumulate_plastic_strain(const FeSpace<Order>& geometry, const StepState<Order>& start,
                                 const StepProblem& sp, const Solution& sol) {
    constexpr int SN = Order::stress_nodes, NR = Yield::rows, NX = Yield::extra;
    const Index ne = space_.num_elements();
    if (plastic_strain_.size() != static_cast<std::size_t>(ne)) {
      plastic_strain_.assign(static_cast<std::size_t>(ne),
                             Eigen::Matrix<double, Order::stress_dofs, 1>::Zero());
      equivalent_plastic_strain_.assign(static_cast<std::size_t>(ne),
                                        Eigen::Matrix<double, SN, 1>::Zero());
    }
    if constexpr (NR > 0) {
      Eigen::Matrix<double, NR, 6> Hs;
      Eigen::Matrix<double, NR, NX> Hx;
      Eigen::Matrix<double, NR, 1> d;
      NodeContext ctx;
      for (Index e = 0; e < ne; ++e) {
        ctx.weight = geometry.element_volume(e) / SN;
        for (int v = 0; v < SN; ++v) {
          ctx.sigma_previous = start.stress[static_cast<std::size_t>(e)].template segment<6>(6 * v);
          material_.node_map(ctx, Hs, Hx, d);
          const Index row0 = sp.layout.equilibrium_rows + (e * SN + v) * NR;
          const Eigen::Matrix<double, 6, 1> de =
              -(Hs.transpose() * sol.z.template segment<NR>(row0)) / ctx.weight;
          plastic_strain_[static_cast<std::size_t>(e)].template segment<6>(6 * v) += de;
          const double dd = de.template head<3>().squaredNorm() +
                            0.5 * de.template tail<3>().squaredNorm();
          equivalent_plastic_strain_[static_cast<std::size_t>(e)][v] += std::sqrt(2.0 / 3.0 * dd);
        }
      }
    }
  }

  /// One rotation per stress node, per element.
  using NodeRotations = std::vector<std::array<Eigen::Matrix3d, Order::stress_nodes>>;

  /// The Hughes-Winget rotation of du to the power `fraction` (1: the whole step, 1/2: to or
  /// from the midpoint) at every stress node, W the skew part of du's gradient on configuration
  /// `geometry`.
  NodeRotations node_rotations(const FeSpace<Order>& geometry, const Vector& du,
                               double fraction) const {
    constexpr int N = Order::displacement_nodes, SN = Order::stress_nodes;
    NodeRotations rotations(static_cast<std::size_t>(geometry.num_elements()));
    for (Index e = 0; e < geometry.num_elements(); ++e) {
      const auto& nodes = geometry.elements[static_cast<std::size_t>(e)];
      Eigen::Matrix<double, N, 3> U;
      for (int a = 0; a < N; ++a) U.row(a) = du.segment<3>(3 * nodes[a]).transpose();
      auto& r = rotations[static_cast<std::size_t>(e)];
      geometry.with_geometry(e, [&](const auto& g) {
        for (int v = 0; v < SN; ++v) {
          // grad(du)_{ij} = d du_i / d x_j at the stress node
          const Eigen::Matrix3d grad =
              U.transpose() * displacement_gradients<Order>(g, Order::StressShape::node(v));
          r[static_cast<std::size_t>(v)] =
              detail::cayley_rotation(0.5 * (grad - grad.transpose()), fraction);
        }
      });
    }
    return rotations;
  }

  /// sigma -> R sigma R' at every stress node.
  template <class Stresses>
  static void rotate_stresses(const NodeRotations& rotations, Stresses& stress) {
    for (std::size_t e = 0; e < rotations.size(); ++e) {
      auto& s = stress[e];
      for (int v = 0; v < Order::stress_nodes; ++v) {
        const Eigen::Matrix3d& R = rotations[e][static_cast<std::size_t>(v)];
        const Eigen::Matrix3d t = detail::voigt_to_tensor(s.template segment<6>(6 * v));
        s.template segment<6>(6 * v) = detail::tensor_to_voigt(R * t * R.transpose());
      }
    }
  }

  FeSpace<Order> space_;
  Yield material_;
  double density_;
  DirichletConditions dirichlet_;
  StepState<Order> state_;
  Vector displacement_;
  Eigen::Vector3d body_force_;
  Vector dead_;
  std::vector<SurfaceLoad> followers_;
  std::vector<FollowerCouple> couples_;
  bool objective_ = true;
  Solution last_solution_;
  StepLayout last_layout_;
  std::vector<NodeContact> contacts_;
  std::vector<HeldNode> held_;
  bool release_pulling_ = true;
  double friction_tolerance_ = 1e-7;
  double friction_floor_ = 1e-10;
  int friction_max_passes_ = 30;
  double release_tolerance_ = 1e-6;
  std::vector<Eigen::Matrix<double, Order::stress_dofs, 1>> plastic_strain_;
  std::vector<Eigen::Matrix<double, Order::stress_nodes, 1>> equivalent_plastic_strain_;
};

}  // namespace coneflow
#endif  // CONEFLOW_SINGLE_CONEFLOW_FEM_INCREMENTAL_SOLVER_HPP
// ---- end coneflow/fem/incremental_solver.hpp ----
// END generated include list
#endif  // CONEFLOW_SINGLE_CONEFLOW_FEM_HPP
// ---- end coneflow/fem.hpp ----
