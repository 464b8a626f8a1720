// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Conic Benchmark Format (CBF, version 3) input and output: read_cbf / parse_cbf /
/// read_cbf_model (cbf_reader.hpp) and write_cbf (cbf_writer.hpp).

#include "coneflow/conic/cbf_reader.hpp"
#include "coneflow/conic/cbf_writer.hpp"
