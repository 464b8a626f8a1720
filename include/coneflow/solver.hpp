// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// The conic solver: core types and errors, the sparse SPD backends (linalg/) and the
/// interior-point method with its cones, problem, settings and CBF files (conic/).
/// Needs Eigen 3.4 only (no CGAL).
///
/// The list below is maintained by tools/update_umbrella.py and checked in CI; the amalgamated
/// single_include/coneflow/solver.hpp is generated from this file by tools/amalgamate.py.

// BEGIN generated include list (tools/update_umbrella.py)

// core
#include "coneflow/core/error.hpp"
#include "coneflow/core/parallel_failure.hpp"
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
#include "coneflow/conic/centrality_correction.hpp"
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
// END generated include list
