"""Why the thermostatted charged runs' mean temperature is not the target (docs/dynamics.md,
"Thermostat temperature offset").

With the Bussi thermostat applied at every outer step end (time H, c = e^{−H/τ}) and T sampled
right after it, K⁺_s = c K⁻_s + (1 − c) K̄ + M_s with E[M_s | past] = 0 exactly, so over the
n outer steps of a run (W = Σ (K⁺_s − K⁻_s), the thermostat's work)

    ⟨K⁺⟩ − K̄ = [−c W + Σ M_s] / ((1 − c) n)                                  (exact)

* the work term −c W/((1 − c) n) ≈ −τ W/t is the systematic part: in a steady state
  W/t = −Ė_int (the integrator's own drift), so it is τ Ė_int — the "drift" hypothesis;
* Σ M_s is the thermostat's noise.  Linearised at K = K̄ it is a function of the thermostat's
  random numbers alone (R1 ~ N(0,1), S ~ χ²(N_f − 1), drawn in this order at every step from
  ``default_rng(seed + PRODUCTION_SEED_OFFSET)``):

      δT/T|noise ≈ 2 √(c/((1 − c) N_f)) mean(R1) + mean(R1² + S − N_f)/N_f,

  of standard deviation ≈ √(4τ/(N_f t)) (0.18 % at N = 500, τ = 0.5, t = 400), and it can be
  recomputed for any stored run from its seed and step count, without the dynamics.

``analyse`` decomposes the stored thermostatted runs (data/bipolar, its half-step controls,
data/bipolar/rcv1972, data/finite_size) that way; ``run`` makes fresh runs with the current
code (same seeds as the RPM runs, so the same thermostat streams) plus NVE runs for the drift:

    PYTHONPATH=. python studies/thermostat_offset.py analyse
    PYTHONPATH=. NUMBA_NUM_THREADS=1 nice -n 10 python studies/thermostat_offset.py run

Writes data/thermostat_offset/stored_runs.json and data/thermostat_offset/runs.json.
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "data" / "thermostat_offset"


def noise_offset(thermostat_seed: int, n_particles: int, n_steps: int, c: float) -> float:
    """δT/T of a run's mean temperature from its thermostat's random numbers (linearised)."""
    nf = 3 * n_particles - 3
    rng = np.random.default_rng(thermostat_seed)
    r1 = np.empty(n_steps)
    s = np.empty(n_steps)
    for i in range(n_steps):  # the order of BussiThermostat.apply / bussi_factor
        r1[i] = rng.standard_normal()
        s[i] = 2.0 * rng.standard_gamma(0.5 * (nf - 1))
    return float(2.0 * math.sqrt(c / ((1.0 - c) * nf)) * r1.mean()
                 + (r1 * r1 + s - nf).mean() / nf)


def decompose(seed, n_particles, duration, chunks, time_step, mts_ratio, temperature,
              thermostat_work=None, energy_drift=None, t_dof_3n=False, n_steps=None,
              big_h=None) -> dict:
    """Measured T − 1 against noise + work term (+ the pre-0.4.0 3N convention, −1/N)."""
    from chargedgas.simulation import PRODUCTION_SEED_OFFSET, PRODUCTION_TAU

    tau = PRODUCTION_TAU
    if n_steps is None:
        chunk = duration / chunks
        per = int(math.ceil(chunk / (mts_ratio * time_step) - 1e-9))
        n_steps, big_h = per * chunks, chunk / per
    c = math.exp(-big_h / tau)
    nf = 3 * n_particles - 3
    kbar = 0.5 * nf  # target T = 1
    noise = noise_offset(seed + PRODUCTION_SEED_OFFSET, n_particles, n_steps, c)
    work = None if thermostat_work is None else -c * thermostat_work / ((1 - c) * n_steps) / kbar
    drift = (None if energy_drift is None
             else tau * energy_drift * n_particles * temperature / duration / kbar)
    # the estimator of version 0.3.0: T = Σ m v²/(3N) against the thermostat's 3N − 3
    dof = -1.0 / n_particles if t_dof_3n else 0.0
    offset = temperature - 1.0
    resid = offset - noise - dof - (work or 0.0)
    return {"seed": seed, "n_particles": n_particles, "duration": duration,
            "outer_step": big_h, "thermostat_steps": n_steps, "tau": tau,
            "offset": offset, "bussi_sigma": math.sqrt(4 * tau / (nf * duration)),
            "noise": noise, "work_term": work, "drift_term": drift, "dof_term": dof,
            "residual": resid}


def _stored() -> list[dict]:
    from chargedgas.study import sweep

    rows = []
    files = sorted(glob.glob(str(ROOT / "data/bipolar/nu*/*.json"))
                   + glob.glob(str(ROOT / "data/bipolar/rcv1972/nu*/*.json")))
    for f in files:
        r = json.loads(Path(f).read_text())
        rows.append({"file": str(Path(f).relative_to(ROOT)), "version": r["version"],
                     "coupling_measured": r["coupling"], "energy_drift": r["energy_drift"],
                     **decompose(r["seed"], r["n_particles"], r["duration"],
                                 r["production_chunks"], r["time_step"], r["mts_ratio"],
                                 r["temperature"], r["thermostat_work"], r["energy_drift"],
                                 t_dof_3n=r["version"] < "0.4.0")})
    # half-step controls (no version/seed/work stored: seeds from the file names; the (0.1, 2)
    # one was made with 0.3.0 (commit 362b4b3), the (0.05, 4) ones with 0.4.0 (994b77d); at
    # (0.1, 2) the half inner step 0.0177 switched MTS on, k = timestep.mts_ratio = 3)
    for f, seed, n_part, k, v3 in (
            ("data/bipolar/half_time_step_nu0.1_G2_N500_seed7.json", 7, 500, 3, True),
            *((f"data/bipolar/half_time_step_nu0.05_G4_N500_seed{s}.json", s, 500, 4, False)
              for s in (11, 12, 13))):
        r = json.loads((ROOT / f).read_text())
        rows.append({"file": f, "version": "0.3.0" if v3 else "0.4.0",
                     **decompose(seed, n_part, 400.0, 100, r["time_step"], k,
                                 r["temperature"], t_dof_3n=v3)})
    for r in sweep.load_results(ROOT / "data" / "finite_size"):
        rows.append({"file": f"data/finite_size/points/{r['key']}.json", "version": r["version"],
                     "energy_drift": r["energy_drift"],
                     **decompose(r["seed"], r["n_particles"], r["simulated_time"],
                                 r["production_chunks"], r["time_step"], r["mts_ratio"],
                                 r["temperature"], None, r["energy_drift"])})
    return rows


def _pool(rows, key) -> dict:
    x = np.array([r[key] for r in rows])
    w = 1.0 / np.array([r["bussi_sigma"] for r in rows]) ** 2
    m = float(np.sum(w * x) / np.sum(w))
    return {"mean": m, "error_bussi": float(1 / math.sqrt(np.sum(w))),
            "rms": float(np.sqrt(np.mean(x**2))), "runs": len(rows)}


def _groups(rows) -> dict:
    out = {}
    for r in rows:
        f = r["file"]
        g = ("finite_size_N" + str(r["n_particles"]) + "_" + f.split("/")[-1].split("_N")[0]
             if "finite_size" in f else f.split("/")[-2] + ("_half_step" if "half" in f else ""))
        if "half_time_step" in f:
            g = f.split("/")[-1].split("_N")[0]
        out.setdefault(g, []).append(r)
    return {g: {k: _pool(v, k) for k in ("offset", "residual", "noise")}
            for g, v in sorted(out.items())}


def cmd_analyse(args) -> int:
    import chargedgas

    rows = _stored()
    res = {"version": chargedgas.__version__, "command": "python studies/thermostat_offset.py "
           "analyse", "groups": _groups(rows), "runs": rows}
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "stored_runs.json").write_text(json.dumps(res, indent=1))
    for g, v in res["groups"].items():
        o, r, n = v["offset"], v["residual"], v["noise"]
        print(f"{g:28s} {o['runs']:2d} runs  T−1 {o['mean']:+.5f} ± {o['error_bussi']:.5f}"
              f"  noise {n['mean']:+.5f}  residual {r['mean']:+.5f} (rms {r['rms']:.5f})")
    return 0


def cmd_run(args) -> int:
    import chargedgas
    from chargedgas.dynamics import ChargedOptions
    from chargedgas.simulation import Simulation
    from chargedgas.state import random_fluid

    runs = []
    for spec in args.points:
        kind, nu, gam = spec.split(":")
        nu, gam = float(nu), float(gam)
        for seed in args.seeds:
            for production in ("thermostat", "nve"):
                if production == "nve" and (not args.nve or seed != args.seeds[0]):
                    continue
                t0 = time.time()
                s = random_fluid(args.n, nu, 1.0, seed, charge=math.sqrt(gam), charges=kind)
                opts = (None if args.time_step is None
                        else ChargedOptions(time_step=args.time_step))
                sim = Simulation(s, seed=seed, options=opts)
                d = sim.run(duration=args.duration, equilibration="auto",
                            production=production).to_dict()
                prod = sim.production_chunks
                n_steps = sum(len(c.times) for c in prod)
                row = {"charges": kind, "packing_fraction": nu, "coupling": gam,
                       "production": production, "temperature": d["temperature"],
                       "temperature_error": d["temperature_error"],
                       "coupling_measured": d["coupling"], "energy_drift": d["energy_drift"],
                       "energy_drift_per_time": d["energy_drift"] / d["duration"],
                       "thermostat_work": d["thermostat_work"], "time_step": d["time_step"],
                       "mts_ratio": d["mts_ratio"], "collisions": d["collisions"],
                       "wall_seconds": time.time() - t0}
                if production == "thermostat":
                    row.update(decompose(seed, args.n, d["duration"], d["production_chunks"],
                                         d["time_step"], d["mts_ratio"], d["temperature"],
                                         d["thermostat_work"], d["energy_drift"],
                                         n_steps=n_steps, big_h=d["duration"] / n_steps))
                else:
                    row.update({"seed": seed, "duration": d["duration"]})
                runs.append(row)
                print(json.dumps({k: row[k] for k in ("charges", "packing_fraction", "coupling",
                                                      "production", "seed", "temperature")}
                                 | {k: row.get(k) for k in ("noise", "work_term", "residual",
                                                            "energy_drift")}), flush=True)
    res = {"version": chargedgas.__version__,
           "command": "python studies/thermostat_offset.py run " + " ".join(sys.argv[2:]),
           "parameters": {"points": args.points, "seeds": args.seeds, "n": args.n,
                          "duration": args.duration, "time_step": args.time_step,
                          "nve": args.nve},
           "runs": runs}
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / args.output).write_text(json.dumps(res, indent=1))
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    sub.add_parser("analyse")
    r = sub.add_parser("run")
    r.add_argument("--points", nargs="+", default=["bipolar:0.1:2", "bipolar:0.05:4",
                                                   "equal:0.05:2"])
    r.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4])
    r.add_argument("--n", type=int, default=500)
    r.add_argument("--duration", type=float, default=400.0)
    r.add_argument("--time-step", type=float, default=None,
                   help="fixed (inner) time step, ChargedOptions(time_step=…); default: rule")
    r.add_argument("--no-nve", dest="nve", action="store_false",
                   help="no NVE drift run (by default one, with the first seed, per point)")
    r.add_argument("--output", default="runs.json")
    args = p.parse_args(argv)
    return cmd_analyse(args) if args.cmd == "analyse" else cmd_run(args)


if __name__ == "__main__":
    sys.exit(main())
