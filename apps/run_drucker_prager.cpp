// SPDX-License-Identifier: GPL-3.0-or-later
// coneflow-run: the Simulation of DruckerPrager<DruckerPragerFit::Paper>, DruckerPrager<DruckerPragerFit::Compression>, DruckerPrager<DruckerPragerFit::Inscribed>, DruckerPrager<DruckerPragerFit::PlaneStrain> (see apps/scenario.hpp).
#include "simulate.hpp"

namespace coneflow::apps {
template int simulate<DruckerPrager<DruckerPragerFit::Paper>>(const Scenario&, DruckerPrager<DruckerPragerFit::Paper>, const std::string&);
template int simulate<DruckerPrager<DruckerPragerFit::Compression>>(const Scenario&, DruckerPrager<DruckerPragerFit::Compression>, const std::string&);
template int simulate<DruckerPrager<DruckerPragerFit::Inscribed>>(const Scenario&, DruckerPrager<DruckerPragerFit::Inscribed>, const std::string&);
template int simulate<DruckerPrager<DruckerPragerFit::PlaneStrain>>(const Scenario&, DruckerPrager<DruckerPragerFit::PlaneStrain>, const std::string&);
}  // namespace coneflow::apps
