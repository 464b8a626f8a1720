// A downstream program of the solver entry: coneflow headers are found through the package (or
// the subdirectory), a small SPD system is solved by the in-header backend and, when linked with
// coneflow::cholmod, CHOLMOD itself starts. It includes coneflow/solver.hpp only (no CGAL needed;
// tools/check_no_cgal.py proves that part); fem_main.cpp and umbrella_main.cpp include the other
// two entries. The programs stay small: the test is about the CMake wiring and must stay fast.
#include <coneflow/solver.hpp>

#include <cmath>
#include <cstdio>
#include <vector>

#ifdef CONSUMER_WITH_CHOLMOD
#include <cholmod.h>
#endif

int main() {
  using namespace coneflow;
  // [4 1; 1 3] x = [1; 2] has x = [1/11; 7/11]; lower triangle only, as the backend contract says.
  std::vector<Triplet> entries{{0, 0, 4.0}, {1, 0, 1.0}, {1, 1, 3.0}};
  SparseMatrix lower(2, 2);
  lower.setFromTriplets(entries.begin(), entries.end());
  backend::Simplicial solver;
  solver.analyze_pattern(lower);
  if (!solver.factorize(lower)) {
    std::printf("consumer: factorisation failed\n");
    return 1;
  }
  Vector x(2);
  x << 1.0, 2.0;
  solver.solve_in_place(x);
  // Two equations, exact data: the error is a few ulps.
  if (std::abs(x[0] - 1.0 / 11.0) > 1e-14 || std::abs(x[1] - 7.0 / 11.0) > 1e-14) {
    std::printf("consumer: wrong solution %.17g %.17g\n", x[0], x[1]);
    return 1;
  }
  try {
    detail::throw_invalid("consumer.field", 3, "an even number");
  } catch (const Error& e) {
    std::printf("consumer: caught \"%s\"\n", e.what());
  }
#ifdef CONSUMER_WITH_CHOLMOD
  cholmod_common common;
  if (!cholmod_start(&common)) return 1;
  std::printf("consumer: CHOLMOD %d.%d.%d started\n", CHOLMOD_MAIN_VERSION, CHOLMOD_SUB_VERSION,
              CHOLMOD_SUBSUB_VERSION);
  cholmod_finish(&common);
#endif
  std::printf("consumer: ok\n");
  return 0;
}
