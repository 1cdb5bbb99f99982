"""The charged step from one saved state: wall and CPU µs per particle-step, for comparing two
trees of the code in alternation on exactly the same configuration.

    PYTHONPATH=<tree> flock /tmp/chargedgas-bench.lock python benchmarks/step_from_state.py \
        --state /tmp/relaxed_10000.npz [--label old]

The state (N = 1e4, ν = 0.1, Γ = 4 unless given: ``random_fluid`` seed 1, then ``--relax``
time units with a Bussi thermostat at T = 1, as in ``against_anchors.py --only step``) is
made on the first call and saved to ``--state``; later calls load it, so every tree starts
from the same bits.  Default options (``--ewald-threads`` overrides that one); 5 warm-up
steps, then ``--steps`` timed steps.  The collision count and the total energy are printed so
that bitwise-equal trees can be seen to be equal.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from chargedgas.dynamics import BussiThermostat, ChargedDynamics, set_charges
from chargedgas.state import State, random_fluid


def load_or_make(path: str, n: int, nu: float, gamma: float, relax: float) -> State:
    if os.path.exists(path):
        d = np.load(path)
        return State(d["x"], d["v"], float(d["L"]), d["dia"], d["m"], d["q"], float(d["t"]))
    s = random_fluid(n, nu, seed=1)
    set_charges(s, coupling=gamma)
    if relax > 0:
        ChargedDynamics(s, thermostat=BussiThermostat(1.0, 0.1, seed=1)).advance(relax)
    np.savez(path, x=s.positions, v=s.velocities, L=s.box_length, dia=s.diameters,
             m=s.masses, q=s.charges, t=s.time)
    return s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--state", required=True, help=".npz file: loaded if present, else made")
    ap.add_argument("--n", type=int, default=10_000)
    ap.add_argument("--nu", type=float, default=0.1)
    ap.add_argument("--gamma", type=float, default=4.0)
    ap.add_argument("--relax", type=float, default=2.0)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--label", default="")
    ap.add_argument("--ewald-threads", type=int, default=None,
                    help="ChargedOptions.ewald_threads (default: the options' default)")
    a = ap.parse_args()
    s = load_or_make(a.state, a.n, a.nu, a.gamma, a.relax)
    n = s.n_particles
    kw = {} if a.ewald_threads is None else {"ewald_threads": a.ewald_threads}
    dyn = ChargedDynamics(s, **kw)
    h = dyn.time_step * dyn.mts_ratio
    dyn.advance(s.time + 5 * h)  # warm-up: compile, lists
    w0 = time.perf_counter()
    c0 = time.process_time()
    c = dyn.advance(s.time + a.steps * h)
    wall = time.perf_counter() - w0
    cpu = time.process_time() - c0
    ps = c.diagnostics["steps"] * n
    print(f"{a.label} N={n}: wall {1e6 * wall / ps:.2f} CPU {1e6 * cpu / ps:.2f} "
          f"us/particle-step  collisions {c.collisions}  E {dyn.total_energy:.12g}  "
          f"load {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
