// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Newtonian fluid: the Bingham cone with zero yield stress.

#include "coneflow/material/bingham.hpp"

namespace coneflow {

/// Newtonian fluid, viscosity eta [Pa s], bulk modulus K [Pa]: Bingham with tau_y = 0. The node
/// keeps Bingham's SOC(7) with d = 0, which forces dev(sigma) = dev(s_v): the whole deviator is
/// viscous. (That cone has no interior; the interior-point method still solves it, see
/// tests/material. It keeps one code path for both fluids and lets the step builder treat the
/// viscous stress as an ordinary extra variable.)
class Newtonian : public Bingham {
 public:
  static constexpr const char* name = "Newtonian";  ///< the model in reports
  /// No yield stress: utilisation() is +infinity for any shear, not a bound (yield_cone.hpp).
  static constexpr bool has_strength = false;

  /// eta [Pa s] > 0, K [Pa] > 0; throws Error on invalid input.
  Newtonian(double viscosity, double bulk_modulus) : Bingham(0.0, viscosity, bulk_modulus) {}
};

}  // namespace coneflow
