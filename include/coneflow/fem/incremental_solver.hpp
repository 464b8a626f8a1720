#pragma once
/// @file
/// A body advanced step by step with the Hellinger-Reissner step problem: loads, solve, velocity
/// and stress updates, objective stress rotation, updated geometry.

#include <array>
#include <cmath>
#include <utility>
#include <vector>

#include <Eigen/Geometry>

#include "coneflow/conic/interior_point.hpp"
#include "coneflow/core/error.hpp"
#include "coneflow/fem/loads.hpp"
#include "coneflow/fem/step_problem.hpp"
#include "coneflow/fem/strain_displacement.hpp"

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
  Info info;
  Vector displacement_increment;
  bool advanced = false;
  /// Solves (passes) of this step in which the interior-point method left the condensed
  /// Newton-system path for the generic one (Info::kkt_fallbacks; KktMethod::Automatic).
  int kkt_fallbacks = 0;
  /// Midpoint steps: corrector passes solved, and the last pass's largest change of du over
  /// du's largest entry (StepSettings::corrector_tolerance) [-]; 0 for a Start step.
  int corrector_passes = 0;
  double corrector_change = 0;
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
  IncrementalSolver(FeSpace<Order> space, Yield material, double density = 0)
      : space_(std::move(space)), material_(std::move(material)), density_(density),
        dirichlet_(space_.num_dofs()),
        state_(StepState<Order>::zero(space_.num_elements(), space_.num_dofs())),
        displacement_(Vector::Zero(space_.num_dofs())),
        body_force_(Eigen::Vector3d::Zero()) {}

  FeSpace<Order>& space() { return space_; }
  const FeSpace<Order>& space() const { return space_; }
  StepState<Order>& state() { return state_; }
  const StepState<Order>& state() const { return state_; }
  DirichletConditions& dirichlet() { return dirichlet_; }
  const Yield& material() const { return material_; }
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
  /// Toggles the objective (Hughes-Winget) stress rotation.
  void set_objective_stress_update(bool on) { objective_ = on; }

  /// External nodal forces of the coming step on the current geometry [N]: body force +
  /// load_factor * surface loads.
  Vector external_forces(double load_factor) const { return forces_on(space_, load_factor); }

  /// Builds the coming step's conic problem on the current geometry (for export or an external
  /// solver; a Midpoint step's predictor).
  StepProblem build(const StepSettings& step, double load_factor) const {
    return build_step_problem(space_, material_, density_, state_, dirichlet_,
                              external_forces(load_factor), step);
  }

  /// Advances one step at `load_factor` on the surface loads. The state is changed only if the
  /// step problem is solved (Solved or AlmostSolved; every pass of a Midpoint step); otherwise
  /// the report tells why. The report's info is the last pass's, its iterations and times the
  /// sums over the passes.
  StepReport step(const StepSettings& step, double load_factor = 1,
                  const Settings& ipm = Settings{}) {
    StepReport report;
    const bool midpoint = step.geometry == StepGeometry::Midpoint;
    StepProblem sp = build(step, load_factor);
    Solution sol;
    if (!solve_pass(sp, ipm, report, sol)) return report;
    // Midpoint correctors: the step rebuilt on x_n + du/2 (B, volumes, loads) with sigma_n
    // turned into the midpoint frame, du from the previous pass.
    FeSpace<Order> mid;
    StepState<Order> start;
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
        sp = build_step_problem(mid, material_, density_, start, dirichlet_,
                                forces_on(mid, load_factor), step);
        if (!solve_pass(sp, ipm, report, sol)) return report;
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
    const Vector& du = report.displacement_increment;
    constexpr int SD = Order::stress_dofs;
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
  const Solution& last_solution() const { return last_solution_; }
  const StepLayout& last_layout() const { return last_layout_; }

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
  /// Solves one pass; on success stores its du in the report and adds its iterations/times.
  bool solve_pass(const StepProblem& sp, const Settings& ipm, StepReport& report, Solution& sol) {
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
    report.displacement_increment = step_displacement(sp.layout, dirichlet_, sol.z);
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
  std::vector<Eigen::Matrix<double, Order::stress_dofs, 1>> plastic_strain_;
  std::vector<Eigen::Matrix<double, Order::stress_nodes, 1>> equivalent_plastic_strain_;
};

}  // namespace coneflow
