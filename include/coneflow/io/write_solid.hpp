// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// VTU output of a solid body advanced by IncrementalSolver: displacement, velocity, stress
/// (nodal average and element mean), mean stress, sqrt(J2), plastic strain, equivalent plastic
/// strain, yield utilisation and element quality, on the current geometry.

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "coneflow/core/error.hpp"
#include "coneflow/fem/incremental_solver.hpp"
#include "coneflow/io/vtu_writer.hpp"
#include "coneflow/material/stress_invariants.hpp"
#include "coneflow/material/yield_cone.hpp"
#include "coneflow/mesh/mesh_quality.hpp"

namespace coneflow {

/// Largest yield utilisation written to a VTU file [-]. Larger values (a stress beyond a cone's
/// apex within the solver's tolerance, where the model's utilisation is +infinity) are written
/// as this value, so that the file stays finite and a viewer's colour range stays usable; a
/// converged step is <= 1 up to the solver tolerance for the rate-independent models.
inline constexpr double kVtuUtilisationCap = 10.0;

/// Writes the current state of `body` to `path` (.vtu, atomically) on its current (displaced)
/// mesh. P2 spaces are written as quadratic tetrahedra on all P2 nodes, P1 spaces as linear ones.
///
/// Point data (one value per displacement node). Element fields are discontinuous (stress and
/// plastic strain live on each element's stress nodes); a node's value is the element field
/// evaluated at the node with the stress shape functions, in every element that holds the node,
/// then combined over those elements (for viewing only: the solved field is the discontinuous one):
///  - "displacement [m]": total displacement since construction,
///  - "velocity [m/s]": the state's nodal velocity (zero in static analyses),
///  - "stress [Pa]" (symmetric tensor): averaged over the elements,
///  - "plastic strain [-]" (symmetric tensor, tensor shears eps_xy): accumulated, averaged,
///  - "equivalent plastic strain [-]": accumulated sum of sqrt(2/3 de:de), averaged,
///  - "yield utilisation [-]": the material's utilisation(sigma) of the stress at the node, the
///    largest over the elements (0 = no shear, 1 = on the yield surface; for DP sqrt(J2) /
///    (k - alpha I1), for Mohr-Coulomb (l_max - l_min) / (2 c cos phi - (l_max + l_min) sin phi),
///    for Bingham sqrt(J2(sigma)) / tau_y of the total stress, so > 1 where it flows);
/// cell data (one value per element):
///  - "stress [Pa]": mean of the element's stress nodes (the element average of a linear field),
///  - "mean stress [Pa]": I1/3 of that mean (tension positive),
///  - "sqrt(J2) [Pa]": of that mean,
///  - "plastic strain [-]", "equivalent plastic strain [-]": means of the stress nodes' values,
///  - "yield utilisation [-]": the largest of the stress nodes' utilisations (for the convex
///    models the largest anywhere in the element, the stress being linear in it),
///  - "min dihedral angle [deg]": element quality of the current geometry (mesh_quality.hpp).
/// The utilisation fields are omitted for a material without strength (Elastic, Newtonian:
/// yield_cone_has_strength_v, material/yield_cone.hpp) and capped at kVtuUtilisationCap.
/// Plastic strains are zero until the first step (IncrementalSolver accumulates them from the
/// yield cones' duals).
/// `encoding` picks ASCII or appended base64. Throws Error if the body's arrays do not match its
/// space (stress or plastic strain per element, velocity per dof), if a value is not finite (a
/// diverged step should not be drawn as if it were a result) or the file cannot be written.
template <class Order, class Yield, class Backend>
void write_solid(const std::string& path, const IncrementalSolver<Order, Yield, Backend>& body,
                 VtuEncoding encoding = VtuEncoding::Base64Appended) {
  using Voigt = Eigen::Matrix<double, 6, 1>;
  const auto& space = body.space();
  const auto& state = body.state();
  const auto& material = body.material();
  constexpr int N = Order::displacement_nodes, SN = Order::stress_nodes;
  const Index nn = space.num_nodes(), ne = space.num_elements();
  const auto une = static_cast<std::size_t>(ne);

  if (state.stress.size() != une)
    detail::throw_invalid("write_solid: stress elements", state.stress.size(),
                          detail::concat(ne, " (the space's elements)"));
  if (state.velocity.size() != 0 && state.velocity.size() != 3 * nn)
    detail::throw_invalid("write_solid: velocity size", state.velocity.size(),
                          detail::concat("0 or ", 3 * nn, " (3 per node)"));
  if (body.displacement().size() != 3 * nn)
    detail::throw_invalid("write_solid: displacement size", body.displacement().size(),
                          detail::concat(3 * nn, " (3 per node)"));
  const auto& plastic = body.plastic_strain();
  const auto& equivalent = body.equivalent_plastic_strain();
  const bool has_plastic = !plastic.empty();
  if (has_plastic && (plastic.size() != une || equivalent.size() != une))
    detail::throw_invalid("write_solid: plastic strain elements", plastic.size(),
                          detail::concat("0 or ", ne, " (equal for both plastic fields)"));
  constexpr bool has_utilisation = yield_cone_has_strength_v<Yield>;
  auto utilisation = [&](const Voigt& s) {
    const double u = material.utilisation(s);
    return std::isnan(u) ? u : std::min(u, kVtuUtilisationCap);  // NaN reaches write_vtu's check
  };

  VtuField u{"displacement [m]", VtuFieldKind::Vectors, {}};
  VtuField v{"velocity [m/s]", VtuFieldKind::Vectors, {}};
  u.values.assign(body.displacement().data(), body.displacement().data() + 3 * nn);
  if (state.velocity.size() == 3 * nn)
    v.values.assign(state.velocity.data(), state.velocity.data() + 3 * nn);
  else
    v.values.assign(static_cast<std::size_t>(3 * nn), 0.0);

  const auto unn = static_cast<std::size_t>(nn);
  std::vector<double> nodal(6 * unn, 0.0), nodal_ep(6 * unn, 0.0), nodal_eq(unn, 0.0);
  std::vector<double> nodal_util(unn, 0.0);
  std::vector<int> count(unn, 0);
  VtuField cell_stress{"stress [Pa]", VtuFieldKind::SymmetricTensors, {}};
  VtuField cell_mean{"mean stress [Pa]", VtuFieldKind::Scalars, {}};
  VtuField cell_j2{"sqrt(J2) [Pa]", VtuFieldKind::Scalars, {}};
  VtuField cell_ep{"plastic strain [-]", VtuFieldKind::SymmetricTensors, {}};
  VtuField cell_eq{"equivalent plastic strain [-]", VtuFieldKind::Scalars, {}};
  VtuField cell_util{"yield utilisation [-]", VtuFieldKind::Scalars, {}};
  VtuField cell_quality{"min dihedral angle [deg]", VtuFieldKind::Scalars, {}};
  cell_stress.values.reserve(6 * une);
  cell_ep.values.reserve(6 * une);
  for (Index e = 0; e < ne; ++e) {
    const auto ue = static_cast<std::size_t>(e);
    const auto& s = state.stress[ue];
    // Plastic strain with tensor shears (the solver keeps engineering shears), so that the
    // VTK tensor is the strain tensor.
    Eigen::Matrix<double, Order::stress_dofs, 1> ep =
        Eigen::Matrix<double, Order::stress_dofs, 1>::Zero();
    Eigen::Matrix<double, SN, 1> eq = Eigen::Matrix<double, SN, 1>::Zero();
    if (has_plastic) {
      ep = plastic[ue];
      eq = equivalent[ue];
      for (int k = 0; k < SN; ++k) ep.template segment<3>(6 * k + 3) *= 0.5;
    }
    const auto& nodes = space.elements[ue];
    for (int a = 0; a < N; ++a) {
      const auto w = Order::StressShape::values(Order::DisplacementShape::node(a));
      Voigt sa = Voigt::Zero(), epa = Voigt::Zero();
      double eqa = 0;
      for (int k = 0; k < SN; ++k) {
        sa += w[k] * s.template segment<6>(6 * k);
        epa += w[k] * ep.template segment<6>(6 * k);
        eqa += w[k] * eq[k];
      }
      const auto node = static_cast<std::size_t>(nodes[static_cast<std::size_t>(a)]);
      for (std::size_t c = 0; c < 6; ++c) {
        nodal[6 * node + c] += sa[static_cast<int>(c)];
        nodal_ep[6 * node + c] += epa[static_cast<int>(c)];
      }
      nodal_eq[node] += eqa;
      if (has_utilisation) {
        const double ua = utilisation(sa);
        nodal_util[node] = count[node] == 0 ? ua : std::max(nodal_util[node], ua);
      }
      ++count[node];
    }
    Voigt mean = Voigt::Zero(), ep_mean = Voigt::Zero();
    double util = 0;
    for (int k = 0; k < SN; ++k) {
      mean += s.template segment<6>(6 * k);
      ep_mean += ep.template segment<6>(6 * k);
      if (has_utilisation) {
        const double uk = utilisation(s.template segment<6>(6 * k));
        util = k == 0 ? uk : std::max(util, uk);
      }
    }
    mean /= SN;
    ep_mean /= SN;
    for (int c = 0; c < 6; ++c) {
      cell_stress.values.push_back(mean[c]);
      cell_ep.values.push_back(ep_mean[c]);
    }
    cell_mean.values.push_back(stress_i1(mean) / 3);
    cell_j2.values.push_back(std::sqrt(stress_j2(mean)));
    cell_eq.values.push_back(eq.mean());
    cell_util.values.push_back(util);
    const auto x = space.element_vertices(e);
    const auto angles = dihedral_angles(x.row(0).transpose(), x.row(1).transpose(),
                                        x.row(2).transpose(), x.row(3).transpose());
    cell_quality.values.push_back(*std::min_element(angles.begin(), angles.end()));
  }
  for (std::size_t a = 0; a < unn; ++a)
    if (count[a] > 0) {
      for (std::size_t c = 0; c < 6; ++c) {
        nodal[6 * a + c] /= count[a];
        nodal_ep[6 * a + c] /= count[a];
      }
      nodal_eq[a] /= count[a];
    }
  std::vector<VtuField> points{
      u, v,
      VtuField{"stress [Pa]", VtuFieldKind::SymmetricTensors, std::move(nodal)},
      VtuField{"plastic strain [-]", VtuFieldKind::SymmetricTensors, std::move(nodal_ep)},
      VtuField{"equivalent plastic strain [-]", VtuFieldKind::Scalars, std::move(nodal_eq)}};
  std::vector<VtuField> cells{cell_stress, cell_mean, cell_j2, cell_ep, cell_eq};
  if (has_utilisation) {
    points.push_back(VtuField{"yield utilisation [-]", VtuFieldKind::Scalars, std::move(nodal_util)});
    cells.push_back(std::move(cell_util));
  }
  cells.push_back(std::move(cell_quality));

  VtuOptions options;
  options.quadratic = N == 10;
  options.encoding = encoding;
  write_vtu(path, space.mesh, points, cells, options);
}

}  // namespace coneflow
