"""Speed and measured accuracy of the Ewald force evaluation (issue 3).

For N random non-overlapping unit spheres (random sequential insertion, seed 0) at packing
fraction ν, unit charges, prints per method and thread count: ms per ``energy_forces`` call
(min and median over repeats, after one warm-up call), the tuned parameters and the
measured relative RMS force error against a converged reference (classic Ewald at 1e-10
for N ≤ 2000, else SPME at 1e-9, whose own error is verified ≤ 1e-9 by the tests).

Run timings one at a time:
    flock /tmp/chargedgas-bench.lock python benchmarks/ewald_forces.py
    flock /tmp/chargedgas-bench.lock python benchmarks/ewald_forces.py --sizes 1000 --repeats 20
    python benchmarks/ewald_forces.py --accuracy-scan --sizes 100 2000
    python benchmarks/ewald_forces.py --coupled 8 --sizes 500 --nu 0.1
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numba
import numpy as np
from numba import njit

from chargedgas import __version__
from chargedgas.ewald import Ewald


@njit(cache=True)
def _rsa(n, box, seed):
    """Random sequential insertion of n unit spheres in a periodic cube (cell list)."""
    np.random.seed(seed)
    nc = max(1, int(box))
    cap = 8
    cell_count = np.zeros(nc * nc * nc, np.int64)
    cell_members = np.empty((nc * nc * nc, cap), np.int64)
    pos = np.empty((n, 3))
    k = 0
    while k < n:
        x = np.random.random() * box
        y = np.random.random() * box
        z = np.random.random() * box
        cx = min(int(x * nc / box), nc - 1)
        cy = min(int(y * nc / box), nc - 1)
        cz = min(int(z * nc / box), nc - 1)
        ok = True
        for dx in range(-1, 2):
            for dy in range(-1, 2):
                for dz in range(-1, 2):
                    c = (((cx + dx) % nc) * nc + (cy + dy) % nc) * nc + (cz + dz) % nc
                    for m in range(cell_count[c]):
                        j = cell_members[c, m]
                        rx = x - pos[j, 0]
                        ry = y - pos[j, 1]
                        rz = z - pos[j, 2]
                        rx -= box * math.floor(rx / box + 0.5)
                        ry -= box * math.floor(ry / box + 0.5)
                        rz -= box * math.floor(rz / box + 0.5)
                        if rx * rx + ry * ry + rz * rz < 1.0:
                            ok = False
        c = (cx * nc + cy) * nc + cz
        if ok and cell_count[c] < cap:
            pos[k, 0] = x
            pos[k, 1] = y
            pos[k, 2] = z
            cell_members[c, cell_count[c]] = k
            cell_count[c] += 1
            k += 1
    return pos


def random_spheres(n: int, nu: float, seed: int = 0):
    box = (n * math.pi / (6.0 * nu)) ** (1.0 / 3.0)
    return _rsa(n, box, seed), box


def rel_rms(f, fref) -> float:
    return float(np.sqrt(((f - fref) ** 2).sum(axis=1).mean() / (fref**2).sum(axis=1).mean()))


def time_calls(ew: Ewald, pos, repeats: int):
    """(min wall ms, median wall ms, median CPU ms) per call.

    CPU time (all threads of the process) is robust against other jobs sharing the cores;
    with 1 thread it is the cost of the call.
    """
    ew.energy_forces(pos)  # warm-up (JIT, caches)
    ts, cs = [], []
    for _ in range(repeats):
        c = time.process_time()
        t = time.perf_counter()
        ew.energy_forces(pos)
        ts.append(time.perf_counter() - t)
        cs.append(time.process_time() - c)
    return 1e3 * min(ts), 1e3 * float(np.median(ts)), 1e3 * float(np.median(cs))


def breakdown(ew: Ewald, pos, q, repeats: int = 10) -> dict:
    """Median CPU ms of the parts of one SPME call (real space, spread, FFTs, gather)."""
    import scipy.fft

    from chargedgas.ewald._spme_kernels import GATHER, SPREAD
    from chargedgas.ewald.realspace import real_space
    from chargedgas.ewald.spme import gather, mesh_order, spread, spread_blocks

    p = ew.parameters
    sp = ew._spme
    f = np.zeros_like(pos)
    box = ew.box_length
    grid = sp._grid
    qhat = scipy.fft.rfftn(grid)
    phi = scipy.fft.irfftn(qhat * sp._g, s=grid.shape)
    perm, row_start = mesh_order(pos, box, p.mesh)
    nblk = spread_blocks(p.mesh, p.order)
    w, d, first = sp.weights(pos, perm)
    n = pos.shape[0]
    e_part = np.empty(n)
    scale = p.mesh / box
    parts = {
        "real": lambda: real_space(pos, q, box, p.alpha, p.r_cut, f, ew._work),
        "sort": lambda: mesh_order(pos, box, p.mesh),
        "weights": lambda: sp.weights(pos, perm),
        "spread": lambda: (SPREAD[p.order](w, first, q, p.mesh, grid, perm, row_start, nblk)
                           if p.order in SPREAD else
                           spread(w, first, q, p.mesh, p.order, grid, perm, row_start, nblk)),
        "fft": lambda: scipy.fft.irfftn(scipy.fft.rfftn(grid) * sp._g, s=grid.shape,
                                        overwrite_x=True),
        "gather": lambda: (GATHER[p.order](w, d, first, q, scale, p.mesh, phi, f, perm, 0, n,
                                           e_part)
                           if p.order in GATHER else
                           gather(w, d, first, q, scale, p.mesh, p.order, phi, f, perm, 0, n,
                                  e_part)),
    }
    out = {}
    for name, fn in parts.items():
        fn()
        cs = []
        for _ in range(repeats):
            c = time.process_time()
            fn()
            cs.append(time.process_time() - c)
        out[name] = 1e3 * float(np.median(cs))
    return out


def calibrate_cost_model(n: int = 16000, nu: float = 0.1, seed: int = 0) -> None:
    """Fit the cost-model constants of ``realspace.cell_cost`` and ``tuning`` (1 thread).

    Real space: min time of ``real_space_cells_half`` over r_c = 3 … 6 and reach 1 … 3,
    fitted as N (C_STRIPE nb² + C_CANDIDATE nb³ n ℓ³ + C_PAIR (4π/3) n r_c³), nb = 2·reach+1.
    SPME: weights + spread + gather per particle for p = 4 … 8 (fit C_SPLINE p³ + C_SPLINE0),
    and forward + inverse real FFT plus the influence multiply for K = 24 … 200 (fit C_FFT
    K³ log₂ K³).  Prints the constants to paste into the sources.
    """
    import scipy.fft

    from chargedgas.ewald import realspace as rs
    from chargedgas.ewald._spme_kernels import GATHER, SPREAD
    from chargedgas.ewald.spme import SPMEReciprocal, mesh_order, spread_blocks

    numba.set_num_threads(1)
    pos, box = random_spheres(n, nu, seed)
    q = np.ones(n)
    dens = n / box**3

    def best(fn, r=5):
        fn()
        ts = []
        for _ in range(r):
            t = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t)
        return min(ts)

    rows, ts = [], []
    work = np.empty((rs.N_CHUNKS, n, 3))
    f = np.zeros((n, 3))
    e_part = np.empty(n)
    for rc in (3.0, 4.0, 5.0, 6.0):
        tab = rs.erfc_table(0.7 * rc)
        for nc, reach in rs.cell_grid_options(box, rc, n):
            nb = 2 * reach + 1
            side = box / nc
            t = best(lambda nc=nc, reach=reach, rc=rc, tab=tab: rs.real_space_cells_half(
                pos, q, box, 0.7, rc, nc, reach, tab, f, work, 0.7 * rc <= rs.ERFC_FAST_XMAX))
            rows.append([n * nb * nb, n * nb**3 * dens * side**3,
                         n * 4.0 / 3.0 * math.pi * dens * rc**3])
            ts.append(t)
            print(f"real rc={rc} nc={nc} reach={reach}: {1e3 * t:.2f} ms", flush=True)
    coef = np.linalg.lstsq(np.array(rows), np.array(ts), rcond=None)[0]
    print(f"C_STRIPE = {coef[0]:.3g}\nC_CANDIDATE = {coef[1]:.3g}\nC_PAIR = {coef[2]:.3g}")
    # splines
    rows, ts = [], []
    for p in (4, 5, 6, 7, 8):
        k = 64
        sp = SPMEReciprocal(box, 0.7, k, p)
        perm, rstart = mesh_order(pos, box, k)
        nblk = spread_blocks(k, p)
        phi = np.random.default_rng(0).random((k, k, k))

        def run(sp=sp, perm=perm, rstart=rstart, nblk=nblk, phi=phi, p=p, k=k):
            w, d, first = sp.weights(pos, perm)
            SPREAD[p](w, first, q, k, sp._grid, perm, rstart, nblk)
            GATHER[p](w, d, first, q, k / box, k, phi, f, perm, 0, n, e_part)

        t = best(run)
        # the grid zeroing in spread is K³ work: counted with the FFT below
        rows.append([n * p**3, n])
        ts.append(t)
        print(f"splines p={p}: {1e3 * t:.2f} ms", flush=True)
    coef = np.linalg.lstsq(np.array(rows), np.array(ts), rcond=None)[0]
    print(f"C_SPLINE = {coef[0]:.3g}\nC_SPLINE0 = {coef[1]:.3g}")
    rows, ts = [], []
    for k in (24, 32, 40, 48, 64, 80, 96, 120, 144, 160, 200):
        k = scipy.fft.next_fast_len(k, real=True)
        g = np.random.default_rng(0).random((k, k, k))
        infl = np.random.default_rng(1).random((k, k, k // 2 + 1))

        def run(g=g, infl=infl, k=k):
            g[:] = 0.0
            qh = scipy.fft.rfftn(g)
            qh *= infl
            scipy.fft.irfftn(qh, s=g.shape, overwrite_x=True)

        t = best(run)
        rows.append([k**3 * math.log2(k**3)])
        ts.append(t)
        print(f"fft K={k}: {1e3 * t:.2f} ms", flush=True)
    coef = np.linalg.lstsq(np.array(rows), np.array(ts), rcond=None)[0]
    print(f"C_FFT = {coef[0]:.3g}")


def accuracy_scan(sizes, seed: int = 0) -> None:
    """Measured ε/accuracy (a priori force scale, and after ``calibrate``) and estimate."""
    print(f"{'N':>6} {'nu':>5} {'acc':>7} {'method':>7} {'eps/acc':>8} {'calib':>6} "
          f"{'est':>5}  parameters")
    worst = {"a priori": 0.0, "calibrated": 0.0}
    for n in sizes:
        for nu in (0.01, 0.1, 0.3):
            pos, box = random_spheres(n, nu, seed)
            q = np.ones(n)
            _, fref = Ewald(box, q, accuracy=1e-11, method="classic").energy_forces(pos)
            for acc in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7):
                for method in ("classic", "spme"):
                    ew = Ewald(box, q, accuracy=acc, method=method)
                    e0 = rel_rms(ew.energy_forces(pos)[1], fref) / acc
                    ew.calibrate(pos)
                    e1 = rel_rms(ew.energy_forces(pos)[1], fref) / acc
                    est = ew.achieved_error_estimate / acc
                    worst["a priori"] = max(worst["a priori"], e0)
                    worst["calibrated"] = max(worst["calibrated"], e1)
                    print(f"{n:>6} {nu:>5} {acc:>7.0e} {method:>7} {e0:>8.2f} {e1:>6.2f} "
                          f"{est:>5.2f}  {ew!r}", flush=True)
    print("worst eps/accuracy:", worst)


def coupled_check(n: int, nu: float, coupling: float, seed: int = 0) -> None:
    """ε/accuracy on configurations of a thermostatted charged hard-sphere run (Γ, ν).

    Uses chargedgas.dynamics (elastic, Bussi thermostat at T = 1); every time unit compares
    F_rms with the a-priori scale, and the measured ε at 1e-4 of fresh objects with and
    without ``temperature=`` and of one adaptive object kept for the whole run.
    """
    from chargedgas.dynamics import BussiThermostat, ChargedDynamics, set_charges
    from chargedgas.state import random_fluid

    st = random_fluid(n, nu, temperature=1.0, seed=seed)
    set_charges(st, coupling=coupling)
    dyn = ChargedDynamics(st, restitution=1.0, thermostat=BussiThermostat(1.0, 0.5, seed=1))
    acc = 1e-4
    # one object for the whole run, as in an integrator (adaptive re-tuning, the default)
    persistent = Ewald(st.box_length, st.charges, accuracy=acc, method="spme")
    persistent.energy_forces(st.positions)
    for _ in range(6):
        dyn.advance(dyn.time + 1.0)
        pos = st.positions.copy()
        ref = Ewald(st.box_length, st.charges, accuracy=1e-10, method="classic")
        _, fref = ref.energy_forces(pos)
        rms = float(np.sqrt((fref**2).sum(axis=1).mean()))
        line = [f"t={dyn.time:.0f} T={st.temperature:.3f} F_rms={rms:.3f} "
                f"a-priori={Ewald(st.box_length, st.charges).parameters.force_scale:.3f}"]
        for temp in (None, st.temperature):
            for method in ("classic", "spme"):
                ew = Ewald(st.box_length, st.charges, accuracy=acc, method=method,
                           temperature=temp)
                err = rel_rms(ew.energy_forces(pos)[1], fref)
                tag = "T" if temp else "-"
                line.append(f"{method}[{tag}] eps/acc={err / acc:.2f}")
        persistent.energy_forces(pos)  # as the previous step of a run: may re-tune
        err = rel_rms(persistent.energy_forces(pos)[1], fref)
        line.append(f"persistent spme eps/acc={err / acc:.2f} (retunes {persistent.n_retunes})")
        print(" | ".join(line), flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000, 100000])
    ap.add_argument("--nu", type=float, default=0.1)
    ap.add_argument("--accuracy", type=float, default=1e-4)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--classic-max", type=int, default=10000,
                    help="largest N timed with classic Ewald")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true", help="also print one JSON line per row")
    ap.add_argument("--breakdown", action="store_true",
                    help="print CPU ms of the SPME parts (1 thread)")
    ap.add_argument("--accuracy-scan", action="store_true",
                    help="instead of timing: measured error / requested accuracy for "
                         "nu = 0.01, 0.1, 0.3 and accuracy 1e-3 … 1e-7 at the given sizes")
    ap.add_argument("--coupled", type=float, default=None, metavar="GAMMA",
                    help="instead of timing: accuracy on thermostatted charged hard-sphere "
                         "configurations at coupling GAMMA (first --sizes entry, --nu)")
    ap.add_argument("--calibrate", action="store_true",
                    help="instead of timing: fit the cost-model constants (1 thread)")
    args = ap.parse_args()
    if args.calibrate:
        calibrate_cost_model()
        return
    if args.coupled is not None:
        coupled_check(args.sizes[0], args.nu, args.coupled, args.seed)
        return
    if args.accuracy_scan:
        accuracy_scan(args.sizes, args.seed)
        return

    print(f"chargedgas {__version__}; numba threads available {numba.config.NUMBA_NUM_THREADS},"
          f" layer {numba.config.THREADING_LAYER}; nu={args.nu}, accuracy={args.accuracy:g}")
    print("wall: min/median over repeats; cpu: median CPU time of the process per call")
    print(f"{'N':>7} {'method':>7} {'thr':>3} {'wall min':>9} {'median':>9} {'cpu ms':>9} "
          f"{'cpu us/N':>8} {'err/acc':>7}  parameters")
    for n in args.sizes:
        pos, box = random_spheres(n, args.nu, args.seed)
        q = np.ones(n)
        if n <= 2000:
            ref = Ewald(box, q, accuracy=1e-10, method="classic")
        else:
            ref = Ewald(box, q, accuracy=1e-9, method="spme")
        _, fref = ref.energy_forces(pos)
        for method in ("spme", "classic"):
            if method == "classic" and n > args.classic_max:
                continue
            for threads in args.threads:
                ew = Ewald(box, q, accuracy=args.accuracy, method=method, threads=threads)
                _, f = ew.energy_forces(pos)
                err = rel_rms(f, fref)
                reps = args.repeats if (method == "spme" or n <= 1000) else 2
                tmin, tmed, tcpu = time_calls(ew, pos, reps)
                p = ew.parameters
                par = (f"alpha={p.alpha:.3f} r_cut={p.r_cut:.2f} "
                       + (f"k_max={p.k_max}" if method == "classic"
                          else f"mesh={p.mesh} order={p.order}"))
                print(f"{n:>7} {method:>7} {threads:>3} {tmin:>9.2f} {tmed:>9.2f} {tcpu:>9.2f} "
                      f"{tcpu / n * 1e3:>8.2f} {err / args.accuracy:>7.2f}  {par}", flush=True)
                if args.breakdown and method == "spme" and threads == 1:
                    numba.set_num_threads(1)
                    parts = breakdown(ew, pos, q)
                    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
                    print("        parts (cpu ms): "
                          + ", ".join(f"{k} {v:.2f}" for k, v in parts.items()), flush=True)
                if args.json:
                    print(json.dumps({"n": n, "nu": args.nu, "accuracy": args.accuracy,
                                      "method": method, "threads": threads, "ms_min": tmin,
                                      "ms_median": tmed, "cpu_ms_median": tcpu,
                                      "relative_error": err,
                                      "parameters": ew.metadata()}))


if __name__ == "__main__":
    main()
