// The interior-point loop's threaded vector arithmetic (linalg/parallel_vector.hpp): every entry
// as the serial Eigen expression computes it, on any thread count, including a destination the
// expression reads (x = x + a dx); the norms and finiteness tests see every entry, a NaN anywhere
// included. Sizes on both sides of kParallelVectorSize and one that 3 threads and 8-entry range
// starts do not divide.
#include <doctest/doctest.h>

#include <cmath>
#include <limits>

#include "coneflow/linalg/parallel_vector.hpp"
#include "support/thread_counts.hpp"

using coneflow::Index;
using coneflow::Vector;
namespace cd = coneflow::detail;

namespace {

Vector pattern(Index n, double phase) {
  Vector v(n);
  for (Index i = 0; i < n; ++i) v[i] = std::sin(0.37 * static_cast<double>(i) + phase) * (1 + i % 7);
  return v;
}

}  // namespace

TEST_CASE("parallel_assign, parallel_inf_norm and parallel_all_finite equal the serial forms") {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  coneflow::test::for_each_thread_count({1, 2, 3}, [&](int threads) {
    CAPTURE(threads);
    for (Index n : {Index(0), Index(5), cd::kParallelVectorSize - 1, cd::kParallelVectorSize,
                    3 * cd::kParallelVectorSize + 13}) {
      CAPTURE(n);
      const Vector a = pattern(n, 0.1), b = pattern(n, 1.3);
      const double alpha = 0.7311;

      Vector out;  // sized by the call
      cd::parallel_assign(out, a - alpha * b + 2 * (a / 3.0));
      const Vector serial = a - alpha * b + 2 * (a / 3.0);
      CHECK(out.size() == n);
      CHECK((out.array() == serial.array()).all());

      Vector x = a;  // the destination read by its own expression, as the loop's updates do
      cd::parallel_assign(x, x + alpha * b);
      const Vector x_serial = a + alpha * b;
      CHECK((x.array() == x_serial.array()).all());

      CHECK(cd::parallel_inf_norm(a) == (n ? a.cwiseAbs().maxCoeff() : 0.0));
      CHECK(cd::parallel_all_finite(a));
      if (n == 0) continue;
      for (Index at : {Index(0), n / 2, n - 1}) {  // first, middle, last entry
        CAPTURE(at);
        Vector v = a;
        v[at] = nan;
        CHECK(std::isnan(cd::parallel_inf_norm(v)));
        CHECK_FALSE(cd::parallel_all_finite(v));
        v[at] = -inf;
        CHECK(cd::parallel_inf_norm(v) == inf);
        CHECK_FALSE(cd::parallel_all_finite(v));
        v[at] = -1e6;  // larger than every other entry, negative
        CHECK(cd::parallel_inf_norm(v) == 1e6);
      }
    }
  });
}
