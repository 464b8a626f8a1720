// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Rigid walls and bodies of a PFEM simulation (planes, or any RigidShape: a box, a cylinder,
/// a triangulated surface), at rest or translated with a prescribed motion:
/// which nodes of the current mesh are contact candidates of the coming step (chosen from
/// geometry and motion, never by node number, so the same walls apply to every new mesh), the
/// nodes a no-slip wall holds, the check for a node that crossed a wall anyway, and the
/// projection of free particles back onto the admissible side. The contact itself is solved in
/// the step problem (fem/contact.hpp). Every function taking a `time` evaluates the walls at
/// that time (RigidWall::motion); the default 0 is the walls as given.

#include <algorithm>
#include <cmath>
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "coneflow/core/error.hpp"
#include "coneflow/core/types.hpp"
#include "coneflow/fem/contact.hpp"
#include "coneflow/fem/fe_space.hpp"
#include "coneflow/mesh/rigid_shape.hpp"

namespace coneflow {

/// What a wall does to the material touching it (fem/contact.hpp's ContactKind).
enum class WallKind {
  Frictionless,  ///< unilateral normal contact, tangential motion free
  NoSlip,        ///< a node in contact is held: no slip, no penetration, lift-off allowed
  /// Unilateral contact with Coulomb friction |t| <= mu p, mu = RigidWall::friction > 0
  /// (tan of the wall friction angle delta): stick and slip from the step problem.
  Coulomb,
  /// Bilateral and frictionless (a symmetry plane, the paper's "fixed in y" faces): a node on
  /// the plane keeps its normal displacement zero (its normal component prescribed, so the
  /// normal must be a coordinate axis), tangential motion is free and it never leaves the
  /// plane. Nodes approaching it are frictionless candidates. The Simulation applies the
  /// prescription (pfem/simulation.hpp); wall_contacts() treats the kind as Frictionless.
  ///
  /// Why a bilateral kind next to Frictionless: the unilateral condition is imposed node by
  /// node with a pressure p >= 0 at each P2 node, and the consistent nodal forces of a pressure
  /// that varies along a face (the geostatic K0 pressure on a side wall) are negative at some
  /// vertices of quadratic triangles, so such a wall cannot hold that pressure exactly: the
  /// vertices creep off by a fraction of the elastic displacement. A roller prescribes the
  /// normal displacement itself and carries any nodal force.
  Roller,
};

/// A rigid plane or body, at rest or translated by a prescribed motion. Without a `shape` it
/// is the plane through `point` with unit `normal`: the material stays on the side `normal`
/// points to, gap(x, t) = normal.(x - point - motion(t)) >= 0. With a `shape` (BoxShape,
/// CylinderShape, SurfaceShape, given in its position at t = 0) the material stays outside the
/// body, gap(x, t) = shape->closest(x - motion(t)).gap, and each node gets the outward normal
/// of its nearest body point (contact_point); `normal` is then unused and `point` is only the
/// reference point of the body's moment. `name` is for reports.
///
/// Each step linearises the body's surface at a candidate's nearest point at the step's start
/// (fem/contact.hpp's NodeContact is a plane per node), so a node sliding round a curved body
/// or an edge gets the new normal at the next step; the post-step check (penetrations) uses the
/// exact gap, so a node that the linearisation lets in is added and the step redone.
struct RigidWall {
  Eigen::Vector3d point = Eigen::Vector3d::Zero();   ///< a point of the plane at t = 0 [m]
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ(); ///< unit normal, from the wall into the body
  WallKind kind = WallKind::Frictionless;  ///< what it does to the nodes that reach it
  std::string name;                        ///< for reports and messages
  /// WallKind::Coulomb: the friction coefficient mu = tan(delta) > 0 [-].
  double friction = 0;
  /// The wall's displacement at time t from its position at t = 0 [m] (displacement control;
  /// empty: at rest). A pure function of t, so a resumed run places the wall exactly; a step
  /// from t to t + dt moves it by motion(t + dt) - motion(t) (a translation: the contact's gap
  /// and slip are relative to it, held nodes move with it). See constant_velocity() and
  /// piecewise_linear_motion().
  std::function<Eigen::Vector3d(double)> motion;
  /// The body's shape at t = 0 (empty: the plane of point and normal). Shared, immutable.
  std::shared_ptr<const RigidShape> shape;

  /// The wall's displacement at time t [m] (zero without a motion).
  Eigen::Vector3d displacement(double t) const {
    return motion ? Eigen::Vector3d(motion(t)) : Eigen::Vector3d::Zero();
  }
  /// Its displacement over the step [t, t + dt] [m].
  Eigen::Vector3d step_displacement(double t, double dt) const {
    return motion ? Eigen::Vector3d(motion(t + dt) - motion(t)) : Eigen::Vector3d::Zero();
  }
  /// The point of the plane at time t [m].
  Eigen::Vector3d point_at(double t) const { return point + displacement(t); }

  /// The nearest point of the wall or body to x at time t [m], its unit normal into the
  /// material and the signed gap of x, positive on the material's side [m].
  SurfacePoint contact_point(const Eigen::Vector3d& x, double t = 0) const {
    if (!shape) {
      SurfacePoint s;
      s.gap = normal.dot(x - point_at(t));
      s.normal = normal;
      s.point = x - s.gap * normal;
      return s;
    }
    const Eigen::Vector3d d = displacement(t);
    SurfacePoint s = shape->closest(x - d);
    s.point += d;
    return s;
  }

  /// Signed distance of x from the wall at time t, positive on the material's side [m].
  double gap(const Eigen::Vector3d& x, double t = 0) const {
    return shape ? contact_point(x, t).gap : normal.dot(x - point_at(t));
  }

  /// Throws Error for a non-finite point, a zero or non-finite normal, or a normal that is not
  /// of unit length (to 1e-9: normalise it first, the gaps are distances).
  void validate() const {
    const std::string at = detail::concat("RigidWall '", name, "'");
    if (!point.allFinite())
      throw Error(detail::concat(at, ".point = (", point.transpose(), ") is invalid: finite [m]"));
    if (!normal.allFinite() || normal.norm() == 0)
      throw Error(detail::concat(at, ".normal = (", normal.transpose(),
                                 ") is invalid: a finite non-zero unit vector"));
    if (!(std::abs(normal.norm() - 1) <= 1e-9))
      detail::throw_invalid(at + ".normal norm", normal.norm(),
                            "1 to 1e-9 (pass normal.normalized())");
    if (kind == WallKind::Coulomb && !(friction > 0 && std::isfinite(friction)))
      detail::throw_invalid(at + ".friction", friction,
                            "finite and > 0 for a Coulomb wall (mu = tan(delta); 0: Frictionless)");
    if (kind == WallKind::Roller && shape)
      throw Error(detail::concat(at, " is a Roller with a shape: rollers are coordinate planes"));
    if (kind == WallKind::Roller && motion)
      throw Error(detail::concat(at, " is a Roller with a motion: rollers stay at rest"));
    if (motion && !displacement(0).allFinite())
      throw Error(detail::concat(at, ".motion(0) = (", displacement(0).transpose(),
                                 ") is invalid: finite [m]"));
  }
};

/// A plane wall at rest named `name`, through `point` [m], with `normal` (normalised here) pointing
/// from the wall into the body, of `kind`, with Coulomb friction coefficient `friction` (read for
/// WallKind::Coulomb only). Set `motion` or `shape` on the result for other walls.
inline RigidWall plane_wall(std::string name, const Eigen::Vector3d& point,
                            const Eigen::Vector3d& normal, WallKind kind, double friction = 0) {
  RigidWall w;
  w.name = std::move(name);
  w.point = point;
  w.normal = normal.normalized();
  w.kind = kind;
  w.friction = friction;
  return w;
}

/// A motion at constant velocity `v` [m/s]: displacement v t.
inline std::function<Eigen::Vector3d(double)> constant_velocity(const Eigen::Vector3d& v) {
  if (!v.allFinite())
    throw Error(detail::concat("constant_velocity: v = (", v.transpose(), ") is invalid: finite [m/s]"));
  return [v](double t) { return Eigen::Vector3d(v * t); };
}

/// A piecewise-linear displacement table: `times` strictly increasing [s], `displacements` of
/// the same length [m]; linear between the entries, constant before the first and after the
/// last (the wall stops). Throws Error for an empty, unsorted or non-finite table.
inline std::function<Eigen::Vector3d(double)> piecewise_linear_motion(
    std::vector<double> times, std::vector<Eigen::Vector3d> displacements) {
  if (times.empty() || times.size() != displacements.size())
    throw Error(detail::concat("piecewise_linear_motion: ", times.size(), " times for ",
                               displacements.size(), " displacements: equal and >= 1"));
  for (std::size_t i = 0; i < times.size(); ++i) {
    if (!std::isfinite(times[i]) || !displacements[i].allFinite())
      throw Error(detail::concat("piecewise_linear_motion: entry ", i, " is not finite"));
    if (i > 0 && !(times[i] > times[i - 1]))
      detail::throw_invalid(detail::concat("piecewise_linear_motion: times[", i, "]"), times[i],
                            detail::concat("> times[", i - 1, "] = ", times[i - 1]));
  }
  return [ts = std::move(times), d = std::move(displacements)](double t) {
    if (t <= ts.front()) return d.front();
    if (t >= ts.back()) return d.back();
    const std::size_t i =
        static_cast<std::size_t>(std::upper_bound(ts.begin(), ts.end(), t) - ts.begin());
    const double s = (t - ts[i - 1]) / (ts[i] - ts[i - 1]);
    return Eigen::Vector3d((1 - s) * d[i - 1] + s * d[i]);
  };
}

/// How wall_contacts() chooses the candidates and the held nodes.
struct WallContactSettings {
  /// Factor on the node's expected motion in the step, |v| dt + 1/2 a dt^2: a node within that
  /// many expected motions of a wall is a candidate. > 0.
  double safety = 2;
  /// The body's largest acceleration a [m/s^2] in the expected motion (|g| for gravity-driven
  /// flow), >= 0.
  double acceleration = 0;
  /// A node within this fraction of its element size h of a wall is a candidate whatever its
  /// velocity (a node at rest next to a wall can be pushed onto it). h is the longest edge of
  /// the elements around the node. >= 0.
  double size_fraction = 0.5;
  /// A node of a no-slip wall with |gap| <= contact_tolerance * h is in contact: held. >= 0.
  double contact_tolerance = 1e-6;

  /// Throws Error naming the first field outside its allowed range.
  void validate() const {
    if (!(safety > 0 && std::isfinite(safety)))
      detail::throw_invalid("WallContactSettings.safety", safety, "finite and > 0");
    if (!(acceleration >= 0 && std::isfinite(acceleration)))
      detail::throw_invalid("WallContactSettings.acceleration", acceleration, "finite and >= 0 [m/s^2]");
    if (!(size_fraction >= 0 && std::isfinite(size_fraction)))
      detail::throw_invalid("WallContactSettings.size_fraction", size_fraction, "finite and >= 0");
    if (!(contact_tolerance >= 0 && contact_tolerance < 1))
      detail::throw_invalid("WallContactSettings.contact_tolerance", contact_tolerance, "in [0, 1)");
  }
};

/// The walls' contacts for one step: unilateral candidates (IncrementalSolver::set_contacts'
/// first list) and nodes held by no-slip walls (its second list, Dirichlet du = 0). A held
/// node has no candidate entries: its three components are prescribed.
struct WallContacts {
  std::vector<NodeContact> contacts;  ///< unilateral candidates
  std::vector<HeldNode> held;         ///< nodes held by no-slip walls
};

/// The longest edge of the elements around each displacement node (num_nodes) [m]: the local
/// element size of the candidates' size floor.
template <class Order>
Vector node_element_sizes(const FeSpace<Order>& space) {
  Vector h = Vector::Zero(space.num_nodes());
  for (Index e = 0; e < space.num_elements(); ++e) {
    const TetVertices x = space.element_vertices(e);
    double longest = 0;
    for (int i = 0; i < 4; ++i)
      for (int j = i + 1; j < 4; ++j) longest = std::max(longest, (x.row(i) - x.row(j)).norm());
    for (Index a : space.elements[static_cast<std::size_t>(e)]) h[a] = std::max(h[a], longest);
  }
  return h;
}

namespace detail {
inline void validate_walls(const std::vector<RigidWall>& walls) {
  for (const RigidWall& w : walls) w.validate();
}
inline ContactKind contact_kind(WallKind kind) {
  return kind == WallKind::NoSlip    ? ContactKind::NoSlip
         : kind == WallKind::Coulomb ? ContactKind::Coulomb
                                     : ContactKind::Frictionless;
}
/// The candidate of node `a` at x (velocity v, empty for at rest) of wall `w` for the step
/// [time, time + dt], `at` = wall.contact_point(x, time): its gap and the normal of its nearest
/// wall point at `time`, the wall's step displacement, and for Coulomb the
/// friction and the slip estimate |(v - v_wall)_t| dt (the motion relative to the wall over the
/// step if the velocities stayed).
inline NodeContact wall_candidate(Index a, const Eigen::Vector3d& v,
                                  const RigidWall& wall, Index w, double time, double dt,
                                  const SurfacePoint& at) {
  NodeContact c{a, at.normal, at.gap, contact_kind(wall.kind), w};
  c.wall_displacement = wall.step_displacement(time, dt);
  if (wall.kind == WallKind::Coulomb) {
    c.friction = wall.friction;
    const Eigen::Vector3d rel = v * dt - c.wall_displacement;
    c.slip = (rel - at.normal.dot(rel) * at.normal).norm();
  }
  return c;
}
}  // namespace detail

/// The contacts of the coming step on the current geometry of `space`, its nodal `velocity`
/// (num_dofs, or empty for a body at rest) [m/s] and the step `dt` [s]. Node a is a candidate
/// of wall w when
///
///     gap_w(x_a, time) <= safety (|v_a| dt + 1/2 acceleration dt^2 + |w|) + size_fraction h_a
///
/// (h_a: node_element_sizes, w the wall's displacement over [time, time + dt]), a test on
/// geometry and motion only: a node that could reach the
/// wall within the step is in the list, a far one is not, whatever the numbering. A node that
/// already crossed (gap < 0) is a candidate too: the step puts it back on the wall. On a no-slip
/// wall a node with |gap| <= contact_tolerance h_a is held instead (HeldNode, all components
/// prescribed), and then takes no candidate entry of any wall; a held node that its wall pulls
/// is released within the step by IncrementalSolver. `walls[i]` is wall index i of the
/// NodeContacts and of StepReport::wall_forces.
template <class Order>
WallContacts wall_contacts(const FeSpace<Order>& space, const Vector& velocity, double dt,
                           const std::vector<RigidWall>& walls,
                           const WallContactSettings& settings = WallContactSettings{},
                           double time = 0) {
  settings.validate();
  detail::validate_walls(walls);
  if (!(dt > 0 && std::isfinite(dt))) detail::throw_invalid("wall_contacts: dt", dt, "finite and > 0 [s]");
  const Index nn = space.num_nodes();
  if (velocity.size() != 0 && velocity.size() != space.num_dofs())
    throw Error(detail::concat("wall_contacts: velocity has ", velocity.size(),
                               " entries: it needs 0 (at rest) or ", space.num_dofs()));
  if (velocity.size() != 0 && !velocity.allFinite())
    throw Error("wall_contacts: velocity has a non-finite entry");
  const Vector h = node_element_sizes(space);
  std::vector<Eigen::Vector3d> advance;
  for (const RigidWall& wall : walls) advance.push_back(wall.step_displacement(time, dt));
  WallContacts out;
  for (Index a = 0; a < nn; ++a) {
    const Eigen::Vector3d x = space.nodes.row(a).transpose();
    const Eigen::Vector3d v =
        velocity.size() ? Eigen::Vector3d(velocity.segment<3>(3 * a)) : Eigen::Vector3d::Zero();
    const double motion = v.norm() * dt + 0.5 * settings.acceleration * dt * dt;
    const std::size_t first = out.contacts.size();
    bool held = false;
    for (std::size_t w = 0; w < walls.size() && !held; ++w) {
      const RigidWall& wall = walls[w];
      const SurfacePoint at = wall.contact_point(x, time);
      const double g = at.gap;
      const double reach = settings.safety * (motion + advance[w].norm()) +
                           settings.size_fraction * h[a];
      if (wall.kind == WallKind::NoSlip && std::abs(g) <= settings.contact_tolerance * h[a]) {
        out.held.push_back(HeldNode{a, at.normal, static_cast<Index>(w), g, advance[w]});
        held = true;
      } else if (g <= reach) {
        out.contacts.push_back(
            detail::wall_candidate(a, v, wall, static_cast<Index>(w), time, dt, at));
      }
    }
    if (held) out.contacts.resize(first);  // prescribed components take no contact pressure
  }
  return out;
}

/// The deepest crossing of a wall: `depth` = -gap > 0 of point `point` below wall `wall`, or
/// depth 0 and point = wall = -1 when every point is on the admissible side of every wall.
struct WallPenetration {
  double depth = 0;  ///< [m]
  Index point = -1;  ///< the point's row, -1 if none crossed
  Index wall = -1;   ///< the wall crossed, -1 if none
};

/// The deepest crossing of `walls` by `points` (rows [m]): after a step the simulation checks
/// its nodes with it and redoes the step with the crossing nodes added (add_candidates).
inline WallPenetration max_penetration(const Eigen::Matrix<double, Eigen::Dynamic, 3>& points,
                                       const std::vector<RigidWall>& walls, double time = 0) {
  detail::validate_walls(walls);
  WallPenetration worst;
  for (Index i = 0; i < static_cast<Index>(points.rows()); ++i)
    for (std::size_t w = 0; w < walls.size(); ++w) {
      const double depth = -walls[w].gap(points.row(i).transpose(), time);
      if (depth > worst.depth) worst = WallPenetration{depth, i, static_cast<Index>(w)};
    }
  return worst;
}

/// max_penetration of the space's displacement nodes.
template <class Order>
WallPenetration max_penetration(const FeSpace<Order>& space, const std::vector<RigidWall>& walls,
                                double time = 0) {
  return max_penetration(space.nodes, walls, time);
}

/// Every (point, wall) pair with the point more than `tolerance` [m] below the wall.
inline std::vector<WallPenetration> penetrations(
    const Eigen::Matrix<double, Eigen::Dynamic, 3>& points, const std::vector<RigidWall>& walls,
    double tolerance = 0, double time = 0) {
  detail::validate_walls(walls);
  if (!(tolerance >= 0)) detail::throw_invalid("penetrations: tolerance", tolerance, ">= 0 [m]");
  std::vector<WallPenetration> out;
  for (Index i = 0; i < static_cast<Index>(points.rows()); ++i)
    for (std::size_t w = 0; w < walls.size(); ++w) {
      const double depth = -walls[w].gap(points.row(i).transpose(), time);
      if (depth > tolerance) out.push_back(WallPenetration{depth, i, static_cast<Index>(w)});
    }
  return out;
}

/// Adds the (node, wall) pairs of `crossed` (penetrations() of the step's end positions) to the
/// candidates, with their gaps on `space`, the geometry the step is redone from, at `time`, the
/// step's start (`dt` its length, for a moving wall's advance; `velocity` as for wall_contacts,
/// for a Coulomb wall's slip estimate). Pairs already listed and held nodes are left alone.
/// Returns how many were added (0: nothing to redo).
template <class Order>
Index add_candidates(WallContacts& contacts, const FeSpace<Order>& space,
                     const std::vector<RigidWall>& walls,
                     const std::vector<WallPenetration>& crossed, double time = 0,
                     double dt = 0, const Vector& velocity = Vector()) {
  detail::validate_walls(walls);
  Index added = 0;
  for (const WallPenetration& p : crossed) {
    if (p.point < 0 || p.point >= space.num_nodes())
      detail::throw_invalid("add_candidates: node", p.point, detail::concat("0..", space.num_nodes() - 1));
    if (p.wall < 0 || p.wall >= static_cast<Index>(walls.size()))
      detail::throw_invalid("add_candidates: wall", p.wall, detail::concat("0..", walls.size() - 1));
    const bool listed =
        std::any_of(contacts.contacts.begin(), contacts.contacts.end(),
                    [&](const NodeContact& c) { return c.node == p.point && c.wall == p.wall; }) ||
        std::any_of(contacts.held.begin(), contacts.held.end(),
                    [&](const HeldNode& c) { return c.node == p.point; });
    if (listed) continue;
    const RigidWall& wall = walls[static_cast<std::size_t>(p.wall)];
    const Eigen::Vector3d v = velocity.size() == space.num_dofs()
                                  ? Eigen::Vector3d(velocity.segment<3>(3 * p.point))
                                  : Eigen::Vector3d::Zero();
    const Eigen::Vector3d x = space.nodes.row(p.point).transpose();
    contacts.contacts.push_back(
        detail::wall_candidate(p.point, v, wall, p.wall, time, dt, wall.contact_point(x, time)));
    ++added;
  }
  return added;
}

/// Puts free points (ballistic particles, rows [m]) that crossed a wall (at `time`) back onto it
/// and takes their velocity into the wall away (rows [m/s]), relative to the wall's velocity
/// (its displacement over the last `dt` over dt; 0 or no motion: at rest): the normal component
/// if it points into the wall (Frictionless, Coulomb: no friction on a lone particle), all of
/// it (NoSlip: the particle moves with the wall). A crossed body (RigidWall::shape) puts the point
/// on its nearest surface point, with the normal there. Corners of several walls are handled
/// by repeated projection (for planes the admissible region, an intersection of half-spaces,
/// is convex, so alternating projections converge; at most 50 sweeps).
/// Returns how many points were moved.
inline Index project_onto_walls(Eigen::Matrix<double, Eigen::Dynamic, 3>& points,
                                Eigen::Matrix<double, Eigen::Dynamic, 3>& velocities,
                                const std::vector<RigidWall>& walls, double time = 0,
                                double dt = 0) {
  detail::validate_walls(walls);
  if (velocities.rows() != points.rows())
    throw Error(detail::concat("project_onto_walls: ", velocities.rows(), " velocities for ",
                               points.rows(), " points"));
  std::vector<Eigen::Vector3d> wall_velocity;
  for (const RigidWall& w : walls)
    wall_velocity.push_back(dt > 0 ? Eigen::Vector3d(w.step_displacement(time - dt, dt) / dt)
                                   : Eigen::Vector3d::Zero());
  Index moved = 0;
  for (Index i = 0; i < static_cast<Index>(points.rows()); ++i) {
    Eigen::Vector3d x = points.row(i).transpose(), v = velocities.row(i).transpose();
    bool any = false;
    for (int sweep = 0; sweep < 50; ++sweep) {
      bool crossed = false;
      for (std::size_t k = 0; k < walls.size(); ++k) {
        const RigidWall& w = walls[k];
        const SurfacePoint at = w.contact_point(x, time);
        if (at.gap >= 0) continue;
        crossed = any = true;
        x = at.point;  // x - gap * normal for a plane; the nearest surface point of a body
        const Eigen::Vector3d rel = v - wall_velocity[k];
        if (w.kind == WallKind::NoSlip) {
          v = wall_velocity[k];
        } else if (at.normal.dot(rel) < 0) {
          v -= at.normal.dot(rel) * at.normal;
        }
      }
      if (!crossed) break;
    }
    if (any) {
      points.row(i) = x.transpose();
      velocities.row(i) = v.transpose();
      ++moved;
    }
  }
  return moved;
}

}  // namespace coneflow
