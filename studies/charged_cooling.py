"""The paper's own route to g_chs: free cooling of charged inelastic spheres, the contact value
read off the dissipation rate (and the collision rate) as Γ = q²/(d m T(t)) grows, against the
equilibrium curves g_hs exp(−Γ f(ν)) of the ±1 % sweep (data/full/fit.json).

    # runs (several seeds; a finished run is skipped, so an interrupted invocation resumes)
    python studies/charged_cooling.py run --restitution 0.9 --nu 0.05 0.1 --seeds 1-12
    # analysis: pooled bins, comparison.json, overlay.json, figures
    python studies/charged_cooling.py analyse

Runs: ``chargedgas.cooling.run_cooling`` (N = 500 by default, Γ from 0.5 to 12, windows of
0.1/(1 − e²) collisions per particle, i.e. ≈ 3 % of cooling each), written as they come to
data/charged_cooling/e<e>/nu<ν>/seed<s>/cooling.{csv,json}.

Pooling (``pool``): bins of width Δln Γ = 0.1 on a fixed grid.  In every bin each seed gives a
ratio of sums over its windows in the bin,

    g_diss = Σ loss / (V k0 n² Σ ∫T^{3/2} dt),   g_kin = Σ (−ΔE_kin) / (V k0 n² Σ ∫T^{3/2} dt),
    g_coll = Σ 2 N_coll/N / (4√π n Σ ∫√T dt),

and the same divided by the equilibrium model at each window's Γ (the denominators weighted
by g_model(Γ_w)).  The bin value is the mean over seeds and its error the scatter between
seeds / √n_seeds (seeds are independent, so this error includes every correlation inside a
run; with fewer than 6 seeds the windows are pooled and the error comes from their scatter);
bins with fewer than 3 seeds (or 3 windows) are dropped, and so are the windows before τ_c = 2
collisions per particle (the relaxation from the elastic start to the cooling state) and the
windows of bins that reach above the stop coupling (selected by the stopping rule).
Reference models: (a) the per-point equilibrium f(ν, Γ) of data/full interpolated linearly
in Γ (the equilibrium contact value itself), (b) the per-ν f of the primary fit (one f per ν,
f_table), (c) the c0/c1 curve f = 1 − c0 ν^(1/3) + c1 ν^(2/3).

Writes data/charged_cooling/comparison.json, overlay.json (input of
``chargedgas.study.plots.plot_cooling``), docs/figures/fit_cooling.png (overlay),
docs/figures/cooling_ratios.png and docs/figures/cooling_factorisation.png.  A cooling gas is
not in equilibrium (its structure lags behind the falling T), so agreement with the
equilibrium curve is a result to check, not an identity.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import chargedgas  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "data" / "charged_cooling"
FIG = ROOT / "docs" / "figures"
FIT = ROOT / "data" / "full" / "fit.json"
BIN_WIDTH = 0.1  # in ln Γ
MIN_SEEDS = 3
#: below this many seeds the error of a bin comes from the scatter of its windows (pooled over
#: the seeds) instead of the scatter between seeds: a standard deviation of 3–5 values is
#: itself uncertain by ±35–50 %, and a weighted mean over bins then favours the bins whose
#: error came out small by chance
SEEDS_FOR_SEED_SCATTER = 6
#: windows that end before this many collisions per particle are left out of the pooling: the
#: switch from the elastic equilibrium to e_n < 1 is followed by a relaxation of the velocity
#: distribution and of the structure over a few collisions per particle (visible as a high
#: first bin at e_n = 0.7); the homogeneous cooling state is what is compared
TRANSIENT_TAU = 2.0
SQRT_PI = math.sqrt(math.pi)


def _seeds(spec: str) -> list[int]:
    out: list[int] = []
    for part in spec.split(","):
        if "-" in part:
            a, b = part.split("-")
            out.extend(range(int(a), int(b) + 1))
        else:
            out.append(int(part))
    return out


def run_dir(e: float, nu: float, seed: int, out: Path = OUT, charged: bool = True) -> Path:
    return out / (f"e{e:g}" if charged else f"e{e:g}_q0") / f"nu{nu:g}" / f"seed{seed}"


def cmd_run(args) -> int:
    from chargedgas.cooling import WindowWriter, run_cooling

    wc = args.window_collisions or 0.1 / (1.0 - args.restitution**2)
    for nu in args.nu:
        for seed in _seeds(args.seeds):
            charged = args.start_coupling > 0
            d = run_dir(args.restitution, nu, seed, Path(args.out), charged)
            meta = d / "cooling.json"
            if meta.is_file():
                s = json.loads(meta.read_text())["summary"]
                if s["stop_reason"] in ("stop_coupling reached", "duration reached"):
                    print(f"skip {d} (done)", file=sys.stderr)
                    continue
            writer = WindowWriter(d)
            try:
                res = run_cooling(args.particles, nu, args.restitution, args.start_coupling,
                                  stop_coupling=args.stop_coupling if charged else None,
                                  duration=args.duration,
                                  seed=seed, window_collisions=wc,
                                  window_time=args.window_time,
                                  max_wall_seconds=args.max_wall, progress=False,
                                  on_window=writer)
            finally:
                writer.close()
            res.parameters["command"] = ("python studies/charged_cooling.py "
                                         + " ".join(sys.argv[1:]))
            res.write(d)
            s = res.summary
            print(f"e={args.restitution:g} ν={nu:g} seed={seed}: {s['windows']} windows, "
                  f"Γ_end={s['final_coupling']:.3g}, {s['stop_reason']}, "
                  f"{s['wall_seconds']:.0f} s (max window {s['max_window_wall_seconds']:.1f} s,"
                  f" max flow fraction {s['max_flow_fraction']:.3f})", file=sys.stderr,
                  flush=True)
    return 0


# --------------------------------------------------------------------------------------------
# analysis
# --------------------------------------------------------------------------------------------
def load_runs(out: Path = OUT) -> dict:
    """{(e, ν): [(parameters, summary, {column: array}), ...]} of every finished charged run;
    uncharged controls (Γ0 = 0) under the key (e, ν, "q0")."""
    import csv

    runs: dict = {}
    for meta in sorted(out.glob("e*/nu*/seed*/cooling.json")):
        m = json.loads(meta.read_text())
        with (meta.parent / "cooling.csv").open() as fh:
            rows = list(csv.DictReader(fh))
        if not rows:
            continue
        cols = {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
        p = m["parameters"]
        key = (p["restitution"], p["packing_fraction"])
        if p["coupling_start"] == 0.0:
            key = (*key, "q0")
        runs.setdefault(key, []).append(
            (p, m["summary"], cols))
    return runs


def equilibrium_points(fit: dict, nu: float):
    """(Γ, f, δf) of the equilibrium state points at ν, sorted in Γ; replicas of one target Γ
    (independent repeats in fit.json) are combined: error-weighted mean of f and of the
    measured Γ, δf = (Σ 1/δf²)^(−1/2)."""
    fp = fit["f_points"]
    target = fp.get("coupling_target", fp["coupling"])
    groups: dict = {}
    for i, x in enumerate(fp["packing_fraction"]):
        if abs(x - nu) < 1e-9:
            groups.setdefault(round(float(target[i]), 6), []).append(i)
    rows = []
    for idx in groups.values():
        w = np.array([fp["f_error"][i] ** -2.0 for i in idx])
        f = np.array([fp["f"][i] for i in idx])
        g = np.array([fp["coupling"][i] for i in idx])
        rows.append((float(np.sum(w * g) / w.sum()), float(np.sum(w * f) / w.sum()),
                     float(w.sum() ** -0.5)))
    rows.sort()
    a = np.array(rows)
    return a[:, 0], a[:, 1], a[:, 2]


class Reference:
    """Equilibrium g(ν, Γ) = g_hs exp(−Γ f): ``kind`` 'points' (per-point f of the sweep,
    linear in Γ, constant beyond the end points), 'per_nu' (one f per ν), 'c0c1'."""

    def __init__(self, fit: dict, nu: float, kind: str) -> None:
        from chargedgas.theory import g_hs

        self.kind, self.nu, self.ghs = kind, nu, float(g_hs(nu))
        if kind == "points":
            self.g_pts, self.f_pts, self.fe_pts = equilibrium_points(fit, nu)
        elif kind == "per_nu":
            ft = fit["f_table"]
            k = [i for i, x in enumerate(ft["packing_fraction"]) if abs(x - nu) < 1e-9][0]
            self.f0, self.f0_err = ft["f"][k], ft["f_error"][k]
        elif kind == "c0c1":
            c0, c1 = fit["c0"]["value"], fit["c1"]["value"]
            x = nu ** (1 / 3)
            self.f0 = 1.0 - c0 * x + c1 * x * x
            grad = np.array([-x, x * x])
            self.f0_err = float(np.sqrt(grad @ np.asarray(fit["covariance"]) @ grad))
        else:
            raise ValueError(f"unknown reference kind {kind!r}")

    def f(self, gamma):
        gamma = np.asarray(gamma, float)
        if self.kind == "points":
            return np.interp(gamma, self.g_pts, self.f_pts)
        return np.full_like(gamma, self.f0)

    def __call__(self, gamma):
        gamma = np.asarray(gamma, float)
        return self.ghs * np.exp(-gamma * self.f(gamma))

    def rel_error(self, gamma):
        """Relative error of the reference g from the error of f: Γ δf (points: δf
        interpolated between the state points, an upper bound for the interpolation)."""
        gamma = np.asarray(gamma, float)
        if self.kind == "points":
            return gamma * np.interp(gamma, self.g_pts, self.fe_pts)
        return gamma * self.f0_err

    def label(self) -> str:
        return {"points": "equilibrium points f(ν, Γ)", "per_nu": "per-ν f (primary fit)",
                "c0c1": "c0/c1 curve"}[self.kind]


ESTIMATORS = ("g_dissipation", "g_dissipation_kinetic", "g_collisions")


def _per_window(p: dict, c: dict):
    """Numerator and denominator of each estimator per window (pooled as ratios of sums)."""
    n_part = p["n_particles"]
    nu = p["packing_fraction"]
    e = p["restitution"]
    vol = n_part * math.pi / 6.0 / nu
    n = n_part / vol
    k0 = 2.0 * SQRT_PI * (1.0 - e * e)
    kin = c["kinetic_energy"]
    kin_prev = np.concatenate([[np.nan], kin[:-1]])
    # the first window's −ΔE_kin needs the kinetic energy at the start: E_kin + loss + ΔE_C
    # is not stored, so that window is left out of the kinetic variant
    num = {"g_dissipation": c["loss"],
           "g_dissipation_kinetic": kin_prev - kin,
           "g_collisions": 2.0 * c["collisions"] / n_part}
    den = {"g_dissipation": vol * k0 * n * n * c["exposure_loss"],
           "g_dissipation_kinetic": vol * k0 * n * n * c["exposure_loss"],
           "g_collisions": 4.0 * SQRT_PI * n * c["exposure_collisions"]}
    return num, den


def pool(group: list, ref: Reference | None = None, width: float = BIN_WIDTH,
         lo: float = math.log(0.5)) -> dict:
    """Per-bin mean over seeds of the ratio-of-sums estimate (÷ ``ref`` if given) and its
    standard error from the scatter between seeds (module docstring).  With fewer than
    ``SEEDS_FOR_SEED_SCATTER`` seeds the windows of all seeds are pooled instead: one ratio of
    sums per bin, its error from the scatter of the windows (ratio-estimator standard error,
    windows taken as independent; bins with < 3 windows dropped)."""
    by_seed = len(group) >= SEEDS_FOR_SEED_SCATTER
    per_seed: dict = {k: {} for k in ESTIMATORS}
    per_win: dict = {k: {} for k in ESTIMATORS}
    gam_seed: dict = {}
    for p, _s, c in group:
        gam = c["coupling"]
        b = np.floor((np.log(gam) - lo) / width).astype(int)
        # the transient windows are assigned to no bin, and so are the windows of bins that
        # reach above the run's stop: the stopping window is selected by its own fluctuation
        # (more collisions → more cooling → larger Γ), so a bin that only some windows reach
        # before the stop is biased high (13 % in the top bin at e = 0.9, ν = 0.1)
        keep = c["tau_c"] >= TRANSIENT_TAU
        if p.get("stop_coupling"):
            keep &= np.exp(lo + (b + 1) * width) <= p["stop_coupling"]
        b = np.where(keep, b, -10**6)
        num, den = _per_window(p, c)
        gm = ref(gam) if ref is not None else np.ones_like(gam)
        for key in ESTIMATORS:
            ok = np.isfinite(num[key]) & np.isfinite(den[key]) & (b > -10**6)
            for k in np.unique(b[ok]):
                s = ok & (b == k)
                per_seed[key].setdefault(int(k), []).append(
                    float(num[key][s].sum() / (den[key][s] * gm[s]).sum()))
                per_win[key].setdefault(int(k), []).extend(
                    zip(num[key][s], den[key][s] * gm[s], strict=True))
        for k in np.unique(b[b > -10**6]):
            s = b == k
            # exposure-weighted mean Γ of the bin
            w = c["exposure_loss"][s]
            gam_seed.setdefault(int(k), []).append(float(np.sum(w * gam[s]) / np.sum(w)))
    out = {"pooling": "seeds" if by_seed else "windows"}
    if by_seed:
        bins = sorted(k for k, v in per_seed["g_dissipation"].items() if len(v) >= MIN_SEEDS)
    else:
        bins = sorted(k for k, v in per_win["g_dissipation"].items() if len(v) >= 3)
    out["coupling"] = [float(np.mean(gam_seed[k])) for k in bins]
    if ref is not None:
        out["reference_rel_error"] = ref.rel_error(out["coupling"]).tolist()
    out["bin_lo"] = [float(math.exp(lo + k * width)) for k in bins]
    for key in ESTIMATORS:
        vals, errs, cnt = [], [], []
        for k in bins:
            if by_seed:
                v = np.array(per_seed[key].get(k, []))
                ok = v.size >= MIN_SEEDS
                vals.append(float(v.mean()) if ok else math.nan)
                errs.append(float(v.std(ddof=1) / math.sqrt(v.size)) if ok else math.nan)
                cnt.append(int(v.size))
            else:
                a = np.array(per_win[key].get(k, [])).reshape(-1, 2)
                if a.shape[0] < 3:
                    vals.append(math.nan)
                    errs.append(math.nan)
                else:
                    r = a[:, 0].sum() / a[:, 1].sum()
                    nw = a.shape[0]
                    vals.append(float(r))
                    errs.append(float(np.sqrt(np.sum((a[:, 0] - r * a[:, 1]) ** 2)
                                              / (nw * (nw - 1))) / a[:, 1].mean()))
                cnt.append(int(a.shape[0]))
        out[key], out[key + "_error"] = vals, errs
        out[key + ("_seeds" if by_seed else "_windows")] = cnt
    return out


def _wmean(x, err, sel=None, ref_err=None):
    """Weighted mean of the bins (statistical ``error``); with ``ref_err`` (relative error of
    the reference per bin, correlated between neighbouring bins since they share state points)
    its weighted mean is added as a fully correlated part: ``error_total``."""
    x, err = np.asarray(x, float), np.asarray(err, float)
    ok = np.isfinite(x) & np.isfinite(err) & (err > 0)
    if sel is not None:
        ok &= sel
    if not ok.any():
        return {"value": math.nan, "error": math.nan, "chi2_vs_1": math.nan,
                "chi2_vs_mean": math.nan, "n_bins": 0}
    w = 1.0 / err[ok] ** 2
    m = float(np.sum(w * x[ok]) / np.sum(w))
    extra = {}
    if ref_err is not None:
        re = float(np.sum(w * np.asarray(ref_err, float)[ok]) / np.sum(w))
        extra = {"reference_error": m * re,
                 "error_total": math.hypot(float(np.sum(w) ** -0.5), m * re)}
    chi2m = float(np.sum(((x[ok] - m) / err[ok]) ** 2))
    scale = math.sqrt(chi2m / (ok.sum() - 1)) if ok.sum() > 1 else 1.0
    extra["error_scaled"] = float(np.sum(w) ** -0.5) * max(1.0, scale)
    return {"value": m, "error": float(np.sum(w) ** -0.5), **extra,
            "chi2_vs_1": float(np.sum(((x[ok] - 1.0) / err[ok]) ** 2)),
            "chi2_vs_mean": float(np.sum(((x[ok] - m) / err[ok]) ** 2)),
            "n_bins": int(ok.sum())}


RANGES = {"gamma_lt_2": (0.0, 2.0), "gamma_2_to_5": (2.0, 5.0), "gamma_ge_5": (5.0, 1e9),
          "all": (0.0, 1e9)}


def analyse(out: Path = OUT, fit_path: Path = FIT, fig_dir: Path = FIG) -> dict:
    fit = json.loads(Path(fit_path).read_text())
    runs = load_runs(out)
    comparison: dict = {
        "fit": str(Path(fit_path).relative_to(ROOT)) if Path(fit_path).is_relative_to(ROOT)
        else str(fit_path),
        "pooling": "per ln Γ bin (width 0.1): ratio of sums over each seed's windows, mean "
                   "over seeds, error = std between seeds/√n_seeds; bins with < 3 seeds "
                   "dropped",
        "references": {k: Reference.label(type("R", (), {"kind": k})())
                       for k in ("points", "per_nu", "c0c1")},
        "groups": [],
    }
    comparison["uncharged_controls"] = [control(k, g) for k, g in sorted(runs.items())
                                        if len(k) == 3]
    for key_, group in sorted((k, g) for k, g in runs.items() if len(k) == 2):
        e, nu = key_
        entry = {"restitution": e, "packing_fraction": nu, "seeds": len(group),
                 "n_particles": group[0][0]["n_particles"],
                 "seed_list": sorted(p["seed"] for p, _, _ in group),
                 "wall_seconds": float(sum(s["wall_seconds"] for _, s, _ in group)),
                 "max_window_wall_seconds": float(max(s["max_window_wall_seconds"]
                                                      for _, s, _ in group)),
                 "max_flow_fraction": float(max(s["max_flow_fraction"] for _, s, _ in group)),
                 "loss_ratio": _wmean([s["loss_ratio"] for _, s, _ in group],
                                      [s["loss_ratio_error"] for _, s, _ in group]),
                 "energy_error_fraction": [s["energy_error_fraction"] for _, s, _ in group]}
        if len(group) < SEEDS_FOR_SEED_SCATTER:
            entry["note"] = (f"fewer than {MIN_SEEDS} seeds: windows pooled, errors from "
                             "the scatter of the windows")
        entry["g"] = pool(group)
        entry["ratios"] = {}
        entry["summary"] = {}
        for kind in ("points", "per_nu", "c0c1"):
            ref = Reference(fit, nu, kind)
            r = pool(group, ref)
            entry["ratios"][kind] = r
            gam = np.asarray(r["coupling"])
            summ = {}
            for key in ESTIMATORS:
                summ[key] = {name: _wmean(r[key], r[key + "_error"], (gam >= a) & (gam < b),
                                          r["reference_rel_error"])
                             for name, (a, b) in RANGES.items()}
            entry["summary"][kind] = summ
        comparison["groups"].append(entry)
    comparison["factorisation"] = factorisation(comparison)
    comparison["kinetic_variant"] = kinetic_variant(comparison)
    comparison["version"] = chargedgas.__version__
    (out / "comparison.json").write_text(json.dumps(comparison, indent=1))
    write_overlay(comparison, out)
    figures(comparison, fit, fig_dir)
    return comparison


def control(key: tuple, group: list) -> dict:
    """Uncharged cooling runs: whole-run ratio of sums per seed ÷ the Enskog value g_hs(ν)
    (collision rate, collisional loss) and the loss per collision, mean ± scatter/√n."""
    from chargedgas.theory import g_hs

    e, nu, _ = key
    out = {"restitution": e, "packing_fraction": nu, "seeds": len(group),
           "reference": "g_hs(ν) (Carnahan–Starling), Enskog"}
    for est in ("g_collisions", "g_dissipation"):
        vals = []
        for p, _s, c in group:
            num, den = _per_window(p, c)
            ok = c["tau_c"] >= TRANSIENT_TAU  # as for the charged runs
            vals.append(num[est][ok].sum() / den[est][ok].sum() / float(g_hs(nu)))
        v = np.array(vals)
        out[est] = {"value": float(v.mean()), "error": float(v.std(ddof=1) / math.sqrt(v.size))}
    lr = np.array([np.sum(c["loss"][c["tau_c"] >= TRANSIENT_TAU])
                   / np.sum((c["collisions"] * (1 - e * e) * c["temperature"])
                            [c["tau_c"] >= TRANSIENT_TAU]) for _, _, c in group])
    out["loss_ratio"] = {"value": float(lr.mean()),
                         "error": float(lr.std(ddof=1) / math.sqrt(lr.size))}
    out["final_temperature"] = float(np.mean([s["final_temperature"] for _, s, _ in group]))
    return out


def excess_heat_capacity(nu: float, points: Path = ROOT / "data" / "full" / "points.csv"):
    """c_ex(Γ) = d(E_C/N)/dT at fixed q from the equilibrium Coulomb energies of the sweep
    (N = 500 points at this ν): h(Γ) = E_C/(N T) fitted with the OCP form
    aΓ + bΓ^{1/4} + cΓ^{−1/4} + d, so c_ex = h − Γh' = (3/4)bΓ^{1/4} + (5/4)cΓ^{−1/4} + d
    (the Madelung/background part aΓ, linear in q², drops out).  Returns (function, fit info)."""
    import csv

    from scipy.optimize import curve_fit

    with Path(points).open() as fh:
        rows = [r for r in csv.DictReader(fh)
                if abs(float(r["packing_fraction"]) - nu) < 1e-9 and r["n_particles"] == "500"]
    gam = np.array([float(r["coupling"]) for r in rows])
    h = np.array([float(r["coulomb_energy"]) / 500.0 / float(r["temperature"]) for r in rows])

    def form(g, a, b, c, d):
        return a * g + b * g**0.25 + c * g**-0.25 + d

    par, _ = curve_fit(form, gam, h)
    info = {"parameters_a_b_c_d": par.tolist(), "points": int(gam.size),
            "rms_residual": float(np.std(h - form(gam, *par))),
            "coupling_range": [float(gam.min()), float(gam.max())]}
    g_min = float(gam.min())

    def cex(g):
        g = np.asarray(g, float)
        gc = np.maximum(g, g_min)
        c = 0.75 * par[1] * gc**0.25 + 1.25 * par[2] * gc**-0.25 + par[3]
        # below the measured range the fitted Γ^{−1/4} term would diverge; Debye–Hückel gives
        # u_ex ∝ −T Γ^{3/2}, i.e. c_ex ∝ Γ^{3/2} → 0
        return np.where(g < g_min, c * (g / g_min) ** 1.5, c)

    info["below_range"] = "c_ex(Γ_min)·(Γ/Γ_min)^{3/2} (Debye–Hückel scaling)"
    return cex, info


def kinetic_variant(comparison: dict) -> list:
    """−dE_kin/dt ÷ collisional loss, measured per bin, against the quasi-equilibrium
    prediction (3/2)/(3/2 + c_ex(Γ)) from d(E_kin + E_C)/dt = −Ė_loss with E_C = E_C(T)."""
    out = []
    for g in comparison["groups"]:
        if "g" not in g:
            continue
        cex, info = excess_heat_capacity(g["packing_fraction"])
        b = g["g"]
        gam = np.asarray(b["coupling"])
        rk = np.asarray(b["g_dissipation_kinetic"]) / np.asarray(b["g_dissipation"])
        # errors combined as if independent (they are positively correlated: conservative)
        rke = rk * np.hypot(np.asarray(b["g_dissipation_kinetic_error"])
                            / np.asarray(b["g_dissipation_kinetic"]),
                            np.asarray(b["g_dissipation_error"]) / np.asarray(b["g_dissipation"]))
        pred = 1.5 / (1.5 + cex(gam))
        q, qe = rk / pred, rke / pred
        out.append({"restitution": g["restitution"], "packing_fraction": g["packing_fraction"],
                    "coupling": gam.tolist(), "measured": rk.tolist(), "measured_error":
                    rke.tolist(), "predicted": pred.tolist(), "heat_capacity_fit": info,
                    "measured_over_predicted": {name: _wmean(q, qe, (gam >= lo) & (gam < hi))
                                                for name, (lo, hi) in RANGES.items()}})
    return out


def factorisation(comparison: dict) -> list:
    """g_dissipation/g(model) of each e_n against e_n = 0.9 at the same ν, bin by bin:
    the difference and its z-score per Γ range (k = k0(e)·g_chs predicts 0)."""
    by = {(g["restitution"], g["packing_fraction"]): g for g in comparison["groups"]
          if "ratios" in g}
    out = []
    for (e, nu), g in sorted(by.items()):
        base = by.get((0.9, nu))
        if e == 0.9 or base is None:
            continue
        item = {"restitution": e, "packing_fraction": nu, "against": 0.9}
        for key in ESTIMATORS:
            a, b = g["ratios"]["points"], base["ratios"]["points"]
            ka = {round(x, 9): i for i, x in enumerate(a["bin_lo"])}
            common = [(ka[round(x, 9)], j) for j, x in enumerate(b["bin_lo"])
                      if round(x, 9) in ka]
            if not common:
                continue
            ia, ib = map(list, zip(*common, strict=False))
            ra, ea = np.asarray(a[key])[ia], np.asarray(a[key + "_error"])[ia]
            rb, eb = np.asarray(b[key])[ib], np.asarray(b[key + "_error"])[ib]
            gam = np.asarray(a["coupling"])[ia]
            q = ra / rb
            qe = q * np.hypot(ea / ra, eb / rb)
            item[key] = {"coupling": gam.tolist(), "ratio": q.tolist(), "ratio_error": qe.tolist()}
            item[key + "_summary"] = {name: _wmean(q, qe, (gam >= lo) & (gam < hi))
                                      for name, (lo, hi) in RANGES.items()}
            # the same ratio of the uncharged controls (hard-sphere cooling state, ÷ g_hs):
            # what is left after dividing by it is the e-dependence of the Coulomb factor
            ctl = {(u["restitution"], u["packing_fraction"]): u
                   for u in comparison.get("uncharged_controls", [])}
            if key in ("g_collisions", "g_dissipation") and (e, nu) in ctl and (0.9, nu) in ctl:
                ca, cb = ctl[(e, nu)][key], ctl[(0.9, nu)][key]
                cr = ca["value"] / cb["value"]
                cre = cr * math.hypot(ca["error"] / ca["value"], cb["error"] / cb["value"])
                allr = item[key + "_summary"]["all"]
                dr = allr["value"] / cr
                item[key + "_uncharged_ratio"] = {"value": cr, "error": cre}
                item[key + "_coulomb_factor_ratio"] = {
                    "value": dr, "error": dr * math.hypot(allr["error"] / allr["value"],
                                                          cre / cr),
                    "definition": "(charged e / charged 0.9, all Γ) ÷ (uncharged e / "
                                  "uncharged 0.9)"}
        out.append(item)
    return out


def write_overlay(comparison: dict, out: Path) -> None:
    """overlay.json for ``plots.plot_cooling`` (e_n = 0.9 groups; other e_n under "extra")."""
    runs, extra = [], []
    for g in comparison["groups"]:
        if "g" not in g:
            continue
        r = {"packing_fraction": g["packing_fraction"], "restitution": g["restitution"],
             "seeds": g["seeds"], "coupling": g["g"]["coupling"]}
        for key, name in (("g_dissipation", "g"), ("g_dissipation_kinetic", "g_kinetic"),
                          ("g_collisions", "g_collisions")):
            r[name] = g["g"][key]
            r[name + "_error"] = g["g"][key + "_error"]
        (runs if g["restitution"] == 0.9 else extra).append(r)
    overlay = {"runs": runs, "extra": extra,
               "estimator": "g (collisional loss), g_kinetic (−dE_kin/dt), g_collisions",
               "command": "python studies/charged_cooling.py analyse",
               "version": chargedgas.__version__}
    tmp = out / "overlay.tmp"
    tmp.write_text(json.dumps(overlay, indent=1))
    tmp.replace(out / "overlay.json")


def figures(comparison: dict, fit: dict, fig_dir: Path) -> None:
    from chargedgas.study import plots

    fig_dir.mkdir(parents=True, exist_ok=True)
    overlay = json.loads((OUT / "overlay.json").read_text())
    fig, ax = plt.subplots(figsize=(7.2, 5.0), layout="constrained")
    plots.plot_cooling(overlay, fit, ax)
    fig.savefig(fig_dir / "fit_cooling.png", dpi=130)
    plt.close(fig)
    groups = [g for g in comparison["groups"] if "ratios" in g]
    e09 = [g for g in groups if g["restitution"] == 0.9]
    if e09:
        fig, axes = plt.subplots(len(e09), 3, figsize=(13, 3.6 * len(e09)), squeeze=False,
                                 layout="constrained", sharex=True)
        for row, g in zip(axes, e09, strict=False):
            for ax, kind in zip(row, ("points", "per_nu", "c0c1"), strict=False):
                r = g["ratios"][kind]
                gam = np.asarray(r["coupling"])
                for key, mk, lab in (("g_dissipation", "o", "collisional loss"),
                                     ("g_dissipation_kinetic", "x", "−dE_kin/dt"),
                                     ("g_collisions", "s", "collision rate")):
                    ax.errorbar(gam, r[key], r[key + "_error"], fmt=mk, ms=3, capsize=1,
                                label=lab)
                ax.axhline(1.0, color="k", lw=0.8)
                ax.set_xscale("log")
                ax.set_title(f"ν = {g['packing_fraction']:g}, e = 0.9, {g['seeds']} seeds: "
                             f"÷ {Reference.label(type('R', (), {'kind': kind})())}",
                             fontsize=8)
                ax.set_ylabel("g(cooling) / g(equilibrium)")
                ax.set_xlabel("Γ(t)")
            row[0].legend(fontsize=7)
        fig.savefig(fig_dir / "cooling_ratios.png", dpi=120)
        plt.close(fig)
    if comparison["factorisation"] or groups:
        nus = sorted({g["packing_fraction"] for g in groups})
        fig, axes = plt.subplots(1, len(nus), figsize=(5.5 * len(nus), 4.2), squeeze=False,
                                 layout="constrained")
        for ax, nu in zip(axes[0], nus, strict=False):
            for k, g in enumerate(sorted((g for g in groups if g["packing_fraction"] == nu),
                                         key=lambda g: g["restitution"])):
                r = g["ratios"]["points"]
                ax.errorbar(np.asarray(r["coupling"]) * (1 + 0.01 * k), r["g_dissipation"],
                            r["g_dissipation_error"], fmt="o", ms=3, capsize=1,
                            label=f"e = {g['restitution']:g} ({g['seeds']} seeds)")
            ax.axhline(1.0, color="k", lw=0.8)
            ax.set_xscale("log")
            ax.set_xlabel("Γ(t)")
            ax.set_ylabel("g_dissipation / g(equilibrium points)")
            ax.set_title(f"factorisation k = k0(e)·g_chs, ν = {nu:g}", fontsize=9)
            ax.legend(fontsize=7)
        fig.savefig(fig_dir / "cooling_factorisation.png", dpi=120)
        plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="cooling runs, one per (ν, seed)")
    r.add_argument("--nu", type=float, nargs="+", default=[0.05, 0.1])
    r.add_argument("--particles", type=int, default=500)
    r.add_argument("--restitution", type=float, default=0.9)
    r.add_argument("--start-coupling", type=float, default=0.5)
    r.add_argument("--stop-coupling", type=float, default=12.0)
    r.add_argument("--duration", type=float, default=None)
    r.add_argument("--window-collisions", type=float, default=None,
                   help="collisions per particle per window (default 0.1/(1 − e²))")
    r.add_argument("--window-time", type=float, default=None)
    r.add_argument("--seeds", default="1-12", help="e.g. 1-12 or 1,3,5")
    r.add_argument("--max-wall", type=float, default=900.0, help="cap per run, seconds")
    r.add_argument("--out", default=str(OUT))
    a = sub.add_parser("analyse", help="pool the runs, comparison.json, figures")
    a.add_argument("--fit", default=str(FIT))
    args = ap.parse_args(argv)
    if args.cmd == "run":
        return cmd_run(args)
    t0 = time.perf_counter()
    comp = analyse(fit_path=Path(args.fit))
    for g in comp["groups"]:
        if "summary" not in g:
            continue
        s = g["summary"]["points"]
        print(f"e={g['restitution']:g} ν={g['packing_fraction']:g} ({g['seeds']} seeds): "
              + ", ".join(f"{k}: {s[k]['all']['value']:.4f} ± {s[k]['all']['error']:.4f}"
                          for k in ESTIMATORS))
    print(f"analysis {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
