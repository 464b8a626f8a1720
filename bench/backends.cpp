// Factorisation time of the IPM's Schur complement pattern (3D P2 tetrahedral stiffness, 3 dofs
// per node) for every LinearBackend, as ratios to CHOLMOD measured in the same run.
//
//   backends [--json] [--max-elements N] [--min-elements N] [--simplicial-max-dofs N]
//            [--no-amd] [--no-cholmod] [--no-blas] [--threads N] [--cholmod-max-elements N]
//            [--parallel-solve] [--no-eigen] [--backend mumps]
//
// --backend mumps also measures backend::Mumps (built with MUMPS and MPI) on the ranks of
// `mpirun -np K backends --backend mumps ...`: rank 0 runs the bench, the others serve MUMPS; its
// line is "mumps@K", followed by a "# mumps memory" line per case (each rank's VmHWM and the
// MB MUMPS's factorisation used there, INFO(22)). --no-eigen skips supernodal-eigen (~60 s at
// 43k elements).
//
// Run it once with OMP_NUM_THREADS=1 and once with 2 (or --threads N) for the thread scaling of
// the factorisation and of the solves (best of 3 solves; the IPM does 3-6 per factorisation).
// With more than one thread, supernodal(nd)@1 is the same backend on one thread in the same
// process (thread scaling = its factor_s / supernodal(nd)'s). Every line carries the load average (/proc/loadavg) read right after it was measured, as the
// machine is shared. --cholmod-max-elements skips CHOLMOD on bigger cases (with the reference
// BLAS it needs minutes at 20k elements). --parallel-solve: supernodal(nd) solves over the
// subtree schedule too (Supernodal::set_parallel_solve).
//
// For backends with a multi-column solve (Supernodal) "pair/2x" is one 2-column solve over two
// single solves (the IPM's paired solve), both best of 3 in the same process.
//
// Prints nnz(L) and flops (sum of squared column counts, CHOLMOD's Common::fl convention) of every
// backend, so a slower factorisation can be told apart as more fill (ordering) or slower dense
// kernels (GFlop/s), and the SIMD instruction set Eigen was compiled for (CONEFLOW_NATIVE).
//
// Values: per element K_e = B'B + 1e-2 I with B a random 24x30 matrix (rank 24 like a P2
// stiffness without its 6 rigid modes), assembled; SPD, ill-conditioned like a stiffness.
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <cstring>
#include <optional>
#include <random>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>
#ifdef _OPENMP
#include <omp.h>
#endif

#include "coneflow/core/timer.hpp"
#include "coneflow/linalg/backend_traits.hpp"
#include "coneflow/linalg/simplicial.hpp"
#include "coneflow/linalg/supernodal.hpp"
#include "coneflow/mesh/box.hpp"
#include "coneflow/mesh/p2_numbering.hpp"
#include "support/cli.hpp"
#ifdef CONEFLOW_HAVE_CHOLMOD
#include "coneflow/backends/cholmod.hpp"
#endif
#ifdef CONEFLOW_HAVE_MUMPS
#include "coneflow/backends/mumps.hpp"
#endif

namespace {

using coneflow::Index;
using coneflow::SparseMatrix;
using coneflow::Vector;

struct Case {
  Index nx, ny, nz;
};

SparseMatrix p2_stiffness_like(const Case& c, Index& elements, unsigned seed) {
  const coneflow::TetraMesh mesh =
      coneflow::box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1), c.nx, c.ny, c.nz);
  const coneflow::P2Numbering p2 = coneflow::p2_numbering(mesh);
  elements = static_cast<Index>(p2.element_nodes.size());
  const Index n = 3 * p2.num_nodes();
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  std::vector<coneflow::Triplet> t;
  t.reserve(p2.element_nodes.size() * 465);
  Eigen::Matrix<double, 24, 30> b;
  for (const auto& nodes : p2.element_nodes) {
    for (Index i = 0; i < 24; ++i)
      for (Index j = 0; j < 30; ++j) b(i, j) = g(rng);
    const Eigen::Matrix<double, 30, 30> ke =
        b.transpose() * b + 1e-2 * Eigen::Matrix<double, 30, 30>::Identity();
    Index dofs[30];
    for (int a = 0; a < 10; ++a)
      for (int d = 0; d < 3; ++d) dofs[3 * a + d] = 3 * nodes[static_cast<std::size_t>(a)] + d;
    for (int j = 0; j < 30; ++j)
      for (int i = 0; i < 30; ++i)
        if (dofs[i] >= dofs[j]) t.emplace_back(dofs[i], dofs[j], ke(i, j));
  }
  SparseMatrix a(n, n);
  a.setFromTriplets(t.begin(), t.end());
  a.makeCompressed();
  return a;
}

struct Result {
  std::string name;
  bool run = false;
  double symbolic_s = 0, factor_s = 0, solve_s = 0, nnz_l = -1, flops = -1, residual = 0;
  double pair_solve_s = -1;  // backends with a multi-column solve: one 2-column solve
  std::string load;  // the first three fields of /proc/loadavg after the measurement
  long subtrees = -1;  // Supernodal: subtree tasks of the tree schedule
  double update_mb = -1;  // Supernodal: memory of the update matrices (update_storage), MB
};

std::string loadavg() {
  std::ifstream f("/proc/loadavg");
  std::string a, b, c;
  if (!(f >> a >> b >> c)) return "n/a";
  return a + " " + b + " " + c;
}

template <class Backend>
Result measure(const char* label, const SparseMatrix& a, Backend& backend) {
  Result r;
  r.name = label;
  r.run = true;
  coneflow::Timer timer;
  backend.analyze_pattern(a);
  r.symbolic_s = timer.seconds();
  // Twice: the second numeric factorisation is the IPM's per-iteration case (buffers reused, no
  // first-touch page faults, which at 20k elements are ~1/3 of a first factorisation); the best
  // of the runs is reported.
  double best = 1e300;
  for (int rep = 0; rep < 2; ++rep) {
    timer.restart();
    if (!backend.factorize(a)) {
      std::fprintf(stderr, "%s: factorisation failed\n", label);
      std::exit(1);
    }
    best = std::min(best, timer.seconds());
  }
  r.factor_s = best;
  Vector x_true = Vector::Ones(a.rows());
  const Vector rhs = a.selfadjointView<Eigen::Lower>() * x_true;
  Vector x = rhs;
  double best_solve = 1e300;
  for (int rep = 0; rep < 3; ++rep) {
    x = rhs;
    timer.restart();
    backend.solve_in_place(x);
    best_solve = std::min(best_solve, timer.seconds());
  }
  r.solve_s = best_solve;
  if constexpr (coneflow::detail::has_multi_column_solve<Backend>::value) {
    // The IPM's paired solve (constant system and predictor): both columns in one pass over L,
    // against two single solves (2 solve_s) in the same process.
    coneflow::Matrix pair(a.rows(), 2);
    double best_pair = 1e300;
    for (int rep = 0; rep < 3; ++rep) {
      pair.col(0) = rhs;
      pair.col(1) = 2.0 * rhs;
      timer.restart();
      backend.solve_in_place(pair);
      best_pair = std::min(best_pair, timer.seconds());
    }
    r.pair_solve_s = best_pair;
  }
  r.load = loadavg();
  r.residual = (Vector(a.selfadjointView<Eigen::Lower>() * x) - rhs).norm() / rhs.norm();
  return r;
}

}  // namespace

int main(int argc, char** argv) {
  bool json = false;
  long max_elements = 1000000, min_elements = 0;
  bool amd = true, cholmod = true, blas = true;
  int threads = 0;
  long simplicial_max_dofs = 30000;
  long cholmod_max_elements = 1000000;
  bool parallel_solve = false;  // Simplicial needs ~21 s at 27.8k dofs; beyond, > 60 s
  bool eigen = true, mumps = false;
  const char* const usage =
      "usage: backends [--json] [--max-elements N] [--min-elements N] [--simplicial-max-dofs N]\n"
      "                [--no-amd] [--no-cholmod] [--no-blas] [--threads N]\n"
      "                [--cholmod-max-elements N] [--parallel-solve] [--no-eigen]\n"
      "                [--backend mumps]";
  coneflow::examples::parse_or_exit(usage, [&] {
    coneflow::examples::CommandLine args(argc, argv, usage);
    while (args.next()) {
      if (args.is("--json")) json = true;
      else if (args.is("--max-elements")) max_elements = args.integer(0);
      else if (args.is("--min-elements")) min_elements = args.integer(0);
      else if (args.is("--no-amd")) amd = false;
      else if (args.is("--no-cholmod")) cholmod = false;
      else if (args.is("--no-blas")) blas = false;
      else if (args.is("--threads")) threads = args.integer(0, 1024);
      else if (args.is("--parallel-solve")) parallel_solve = true;
      else if (args.is("--no-eigen")) eigen = false;
      else if (args.is("--backend")) {
        const std::string name = args.value();
        if (name != "mumps") coneflow::detail::throw_invalid("--backend", name, "mumps");
#ifndef CONEFLOW_HAVE_MUMPS
        throw coneflow::Error("--backend mumps: this build has no MUMPS/MPI (CONEFLOW_HAVE_MUMPS)");
#endif
        mumps = true;
      }
      else if (args.is("--cholmod-max-elements")) cholmod_max_elements = args.integer(0);
      else if (args.is("--simplicial-max-dofs")) simplicial_max_dofs = args.integer(0);
      else args.unknown();
    }
    return 0;
  });
#ifdef CONEFLOW_HAVE_MUMPS
  // Every rank parsed the same arguments; ranks != 0 serve MUMPS until rank 0 returns.
  std::optional<coneflow::backend::MumpsSession> mpi;
  if (mumps) {
    mpi.emplace(argc, argv);
    if (!mpi->is_root()) return mpi->serve();
  }
#endif
  // about 1k, 5k, 20k and 43.5k tetrahedra (6 per cube)
  const std::vector<Case> cases = {{6, 6, 5}, {9, 9, 10}, {15, 15, 15}, {19, 19, 20}};
#ifdef _OPENMP
  if (threads > 0) omp_set_num_threads(threads);
  const int used_threads = omp_get_max_threads();
#else
  const int used_threads = 1;
#endif
  blas = blas && coneflow::detail::blas_api().ok();
  const char* blas_source = coneflow::detail::blas_api().source.c_str();
  if (json)
    std::printf("{\"simd\": \"%s\", \"supernodal_kernels\": \"%s\", \"threads\": %d, \"blas\": \"%s\"}\n",
                Eigen::SimdInstructionSetsInUse(),
                coneflow::detail::simd::to_string(coneflow::detail::simd::best_isa()), used_threads,
                blas_source);
  else
    std::printf("# Eigen SIMD: %s, supernodal(nd) products: %s, OpenMP threads: %d, BLAS for supernodal-blas: %s\n%8s %8s  %-15s %10s %10s %9s %12s %9s %8s "
                "%9s %9s %9s  %s\n",
                Eigen::SimdInstructionSetsInUse(),
                coneflow::detail::simd::to_string(coneflow::detail::simd::best_isa()), used_threads,
                blas_source, "elements", "dofs", "backend",
                "symbolic_s", "factor_s", "solve_s", "nnz(L)", "flops", "GFlop/s", "/cholmod",
                "residual", "pair/2x", "loadavg");
  for (const Case& c : cases) {
    const long count = 6L * c.nx * c.ny * c.nz;
    if (count > max_elements || count < min_elements) continue;
    Index elements = 0;
    const SparseMatrix a = p2_stiffness_like(c, elements, 1234);
    const Index dofs = static_cast<Index>(a.rows());
    std::vector<Result> results;
#ifdef CONEFLOW_HAVE_CHOLMOD
    if (cholmod && count <= cholmod_max_elements) {
      coneflow::backend::Cholmod b;
      results.push_back(measure("cholmod", a, b));
      results.back().nnz_l = b.nnz_l();
      results.back().flops = b.flops();
    }
#endif
    {
      coneflow::backend::Supernodal b;
      b.set_parallel_solve(parallel_solve);
      results.push_back(measure("supernodal(nd)", a, b));
      results.back().nnz_l = static_cast<double>(b.nnz_l());
      results.back().flops = b.flops();
      results.back().subtrees = static_cast<long>(b.subtree_tasks());
      results.back().update_mb = static_cast<double>(b.update_storage()) * 8e-6;
    }
#ifdef CONEFLOW_HAVE_MUMPS
    std::string mumps_memory;
    if (mumps) {
      coneflow::backend::Mumps b;
      const std::string label = "mumps@" + std::to_string(b.ranks());
      results.push_back(measure(label.c_str(), a, b));
      results.back().nnz_l = b.nnz_l();
      results.back().flops = b.flops();
      mumps_memory = coneflow::detail::concat("# mumps memory at ", elements, " elements, ordering ",
                                              b.ordering_used(), " (INFOG(7)):");
      int rank = 0;
      for (const auto& m : b.memory_per_rank())
        mumps_memory += coneflow::detail::concat(" rank ", rank++, " VmHWM ", m.peak_resident_mb,
                                                 " MB, factorisation ", m.factor_mb, " MB;");
    }
#endif
    if (eigen) {
      // Eigen's kernels in the same process: the gain of the SIMD kernels (supernodal(nd)).
      coneflow::backend::SupernodalEigen b;
      results.push_back(measure("supernodal-eigen", a, b));
      results.back().nnz_l = static_cast<double>(b.nnz_l());
      results.back().flops = b.flops();
    }
#ifdef _OPENMP
    if (used_threads > 1) {
      // The same backend analysed and run on one thread, in this process: the thread scaling
      // of factorisation and solves without the noise between two processes.
      omp_set_num_threads(1);
      coneflow::backend::Supernodal b;
      results.push_back(measure("supernodal(nd)@1", a, b));
      results.back().nnz_l = static_cast<double>(b.nnz_l());
      results.back().flops = b.flops();
      results.back().subtrees = static_cast<long>(b.subtree_tasks());
      results.back().update_mb = static_cast<double>(b.update_storage()) * 8e-6;
      omp_set_num_threads(used_threads);
    }
#endif
    if (blas) {
      coneflow::backend::SupernodalBlas b;
      results.push_back(measure("supernodal-blas", a, b));
      results.back().nnz_l = static_cast<double>(b.nnz_l());
      results.back().flops = b.flops();
    }
    if (amd) {
      coneflow::backend::SupernodalAmd b;
      results.push_back(measure("supernodal(amd)", a, b));
      results.back().nnz_l = static_cast<double>(b.nnz_l());
      results.back().flops = b.flops();
    }
    if (dofs <= simplicial_max_dofs) {
      coneflow::backend::Simplicial b;
      results.push_back(measure("simplicial", a, b));
    } else {
      Result skipped;
      skipped.name = "simplicial";
      results.push_back(skipped);
    }
    const double base = results.front().name == "cholmod" ? results.front().factor_s : 0.0;
    if (json) {
      std::printf("{\"elements\": %d, \"dofs\": %d", elements, dofs);
      for (const Result& r : results) {
        if (!r.run) {
          std::printf(", \"%s\": {\"skipped\": \"more than ~60 s\"}", r.name.c_str());
          continue;
        }
        std::printf(", \"%s\": {\"symbolic_s\": %.4f, \"factor_s\": %.4f, \"solve_s\": %.4f, "
                    "\"nnz_l\": %.0f, \"flops\": %.3e, \"residual\": %.2e, \"loadavg\": \"%s\"",
                    r.name.c_str(), r.symbolic_s, r.factor_s, r.solve_s, r.nnz_l, r.flops,
                    r.residual, r.load.c_str());
        if (r.subtrees >= 0) std::printf(", \"subtrees\": %ld", r.subtrees);
        // The per-subtree update stacks cost memory the serial postorder does not need: the
        // price of the tree schedule next to L's nnz_l * 8 bytes.
        if (r.update_mb >= 0) std::printf(", \"update_storage_mb\": %.1f", r.update_mb);
        if (base > 0) std::printf(", \"ratio_to_cholmod\": %.3f", r.factor_s / base);
        if (r.pair_solve_s >= 0)
          std::printf(", \"pair_solve_s\": %.4f, \"pair_over_two_solves\": %.3f", r.pair_solve_s,
                      r.pair_solve_s / (2 * r.solve_s));
        std::printf("}");
      }
      std::printf("}\n");
    } else {
      for (const Result& r : results) {
        if (!r.run) {
          std::printf("%8d %8d  %-15s skipped (Simplicial would take more than ~60 s)\n", elements,
                      dofs, r.name.c_str());
          continue;
        }
        char pair[16] = "-";
        if (r.pair_solve_s >= 0)
          std::snprintf(pair, sizeof pair, "%.2f", r.pair_solve_s / (2 * r.solve_s));
        std::printf("%8d %8d  %-15s %10.3f %10.3f %9.4f %12.0f %9.2e %8.2f %9.2f %9.1e %9s  %s\n",
                    elements, dofs, r.name.c_str(), r.symbolic_s, r.factor_s, r.solve_s, r.nnz_l,
                    r.flops, r.flops > 0 ? r.flops / r.factor_s * 1e-9 : 0.0,
                    base > 0 ? r.factor_s / base : 0.0, r.residual, pair, r.load.c_str());
      }
    }
#ifdef CONEFLOW_HAVE_MUMPS
    if (!mumps_memory.empty())
      std::printf(json ? "{\"mumps_memory\": \"%s\"}\n" : "%s\n", mumps_memory.c_str());
#endif
    std::fflush(stdout);
  }
  return 0;
}
