// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// The LinearBackend that coneflow uses when the user does not pick one.

#include "coneflow/linalg/supernodal.hpp"

namespace coneflow {
namespace backend {

/// Default in-header backend: supernodal multifrontal Cholesky with nested-dissection ordering.
using Default = Supernodal;

}  // namespace backend
}  // namespace coneflow
