"""The charged integrator's neighbour-list rebuild on one thread against two
(``dynamics.neighbor_lists.build_lists``), alternating in one process on the same state; the
lists are checked to be the same arrays.

    PYTHONPATH=. flock /tmp/chargedgas-bench.lock python benchmarks/list_build.py \
        --state /tmp/relaxed_10000.npz [--repeats 15]

The state is that of ``step_from_state.py`` (made there if absent); the list radii are those
the integrator uses for it (default options, single stepping: the kink list within
r_need + skin and the collision list within r_contact + skin).  Prints the median wall ms of
each and their ratio.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from step_from_state import load_or_make  # noqa: E402

from chargedgas.dynamics import ChargedDynamics  # noqa: E402
from chargedgas.dynamics.neighbor_lists import build_lists  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--state", required=True, help=".npz file: loaded if present, else made")
    ap.add_argument("--repeats", type=int, default=15)
    a = ap.parse_args()
    s = load_or_make(a.state, 10_000, 0.1, 4.0, 2.0)
    dyn = ChargedDynamics(s)
    args = (s.positions, dyn.box, dyn.r_need + dyn.skin, dyn.r_contact + dyn.skin)
    kw = {"with_half": dyn.mts}
    one = build_lists(*args, threads=1, **kw)
    two = build_lists(*args, threads=2, **kw)
    assert all(np.array_equal(x, y) for x, y in zip(one, two, strict=True))
    t = {1: [], 2: []}
    for _ in range(a.repeats):
        for threads in (1, 2):
            t0 = time.perf_counter()
            build_lists(*args, threads=threads, **kw)
            t[threads].append(time.perf_counter() - t0)
    m1, m2 = (1e3 * float(np.median(t[k])) for k in (1, 2))
    print(f"N={s.n_particles} r_list={args[2]:.3f} r_sub={args[3]:.3f}: one thread {m1:.2f} ms, "
          f"two threads {m2:.2f} ms, ratio {m2 / m1:.3f} (median of {a.repeats}; same lists)")


if __name__ == "__main__":
    main()
