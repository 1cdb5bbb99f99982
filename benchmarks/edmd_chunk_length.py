"""Does the anchor comparison's chunking favour ours?  `against_anchors.py` compares ours'
best of three chunks of 40 collisions per particle (2·10⁵ collisions, 0.2 s at N = 10⁴) with
one C run of 10⁷ collisions (13 s).  This times ours over one run of 10⁷ collisions as well,
beside both.

    PYTHONPATH=. flock /tmp/chargedgas-bench.lock python benchmarks/edmd_chunk_length.py
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import against_anchors as A  # noqa: E402


def main(n: int = 10_000, nu: float = 0.1, rounds: int = 2) -> None:
    ours = A.OursEDMD(n, nu)
    for rnd in range(rounds):
        b = ours.best_of(3)["collisions_per_second"]
        st = ours.engine.advance(max_collisions=10_000_000)
        long = st.collisions / st.wall_seconds
        c = A.anchor_edmd(nu, n)["collisions_per_second"]
        print(f"round {rnd}: ours best of 3 chunks {b / 1e6:.3f} M, ours one run of 1e7 "
              f"{long / 1e6:.3f} M, C 1e7 {c / 1e6:.3f} M coll/s; ratios {b / c:.3f} / "
              f"{long / c:.3f}", flush=True)


if __name__ == "__main__":
    main()
