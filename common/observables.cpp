#include "observables.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <stdexcept>

#include "error.hpp"
#include "h5.hpp"

namespace granflow {

const std::vector<ObservableInfo>& observable_catalogue() {
  static const std::vector<ObservableInfo> catalogue = {
      {"mu", "1", "wall shear force / wall normal force, both walls, averaged over the sampling interval"},
      {"mu_stress", "1", "bulk contact + kinetic shear stress sigma_xy / P (cross-check of mu)"},
      {"phi", "1", "bulk area fraction (bulk: farther than 3 D from either wall line)"},
      {"ly", "D", "distance between the wall lines L_y"},
      {"inertial_number", "1", "instantaneous I = (2 V_w / L_y) D sqrt(rho / P)"},
      {"lever", "1",
       "dV / (gdot D), dV the RMS velocity fluctuation about the binned mean profile, gdot the imposed 2 V_w / L_y0 "
       "(the summary's L divides by the measured 2 V_w / <L_y>)"},
      {"velocity_fluctuation", "D sqrt(k_n/m)", "dV over bulk grains"},
      {"sliding_fraction", "1", "chi: fraction of bulk contacts that slide"},
      {"zeta", "1", "<f_N>_S / (P D) over sliding bulk contacts (NaN without sliding contacts)"},
      {"lever_sliding", "1",
       "<|U_T|>_S / (D gdot) over sliding bulk contacts (NaN without), gdot as for lever (the summary's L_T: the "
       "measured rate)"},
      {"dissipation_collisional", "1", "D_coll / (Omega P gdot), averaged over the sampling interval"},
      {"dissipation_sliding", "1", "D_slid / (Omega P gdot), averaged over the sampling interval"},
      {"dissipation_wall", "1", "wall damping eta v_y^2 / (Omega P gdot), averaged over the sampling interval"},
      {"sliding_spring_storage", "1",
       "rate of history-spring energy stored in sliding steps / (Omega P gdot); counted in "
       "dissipation_sliding by paper Eq. 3, so the true dissipation is their difference"},
      {"coordination", "1", "mean number of contacts of a bulk grain"},
      {"kinetic_energy", "k_n D^2", "kinetic energy of all bulk grains (translation + rotation)"},
      {"shear_force", "k_n D", "(F_bot^x - F_top^x)/2, the bulk's drag on the walls, interval average"},
      {"normal_force", "k_n D", "(F_top^y - F_bot^y)/2, the bulk's push on the walls, interval average"},
      {"wall_bottom_y", "D", "bottom wall line position"},
      {"wall_top_y", "D", "top wall line position"},
      {"wall_bottom_vy", "D sqrt(k_n/m)", "bottom wall vertical velocity"},
      {"wall_top_vy", "D sqrt(k_n/m)", "top wall vertical velocity"},
  };
  return catalogue;
}

std::size_t observable_index(const std::string& name) {
  const auto& c = observable_catalogue();
  for (std::size_t k = 0; k < c.size(); ++k)
    if (name == c[k].name) return k;
  throw std::out_of_range("unknown observable " + name);
}

ObservableSeries::ObservableSeries() : values(observable_catalogue().size()) {}

void ObservableSeries::append(std::int64_t s, double t, double eps, const std::vector<double>& scalars,
                              const std::vector<double>& profile) {
  if (scalars.size() != values.size()) throw std::invalid_argument("sample has the wrong number of observables");
  if (static_cast<int>(profile.size()) != profile_bins) throw std::invalid_argument("profile has the wrong bin count");
  step.push_back(s);
  time.push_back(t);
  strain.push_back(eps);
  for (std::size_t k = 0; k < values.size(); ++k) values[k].push_back(scalars[k]);
  velocity_profile.insert(velocity_profile.end(), profile.begin(), profile.end());
}

void ObservableSeries::reserve(std::size_t samples) {
  step.reserve(samples);
  time.reserve(samples);
  strain.reserve(samples);
  for (auto& v : values) v.reserve(samples);
  velocity_profile.reserve(samples * static_cast<std::size_t>(std::max(0, profile_bins)));
}

void ObservableSeries::append(const ObservableSeries& more) {
  if (more.profile_bins != profile_bins) throw std::invalid_argument("series with different profile bins");
  step.insert(step.end(), more.step.begin(), more.step.end());
  time.insert(time.end(), more.time.begin(), more.time.end());
  strain.insert(strain.end(), more.strain.begin(), more.strain.end());
  for (std::size_t k = 0; k < values.size(); ++k) values[k].insert(values[k].end(), more.values[k].begin(), more.values[k].end());
  velocity_profile.insert(velocity_profile.end(), more.velocity_profile.begin(), more.velocity_profile.end());
}

ObservableSeries read_observables(const h5::File& f) {
  ObservableSeries s;
  s.step = h5::read_int64s(f, "/observables/strain/step");
  s.time = h5::read_doubles(f, "/observables/strain/time");
  s.strain = h5::read_doubles(f, "/observables/strain/value");
  const std::size_t n = s.step.size();
  auto check_len = [&](const std::vector<double>& v, const std::string& what) {
    if (v.size() != n)
      throw IoError(fmt::format("'{}': {} has {} samples, but the step series has {}", f.path(), what, v.size(), n));
  };
  check_len(s.time, "/observables/strain/time");
  check_len(s.strain, "/observables/strain/value");
  const auto& c = observable_catalogue();
  for (std::size_t k = 0; k < c.size(); ++k) {
    const std::string path = fmt::format("/observables/{}/value", c[k].name);
    s.values[k] = h5::read_doubles(f, path);
    check_len(s.values[k], path);
  }
  std::size_t rows = 0, cols = 0;
  s.velocity_profile = h5::read_matrix(f, "/observables/velocity_profile/value", rows, cols);
  if (rows != n) throw IoError(fmt::format("'{}': the velocity profile has {} samples, not {}", f.path(), rows, n));
  s.profile_bins = static_cast<int>(cols);
  return s;
}

}  // namespace granflow
