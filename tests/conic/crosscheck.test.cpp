// Cross-check of the interior-point solver against an independent solver: CVXOPT (conelp), run
// through tools/cvxopt_cbf.py on the CBF file that write_cbf produces. The tool parses CBF with
// its own code, so the chain also checks the writer.

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <unistd.h>

#include "coneflow/conic/cbf_writer.hpp"
#include "coneflow/conic/interior_point.hpp"
#include "support/random_conic.hpp"
#include "support/run_cvxopt.hpp"

namespace {

namespace fs = std::filesystem;

using coneflow::test::cvxopt_available;
using coneflow::test::CvxoptResult;
using coneflow::test::run_cvxopt;

/// A fresh scratch directory, removed at scope exit.
struct ScratchDir {
  fs::path path;
  explicit ScratchDir(const std::string& name) {
    path = fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()));
    fs::create_directories(path);
  }
  ~ScratchDir() {
    std::error_code ignored;
    fs::remove_all(path, ignored);
  }
  std::string file(const std::string& name) const { return (path / name).string(); }
};

double quantile(std::vector<int> v, double p) {
  std::sort(v.begin(), v.end());
  const double at = p * static_cast<double>(v.size() - 1);
  const std::size_t lo = static_cast<std::size_t>(std::floor(at));
  const std::size_t hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (at - static_cast<double>(lo)) * (v[hi] - v[lo]);
}

}  // namespace

TEST_CASE("tools/cvxopt_cbf.py reproduces hand-made CBF problems with known optima") {
  REQUIRE_MESSAGE(cvxopt_available(),
                  CONEFLOW_PYTHON " cannot import cvxopt/numpy/scipy: install python3-cvxopt, "
                  "python3-numpy, python3-scipy (Debian) -- the cross-check needs them");
  ScratchDir dir("coneflow_cvxopt_tool");
  struct Case {
    const char* name;
    const char* text;
    const char* status;
    double objective;  // NaN: none
  };
  const Case cases[] = {
      // min x1 + x2 + 0.5 s.t. x1 + 2 x2 >= 2, x >= 0: x = (0, 1), 1.5.
      {"lp", "VER\n3\nOBJSENSE\nMIN\nVAR\n2 1\nL+ 2\nCON\n1 1\nL+ 1\nOBJACOORD\n2\n0 1\n1 1\n"
             "OBJBCOORD\n0.5\nACOORD\n2\n0 0 1\n0 1 2\nBCOORD\n1\n0 -2\n",
       "optimal", 1.5},
      // min t s.t. (t, x1, x2) in Q, x1 + x2 = 2: distance of the line to 0, sqrt(2).
      {"soc", "VER\n3\nOBJSENSE\nMIN\nVAR\n3 1\nF 3\nCON\n4 2\nQ 3\nL= 1\nOBJACOORD\n1\n0 1\n"
              "ACOORD\n5\n0 0 1\n1 1 1\n2 2 1\n3 1 1\n3 2 1\nBCOORD\n1\n3 -2\n",
       "optimal", std::sqrt(2.0)},
      // max x3 s.t. (x1, x2, x3) in QR, x1 = 1, x2 = 2: 2*1*2 >= x3^2, so 2.
      {"qr", "VER\n3\nOBJSENSE\nMAX\nVAR\n3 1\nQR 3\nCON\n2 1\nL= 2\nOBJACOORD\n1\n2 1\n"
             "ACOORD\n2\n0 0 1\n1 1 1\nBCOORD\n2\n0 -1\n1 -2\n",
       "optimal", 2.0},
      // min <[2 1; 1 2], X> s.t. trace X = 1, X psd: the smallest eigenvalue, 1.
      {"psdvar", "VER\n3\nOBJSENSE\nMIN\nPSDVAR\n1\n2\nCON\n1 1\nL= 1\nOBJFCOORD\n3\n0 0 0 2\n"
                 "0 1 1 2\n0 1 0 1\nFCOORD\n2\n0 0 0 0 1\n0 0 1 1 1\nBCOORD\n1\n0 -1\n",
       "optimal", 1.0},
      // max x s.t. [1 x; x 1] psd: 1.
      {"psdcon", "VER\n3\nOBJSENSE\nMAX\nVAR\n1 1\nF 1\nPSDCON\n1\n2\nOBJACOORD\n1\n0 1\n"
                 "HCOORD\n1\n0 0 1 0 1\nDCOORD\n2\n0 0 0 1\n0 1 1 1\n",
       "optimal", 1.0},
      // x >= 0 and x + 1 <= 0.
      {"infeasible", "VER\n3\nOBJSENSE\nMIN\nVAR\n1 1\nL+ 1\nCON\n1 1\nL- 1\nOBJACOORD\n1\n0 1\n"
                     "ACOORD\n1\n0 0 1\nBCOORD\n1\n0 1\n",
       "primal_infeasible", std::nan("")},
      // min -x1 s.t. x >= 0, x1 - x2 >= 0: unbounded.
      {"unbounded", "VER\n3\nOBJSENSE\nMIN\nVAR\n2 1\nL+ 2\nCON\n1 1\nL+ 1\nOBJACOORD\n1\n0 -1\n"
                    "ACOORD\n2\n0 0 1\n0 1 -1\n",
       "dual_infeasible", std::nan("")},
  };
  for (const Case& c : cases) {
    CAPTURE(c.name);
    const std::string path = dir.file(std::string(c.name) + ".cbf");
    std::ofstream(path) << c.text;
    const CvxoptResult r = run_cvxopt(path);
    INFO("tool output: ", r.raw);
    REQUIRE(r.ran);
    CHECK(r.status == c.status);
    // CVXOPT stops at a gap <= 1e-9 on these O(1) problems; 1e-7 leaves a margin.
    if (!std::isnan(c.objective)) CHECK(std::abs(r.objective - c.objective) <= 1e-7);
  }
}

TEST_CASE("interior point agrees with CVXOPT on 30 random conic problems") {
  REQUIRE_MESSAGE(cvxopt_available(),
                  CONEFLOW_PYTHON " cannot import cvxopt/numpy/scipy: install python3-cvxopt, "
                  "python3-numpy, python3-scipy (Debian) -- the cross-check needs them");
  ScratchDir dir("coneflow_crosscheck");
  std::vector<int> iterations;
  int agreed = 0;
  double worst = 0;
  const int count = 30;
  for (int k = 0; k < count; ++k) {
    coneflow::test::RandomConicOptions options;
    options.quadratic = k % 3 == 2;  // every third problem has P != 0 (epigraph in the CBF file)
    const std::uint64_t seed = 1000 + static_cast<std::uint64_t>(k);
    const coneflow::ConicProblem problem = coneflow::test::random_conic_problem(seed, options);
    CAPTURE(seed);
    CAPTURE(problem.variables());
    CAPTURE(problem.rows());
    const std::string path = dir.file("random_" + std::to_string(k) + ".cbf");
    coneflow::write_cbf(problem, path);
    const CvxoptResult ext = run_cvxopt(path);
    INFO("tool output: ", ext.raw);
    REQUIRE(ext.ran);

    coneflow::Settings settings;
    settings.kkt_method = coneflow::KktMethod::Generic;
    const coneflow::Solution sol = coneflow::solve(problem, settings);
    INFO("coneflow: ", sol.info.brief_report());
    iterations.push_back(sol.info.iterations);

    // Both problems have strictly feasible primal and dual points by construction, so both
    // solvers must report an optimum.
    CHECK(ext.status == "optimal");
    CHECK(sol.info.status == coneflow::Status::Solved);
    // Both stop at a relative gap <= ~1e-8 (coneflow: tol_gap_rel = 1e-8, CVXOPT: 1e-10..1e-9)
    // with residuals of the same order; the objective error of each is then ~1e-8 relative, and
    // 1e-6 leaves two orders of margin while still catching any wrong optimum.
    const double diff = std::abs(sol.info.primal_objective - ext.objective) /
                        std::max(1.0, std::abs(ext.objective));
    CAPTURE(sol.info.primal_objective);
    CAPTURE(ext.objective);
    CHECK(diff <= 1e-6);
    worst = std::max(worst, diff);
    if (ext.status == "optimal" && sol.info.status == coneflow::Status::Solved && diff <= 1e-6)
      ++agreed;
  }
  const double q0 = quantile(iterations, 0), q1 = quantile(iterations, 0.25),
               q2 = quantile(iterations, 0.5), q3 = quantile(iterations, 0.75),
               q4 = quantile(iterations, 1);
  MESSAGE("crosscheck: ", agreed, "/", count,
          " random problems agree with CVXOPT (largest relative objective difference ", worst,
          "); coneflow iterations min ", q0, ", q1 ", q1,
          ", median ", q2, ", q3 ", q3, ", max ", q4);
  CHECK(agreed == count);
  // Mehrotra predictor-corrector on well-posed random problems of this size typically needs
  // 8-20 iterations (Clarabel, ECOS, CVXOPT report the same range); a median above 25 means the
  // step or the centring is broken even if the answers are right.
  CHECK(q2 <= 25);
}
