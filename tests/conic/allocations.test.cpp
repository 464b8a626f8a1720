// The interior-point loop allocates no heap memory (issue 5: "no allocation inside the IPM
// loop") on the condensed path with the in-header supernodal backend, serial or parallel solves,
// including PSD cones (Mohr-Coulomb's). Counted by replacing glibc's malloc family in this test
// executable: a solve capped at 9 iterations must allocate exactly as often as one capped at 3,
// since both do the same setup. Eigen's matrices and every std container reach malloc; the
// supernodal factor's and the block buffer's mmap'ed pages are allocated in setup. On large
// problems the factorisation's split dense kernels do allocate, below coneflow's code: Eigen's
// blocked products put their packing buffers on the heap above 128 KiB, and OpenMP's taskloops
// allocate task descriptors (about 1000 per iteration on a 58,844-variable block problem whose S
// has 20k rows; docs/concepts/linear_backend.md). This test's problem is below those sizes.

#include <doctest/doctest.h>

#include <atomic>
#include <cstddef>
#include <vector>

#include "coneflow/conic/interior_point.hpp"
#include "coneflow/linalg/supernodal.hpp"
#include "support/random_conic.hpp"

#if defined(__GLIBC__) && !defined(__SANITIZE_ADDRESS__) && !defined(__SANITIZE_THREAD__)
#define CONEFLOW_TEST_COUNT_ALLOCATIONS 1
#else
#define CONEFLOW_TEST_COUNT_ALLOCATIONS 0
#endif

namespace {
std::atomic<bool> counting{false};
std::atomic<long> allocations{0};

inline void count_allocation() {
  if (counting.load(std::memory_order_relaxed)) allocations.fetch_add(1, std::memory_order_relaxed);
}

/// Heap allocations made while `f` runs (on any thread).
template <class F>
long allocations_during(F&& f) {
  allocations.store(0);
  counting.store(true);
  f();
  counting.store(false);
  return allocations.load();
}
}  // namespace

#if CONEFLOW_TEST_COUNT_ALLOCATIONS
// glibc exports its allocator under these names too; a program that defines malloc, free,
// calloc and realloc replaces the allocator for the whole process (glibc manual, "Replacing
// malloc"). operator new calls malloc.
extern "C" {
void* __libc_malloc(std::size_t);
void __libc_free(void*);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);

void* malloc(std::size_t n) {
  count_allocation();
  return __libc_malloc(n);
}
void free(void* p) { __libc_free(p); }
void* calloc(std::size_t count, std::size_t size) {
  count_allocation();
  return __libc_calloc(count, size);
}
void* realloc(void* p, std::size_t n) {
  count_allocation();
  return __libc_realloc(p, n);
}
}
#endif

TEST_CASE("the counter sees Eigen's and the standard library's allocations" *
          doctest::skip(!CONEFLOW_TEST_COUNT_ALLOCATIONS)) {
  // The detector itself: a test that could not fail would be worthless.
  double sum = 0;
  const long n = allocations_during([&] {
    coneflow::Vector v(1000);
    v.setOnes();
    std::vector<int> w(10, 1);
    sum = v.sum() + static_cast<double>(w.size());
  });
  CHECK(sum == 1010);
  CHECK(n == 2);
}

TEST_CASE("the condensed interior-point loop with the supernodal backend allocates nothing" *
          doctest::skip(!CONEFLOW_TEST_COUNT_ALLOCATIONS)) {
  // 40 blocks, each a random mix of nonnegative, second-order and (in about half) PSD(3) cones,
  // dynamic-size blocks (5-12 variables).
  const coneflow::ConicProblem problem = coneflow::test::random_block_problem(12, {});
  bool has_psd = false;
  for (const auto& c : problem.cones) has_psd = has_psd || c.kind == coneflow::ConeKind::PositiveSemidefinite;
  REQUIRE(has_psd);

  for (const auto solve_mode : {coneflow::TriangularSolve::Serial, coneflow::TriangularSolve::Parallel}) {
    CAPTURE(static_cast<int>(solve_mode));
    auto run = [&](int max_iterations, coneflow::Solution& out) {
      coneflow::Settings settings;
      settings.kkt_method = coneflow::KktMethod::Condensed;
      settings.triangular_solve = solve_mode;
      settings.max_iterations = max_iterations;
      return allocations_during(
          [&] { out = coneflow::solve<coneflow::backend::Supernodal>(problem, settings); });
    };
    coneflow::Solution warm, short_run, long_run;
    run(3, warm);  // the OpenMP runtime's first parallel regions allocate once per process
    const long short_count = run(3, short_run);
    const long long_count = run(9, long_run);
    // Both runs stop at their cap, so the long one did 6 more full iterations (factor, solves,
    // refinement, line search) on the same setup.
    REQUIRE(short_run.info.status == coneflow::Status::MaxIterations);
    REQUIRE(long_run.info.status == coneflow::Status::MaxIterations);
    REQUIRE(long_run.info.iterations == 9);
    CHECK(short_count > 100);  // the setup does allocate: the counter is live
    CHECK(long_count == short_count);
  }
}
