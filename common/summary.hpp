#pragma once
// Production averages of a run and the homogeneity scores of DESIGN.md §5, computed from the
// sampled observables alone (so that sim and analyze give the same numbers).
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "observables.hpp"
#include "parameters.hpp"

namespace granflow {

inline constexpr double kShearBandThreshold = 0.2;         // reject s > 0.2 (paper, Appendix 1)
inline constexpr double kWallResonanceThreshold = 2000.0;  // reject RMS(O) I > 2000

struct Summary {
  double mu_p = 0, inertial_number = 0, inertial_number_target = 0, delta = 0, restitution = 0;
  int grains = 0;
  double mu = 0, mu_stress = 0, phi = 0, lever = 0, sliding_fraction = 0, zeta = 0, lever_sliding = 0;
  double dissipation_collisional = 0, dissipation_sliding = 0, dissipation_ratio = 0;
  double energy_balance_residual = 0;  // (mu - (D~_coll + D~_slid)) / mu
  double shear_band_score = 0, wall_resonance_score = 0;
  bool homogeneous = false;
  std::size_t samples = 0;
  double strain = 0;  // production strain covered by the samples
};

// Standard deviation over y of v_x(y) - gdot (y - y_mid), divided by L_y gdot. `profile` has
// equal bins from the bottom wall line to the top one. A linear profile gives 0, a perfect
// band 1/sqrt(12) in the limit of many bins.
double shear_band_score(const std::vector<double>& profile, double ly, double shear_rate);

// RMS over samples of O = (V^y(eps + d_eps) - V^y(eps)) / (d_eps <dV>), times I.
double wall_resonance_score(const std::vector<double>& wall_vy, double d_eps, double mean_fluctuation,
                            double inertial_number);

// Mean over the finite values (NaN when there are none).
double finite_mean(const std::vector<double>& v);

// The factor that takes the sampled levers L and L_T, which divide by the imposed shear rate
// 2 V_w / L_y0 (L_y0 the compacted height), to the measured one 2 V_w / <L_y> that I uses:
// I_target / I. The bed dilates under shear (L_y by up to 3 % over I = 10^-3 ... 10^-1.4 in the
// quick campaign, 5 % at I = 0.1), so without it L would be low by as much at large I.
double to_measured_shear_rate(const Summary& s);
// Whether a summary field (or the sampled observable of its name) is one of those levers, which
// to_measured_shear_rate applies to: "lever" and "lever_sliding".
bool divides_by_shear_rate(const std::string& field);

Summary summarize(const Parameters& p, const ObservableSeries& series);
nlohmann::json to_json(const Summary& s);

}  // namespace granflow
