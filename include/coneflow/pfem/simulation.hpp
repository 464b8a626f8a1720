// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// The particle finite element method: Simulation<Order, Yield, Backend> advances a body of soil
/// (or any YieldCone material) through implicit dynamic steps, rebuilding its mesh from the
/// particles before every step.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "coneflow/core/error.hpp"
#include "coneflow/core/parallel_failure.hpp"
#include "coneflow/core/timer.hpp"
#include "coneflow/fem/element_matrices.hpp"
#include "coneflow/fem/fe_space.hpp"
#include "coneflow/fem/support_forces.hpp"
#include "coneflow/fem/incremental_solver.hpp"
#include "coneflow/io/atomic_file.hpp"
#include "coneflow/io/checkpoint.hpp"
#include "coneflow/io/json_writer.hpp"
#include "coneflow/io/pvd_writer.hpp"
#include "coneflow/io/write_solid.hpp"
#include "coneflow/mesh/mesh_quality.hpp"
#include "coneflow/pfem/alpha_shape.hpp"
#include "coneflow/pfem/boundary_volume.hpp"
#include "coneflow/pfem/field_mapping.hpp"
#include "coneflow/pfem/remesh.hpp"
#include "coneflow/pfem/rigid_wall.hpp"
#include "coneflow/pfem/simulation_settings.hpp"
#include "coneflow/pfem/step_record.hpp"

namespace coneflow {

/// Why Simulation::run() returned.
struct RunSummary {
  long steps = 0;          ///< steps completed in all (a resumed run counts the earlier ones)
  double time = 0;         ///< simulated time reached [s]
  std::string stopped;     ///< "t_end reached", "at rest", ...
  double wall_time_s = 0;  ///< wall-clock time of this run() call [s]
  long almost_solved_steps = 0;  ///< accepted steps whose solve ended AlmostSolved, in all
};

/// A PFEM simulation (paper section 4): particles that carry a body of material `Yield` (any
/// YieldCone: DruckerPrager, MohrCoulomb, Bingham, a user's cone), discretised with element
/// order `Order` (P2P1: quadratic displacement, linear discontinuous stress) and solved with the
/// linear-algebra backend `Backend` of the interior-point method's condensed path.
///
/// One step():
///  1. boundary recognition: the alpha shape of all particles (mesh vertices and free
///     particles) with h_e fixed at the initial mesh's value (pfem/alpha_shape.hpp);
///  2. remeshing of the recognised domain for quality, its boundary kept (pfem/remesh.hpp);
///  3. mapping of velocity, stress, plastic strain and displacement from the old mesh to the
///     new one by the Unique Element Method (pfem/field_mapping.hpp);
///  4. rigid walls re-applied to the new mesh by geometry (pfem/rigid_wall.hpp);
///  5. the implicit Hellinger-Reissner step on the new mesh, one conic problem solved by the
///     interior-point method (fem/incremental_solver.hpp, which never learns that it was
///     remeshed), which moves the particles by the solved displacement increment;
///  6. free particles (those the alpha shape left out) fly ballistically under the body force.
/// Steps 1-3 are skipped on the first step (it runs on the mesh given) and when the remesh
/// interval says so.
///
/// A step whose solve fails is retried with dt/2 (SimulationSettings::max_step_halvings); dt grows
/// back after steps_before_growth good steps. A node that crosses a wall without having been a
/// contact candidate makes the step be solved again with it as one. The run writes a VTU series,
/// history.csv, summary.json and checkpoints if an output directory is set; resume() continues a
/// run from its checkpoint bit for bit (same thread count).
template <class Order, class Yield, class Backend = backend::Default>
class Simulation {
 public:
  using Body = IncrementalSolver<Order, Yield, Backend>;  ///< the body on one mesh
  using Observer = std::function<void(const StepRecord&)>;  ///< called by run() after each step
  /// An initial stress field: position [m] -> stress [Pa] (Voigt xx, yy, zz, xy, xz, yz).
  using StressField = std::function<Eigen::Matrix<double, 6, 1>(const Eigen::Vector3d&)>;
  /// An initial velocity field: position [m] -> velocity [m/s].
  using VelocityField = std::function<Eigen::Vector3d(const Eigen::Vector3d&)>;

  /// A simulation of the body meshed by `mesh` (validated; tetrahedra positively oriented) made
  /// of `material` with density `density` [kg/m^3], under the uniform body acceleration
  /// `gravity` [m/s^2] (body force density * gravity), held by `walls`. Starts at rest and
  /// stress-free: set_initial_stress() and set_initial_velocity() change that before the first
  /// step. Throws Error for invalid settings, walls, density or mesh.
  Simulation(const TetraMesh& mesh, Yield material, double density, const Eigen::Vector3d& gravity,
             std::vector<RigidWall> walls, SimulationSettings settings)
      : material_(std::move(material)), density_(density), gravity_(gravity),
        walls_(std::move(walls)), settings_(std::move(settings)) {
    settings_.validate();
    if (!(density_ > 0) || !std::isfinite(density_))
      detail::throw_invalid("Simulation density", density_, "finite and > 0 [kg/m^3]");
    if (!gravity_.allFinite())
      throw Error(detail::concat("Simulation gravity = (", gravity_.transpose(),
                                 "): it must be finite [m/s^2]"));
    for (const RigidWall& w : walls_) {
      w.validate();
      if (w.kind == WallKind::Roller && roller_axis(w) < 0)
        throw Error(detail::concat("RigidWall '", w.name, "' is a Roller with normal (",
                                   w.normal.transpose(),
                                   "): a roller prescribes one displacement component, so its "
                                   "normal must be a coordinate axis (+-x, +-y or +-z)"));
    }
    // Bit-for-bit reruns: Automatic times serial and parallel triangular solves and keeps the
    // faster, which differ in rounding; a run fixes one (the parallel one, serial on one thread).
    if (settings_.ipm.triangular_solve == TriangularSolve::Automatic)
      settings_.ipm.triangular_solve = TriangularSolve::Parallel;
    if (mesh.num_tetrahedra() == 0) throw Error("Simulation: the initial mesh has no tetrahedra");
    body_ = std::make_unique<Body>(make_fe_space<Order>(mesh), material_, density_);
    body_->set_body_force(density_ * gravity_);
    dt_ = settings_.dt;
    // h_e and the target edge length: the initial mesh's, fixed for the run.
    characteristic_length_ = settings_.characteristic_length > 0 ? settings_.characteristic_length
                                                                 : mean_circumdiameter(mesh);
    remesh_settings_ = settings_.remesh;
    if (!(remesh_settings_.target_edge_length > 0))
      remesh_settings_.target_edge_length = mean_edge_length(mesh);
    initial_volume_ = mesh_quality(mesh).total_volume;
    free_mass_ = density_ * initial_volume_ / static_cast<double>(mesh.num_vertices());
    free_x_.resize(0, 3);
    free_v_.resize(0, 3);
    free_u_.resize(0, 3);
  }

  /// Sets the stress at every stress node from sigma(x) (Voigt xx, yy, zz, xy, xz, yz, tension
  /// positive) [Pa], e.g. a geostatic state. Only before the first step.
  void set_initial_stress(const StressField& sigma) {
    require_initial("set_initial_stress");
    const auto& space = body_->space();
    for (Index e = 0; e < space.num_elements(); ++e) {
      const auto x = space.element_vertices(e);
      auto& s = body_->state().stress[static_cast<std::size_t>(e)];
      for (int v = 0; v < Order::stress_nodes; ++v) {
        const Eigen::Matrix<double, 6, 1> value = sigma(x.row(v).transpose());
        if (!value.allFinite())
          throw Error(detail::concat("set_initial_stress: the stress at (", x.row(v),
                                     ") is not finite"));
        s.template segment<6>(6 * v) = value;
      }
    }
  }

  /// Sets every element's stress (one entry per element of the initial mesh, in its order:
  /// Order::stress_dofs values, node-major Voigt xx, yy, zz, xy, xz, yz, tension positive) [Pa],
  /// e.g. the stress of a static gravity step solved on the same mesh. Unlike
  /// set_initial_stress(), it keeps a discontinuous field as it is: a position function gives
  /// neighbours the same value at a shared vertex, which averages the jumps away and leaves the
  /// discrete field out of equilibrium. Only before the first step; throws Error for a wrong
  /// count or a non-finite value.
  void set_initial_element_stress(
      const std::vector<Eigen::Matrix<double, Order::stress_dofs, 1>>& stress) {
    require_initial("set_initial_element_stress");
    auto& target = body_->state().stress;
    if (stress.size() != target.size())
      throw Error(detail::concat("set_initial_element_stress: ", stress.size(),
                                 " element stresses for a mesh of ", target.size(), " elements"));
    for (std::size_t e = 0; e < stress.size(); ++e)
      if (!stress[e].allFinite())
        throw Error(detail::concat("set_initial_element_stress: element ", e,
                                   "'s stress is not finite"));
    target = stress;
  }

  /// Sets the velocity of every node from v(x) [m/s]. Only before the first step.
  void set_initial_velocity(const VelocityField& velocity) {
    require_initial("set_initial_velocity");
    auto& space = body_->space();
    for (Index a = 0; a < space.num_nodes(); ++a) {
      const Eigen::Vector3d value = velocity(space.nodes.row(a).transpose());
      if (!value.allFinite())
        throw Error(detail::concat("set_initial_velocity: the velocity at (", space.nodes.row(a),
                                   ") is not finite"));
      body_->state().velocity.template segment<3>(3 * a) = value;
    }
  }

  /// The body on its current mesh (geometry, state, accumulated fields).
  const Body& body() const { return *body_; }
  /// Free particles' positions [m] and velocities [m/s] (N x 3 each).
  /// @{
  const Eigen::Matrix<double, Eigen::Dynamic, 3>& free_positions() const { return free_x_; }
  const Eigen::Matrix<double, Eigen::Dynamic, 3>& free_velocities() const { return free_v_; }
  /// @}
  const std::vector<RigidWall>& walls() const { return walls_; }  ///< the walls, as given
  const SimulationSettings& settings() const { return settings_; }  ///< as given (validated)
  /// One record per step done (a resumed run includes the earlier steps).
  const std::vector<StepRecord>& history() const { return history_; }
  /// Steps of the history whose solve ended AlmostSolved (accepted: see
  /// SimulationSettings::accept_almost_solved).
  long almost_solved_steps() const {
    long n = 0;
    for (const StepRecord& r : history_) n += r.status == to_string(Status::AlmostSolved) ? 1 : 0;
    return n;
  }
  double time() const { return time_; }  ///< simulated time reached [s]
  long steps() const { return step_; }   ///< steps done
  /// The step length the next step will try [s] (below dt after a halving).
  double current_dt() const { return dt_; }
  /// h_e of the boundary recognition and the remeshing's target edge length [m].
  /// @{
  double characteristic_length() const { return characteristic_length_; }
  double target_edge_length() const { return remesh_settings_.target_edge_length; }
  /// @}
  double initial_volume() const { return initial_volume_; }  ///< of the initial mesh [m^3]

  /// Kinetic energy of the body (1/2 v'Mv, consistent P2 mass) and the free particles (each
  /// with the mass of its share, see free_particle_mass()) [J].
  double kinetic_energy() const {
    const auto& space = body_->space();
    const Vector& v = body_->state().velocity;
    // Per element on the threads, summed in element order: the same bits on any thread count.
    std::vector<double> part(static_cast<std::size_t>(space.num_elements()), 0.0);
    // An inverted element throws in with_geometry: carried out of the region, not std::terminate.
    detail::ParallelFailure failure;
#pragma omp parallel for schedule(static)
    for (Index e = 0; e < space.num_elements(); ++e) failure.guard(e, [&] {
      const auto m = space.with_geometry(
          e, [](const auto& g) { return element_scalar_mass<Order>(g); });
      const auto& nodes = space.elements[static_cast<std::size_t>(e)];
      double k = 0;
      for (int a = 0; a < Order::displacement_nodes; ++a)
        for (int b = 0; b < Order::displacement_nodes; ++b)
          k += 0.5 * density_ * m(a, b) *
               v.template segment<3>(3 * nodes[a]).dot(v.template segment<3>(3 * nodes[b]));
      part[static_cast<std::size_t>(e)] = k;
    });
    failure.rethrow_if_any();
    double ke = 0;
    for (double k : part) ke += k;
    for (Index i = 0; i < free_v_.rows(); ++i) ke += 0.5 * free_mass_ * free_v_.row(i).squaredNorm();
    return ke;
  }

  /// Mass a free particle carries [kg]: rho times the initial volume per vertex (the particles
  /// share the body's mass; this is what a particle that leaves takes with it for the kinetic
  /// energy, not a conserved quantity of the mesh).
  double free_particle_mass() const { return free_mass_; }

  /// One PFEM step (see the class comment). Returns its record (also appended to history() and
  /// passed to nobody: run() calls the observer). Throws Error when the solve still fails after
  /// max_step_halvings halvings: a checkpoint of the last good state is written first (if
  /// checkpoints are on).
  StepRecord step() {
    Timer wall;
    StepRecord r;
    r.step = step_ + 1;
    if (step_ == 0 && !resumed_) write_initial_output();
    // 1-3: recognise, remesh, map.
    const bool remesh_now =
        settings_.remesh_interval > 0 && step_ > 0 && step_ % settings_.remesh_interval == 0;
    if (remesh_now) rebuild(r);
    const MeshQuality q = mesh_quality(body_->space().mesh);
    r.min_dihedral_deg = q.min_dihedral;
    r.max_dihedral_deg = q.max_dihedral;
    r.below_5_deg = count_below(body_->space().mesh, 5.0);
    r.elements = body_->space().num_elements();

    // 4-5: walls and the step, with halvings on failure and re-solves for crossed nodes.
    double step_dt = std::min(dt_, settings_.dt);
    std::string failure;
    for (int attempt = 0;; ++attempt) {
      const StepSettings ss = settings_.step_settings(step_dt);
      WallContactSettings contact_settings;
      contact_settings.acceleration = gravity_.norm();
      WallContacts contacts = wall_contacts(body_->space(), body_->state().velocity, step_dt,
                                            walls_, contact_settings, time_);
      bool accepted = false;
      for (int pass = 0; pass <= settings_.max_contact_passes; ++pass) {
        Body trial = *body_;
        const std::vector<std::pair<Index, int>> rolled = apply_rollers(trial, contacts.held);
        trial.set_contacts(contacts.contacts, contacts.held);
        // No lift-off from no-slip walls: a node that reached one is held on it. The release
        // test reads the sign of a node's support reaction, and a P2 vertex's consistent share
        // of a compressive contact pressure can pull (the quadratic tetrahedron's vertex
        // weights of a uniform load are zero or negative), so the test would free nodes of a
        // base that presses everywhere.
        trial.set_release_pulling(false);
        const StepReport rep = trial.step(ss, 1, settings_.ipm);
        r.solve_s += rep.info.solve_time_s;
        r.kkt_fallbacks += rep.kkt_fallbacks;
        r.status = to_string(rep.info.status);
        r.ipm_iterations = rep.info.iterations;
        const bool refused =
            rep.info.status == Status::AlmostSolved && !settings_.accept_almost_solved;
        if (rep.invalid_element >= 0) {
          // Solved, but the displacement inverts an element (a thin element sheared against
          // a wall, typically): a smaller step moves the nodes less.
          failure = detail::concat("the step's displacement leaves element ", rep.invalid_element,
                                   " invalid (dt = ", step_dt, " s): ", rep.invalid_reason);
          break;
        }
        if (!rep.advanced || refused) {
          failure = detail::concat("the step's conic problem ended ", r.status, " after ",
                                   rep.info.iterations, " iterations (dt = ", step_dt, " s)",
                                   refused ? " (SimulationSettings.accept_almost_solved is false)" : "");
          break;
        }
        r.contact_passes = pass + 1;
        // A node that crossed a wall without having been its candidate (or held): the step is
        // solved again from the same start with it as one. Candidates end on the admissible
        // side to the solver's tolerance, which crossing_tolerance() allows for.
        const std::vector<WallPenetration> crossed =
            penetrations(trial.space().nodes, walls_, crossing_tolerance(), time_ + step_dt);
        if (!crossed.empty()) {
          if (pass < settings_.max_contact_passes &&
              add_candidates(contacts, body_->space(), walls_, crossed, time_, step_dt,
                             body_->state().velocity) > 0)
            continue;
          failure = detail::concat(crossed.size(), " nodes cross a wall (deepest ",
                                   crossed.front().depth, " m) after ", pass + 1,
                                   " contact passes");
          break;
        }
        if (settings_.conserve_boundary_volume)
          conserve_volume_off_walls(trial, rep.displacement_increment, time_ + step_dt);
        snap_onto_walls(trial, time_ + step_dt);
        r.wall_forces.assign(walls_.size(), Eigen::Vector3d::Zero());
        for (std::size_t w = 0; w < walls_.size() && w < rep.wall_forces.size(); ++w)
          r.wall_forces[w] = rep.wall_forces[w];
        r.friction_passes = rep.friction_passes;
        wall_moments_and_nodes(trial, rep, time_ + step_dt, r);
        add_roller_forces(*body_, trial, ss, rolled, r.wall_forces, time_ + step_dt,
                          r.wall_moments);
        *body_ = std::move(trial);
        accepted = true;
        break;
      }
      if (accepted) break;
      if (attempt >= settings_.max_step_halvings) {
        if (!settings_.output_dir.empty() && settings_.checkpoint_interval > 0)
          write_checkpoint(checkpoint_path());
        throw Error(detail::concat(
            "Simulation step ", r.step, " at t = ", time_, " s failed: ", failure, "; dt halved ",
            attempt, " times (SimulationSettings.max_step_halvings = ",
            settings_.max_step_halvings, ")",
            settings_.output_dir.empty() || settings_.checkpoint_interval == 0
                ? std::string()
                : detail::concat("; the last good state is in ", checkpoint_path())));
      }
      step_dt *= 0.5;
      ++r.halvings;
      good_steps_ = 0;
    }
    // dt after a halving: kept for steps_before_growth good steps, then doubled towards dt.
    dt_ = step_dt;
    if (dt_ < settings_.dt && ++good_steps_ >= settings_.steps_before_growth) {
      dt_ = std::min(settings_.dt, 2 * dt_);
      good_steps_ = 0;
    }

    // 6: free particles, ballistically (exact for a constant acceleration).
    for (Index i = 0; i < free_x_.rows(); ++i) {
      const Eigen::RowVector3d g = gravity_.transpose();
      const Eigen::RowVector3d du = step_dt * free_v_.row(i) + 0.5 * step_dt * step_dt * g;
      free_x_.row(i) += du;
      free_u_.row(i) += du;
      free_v_.row(i) += step_dt * g;
    }
    keep_free_particles_off_walls(time_ + step_dt, step_dt);

    ++step_;
    time_ += step_dt;
    r.time = time_;
    r.dt = step_dt;
    const double volume = mesh_quality(body_->space().mesh).total_volume;
    r.volume = volume;
    r.volume_change = volume / initial_volume_ - 1;
    r.particles = body_->space().num_vertices() + free_x_.rows();
    r.free_particles = free_x_.rows();
    r.max_velocity = max_speed();
    r.kinetic_energy = kinetic_energy();
    const double solve_and_rest = wall.seconds() - r.alpha_shape_s - r.remesh_s - r.map_s;
    r.build_s = std::max(0.0, solve_and_rest - r.solve_s);
    history_.push_back(r);

    Timer output;
    write_output();
    history_.back().output_s = output.seconds();
    return history_.back();
  }

  /// Steps until t_end [s] (the last step shortened to land on it), until the body is at rest
  /// (SimulationSettings::rest_steps) or until step number max_steps (0: no limit), calling
  /// `observer` after each step with its record and printing a progress line unless quiet.
  RunSummary run(double t_end, const Observer& observer = {}, long max_steps = 0) {
    if (!std::isfinite(t_end)) detail::throw_invalid("Simulation::run t_end", t_end, "finite [s]");
    if (max_steps < 0) detail::throw_invalid("Simulation::run max_steps", max_steps, ">= 0");
    Timer wall;
    RunSummary s;
    s.stopped = "t_end reached";
    while (time_ < t_end * (1 - 1e-12)) {
      if (max_steps > 0 && step_ >= max_steps) {
        s.stopped = detail::concat("step limit (", max_steps, ") reached");
        break;
      }
      const double left = t_end - time_;
      // Land on t_end: a last step shorter than dt when what is left is clearly shorter (a
      // remainder within 1e-9 dt of dt is round-off of the sum of the steps: the step stays dt,
      // so a run split in two takes the same steps as one run).
      const double saved = dt_;
      const bool shorten = left < dt_ * (1 - 1e-9);
      if (shorten) dt_ = left;
      StepRecord r;
      try {
        r = step();
      } catch (const Error& e) {
        // The summary says the run failed and why (the checkpoint of the last good state is
        // written by step() before it throws).
        if (!settings_.output_dir.empty()) write_summary(detail::concat("failed: ", e.what()));
        throw;
      }
      if (shorten) dt_ = saved;
      if (!settings_.quiet) {
        std::printf("%s\n", r.progress_line().c_str());
        std::fflush(stdout);
      }
      if (observer) observer(r);
      peak_kinetic_energy_ = std::max(peak_kinetic_energy_, r.kinetic_energy);
      if (settings_.rest_steps > 0) {
        rest_count_ = (peak_kinetic_energy_ > 0 &&
                       r.kinetic_energy < settings_.rest_fraction * peak_kinetic_energy_)
                          ? rest_count_ + 1
                          : 0;
        if (rest_count_ >= settings_.rest_steps) {
          s.stopped = "at rest";
          break;
        }
      }
    }
    stopped_ = s.stopped;
    // The last state always ends up in the series and the checkpoint.
    if (!settings_.output_dir.empty() && step_ > 0) {
      if (settings_.output_interval > 0 && step_ % settings_.output_interval != 0) write_vtu();
      if (settings_.checkpoint_interval > 0 && step_ % settings_.checkpoint_interval != 0)
        write_checkpoint(checkpoint_path());
    }
    s.steps = step_;
    s.time = time_;
    s.wall_time_s = wall.seconds();
    s.almost_solved_steps = almost_solved_steps();
    if (!settings_.output_dir.empty()) write_summary(s.stopped);
    return s;
  }

  /// The fingerprint of the physics: a checkpoint resumes only into a simulation with the same
  /// one (mesh size, material data, density, gravity, walls, theta, alpha, remesh settings).
  /// dt, output, checkpoint and solver settings are free to change on resume.
  std::string fingerprint() const {
    std::string w;
    for (const RigidWall& wall : walls_)
      w += detail::concat("[", wall.point.transpose(), "|", wall.normal.transpose(), "|",
                          static_cast<int>(wall.kind),
                          wall.kind == WallKind::Coulomb ? detail::concat("|mu=", wall.friction)
                                                         : std::string(),
                          wall.motion ? "|moving" : "",
                          wall.shape ? "|" + wall.shape->describe() : std::string(), "]");
    char phys[512];
    std::snprintf(phys, sizeof phys,
                  "order=%d/%d yield_rows=%d density=%.17g gravity=(%.17g,%.17g,%.17g) "
                  "theta=(%.17g,%.17g) alpha=%.17g h_e=%.17g edge=%.17g remesh_interval=%d",
                  Order::displacement_nodes, Order::stress_nodes, Yield::rows, density_,
                  gravity_[0], gravity_[1], gravity_[2], settings_.theta1, settings_.theta2,
                  settings_.alpha, characteristic_length_, remesh_settings_.target_edge_length,
                  settings_.remesh_interval);
    std::ostringstream compliance;
    compliance.precision(17);
    compliance << material_.compliance().reshaped().transpose();
    return detail::concat(phys, " compliance=", compliance.str(), " walls=", w,
                          " initial_volume=", initial_volume_);
  }

  /// Path of the checkpoint in the output directory.
  std::string checkpoint_path() const {
    return (std::filesystem::path(settings_.output_dir) / (settings_.name + ".checkpoint")).string();
  }

  /// Writes the whole simulation (mesh, fields, free particles, time, step-size state, history)
  /// to `path`, atomically. Throws Error if a value is not finite (nothing is written then).
  void write_checkpoint(const std::string& path) const {
    const auto& space = body_->space();
    const auto& st = body_->state();
    constexpr int SD = Order::stress_dofs, SN = Order::stress_nodes;
    const std::size_t ne = static_cast<std::size_t>(space.num_elements());
    std::vector<double> vertices, nodes, stress(ne * SD), plastic, equivalent, tets;
    flatten(space.mesh.vertices, vertices);
    flatten(space.nodes, nodes);
    tets.reserve(ne * 4);
    for (const auto& t : space.mesh.tetrahedra)
      for (Index v : t) tets.push_back(static_cast<double>(v));
    for (std::size_t e = 0; e < ne; ++e)
      Eigen::Map<Eigen::Matrix<double, SD, 1>>(stress.data() + e * SD) = st.stress[e];
    const auto& ep = body_->plastic_strain();
    const auto& eq = body_->equivalent_plastic_strain();
    if (!ep.empty()) {
      plastic.resize(ne * SD);
      equivalent.resize(ne * SN);
      for (std::size_t e = 0; e < ne; ++e) {
        Eigen::Map<Eigen::Matrix<double, SD, 1>>(plastic.data() + e * SD) = ep[e];
        Eigen::Map<Eigen::Matrix<double, SN, 1>>(equivalent.data() + e * SN) = eq[e];
      }
    }
    std::vector<double> fx, fv, fu;
    flatten(free_x_, fx);
    flatten(free_v_, fv);
    flatten(free_u_, fu);
    const std::vector<double> scalars = {time_, dt_, peak_kinetic_energy_,
                                         static_cast<double>(good_steps_),
                                         static_cast<double>(rest_count_)};
    std::string records;
    for (const StepRecord& r : history_) records += r.to_csv();
    auto finite = [](const std::vector<double>& a) {
      for (double x : a)
        if (!std::isfinite(x)) return false;
      return true;
    };
    if (!finite(vertices) || !finite(nodes) || !finite(stress) || !finite(plastic) ||
        !finite(equivalent) || !st.velocity.allFinite() || !body_->displacement().allFinite() ||
        !finite(fx) || !finite(fv) || !finite(fu) || !finite(scalars))
      throw Error(detail::concat("Simulation::write_checkpoint '", path,
                                 "': the state has non-finite values; not written"));
    // Sealed (io/checkpoint.hpp): a byte-order marker and a CRC-32, so a damaged file is
    // reported, never loaded.
    detail::write_sealed_file(path, [&](std::ostream& out) {
      out.write(kMagic, sizeof kMagic);
      detail::put_u64(out, kVersion);
      detail::put_string(out, fingerprint());
      detail::put_u64(out, static_cast<std::uint64_t>(step_));
      detail::put_doubles(out, scalars.data(), scalars.size());
      detail::put_string(out, records);
      detail::put_string(out, stopped_);
      detail::put_u64(out, static_cast<std::uint64_t>(space.mesh.num_vertices()));
      detail::put_u64(out, static_cast<std::uint64_t>(ne));
      detail::put_u64(out, static_cast<std::uint64_t>(space.num_nodes()));
      detail::put_u64(out, static_cast<std::uint64_t>(free_x_.rows()));
      detail::put_doubles(out, vertices.data(), vertices.size());
      detail::put_doubles(out, tets.data(), tets.size());
      detail::put_doubles(out, nodes.data(), nodes.size());
      detail::put_doubles(out, stress.data(), stress.size());
      detail::put_doubles(out, st.velocity.data(), static_cast<std::size_t>(st.velocity.size()));
      detail::put_doubles(out, body_->displacement().data(),
                          static_cast<std::size_t>(body_->displacement().size()));
      detail::put_u64(out, ep.empty() ? 0 : 1);
      if (!ep.empty()) {
        detail::put_doubles(out, plastic.data(), plastic.size());
        detail::put_doubles(out, equivalent.data(), equivalent.size());
      }
      detail::put_doubles(out, fx.data(), fx.size());
      detail::put_doubles(out, fv.data(), fv.size());
      detail::put_doubles(out, fu.data(), fu.size());
    });
  }

  /// Continues from the checkpoint at `path` (written by write_checkpoint() of a simulation with
  /// the same fingerprint()): mesh, fields, free particles, time, step-size state and history
  /// are replaced; this simulation's settings (dt, output, solver) stay. Throws Error naming the
  /// file and the field for a missing, truncated, corrupted or foreign file; nothing changes
  /// then.
  void resume(const std::string& path) {
    const std::string bytes = detail::read_sealed_file(path, "simulation checkpoint");
    detail::CheckpointReader rd(path, bytes);
    char magic[sizeof kMagic] = {};
    rd.take(magic, sizeof magic, "magic");
    if (std::memcmp(magic, kMagic, sizeof magic) != 0)
      throw Error(detail::concat("'", path, "' is not a coneflow simulation checkpoint"));
    const std::uint64_t version = rd.u64("version");
    if (version != kVersion)
      throw Error(detail::concat("checkpoint '", path, "': version ", version,
                                 ", this build reads version ", kVersion));
    const std::string fp = rd.string("fingerprint");
    if (fp != fingerprint())
      throw Error(detail::concat("checkpoint '", path,
                                 "' was written by a simulation of other physics:\n  ", fp,
                                 "\nthis simulation is:\n  ", fingerprint()));
    const auto steps = static_cast<long>(rd.u64("step"));
    std::vector<double> scalars(5);
    rd.doubles(scalars.data(), scalars.size(), "scalars");
    const std::string records = rd.string("history");
    const std::string stopped = rd.string("stopped");
    const std::size_t nv = rd.u64("vertices"), ne = rd.u64("elements"), nn = rd.u64("nodes"),
                      nf = rd.u64("free particles");
    const std::size_t limit = bytes.size();  // every count is bounded by the file's bytes
    if (nv > limit || ne > limit || nn > limit || nf > limit || ne == 0)
      throw Error(detail::concat("checkpoint '", path, "': implausible sizes (", nv, " vertices, ",
                                 ne, " elements, ", nn, " nodes, ", nf, " free particles)"));
    constexpr int SD = Order::stress_dofs, SN = Order::stress_nodes;
    std::vector<double> vertices(nv * 3), tets(ne * 4), nodes(nn * 3), stress(ne * SD);
    rd.doubles(vertices.data(), vertices.size(), "vertices");
    rd.doubles(tets.data(), tets.size(), "tetrahedra");
    rd.doubles(nodes.data(), nodes.size(), "nodes");
    rd.doubles(stress.data(), stress.size(), "stress");
    Vector velocity(static_cast<Index>(nn * 3)), displacement(static_cast<Index>(nn * 3));
    rd.doubles(velocity.data(), nn * 3, "velocity");
    rd.doubles(displacement.data(), nn * 3, "displacement");
    const std::uint64_t has_plastic = rd.u64("plastic flag");
    if (has_plastic > 1)
      throw Error(detail::concat("checkpoint '", path, "': plastic flag ", has_plastic, " (0 or 1)"));
    std::vector<double> plastic, equivalent;
    if (has_plastic) {
      plastic.resize(ne * SD);
      equivalent.resize(ne * SN);
      rd.doubles(plastic.data(), plastic.size(), "plastic strain");
      rd.doubles(equivalent.data(), equivalent.size(), "equivalent plastic strain");
    }
    std::vector<double> fx(nf * 3), fv(nf * 3), fu(nf * 3);
    rd.doubles(fx.data(), fx.size(), "free positions");
    rd.doubles(fv.data(), fv.size(), "free velocities");
    rd.doubles(fu.data(), fu.size(), "free displacements");
    rd.finish();

    std::vector<StepRecord> history;
    {
      std::istringstream lines(records);
      std::string line;
      while (std::getline(lines, line))
        if (!line.empty()) history.push_back(StepRecord::from_csv(line, walls_.size(), path));
    }
    TetraMesh mesh;
    mesh.vertices = unflatten(vertices);
    mesh.tetrahedra.resize(ne);
    for (std::size_t t = 0; t < ne; ++t)
      for (int i = 0; i < 4; ++i) {
        const double id = tets[4 * t + static_cast<std::size_t>(i)];
        if (!(id >= 0 && id < static_cast<double>(nv)) || id != std::floor(id))
          throw Error(detail::concat("checkpoint '", path, "': tetrahedron ", t, " vertex ", i,
                                     " = ", id, " is not a vertex index"));
        mesh.tetrahedra[t][static_cast<std::size_t>(i)] = static_cast<Index>(id);
      }
    auto body = std::make_unique<Body>(make_fe_space<Order>(mesh), material_, density_);
    auto& space = body->space();
    if (static_cast<std::size_t>(space.num_nodes()) != nn)
      throw Error(detail::concat("checkpoint '", path, "': ", nn, " nodes, its mesh has ",
                                 space.num_nodes(), " (another element order?)"));
    space.nodes = unflatten(nodes);
    space.mesh.vertices = space.nodes.topRows(space.num_vertices());
    body->set_body_force(density_ * gravity_);
    for (std::size_t e = 0; e < ne; ++e)
      body->state().stress[e] = Eigen::Map<const Eigen::Matrix<double, SD, 1>>(stress.data() + e * SD);
    body->state().velocity = velocity;
    std::vector<Eigen::Matrix<double, SD, 1>> p;
    std::vector<Eigen::Matrix<double, SN, 1>> q;
    if (has_plastic) {
      p.resize(ne);
      q.resize(ne);
      for (std::size_t e = 0; e < ne; ++e) {
        p[e] = Eigen::Map<const Eigen::Matrix<double, SD, 1>>(plastic.data() + e * SD);
        q[e] = Eigen::Map<const Eigen::Matrix<double, SN, 1>>(equivalent.data() + e * SN);
      }
    }
    body->restore_history(std::move(displacement), std::move(p), std::move(q));

    // Everything read and checked: apply.
    body_ = std::move(body);
    free_x_ = unflatten(fx);
    free_v_ = unflatten(fv);
    free_u_ = unflatten(fu);
    step_ = steps;
    time_ = scalars[0];
    dt_ = scalars[1];
    peak_kinetic_energy_ = scalars[2];
    good_steps_ = static_cast<int>(scalars[3]);
    rest_count_ = static_cast<int>(scalars[4]);
    history_ = std::move(history);
    stopped_ = stopped;
    resumed_ = true;
    if (!settings_.output_dir.empty()) {
      // The series is cut back to the checkpoint's time; later VTU files are rewritten.
      PvdWriter pvd(pvd_path(), true);
      pvd.truncate_after(time_);
    }
  }

 private:
  static constexpr char kMagic[] = "coneflow-simulation";
  static constexpr std::uint64_t kVersion = 1;

  void require_initial(const char* what) const {
    if (step_ > 0 || resumed_)
      throw Error(detail::concat("Simulation::", what, ": only before the first step"));
  }

  static double mean_circumdiameter(const TetraMesh& mesh) {
    double sum = 0;
    for (Index t = 0; t < mesh.num_tetrahedra(); ++t) {
      const auto x = mesh.tet_vertices(t);
      // Circumcentre c of (x0..x3): 2 (xi - x0).c' = |xi|^2 - |x0|^2 with c' = c - x0.
      Eigen::Matrix3d a;
      Eigen::Vector3d b;
      for (int i = 1; i < 4; ++i) {
        const Eigen::Vector3d d = (x.row(i) - x.row(0)).transpose();
        a.row(i - 1) = 2 * d.transpose();
        b[i - 1] = d.squaredNorm();
      }
      sum += 2 * a.partialPivLu().solve(b).norm();
    }
    return sum / static_cast<double>(mesh.num_tetrahedra());
  }

  static double mean_edge_length(const TetraMesh& mesh) {
    double sum = 0;
    for (Index t = 0; t < mesh.num_tetrahedra(); ++t) {
      const auto x = mesh.tet_vertices(t);
      for (int i = 0; i < 4; ++i)
        for (int j = i + 1; j < 4; ++j) sum += (x.row(i) - x.row(j)).norm();
    }
    return sum / (6.0 * static_cast<double>(mesh.num_tetrahedra()));
  }

  static Index count_below(const TetraMesh& mesh, double degrees) {
    Index n = 0;
    for (Index t = 0; t < mesh.num_tetrahedra(); ++t) {
      const auto x = mesh.tet_vertices(t);
      const auto a = dihedral_angles(x.row(0).transpose(), x.row(1).transpose(),
                                     x.row(2).transpose(), x.row(3).transpose());
      for (double v : a)
        if (!(v >= degrees)) {
          ++n;
          break;
        }
    }
    return n;
  }

  template <class M>
  static void flatten(const M& m, std::vector<double>& out) {
    out.resize(static_cast<std::size_t>(m.rows()) * 3);
    for (Index i = 0; i < m.rows(); ++i)
      for (int c = 0; c < 3; ++c) out[static_cast<std::size_t>(3 * i + c)] = m(i, c);
  }
  static Eigen::Matrix<double, Eigen::Dynamic, 3> unflatten(const std::vector<double>& a) {
    Eigen::Matrix<double, Eigen::Dynamic, 3> m(static_cast<Index>(a.size() / 3), 3);
    for (Index i = 0; i < m.rows(); ++i)
      for (int c = 0; c < 3; ++c) m(i, c) = a[static_cast<std::size_t>(3 * i + c)];
    return m;
  }

  double max_speed() const {
    const Vector& v = body_->state().velocity;
    double vmax = 0;
    for (Index a = 0; a < v.size() / 3; ++a) vmax = std::max(vmax, v.template segment<3>(3 * a).norm());
    for (Index i = 0; i < free_v_.rows(); ++i) vmax = std::max(vmax, free_v_.row(i).norm());
    return vmax;
  }

  /// Steps 1-3: the particles' alpha shape, its remesh and the mapping of the fields onto it.
  /// Particles the alpha shape leaves out become free (with their node's velocity and
  /// displacement); free particles it takes back in rejoin the mesh with theirs.
  void rebuild(StepRecord& r) {
    r.remeshed = true;
    const auto& old_space = body_->space();
    const Index nv = old_space.num_vertices(), nf = free_x_.rows();
    Eigen::Matrix<double, Eigen::Dynamic, 3> points(nv + nf, 3);
    points.topRows(nv) = old_space.mesh.vertices;
    if (nf) points.bottomRows(nf) = free_x_;

    Timer t;
    AlphaShapeSettings as;
    as.alpha = settings_.alpha;
    as.characteristic_length = characteristic_length_;
    const AlphaShape shape = alpha_shape(points, as);
    r.alpha_shape_s = t.seconds();
    if (shape.mesh.num_tetrahedra() == 0)
      throw Error(detail::concat("Simulation step ", step_ + 1, ": the alpha shape of the ",
                                 points.rows(), " particles holds no tetrahedron (alpha h_e = ",
                                 settings_.alpha * characteristic_length_,
                                 " m): the body has dispersed"));
    t.restart();
    RemeshedDomain domain = remesh_robustly(shape, remesh_settings_.method);
    FeSpace<Order> new_space;
    try {
      new_space = make_fe_space<Order>(domain.mesh);
    } catch (const Error& first) {
      // A degenerate element left (a near-flat interior cell of a nearly cospherical lattice,
      // which the particle-keeping flips could not reach): the isotropic remeshing rebuilds
      // the interior.
      if (remesh_settings_.method == RemeshMethod::isotropic) throw;
      domain = remesh_robustly(shape, RemeshMethod::isotropic);
      try {
        new_space = make_fe_space<Order>(domain.mesh);
      } catch (const Error& second) {
        throw Error(detail::concat("Simulation step ", step_ + 1, ": the remeshed domain has a ",
                                   "degenerate element (", first.what(), "; after isotropic ",
                                   "remeshing: ", second.what(), ")"));
      }
    }
    r.remesh_s = t.seconds();

    t.restart();
    BodyFields<Order> fields;
    fields.state = body_->state();
    fields.displacement = body_->displacement();
    fields.plastic_strain = body_->plastic_strain();
    fields.equivalent_plastic_strain = body_->equivalent_plastic_strain();
    MappingReport report;
    BodyFields<Order> mapped = map_fields(old_space, fields, new_space, density_, &report);
    // Rejoining free particles keep their own velocity and displacement (the old mesh knows
    // nothing of them: the mapping gave them its closest point's).
    for (Index v = 0; v < new_space.num_vertices(); ++v) {
      const Index src = domain.source_particle[static_cast<std::size_t>(v)];
      if (src >= nv) {
        mapped.state.velocity.template segment<3>(3 * v) = free_v_.row(src - nv).transpose();
        mapped.displacement.template segment<3>(3 * v) = free_u_.row(src - nv).transpose();
      }
    }
    // New free particles: the isolated ones, with their state.
    std::vector<Eigen::RowVector3d> x, vel, dis;
    for (Index i = 0; i < points.rows(); ++i) {
      if (!shape.isolated[static_cast<std::size_t>(i)]) continue;
      x.push_back(points.row(i));
      if (i < nv) {
        vel.push_back(body_->state().velocity.template segment<3>(3 * i).transpose());
        dis.push_back(body_->displacement().template segment<3>(3 * i).transpose());
      } else {
        vel.push_back(free_v_.row(i - nv));
        dis.push_back(free_u_.row(i - nv));
      }
    }
    free_x_.resize(static_cast<Index>(x.size()), 3);
    free_v_.resize(static_cast<Index>(x.size()), 3);
    free_u_.resize(static_cast<Index>(x.size()), 3);
    for (std::size_t i = 0; i < x.size(); ++i) {
      free_x_.row(static_cast<Index>(i)) = x[i];
      free_v_.row(static_cast<Index>(i)) = vel[i];
      free_u_.row(static_cast<Index>(i)) = dis[i];
    }
    auto body = std::make_unique<Body>(std::move(new_space), material_, density_);
    body->set_body_force(density_ * gravity_);
    body->state() = std::move(mapped.state);
    body->restore_history(std::move(mapped.displacement), std::move(mapped.plastic_strain),
                          std::move(mapped.equivalent_plastic_strain));
    body_ = std::move(body);
    r.map_s = t.seconds();
    r.mapping_mass_change = report.mass_after / report.mass_before - 1;
    const double pscale = std::max(report.momentum_before.norm(), report.mass_before * 1e-12);
    r.mapping_momentum_change = (report.momentum_after - report.momentum_before).norm() / pscale;
  }

  /// remesh() with the settings and `method`; if it fails with a CGAL assertion (seen in the
  /// isotropic remeshing of turned lattices of cospherical particles), the other method; if
  /// that fails too, an Error naming the step.
  RemeshedDomain remesh_robustly(const AlphaShape& shape, RemeshMethod method) const {
    RemeshSettings settings = remesh_settings_;
    settings.method = method;
    try {
      return remesh(shape, settings);
    } catch (const Error&) {
      throw;
    } catch (const std::exception& first) {
      RemeshSettings fallback = remesh_settings_;
      fallback.method = method == RemeshMethod::keep_particles ? RemeshMethod::isotropic
                                                               : RemeshMethod::keep_particles;
      try {
        return remesh(shape, fallback);
      } catch (const std::exception& second) {
        throw Error(detail::concat("Simulation step ", step_ + 1, ": remeshing failed (", first.what(),
                                   "; with the particle-keeping method: ", second.what(), ")"));
      }
    }
  }

  /// conserve_boundary_volume() on the accepted step's body: the boundary vertices farther
  /// than 1% of the target edge length from every wall (at `time`, the step's end) move; those
  /// on or next to a wall keep their place (the walls decide where they are), and so do those
  /// whose move is below 1e-6 of the target edge length (round-off).
  void conserve_volume_off_walls(Body& body, const Vector& du, double time) const {
    auto& space = body.space();
    const double near = 0.01 * remesh_settings_.target_edge_length;
    // Only boundary vertices can move: the wall queries (a linear scan of a triangulated
    // surface's triangles) are made for them alone.
    std::vector<bool> movable(static_cast<std::size_t>(space.num_vertices()), false);
    for (const BoundaryFace& f : space.boundary)
      for (Index v : f.vertices) movable[static_cast<std::size_t>(v)] = true;
    for (Index v = 0; v < space.num_vertices(); ++v) {
      if (!movable[static_cast<std::size_t>(v)]) continue;
      const Eigen::Vector3d x = space.nodes.row(v).transpose();
      for (const RigidWall& w : walls_)
        if (w.gap(x, time) <= near) movable[static_cast<std::size_t>(v)] = false;
    }
    const Eigen::Matrix<Scalar, Eigen::Dynamic, 3> before = space.nodes;
    conserve_boundary_volume(space, du, movable, 1e-6 * remesh_settings_.target_edge_length);
    // The moves are of the order of a mid-edge offset, but an inward one could still flatten a
    // thin element at the surface: then the step keeps its positions as solved.
    if (first_invalid_element(space, Vector::Zero(space.num_dofs())).element >= 0) {
      space.nodes = before;
      space.mesh.vertices = before.topRows(space.num_vertices());
    }
  }

  /// Free particles that crossed a wall (at `time`, the step's end) back onto it; `dt` the
  /// step, for a moving wall's velocity.
  void keep_free_particles_off_walls(double time, double dt) {
    if (free_x_.rows() == 0 || walls_.empty()) return;
    project_onto_walls(free_x_, free_v_, walls_, time, dt);
  }

  /// The moment of each wall's force about its point at `time` (the step's end), summed over
  /// the contact candidates and held nodes at their end positions in `after` [N m], and how
  /// many nodes press on each wall (a force above 1e-12 of the largest), into `r`.
  void wall_moments_and_nodes(const Body& after, const StepReport& rep, double time,
                              StepRecord& r) const {
    r.wall_moments.assign(walls_.size(), Eigen::Vector3d::Zero());
    r.wall_contact_nodes.assign(walls_.size(), 0);
    double largest = 0;
    for (const auto& f : rep.contact_forces) largest = std::max(largest, f.norm());
    for (const auto& f : rep.held_forces) largest = std::max(largest, f.norm());
    auto add = [&](Index node, Index wall, const Eigen::Vector3d& f) {
      const auto w = static_cast<std::size_t>(wall);
      if (w >= walls_.size()) return;
      const Eigen::Vector3d arm = after.space().nodes.row(node).transpose() - walls_[w].point_at(time);
      r.wall_moments[w] += arm.cross(f);
      if (f.norm() > 1e-12 * largest) ++r.wall_contact_nodes[w];
    };
    const auto& contacts = after.contacts();
    for (std::size_t c = 0; c < contacts.size() && c < rep.contact_forces.size(); ++c)
      add(contacts[c].node, contacts[c].wall, rep.contact_forces[c]);
    const auto& held = after.held_nodes();
    for (std::size_t c = 0; c < held.size() && c < rep.held_forces.size(); ++c)
      add(held[c].node, held[c].wall, rep.held_forces[c]);
  }

  /// The coordinate axis of a roller's normal, -1 if it is not one.
  static int roller_axis(const RigidWall& w) {
    for (int k = 0; k < 3; ++k)
      if (std::abs(std::abs(w.normal[k]) - 1) <= 1e-12) return k;
    return -1;
  }

  /// Prescribes the normal component of every node on a Roller wall (|gap| within 1e-6 of the
  /// element size; such a node is first put exactly on the plane) in `body`'s Dirichlet
  /// conditions, which are reset first (the walls are the only supports). Nodes a no-slip wall
  /// holds are left to it (their reaction is that wall's). Returns the (node, wall) pairs.
  std::vector<std::pair<Index, int>> apply_rollers(Body& body, const std::vector<HeldNode>& held) const {
    auto& space = body.space();
    std::vector<char> is_held(static_cast<std::size_t>(space.num_nodes()), 0);
    for (const HeldNode& h : held) is_held[static_cast<std::size_t>(h.node)] = 1;
    body.dirichlet() = DirichletConditions(space.num_dofs());
    std::vector<std::pair<Index, int>> rolled;
    const double tolerance = 1e-6 * remesh_settings_.target_edge_length;
    bool moved = false;
    for (std::size_t w = 0; w < walls_.size(); ++w) {
      const RigidWall& wall = walls_[w];
      if (wall.kind != WallKind::Roller) continue;
      const int axis = roller_axis(wall);
      for (Index a = 0; a < space.num_nodes(); ++a) {
        const double g = wall.gap(space.nodes.row(a).transpose());
        if (std::abs(g) > tolerance || is_held[static_cast<std::size_t>(a)]) continue;
        if (g != 0) {
          space.nodes(a, axis) = wall.point[axis];
          moved = true;
        }
        body.dirichlet().fix(a, axis, 0.0);
        rolled.emplace_back(a, static_cast<int>(w));
      }
    }
    if (moved) space.mesh.vertices = space.nodes.topRows(space.num_vertices());
    return rolled;
  }

  /// Adds to `forces` each roller's force from the body over the step just solved on `before`
  /// (minus the support reaction at its prescribed components, fem/support_forces.hpp).
  void add_roller_forces(const Body& before, const Body& after, const StepSettings& ss,
                         const std::vector<std::pair<Index, int>>& rolled,
                         std::vector<Eigen::Vector3d>& forces, double time,
                         std::vector<Eigen::Vector3d>& moments) const {
    if (rolled.empty()) return;
    const Vector support =
        support_forces(before.space(), density_, before.state(), before.forces_on(before.space(), 1),
                       ss, after.last_layout(), after.last_solution().x);
    for (const auto& [node, w] : rolled) {
      const auto k = static_cast<std::size_t>(w);
      const int axis = roller_axis(walls_[k]);
      Eigen::Vector3d f = Eigen::Vector3d::Zero();
      f[axis] = -support[3 * node + axis];
      forces[k] += f;
      moments[k] += (after.space().nodes.row(node).transpose() - walls_[k].point_at(time)).cross(f);
    }
  }

  /// How far below a wall a node may end before it counts as crossed [m]: the interior-point
  /// method meets the end gap >= 0 of its candidates to its tolerance, a few 1e-9 of the
  /// element size; beyond that, the node was not a candidate.
  double crossing_tolerance() const { return 1e-7 * remesh_settings_.target_edge_length; }

  /// Nodes within crossing_tolerance() below a wall are put on it (a correction of the solver's
  /// round-off, so that no particle ever sits on the wrong side).
  void snap_onto_walls(Body& body, double time) const {
    auto& space = body.space();
    bool moved = false;
    for (Index a = 0; a < space.num_nodes(); ++a)
      for (const RigidWall& w : walls_) {
        const SurfacePoint at = w.contact_point(space.nodes.row(a).transpose(), time);
        if (at.gap < 0) {
          space.nodes.row(a) -= at.gap * at.normal.transpose();
          moved = true;
        }
      }
    if (moved) space.mesh.vertices = space.nodes.topRows(space.num_vertices());
  }

  std::string pvd_path() const {
    return (std::filesystem::path(settings_.output_dir) / (settings_.name + ".pvd")).string();
  }
  std::string vtu_name(long k) const {
    char n[32];
    std::snprintf(n, sizeof n, "_%04ld.vtu", k);
    return settings_.name + n;
  }

  /// Step 0 of the series: the initial state, before the first step.
  void write_initial_output() {
    if (settings_.output_dir.empty() || settings_.output_interval == 0) return;
    namespace fs = std::filesystem;
    fs::create_directories(settings_.output_dir);
    remove_stale_temporaries(settings_.output_dir);  // of a run killed while writing
    pvd_ = std::make_unique<PvdWriter>(pvd_path(), false);
    series_open_ = true;
    const std::string name = vtu_name(0);
    write_solid((fs::path(settings_.output_dir) / name).string(), *body_);
    pvd_->add(0, name);
  }

  /// The current state as <name>_<step>.vtu, added to the series.
  void write_vtu() {
    namespace fs = std::filesystem;
    if (!series_open_) {  // a resumed run: the series as resume() cut it back
      pvd_ = std::make_unique<PvdWriter>(pvd_path(), true);
      series_open_ = true;
    }
    const std::string name = vtu_name(step_);
    write_solid((fs::path(settings_.output_dir) / name).string(), *body_);
    if (pvd_->entries().empty() || pvd_->entries().back().time < time_) pvd_->add(time_, name);
  }

  /// VTU (every output_interval steps), history.csv and summary.json (every step) and the
  /// checkpoint (every checkpoint_interval steps). Step 0 (the initial state) is written by the
  /// first step of a run that was not resumed.
  void write_output() {
    if (settings_.output_dir.empty()) return;
    namespace fs = std::filesystem;
    fs::create_directories(settings_.output_dir);
    if (settings_.output_interval > 0 && step_ % settings_.output_interval == 0) {
      write_vtu();
    }
    std::string csv = StepRecord::csv_header(walls_.size());
    for (const StepRecord& r : history_) csv += r.to_csv();
    write_file_atomically((fs::path(settings_.output_dir) / "history.csv").string(),
                          [&](std::ostream& out) { out << csv; });
    write_summary(detail::concat("running: step ", step_));
    if (settings_.checkpoint_interval > 0 && step_ % settings_.checkpoint_interval == 0)
      write_checkpoint(checkpoint_path());
  }

  void write_summary(const std::string& state) const {
    namespace fs = std::filesystem;
    long iterations = 0;
    double solve = 0, remesh_time = 0, map_time = 0;
    for (const StepRecord& r : history_) {
      iterations += r.ipm_iterations;
      solve += r.solve_s;
      remesh_time += r.alpha_shape_s + r.remesh_s;
      map_time += r.map_s;
    }
    const StepRecord last = history_.empty() ? StepRecord{} : history_.back();
    const std::string json = detail::concat(
        "{\n  \"state\": ", json_string(state), ",\n  \"steps\": ", step_, ",\n  \"time_s\": ",
        json_number(time_), ",\n  \"elements\": ", body_->space().num_elements(),
        ",\n  \"particles\": ", body_->space().num_vertices() + free_x_.rows(),
        ",\n  \"free_particles\": ", free_x_.rows(), ",\n  \"volume_change\": ",
        json_number(last.volume_change), ",\n  \"min_dihedral_deg\": ",
        json_number(last.min_dihedral_deg), ",\n  \"kinetic_energy_j\": ",
        json_number(last.kinetic_energy), ",\n  \"ipm_iterations\": ", iterations,
        ",\n  \"almost_solved_steps\": ", almost_solved_steps(),
        ",\n  \"solve_s\": ", json_number(solve), ",\n  \"remesh_s\": ", json_number(remesh_time),
        ",\n  \"map_s\": ", json_number(map_time), ",\n  \"series\": ",
        json_string(settings_.name + ".pvd"), ",\n  \"history\": \"history.csv\"\n}\n");
    write_file_atomically((fs::path(settings_.output_dir) / "summary.json").string(),
                          [&](std::ostream& out) { out << json; });
  }

  Yield material_;
  double density_;
  Eigen::Vector3d gravity_;
  std::vector<RigidWall> walls_;
  SimulationSettings settings_;
  RemeshSettings remesh_settings_;
  std::unique_ptr<Body> body_;
  Eigen::Matrix<double, Eigen::Dynamic, 3> free_x_, free_v_, free_u_;
  double characteristic_length_ = 0, initial_volume_ = 0;
  double free_mass_ = 0;
  double time_ = 0, dt_ = 0, peak_kinetic_energy_ = 0;
  long step_ = 0;
  int good_steps_ = 0, rest_count_ = 0;
  bool resumed_ = false;
  std::string stopped_;
  std::vector<StepRecord> history_;
  std::unique_ptr<PvdWriter> pvd_;
  bool series_open_ = false;
};

}  // namespace coneflow
