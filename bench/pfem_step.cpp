// pfem_step: the cost of a whole PFEM step of the paper's soil column (section 5.2, Fig. 9),
// remeshing included, split per phase: alpha shape (boundary recognition), remesh, map (the
// fields onto the new mesh), build (walls, the step problem and everything around the solve) and
// solve (the interior-point method), with the IPM iterations and the solver's status.
//
//   pfem_step [--sizes N,N,...] [--steps K] [--cohesion PA] [--json] [--quiet]
//
// Sizes: the paper's Fig. 9 element counts 1097, 2671, 9448, 22097, 43499 by default; each is
// replaced by the nearest box mesh of the column (examples/support/soil_column.hpp, printed).
// At each size a Simulation<P2P1, DruckerPrager<>> (the paper's data, c = 5 kPa unless
// --cohesion, phi = 25 deg, psi = 0, dt = 0.02 s, K0 = 1 - sin(phi) geostatic start, the column's
// walls) runs K steps (default 3) without any output files. Step 1 runs on the box mesh (no
// remesh: the PFEM loop starts on the mesh it is given); steps 2..K are full PFEM steps, each
// beginning with the alpha shape, the remesh and the mapping. The "PFEM step" columns are the
// mean of steps 2..K; "remesh share" is (alpha shape + remesh + map) / the step's total.
// Paper (i7-9700, 8 cores, MOSEK): 10 s at 1097 and 465 s at 43,499 elements per step,
// re-identification and remeshing about 5% of it.
//
// --json: one JSON object on stdout instead of the table (every step's record, the means).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <string>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "coneflow/core/timer.hpp"
#include "coneflow/io/json_writer.hpp"
#include "coneflow/material/drucker_prager.hpp"
#include "coneflow/pfem/simulation.hpp"
#include "support/cli.hpp"
#include "support/soil_column.hpp"

namespace {

using namespace coneflow;
using namespace coneflow::examples;
using namespace coneflow::examples::soil_column;

constexpr double kPi = 3.14159265358979323846;

struct Options {
  std::vector<long> sizes{1097, 2671, 9448, 22097, 43499};
  int steps = 3;
  double cohesion = 5e3;
  bool json = false, quiet = false;
};

// The paper's seconds per step at its Fig. 9 sizes (the two it states in the text).
double paper_seconds(long target) {
  if (target == 1097) return 10;
  if (target == 43499) return 465;
  return 0;
}

struct SizeResult {
  long target = 0;
  ColumnCells cells;
  std::vector<StepRecord> records;
  double wall_s = 0;  // the whole run at this size, Simulation's construction included
  std::string error;
};

double step_total(const StepRecord& r) {
  return r.alpha_shape_s + r.remesh_s + r.map_s + r.build_s + r.solve_s;
}

SizeResult run_size(long target, const Options& o) {
  SizeResult res;
  res.target = target;
  res.cells = column_cells(target);
  Timer wall;
  const double phi = 25 * kPi / 180;
  const TetraMesh mesh =
      box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(kLength, kWidth, kHeight), res.cells.nx,
               res.cells.ny, res.cells.nz);
  SimulationSettings settings;  // the paper's loop: dt = 0.02 s, remesh before every step
  settings.output_dir.clear();  // no files: the phases measured are the step's own
  settings.quiet = true;
  using Sim = Simulation<P2P1, DruckerPrager<>>;
  Sim sim(mesh, DruckerPrager<>(kYoung, kPoisson, o.cohesion, phi, 0.0), kDensity,
          Eigen::Vector3d(0, 0, -kGravity), column_walls(), settings);
  const double k0 = 1 - std::sin(phi);
  sim.set_initial_stress([&](const Eigen::Vector3d& x) { return column_geostatic_stress(x, k0); });
  try {
    for (int k = 0; k < o.steps; ++k) {
      res.records.push_back(sim.step());
      const StepRecord& r = res.records.back();
      if (!o.quiet && !o.json) {
        std::printf(
            "  step %d: %6ld elements  alpha %.3f  remesh %.3f  map %.3f  build %.3f  "
            "solve %.3f  total %.3f s  %d it %s%s\n",
            k + 1, static_cast<long>(r.elements), r.alpha_shape_s, r.remesh_s, r.map_s, r.build_s,
            r.solve_s, step_total(r), r.ipm_iterations, r.status.c_str(),
            r.kkt_fallbacks ? " (generic fall-back)" : "");
        std::fflush(stdout);
      }
    }
  } catch (const Error& e) {
    res.error = e.what();
  }
  res.wall_s = wall.seconds();
  return res;
}

// Means over the remeshed steps (2..K).
struct Means {
  int n = 0;
  double elements = 0, alpha = 0, remesh = 0, map = 0, build = 0, solve = 0, total = 0,
         iterations = 0;
  double share() const { return total > 0 ? (alpha + remesh + map) / total : 0; }
};

Means means(const SizeResult& res) {
  Means m;
  for (const StepRecord& r : res.records) {
    if (!r.remeshed) continue;
    ++m.n;
    m.elements += static_cast<double>(r.elements);
    m.alpha += r.alpha_shape_s;
    m.remesh += r.remesh_s;
    m.map += r.map_s;
    m.build += r.build_s;
    m.solve += r.solve_s;
    m.total += step_total(r);
    m.iterations += r.ipm_iterations;
  }
  if (m.n) {
    for (double* v :
         {&m.elements, &m.alpha, &m.remesh, &m.map, &m.build, &m.solve, &m.total, &m.iterations})
      *v /= m.n;
  }
  return m;
}

const char* const usage =
    "usage: pfem_step [--sizes N,N,...] [--steps K (>= 2)] [--cohesion PA] [--json] [--quiet]";

}  // namespace

int main(int argc, char** argv) {
  Options o = parse_or_exit(usage, [&] {
    Options parsed;
    CommandLine args(argc, argv, usage);
    while (args.next()) {
      if (args.is("--sizes")) {
        const std::vector<int> sizes = args.integer_list(6, 2000000);
        parsed.sizes.assign(sizes.begin(), sizes.end());
      }
      else if (args.is("--steps")) parsed.steps = args.integer(2, 1000);
      else if (args.is("--cohesion")) parsed.cohesion = args.number(0, 1e12);
      else if (args.is("--json")) parsed.json = true;
      else if (args.is("--quiet")) parsed.quiet = true;
      else args.unknown();
    }
    return parsed;
  });
  int threads = 1;
#ifdef _OPENMP
  threads = omp_get_max_threads();
#endif
  if (!o.json)
    std::printf(
        "PFEM step of the soil column (c = %g Pa, DP paper fit, dt = 0.02 s), %d thread(s); "
        "steps 2..%d each begin with a remesh\n",
        o.cohesion, threads, o.steps);
  std::vector<SizeResult> results;
  for (long target : o.sizes) {
    if (!o.json) {
      const ColumnCells c = column_cells(target);
      std::printf("target %ld: box %ld x %ld x %ld cells, %ld tetrahedra\n", target,
                  static_cast<long>(c.nx), static_cast<long>(c.ny), static_cast<long>(c.nz),
                  c.elements());
      std::fflush(stdout);
    }
    results.push_back(run_size(target, o));
    if (!results.back().error.empty())
      std::fprintf(stderr, "pfem_step: target %ld: %s\n", target, results.back().error.c_str());
  }

  if (o.json) {
    std::string sizes;
    for (const SizeResult& res : results) {
      const Means m = means(res);
      std::string steps;
      for (const StepRecord& r : res.records)
        steps += detail::concat(steps.empty() ? "" : ", ", r.to_json());
      sizes += detail::concat(
          sizes.empty() ? "\n    " : ",\n    ", "{\"target\": ", res.target,
          ", \"initial_elements\": ", res.cells.elements(), ", \"remeshed_steps\": ", m.n,
          ", \"elements\": ", json_number(m.elements),
          ", \"alpha_shape_s\": ", json_number(m.alpha), ", \"remesh_s\": ", json_number(m.remesh),
          ", \"map_s\": ", json_number(m.map), ", \"build_s\": ", json_number(m.build),
          ", \"solve_s\": ", json_number(m.solve), ", \"step_s\": ", json_number(m.total),
          ", \"remesh_share\": ", json_number(m.share()),
          ", \"ipm_iterations\": ", json_number(m.iterations),
          ", \"paper_step_s\": ", json_number(paper_seconds(res.target)),
          ", \"wall_time_s\": ", json_number(res.wall_s), ", \"error\": ", json_string(res.error),
          ",\n     \"steps\": [", steps, "]}");
    }
    std::printf(
        "{\n  \"program\": \"pfem_step\",\n  \"threads\": %d,\n  \"cohesion_pa\": %s,\n"
        "  \"steps_per_size\": %d,\n  \"sizes\": [%s\n  ]\n}\n",
        threads, json_number(o.cohesion).c_str(), o.steps, sizes.c_str());
  } else {
    std::printf("\nPFEM step (mean of the remeshed steps 2..%d) [s]\n", o.steps);
    std::printf("%7s %8s %7s %7s %7s %7s %8s %8s %6s %8s %7s\n", "target", "elements", "alpha",
                "remesh", "map", "build", "solve", "step", "it", "remesh%", "paper");
    for (const SizeResult& res : results) {
      const Means m = means(res);
      const double paper = paper_seconds(res.target);
      std::printf("%7ld %8.0f %7.3f %7.3f %7.3f %7.3f %8.3f %8.3f %6.1f %7.2f%% %7s\n", res.target,
                  m.elements, m.alpha, m.remesh, m.map, m.build, m.solve, m.total, m.iterations,
                  100 * m.share(), paper > 0 ? detail::concat(paper).c_str() : "-");
    }
  }
  for (const SizeResult& res : results)
    if (!res.error.empty()) return 1;
  return 0;
}
