// Condensed vs generic KKT path on a large FE-like block-separable conic problem.
//
// Blocks ("elements") sit on a gx x gy x gz lattice; each has 24-30 variables (4 stress nodes x 6
// stresses + extras), 4 SOC(7) cones (one per stress node, like a Drucker-Prager yield cone), a
// dense SPD block of P, and shares "dofs" with its lattice neighbours: every global equality row
// touches 2-4 neighbouring blocks. Both paths solve the same problem in this process; the ratio
// generic / condensed is the number to look at (never asserted: speed depends on the machine).
//
//   condensed_vs_generic [--grid GX GY GZ] [--skip-generic] [--json]
//   (default grid 25 x 20 x 20 = 10,000 blocks)

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "../tests/support/random_conic.hpp"
#include "coneflow/conic/interior_point.hpp"
#include "coneflow/core/timer.hpp"
#include "support/cli.hpp"
#ifdef CONEFLOW_HAVE_CHOLMOD
#include "coneflow/backends/cholmod.hpp"
#endif

namespace {

struct Result {
  std::string name;
  coneflow::Info info;
  double wall_s = 0;
  double objective = 0;
};

template <class Backend>
Result run(const char* name, const coneflow::ConicProblem& problem, coneflow::KktMethod method) {
  coneflow::Settings settings;
  settings.kkt_method = method;
  coneflow::Timer timer;
  const coneflow::Solution sol = coneflow::solve<Backend>(problem, settings);
  Result r{name, sol.info, timer.seconds(), sol.info.primal_objective};
  std::fprintf(stderr, "%-22s %s\n", name, sol.info.brief_report().c_str());
  return r;
}

}  // namespace

int main(int argc, char** argv) {
  int grid[3] = {25, 20, 20};
  bool json = false, skip_generic = false;
  const char* const usage = "usage: condensed_vs_generic [--grid GX GY GZ] [--skip-generic] [--json]";
  coneflow::examples::parse_or_exit(usage, [&] {
    coneflow::examples::CommandLine args(argc, argv, usage);
    while (args.next()) {
      if (args.is("--json")) json = true;
      else if (args.is("--skip-generic")) skip_generic = true;
      else if (args.is("--grid")) {
        grid[0] = args.integer(1, 1000, "--grid (GX)");
        grid[1] = args.integer(1, 1000, "--grid (GY)");
        grid[2] = args.integer(1, 1000, "--grid (GZ)");
      }
      else args.unknown();
    }
    return 0;
  });

  coneflow::test::BlockProblemOptions options;
  options.blocks = grid[0] * grid[1] * grid[2];
  options.grid[0] = grid[0];
  options.grid[1] = grid[1];
  options.grid[2] = grid[2];
  options.min_block_variables = 24;
  options.max_block_variables = 30;
  options.block_cones.assign(4, coneflow::second_order_cone(7));
  options.node_variables = 6;       // cone i reads the 6 stresses of node i ...
  options.cone_row_density = 0.1;   // ... and a few extras
  options.norm_bound = false;
  options.equalities_per_block = 4;  // ~ 3 x (P2 nodes per element) in a tetra mesh
  options.min_blocks_per_equality = 2;
  options.max_blocks_per_equality = 4;
  options.singular_p_fraction = 0;
  options.zero_p_fraction = 0;
  options.force_zero_p_block = false;

  coneflow::Timer gen_timer;
  const coneflow::ConicProblem problem = coneflow::test::random_block_problem(2024, options);
  const double gen_s = gen_timer.seconds();
  std::fprintf(stderr,
               "problem: %d blocks, %d variables, %d rows (%d global equalities), nnz(A) = %ld, "
               "nnz(P upper) = %ld; generated in %.2f s\n",
               problem.blocks.blocks(), problem.variables(), problem.rows(),
               problem.blocks.global_rows, static_cast<long>(problem.A.nonZeros()),
               static_cast<long>(problem.P.nonZeros()), gen_s);

  std::vector<Result> results;
  results.push_back(run<coneflow::backend::Default>("condensed/default", problem,
                                                    coneflow::KktMethod::Condensed));
#ifdef CONEFLOW_HAVE_CHOLMOD
  results.push_back(
      run<coneflow::backend::Cholmod>("condensed/cholmod", problem, coneflow::KktMethod::Condensed));
#endif
  if (!skip_generic)
    results.push_back(
        run<coneflow::backend::Default>("generic", problem, coneflow::KktMethod::Generic));

  const Result* generic = skip_generic ? nullptr : &results.back();
  if (json) {
    std::printf("{\"blocks\": %d, \"variables\": %d, \"rows\": %d, \"global_rows\": %d, \"runs\": [",
                problem.blocks.blocks(), problem.variables(), problem.rows(),
                problem.blocks.global_rows);
    for (std::size_t k = 0; k < results.size(); ++k) {
      const Result& r = results[k];
      std::printf("%s{\"path\": \"%s\", \"kkt_method\": \"%s\", \"status\": \"%s\", "
                  "\"iterations\": %d, \"objective\": %.12g, \"time_s\": %.4f, "
                  "\"setup_s\": %.4f, \"assemble_s\": %.4f, \"factor_s\": %.4f, "
                  "\"kkt_solve_s\": %.4f, \"generic_over_this\": %s}",
                  k ? ", " : "", r.name.c_str(), r.info.kkt_method.c_str(),
                  coneflow::to_string(r.info.status).c_str(), r.info.iterations, r.objective,
                  r.wall_s, r.info.setup_time_s, r.info.assemble_time_s, r.info.factor_time_s,
                  r.info.kkt_solve_time_s,
                  generic ? std::to_string(generic->wall_s / r.wall_s).c_str() : "null");
    }
    std::printf("]}\n");
  } else {
    std::printf("%-20s %-14s %6s %18s %10s %8s\n", "path", "status", "iters", "objective",
                "time [s]", "generic/");
    for (const Result& r : results) {
      std::printf("%-20s %-14s %6d %18.10g %10.3f", r.name.c_str(),
                  coneflow::to_string(r.info.status).c_str(), r.info.iterations, r.objective,
                  r.wall_s);
      if (generic)
        std::printf(" %8.2f\n", generic->wall_s / r.wall_s);
      else
        std::printf("        -\n");
    }
  }
  return 0;
}
