#!/usr/bin/env python3
"""Writes summaries.json: a small, synthetic set of `analyze summary --json` rows (power laws with
deterministic noise, C~ curves from the paper's fit form) used by tests/test_analyze_tables.cpp
to check that `analyze table` regenerates expected-table1.md and expected-table2.md.
Not physics: the exponents are chosen near the paper's so the tables look familiar."""
import json, math, random

rng = random.Random(2016)
# mu_p: (b, c, d, alpha_mu, mu_c, eta, ratio(I))
sets = {
    0.0: (0.50, 1.10, 0.0, 0.6, 0.10, 1.2, lambda i: 0.0),
    0.3: (0.22, 0.95, 0.27, 0.6, 0.28, 0.5, lambda i: 3.0),
    10.0: (0.50, 1.28, 0.43, 0.6, 0.12, 0.75, lambda i: 0.2),
}
rows = []
for mu_p, (b, c, d, alpha, mu_c, eta, ratio) in sets.items():
    for k in range(9):
        i = 10 ** (-3.5 + 0.25 * k)
        n = lambda s: 1 + s * rng.gauss(0, 1)
        lever = 0.8 * i ** -b * n(0.02)
        chi = (0.4 * i ** d * n(0.02)) if mu_p > 0 else 0.0
        mu = mu_c + 0.9 * i ** alpha + 0.002 * rng.gauss(0, 1)
        eps_v = 0.8 * i ** c
        d_coll = 0.05 + i
        d_slid = ratio(i) * d_coll
        frame = min(5e-4, i / 10)
        eps = [frame * j for j in range(int(0.01 / frame) + 1)]
        ct = [1.0] + [(1 + (e / eps_v) ** 1.1) ** -eta + 0.003 * rng.gauss(0, 1) for e in eps[1:]]
        s = 0.05 if k != 3 or mu_p != 0.3 else 0.25  # one run with a shear band: rejected
        row = {
            "source": f"synthetic/mu{mu_p}_I{i:.3g}", "mu_p": mu_p, "inertial_number": i,
            "inertial_number_target": i, "delta": 10 ** -3.8, "restitution": 0.1, "grains": 1000,
            "mu": mu, "mu_stress": mu, "phi": 0.8 - 0.3 * i, "lever": lever, "sliding_fraction": chi,
            "zeta": 1.0, "lever_sliding": 1.0, "dissipation_collisional": d_coll,
            "dissipation_sliding": d_slid, "dissipation_ratio": d_slid / d_coll,
            "energy_balance_residual": 0.001, "shear_band_score": s, "wall_resonance_score": 10.0,
            "homogeneous": s <= 0.2, "samples": 600, "strain": 0.3,
            "lever_error": 0.02 * lever, "sliding_fraction_error": 0.02 * chi if chi else None,
            "mu_error": 0.002, "dissipation_ratio_error": 0.01 * d_slid / d_coll if d_slid else None,
            "stationarity_score": 1.0, "seed": 1, "parameter_hash": "synthetic", "code_version": "synthetic",
            "correlation": {"eps": eps, "c_tilde": ct},
        }
        rows.append(row)
with open("summaries.json", "w") as f:
    json.dump(rows, f, indent=1)
