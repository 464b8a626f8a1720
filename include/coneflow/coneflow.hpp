// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// The umbrella header: all of coneflow, i.e. coneflow/fem.hpp plus output files (io/), the
/// particle finite element method (pfem/) and the analyses (analysis/), and any header
/// that needs CGAL. Needs Eigen 3.4 and CGAL 5.5. The opt-in backends/ (e.g.
/// coneflow/backends/cholmod.hpp, an external library) are not included.
///
/// The list below is maintained by tools/update_umbrella.py and checked in CI; the amalgamated
/// single_include/coneflow/coneflow.hpp is generated from this file by tools/amalgamate.py.

// BEGIN generated include list (tools/update_umbrella.py)
#include "coneflow/fem.hpp"

// io
#include "coneflow/io/atomic_file.hpp"
#include "coneflow/io/checkpoint.hpp"
#include "coneflow/io/json_writer.hpp"
#include "coneflow/io/pvd_writer.hpp"
#include "coneflow/io/surface_reader.hpp"
#include "coneflow/io/vtu_writer.hpp"
#include "coneflow/io/write_solid.hpp"

// pfem
#include "coneflow/pfem/alpha_shape.hpp"
#include "coneflow/pfem/boundary_volume.hpp"
#include "coneflow/pfem/element_stress_at.hpp"
#include "coneflow/pfem/field_mapping.hpp"
#include "coneflow/pfem/point_location.hpp"
#include "coneflow/pfem/remesh.hpp"
#include "coneflow/pfem/rigid_wall.hpp"
#include "coneflow/pfem/simulation.hpp"
#include "coneflow/pfem/simulation_settings.hpp"
#include "coneflow/pfem/step_record.hpp"

// analysis
#include "coneflow/analysis/gravity_stress.hpp"
#include "coneflow/analysis/limit_analysis.hpp"
#include "coneflow/analysis/strength_reduction.hpp"
// END generated include list
