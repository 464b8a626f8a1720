// cbf_solve: solves a Conic Benchmark Format (CBF v3) file with coneflow's interior-point method.
//
//   cbf_solve FILE.cbf [--json] [--kkt generic|condensed] [--max-iterations N] [--verbose]
//
// Without --json it prints Info::brief_report() (the objective there is the minimised one: for an
// OBJSENSE MAX file it is the negated objective; a second line gives the file's objective). With
// --json it prints exactly one JSON object on stdout:
//   {"status": ..., "objective": <in the file's sense, constant included, null unless solved>,
//    "iterations", "primal_residual", "dual_residual", "gap", "solve_time_s",
//    "variables": <our variables, PSD svec entries included>, "constraints": <our rows>}
//
// Exit code (the report above is printed in every case the solver ran):
//   0  the solver reached a verdict: optimal, or a certificate of primal or dual infeasibility
//      (also their 'almost' forms, which hold to the reduced tolerances only: the status says so);
//   2  bad usage (with the usage line) or bad input (a file that cannot be read or is not valid
//      CBF), with "error: <message>" on stderr;
//   3  no verdict: the solver stopped without a solution or a certificate (iteration or time
//      limit, numerical trouble, no progress), with "no verdict: <status>: <why>" on stderr.
// Scripts can thus tell a problem's answer (0, read the status) from a failure to find one (3).
//
// Try: cbf_solve tests/data/cbf/demo_socp.cbf   (objective 1 + 7/sqrt(2) = 5.94974746830583)

#include <cmath>
#include <cstdio>
#include <exception>
#include <string>

#include "coneflow/conic/cbf.hpp"
#include "coneflow/conic/interior_point.hpp"
#include "coneflow/io/json_writer.hpp"
#include "support/cli.hpp"
#include "support/json_object.hpp"

namespace {

const char* const usage =
    "usage: cbf_solve FILE.cbf [--json] [--kkt generic|condensed] [--max-iterations N] [--verbose]";

using UsageError = coneflow::examples::CommandLineError;  // reported with the usage line (exit 2)

/// The exit code of a run that reached no verdict.
constexpr int kNoVerdict = 3;

bool solved(coneflow::Status s) {
  return s == coneflow::Status::Solved || s == coneflow::Status::AlmostSolved;
}

/// Whether the status answers the question: an optimum or a certificate of infeasibility.
bool verdict(coneflow::Status s) {
  using coneflow::Status;
  return solved(s) || s == Status::PrimalInfeasible || s == Status::DualInfeasible ||
         s == Status::AlmostPrimalInfeasible || s == Status::AlmostDualInfeasible;
}

/// Why a status without a verdict came about, and what the user may try.
std::string no_verdict_reason(coneflow::Status s, const coneflow::Settings& settings) {
  using coneflow::Status;
  switch (s) {
    case Status::MaxIterations:
      return coneflow::detail::concat("the iteration limit (", settings.max_iterations,
                                      ") was reached before an optimum or a certificate; raise "
                                      "--max-iterations");
    case Status::MaxTime: return "the time limit was reached before an optimum or a certificate";
    case Status::NumericalError:
      return "the Newton (KKT) system could not be factored or solved accurately (a badly scaled "
             "or degenerate problem; --kkt generic may help)";
    case Status::InsufficientProgress:
      return "the steps became too short to make progress (a badly scaled problem, or one on "
             "the edge of feasibility)";
    default: return "the solver did not finish";
  }
}

}  // namespace

int main(int argc, char** argv) {
  try {
    std::string path;
    bool json = false;
    coneflow::Settings settings;
    coneflow::examples::CommandLine args(argc, argv, usage);
    while (args.next()) {
      if (args.is("--json")) {
        json = true;
      } else if (args.is("--verbose")) {
        settings.verbose = true;
      } else if (args.is("--kkt")) {
        settings.kkt_method = args.choice({"generic", "condensed"}) == 0
                                  ? coneflow::KktMethod::Generic
                                  : coneflow::KktMethod::Condensed;
      } else if (args.is("--max-iterations")) {
        settings.max_iterations = args.integer(1);
      } else if (!args.positional()) {
        args.unknown();
      } else if (path.empty()) {
        path = args.arg();
      } else {
        throw UsageError("more than one file given ('" + path + "', '" + args.arg() + "')");
      }
    }
    if (path.empty()) throw UsageError("no CBF file given");
    // The solver's iteration log goes to stdout, where --json promises one JSON object only.
    if (json && settings.verbose)
      throw UsageError("--verbose and --json cannot be combined (both write to stdout)");

    const coneflow::CbfModel model = coneflow::read_cbf_model(path);
    const coneflow::Solution solution = coneflow::solve(model.problem, settings);
    const coneflow::Info& info = solution.info;
    const double objective = solved(info.status)
                                 ? model.file_objective(info.primal_objective)
                                 : std::nan("");
    if (json) {
      coneflow::examples::JsonObject j;
      j.add("status", coneflow::to_string(info.status)).add("objective", objective);
      j.add("iterations", info.iterations).add("primal_residual", info.primal_residual);
      j.add("dual_residual", info.dual_residual).add("gap", info.gap);
      j.add("solve_time_s", info.solve_time_s).add("variables", model.problem.variables());
      j.add("constraints", model.problem.rows());
      std::printf("%s\n", j.line().c_str());
    } else {
      std::printf("%s\n", info.brief_report().c_str());
      if (model.maximize && solved(info.status))
        std::printf("objective (OBJSENSE MAX, as in the file): %.10g\n", objective);
    }
    if (!verdict(info.status)) {
      std::fflush(stdout);
      std::fprintf(stderr, "no verdict: %s: %s\n", coneflow::to_string(info.status).c_str(),
                   no_verdict_reason(info.status, settings).c_str());
      return kNoVerdict;
    }
    return 0;
  } catch (const UsageError& e) {
    std::fprintf(stderr, "error: %s\n%s\n", e.what(), usage);
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 2;
  }
}
