"""The EDMD engine's one-event-ahead prefetch on against off, in one process, alternating.

One engine per case (``random_fluid`` seed 1, relaxed 5 collisions per particle); its
``lookahead`` flag is switched between chunks of ``--pp`` collisions per particle, the order
alternating by round, timed by process CPU time.  Prints the hot-array size, the best rate of
each setting and the median of the per-round ratios on/off.  The trajectory does not depend on
the flag (bitwise; tests/test_engine.py::test_lookahead_prefetch_is_invisible).

    PYTHONPATH=. flock /tmp/chargedgas-bench.lock python benchmarks/edmd_lookahead.py \\
        --cases 10000:0.1,30000:0.1,100000:0.1
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from chargedgas.engine import HardSphereEngine
from chargedgas.engine.core import _HOT_ARRAYS
from chargedgas.state import random_fluid


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="10000:0.1,30000:0.1,100000:0.1")
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--pp", type=float, default=40.0, help="collisions per particle per chunk")
    a = ap.parse_args()
    for case in a.cases.split(","):
        n, nu = int(case.split(":")[0]), float(case.split(":")[1])
        eng = HardSphereEngine(random_fluid(n, nu, seed=1))
        eng.advance(max_collisions=5 * n // 2)
        default = eng.lookahead
        hot = sum(getattr(eng, k).nbytes for k in _HOT_ARRAYS) / 2**20
        rates = {False: [], True: []}
        for r in range(a.rounds):
            for flag in ((False, True) if r % 2 == 0 else (True, False)):
                eng.lookahead = flag
                c0 = time.process_time()
                st = eng.advance(max_collisions=int(a.pp * n / 2))
                rates[flag].append(st.collisions / (time.process_time() - c0))
        ratio = np.median(np.array(rates[True]) / np.array(rates[False]))
        print(f"N={n} nu={nu} hot arrays {hot:.1f} MB (default {'on' if default else 'off'}): "
              f"off {max(rates[False]) / 1e6:.3f}, on {max(rates[True]) / 1e6:.3f} M coll/CPU s; "
              f"median round ratio on/off {ratio:.3f}", flush=True)


if __name__ == "__main__":
    main()
