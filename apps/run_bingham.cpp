// SPDX-License-Identifier: GPL-3.0-or-later
// coneflow-run: the Simulation of Bingham, Newtonian (see apps/scenario.hpp).
#include "simulate.hpp"

namespace coneflow::apps {
template int simulate<Bingham>(const Scenario&, Bingham, const std::string&);
template int simulate<Newtonian>(const Scenario&, Newtonian, const std::string&);
}  // namespace coneflow::apps
