#pragma once
/// @file
/// The umbrella header: one include for all of coneflow (except the opt-in backends/, e.g.
/// coneflow/backends/cholmod.hpp, which need an external library).
///
/// The list below is maintained by tools/update_umbrella.py and checked in CI; the amalgamated
/// single_include/coneflow/coneflow.hpp is generated from this file by tools/amalgamate.py.

// BEGIN generated include list (tools/update_umbrella.py)
// core
#include "coneflow/core/error.hpp"
#include "coneflow/core/timer.hpp"
#include "coneflow/core/types.hpp"

// linalg
#include "coneflow/linalg/amd_ordering.hpp"
#include "coneflow/linalg/backend_traits.hpp"
#include "coneflow/linalg/blas_kernels.hpp"
#include "coneflow/linalg/default_backend.hpp"
#include "coneflow/linalg/nested_dissection.hpp"
#include "coneflow/linalg/page_buffer.hpp"
#include "coneflow/linalg/parallel_vector.hpp"
#include "coneflow/linalg/simd_gemm.hpp"
#include "coneflow/linalg/simplicial.hpp"
#include "coneflow/linalg/small_dense.hpp"
#include "coneflow/linalg/supernodal.hpp"

// conic
#include "coneflow/conic/cbf.hpp"
#include "coneflow/conic/cbf_reader.hpp"
#include "coneflow/conic/cbf_writer.hpp"
#include "coneflow/conic/cone.hpp"
#include "coneflow/conic/cone_product.hpp"
#include "coneflow/conic/equilibration.hpp"
#include "coneflow/conic/info.hpp"
#include "coneflow/conic/interior_point.hpp"
#include "coneflow/conic/kkt_condensed.hpp"
#include "coneflow/conic/kkt_generic.hpp"
#include "coneflow/conic/nonnegative_cone.hpp"
#include "coneflow/conic/problem.hpp"
#include "coneflow/conic/product_pass.hpp"
#include "coneflow/conic/psd_cone.hpp"
#include "coneflow/conic/second_order_cone.hpp"
#include "coneflow/conic/settings.hpp"
#include "coneflow/conic/status.hpp"

// mesh
#include "coneflow/mesh/boundary_faces.hpp"
#include "coneflow/mesh/box.hpp"
#include "coneflow/mesh/gmsh_reader.hpp"
#include "coneflow/mesh/mesh_quality.hpp"
#include "coneflow/mesh/p2_numbering.hpp"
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

// io
#include "coneflow/io/atomic_file.hpp"
#include "coneflow/io/checkpoint.hpp"
#include "coneflow/io/json_writer.hpp"
#include "coneflow/io/pvd_writer.hpp"
#include "coneflow/io/vtu_writer.hpp"
#include "coneflow/io/write_solid.hpp"

// pfem
#include "coneflow/pfem/alpha_shape.hpp"
#include "coneflow/pfem/element_stress_at.hpp"
#include "coneflow/pfem/field_mapping.hpp"
#include "coneflow/pfem/point_location.hpp"
#include "coneflow/pfem/remesh.hpp"
#include "coneflow/pfem/rigid_wall.hpp"
#include "coneflow/pfem/simulation.hpp"
#include "coneflow/pfem/simulation_settings.hpp"
#include "coneflow/pfem/step_record.hpp"

// analysis
#include "coneflow/analysis/limit_analysis.hpp"
// END generated include list
