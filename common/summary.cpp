#include "summary.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace granflow {

double finite_mean(const std::vector<double>& v) {
  double sum = 0;
  std::size_t n = 0;
  for (double x : v)
    if (std::isfinite(x)) {
      sum += x;
      ++n;
    }
  return n ? sum / static_cast<double>(n) : std::numeric_limits<double>::quiet_NaN();
}

double shear_band_score(const std::vector<double>& profile, double ly, double shear_rate) {
  std::vector<double> dv;
  const std::size_t nb = profile.size();
  for (std::size_t b = 0; b < nb; ++b) {
    if (!std::isfinite(profile[b])) continue;  // an empty bin
    const double y = (static_cast<double>(b) + 0.5) / static_cast<double>(nb) * ly - 0.5 * ly;
    dv.push_back(profile[b] - shear_rate * y);
  }
  if (dv.size() < 2) return std::numeric_limits<double>::quiet_NaN();
  double mean = 0;
  for (double x : dv) mean += x;
  mean /= static_cast<double>(dv.size());
  double var = 0;
  for (double x : dv) var += (x - mean) * (x - mean);
  var /= static_cast<double>(dv.size());
  return std::sqrt(var) / (ly * shear_rate);
}

double wall_resonance_score(const std::vector<double>& wall_vy, double d_eps, double mean_fluctuation,
                            double inertial_number) {
  if (wall_vy.size() < 2) return std::numeric_limits<double>::quiet_NaN();
  double sum2 = 0;
  for (std::size_t k = 0; k + 1 < wall_vy.size(); ++k) {
    const double o = (wall_vy[k + 1] - wall_vy[k]) / (d_eps * mean_fluctuation);
    sum2 += o * o;
  }
  return std::sqrt(sum2 / static_cast<double>(wall_vy.size() - 1)) * inertial_number;
}

double to_measured_shear_rate(const Summary& s) { return s.inertial_number_target / s.inertial_number; }

bool divides_by_shear_rate(const std::string& field) { return field == "lever" || field == "lever_sliding"; }

Summary summarize(const Parameters& p, const ObservableSeries& series) {
  Summary s;
  s.mu_p = p.mu_p;
  s.inertial_number_target = p.inertial_number;
  s.delta = p.delta;
  s.restitution = p.restitution;
  s.grains = p.grains;
  s.samples = series.samples();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  if (s.samples == 0) {
    s.inertial_number = s.mu = s.mu_stress = s.phi = s.lever = s.sliding_fraction = s.zeta = s.lever_sliding = nan;
    s.dissipation_collisional = s.dissipation_sliding = s.dissipation_ratio = s.energy_balance_residual = nan;
    s.shear_band_score = s.wall_resonance_score = nan;
    return s;
  }
  const double sqrt_p_rho = std::sqrt(p.pressure() / mass_density());
  const double mean_ly = finite_mean(series["ly"]);
  // V_w is constant: recover it from the instantaneous I = (2 V_w / L_y) D sqrt(rho/P).
  std::vector<double> vw;
  for (std::size_t k = 0; k < s.samples; ++k)
    vw.push_back(0.5 * series["inertial_number"][k] * series["ly"][k] * sqrt_p_rho);
  const double wall_speed = finite_mean(vw);
  const double shear_rate = 2.0 * wall_speed / mean_ly;
  s.inertial_number = shear_rate / sqrt_p_rho;
  s.mu = finite_mean(series["mu"]);
  s.mu_stress = finite_mean(series["mu_stress"]);
  s.phi = finite_mean(series["phi"]);
  s.lever = finite_mean(series["lever"]) * to_measured_shear_rate(s);
  s.sliding_fraction = finite_mean(series["sliding_fraction"]);
  s.zeta = finite_mean(series["zeta"]);
  s.lever_sliding = finite_mean(series["lever_sliding"]) * to_measured_shear_rate(s);
  s.dissipation_collisional = finite_mean(series["dissipation_collisional"]);
  s.dissipation_sliding = finite_mean(series["dissipation_sliding"]);
  s.dissipation_ratio = s.dissipation_sliding / s.dissipation_collisional;
  s.energy_balance_residual = (s.mu - (s.dissipation_collisional + s.dissipation_sliding)) / s.mu;

  const int nb = series.profile_bins;
  std::vector<double> mean_profile(static_cast<std::size_t>(nb), 0.0);
  for (int b = 0; b < nb; ++b) {
    std::vector<double> column(s.samples);
    for (std::size_t k = 0; k < s.samples; ++k) column[k] = series.velocity_profile[k * nb + b];
    mean_profile[b] = finite_mean(column);
  }
  s.shear_band_score = shear_band_score(mean_profile, mean_ly, shear_rate);
  const double d_eps = s.samples > 1 ? (series.strain.back() - series.strain.front()) / double(s.samples - 1) : p.sample_strain;
  const double dv = finite_mean(series["velocity_fluctuation"]);
  s.wall_resonance_score = std::max(wall_resonance_score(series["wall_bottom_vy"], d_eps, dv, s.inertial_number),
                                    wall_resonance_score(series["wall_top_vy"], d_eps, dv, s.inertial_number));
  s.homogeneous = s.shear_band_score <= kShearBandThreshold && s.wall_resonance_score <= kWallResonanceThreshold;
  s.strain = s.samples * d_eps;
  return s;
}

nlohmann::json to_json(const Summary& s) {
  auto num = [](double x) -> nlohmann::json { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(nullptr); };
  nlohmann::json j;
  j["mu_p"] = num(s.mu_p);
  j["inertial_number"] = num(s.inertial_number);
  j["inertial_number_target"] = num(s.inertial_number_target);
  j["delta"] = num(s.delta);
  j["restitution"] = num(s.restitution);
  j["grains"] = s.grains;
  j["mu"] = num(s.mu);
  j["mu_stress"] = num(s.mu_stress);
  j["phi"] = num(s.phi);
  j["lever"] = num(s.lever);
  j["sliding_fraction"] = num(s.sliding_fraction);
  j["zeta"] = num(s.zeta);
  j["lever_sliding"] = num(s.lever_sliding);
  j["dissipation_collisional"] = num(s.dissipation_collisional);
  j["dissipation_sliding"] = num(s.dissipation_sliding);
  j["dissipation_ratio"] = num(s.dissipation_ratio);
  j["energy_balance_residual"] = num(s.energy_balance_residual);
  j["shear_band_score"] = num(s.shear_band_score);
  j["wall_resonance_score"] = num(s.wall_resonance_score);
  j["homogeneous"] = s.homogeneous;
  j["samples"] = s.samples;
  j["strain"] = num(s.strain);
  return j;
}

}  // namespace granflow
