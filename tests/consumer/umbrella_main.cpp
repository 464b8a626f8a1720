// A downstream program of the full umbrella coneflow/coneflow.hpp (CGAL included): a default
// SimulationSettings passes its own validation. Built only when CGAL is found, as the umbrella
// needs it.
#include <coneflow/coneflow.hpp>

#include <cstdio>

int main() {
  coneflow::SimulationSettings settings;
  settings.validate();
  std::printf("consumer_umbrella: dt %g s, alpha %g: ok\n", settings.dt, settings.alpha);
  return 0;
}
