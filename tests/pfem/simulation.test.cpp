// Simulation<Order, Yield, Backend>: the PFEM loop against closed forms (free fall, a block at
// rest under gravity, a rigid spin, a block dropped on a frictionless plane), every yield model
// and backend, checkpoint and resume bit for bit, and the halving of dt on a failed solve.

#include <doctest/doctest.h>

#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include <omp.h>

#include "support/temp_dir.hpp"
#include "coneflow/linalg/simplicial.hpp"
#include "coneflow/linalg/supernodal.hpp"
#include "coneflow/material/bingham.hpp"
#include "coneflow/material/drucker_prager.hpp"
#include "coneflow/material/elastic.hpp"
#include "coneflow/material/isotropic_compliance.hpp"
#include "coneflow/material/mohr_coulomb.hpp"
#include "coneflow/mesh/box.hpp"
#include "coneflow/pfem/simulation.hpp"
#include "support/failing_backend.hpp"
#if defined(CONEFLOW_HAVE_CHOLMOD)
#include "coneflow/backends/cholmod.hpp"
#endif

using namespace coneflow;

namespace {

constexpr double kSimG = 9.81;

SimulationSettings quiet_settings(double dt) {
  SimulationSettings s;
  s.dt = dt;
  s.quiet = true;
  return s;
}

/// Centroid of the body's volume (of its mesh): the remeshing moves and inserts interior
/// vertices, so the vertices' mean is not a material point; the volume's centroid is fixed by
/// the boundary, whose particles the remeshing keeps.
template <class Sim>
Eigen::Vector3d volume_centroid(const Sim& sim) {
  const TetraMesh& m = sim.body().space().mesh;
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  double volume = 0;
  for (Index t = 0; t < m.num_tetrahedra(); ++t) {
    const double v = tetra_volume(m, t);
    c += v * m.tet_vertices(t).colwise().mean().transpose();
    volume += v;
  }
  return c / volume;
}

template <class Sim>
double largest_stress(const Sim& sim) {
  double m = 0;
  for (const auto& s : sim.body().state().stress) m = std::max(m, s.cwiseAbs().maxCoeff());
  return m;
}

/// A user-written cone, defined only here: |sigma_xz| <= f (two nonnegative rows per node).
class ShearCapYield {
 public:
  static constexpr int rows = 2;
  static constexpr int extra = 0;
  static constexpr const char* name = "ShearCapYield";
  static constexpr std::array<ConeSpec, 1> cone_layout() {
    return {{ConeSpec{ConeKind::Nonnegative, 2}}};
  }
  ShearCapYield(double young, double poisson, double f)
      : compliance_(isotropic_compliance(young, poisson)), f_(f) {}
  Eigen::Matrix<double, 6, 6> compliance() const { return compliance_; }
  void node_map(const NodeContext&, Eigen::Matrix<double, rows, 6>& hs,
                Eigen::Matrix<double, rows, extra>&, Eigen::Matrix<double, rows, 1>& d) const {
    hs.setZero();
    hs(0, 4) = -1;
    hs(1, 4) = 1;
    d.setConstant(f_);
  }
  void extra_cost(const NodeContext&, Eigen::Matrix<double, extra, extra>&,
                  Eigen::Matrix<double, extra, 1>&) const {}
  double yield_function(const Eigen::Matrix<double, 6, 1>& s) const { return std::abs(s[4]) - f_; }
  double utilisation(const Eigen::Matrix<double, 6, 1>& s) const { return std::abs(s[4]) / f_; }

 private:
  Eigen::Matrix<double, 6, 6> compliance_;
  double f_;
};

/// A backend whose next `failing_solves` solves fail (every factorisation refused; a solve
/// analyses its pattern once), then factors as Supernodal: a step that fails at the full dt and
/// succeeds at half of it.
struct FlakyBackend : backend::Supernodal {
  static inline int failing_solves = 0;
  bool failing = false;
  void analyze_pattern(const SparseMatrix& m) {
    failing = failing_solves > 0;
    if (failing) --failing_solves;
    backend::Supernodal::analyze_pattern(m);
  }
  bool factorize(const SparseMatrix& m) { return !failing && backend::Supernodal::factorize(m); }
};

}  // namespace

TEST_CASE("Simulation: a block in free fall, remeshed every step, follows g t^2 / 2") {
  // theta1 = theta2 = 1/2 (trapezoidal): exact for a constant acceleration; no walls, no stress.
  const TetraMesh mesh = box_mesh({0, 0, 0}, {1, 1, 1}, 2, 2, 2);
  SimulationSettings s = quiet_settings(0.05);
  s.theta1 = s.theta2 = 0.5;
  s.remesh_interval = 1;
  // The trapezoidal rule does not damp: whatever the solver leaves in a step stays as an elastic
  // vibration. At the default 1e-8 tolerances the drop is off by 5e-9 and the stress reaches
  // 10 Pa after 10 steps; at 1e-11 by 1e-12 and 0.01 Pa (measured), so the test asks for 1e-11.
  s.ipm.tol_feas = s.ipm.tol_gap_abs = s.ipm.tol_gap_rel = 1e-11;
  Simulation<P2P1, DruckerPrager<>> sim(mesh, DruckerPrager<>(1e7, 0.3, 1e4, 0.5), 2000,
                                        {0, 0, -kSimG}, {}, s);
  const Eigen::Vector3d c0 = volume_centroid(sim);
  int remeshed = 0;
  sim.run(0.5, [&](const StepRecord& r) { remeshed += r.remeshed; });
  REQUIRE(sim.steps() == 10);
  CHECK(remeshed == 9);  // every step but the first
  const double drop = c0[2] - volume_centroid(sim)[2];
  const double exact = 0.5 * kSimG * 0.25;
  CHECK(drop == doctest::Approx(exact).epsilon(1e-9));
  CHECK(std::abs(volume_centroid(sim)[0] - c0[0]) < 1e-9);
  // Stress: zero up to the solver's tolerance relative to the weight's scale rho g L.
  CHECK(largest_stress(sim) < 1e-6 * 2000 * kSimG * 1.0);
  CHECK(sim.history().back().volume_change == doctest::Approx(0).epsilon(1e-9));
}

TEST_CASE("Simulation: a block at rest under gravity stays at rest through 50 remeshed steps") {
  // No-slip base, rollers on the four sides; geostatic stress with K0 = nu/(1-nu), the elastic
  // state the block is in equilibrium in.
  const double L = 1, H = 1, rho = 2000, nu = 0.3, k0 = nu / (1 - nu);
  const TetraMesh mesh = box_mesh({0, 0, 0}, {L, L, H}, 2, 2, 4);
  std::vector<RigidWall> walls = {plane_wall("base", {0, 0, 0}, {0, 0, 1}, WallKind::NoSlip),
                                  plane_wall("x0", {0, 0, 0}, {1, 0, 0}, WallKind::Roller),
                                  plane_wall("x1", {L, 0, 0}, {-1, 0, 0}, WallKind::Roller),
                                  plane_wall("y0", {0, 0, 0}, {0, 1, 0}, WallKind::Roller),
                                  plane_wall("y1", {0, L, 0}, {0, -1, 0}, WallKind::Roller)};
  Simulation<P2P1, DruckerPrager<>> sim(mesh, DruckerPrager<>(1e7, nu, 1e5, 0.5), rho,
                                        {0, 0, -kSimG}, walls, quiet_settings(0.05));
  sim.set_initial_stress([&](const Eigen::Vector3d& x) {
    Eigen::Matrix<double, 6, 1> st = Eigen::Matrix<double, 6, 1>::Zero();
    st[2] = -rho * kSimG * (H - x[2]);
    st[0] = st[1] = k0 * st[2];
    return st;
  });
  double vmax = 0;
  sim.run(2.5, [&](const StepRecord& r) { vmax = std::max(vmax, r.max_velocity); });
  REQUIRE(sim.steps() == 50);
  CHECK(vmax < 1e-4 * std::sqrt(kSimG * H));
  // sigma_zz at mid-depth: every stress node within 5 cm of z = H/2.
  const auto& space = sim.body().space();
  int checked = 0;
  for (Index e = 0; e < space.num_elements(); ++e) {
    const auto x = space.element_vertices(e);
    for (int v = 0; v < 4; ++v) {
      if (std::abs(x(v, 2) - H / 2) > 0.05) continue;
      const double szz = sim.body().state().stress[static_cast<std::size_t>(e)][6 * v + 2];
      CHECK(szz == doctest::Approx(-rho * kSimG * (H - x(v, 2))).epsilon(0.01));
      ++checked;
    }
  }
  CHECK(checked > 0);
  // The base carries the weight; opposite rollers push equally, K0 times the weight over 2.
  const auto& f = sim.history().back().wall_forces;
  CHECK(-f[0][2] == doctest::Approx(rho * kSimG * L * L * H).epsilon(1e-4));
  // The side pressure K0 rho g (H - z) integrates to K0 rho g L H^2 / 2 over a side; the nodes
  // of its bottom edge are held by the base, which takes their share (the consistent force of
  // the lowest, most loaded strip: 8.3% here, measured), the roller the rest.
  const double side = k0 * rho * kSimG * L * H * H / 2;
  CHECK(-f[1][0] > 0.85 * side);
  CHECK(-f[1][0] < side);
  CHECK(f[2][0] == doctest::Approx(-f[1][0]).epsilon(1e-6));
  CHECK(f[3][1] == doctest::Approx(f[1][0]).epsilon(1e-6));
}

TEST_CASE("Simulation: a spinning block keeps its shape and stays nearly stress-free") {
  // Rigid rotation about z at omega, no gravity, no walls. The Start-configuration step sees the
  // rotation's chord as a stretch cos(omega dt) - 1 ~ -(omega dt)^2 / 2 per step (the paper's
  // updated-geometry scheme); the stress it leaves is bounded by E times that.
  const double omega = 1.0, dt = 0.02, E = 1e6;
  const TetraMesh mesh = box_mesh({-0.5, -0.5, -0.5}, {0.5, 0.5, 0.5}, 2, 2, 2);
  SimulationSettings s = quiet_settings(dt);
  s.theta1 = s.theta2 = 0.5;
  Simulation<P2P1, Elastic> sim(mesh, Elastic(E, 0.3), 1000, {0, 0, 0}, {}, s);
  sim.set_initial_velocity(
      [&](const Eigen::Vector3d& x) { return Eigen::Vector3d(-omega * x[1], omega * x[0], 0); });
  sim.run(20 * dt);
  const double angle = omega * 20 * dt;
  // The scheme's own error: a stretch of (omega dt)^2 / 2 per step, which the elastic body takes
  // up as a vibration of that amplitude (it does not add up: the body springs back). Measured
  // over the 20 steps: largest stress 337 Pa = 1.7 E (omega dt)^2 / 2, volume change below
  // 1.7e-4 = 0.85 (omega dt)^2 / 2; bounded here by 3 times the stretch.
  const double stretch = 0.5 * (omega * dt) * (omega * dt);
  // The volume also moves with the alpha shape on this coarse lattice (2 cells a side): a
  // boundary tetrahedron the turned lattice's Delaunay makes too flat is dropped or peeled and
  // comes back later (up to 0.8%, measured); the elastic part is within 3 stretches.
  double worst_volume = 0;
  for (const StepRecord& r : sim.history()) worst_volume = std::max(worst_volume, std::abs(r.volume_change));
  CHECK(worst_volume < 0.01);
  CHECK(largest_stress(sim) < 3 * E * stretch);
  // The axis stays where it was (the centroid of a rigidly turning body does not move).
  CHECK(volume_centroid(sim).norm() < 1e-4);
  // The body turned: the corner particle that started at (0.5, 0.5, 0.5) (a boundary particle:
  // the remeshing keeps it) is at the rigid rotation of it by omega t, up to the scheme's error.
  const double r0 = std::sqrt(0.5), a0 = std::atan2(0.5, 0.5) + angle;
  const Eigen::Vector3d expected(r0 * std::cos(a0), r0 * std::sin(a0), 0.5);
  const auto& x = sim.body().space().mesh.vertices;
  double nearest = 1e300;
  for (Index i = 0; i < x.rows(); ++i) nearest = std::min(nearest, (x.row(i).transpose() - expected).norm());
  CHECK(nearest < 0.01 * r0);
  MESSAGE("spin through " << angle << " rad: corner off its rigid position by " << nearest
                          << " m, largest volume change " << worst_volume
                          << ", largest stress " << largest_stress(sim) << " Pa (E (omega dt)^2/2 = "
                          << E * stretch << " Pa)");
}

TEST_CASE("Simulation: a block dropped on a frictionless plane never crosses it; at rest the "
          "plane carries its weight") {
  const double rho = 1500, side = 0.5;
  const TetraMesh mesh = box_mesh({0, 0, 0.05}, {side, side, 0.05 + side}, 2, 2, 2);
  const Eigen::Vector3d n = Eigen::Vector3d(0, 0, 1);
  std::vector<RigidWall> walls = {plane_wall("floor", {0, 0, 0}, n, WallKind::Frictionless)};
  SimulationSettings s = quiet_settings(0.02);
  Simulation<P2P1, Elastic> sim(mesh, Elastic(1e6, 0.3), rho, {0, 0, -kSimG}, walls, s);
  double lowest = 1;
  sim.run(3.0, [&](const StepRecord&) {
    lowest = std::min(lowest, sim.body().space().nodes.col(2).minCoeff());
  });
  CHECK(lowest >= -1e-9 * side);
  // At rest the plane carries the weight rho g V of the body as it is: the step problem's mass
  // is rho on the current volume (the paper's updated-geometry scheme), so the weight follows
  // the body's elastic volume change (-0.15% here, measured).
  const StepRecord& last = sim.history().back();
  CHECK(last.kinetic_energy < 1e-6 * rho * kSimG * side * side * side * side);
  CHECK(-last.wall_forces[0][2] == doctest::Approx(rho * kSimG * last.volume).epsilon(1e-6));
  CHECK(last.wall_forces[0].head<2>().norm() < 1e-6 * rho * kSimG * last.volume);
  CHECK(std::abs(last.volume_change) < 0.01);
}

TEST_CASE_TEMPLATE("Simulation runs with every yield model", Yield, DruckerPrager<>, MohrCoulomb,
                   Bingham, ShearCapYield) {
  const TetraMesh mesh = box_mesh({0, 0, 0}, {1, 0.5, 0.5}, 2, 1, 1);
  std::vector<RigidWall> walls = {plane_wall("base", {0, 0, 0}, {0, 0, 1}, WallKind::NoSlip)};
  auto make = []() {
    if constexpr (std::is_same_v<Yield, Bingham>) return Bingham(200, 10, 1e6);
    else if constexpr (std::is_same_v<Yield, ShearCapYield>) return ShearCapYield(1e6, 0.3, 500);
    else return Yield(1e6, 0.3, 1000, 0.5);
  };
  Simulation<P2P1, Yield> sim(mesh, make(), 1800, {0, 0, -kSimG}, walls, quiet_settings(0.02));
  const RunSummary r = sim.run(0.06);
  CHECK(r.steps == 3);
  for (const StepRecord& rec : sim.history()) CHECK(rec.status == "optimal");
  CHECK(sim.body().space().nodes.col(2).minCoeff() >= -1e-9);
}

#if defined(CONEFLOW_HAVE_CHOLMOD)
#define CONEFLOW_SIMULATION_BACKENDS \
  backend::Supernodal, backend::SupernodalEigen, backend::Simplicial, backend::Cholmod
#else
#define CONEFLOW_SIMULATION_BACKENDS backend::Supernodal, backend::SupernodalEigen, backend::Simplicial
#endif
TEST_CASE_TEMPLATE("Simulation runs with every backend", Backend, CONEFLOW_SIMULATION_BACKENDS) {
  const TetraMesh mesh = box_mesh({0, 0, 0}, {1, 0.5, 0.5}, 2, 1, 1);
  std::vector<RigidWall> walls = {plane_wall("base", {0, 0, 0}, {0, 0, 1}, WallKind::NoSlip)};
  Simulation<P2P1, DruckerPrager<>, Backend> sim(mesh, DruckerPrager<>(1e6, 0.3, 1000, 0.5), 1800,
                                                 {0, 0, -kSimG}, walls, quiet_settings(0.02));
  sim.run(0.06);
  CHECK(sim.steps() == 3);
  CHECK(sim.history().back().status == "optimal");
}

TEST_CASE("Simulation: checkpoint, kill and resume equal an uninterrupted run bit for bit") {
  // On two threads, as a run on this machine: the step is bit for bit repeatable at a fixed
  // thread count (the condensed solver sums its blocks' terms in block order; with the atomic
  // adds it had before, two runs differed in the 16th digit of the kinetic energy at step 3).
  const int threads_before = omp_get_max_threads();
  omp_set_num_threads(2);
  struct Restore {
    int n;
    ~Restore() { omp_set_num_threads(n); }
  } restore{threads_before};
  namespace fs = std::filesystem;
  const fs::path dir = coneflow::test::process_temp_dir("coneflow_simulation_resume");
  fs::remove_all(dir);
  const TetraMesh mesh = box_mesh({0, 0, 0}, {1, 0.5, 1}, 2, 1, 2);
  const std::vector<RigidWall> walls = {
      plane_wall("base", {0, 0, 0}, {0, 0, 1}, WallKind::NoSlip),
      plane_wall("back", {0, 0, 0}, {1, 0, 0}, WallKind::NoSlip)};
  using Sim = Simulation<P2P1, DruckerPrager<>>;
  auto make = [&](const std::string& out) {
    SimulationSettings s = quiet_settings(0.02);
    s.output_dir = out;
    return Sim(mesh, DruckerPrager<>(1e6, 0.3, 2000, 0.4), 1800, {0, 0, -kSimG}, walls, s);
  };
  Sim whole = make((dir / "whole").string());
  whole.run(0.12);
  Sim first = make((dir / "split").string());
  first.run(0.06);  // killed here: its checkpoint is what is left
  Sim second = make((dir / "split").string());
  second.resume(second.checkpoint_path());
  CHECK(second.steps() == 3);
  second.run(0.12);
  REQUIRE(second.steps() == whole.steps());
  const auto& a = whole.body();
  const auto& b = second.body();
  REQUIRE(a.space().num_nodes() == b.space().num_nodes());
  CHECK((a.space().nodes.array() == b.space().nodes.array()).all());
  CHECK((a.state().velocity.array() == b.state().velocity.array()).all());
  for (std::size_t e = 0; e < a.state().stress.size(); ++e)
    CHECK((a.state().stress[e].array() == b.state().stress[e].array()).all());
  CHECK(a.space().mesh.tetrahedra == b.space().mesh.tetrahedra);
  CHECK(second.history().size() == whole.history().size());
  for (std::size_t k = 0; k < whole.history().size(); ++k) {
    CHECK(second.history()[k].kinetic_energy == whole.history()[k].kinetic_energy);
    CHECK(second.history()[k].volume == whole.history()[k].volume);
  }
  // A checkpoint of other physics is refused, naming the difference.
  SimulationSettings other = quiet_settings(0.02);
  Sim heavier(mesh, DruckerPrager<>(1e6, 0.3, 2000, 0.4), 2000, {0, 0, -kSimG}, walls, other);
  CHECK_THROWS_WITH_AS(heavier.resume(whole.checkpoint_path()),
                       doctest::Contains("other physics"), Error);
  // A truncated checkpoint is refused and changes nothing.
  const std::string cut = (dir / "cut.checkpoint").string();
  fs::copy_file(whole.checkpoint_path(), cut);
  fs::resize_file(cut, fs::file_size(cut) / 2);
  Sim fresh = make("");
  CHECK_THROWS_WITH_AS(fresh.resume(cut), doctest::Contains("truncated"), Error);
  CHECK(fresh.steps() == 0);
  fs::remove_all(dir);
}

TEST_CASE("Simulation: a failed solve halves dt; one that keeps failing stops with an Error and "
          "a valid checkpoint") {
  namespace fs = std::filesystem;
  const fs::path dir = coneflow::test::process_temp_dir("coneflow_simulation_failure");
  fs::remove_all(dir);
  const TetraMesh mesh = box_mesh({0, 0, 0}, {1, 0.5, 0.5}, 2, 1, 1);
  const std::vector<RigidWall> walls = {plane_wall("base", {0, 0, 0}, {0, 0, 1}, WallKind::NoSlip)};
  SimulationSettings s = quiet_settings(0.02);
  s.ipm.kkt_method = KktMethod::Condensed;  // no generic fall-back: the backend's failure is final
  s.output_dir = dir.string();
  s.steps_before_growth = 2;
  {
    Simulation<P2P1, DruckerPrager<>, FlakyBackend> sim(mesh, DruckerPrager<>(1e6, 0.3, 2000, 0.4),
                                                        1800, {0, 0, -kSimG}, walls, s);
    FlakyBackend::failing_solves = 1;
    const StepRecord r1 = sim.step();
    CHECK(r1.halvings == 1);
    CHECK(r1.dt == doctest::Approx(0.01));
    CHECK(sim.step().dt == doctest::Approx(0.01));  // kept for steps_before_growth steps
    CHECK(sim.current_dt() == doctest::Approx(0.02));
    CHECK(sim.step().dt == doctest::Approx(0.02));  // grown back
  }
  s.max_step_halvings = 2;
  Simulation<P2P1, DruckerPrager<>, test::FailingBackend> doomed(
      mesh, DruckerPrager<>(1e6, 0.3, 2000, 0.4), 1800, {0, 0, -kSimG}, walls, s);
  CHECK_THROWS_WITH_AS(doomed.step(), doctest::Contains("halved 2 times"), Error);
  // The checkpoint it left is the state before the failed step, and loads.
  Simulation<P2P1, DruckerPrager<>, test::FailingBackend> reader(
      mesh, DruckerPrager<>(1e6, 0.3, 2000, 0.4), 1800, {0, 0, -kSimG}, walls, s);
  reader.resume(doomed.checkpoint_path());
  CHECK(reader.steps() == 0);
  fs::remove_all(dir);
}

TEST_CASE("SimulationSettings and Simulation reject bad input, naming the field") {
  const TetraMesh mesh = box_mesh({0, 0, 0}, {1, 1, 1}, 1, 1, 1);
  auto bad = [&](auto change, const char* field) {
    SimulationSettings s = quiet_settings(0.02);
    change(s);
    CHECK_THROWS_WITH_AS(s.validate(), doctest::Contains(field), Error);
  };
  bad([](SimulationSettings& s) { s.dt = 0; }, "SimulationSettings.dt");
  bad([](SimulationSettings& s) { s.theta1 = 0.4; }, "SimulationSettings.theta1");
  bad([](SimulationSettings& s) { s.theta2 = 1.5; }, "SimulationSettings.theta2");
  bad([](SimulationSettings& s) { s.alpha = -1; }, "SimulationSettings.alpha");
  bad([](SimulationSettings& s) { s.characteristic_length = -1; },
      "SimulationSettings.characteristic_length");
  bad([](SimulationSettings& s) { s.remesh_interval = -1; }, "SimulationSettings.remesh_interval");
  bad([](SimulationSettings& s) { s.name = "a/b"; }, "SimulationSettings.name");
  bad([](SimulationSettings& s) { s.output_interval = -1; }, "SimulationSettings.output_interval");
  bad([](SimulationSettings& s) { s.checkpoint_interval = -2; },
      "SimulationSettings.checkpoint_interval");
  bad([](SimulationSettings& s) { s.max_step_halvings = 21; },
      "SimulationSettings.max_step_halvings");
  bad([](SimulationSettings& s) { s.steps_before_growth = 0; },
      "SimulationSettings.steps_before_growth");
  bad([](SimulationSettings& s) { s.max_contact_passes = -1; },
      "SimulationSettings.max_contact_passes");
  bad([](SimulationSettings& s) { s.rest_fraction = 1; }, "SimulationSettings.rest_fraction");
  bad([](SimulationSettings& s) { s.rest_steps = -1; }, "SimulationSettings.rest_steps");
  bad([](SimulationSettings& s) { s.corrector_passes = 0; }, "SimulationSettings.corrector_passes");
  using Sim = Simulation<P2P1, Elastic>;
  CHECK_THROWS_WITH_AS(Sim(mesh, Elastic(1e6, 0.3), 0, {0, 0, -1}, {}, quiet_settings(0.02)),
                       doctest::Contains("density"), Error);
  CHECK_THROWS_WITH_AS(Sim(mesh, Elastic(1e6, 0.3), 1000, {0, 0, NAN}, {}, quiet_settings(0.02)),
                       doctest::Contains("gravity"), Error);
  Sim sim(mesh, Elastic(1e6, 0.3), 1000, {0, 0, -1}, {}, quiet_settings(0.02));
  sim.step();
  CHECK_THROWS_WITH_AS(sim.set_initial_velocity([](const Eigen::Vector3d&) {
    return Eigen::Vector3d::Zero();
  }),
                       doctest::Contains("before the first step"), Error);
}
