#include "sampling.hpp"

#include <cmath>
#include <limits>
#include <numbers>

#include "observables.hpp"
#include "periodic.hpp"

namespace granflow {

double disk_area_below(double y0, double r, double c) {
  const double h = c - y0;
  if (h <= -r) return 0.0;
  if (h >= r) return std::numbers::pi * r * r;
  return r * r * std::acos(-h / r) + h * std::sqrt(r * r - h * h);
}

std::vector<double> sample_observables(const SimState& s, const ForceWorkspace& ws, const Parameters& p,
                                       std::vector<double>& profile) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const Grains& g = s.grains;
  const Protocol& pr = s.protocol;
  const std::size_t nb = static_cast<std::size_t>(s.bulk_count);
  const double y_bot = s.walls[0].y, y_top = s.walls[1].y, ly = y_top - y_bot;
  const double y_lo = y_bot + kBulkDistance, y_hi = y_top - kBulkDistance;
  const double band_area = s.lx * std::max(0.0, y_hi - y_lo);
  const double pressure = p.pressure();
  const double gdot = pr.shear_rate;

  // Velocity profile (all bulk grains by centre), with the mean v_y per bin for the fluctuation.
  const int bins = pr.profile_bins;
  std::vector<double> sum_vx(bins, 0.0), sum_vy(bins, 0.0);
  std::vector<int> count(bins, 0);
  std::vector<int> bin_of(nb, -1);
  for (std::size_t k = 0; k < nb; ++k) {
    const double u = (g.y[k] - y_bot) / ly;
    if (u < 0 || u >= 1) continue;
    const int b = std::min(bins - 1, static_cast<int>(u * bins));
    bin_of[k] = b;
    sum_vx[b] += g.vx[k];
    sum_vy[b] += g.vy[k];
    ++count[b];
  }
  profile.assign(bins, nan);
  for (int b = 0; b < bins; ++b)
    if (count[b] > 0) profile[b] = sum_vx[b] / count[b];

  // Bulk grains: area fraction, fluctuations, kinetic stress, kinetic energy.
  double area_in_band = 0, fluct2 = 0, kinetic_xy = 0, kinetic_energy = 0;
  std::size_t n_band = 0;
  std::vector<char> in_band(nb, 0);
  for (std::size_t k = 0; k < nb; ++k) {
    const double r = g.radius[k];
    kinetic_energy += 0.5 * g.mass[k] * (g.vx[k] * g.vx[k] + g.vy[k] * g.vy[k]) +
                      0.25 * g.mass[k] * r * r * g.w[k] * g.w[k];
    if (band_area > 0) area_in_band += disk_area_below(g.y[k], r, y_hi) - disk_area_below(g.y[k], r, y_lo);
    if (g.y[k] <= y_lo || g.y[k] >= y_hi || bin_of[k] < 0) continue;
    in_band[k] = 1;
    ++n_band;
    const int b = bin_of[k];
    const double dvx = g.vx[k] - sum_vx[b] / count[b], dvy = g.vy[k] - sum_vy[b] / count[b];
    fluct2 += dvx * dvx + dvy * dvy;
    kinetic_xy += g.mass[k] * dvx * dvy;
  }

  // Contacts in the bulk (by contact point), with stress, sliding statistics, coordination.
  std::size_t contacts = 0, sliding = 0;
  double sum_fn_sliding = 0, sum_ut_sliding = 0, contact_xy = 0;
  std::size_t contact_ends = 0;
  for (std::size_t q = 0; q < s.pairs.size(); ++q) {
    if (ws.pair_state[q] == ContactState::kOpen) continue;
    const std::int32_t i = s.pairs.i[q], j = s.pairs.j[q];
    if (static_cast<std::size_t>(i) < nb && in_band[i]) ++contact_ends;
    if (static_cast<std::size_t>(j) < nb && in_band[j]) ++contact_ends;
    const double dx = minimum_image(g.x[j] - g.x[i], s.lx), dy = g.y[j] - g.y[i];
    const double yc = g.y[i] + 0.5 * dy;
    if (yc <= y_lo || yc >= y_hi) continue;
    ++contacts;
    contact_xy += 0.5 * (dx * ws.pair_fy[q] + dy * ws.pair_fx[q]);
    if (ws.pair_state[q] == ContactState::kSliding) {
      ++sliding;
      sum_fn_sliding += ws.pair_fn[q];
      sum_ut_sliding += std::abs(ws.pair_ut[q]);
    }
  }

  const IntervalSums& iv = s.interval;
  const double steps = static_cast<double>(iv.steps);
  const double input_scale = 2.0 * pr.wall_speed * s.lx * pressure;  // Omega P gdot = 2 V_w L_x P
  const double fluct = n_band ? std::sqrt(fluct2 / n_band) : nan;

  std::vector<double> v(observable_catalogue().size(), nan);
  auto set = [&](const char* name, double x) { v[observable_index(name)] = x; };
  set("mu", iv.shear_force / iv.normal_force);
  set("mu_stress", band_area > 0 ? -(contact_xy + kinetic_xy) / band_area / pressure : nan);
  set("phi", band_area > 0 ? area_in_band / band_area : nan);
  set("ly", ly);
  set("inertial_number", 2.0 * pr.wall_speed / ly / std::sqrt(pressure / mass_density()));
  set("lever", fluct / gdot);
  set("velocity_fluctuation", fluct);
  set("sliding_fraction", contacts ? static_cast<double>(sliding) / contacts : nan);
  set("zeta", sliding ? sum_fn_sliding / sliding / pressure : nan);
  set("lever_sliding", sliding ? sum_ut_sliding / sliding / gdot : nan);
  set("dissipation_collisional", iv.dissipation_collisional / steps / input_scale);
  set("dissipation_sliding", iv.dissipation_sliding / steps / input_scale);
  set("dissipation_wall", iv.wall_damping / steps / input_scale);
  set("sliding_spring_storage", iv.sliding_spring_change / (steps * p.time_step()) / input_scale);
  set("coordination", n_band ? static_cast<double>(contact_ends) / n_band : nan);
  set("kinetic_energy", kinetic_energy);
  set("shear_force", iv.shear_force / steps);
  set("normal_force", iv.normal_force / steps);
  set("wall_bottom_y", y_bot);
  set("wall_top_y", y_top);
  set("wall_bottom_vy", s.walls[0].vy);
  set("wall_top_vy", s.walls[1].vy);
  return v;
}

}  // namespace granflow
