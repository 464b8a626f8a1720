// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Carries an exception out of an OpenMP loop. An exception that leaves a parallel region ends
/// the program (std::terminate), so a bad element found on a worker thread would kill a run
/// instead of reaching the caller as a coneflow::Error it can handle (halve the step, write a
/// checkpoint). Each guarded loop body catches what it throws; after the loop the exception of
/// the lowest loop index is rethrown, so the caller sees the same error on any thread count.

#include <exception>
#include <limits>

#include "coneflow/core/types.hpp"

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
