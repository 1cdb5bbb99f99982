"""Haff's law and the Coulomb-barrier crossover of a freely cooling charged gas.

    python studies/cooling_crossover.py run      # one long history, windows written as they come
    python studies/cooling_crossover.py analyse  # fits, data/charged_cooling/crossover/fit.json,
                                                 # docs/figures/cooling_crossover.png

Above the barrier (Γ f(ν) ≪ 1) the gas cools like Haff's hard spheres,
T(t) = T0/(1 + t/t_H)², t_H = 3/(k0 n g_hs √T0) (from d(3/2 T)/dt = −(n/2) k0 g T^{3/2}...
written per particle: dT/dt = −(2/3) k0 n d² g T^{3/2}, k0 = 2√π(1 − e²)).  Once the barrier
B = E_q f(ν) (E_q = q²/d) exceeds T, collisions need thermal activation, g = g_hs e^{−B/T}, and
with y = B/T the cooling law dT/dt = −A T^{3/2} e^{−y} (A = (2/3) k0 n g_hs / c, c the heat
capacity per particle ÷ 3/2) integrates to

    e^y y^{−1/2} = (t − t*)/t0,   t0 = 1/(A √B),

i.e. y = ln(t/t0) + ½ ln y + o(1) for t ≫ t*, and T ln(t/t0) = B (1 − ln y/(2y) + …) → B.
So T ln t tends to E_q f only logarithmically slowly; t0 is the Haff time of a gas at the
barrier temperature T = B (the time one thermal collision takes there, divided by the cooling
per collision).  ``analyse`` fits B and t0 to the late windows (y > 3) with the ½ ln y term
(and, for comparison, without it), and compares B with q² f(ν, Γ) from data/full/fit.json.
It also integrates dT/dt = −(2/3) k0 n T^{3/2} g_eq(ν, q²/T) (the measured equilibrium contact
value, no free parameter, kinetic energy only) from the first window: the gap between that
curve and the data is the Coulomb energy released on cooling (−dE_kin/dt < loss rate).

Parameters (default): N = 500, ν = 0.05, e_n = 0.7, Γ0 = 0.02 at T0 = 1 (q² = 0.02, so the
Haff regime spans T = 1 … ~0.02 and the barrier B = q² f ≈ 0.0064), up to Γ = 25 (B/T ≈ 7.5).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402
from scipy.optimize import least_squares  # noqa: E402

import chargedgas  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "data" / "charged_cooling" / "crossover"
FIT = ROOT / "data" / "full" / "fit.json"
FIG = ROOT / "docs" / "figures" / "cooling_crossover.png"
SQRT_PI = math.sqrt(math.pi)


def cmd_run(args) -> int:
    from chargedgas.cooling import WindowWriter, run_cooling

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    # enough to analyse the windows already written if the run is stopped before its end
    (out / "parameters.json").write_text(json.dumps({
        "n_particles": args.particles, "packing_fraction": args.nu,
        "restitution": args.restitution, "charge": math.sqrt(args.start_coupling),
        "seed": args.seed, "coupling_start": args.start_coupling}, indent=1))
    writer = WindowWriter(out)
    try:
        res = run_cooling(args.particles, args.nu, args.restitution, args.start_coupling,
                          stop_coupling=args.stop_coupling, seed=args.seed,
                          window_collisions=args.window_collisions,
                          window_time=args.window_time, max_wall_seconds=args.max_wall,
                          progress=False, on_window=writer)
    finally:
        writer.close()
    res.parameters["command"] = "python studies/cooling_crossover.py " + " ".join(sys.argv[1:])
    res.write(out)
    print(json.dumps(res.summary), flush=True)
    return 0


def _load(out: Path):
    meta = json.loads((out / "cooling.json").read_text()) if (out / "cooling.json").is_file() \
        else None
    with (out / "cooling.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    cols = {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
    return meta, cols


def f_equilibrium(fit: dict, nu: float):
    """f(ν, Γ) of the equilibrium points (replicas combined), used linear in Γ and constant
    beyond the measured range."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from charged_cooling import equilibrium_points

    return equilibrium_points(fit, nu)


def analyse(out: Path = OUT, fit_path: Path = FIT, fig_path: Path = FIG) -> dict:
    from chargedgas.theory import g_hs

    meta, c = _load(out)
    p = meta["parameters"] if meta else json.loads((out / "parameters.json").read_text())
    nu, e, n_part = p["packing_fraction"], p["restitution"], p["n_particles"]
    q2 = p["charge"] ** 2
    n = 6.0 * nu / math.pi
    k0 = 2.0 * SQRT_PI * (1.0 - e * e)
    ghs = float(g_hs(nu))
    fit = json.loads(Path(fit_path).read_text())
    g_pts, f_pts, fe_pts = f_equilibrium(fit, nu)
    # window centres: mid-time of each window, window-mean T
    t_end = c["time"]
    t_mid = t_end - 0.5 * c["duration"]
    temp = c["temperature"]
    gam = c["coupling"]
    f_at = np.interp(gam, g_pts, f_pts)
    y = gam * f_at  # B/T with the equilibrium f at the window's Γ
    # Haff fit on the early part (Γ f < 0.3): T = T0/(1 + t/t_H)²
    early = y < 0.3
    t_h_pred = 3.0 / (k0 * n * ghs * math.sqrt(1.0))

    def haff(par, t):
        return par[0] / (1.0 + t / par[1]) ** 2

    hf = least_squares(lambda par: np.log(haff(par, t_mid[early])) - np.log(temp[early]),
                       [1.0, t_h_pred])
    t0_haff, t_h = hf.x
    # barrier regime: fit B and t0 to y > 3 windows
    late = y > 3.0
    res = {}
    if late.sum() >= 3:
        tl, Tl = t_mid[late], temp[late]

        def model_log(par):
            b, lt0 = par
            yy = b / Tl
            return yy - 0.5 * np.log(yy) - (np.log(tl) - lt0)

        def model_plain(par):
            b, lt0 = par
            return b / Tl - (np.log(tl) - lt0)

        b_guess = q2 * float(np.interp(gam[late][-1], g_pts, f_pts))
        for name, fun in (("with_half_log_y", model_log), ("plain_1_over_ln_t", model_plain)):
            r = least_squares(fun, [b_guess, math.log(max(tl[0] * 0.1, 1e-3))])
            jac = r.jac
            dof = max(1, late.sum() - 2)
            s2 = float(np.sum(r.fun**2) / dof)
            try:
                cov = np.linalg.inv(jac.T @ jac) * s2
                err = np.sqrt(np.diag(cov))
            except np.linalg.LinAlgError:
                err = np.full(2, math.nan)
            res[name] = {"B": {"value": float(r.x[0]), "error": float(err[0])},
                         "t0": {"value": float(math.exp(r.x[1])),
                                "ln_t0_error": float(err[1])},
                         "B_over_q2": {"value": float(r.x[0] / q2),
                                       "error": float(err[0] / q2)},
                         "rms_residual_in_y": math.sqrt(s2), "n_windows": int(late.sum())}
    # no-free-parameter prediction: dT/dt = −(2/3) k0 n T^{3/2} g_eq(q²/T) from the first window
    def rhs(_t, yv):
        tt = max(yv[0], 1e-12)
        gm = q2 / tt
        g_eq = ghs * math.exp(-gm * float(np.interp(gm, g_pts, f_pts)))
        return [-(2.0 / 3.0) * k0 * n * tt**1.5 * g_eq]

    sol = solve_ivp(rhs, (t_mid[0], t_mid[-1] * 1.5), [temp[0]], dense_output=True,
                    rtol=1e-8, atol=1e-14, method="LSODA")
    t_pred = np.geomspace(t_mid[0], t_mid[-1] * 1.5, 400)
    T_pred = sol.sol(t_pred)[0]
    # the same with the Coulomb energy released on cooling: (3/2 + c_ex(Γ)) dT/dt = −loss rate,
    # c_ex from the equilibrium Coulomb energies of the sweep (studies/charged_cooling.py;
    # its OCP-form fit is extrapolated beyond the measured Γ ≤ 12)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from charged_cooling import excess_heat_capacity

    cex, cex_info = excess_heat_capacity(nu)

    def rhs_c(t, yv):
        tt = max(yv[0], 1e-12)
        return [rhs(t, yv)[0] * 1.5 / (1.5 + float(cex(q2 / tt)))]

    sol_c = solve_ivp(rhs_c, (t_mid[0], t_mid[-1] * 1.5), [temp[0]], dense_output=True,
                      rtol=1e-8, atol=1e-14, method="LSODA")
    T_pred_c = sol_c.sol(t_pred)[0]
    ratio_c = temp / sol_c.sol(t_mid)[0]
    ratio_k = temp / sol.sol(t_mid)[0]
    # predicted t0 with the kinetic heat capacity only (c = 1)
    f_last = float(np.interp(gam[-1], g_pts, f_pts))
    b_pred = q2 * f_last
    t0_pred = 1.0 / ((2.0 / 3.0) * k0 * n * ghs * math.sqrt(b_pred))
    summary = {
        "parameters": p, "q2": q2,
        "haff": {"T0": float(t0_haff), "t_H": float(t_h), "t_H_predicted_g_hs": t_h_pred,
                 "windows": int(early.sum()), "fit_range": "Γ f(ν, Γ) < 0.3"},
        "barrier_fits": res,
        "T_over_prediction": {
            "kinetic_only": {name: {"mean": float(np.mean(ratio_k[sel])),
                                    "std": float(np.std(ratio_k[sel]))}
                             for name, sel in (("y_lt_1", y < 1), ("y_1_to_3", (y >= 1) & (y < 3)),
                                               ("y_ge_3", y >= 3), ("last_10", slice(-10, None)))
                             if np.any(np.asarray(y)[sel] >= 0)},
            "with_coulomb_heat_capacity": {
                name: {"mean": float(np.mean(ratio_c[sel])), "std": float(np.std(ratio_c[sel]))}
                for name, sel in (("y_lt_1", y < 1), ("y_1_to_3", (y >= 1) & (y < 3)),
                                  ("y_ge_3", y >= 3), ("last_10", slice(-10, None)))
                if np.any(np.asarray(y)[sel] >= 0)},
            "heat_capacity_fit": cex_info},
        "prediction": {"B = q² f(ν, Γ_last)": b_pred, "f_at_last_coupling": f_last,
                       "last_coupling": float(gam[-1]),
                       "f_equilibrium_range": [float(g_pts[0]), float(g_pts[-1])],
                       "t0_kinetic_heat_capacity": t0_pred,
                       "y_last": float(y[-1])},
        "final": {"time": float(t_end[-1]), "temperature": float(temp[-1]),
                  "coupling": float(gam[-1]), "windows": int(len(temp)),
                  "T_ln_t_last": float(temp[-1] * math.log(t_mid[-1])),
                  "max_flow_fraction": float(np.max(c["flow_fraction"])),
                  "energy_balance_late_mean": float(np.nanmean(c["energy_balance"][late]))
                  if late.any() else math.nan},
        "summary_of_run": meta["summary"] if meta else None,
        "version": chargedgas.__version__,
    }
    (out / "fit.json").write_text(json.dumps(summary, indent=1))
    # figure
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.4), layout="constrained")
    ax = axes[0]
    ax.loglog(t_mid, temp, ".", ms=3, label="simulation (window means)")
    ax.loglog(t_pred, T_pred, "-", lw=1, label="dT/dt from equilibrium g_chs, E_kin only")
    ax.loglog(t_pred, T_pred_c, "-", lw=1, label="… with the Coulomb heat capacity c_ex")
    tt = np.geomspace(t_mid[0], t_mid[-1], 200)
    ax.loglog(tt, haff(hf.x, tt), "--", lw=1, label=f"Haff fit (t_H = {t_h:.3g})")
    ax.axhline(b_pred, color="k", lw=0.6, ls=":", label="barrier B = q² f")
    ax.set_xlabel(f"t  (units d = m = 1; q² = {q2:g})")
    ax.set_ylabel("T")
    ax.legend(fontsize=7)
    ax.set_title(f"N = {n_part}, ν = {nu:g}, e = {e:g}, q² = {q2:g}", fontsize=9)
    ax = axes[1]
    ax.loglog(t_mid, temp / haff(hf.x, t_mid), ".", ms=3, label="T / T_Haff (fit)")
    ax.loglog(t_pred, T_pred / haff(hf.x, t_pred), "-", lw=1, label="prediction / T_Haff")
    ax.loglog(t_pred, T_pred_c / haff(hf.x, t_pred), "-", lw=1,
              label="prediction with c_ex / T_Haff")
    ax.axvline(t_mid[np.argmax(y > 1)] if (y > 1).any() else t_mid[-1], color="0.5", lw=0.6,
               ls=":", label="Γ f = 1")
    ax.set_xlabel("t")
    ax.set_ylabel("T / T_Haff(t)")
    ax.legend(fontsize=7)
    ax = axes[2]
    for name in ("with_half_log_y", "plain_1_over_ln_t"):
        if name in res:
            t0f = res[name]["t0"]["value"]
            ok = t_mid > 3 * t0f
            ax.semilogx(t_mid[ok], temp[ok] * np.log(t_mid[ok] / t0f) / q2, ".", ms=3,
                        label=f"T ln(t/t0)/q², t0 = {t0f:.3g} ({name})")
    ok = t_mid > 1
    ax.semilogx(t_mid[ok], temp[ok] * np.log(t_mid[ok]) / q2, ".", ms=2, color="0.6",
                label="T ln t / q² (t0 = 1)")
    ax.axhline(f_last, color="k", lw=0.8, label=f"f(ν, Γ={gam[-1]:.3g}) equilibrium")
    if "with_half_log_y" in res:
        ax.axhline(res["with_half_log_y"]["B_over_q2"]["value"], color="C3", lw=0.8, ls="--",
                   label="fitted B/q²")
    if "with_half_log_y" in res:
        bb = res["with_half_log_y"]["B"]["value"]
        yy = bb / temp
        ax.semilogx(t_mid[late], bb / q2 * (1 - np.log(yy[late]) / (2 * yy[late])), "-",
                    color="C3", lw=1.5, zorder=5, label="B(1 − ln y/2y)/q², fitted B")
    # the no-fit prediction (with c_ex) carried far beyond the run: how slowly T ln(t/t0)
    # approaches B when f is held at its last measured value
    t_far = np.geomspace(t_mid[0], 1e15, 600)
    far = solve_ivp(rhs_c, (t_far[0], t_far[-1]), [temp[0]], t_eval=t_far, rtol=1e-8,
                    atol=1e-16, method="LSODA")
    if "with_half_log_y" in res and far.success:
        t0f = res["with_half_log_y"]["t0"]["value"]
        ok = far.t > 3 * t0f
        ax.semilogx(far.t[ok], far.y[0][ok] * np.log(far.t[ok] / t0f) / q2, "-", color="C2",
                    lw=1, label="prediction with c_ex (no fit), same t0, to t = 10¹⁵")
        summary_far = {"t": [1e4, 1e6, 1e9, 1e12, 1e15],
                       "T_ln_t_over_t0_over_q2": [float(np.interp(math.log(x), np.log(far.t),
                                                                  far.y[0]) * math.log(x / t0f)
                                                        / q2) for x in
                                                  (1e4, 1e6, 1e9, 1e12, 1e15)]}
        json_path = out / "fit.json"
        d = json.loads(json_path.read_text())
        d["prediction"]["far_future_with_c_ex"] = summary_far
        json_path.write_text(json.dumps(d, indent=1))
    ax.set_ylim(0, 2.0 * f_last)
    ax.set_xlabel("t")
    ax.set_ylabel("T ln(t/t0) / E_q")
    ax.legend(fontsize=6)
    fig_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(fig_path, dpi=120)
    plt.close(fig)
    return summary


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--particles", type=int, default=500)
    r.add_argument("--nu", type=float, default=0.05)
    r.add_argument("--restitution", type=float, default=0.7)
    r.add_argument("--start-coupling", type=float, default=0.02)
    r.add_argument("--stop-coupling", type=float, default=25.0)
    r.add_argument("--window-collisions", type=float, default=0.2)
    r.add_argument("--window-time", type=float, default=None)
    r.add_argument("--seed", type=int, default=1)
    r.add_argument("--max-wall", type=float, default=1500.0)
    r.add_argument("--out", default=str(OUT))
    a = sub.add_parser("analyse")
    a.add_argument("--out", default=str(OUT))
    a.add_argument("--fit", default=str(FIT))
    args = ap.parse_args(argv)
    if args.cmd == "run":
        return cmd_run(args)
    s = analyse(Path(args.out), Path(args.fit))
    print(json.dumps({k: s[k] for k in ("haff", "barrier_fits", "prediction", "final")},
                     indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
