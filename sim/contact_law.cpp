#include "contact_law.hpp"

#include <numbers>

namespace granflow {

double ContactLaw::damping_ratio(double restitution) {
  const double l = std::log(restitution);
  return -l / std::sqrt(std::numbers::pi * std::numbers::pi + l * l);
}

ContactLaw ContactLaw::from(const Parameters& p) {
  ContactLaw law;
  law.k_n = 1.0;
  law.k_t = 0.5 * law.k_n;
  law.mu_p = p.mu_p;
  law.damping_factor = 2.0 * damping_ratio(p.restitution) * std::sqrt(law.k_n);
  law.dt = p.time_step();
  return law;
}

}  // namespace granflow
