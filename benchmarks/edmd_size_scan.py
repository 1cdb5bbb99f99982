"""Our EDMD engine's collisions per second against N at fixed ν: how much the working set
(the hot arrays the event loop reads at random) costs once it outgrows the caches.

    PYTHONPATH=. flock /tmp/chargedgas-bench.lock python benchmarks/edmd_size_scan.py \
        [--nu 0.1] [--sizes 1000 2000 5000 10000 20000] [--repeats 5]

Each size: the anchor benchmark's engine (``against_anchors.OursEDMD``: ``random_fluid``
seed 1, relaxed 2.5 collisions per particle), best of ``--repeats`` chunks of 20 collisions
per particle; prints the hot arrays' size, M collisions/s and events per collision.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from against_anchors import OursEDMD  # noqa: E402

HOT = ("p", "ev", "tree", "keys", "head", "nxt", "prv")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--nu", type=float, default=0.1)
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 2000, 5000, 10000, 20000])
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    for n in a.sizes:
        ours = OursEDMD(n, a.nu)
        best = ours.best_of(a.repeats)
        hot = sum(getattr(ours.engine, k).nbytes for k in HOT)
        print(f"N={n:>7} nu={a.nu}  hot arrays {hot / 2**20:.2f} MB  "
              f"{best['collisions_per_second'] / 1e6:.3f} M coll/s  "
              f"{best['events_per_collision']:.2f} events/coll  "
              f"lookahead={ours.engine.lookahead}", flush=True)


if __name__ == "__main__":
    main()
