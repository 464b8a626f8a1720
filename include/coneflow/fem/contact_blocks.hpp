// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Appends the rigid-wall contact candidates (fem/contact.hpp) to a step problem built without
/// them: one block per candidate after the element blocks, unilateral (p >= 0) or Coulomb
/// ((mu p, t1, t2) in a second-order cone), with the costs that make the cone rows' multipliers
/// the end-of-step gap and the slip relative to the wall (derivation in fem/contact.hpp).

#include <algorithm>
#include <vector>

#include "coneflow/conic/cone.hpp"
#include "coneflow/core/error.hpp"
#include "coneflow/fem/contact.hpp"
#include "coneflow/fem/dirichlet.hpp"
#include "coneflow/fem/step_problem.hpp"

namespace coneflow {

/// Adds `contacts` to `sp`, a step problem built by build_step_problem with no contacts, on the
/// Dirichlet conditions `bc` it was built with (prescribed components: their rows do not exist,
/// the force directions lose those components and the cost takes their prescribed increment,
/// as for the normal). Fills sp.layout.contact (theta1 as the problem was built with). For each
/// kept candidate c with force directions d (the normal n, and for Coulomb the tangents e1, e2 of
/// tangent_basis(n)):
///
///   - columns: -d_j in the node's free equilibrium row j (the force p n + t e on the body);
///   - cone rows: -p in a nonnegative row (Frictionless, NoSlip); -(mu p, t1, t2) in a
///     second-order cone of 3 rows (Coulomb), b = 0;
///   - costs: q_p = gap - n.w + sum_{fixed j} n_j du_p,j (+ mu slip for Coulomb),
///     q_tk = -e_k.w + sum_{fixed j} e_k,j du_p,j, w = NodeContact::wall_displacement.
///
/// A candidate whose normal lies wholly on fixed dofs is skipped (the supports take its force).
/// Throws Error if sp already has contacts or its sizes do not match bc.
inline void append_contact_blocks(StepProblem& sp, const DirichletConditions& bc,
                                  const std::vector<NodeContact>& contacts, double theta1) {
  StepLayout& L = sp.layout;
  ConicProblem& p = sp.problem;
  const Index nd = static_cast<Index>(L.dof_row.size());
  if (bc.num_dofs() != nd)
    throw Error(detail::concat("append_contact_blocks: DirichletConditions cover ", bc.num_dofs(),
                               " dofs, the step problem ", nd));
  if (L.contact.num_contacts() != 0)
    throw Error("append_contact_blocks: the step problem already has contact candidates");
  validate_contacts(contacts, nd / 3);
  ContactLayout& CL = L.contact;
  const Index nv0 = p.variables(), nr0 = p.rows();
  CL.theta1 = theta1;
  CL.first_variable = nv0;
  CL.first_row = nr0;
  const std::size_t ncand = contacts.size();
  CL.variable.assign(ncand, -1);
  CL.row.assign(ncand, -1);
  CL.size.assign(ncand, 0);
  CL.direction.assign(ncand, Eigen::Vector3d::Zero());
  CL.tangent1.assign(ncand, Eigen::Vector3d::Zero());
  CL.tangent2.assign(ncand, Eigen::Vector3d::Zero());
  auto free_part = [&](Index node, const Eigen::Vector3d& d) {
    Eigen::Vector3d out = Eigen::Vector3d::Zero();
    for (int k = 0; k < 3; ++k)
      if (L.dof_row[static_cast<std::size_t>(3 * node + k)] >= 0) out[k] = d[k];
    return out;
  };
  // The cost of a force along d at `node`: the prescribed components' work and the wall's.
  auto cost_of = [&](Index node, const Eigen::Vector3d& d, const Eigen::Vector3d& w) {
    double c = -d.dot(w);
    for (int k = 0; k < 3; ++k)
      if (L.dof_row[static_cast<std::size_t>(3 * node + k)] < 0)
        c += d[k] * bc.increment[3 * node + k];
    return c;
  };
  Index nv = nv0, nr = nr0;
  for (std::size_t c = 0; c < ncand; ++c) {
    const NodeContact& k = contacts[c];
    const Eigen::Vector3d dir = free_part(k.node, k.normal);
    if (dir.isZero(0)) continue;
    CL.direction[c] = dir;
    CL.variable[c] = nv;
    CL.row[c] = nr;
    CL.size[c] = k.kind == ContactKind::Coulomb ? 3 : 1;
    if (CL.size[c] == 3) {
      const auto basis = tangent_basis(k.normal);
      CL.tangent1[c] = free_part(k.node, basis.first);
      CL.tangent2[c] = free_part(k.node, basis.second);
    }
    nv += CL.size[c];
    nr += CL.size[c];
  }
  if (nv == nv0) return;  // no candidate kept: the problem stays as it is
  // Every entry of the contact blocks lies in their own (new) columns: A gains columns and rows
  // by appending, the existing entries copied as they are (not re-sorted through triplets).
  std::vector<Triplet> trip;  // the new columns' entries, column index relative to nv0
  trip.reserve(static_cast<std::size_t>(7 * (nv - nv0)));
  p.q.conservativeResize(nv);
  p.b.conservativeResize(nr);
  p.q.tail(nv - nv0).setZero();
  p.b.tail(nr - nr0).setZero();
  for (std::size_t c = 0; c < ncand; ++c) {
    const Index v = CL.variable[c];
    if (v < 0) continue;
    const NodeContact& k = contacts[c];
    const Index r = CL.row[c];
    auto columns = [&](Index var, const Eigen::Vector3d& d) {
      for (int j = 0; j < 3; ++j) {
        const Index row = L.dof_row[static_cast<std::size_t>(3 * k.node + j)];
        if (row >= 0 && d[j] != 0) trip.emplace_back(row, var - nv0, -d[j]);
      }
    };
    columns(v, k.normal);
    p.q[v] = k.gap + cost_of(k.node, k.normal, k.wall_displacement);
    if (CL.size[c] == 1) {
      trip.emplace_back(r, v - nv0, -1.0);
      p.cones.push_back(nonnegative_cone(1));
    } else {
      const auto basis = tangent_basis(k.normal);
      columns(v + 1, basis.first);
      columns(v + 2, basis.second);
      p.q[v] += k.friction * k.slip;
      p.q[v + 1] = cost_of(k.node, basis.first, k.wall_displacement);
      p.q[v + 2] = cost_of(k.node, basis.second, k.wall_displacement);
      trip.emplace_back(r, v - nv0, -k.friction);
      trip.emplace_back(r + 1, v + 1 - nv0, -1.0);
      trip.emplace_back(r + 2, v + 2 - nv0, -1.0);
      p.cones.push_back(second_order_cone(3));
    }
  }
  SparseMatrix added(nr, nv - nv0);
  added.setFromTriplets(trip.begin(), trip.end());
  added.makeCompressed();
  p.A.makeCompressed();
  const Index nnz0 = static_cast<Index>(p.A.nonZeros());
  SparseMatrix A(nr, nv);
  A.resizeNonZeros(nnz0 + static_cast<Index>(added.nonZeros()));
  std::copy(p.A.outerIndexPtr(), p.A.outerIndexPtr() + nv0 + 1, A.outerIndexPtr());
  for (Index j = 1; j <= nv - nv0; ++j) A.outerIndexPtr()[nv0 + j] = nnz0 + added.outerIndexPtr()[j];
  std::copy(p.A.innerIndexPtr(), p.A.innerIndexPtr() + nnz0, A.innerIndexPtr());
  std::copy(p.A.valuePtr(), p.A.valuePtr() + nnz0, A.valuePtr());
  std::copy(added.innerIndexPtr(), added.innerIndexPtr() + added.nonZeros(), A.innerIndexPtr() + nnz0);
  std::copy(added.valuePtr(), added.valuePtr() + added.nonZeros(), A.valuePtr() + nnz0);
  p.A = std::move(A);
  p.P.conservativeResize(nv, nv);  // the contact blocks have no quadratic cost
  p.P.makeCompressed();
  if (!p.blocks.empty()) {
    for (std::size_t c = 0; c < ncand; ++c) {
      if (CL.variable[c] < 0) continue;
      p.blocks.variable_offsets.push_back(CL.variable[c] + CL.size[c]);
      p.blocks.row_offsets.push_back(CL.row[c] + CL.size[c]);
    }
  }
}

}  // namespace coneflow
