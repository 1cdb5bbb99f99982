"""Every speed ratio of issue 14 from one invocation: chargedgas beside the program a user
would pick instead, both measured in this same run on this same machine.

Parts (``--only`` selects some; default all):

pme     one Coulomb force evaluation, one thread, against OpenMM's CPU PME
        (``NonbondedForce.PME``, platform CPU, ``Threads=1``).  N unit charges (the same
        charge q on every sphere; both codes treat the net charge with a uniform
        neutralising background, which changes the energy only, not the forces) at
        ν = 0.1, random non-overlapping configuration (``random_fluid``, seed 1).  Error =
        relative RMS force error RMS|F − F_ref| / RMS|F_ref| against our own sum at
        accuracy 1e-10.  chargedgas at its default request (``--accuracy``, 1e-4);
        OpenMM's ``ewaldErrorTolerance`` is scanned (for each cutoff in ``--omm-cutoffs``)
        and its time is interpolated (log-log, between the two bracketing scan points) to
        our measured error; the fastest cutoff is the anchor.  d = 1 nm, forces divided by
        OpenMM's 1/(4πε₀) = 138.935… kJ mol⁻¹ nm e⁻², so the forces are in q²/d² as ours.
edmd    elastic hard-sphere collisions per second against Smallenburg's C EDMD
        (``anchor_edmd.sh NU N``, variant Cell, only its event loop timed), at
        (N, ν) = (1e4, 0.1), (1e4, 0.3), (1e5, 0.1); ours: ``HardSphereEngine.advance``
        after 5 collisions per particle of relaxation.  ``--edmd-rounds`` alternations of
        ours (best of max(3, repeats/2) chunks of 40 collisions per particle) and one C run;
        the ratio is ours' best over C's best, with the per-round ratios beside it (a single
        C run against ours' best chunk would favour ours: the C rate scatters by up to 2×
        between runs at N = 1e5 on this machine).
step    the charged step: µs per particle-step of ``ChargedDynamics`` at N = 1e4, ν = 0.1,
        Γ = 4, default options (anchor: the issue's 2.5 µs goal; no other program).

PME time per call: the scan uses the median of ``--repeats`` calls after a warm-up call;
the final figures are the minimum over ``--repeats`` rounds in which ours and the two
OpenMM settings bracketing our error are called in alternation (same load for all).
Run it alone on the machine:

    flock /tmp/chargedgas-bench.lock python benchmarks/against_anchors.py
    flock /tmp/chargedgas-bench.lock python benchmarks/against_anchors.py --only pme --sizes 1000
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import re
import subprocess
import sys
import time
from pathlib import Path

import numba.core.event
import numpy as np

import chargedgas
from chargedgas import __version__
from chargedgas.state import random_fluid

ANCHORS = Path(os.environ.get("CHARGEDGAS_ANCHORS",
                              Path(__file__).resolve().parents[2] / "shared" / "anchors"))
if not ANCHORS.exists():
    ANCHORS = Path("/work/shared/anchors")
PME_SIZES = (1000, 4000, 16000, 64000)
EDMD_CASES = ((10_000, 0.1), (10_000, 0.3), (100_000, 0.1))
ONE_4PI_EPS0 = 138.93545764438198  # OpenMM's Coulomb constant, kJ mol⁻¹ nm e⁻²


def rel_rms(f, fref) -> float:
    """RMS|F − F_ref| / RMS|F_ref| over particles."""
    return float(np.sqrt(((f - fref) ** 2).sum(axis=1).mean() / (fref**2).sum(axis=1).mean()))


def median_time(fn, repeats: int) -> float:
    """Median wall seconds of ``fn()`` over ``repeats`` calls, after one warm-up call."""
    fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def configuration(n: int, nu: float, seed: int = 1):
    s = random_fluid(n, nu, seed=seed)
    return np.ascontiguousarray(s.positions, dtype=float), float(s.box_length)


# --------------------------------------------------------------------------------- PME


class OpenMMPME:
    """One OpenMM CPU context of N unit charges with PME at (cutoff, tolerance)."""

    def __init__(self, positions, box, cutoff: float, tolerance: float):
        import openmm
        from openmm import unit

        n = positions.shape[0]
        system = openmm.System()
        system.setDefaultPeriodicBoxVectors(openmm.Vec3(box, 0, 0), openmm.Vec3(0, box, 0),
                                            openmm.Vec3(0, 0, box))
        nb = openmm.NonbondedForce()
        nb.setNonbondedMethod(openmm.NonbondedForce.PME)
        nb.setCutoffDistance(cutoff)
        nb.setEwaldErrorTolerance(tolerance)
        nb.setUseDispersionCorrection(False)
        for _ in range(n):
            system.addParticle(1.0)
            nb.addParticle(1.0, 1.0, 0.0)  # charge 1 e, σ = 1 nm, ε = 0: Coulomb only
        idx = system.addForce(nb)
        platform_ = openmm.Platform.getPlatformByName("CPU")
        self.integrator = openmm.VerletIntegrator(1e-6)
        self.context = openmm.Context(system, self.integrator, platform_, {"Threads": "1"})
        self.context.setPositions(positions * unit.nanometer)
        try:
            self.parameters = system.getForce(idx).getPMEParametersInContext(self.context)
        except Exception:
            # (the CPU platform of OpenMM 8.6 raises std::bad_cast here): OpenMM's own rule
            # alpha = sqrt(-ln(2 tol))/r_c, K ≥ 2 alpha L / (3 tol^(1/5)) (before rounding
            # K up to a size its FFT likes)
            a = math.sqrt(-math.log(2.0 * tolerance)) / cutoff
            k = math.ceil(2.0 * a * box / (3.0 * tolerance**0.2))
            self.parameters = (a, k, k, k)
        self.system = system

    def forces(self) -> np.ndarray:
        from openmm import unit

        st = self.context.getState(getForces=True)
        f = st.getForces(asNumpy=True).value_in_unit(unit.kilojoule_per_mole / unit.nanometer)
        return np.asarray(f) / ONE_4PI_EPS0

    def evaluate(self) -> None:
        """One force evaluation (what is timed; no copy of the forces into numpy)."""
        self.context.getState(getForces=True)


def openmm_scan(positions, box, fref, cutoffs, repeats, target_err):
    """For each cutoff: (tolerance, measured error, seconds) points bracketing target_err."""
    rows = []
    for rc in cutoffs:
        if rc >= 0.5 * box:
            continue
        pts = []
        tol = 4.0 * target_err
        # walk the tolerance down by 2^(1/4) until the measured error is below the target
        # (OpenMM's error is ≈ 0.5–1 × its tolerance)
        for _ in range(24):
            omm = OpenMMPME(positions, box, rc, tol)
            err = rel_rms(omm.forces(), fref)
            sec = median_time(omm.evaluate, repeats)
            a, kx, _, _ = omm.parameters
            pts.append({"cutoff": rc, "tolerance": tol, "error": err, "seconds": sec,
                        "alpha": a, "mesh": kx})
            del omm
            if err <= target_err:
                break
            tol /= 2.0**0.25
        rows.append(pts)
    return rows


def interpolate_at(pts, target_err):
    """Seconds at ``target_err`` by log-log interpolation between bracketing points."""
    below = [p for p in pts if p["error"] <= target_err]
    above = [p for p in pts if p["error"] > target_err]
    if not below:
        return None
    lo = min(below, key=lambda p: p["seconds"])
    if not above:
        return lo["seconds"]
    hi = min(above, key=lambda p: p["error"])
    if hi["seconds"] >= lo["seconds"]:
        return lo["seconds"]
    t = (math.log(target_err) - math.log(lo["error"])) / (
        math.log(hi["error"]) - math.log(lo["error"]))
    return math.exp(math.log(lo["seconds"]) + t * (math.log(hi["seconds"])
                                                   - math.log(lo["seconds"])))


def reference_forces(positions, box):
    from chargedgas.ewald import Ewald

    q = np.ones(positions.shape[0])
    return Ewald(box, q, accuracy=1e-10).energy_forces(positions)[1]


def run_pme(sizes, accuracy, repeats, omm_cutoffs, nu=0.1, out=print, pin=True):
    from chargedgas.ewald import Ewald

    results = []
    # one core for both codes: OpenMM's CPU platform computes the PME mesh part on a helper
    # thread concurrently with the direct space even with Threads=1 (its CPU time per call
    # exceeds its wall time unpinned), so "one thread" is made "one core" here
    affinity = os.sched_getaffinity(0)
    if pin:
        os.sched_setaffinity(0, {max(affinity)})
    for n in sizes:
        pos, box = configuration(n, nu)
        q = np.ones(n)
        fref = reference_forces(pos, box)
        ew = Ewald(box, q, accuracy=accuracy, threads=1)
        err = rel_rms(ew.energy_forces(pos)[1], fref)
        p = ew.parameters
        scan = openmm_scan(pos, box, fref, omm_cutoffs, repeats, err)
        best = None
        for pts in scan:
            t = interpolate_at(pts, err)
            if t is not None and (best is None or t < best[0]):
                best = (t, pts)
        # final comparison in one window: the bracketing OpenMM settings of the best cutoff
        # and ours, timed in alternation (ABC ABC …), min over rounds (load spikes only ever
        # add time)
        pts = best[1]
        below = [x for x in pts if x["error"] <= err]
        above = [x for x in pts if x["error"] > err]
        chosen = below[-1:] + (above[-1:] if above else [])
        ctxs = [OpenMMPME(pos, box, x["cutoff"], x["tolerance"]) for x in chosen]
        fns = [lambda ew=ew, pos=pos: ew.energy_forces(pos)] + [c.evaluate for c in ctxs]
        mins = [math.inf] * len(fns)
        cpus = [math.inf] * len(fns)
        for fn in fns:
            fn()
        for _ in range(max(repeats, 5)):
            for k, fn in enumerate(fns):
                c = time.process_time()
                t = time.perf_counter()
                fn()
                mins[k] = min(mins[k], time.perf_counter() - t)
                cpus[k] = min(cpus[k], time.process_time() - c)
        ours = mins[0]
        for x, tmin in zip(chosen, mins[1:], strict=True):
            x["seconds"] = tmin
        best = (interpolate_at(chosen, err), pts)
        # the same with process CPU time (robust against descheduling on a loaded machine;
        # both codes run one compute thread here)
        cpu_pts = [dict(x, seconds=tc) for x, tc in zip(chosen, cpus[1:], strict=True)]
        omm_cpu = interpolate_at(cpu_pts, err)
        ours_cpu = cpus[0]
        del ctxs
        row = {
            "part": "pme", "N": n, "nu": nu, "L": box, "requested": accuracy,
            "ours_ms": 1e3 * ours, "ours_error": err,
            "ours_params": {"alpha": p.alpha, "r_cut": p.r_cut, "mesh": p.mesh,
                            "order": p.order, "method": p.method},
            "openmm_ms": None if best is None else 1e3 * best[0],
            "openmm_cutoff": None if best is None else best[1][0]["cutoff"],
            "openmm_points": [dict(tol=x["tolerance"], err=x["error"], ms=1e3 * x["seconds"],
                                   rc=x["cutoff"], alpha=x["alpha"], mesh=x["mesh"])
                              for pts in scan for x in pts],
        }
        row["ratio_time_ours_over_openmm"] = (None if best is None
                                              else ours / best[0])
        row["ours_cpu_ms"] = 1e3 * ours_cpu
        row["openmm_cpu_ms"] = 1e3 * omm_cpu
        row["ratio_cpu_ours_over_openmm"] = ours_cpu / omm_cpu
        results.append(row)
        out(f"PME  N={n:>6}  ours {1e3 * ours:8.2f} ms (err {err:.2e}, K={p.mesh}, "
            f"p={p.order}, rc={p.r_cut:.2f})  OpenMM {row['openmm_ms']:8.2f} ms "
            f"(rc={row['openmm_cutoff']})  time ratio ours/OpenMM = "
            f"{row['ratio_time_ours_over_openmm']:.3f}  (CPU: {1e3 * ours_cpu:.2f} / "
            f"{1e3 * omm_cpu:.2f} ms = {row['ratio_cpu_ours_over_openmm']:.3f})")
    os.sched_setaffinity(0, affinity)
    return results


# -------------------------------------------------------------------------------- EDMD


def anchor_edmd(nu: float, n: int) -> dict:
    script = ANCHORS / "edmd" / "anchor_edmd.sh"
    r = subprocess.run(["bash", str(script), str(nu), str(n)], capture_output=True, text=True,
                       check=True)
    m = re.search(r"collisions_per_second=([0-9.eE+-]+)", r.stdout)
    return {"collisions_per_second": float(m.group(1)), "stdout": r.stdout.strip(),
            "stderr": r.stderr.strip().splitlines()[-1] if r.stderr.strip() else ""}


class OursEDMD:
    """Our engine on the anchor's configuration kind, compiled and relaxed once."""

    def __init__(self, n: int, nu: float, per_particle: float = 40.0):
        from chargedgas.engine import HardSphereEngine

        self.engine = HardSphereEngine(random_fluid(n, nu, seed=1))
        self.engine.advance(max_collisions=5 * n // 2)  # compile + relax the MC configuration
        self.n_coll = int(per_particle * n / 2)

    def best_of(self, repeats: int) -> dict:
        best = None
        for _ in range(repeats):
            st = self.engine.advance(max_collisions=self.n_coll)
            rate = st.collisions / st.wall_seconds
            if best is None or rate > best["collisions_per_second"]:
                best = {"collisions_per_second": rate,
                        "events_per_collision": st.diagnostics["events"] / st.collisions,
                        "crossings_per_collision":
                            st.diagnostics["cell_crossings"] / st.collisions}
        return best


def run_edmd(repeats, rounds=3, out=print):
    """Per configuration, ``rounds`` alternations of (ours: best of ``repeats`` chunks; the C
    anchor: one run of 1e7 collisions).  The ratio is best over best (the same statistic for
    both codes); the median of the per-round ratios is printed beside it."""
    results = []
    for n, nu in EDMD_CASES:
        ours_engine = OursEDMD(n, nu)
        pairs = []
        for _ in range(rounds):
            pairs.append((ours_engine.best_of(repeats), anchor_edmd(nu, n)))
        ours = max((o for o, _ in pairs), key=lambda o: o["collisions_per_second"])
        c = max((c for _, c in pairs), key=lambda c: c["collisions_per_second"])
        ratio = ours["collisions_per_second"] / c["collisions_per_second"]
        per_round = [o["collisions_per_second"] / c_["collisions_per_second"] for o, c_ in pairs]
        results.append({"part": "edmd", "N": n, "nu": nu, "ours": ours, "anchor": c,
                        "rounds": [{"ours": o, "anchor": c_} for o, c_ in pairs],
                        "ratio_rate_ours_over_c": ratio,
                        "ratio_per_round": per_round,
                        "ratio_median_round": float(np.median(per_round))})
        out(f"EDMD N={n:>6} nu={nu}  ours {ours['collisions_per_second'] / 1e6:.3f} M coll/s "
            f"({ours['events_per_collision']:.2f} events/coll)  "
            f"C {c['collisions_per_second'] / 1e6:.3f} M  rate ratio ours/C = {ratio:.3f}  "
            f"(best of {rounds} rounds each; per round "
            f"{' '.join(f'{r:.3f}' for r in per_round)})")
    return results


# -------------------------------------------------------------------------------- step


def run_step(steps: int, out=print, n=10_000, nu=0.1, gamma=4.0, relax=2.0):
    from chargedgas.dynamics import BussiThermostat, ChargedDynamics, set_charges

    s = random_fluid(n, nu, seed=1)
    set_charges(s, coupling=gamma)
    if relax > 0:
        ChargedDynamics(s, thermostat=BussiThermostat(1.0, 0.1, seed=1)).advance(relax)
    dyn = ChargedDynamics(s)
    h = dyn.time_step
    dyn.advance(s.time + 5 * h * dyn.mts_ratio)  # warm-up: compile, lists
    # numba compilations inside the timed window would be counted as step time: recorded
    with numba.core.event.install_recorder("numba:compile") as rec:
        cpu0 = time.process_time()
        c = dyn.advance(s.time + steps * h * dyn.mts_ratio)
        cpu = time.process_time() - cpu0
    compiled = sorted({e.data["dispatcher"].py_func.__qualname__ for _, e in rec.buffer
                       if e.is_start})
    ps = c.diagnostics["steps"] * n
    us = 1e6 * c.wall_seconds / ps
    us_cpu = 1e6 * cpu / ps
    out(f"STEP N={n} nu={nu} Gamma={gamma}  {us:.2f} us/particle-step "
        f"(goal 2.5; ratio to goal {us / 2.5:.3f})  CPU {us_cpu:.2f} us  mts={dyn.mts}  "
        f"compiled in the timed window: {', '.join(compiled) or 'nothing'}")
    return [{"part": "step", "N": n, "nu": nu, "Gamma": gamma, "us_per_particle_step": us,
             "cpu_us_per_particle_step": us_cpu, "steps": c.diagnostics["steps"],
             "wall_seconds": c.wall_seconds, "cpu_seconds": cpu, "mts": dyn.mts,
             "ratio_to_goal": us / 2.5, "compiled_in_timed_window": compiled}]


def machine() -> dict:
    cpu = ""
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"date": time.strftime("%Y-%m-%d %H:%M:%S %Z"), "nproc": os.cpu_count(),
            "cpu": cpu, "python": platform.python_version(), "chargedgas": __version__,
            "chargedgas_path": str(Path(chargedgas.__file__).parent),
            "load": os.getloadavg()}


def _without_option(argv: list, name: str, many: bool = False) -> list:
    """``argv`` without ``name`` and its value(s)."""
    out, skip = [], False
    for arg in argv:
        if arg == name:
            skip = True
            continue
        if skip and not arg.startswith("--"):
            if not many:
                skip = False
            continue
        skip = False
        out.append(arg)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", choices=("pme", "edmd", "step"),
                    default=["pme", "edmd", "step"])
    ap.add_argument("--sizes", type=int, nargs="+", default=list(PME_SIZES))
    ap.add_argument("--accuracy", type=float, default=1e-4)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--omm-cutoffs", type=float, nargs="+", default=[3.0, 4.0, 5.0])
    ap.add_argument("--edmd-rounds", type=int, default=3,
                    help="EDMD: alternations of ours and the C anchor (best of each)")
    ap.add_argument("--steps", type=int, default=100, help="outer steps of the charged step")
    ap.add_argument("--no-pin", action="store_true",
                    help="PME: do not pin the process to one core")
    ap.add_argument("--json", type=Path, help="also write all rows to this file")
    ap.add_argument("--same-process", action="store_true",
                    help="run the parts in this process (default: each part in a fresh one)")
    a = ap.parse_args()
    info = machine()
    print("# " + json.dumps(info))
    print("# " + " ".join(sys.argv))
    rows = []
    if len(a.only) > 1 and not a.same_process:
        # each part in a fresh interpreter, so no part inherits another's memory, threads or
        # affinity (the step measured 2.98 µs after the EDMD part in one process, 2.1–2.4
        # alone, 13:43–13:48 UTC 2026-12-18)
        import tempfile

        for part in ("pme", "edmd", "step"):
            if part not in a.only:
                continue
            argv = [arg for arg in sys.argv[1:]]
            argv = _without_option(argv, "--only", many=True)
            argv = _without_option(argv, "--json")
            with tempfile.TemporaryDirectory() as tmp:
                out = Path(tmp) / "part.json"
                subprocess.run([sys.executable, __file__, "--only", part, "--json", str(out),
                                *argv], check=True)
                rows += json.loads(out.read_text())["rows"]
        if a.json:
            a.json.write_text(json.dumps({"machine": info, "argv": sys.argv, "rows": rows},
                                         indent=1))
        return
    if "pme" in a.only:
        rows += run_pme(a.sizes, a.accuracy, a.repeats, a.omm_cutoffs, pin=not a.no_pin)
    if "edmd" in a.only:
        rows += run_edmd(max(3, a.repeats // 2), a.edmd_rounds)
    if "step" in a.only:
        rows += run_step(a.steps)
    if a.json:
        a.json.write_text(json.dumps({"machine": info, "argv": sys.argv, "rows": rows},
                                     indent=1))


if __name__ == "__main__":
    main()
