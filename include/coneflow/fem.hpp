// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// The finite elements: everything of coneflow/solver.hpp plus tetrahedral meshes and
/// readers (mesh/), the yield cones (material/) and the Hellinger-Reissner step with its
/// incremental solver, loads, supports and contact (fem/). Needs Eigen 3.4 only (no CGAL).
///
/// The list below is maintained by tools/update_umbrella.py and checked in CI; the amalgamated
/// single_include/coneflow/fem.hpp is generated from this file by tools/amalgamate.py.

// BEGIN generated include list (tools/update_umbrella.py)
#include "coneflow/solver.hpp"

// mesh
#include "coneflow/mesh/boundary_faces.hpp"
#include "coneflow/mesh/box.hpp"
#include "coneflow/mesh/box_shape.hpp"
#include "coneflow/mesh/cylinder_shape.hpp"
#include "coneflow/mesh/gmsh_reader.hpp"
#include "coneflow/mesh/mesh_quality.hpp"
#include "coneflow/mesh/p2_numbering.hpp"
#include "coneflow/mesh/rigid_shape.hpp"
#include "coneflow/mesh/slope.hpp"
#include "coneflow/mesh/surface_mesh.hpp"
#include "coneflow/mesh/surface_shape.hpp"
#include "coneflow/mesh/tetra_mesh.hpp"

// material
#include "coneflow/material/bingham.hpp"
#include "coneflow/material/drucker_prager.hpp"
#include "coneflow/material/drucker_prager_fit.hpp"
#include "coneflow/material/elastic.hpp"
#include "coneflow/material/frictional_strength.hpp"
#include "coneflow/material/isotropic_compliance.hpp"
#include "coneflow/material/mohr_coulomb.hpp"
#include "coneflow/material/newtonian.hpp"
#include "coneflow/material/node_context.hpp"
#include "coneflow/material/stress_invariants.hpp"
#include "coneflow/material/tresca.hpp"
#include "coneflow/material/von_mises.hpp"
#include "coneflow/material/yield_cone.hpp"

// fem
#include "coneflow/fem/contact.hpp"
#include "coneflow/fem/contact_blocks.hpp"
#include "coneflow/fem/curved_tet_geometry.hpp"
#include "coneflow/fem/dirichlet.hpp"
#include "coneflow/fem/elasticity.hpp"
#include "coneflow/fem/element_matrices.hpp"
#include "coneflow/fem/element_order.hpp"
#include "coneflow/fem/face_load.hpp"
#include "coneflow/fem/fe_space.hpp"
#include "coneflow/fem/incremental_solver.hpp"
#include "coneflow/fem/loads.hpp"
#include "coneflow/fem/quadrature.hpp"
#include "coneflow/fem/reference_tetrahedron.hpp"
#include "coneflow/fem/reference_triangle.hpp"
#include "coneflow/fem/step_problem.hpp"
#include "coneflow/fem/strain_displacement.hpp"
#include "coneflow/fem/support_forces.hpp"
#include "coneflow/fem/tet_geometry.hpp"
// END generated include list
