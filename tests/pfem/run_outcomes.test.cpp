// What a Simulation run leaves behind when its solves stall or fail, and that the same run twice
// gives the same files bit for bit.

#include <doctest/doctest.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <omp.h>

#include "support/temp_dir.hpp"
#include "coneflow/material/drucker_prager.hpp"
#include "coneflow/mesh/box.hpp"
#include "coneflow/pfem/simulation.hpp"

using namespace coneflow;

namespace {

std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

/// A small column on a no-slip base and back wall: it starts to flow in its first steps.
Simulation<P2P1, DruckerPrager<>> small_column(const SimulationSettings& s) {
  const TetraMesh mesh = box_mesh({0, 0, 0}, {1, 0.5, 1}, 2, 1, 2);
  std::vector<RigidWall> walls(2);
  walls[0].name = "base";
  walls[0].normal = {0, 0, 1};
  walls[0].kind = WallKind::NoSlip;
  walls[1].name = "back";
  walls[1].normal = {1, 0, 0};
  walls[1].kind = WallKind::NoSlip;
  return Simulation<P2P1, DruckerPrager<>>(mesh, DruckerPrager<>(1e6, 0.3, 2000, 0.4), 1800,
                                           {0, 0, -9.81}, walls, s);
}

}  // namespace

TEST_CASE("Simulation counts AlmostSolved steps, and refuses them on request") {
  namespace fs = std::filesystem;
  const fs::path dir = coneflow::test::process_temp_dir("coneflow_run_outcomes_almost");
  fs::remove_all(dir);
  SimulationSettings s;
  s.dt = 0.02;
  s.quiet = true;
  s.output_dir = dir.string();
  // Three iterations cannot reach the tolerances; with the reduced ('almost') tolerances opened
  // wide, the IPM's best iterate counts as AlmostSolved.
  s.ipm.max_iterations = 3;
  s.ipm.reduced_tol_feas = s.ipm.reduced_tol_gap_abs = s.ipm.reduced_tol_gap_rel = 1e30;
  s.ipm.reduced_tol_ktratio = 1e30;
  {
    auto sim = small_column(s);
    const RunSummary summary = sim.run(1.0, {}, 2);
    CHECK(summary.steps == 2);
    CHECK(summary.almost_solved_steps == 2);
    CHECK(sim.history()[0].status == "almost_optimal");
    CHECK(slurp(dir / "summary.json").find("\"almost_solved_steps\": 2") != std::string::npos);
  }
  fs::remove_all(dir);
  s.accept_almost_solved = false;
  s.max_step_halvings = 1;
  {
    auto sim = small_column(s);
    CHECK_THROWS_WITH_AS(sim.run(1.0, {}, 2), doctest::Contains("accept_almost_solved is false"),
                         Error);
    CHECK(sim.steps() == 0);
    // The summary says the run failed, and why; the checkpoint holds the last good state.
    const std::string summary = slurp(dir / "summary.json");
    CHECK(summary.find("\"state\": \"failed: Simulation step 1") != std::string::npos);
    CHECK(fs::exists(sim.checkpoint_path()));
    auto again = small_column(s);
    again.resume(sim.checkpoint_path());
    CHECK(again.steps() == 0);
  }
  fs::remove_all(dir);
}

TEST_CASE("Simulation: the same run twice writes the same files bit for bit (two threads)") {
  // The condensed solver sums every entry of its Schur complement and of its right-hand sides
  // in block order (conic/kkt_condensed.hpp), whatever the threads do; the supernodal factor
  // and its triangular solves split their work by the thread count only. So two runs at one
  // thread count agree to the bit; runs at different counts agree to the solver's tolerance.
  const int threads_before = omp_get_max_threads();
  omp_set_num_threads(2);
  struct Restore {
    int n;
    ~Restore() { omp_set_num_threads(n); }
  } restore{threads_before};
  namespace fs = std::filesystem;
  const fs::path root = coneflow::test::process_temp_dir("coneflow_run_outcomes_twice");
  fs::remove_all(root);
  std::vector<std::string> histories;
  for (const char* name : {"first", "second"}) {
    SimulationSettings s;
    s.dt = 0.02;
    s.quiet = true;
    s.output_dir = (root / name).string();
    auto sim = small_column(s);
    sim.run(0.12);
    REQUIRE(sim.steps() == 6);
    std::string h;
    for (const StepRecord& r : sim.history()) {
      h += r.to_csv();  // seconds included: blanked below
    }
    histories.push_back(h);
  }
  int compared = 0;
  for (const auto& entry : fs::directory_iterator(root / "first")) {
    const std::string name = entry.path().filename().string();
    if (entry.path().extension() != ".vtu" && entry.path().extension() != ".pvd") continue;
    CHECK_MESSAGE(slurp(entry.path()) == slurp(root / "second" / name), name);
    ++compared;
  }
  CHECK(compared == 8);  // seven VTU files (steps 0-6) and the series
  // The histories agree in every field but the measured seconds (columns 9-14, from 0).
  auto physics = [](const std::string& csv) {
    std::stringstream in(csv);
    std::string line, out;
    while (std::getline(in, line)) {
      std::stringstream cells(line);
      std::string cell;
      for (int k = 0; std::getline(cells, cell, ','); ++k)
        if (k < 9 || k > 14) out += cell + ",";
      out += "\n";
    }
    return out;
  };
  CHECK(physics(histories[0]) == physics(histories[1]));
  fs::remove_all(root);
}
