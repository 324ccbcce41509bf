#!/usr/bin/python3
"""Cross-checks behind docs/RESULTS.md that analyze does not print itself.

  /usr/bin/python3 data/results/quick/checks.py [ANALYZE] [RUNS_DIR] > data/results/quick/checks.txt

Part 1 reads only the committed summary.json (and `analyze fit --collapse --json` on it).
Part 2 reads the run directories (RUNS_DIR/*/trajectory.h5, 5.9 GB, not committed); skipped when
RUNS_DIR is absent. Fits here are the same weighted log-log fit as analyze's exponents:
weights 1/(se/y)^2, slope error from the covariance times max(1, chi2/dof) (chi2/dof unweighted).
"""
import glob, json, math, os, subprocess, sys
import numpy as np

here = os.path.dirname(os.path.abspath(__file__))
analyze = sys.argv[1] if len(sys.argv) > 1 else os.path.join(here, "../../../build/analyze/analyze")
runs_dir = sys.argv[2] if len(sys.argv) > 2 else "/work/campaign-quick/runs"
rows = json.load(open(os.path.join(here, "summary.json")))
MU_P = sorted({r["mu_p"] for r in rows})


def loglog(x, y, se=None):
    """slope, its error, chi2/dof of log y = a + s log x (weighted when se is given)."""
    w = np.ones(len(x)) if se is None else (np.asarray(y, float) / np.asarray(se, float)) ** 2
    x, y = np.log(np.asarray(x, float)), np.log(np.asarray(y, float))
    A = np.vstack([np.ones_like(x), x]).T
    cov = np.linalg.inv(A.T @ (A * w[:, None]))
    p = cov @ (A.T @ (w * y))
    dof = len(x) - 2
    chi2 = float(np.sum(w * (y - A @ p) ** 2)) / dof if dof > 0 else float("nan")
    scale = chi2 if se is None else max(1.0, chi2)  # (as analyze: max(1, chi2/dof) for weighted fits)
    return p[1], math.sqrt(cov[1, 1] * scale) if dof > 0 else float("nan"), chi2


def runs_of(mu_p):
    return sorted((r for r in rows if r["mu_p"] == mu_p), key=lambda r: r["inertial_number"])


print("# Part 1: from the committed summary.json")
print("\n## c from the collapse eps_v (shared eta per mu_p, as the paper's Fig. 5a), vs Table I's c from per-run fits")
coll = json.loads(subprocess.run([analyze, "fit", os.path.join(here, "summary.json"), "--collapse", "--json"],
                                 check=True, capture_output=True, text=True).stdout)

for c in coll:
    I = [r["inertial_number"] for r in runs_of(c["mu_p"])]
    ev = [e["value"] for e in c["eps_v"]]
    er = [e["error"] for e in c["eps_v"]]
    s, se, chi = loglog(I, ev, er)
    inside = [i for i, v in enumerate(ev) if v <= 0.01]
    line = f"mu_p = {c['mu_p']:g}: c(collapse, 5 runs) = {s:.3f} ± {se:.3f} (chi2/dof {chi:.3g})"
    if len(inside) >= 3:
        s2, se2, chi2 = loglog([I[i] for i in inside], [ev[i] for i in inside], [er[i] for i in inside])
        line += f"; eps_v <= 0.01 only ({len(inside)} runs): {s2:.3f} ± {se2:.3f}"
    else:
        line += f"; only {len(inside)} runs with eps_v <= 0.01"
    print(line)

def run_analyze(*args):
    return subprocess.run([analyze, *args], check=True, capture_output=True, text=True).stdout


summary = os.path.join(here, "summary.json")
for title, args in (
        ("exponents over the three lowest I only (I <= 10^-2.2)", ["exponents", summary, "--i-max", "0.007"]),
        ("exponents over the three highest I only (I >= 10^-2.2)", ["exponents", summary, "--i-min", "0.005"]),
        ("alpha_mu over all five I (below the paper's 10^-2.5)", ["exponents", summary, "--alpha-i-min", "0.0009"]),
        ("collapse fits with nu free (the paper fixes nu = 1.1)", ["fit", summary, "--collapse", "--nu", "free"])):
    print(f"\n## analyze {' '.join(a for a in args if a != summary)}: {title}")
    lines = run_analyze(*args).splitlines()
    if args[0] == "exponents":
        keep = "alpha_mu" if "--alpha-i-min" in args else ("b ", "c ", "d ")
        lines = [l for l in lines if l.startswith("mu_p") or l.strip().startswith(keep)]
    else:
        lines = [l for l in lines if l.startswith("collapse")]
    print("\n".join(lines))

print("\n## lags of C~ inside the fit window 0 < eps <= 0.01, per run (each is one point of the collapse fit)")
for m in MU_P:
    n = [sum(1 for e in r["correlation"]["eps"] if 0 < e <= 0.01) for r in runs_of(m)]
    print(f"mu_p = {m:g}: " + ", ".join(str(k) for k in n) + f" (I = 10^-3 ... 10^-1.4; {sum(n)} in all)")

print("\n## local slopes between neighbouring I: -dlnL/dlnI (b), dln(chi)/dlnI (d)")
for m in MU_P:
    rr = runs_of(m)
    I = [r["inertial_number"] for r in rr]
    def local(key, sign):
        return " ".join(f"{sign * math.log(rr[k+1][key] / rr[k][key]) / math.log(I[k+1] / I[k]):.3f}"
                        for k in range(len(rr) - 1) if rr[k][key] > 0)
    print(f"mu_p = {m:g}: b local {local('lever', -1)}" + (f" | d local {local('sliding_fraction', 1)}" if m > 0 else ""))

print("\n## collisional part of mu for mu_p = 0.3: D~_coll ~ I^x (paper Fig. 6c: slope 0.6)")
rr = runs_of(0.3)
for lo in (0.0, 10 ** -2.5):
    sel = [r for r in rr if r["inertial_number"] >= lo]
    s, se, chi = loglog([r["inertial_number"] for r in sel], [r["dissipation_collisional"] for r in sel],
                        [r["dissipation_collisional_error"] for r in sel])
    print(f"I >= {lo:.4g} ({len(sel)} runs): x = {s:.3f} ± {se:.3f} (chi2/dof {chi:.3g})")
print("D~_slid for mu_p = 0.3: " + ", ".join(f"{r['dissipation_sliding']:.4f} ± {r['dissipation_sliding_error']:.4f}" for r in rr))

print("\n## Appendix 3 of the paper: zeta = <f_N>_S/(P D) and L_T/L at mu_p = 2 and 10 (paper: zeta ~ I^0.31, I^0.43;"
      " L_T/L ~ I^-0.28, I^-0.34)")
for m in (2.0, 10.0):
    rr = runs_of(m)
    I = [r["inertial_number"] for r in rr]
    print(f"mu_p = {m:g}: zeta = " + ", ".join(f"{r['zeta']:.4f} ± {r['zeta_error']:.4f}" for r in rr))
    s, se, _ = loglog(I, [r["lever_sliding"] / r["lever"] for r in rr])
    print(f"  L_T/L = " + ", ".join(f"{r['lever_sliding'] / r['lever']:.3f}" for r in rr) + f"; slope {s:.3f} ± {se:.3f} (unweighted)")
    if all(r["zeta"] > 0 for r in rr):
        s, se, _ = loglog(I, [r["zeta"] for r in rr], [r["zeta_error"] for r in rr])
        print(f"  zeta slope {s:.3f} ± {se:.3f}")
    else:
        print("  zeta < 0 in some runs: no power law (the mean normal force on sliding contacts is tensile)")

print("\n## energy balance: residual (mu - D~_coll - D~_slid)/mu and its statistical size")
print("(sigma adds the block-averaged errors of mu, D~_coll and D~_slid in quadrature; they fluctuate together,")
print(" so this overstates the residual's error and the pull is a lower bound on its significance)")
print("run                 residual  sigma  pull")
for m in MU_P:
    for r in runs_of(m):
        sig = math.sqrt(r["mu_error"] ** 2 + r["dissipation_collisional_error"] ** 2 +
                        r["dissipation_sliding_error"] ** 2) / r["mu"]
        print(f"mu_p = {m:<4g} I = {r['inertial_number']:.4g}  {r['energy_balance_residual']:+.3f}  {sig:.3f}  {r['energy_balance_residual'] / sig:+.1f}")

print("\n## stationarity: runs whose largest |drift| (11 fields) exceeds 3, and the field")
fields = ["inertial_number", "mu", "mu_stress", "phi", "lever", "sliding_fraction", "zeta", "lever_sliding",
          "dissipation_collisional", "dissipation_sliding", "dissipation_ratio"]
n = 0
for m in MU_P:
    for r in runs_of(m):
        d = {f: r.get(f + "_drift") for f in fields if r.get(f + "_drift") is not None}
        worst = max(d, key=lambda f: abs(d[f]))
        if abs(d[worst]) > 3:
            n += 1
        print(f"mu_p = {m:<4g} I = {r['inertial_number']:.4g}  score {r['stationarity_score']:5.1f} ({worst} {d[worst]:+.1f});"
              f" lever {d['lever']:+.1f}" + (f", chi {d['sliding_fraction']:+.1f}" if m > 0 else ""))
print(f"{n} of {len(rows)} runs have a score above 3")

if not os.path.isdir(runs_dir):
    print(f"\n# Part 2 skipped: {runs_dir} not found")
    sys.exit(0)
import h5py

print(f"\n# Part 2: from the run directories under {runs_dir}")
print("\n## first vs second half of production (unweighted means of the sampled series; lever at the measured shear rate)")
half = {}
for m in MU_P:
    for r in runs_of(m):
        name = os.path.basename(r["source"])
        with h5py.File(os.path.join(runs_dir, name, "trajectory.h5"), "r") as f:
            o = f["/observables"]
            v = {k: o[k]["value"][:] for k in ("phi", "lever", "sliding_fraction", "mu", "inertial_number",
                                               "dissipation_collisional", "dissipation_sliding",
                                               "sliding_spring_storage", "dissipation_wall")}
        h = len(v["phi"]) // 2
        half[name] = {k: (np.nanmean(a[:h]), np.nanmean(a[h:]), np.nanmean(a)) for k, a in v.items()}
        # The sampled lever divides by the imposed shear rate; the summary's (and so this file's)
        # by the measured one, as I: times I_target / I over the same samples (docs/PHYSICS.md).
        half[name]["lever"] = tuple(l * r["inertial_number_target"] / i
                                    for l, i in zip(half[name]["lever"], half[name]["inertial_number"]))
        p = half[name]["phi"]
        print(f"{name:18} phi {p[0]:.5f} -> {p[1]:.5f} ({p[1] - p[0]:+.5f})  lever {half[name]['lever'][0]:.3f} -> {half[name]['lever'][1]:.3f}")

print("\n## exponents from the second half of production only (unweighted log-log, 5 runs)")
for m in MU_P:
    rr = runs_of(m)
    names = [os.path.basename(r["source"]) for r in rr]
    I2 = [half[n]["inertial_number"][1] for n in names]
    sb, eb, _ = loglog(I2, [half[n]["lever"][1] for n in names])
    line = f"mu_p = {m:g}: b = {-sb:.3f} ± {eb:.3f}"
    sa, ea, _ = loglog([half[n]["inertial_number"][2] for n in names], [half[n]["lever"][2] for n in names])
    line += f" (whole production, unweighted: {-sa:.3f} ± {ea:.3f})"
    if m > 0:
        sd, ed, _ = loglog(I2, [half[n]["sliding_fraction"][1] for n in names])
        sd0, ed0, _ = loglog([half[n]["inertial_number"][2] for n in names], [half[n]["sliding_fraction"][2] for n in names])
        line += f"; d = {sd:.3f} ± {ed:.3f} (whole: {sd0:.3f} ± {ed0:.3f})"
    print(line)

print("\n## energy balance with the two terms the residual leaves out (production means)")
print("run                 residual  sliding_spring_storage  dissipation_wall  (mu - D_coll - D_slid + storage - D_wall)/mu")
for m in MU_P:
    for r in runs_of(m):
        n = os.path.basename(r["source"])
        g = {k: half[n][k][2] for k in half[n]}
        corr = (g["mu"] - g["dissipation_collisional"] - g["dissipation_sliding"] + g["sliding_spring_storage"]
                - g["dissipation_wall"]) / g["mu"]
        print(f"{n:18} {r['energy_balance_residual']:+.3f}  {g['sliding_spring_storage']:.4f}  {g['dissipation_wall']:.4f}  {corr:+.3f}")
