#pragma once
// Runs a test body once per OpenMP thread count, for the tests that compare threaded results
// with serial ones.

#include <initializer_list>

#ifdef _OPENMP
#include <omp.h>
#endif

namespace coneflow {
namespace test {

/// Calls f(threads) with OpenMP's thread count set to each of `counts` in turn (f(1) once
/// without OpenMP), and restores the caller's count afterwards, also when f throws (a failed
/// REQUIRE).
template <class F>
void for_each_thread_count(std::initializer_list<int> counts, F&& f) {
#ifdef _OPENMP
  struct Restore {
    int saved = omp_get_max_threads();
    ~Restore() { omp_set_num_threads(saved); }
  } restore;
  for (int threads : counts) {
    omp_set_num_threads(threads);
    f(threads);
  }
#else
  (void)counts;
  f(1);
#endif
}

}  // namespace test
}  // namespace coneflow
