"""Figures of the g_chs study (matplotlib, Agg).  Every function draws on ``ax`` if given (or
makes a figure), returns the axes, and takes the records of a sweep and/or the fit dict of
``fits.fit_study`` — nothing here fits or simulates.

Figures: ln(g_chs/g_hs) vs Γ per ν (``plot_ln_ratio``), f(ν) (``plot_f_nu``), f(ν, Γ)
(``plot_f_nu_gamma``), estimator agreement (``plot_estimators``), residual map
(``plot_residual_map``), cooling overlay (``plot_cooling``).  ``save_all`` writes them as PNG.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from chargedgas.study import fits  # noqa: E402
from chargedgas.theory import f_barrier  # noqa: E402

__all__ = ["plot_ln_ratio", "plot_f_nu", "plot_f_nu_gamma", "plot_estimators",
           "plot_residual_map", "plot_cooling", "save_all"]

_EST_STYLE = {"collisions": ("o", "C0"), "virial": ("s", "C1"), "structure": ("^", "C2")}


def _ax(ax):
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 4.6), layout="constrained")
    return ax


def _colors(values):
    cmap = plt.get_cmap("viridis")
    v = np.asarray(sorted(set(np.round(values, 6))))
    return {x: cmap(i / max(1, len(v) - 1)) for i, x in enumerate(v)}


def _plain_log_ticks(axis, values):
    """Log axis labelled with the grid values themselves (no 10^x minor clutter)."""
    from matplotlib.ticker import FixedLocator, NullFormatter, NullLocator

    v = sorted(set(np.round(np.asarray(values, float), 6)))
    axis.set_major_locator(FixedLocator(v))
    axis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda x, _: f"{x:g}"))
    axis.set_minor_locator(NullLocator())
    axis.set_minor_formatter(NullFormatter())


def _grid(records):
    return [r for r in records if r.get("tag", "grid") == "grid"]


def plot_ln_ratio(records: Sequence[Mapping], fit: Mapping, ax=None, estimator="collisions",
                  hnc: bool = True):
    """ln(g_chs/g_hs) against Γ for each ν: data ± σ, the stage-1 line −Γ f(ν) (primary
    protocol) and, if available, the HNC curve."""
    ax = _ax(ax)
    d = fits.ContactData.from_records(_grid(records), estimator)
    cols = _colors(d.packing_fraction)
    table = fit["f_table"]
    ftab = dict(zip(np.round(table["packing_fraction"], 6), table["f"], strict=True))
    gmax = max(8.0, float(d.coupling.max()))
    gg = np.linspace(0.0, gmax, 50)
    for nu, c in cols.items():
        s = np.isclose(d.packing_fraction, nu)
        ax.errorbar(d.coupling[s], d.y[s], d.y_error[s], fmt="o", ms=4, color=c, capsize=2,
                    label=f"ν = {nu:g}")
        if nu in ftab:
            ax.plot(gg[gg <= 8.0], -gg[gg <= 8.0] * ftab[nu], "-", color=c, lw=1)
        if hnc and fits.hnc_available():
            gh = np.linspace(0.25, gmax, 8)
            fh = fits.f_hnc_points(np.full_like(gh, nu), gh)
            ax.plot(gh, -gh * fh, ":", color=c, lw=1)
    ax.plot([], [], "k-", lw=1, label="−Γ f(ν), per-ν fit (Γ ≤ 8)")
    if hnc and fits.hnc_available():
        ax.plot([], [], "k:", lw=1, label="HNC")
    ax.axvline(8.0, color="0.7", lw=0.8, zorder=0)
    ax.set_xlabel("Γ = q²/(d m T)")
    ax.set_ylabel("ln(g_chs / g_hs)")
    ax.set_title(f"contact value, estimator: {estimator}")
    ax.legend(fontsize=7, ncol=2)
    return ax


def plot_f_nu(fit: Mapping, ax=None, hnc_couplings=(2.0, 8.0), hnc: bool = True):
    """f(ν) from stage 1 ± σ, the primary fit with its 1σ band, the constrained
    (1 − a ν^(1/3))², the paper's curve, HNC at fixed Γ and the ion-sphere estimate if the
    theory module provides it."""
    ax = _ax(ax)
    t = fit["f_table"]
    nu, f, fe = (np.asarray(t[k]) for k in ("packing_fraction", "f", "f_error"))
    ax.errorbar(nu, f, fe, fmt="o", color="k", capsize=2, label="data (per-ν fit, Γ ≤ 8)",
                zorder=5)
    x = np.linspace(0.002, max(0.22, nu.max() * 1.05), 200)
    c0, c1 = fit["c0"]["value"], fit["c1"]["value"]
    cov = np.asarray(fit["covariance"])
    jac = np.column_stack([-np.cbrt(x), np.cbrt(x) ** 2])
    band = np.sqrt(np.einsum("ij,jk,ik->i", jac, cov, jac))
    fx = f_barrier(x, c0, c1)
    ax.plot(x, fx, "C0-", label=f"fit: c0 = {c0:.2f} ± {fit['c0']['error']:.2f}, "
            f"c1 = {c1:.2f} ± {fit['c1']['error']:.2f}")
    ax.fill_between(x, fx - band, fx + band, color="C0", alpha=0.25, lw=0)
    a = fit["constrained_a"]["value"]
    ax.plot(x, (1 - a * np.cbrt(x)) ** 2, "C2--", label=f"(1 − a ν^⅓)², a = {a:.3f}")
    ax.plot(x, f_barrier(x), "C3-.", label="paper: c0 = 2.40, c1 = 1.44")
    if hnc and fits.hnc_available():
        # one colour and marker per Γ, so the two HNC curves are told apart in print
        styles = (("C4", ":", "v"), ("C6", (0, (5, 2, 1, 2)), "^"))
        for g, (col, ls, mk) in zip(hnc_couplings, styles, strict=False):
            xs = np.geomspace(0.005, x.max(), 9)
            ax.plot(xs, fits.f_hnc_points(xs, np.full_like(xs, g)), color=col, ls=ls,
                    marker=mk, ms=3, label=f"HNC, Γ = {g:g}")
    try:
        from chargedgas.theory import ocp

        fis = getattr(ocp, "f_ion_sphere", None)
        if fis is not None:
            ax.plot(x, fis(x), "C5-", lw=0.8, label="ion sphere")
    except ImportError:
        pass
    ax.axvline(0.2, color="0.7", lw=0.8, zorder=0)
    ax.set_xlabel("ν")
    ax.set_ylabel("f(ν)")
    ax.set_title("effective barrier f = −ln(g_chs/g_hs)/Γ")
    ax.legend(fontsize=7)
    return ax


def plot_f_nu_gamma(fit: Mapping, ax=None, model: str | None = None, hnc: bool = True):
    """f(ν, Γ) = −ln(g_chs/g_hs)/Γ point by point against Γ for each ν, with the primary
    one-f-per-ν value (horizontal) and the Γ-dependent model ``model`` (default: the best
    barrier model of fit.json) — how far one f per ν is from the data."""
    ax = _ax(ax)
    p = fit["f_points"]
    nu, gam, f, fe = (np.asarray(p[k]) for k in ("packing_fraction", "coupling", "f",
                                                 "f_error"))
    cols = _colors(nu)
    table = fit["f_table"]
    ftab = dict(zip(np.round(table["packing_fraction"], 6), table["f"], strict=True))
    name, params = _best_model(fit) if model is None else (model, _model_params(fit, model))
    mdl = fits.BARRIER_MODELS.get(name)
    gg = np.linspace(max(0.2, gam.min() * 0.8), gam.max() * 1.05, 40)
    for v, c in cols.items():
        s = np.isclose(nu, v)
        ax.errorbar(gam[s], f[s], fe[s], fmt="o", ms=4, color=c, capsize=2, label=f"ν = {v:g}")
        if v in ftab:
            ax.hlines(ftab[v], gam[s].min(), min(8.0, gam[s].max()), color=c, lw=0.8,
                      linestyles="--")
        if mdl is not None and params is not None:
            ax.plot(gg, mdl.function(np.full_like(gg, v), gg, *params), "-", color=c, lw=1)
        if hnc and fits.hnc_available() and name != "hnc":
            gh = np.geomspace(gg[0], gg[-1], 7)
            ax.plot(gh, fits.f_hnc_points(np.full_like(gh, v), gh), ":", color=c, lw=1)
    ax.plot([], [], "k--", lw=0.8, label="one f per ν (primary)")
    if hnc and fits.hnc_available() and name != "hnc":
        ax.plot([], [], "k:", lw=1, label="HNC")
    if mdl is not None:
        ax.plot([], [], "k-", lw=1, label=f"model {name}")
    ax.set_xscale("log")
    _plain_log_ticks(ax.xaxis, [0.5, 1, 2, 4, 8, 16])
    ax.set_xlabel("Γ")
    ax.set_ylabel("f(ν, Γ) = −ln(g_chs/g_hs)/Γ")
    ax.set_title("is f independent of Γ?")
    ax.legend(fontsize=7, ncol=2)
    return ax


def _model_params(fit, name):
    m = fit.get("barrier_models", {}).get(name, {}).get("all", {})
    mdl = fits.BARRIER_MODELS.get(name)
    if mdl is None or "error_message" in m or not m:
        return None
    return [m[n]["value"] for n in mdl.names]


def _best_model(fit):
    """The barrier model (fitted to all points) with the largest p-value; ties by χ²/dof."""
    best, key = None, None
    for name, entry in fit.get("barrier_models", {}).items():
        m = entry.get("all", {})
        if "error_message" in m or m.get("chi2_dof") is None:
            continue
        k = (m.get("p_value") or 0.0, -m["chi2_dof"])
        if key is None or k > key:
            best, key = name, k
    return best, (_model_params(fit, best) if best else None)


def plot_estimators(records: Sequence[Mapping], ax=None):
    """Each estimator's g relative to the collision estimator, with the combined error bar:
    a point off 1 by many σ means the estimators disagree."""
    ax = _ax(ax)
    recs = _grid(records)
    base = fits.ContactData.from_records(recs, "collisions")
    key0 = {(round(a, 6), round(b, 6)): (g, e) for a, b, g, e in
            zip(base.packing_fraction, base.coupling, base.g, base.g_error, strict=True)}
    xi = 0
    labels = []
    for e in ("virial", "structure"):
        d = fits.ContactData.from_records(recs, e)
        pts = []
        for a, b, g, ge in zip(d.packing_fraction, d.coupling, d.g, d.g_error, strict=True):
            k = (round(a, 6), round(b, 6))
            if k in key0:
                g0, e0 = key0[k]
                pts.append((a, b, g / g0, (g / g0) * np.hypot(ge / g, e0 / g0)))
        if not pts:
            continue
        pts.sort()
        arr = np.array(pts)
        idx = np.arange(len(arr)) + 0.15 * xi
        mk, c = _EST_STYLE[e]
        ax.errorbar(idx, arr[:, 2], arr[:, 3], fmt=mk, color=c, ms=4, capsize=2,
                    label=f"{e} / collisions")
        labels = [f"{a:g},{b:g}" for a, b in arr[:, :2]]
        xi += 1
    ax.axhline(1.0, color="k", lw=0.8)
    if labels:
        ax.set_xticks(np.arange(len(labels)), labels, rotation=90, fontsize=6)
    ax.set_xlabel("(ν, Γ)")
    ax.set_ylabel("g(estimator) / g(collisions)")
    ax.set_title("estimator agreement")
    ax.legend(fontsize=7)
    return ax


def plot_residual_map(records: Sequence[Mapping], fit: Mapping, ax=None, model: str = "paper",
                      estimator="collisions"):
    """Normalised residuals (y − y_model)/σ_y over the whole (ν, Γ) grid for a barrier model
    fitted to all points (``paper``: one f(ν) = 1 − c0 ν^⅓ + c1 ν^⅔, fitted globally)."""
    ax = _ax(ax)
    d = fits.ContactData.from_records(_grid(records), estimator)
    d = d.select(d.coupling > 0)
    params = _model_params(fit, model)
    mdl = fits.BARRIER_MODELS[model]
    if params is None:
        params = list(mdl.p0)
    r = (d.y + d.coupling * mdl.function(d.packing_fraction, d.coupling, *params)) / d.y_error
    lim = max(3.0, float(np.nanmax(np.abs(r))) if r.size else 3.0)
    sc = ax.scatter(d.packing_fraction, d.coupling, c=r, cmap="RdBu_r", vmin=-lim, vmax=lim,
                    s=150, edgecolors="k", linewidths=0.4)
    for a, b, v in zip(d.packing_fraction, d.coupling, r, strict=True):
        if np.isfinite(v):
            ax.annotate(f"{v:.1f}", (a, b), fontsize=6, ha="center", va="center")
    plt.colorbar(sc, ax=ax, label="(data − model)/σ")
    ax.set_xscale("log")
    ax.set_yscale("log")
    _plain_log_ticks(ax.xaxis, np.round(d.packing_fraction, 3))
    std = np.array([0.5, 1, 2, 3, 4, 6, 8, 12, 16])
    _plain_log_ticks(ax.yaxis, std[(std >= 0.8 * d.coupling.min())
                                   & (std <= 1.2 * d.coupling.max())])
    ax.set_xlabel("ν")
    ax.set_ylabel("Γ")
    ax.set_title(f"residuals, model {model} fitted to all points")
    return ax


def plot_cooling(cooling: Mapping, fit: Mapping | None = None, ax=None):
    """Cooling-run overlay: g_chs measured along cooling runs against Γ(t), on the equilibrium
    curves g_hs exp(−Γ f(ν)).

    ``cooling``: {"runs": [{"packing_fraction", "coupling": [...], "g": [...] (collisional
    loss), optional "g_error", "g_kinetic" (−dE_kin/dt) and "g_collisions" with "_error"}]}
    as written by studies/charged_cooling.py (``overlay.json``).  Curves from ``fit``: the
    equilibrium points g_hs exp(−Γ f(ν, Γ)) of ``f_points`` (symbols with errors), the per-ν f
    of ``f_table`` (dashed) and the c0/c1 form (solid); without ``fit`` the paper's c0, c1.
    """
    ax = _ax(ax)
    from chargedgas.theory import g_chs_model, g_hs

    runs = cooling.get("runs", [])
    # distinct hues (the viridis map of the other figures makes the last ν pale yellow)
    nus = sorted({round(float(r["packing_fraction"]), 6) for r in runs})
    cols = {x: f"C{i}" for i, x in enumerate(nus)}
    c0 = fit["c0"]["value"] if fit else 2.40
    c1 = fit["c1"]["value"] if fit else 1.44
    marks = (("g", "o", "collisional loss"), ("g_kinetic", "x", "−dE_kin/dt"),
             ("g_collisions", "s", "collision rate"))
    for r in runs:
        nu = round(float(r["packing_fraction"]), 6)
        g = np.asarray(r["coupling"], float)
        c = cols[nu]
        for key, mk, lab in marks:
            if key not in r:
                continue
            y = np.asarray(r[key], float)
            err = r.get(key + "_error")
            ax.errorbar(g, y, None if err is None else np.asarray(err, float), fmt=mk,
                        ms=3, color=c, capsize=1, mfc="none" if key != "g" else c,
                        label=f"ν = {nu:g}: {lab}")
        gg = np.linspace(0, max(g.max(), 1e-3), 100)
        ax.plot(gg, g_chs_model(nu, gg, c0, c1), "-", color=c, lw=1)
        if fit and "f_table" in fit:
            ft = fit["f_table"]
            k = [i for i, x in enumerate(ft["packing_fraction"]) if abs(x - nu) < 1e-9]
            if k:
                ax.plot(gg, g_hs(nu) * np.exp(-gg * ft["f"][k[0]]), "--", color=c, lw=1)
        if fit and "f_points" in fit:
            fp = fit["f_points"]
            sel = [i for i, x in enumerate(fp["packing_fraction"])
                   if abs(x - nu) < 1e-9 and fp["coupling"][i] <= 1.1 * g.max()]
            gp = np.array([fp["coupling"][i] for i in sel])
            fv = np.array([fp["f"][i] for i in sel])
            fe = np.array([fp["f_error"][i] for i in sel])
            yv = g_hs(nu) * np.exp(-gp * fv)
            ax.errorbar(gp, yv, yv * gp * fe, fmt="D", ms=5, color="k", mfc="none",
                        capsize=2, zorder=5)
    ax.plot([], [], "k-", lw=1, label="equilibrium: c0/c1 form")
    if fit and "f_table" in fit:
        ax.plot([], [], "k--", lw=1, label="equilibrium: per-ν f")
    if fit and "f_points" in fit:
        ax.plot([], [], "kD", mfc="none", ms=5, label="equilibrium state points")
    ax.set_yscale("log")
    ax.set_xlabel("Γ(t)")
    ax.set_ylabel("g_chs")
    ax.set_title("cooling runs against the equilibrium contact value")
    ax.legend(fontsize=6)
    return ax


def save_all(records: Sequence[Mapping], fit: Mapping, out_dir: str | os.PathLike,
             prefix: str = "fit_", cooling: Mapping | None = None,
             hnc: bool = True) -> dict[str, str]:
    """Write every figure as ``<out_dir>/<prefix><name>.png``; returns name → file name."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jobs = {
        "ln_ratio": lambda ax: plot_ln_ratio(records, fit, ax, hnc=hnc),
        "f_nu": lambda ax: plot_f_nu(fit, ax, hnc=hnc),
        "f_nu_gamma": lambda ax: plot_f_nu_gamma(fit, ax, hnc=hnc),
        "estimators": lambda ax: plot_estimators(records, ax),
        "residuals_paper": lambda ax: plot_residual_map(records, fit, ax, "paper"),
    }
    best, _ = _best_model(fit)
    if best and best != "paper":
        jobs["residuals_best"] = lambda ax: plot_residual_map(records, fit, ax, best)
    if cooling:
        jobs["cooling"] = lambda ax: plot_cooling(cooling, fit, ax)
    files = {}
    for name, draw in jobs.items():
        fig, ax = plt.subplots(figsize=(6.4, 4.6), layout="constrained")
        try:
            draw(ax)
            fn = f"{prefix}{name}.png"
            fig.savefig(out / fn, dpi=130)
            files[name] = fn
        finally:
            plt.close(fig)
    return files
