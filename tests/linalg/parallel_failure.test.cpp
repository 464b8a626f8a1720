// An exception thrown inside an OpenMP loop reaches the caller through core/parallel_failure.hpp
// instead of ending the program: the lowest failing index's exception, with its own type and
// message, on every thread count; a loop whose bodies all succeed rethrows nothing and keeps every
// body's result.
#include <doctest/doctest.h>

#include <new>
#include <string>
#include <vector>

#include "coneflow/core/error.hpp"
#include "coneflow/core/parallel_failure.hpp"
#include "support/thread_counts.hpp"

using coneflow::Error;
using coneflow::Index;

namespace {

// Runs n guarded bodies on the threads; body i throws an Error naming i when i is in `bad`.
void run_failing_loop(Index n, const std::vector<Index>& bad, std::vector<double>& out) {
  coneflow::detail::ParallelFailure failure;
  out.assign(static_cast<std::size_t>(n), 0.0);
#pragma omp parallel for schedule(dynamic, 7)
  for (Index i = 0; i < n; ++i)
    failure.guard(i, [&] {
      for (Index b : bad)
        if (i == b) throw Error(coneflow::detail::concat("element ", i, " is bad"));
      out[static_cast<std::size_t>(i)] = 2.0 * static_cast<double>(i);
    });
  failure.rethrow_if_any();
}

}  // namespace

TEST_CASE("ParallelFailure rethrows the lowest failing index's Error on any thread count") {
  coneflow::test::for_each_thread_count({1, 2, 3}, [](int threads) {
    CAPTURE(threads);
    std::vector<double> out;
    // Three failures spread over the iteration space: dynamic scheduling runs them in any order,
    // so a carrier that kept the first thrown (not the lowest index) would vary with the threads.
    CHECK_THROWS_WITH_AS(run_failing_loop(2000, {1731, 517, 900}, out), "element 517 is bad", Error);

    run_failing_loop(2000, {}, out);
    double sum = 0;
    for (double v : out) sum += v;
    CHECK(sum == 2.0 * 1999.0 * 2000.0 / 2.0);  // every body ran and kept its result
  });
}

TEST_CASE("ParallelFailure keeps the exception's own type, and failed() and index() report it") {
  coneflow::detail::ParallelFailure failure;
  CHECK_FALSE(failure.failed());
  CHECK_NOTHROW(failure.rethrow_if_any());
#pragma omp parallel for schedule(static)
  for (Index i = 0; i < 64; ++i)
    failure.guard(i, [&] {
      if (i % 20 == 19) throw std::bad_alloc();
    });
  CHECK(failure.failed());
  CHECK(failure.index() == 19);
  CHECK_THROWS_AS(failure.rethrow_if_any(), std::bad_alloc);
}
