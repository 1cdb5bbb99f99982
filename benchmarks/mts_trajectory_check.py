"""Same results before and after a speed change?  Short runs from fixed seeds, saved to or
compared with a reference directory: collision count, positions, velocities, the Coulomb
energy series and the contact histogram (bitwise, and the largest differences).

    python benchmarks/mts_trajectory_check.py save DIR      # with the old code
    python benchmarks/mts_trajectory_check.py cmp DIR [--long-accuracy 1e-4]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from chargedgas.dynamics import ChargedDynamics, set_charges
from chargedgas.state import random_fluid

#: (N, ν, Γ, time units, mts)
CASES = [(1000, 0.02, 8.0, 3.0, True), (1000, 0.05, 4.0, 3.0, True),
         (1000, 0.02, 8.0, 1.0, False)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("mode", choices=("save", "cmp"))
    ap.add_argument("directory", type=Path)
    ap.add_argument("--long-accuracy", type=float, default=None,
                    help="MTS outer Ewald accuracy (1e-4 = the single-step one, as before "
                         "session 3)")
    args = ap.parse_args()
    args.directory.mkdir(parents=True, exist_ok=True)
    for n, nu, gamma, t, mts in CASES:
        s = random_fluid(n, nu, seed=3)
        set_charges(s, coupling=gamma)
        kw = {} if args.long_accuracy is None else {"long_accuracy": args.long_accuracy}
        dyn = ChargedDynamics(s, mts=mts, **kw)
        c = dyn.advance(t)
        path = args.directory / f"ref_{n}_{nu}_{gamma}_{mts}.npz"
        if args.mode == "save":
            np.savez(path, pos=s.positions, vel=s.velocities, coll=c.collisions, cou=c.coulomb,
                     hist=c.histogram)
            print(f"saved {path}: {c.collisions} collisions")
            continue
        ref = np.load(path)
        d = s.positions - ref["pos"]
        d -= s.box_length * np.round(d / s.box_length)
        print(f"N={n} ν={nu} Γ={gamma} mts={mts} (k={dyn.mts_ratio}): collisions {c.collisions}"
              f" vs {int(ref['coll'])}; max|Δr| {np.abs(d).max():.3g}, max|Δv| "
              f"{np.abs(s.velocities - ref['vel']).max():.3g}, max|ΔE_C| "
              f"{np.abs(c.coulomb - ref['cou']).max():.3g}; bitwise: positions "
              f"{np.array_equal(s.positions, ref['pos'])}, velocities "
              f"{np.array_equal(s.velocities, ref['vel'])}, E_C "
              f"{np.array_equal(c.coulomb, ref['cou'])}, histogram "
              f"{np.array_equal(c.histogram, ref['hist'])}")


if __name__ == "__main__":
    main()
