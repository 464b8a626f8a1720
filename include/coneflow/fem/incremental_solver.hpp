// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// A body advanced step by step with the Hellinger-Reissner step problem: loads, solve, velocity
/// and stress updates, objective stress rotation, updated geometry.

#include <array>
#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Geometry>

#include "coneflow/conic/interior_point.hpp"
#include "coneflow/core/error.hpp"
#include "coneflow/fem/contact.hpp"
#include "coneflow/fem/contact_blocks.hpp"
#include "coneflow/fem/loads.hpp"
#include "coneflow/fem/step_problem.hpp"
#include "coneflow/fem/strain_displacement.hpp"
#include "coneflow/fem/support_forces.hpp"

namespace coneflow {

namespace detail {

inline Eigen::Matrix3d voigt_to_tensor(const Eigen::Matrix<double, 6, 1>& s) {
  Eigen::Matrix3d t;
  t << s[0], s[3], s[4], s[3], s[1], s[5], s[4], s[5], s[2];
  return t;
}
inline Eigen::Matrix<double, 6, 1> tensor_to_voigt(const Eigen::Matrix3d& t) {
  Eigen::Matrix<double, 6, 1> s;
  s << t(0, 0), t(1, 1), t(2, 2), 0.5 * (t(0, 1) + t(1, 0)), 0.5 * (t(0, 2) + t(2, 0)),
      0.5 * (t(1, 2) + t(2, 1));
  return s;
}

/// The rotation of angle `fraction` * 2 atan(|w|/2) about w, w the axial vector of the skew
/// matrix W. fraction = 1 is the Cayley transform (I - W/2)^{-1} (I + W/2) (Hughes-Winget);
/// fraction = 1/2 its exact square root (the rotation to the step's midpoint).
inline Eigen::Matrix3d cayley_rotation(const Eigen::Matrix3d& W, double fraction) {
  const Eigen::Vector3d w(W(2, 1), W(0, 2), W(1, 0));
  const double n = w.norm();
  if (!(n > 0)) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(fraction * 2 * std::atan(0.5 * n), w / n).toRotationMatrix();
}

}  // namespace detail

/// The outcome of one step: the solver report, the displacement increment (num_dofs) [m] and
/// whether the state was advanced (only when the step problem was solved).
struct StepReport {
  Info info;                      ///< the interior-point method's report of the accepted solve
  Vector displacement_increment;  ///< du of the step, per dof [m]
  bool advanced = false;          ///< whether the state moved on (the solve succeeded)
  /// Solves (passes) of this step in which the interior-point method left the condensed
  /// Newton-system path for the generic one (Info::kkt_fallbacks; KktMethod::Automatic).
  int kkt_fallbacks = 0;
  /// Midpoint steps: corrector passes solved, and the last pass's largest change of du over
  /// du's largest entry (StepSettings::corrector_tolerance) [-]; 0 for a Start step.
  int corrector_passes = 0;
  double corrector_change = 0;  ///< see corrector_passes
  /// Per contact candidate (IncrementalSolver::set_contacts, in its order): the force its wall
  /// took from the body over the step, -theta1 p n (the step's mean force: fem/contact.hpp) [N].
  std::vector<Eigen::Vector3d> contact_forces;
  /// Per held no-slip node: the force its wall took from the body, minus the support reaction
  /// at its three dofs (support_forces) [N].
  std::vector<Eigen::Vector3d> held_forces;
  /// Per wall index 0..(largest index of a candidate or held node): the sum of both [N].
  std::vector<Eigen::Vector3d> wall_forces;
  /// Held nodes whose wall pulled them, released within this step (the step was solved again
  /// with them as NoSlip candidates): IncrementalSolver::set_release_pulling.
  std::vector<Index> released_nodes;
  /// Solves of the accepted step's contact set for Coulomb friction's slip estimate (1 when no
  /// Coulomb candidate slips; IncrementalSolver::set_friction_iteration), and the last pass's
  /// largest change of a candidate's slip estimate [m].
  int friction_passes = 1;
  double friction_change = 0;  ///< the last pass's largest change of a slip estimate [m]
  /// A solved step whose displacement increment would invert, flatten or fold an element is not
  /// taken (advanced is false): the element, or -1, and why. A smaller step usually avoids it.
  Index invalid_element = -1;
  std::string invalid_reason;  ///< see invalid_element
};

/// A solid body discretised with element order `Order`, material `Yield` (a YieldCone) and
/// linear-algebra backend `Backend`, advanced by load or time steps. Each step builds the step
/// problem on the current geometry, solves it with the interior-point method (condensed path,
/// which itself switches to the generic path when the condensed solves fail:
/// StepReport::kkt_fallbacks), then updates velocity (15), stress and geometry.
///
/// Large rotations: the paper's updated-geometry small-strain scheme carries the stress
/// unrotated and loses accuracy when the body turns. With `objective_stress_update` (default),
/// every stress node's stress is rotated by the Hughes-Winget incremental rotation
/// R = (I - W/2)^{-1}(I + W/2) of the step, W the skew part of grad(du) at the node.
/// StepSettings.geometry = Start: grad on x_n, sigma_{n+1} rotated by R (rotating the whole
/// sigma_{n+1} keeps its invariants, so a stress on the yield surface stays admissible).
/// Midpoint: grad on the midpoint x_n + du/2; sigma_n is rotated by R^{1/2} into the midpoint
/// frame before the step (the strain increment is measured there) and sigma_{n+1} by R^{1/2}
/// after it, so a rigid rotation turns the stress exactly and strains nothing.
template <class Order, class Yield, class Backend = backend::Default>
class IncrementalSolver {
 public:
  /// A body on `space` made of `material`, with density [kg/m^3] (0: static steps only), at
  /// rest, stress-free and unconstrained.
  IncrementalSolver(FeSpace<Order> space, Yield material, double density = 0)
      : space_(std::move(space)), material_(std::move(material)), density_(density),
        dirichlet_(space_.num_dofs()),
        state_(StepState<Order>::zero(space_.num_elements(), space_.num_dofs())),
        displacement_(Vector::Zero(space_.num_dofs())),
        body_force_(Eigen::Vector3d::Zero()) {}

  /// The mesh and its numbering (current geometry).
  /// @{
  FeSpace<Order>& space() { return space_; }
  const FeSpace<Order>& space() const { return space_; }
  /// @}
  /// Stress and velocity now; writable to set an initial state.
  /// @{
  StepState<Order>& state() { return state_; }
  const StepState<Order>& state() const { return state_; }
  /// @}
  DirichletConditions& dirichlet() { return dirichlet_; }  ///< prescribed increments, to edit
  const Yield& material() const { return material_; }      ///< the yield cone as given
  /// Total displacement since construction (num_dofs) [m].
  const Vector& displacement() const { return displacement_; }

  /// Constant body force [N/m^3] (e.g. rho g), integrated on the current geometry each step.
  void set_body_force(const Eigen::Vector3d& b) { body_force_ = b; }
  /// Adds a traction; dead loads are integrated now, on the current geometry, once.
  void add_surface_load(const SurfaceLoad& load) {
    if (load.follower) {
      followers_.push_back(load);
    } else {
      const Vector f = assemble_surface_load(space_, load);
      dead_ = dead_.size() ? Vector(dead_ + f) : f;
    }
  }
  /// Adds a follower couple (fem/loads.hpp): its traction is rebuilt on every configuration the
  /// loads are integrated on (x_n, or a Midpoint step's x_n + du/2), scaled by the load factor.
  void add_follower_couple(const FollowerCouple& couple) {
    assemble_follower_couple(space_, couple);  // validates tag and moment now, not mid-run
    couples_.push_back(couple);
  }
  /// Sets the rigid-wall contacts of the coming steps (fem/contact.hpp): unilateral candidates
  /// (one contact pressure each in the step problem) and nodes held by no-slip walls (their three
  /// components prescribed to zero on top of dirichlet(), which is not changed). Both lists stay
  /// until set again; after each advanced step every candidate's gap is advanced by n.du of its
  /// node, exact for a plane at rest, so on a fixed mesh the list need not be rebuilt (a PFEM
  /// loop rebuilds it from the walls every step anyway). Throws Error for an invalid entry.
  void set_contacts(std::vector<NodeContact> contacts, std::vector<HeldNode> held = {}) {
    validate_contacts(contacts, space_.num_nodes());
    validate_held_nodes(held, space_.num_nodes());
    contacts_ = std::move(contacts);
    held_ = std::move(held);
  }
  /// Lift-off of held nodes (default on): when a solved step's support reaction at a held node
  /// pulls it towards the wall (its force on the wall has a normal component above `tolerance`
  /// times the largest held force), the node is released, i.e. moved to the candidates as a
  /// NoSlip one (unilateral and frictionless within the step), and the step is solved again,
  /// until no held node is pulled: a no-slip wall never holds a node by adhesion. Each release
  /// costs a solve. Off: held nodes stay held whatever their reaction (a glued base).
  void set_release_pulling(bool on, double tolerance = 1e-6) {
    if (!(tolerance >= 0 && tolerance < 1))
      detail::throw_invalid("release tolerance", tolerance, "in [0, 1) (of the largest held force)");
    release_pulling_ = on;
    release_tolerance_ = tolerance;
  }
  const std::vector<NodeContact>& contacts() const { return contacts_; }  ///< the candidates set
  const std::vector<HeldNode>& held_nodes() const { return held_; }       ///< the held nodes set

  /// The Dirichlet conditions of the coming step: dirichlet() plus the held nodes.
  DirichletConditions step_conditions() const {
    if (held_.empty()) return dirichlet_;
    DirichletConditions bc = dirichlet_;
    hold_nodes(bc, held_);
    return bc;
  }

  /// Toggles the objective (Hughes-Winget) stress rotation.
  void set_objective_stress_update(bool on) { objective_ = on; }

  /// External nodal forces of the coming step on the current geometry [N]: body force +
  /// load_factor * surface loads.
  Vector external_forces(double load_factor) const { return forces_on(space_, load_factor); }

  /// Builds the coming step's conic problem on the current geometry (for export or an external
  /// solver; a Midpoint step's predictor).
  StepProblem build(const StepSettings& step, double load_factor) const {
    const DirichletConditions bc = step_conditions();
    StepProblem sp = build_step_problem(space_, material_, density_, state_, bc,
                                        external_forces(load_factor), step);
    append_contact_blocks(sp, bc, contacts_, step.inertia ? step.theta1 : 1.0);
    return sp;
  }

  /// Coulomb friction's fixed point (fem/contact.hpp): a solved step is solved again with each
  /// Coulomb candidate's slip estimate set to the slip just solved until no estimate changes by
  /// more than `tolerance` times the largest of (slip, |du| entry) of the step plus `floor`
  /// times the body's extent (its bounding-box diagonal: at rest du is the solver's noise), at
  /// most `max_passes` solves (then the step is accepted with the last pass; the end gaps are
  /// then off by at most mu times the last change: StepReport::friction_change). Defaults
  /// 1e-7, 30, 1e-10: a sliding step then takes 5-13 solves on tests/fem/contact_friction.test.cpp's
  /// incline (mu = 0.1-0.3; roughly a factor 10 a pass, inferred from those counts).
  void set_friction_iteration(double tolerance, int max_passes = 30, double floor = 1e-10) {
    if (!(tolerance >= 0 && tolerance < 1))
      detail::throw_invalid("friction iteration tolerance", tolerance, "in [0, 1)");
    if (!(floor >= 0 && floor < 1))
      detail::throw_invalid("friction iteration floor", floor, "in [0, 1) (of the body's extent)");
    if (max_passes < 1 || max_passes > 1000)
      detail::throw_invalid("friction iteration max_passes", max_passes, "1..1000");
    friction_floor_ = floor;
    friction_tolerance_ = tolerance;
    friction_max_passes_ = max_passes;
  }

  /// Advances one step at `load_factor` on the surface loads. The state is changed only if the
  /// step problem is solved (Solved or AlmostSolved; every pass of a Midpoint step) and its
  /// displacement leaves every element valid (StepReport::invalid_element); otherwise the report
  /// tells why. The report's info is the last pass's, its iterations and times the
  /// sums over the passes. With contacts (set_contacts) the report has the walls' forces; a
  /// held node its wall pulls is released and the step solved again (set_release_pulling).
  StepReport step(const StepSettings& step, double load_factor = 1,
                  const Settings& ipm = Settings{}) {
    StepReport report;
    const bool midpoint = step.geometry == StepGeometry::Midpoint;
    StepProblem sp;
    Solution sol;
    FeSpace<Order> mid;
    StepState<Order> start;
    // Lift-off changes the lists within the step; a step that fails leaves them as they were.
    const std::vector<NodeContact> contacts_before = contacts_;
    const std::vector<HeldNode> held_before = held_;
    for (;;) {
      if (!solve_passes(step, load_factor, ipm, report, sp, sol, mid, start)) {
        contacts_ = contacts_before;
        held_ = held_before;
        return report;
      }
      if (update_slips(report)) continue;
      // Wall forces, from the pass that was accepted (its geometry and start state).
      report.contact_forces = contact_forces(sp.layout.contact, sol.x);
      report.held_forces.clear();
      if (held_.empty()) break;
      const FeSpace<Order>& geometry = midpoint ? mid : space_;
      report.held_forces = held_node_forces(
          held_, support_forces(geometry, density_, midpoint ? start : state_,
                                forces_on(geometry, load_factor), step, sp.layout, sol.x));
      if (!release_pulling_ || !release_pulling(report)) break;
    }
    const Vector& du = report.displacement_increment;
    // A configuration with an inverted element cannot be gone on from (its Jacobian changes sign,
    // every later integral is wrong): such a step is refused like an unsolved one.
    {
      InvalidElement bad = first_invalid_element(space_, du);
      if (bad.element >= 0) {
        contacts_ = contacts_before;
        held_ = held_before;
        report.invalid_element = bad.element;
        report.invalid_reason = std::move(bad.message);
        return report;
      }
    }
    constexpr int SD = Order::stress_dofs;
    {
      std::vector<Eigen::Vector3d> forces = report.contact_forces;
      forces.insert(forces.end(), report.held_forces.begin(), report.held_forces.end());
      std::vector<Index> walls;
      for (const NodeContact& c : contacts_) walls.push_back(c.wall);
      for (const HeldNode& h : held_) walls.push_back(h.wall);
      report.wall_forces = sum_per_wall(forces, walls);
    }
    for (NodeContact& c : contacts_)
      c.gap += c.normal.dot(du.segment<3>(3 * c.node) - c.wall_displacement);
    accumulate_plastic_strain(midpoint ? mid : space_, midpoint ? start : state_, sp, sol);
    for (Index e = 0; e < space_.num_elements(); ++e)
      state_.stress[static_cast<std::size_t>(e)] = sol.x.segment<SD>(e * sp.layout.block_variables);
    if (step.inertia)
      state_.velocity = (du / step.dt - (1 - step.theta2) * state_.velocity) / step.theta2;
    if (objective_) {
      if (midpoint) {
        rotate_stresses(node_rotations(mid, du, 0.5), state_.stress);
      } else {
        rotate_stresses(node_rotations(space_, du, 1.0), state_.stress);
      }
    }
    space_.displace(du);
    displacement_ += du;
    last_solution_ = std::move(sol);
    last_layout_ = sp.layout;
    report.advanced = true;
    return report;
  }

  /// Restores the accumulated history of a checkpointed run (sizes as returned by
  /// displacement(), plastic_strain(), equivalent_plastic_strain(); empty plastic vectors mean
  /// none accumulated yet). Geometry (space().nodes) and state() are restored directly.
  void restore_history(
      Vector displacement,
      std::vector<Eigen::Matrix<double, Order::stress_dofs, 1>> plastic_strain,
      std::vector<Eigen::Matrix<double, Order::stress_nodes, 1>> equivalent_plastic_strain) {
    const auto ne = static_cast<std::size_t>(space_.num_elements());
    if (displacement.size() != space_.num_dofs() || !displacement.allFinite())
      detail::throw_invalid("restore_history: displacement size", displacement.size(),
                            detail::concat(space_.num_dofs(), " finite values"));
    if (plastic_strain.size() != equivalent_plastic_strain.size() ||
        (!plastic_strain.empty() && plastic_strain.size() != ne))
      detail::throw_invalid("restore_history: plastic strain elements", plastic_strain.size(),
                            detail::concat("0 or ", ne, " (equal for both plastic fields)"));
    displacement_ = std::move(displacement);
    plastic_strain_ = std::move(plastic_strain);
    equivalent_plastic_strain_ = std::move(equivalent_plastic_strain);
  }

  /// Nodal forces [N] of body force + load_factor * surface loads on configuration `geometry`
  /// (dead loads keep the forces integrated when they were added).
  Vector forces_on(const FeSpace<Order>& geometry, double load_factor) const {
    Vector f = body_force_.isZero() ? Vector(Vector::Zero(geometry.num_dofs()))
                                    : assemble_body_force(geometry, body_force_);
    if (dead_.size()) f += load_factor * dead_;
    for (const SurfaceLoad& l : followers_) f += load_factor * assemble_surface_load(geometry, l);
    for (const FollowerCouple& c : couples_) f += load_factor * assemble_follower_couple(geometry, c);
    return f;
  }

  /// The last solved step's solution and layout (duals of the cone rows are plastic multipliers).
  /// @{
  const Solution& last_solution() const { return last_solution_; }
  const StepLayout& last_layout() const { return last_layout_; }
  /// @}

  /// Accumulated plastic strain per element (stress_dofs: node-major Voigt, engineering shear)
  /// [-], from the yield cones' duals: the step's stationarity in sigma reads
  /// C (sigma - sigma_n) = B du + H' z, so the plastic part of the node's strain increment is
  /// -H' z divided by the node's weight (volume / stress nodes). For Bingham it includes the
  /// viscous strain.
  const std::vector<Eigen::Matrix<double, Order::stress_dofs, 1>>& plastic_strain() const {
    return plastic_strain_;
  }
  /// Accumulated equivalent plastic strain per element and stress node (sum over steps of
  /// sqrt(2/3 de:de) with de the tensor plastic strain increment) [-].
  const std::vector<Eigen::Matrix<double, Order::stress_nodes, 1>>& equivalent_plastic_strain()
      const {
    return equivalent_plastic_strain_;
  }

 private:
  /// The solves of one step on the current contacts (a Start step's one pass, a Midpoint step's
  /// predictor and correctors); false if a pass was not solved. `mid` and `start` are the
  /// accepted pass's geometry and start state (Midpoint only).
  bool solve_passes(const StepSettings& step, double load_factor, const Settings& ipm,
                    StepReport& report, StepProblem& sp, Solution& sol, FeSpace<Order>& mid,
                    StepState<Order>& start) {
    const bool midpoint = step.geometry == StepGeometry::Midpoint;
    const DirichletConditions bc = step_conditions();
    report.corrector_passes = 0;
    report.corrector_change = 0;
    const double theta1 = step.inertia ? step.theta1 : 1.0;
    sp = build_step_problem(space_, material_, density_, state_, bc,
                            external_forces(load_factor), step);
    append_contact_blocks(sp, bc, contacts_, theta1);
    if (!solve_pass(sp, bc, ipm, report, sol)) return false;
    // Midpoint correctors: the step rebuilt on x_n + du/2 (B, volumes, loads) with sigma_n
    // turned into the midpoint frame, du from the previous pass.
    if (midpoint) {
      step.validate();
      // The passes solve the fixed point du = Phi(du) (Phi: the step built on x_n + du/2 with
      // sigma_n turned by du's half rotation). With corrector_acceleration = m > 0 the next
      // guess is Anderson's mixture of the last m + 1 passes: the combination of their outputs
      // whose residuals Phi(x) - x combine to the least-squares smallest one. The accepted du
      // is always a pass's own output, so state and solution stay one solve's.
      Vector guess = report.displacement_increment;
      Vector residual_previous, output_previous;
      std::vector<Vector> residual_changes, output_changes;
      for (int pass = 0; pass < step.corrector_passes; ++pass) {
        mid = space_;
        mid.displace(0.5 * guess);
        start = state_;
        if (objective_) rotate_stresses(node_rotations(mid, guess, 0.5), start.stress);
        sp = build_step_problem(mid, material_, density_, start, bc,
                                forces_on(mid, load_factor), step);
        append_contact_blocks(sp, bc, contacts_, theta1);
        if (!solve_pass(sp, bc, ipm, report, sol)) return false;
        ++report.corrector_passes;
        const Vector& output = report.displacement_increment;
        const Vector residual = output - guess;
        const double scale = output.cwiseAbs().maxCoeff();
        report.corrector_change = scale > 0 ? residual.cwiseAbs().maxCoeff() / scale : 0;
        if (report.corrector_change <= step.corrector_tolerance) break;
        guess = output;
        if (step.corrector_acceleration > 0) {
          if (pass > 0) {
            residual_changes.push_back(residual - residual_previous);
            output_changes.push_back(output - output_previous);
            if (static_cast<int>(residual_changes.size()) > step.corrector_acceleration) {
              residual_changes.erase(residual_changes.begin());
              output_changes.erase(output_changes.begin());
            }
            const Index m = static_cast<Index>(residual_changes.size());
            Matrix dr(residual.size(), m);
            for (Index j = 0; j < m; ++j) dr.col(j) = residual_changes[static_cast<std::size_t>(j)];
            const Vector gamma = dr.colPivHouseholderQr().solve(residual);
            if (gamma.allFinite())
              for (Index j = 0; j < m; ++j)
                guess -= gamma[j] * output_changes[static_cast<std::size_t>(j)];
          }
          residual_previous = residual;
          output_previous = output;
        }
      }
    }
    return true;
  }

  /// Coulomb friction's fixed point: sets every Coulomb candidate's slip estimate to the slip
  /// of the step just solved (report's du, relative to the wall, tangential part) and returns
  /// whether any changed by more than the tolerance and a pass is left (solve again).
  bool update_slips(StepReport& report) {
    const Vector& du = report.displacement_increment;
    double change = 0, scale = du.size() ? du.cwiseAbs().maxCoeff() : 0.0;
    bool any = false;
    for (NodeContact& c : contacts_) {
      if (c.kind != ContactKind::Coulomb) continue;
      any = true;
      const Eigen::Vector3d rel = du.segment<3>(3 * c.node) - c.wall_displacement;
      const double slip = (rel - c.normal.dot(rel) * c.normal).norm();
      change = std::max(change, std::abs(slip - c.slip));
      scale = std::max(scale, slip);
      c.slip = slip;
    }
    report.friction_change = change;
    // The floor, friction_floor_ of the body's extent: at rest du is the solver's noise, which
    // no relative test can settle.
    const double extent = space_.num_nodes() > 0 ? (space_.nodes.colwise().maxCoeff() -
                                                    space_.nodes.colwise().minCoeff()).norm()
                                                 : 0.0;
    if (!any || change <= friction_tolerance_ * scale + friction_floor_ * extent ||
        report.friction_passes >= friction_max_passes_)
      return false;
    ++report.friction_passes;
    return true;
  }

  /// Moves the held nodes whose wall pulled them in the step just solved (force on the wall
  /// along +n above release_tolerance_ times the largest held force) to the candidates, as
  /// NoSlip ones with their gap; returns whether any moved (the step is then solved again).
  bool release_pulling(StepReport& report) {
    double scale = 0;
    for (const Eigen::Vector3d& f : report.held_forces) scale = std::max(scale, f.norm());
    std::vector<HeldNode> kept;
    bool any = false;
    for (std::size_t i = 0; i < held_.size(); ++i) {
      const HeldNode& h = held_[i];
      if (report.held_forces[i].dot(h.normal) > release_tolerance_ * scale) {
        NodeContact c{h.node, h.normal, h.gap, ContactKind::NoSlip, h.wall};
        c.wall_displacement = h.displacement;
        contacts_.push_back(c);
        report.released_nodes.push_back(h.node);
        any = true;
      } else {
        kept.push_back(h);
      }
    }
    held_ = std::move(kept);
    return any;
  }

  /// Solves one pass; on success stores its du in the report and adds its iterations/times.
  bool solve_pass(const StepProblem& sp, const DirichletConditions& bc, const Settings& ipm,
                  StepReport& report, Solution& sol) {
    {
      InteriorPointSolver<Backend> solver(sp.problem, ipm);
      sol = solver.solve();
    }
    report.kkt_fallbacks += sol.info.kkt_fallbacks;
    const int iterations = report.info.iterations + sol.info.iterations;
    const double solve_time = report.info.solve_time_s + sol.info.solve_time_s;
    report.info = sol.info;
    report.info.iterations = iterations;
    report.info.solve_time_s = solve_time;
    if (sol.info.status != Status::Solved && sol.info.status != Status::AlmostSolved)
      return false;
    report.displacement_increment = step_displacement(sp.layout, bc, sol.z);
    return true;
  }

  /// Adds the plastic strain of the solved step (problem sp built on `geometry` from `start`).
  void accumulate_plastic_strain(const FeSpace<Order>& geometry, const StepState<Order>& start,
                                 const StepProblem& sp, const Solution& sol) {
    constexpr int SN = Order::stress_nodes, NR = Yield::rows, NX = Yield::extra;
    const Index ne = space_.num_elements();
    if (plastic_strain_.size() != static_cast<std::size_t>(ne)) {
      plastic_strain_.assign(static_cast<std::size_t>(ne),
                             Eigen::Matrix<double, Order::stress_dofs, 1>::Zero());
      equivalent_plastic_strain_.assign(static_cast<std::size_t>(ne),
                                        Eigen::Matrix<double, SN, 1>::Zero());
    }
    if constexpr (NR > 0) {
      Eigen::Matrix<double, NR, 6> Hs;
      Eigen::Matrix<double, NR, NX> Hx;
      Eigen::Matrix<double, NR, 1> d;
      NodeContext ctx;
      for (Index e = 0; e < ne; ++e) {
        ctx.weight = geometry.element_volume(e) / SN;
        for (int v = 0; v < SN; ++v) {
          ctx.sigma_previous = start.stress[static_cast<std::size_t>(e)].template segment<6>(6 * v);
          material_.node_map(ctx, Hs, Hx, d);
          const Index row0 = sp.layout.equilibrium_rows + (e * SN + v) * NR;
          const Eigen::Matrix<double, 6, 1> de =
              -(Hs.transpose() * sol.z.template segment<NR>(row0)) / ctx.weight;
          plastic_strain_[static_cast<std::size_t>(e)].template segment<6>(6 * v) += de;
          const double dd = de.template head<3>().squaredNorm() +
                            0.5 * de.template tail<3>().squaredNorm();
          equivalent_plastic_strain_[static_cast<std::size_t>(e)][v] += std::sqrt(2.0 / 3.0 * dd);
        }
      }
    }
  }

  /// One rotation per stress node, per element.
  using NodeRotations = std::vector<std::array<Eigen::Matrix3d, Order::stress_nodes>>;

  /// The Hughes-Winget rotation of du to the power `fraction` (1: the whole step, 1/2: to or
  /// from the midpoint) at every stress node, W the skew part of du's gradient on configuration
  /// `geometry`.
  NodeRotations node_rotations(const FeSpace<Order>& geometry, const Vector& du,
                               double fraction) const {
    constexpr int N = Order::displacement_nodes, SN = Order::stress_nodes;
    NodeRotations rotations(static_cast<std::size_t>(geometry.num_elements()));
    for (Index e = 0; e < geometry.num_elements(); ++e) {
      const auto& nodes = geometry.elements[static_cast<std::size_t>(e)];
      Eigen::Matrix<double, N, 3> U;
      for (int a = 0; a < N; ++a) U.row(a) = du.segment<3>(3 * nodes[a]).transpose();
      auto& r = rotations[static_cast<std::size_t>(e)];
      geometry.with_geometry(e, [&](const auto& g) {
        for (int v = 0; v < SN; ++v) {
          // grad(du)_{ij} = d du_i / d x_j at the stress node
          const Eigen::Matrix3d grad =
              U.transpose() * displacement_gradients<Order>(g, Order::StressShape::node(v));
          r[static_cast<std::size_t>(v)] =
              detail::cayley_rotation(0.5 * (grad - grad.transpose()), fraction);
        }
      });
    }
    return rotations;
  }

  /// sigma -> R sigma R' at every stress node.
  template <class Stresses>
  static void rotate_stresses(const NodeRotations& rotations, Stresses& stress) {
    for (std::size_t e = 0; e < rotations.size(); ++e) {
      auto& s = stress[e];
      for (int v = 0; v < Order::stress_nodes; ++v) {
        const Eigen::Matrix3d& R = rotations[e][static_cast<std::size_t>(v)];
        const Eigen::Matrix3d t = detail::voigt_to_tensor(s.template segment<6>(6 * v));
        s.template segment<6>(6 * v) = detail::tensor_to_voigt(R * t * R.transpose());
      }
    }
  }

  FeSpace<Order> space_;
  Yield material_;
  double density_;
  DirichletConditions dirichlet_;
  StepState<Order> state_;
  Vector displacement_;
  Eigen::Vector3d body_force_;
  Vector dead_;
  std::vector<SurfaceLoad> followers_;
  std::vector<FollowerCouple> couples_;
  bool objective_ = true;
  Solution last_solution_;
  StepLayout last_layout_;
  std::vector<NodeContact> contacts_;
  std::vector<HeldNode> held_;
  bool release_pulling_ = true;
  double friction_tolerance_ = 1e-7;
  double friction_floor_ = 1e-10;
  int friction_max_passes_ = 30;
  double release_tolerance_ = 1e-6;
  std::vector<Eigen::Matrix<double, Order::stress_dofs, 1>> plastic_strain_;
  std::vector<Eigen::Matrix<double, Order::stress_nodes, 1>> equivalent_plastic_strain_;
};

}  // namespace coneflow
