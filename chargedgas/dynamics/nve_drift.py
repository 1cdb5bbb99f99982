"""Measure the microcanonical energy drift of the charged integrator (docs/dynamics.md).

From one state equilibrated by :func:`chargedgas.statepoint.equilibrate` (seed ``seed``),
``starts`` independent starts are made by Bussi rescaling (τ = 0.1, 3 time units each, seeds
100, 101, …); from each, an NVE run at Δt = factor × the default step until
``collisions_per_particle`` collisions per particle.  Reported per (factor, variant): the drift
per collision per particle, (E_end − E_0)/(N T) ÷ collisions per particle (T units), its
standard error over the starts, the mean std of E_kin + E_C per particle, |drift|/std, and
the drift's significance t of :func:`drift_significance` (increments between chunk ends).

    python -m chargedgas.dynamics.nve_drift --particles 64 --packing-fraction 0.15 \\
        --coupling 2 --seed 41 --factors 1 0.5 --variants on off --starts 6

``--variants``: ``on`` = the integrator as is, ``off`` = third-body kink correction switched
off (``integrator.THIRD_BODY_KINKS``), ``no-outer`` = MTS contact-phase shift switched off
(``integrator.OUTER_CONTACT_PHASE``), ``no-curvature`` = the smooth rest's curvature
term at contact switched off (``integrator.SMOOTH_CURVATURE``), ``no-outer-rate`` = MTS: the
long part's rate Ḟ_l τ²/2 left out of the contact velocity (``integrator.OUTER_CONTACT_RATE``),
``no-long-kinks`` = MTS: the long part's kink correction off (``integrator.LONG_KINKS``),
``no-long`` = both off.
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

from chargedgas.dynamics import integrator as _integ
from chargedgas.dynamics.integrator import ChargedDynamics
from chargedgas.dynamics.thermostat import BussiThermostat

VARIANTS = ("on", "off", "no-outer", "no-curvature", "no-outer-rate", "no-long-kinks",
            "no-long")
#: length of the chunks between which the energy increments are taken (time units)
CHUNK = 2.0


def drift_significance(chunk_totals) -> float:
    """Significance of a drift in a microcanonical run: t = mean(ΔE)/(s(ΔE)/√n) over the n
    increments ΔE of the total energy between successive chunk ends (``chunk_totals``: E at
    the run start and at every chunk end, n + 1 values, any energy unit).

    The per-collision integration errors are independent, so without a systematic drift E
    is a random walk (plus a bounded O(Δt²) oscillation) and t is ≈ standard normal; a drift
    of one sign per collision makes |t| grow as √n.  (The ratio |E_end − E_0|/std(E) is no
    test of that: a zero-mean random walk exceeds 2 in a good fraction of runs, and a pure
    linear trend gives only √12 ≈ 3.5.)"""
    e = np.asarray(chunk_totals, dtype=float)
    if e.ndim != 1 or e.size < 4:
        raise ValueError(f"chunk_totals must be 1-D with at least 4 values, got shape {e.shape}")
    inc = np.diff(e)
    sd = float(np.std(inc, ddof=1))
    if sd == 0.0:
        return 0.0 if float(np.mean(inc)) == 0.0 else math.inf
    return float(np.mean(inc) / (sd / math.sqrt(inc.size)))


def measure_drift(n_particles: int = 64, packing_fraction: float = 0.15, coupling: float = 2.0,
                  seed: int = 41, factors=(1.0, 0.5), variants=("on",), starts: int = 6,
                  collisions_per_particle: float = 50.0, mts: bool = False,
                  ewald_accuracy: float = 1e-4) -> list[dict]:
    """Rows of drift statistics (module docstring); time in units of d√(m/T)."""
    from chargedgas.dynamics import set_charges
    from chargedgas.state import random_fluid
    from chargedgas.statepoint import equilibrate

    if starts < 2:
        raise ValueError(f"starts must be ≥ 2 (for a standard error), got {starts}")
    bad = [v for v in variants if v not in VARIANTS]
    if bad:
        raise ValueError(f"variants must be among {VARIANTS}, got {bad}")
    s = random_fluid(n_particles, packing_fraction, seed=seed)
    set_charges(s, coupling=coupling)
    if not equilibrate(ChargedDynamics(s, mts=mts), 1.0, 3600.0, seed=seed):
        raise RuntimeError("equilibration did not finish within the wall cap")
    dt = ChargedDynamics(s.copy(), mts=mts).time_step
    initial = []
    for r in range(starts):
        ChargedDynamics(s, mts=mts, thermostat=BussiThermostat(1.0, 0.1, seed=100 + r)).advance(
            s.time + 3.0)
        initial.append(s.copy())
    saved = (_integ.THIRD_BODY_KINKS, _integ.OUTER_CONTACT_PHASE, _integ.SMOOTH_CURVATURE,
             _integ.OUTER_CONTACT_RATE, _integ.LONG_KINKS)
    rows = []
    try:
        for fac in factors:
            for variant in variants:
                _integ.THIRD_BODY_KINKS = variant != "off"
                _integ.OUTER_CONTACT_PHASE = variant != "no-outer"
                _integ.SMOOTH_CURVATURE = variant != "no-curvature"
                _integ.OUTER_CONTACT_RATE = variant not in ("no-outer-rate", "no-long")
                _integ.LONG_KINKS = variant not in ("no-long-kinks", "no-long")
                per, ratio, fluct, tstat = [], [], [], []
                for st in initial:
                    x = st.copy()
                    dyn = ChargedDynamics(x, time_step=dt * fac, mts=mts,
                                          ewald_accuracy=ewald_accuracy)
                    tot = [dyn.total_energy]
                    ends = [tot[0]]
                    temp = []
                    while 2 * dyn.total_collisions < collisions_per_particle * n_particles:
                        c = dyn.advance(x.time + CHUNK)
                        tot.extend(c.total)
                        ends.append(c.total[-1])
                        temp.extend(c.temperature)
                    tot = np.array(tot)
                    t_mean = float(np.mean(temp))
                    cpp = 2.0 * dyn.total_collisions / n_particles
                    drift = (tot[-1] - tot[0]) / (n_particles * t_mean)
                    fl = float(np.std(tot)) / (n_particles * t_mean)
                    per.append(drift / cpp)
                    ratio.append(abs(drift) / fl)
                    fluct.append(fl)
                    tstat.append(drift_significance(ends))
                rows.append({
                    "time_step": dt * fac, "variant": variant, "mts": mts,
                    "ewald_accuracy": ewald_accuracy,
                    "drift_per_collision": float(np.mean(per)),
                    "drift_per_collision_error": float(np.std(per, ddof=1) / np.sqrt(starts)),
                    "fluctuation": float(np.mean(fluct)),
                    "drift_over_fluctuation_mean": float(np.mean(ratio)),
                    "drift_over_fluctuation_max": float(np.max(ratio)),
                    "fraction_drift_over_2_fluctuations": float(np.mean(np.array(ratio) > 2.0)),
                    "t_mean": float(np.mean(tstat)),
                    "t_rms": float(np.sqrt(np.mean(np.square(tstat)))),
                    "fraction_abs_t_over_3": float(np.mean(np.abs(tstat) > 3.0)),
                })
    finally:
        (_integ.THIRD_BODY_KINKS, _integ.OUTER_CONTACT_PHASE, _integ.SMOOTH_CURVATURE,
         _integ.OUTER_CONTACT_RATE, _integ.LONG_KINKS) = saved
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--particles", type=int, default=64)
    ap.add_argument("--packing-fraction", type=float, default=0.15)
    ap.add_argument("--coupling", type=float, default=2.0)
    ap.add_argument("--seed", type=int, default=41)
    ap.add_argument("--factors", type=float, nargs="+", default=[1.0, 0.5])
    ap.add_argument("--variants", nargs="+", default=["on"])
    ap.add_argument("--starts", type=int, default=6)
    ap.add_argument("--collisions", type=float, default=50.0,
                    help="collisions per particle per run")
    ap.add_argument("--mts", action="store_true")
    ap.add_argument("--ewald-accuracy", type=float, default=1e-4,
                    help="of the NVE runs (the equilibration uses the default)")
    a = ap.parse_args(argv)
    for row in measure_drift(a.particles, a.packing_fraction, a.coupling, a.seed, a.factors,
                             a.variants, a.starts, a.collisions, a.mts, a.ewald_accuracy):
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
