// SPDX-License-Identifier: GPL-3.0-or-later
// coneflow-run: the Simulation of MohrCoulomb, Tresca (see apps/scenario.hpp).
#include "simulate.hpp"

namespace coneflow::apps {
template int simulate<MohrCoulomb>(const Scenario&, MohrCoulomb, const std::string&);
template int simulate<Tresca>(const Scenario&, Tresca, const std::string&);
}  // namespace coneflow::apps
