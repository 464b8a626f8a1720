// SPDX-License-Identifier: GPL-3.0-or-later
// coneflow-run: the Simulation of VonMises, Elastic (see apps/scenario.hpp).
#include "simulate.hpp"

namespace coneflow::apps {
template int simulate<VonMises>(const Scenario&, VonMises, const std::string&);
template int simulate<Elastic>(const Scenario&, Elastic, const std::string&);
}  // namespace coneflow::apps
