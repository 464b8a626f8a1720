// ConeProduct's per-cone operations run over the OpenMP threads from kParallelCones cones of a
// kind on. Each cone owns its rows and scaling, so one thread and several must give the same
// results bit for bit, and a cone whose point is not interior must fail the scaling whichever
// thread meets it.

#include <doctest/doctest.h>

#include <vector>

#include "coneflow/conic/cone_product.hpp"
#include "support/random_conic.hpp"
#ifdef _OPENMP
#include <omp.h>
#endif

namespace {

using coneflow::Index;
using coneflow::Vector;
using coneflow::detail::ConeProduct;

struct Results {
  bool scaled = false;
  Vector lambda, w, wt, winv, winvt, inv_circ, circ, h;
  double step = 0;
};

// Every per-iteration operation of the interior-point method on one product cone.
Results run_all(const std::vector<coneflow::ConeSpec>& specs, const Vector& s, const Vector& z,
                const Vector& d, int threads) {
#ifdef _OPENMP
  const int saved = omp_get_max_threads();
  omp_set_num_threads(threads);
#else
  (void)threads;
#endif
  ConeProduct cones(specs);
  Results r;
  r.scaled = cones.update_scaling(s, z);
  cones.lambda(r.lambda);
  cones.mul_w(d, r.w);
  cones.mul_wt(d, r.wt);
  cones.mul_winv(d, r.winv);
  cones.mul_winvt(d, r.winvt);
  cones.lambda_inv_circ(d, r.inv_circ);
  cones.circ(s, d, r.circ);
  Vector wd;
  r.h = Vector::Constant(cones.rows(), 7.0);  // zero-cone rows must be overwritten with 0
  cones.mul_h(d, wd, r.h);
  r.step = cones.step_length(s, d);
#ifdef _OPENMP
  omp_set_num_threads(saved);
#endif
  return r;
}

}  // namespace

TEST_CASE("cone operations over the threads equal the serial ones bit for bit") {
  // Above the threshold for every kind: 1500 nonnegative cones, 3000 SOCs (dims 3-7), 1100
  // PSD(3) and 1030 PSD(4) cones; interior s and z, a random direction d.
  std::vector<coneflow::ConeSpec> specs;
  coneflow::test::Random rng(7);
  specs.push_back(coneflow::zero_cone(4));
  for (int i = 0; i < 1500; ++i) specs.push_back(coneflow::nonnegative_cone(1 + i % 3));
  for (int i = 0; i < 3000; ++i) specs.push_back(coneflow::second_order_cone(3 + i % 5));
  for (int i = 0; i < 1100; ++i) specs.push_back(coneflow::psd_cone(3));
  for (int i = 0; i < 1030; ++i) specs.push_back(coneflow::psd_cone(4));
  REQUIRE(ConeProduct::kParallelCones <= 1030);
  Index rows = 0;
  for (const auto& c : specs) rows += c.rows();
  Vector s(rows), z(rows), d(rows);
  Index offset = 0;
  for (const auto& c : specs) {
    coneflow::test::detail::interior_point(c, rng, false, s.data() + offset);
    coneflow::test::detail::interior_point(c, rng, false, z.data() + offset);
    offset += c.rows();
  }
  for (Index i = 0; i < rows; ++i) d[i] = rng.normal();

  const Results serial = run_all(specs, s, z, d, 1);
  REQUIRE(serial.scaled);
  {  // H d in one pass (the residuals' mul_h) is W'(W d) to the last bit, 0 on zero-cone rows
    ConeProduct cones(specs);
    REQUIRE(cones.update_scaling(s, z));
    Vector wd, wtwd;
    cones.mul_w(d, wd);
    cones.mul_wt(wd, wtwd);
    CHECK(serial.h == wtwd);
    CHECK(serial.h.head(4).isZero(0.0));
  }
  CHECK(serial.step > 0);
  CHECK(serial.step < 1e300);  // some cone limits the step (d is random, not a recession direction)
  for (int threads : {2, 3}) {
    CAPTURE(threads);
    const Results par = run_all(specs, s, z, d, threads);
    CHECK(par.scaled);
    CHECK(par.step == serial.step);
    CHECK(par.lambda == serial.lambda);
    CHECK(par.w == serial.w);
    CHECK(par.wt == serial.wt);
    CHECK(par.winv == serial.winv);
    CHECK(par.winvt == serial.winvt);
    CHECK(par.inv_circ == serial.inv_circ);
    CHECK(par.circ == serial.circ);
    CHECK(par.h == serial.h);
  }

  // A PSD cone near the end whose s is not positive definite: the scaling fails on one thread
  // and on several (the flag is cleared from whichever thread holds that cone).
  Vector bad = s;
  const Index last_psd = rows - 10;  // the last PSD(4) cone's 10 rows
  for (Index i = 0; i < 10; ++i) bad[last_psd + i] = i == 0 ? -1.0 : 0.0;
  CHECK_FALSE(run_all(specs, bad, z, d, 1).scaled);
  CHECK_FALSE(run_all(specs, bad, z, d, 2).scaled);
}
