"""Latency of one dependent random load against the size of the memory it is drawn from.

A pointer chase through one element per 64-byte line, in a random cyclic order, so each load
waits for the previous one; with ``--huge-pages`` the buffer is an anonymous memory map with
``madvise(MADV_HUGEPAGE)`` (as the EDMD engine's hot arrays), which removes most TLB misses.
Why: the EDMD engine's speed at large N is set by this curve (docs/performance.md, "One event
ahead").

    flock /tmp/chargedgas-bench.lock python benchmarks/memory_latency.py [--huge-pages]
"""

from __future__ import annotations

import argparse
import mmap
import time

import numpy as np
from numba import njit


@njit(cache=True)
def chase(nxt, steps):
    j = 0
    for _ in range(steps):
        j = nxt[j]
    return j


def buffer(n_lines: int, huge: bool):
    if not huge:
        return np.empty(n_lines * 8, dtype=np.int64), None
    page = 2 << 20
    m = mmap.mmap(-1, n_lines * 64 + 2 * page, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS)
    m.madvise(mmap.MADV_HUGEPAGE)
    raw = np.frombuffer(m, dtype=np.uint8)
    off = (-raw.ctypes.data) % page
    return raw[off:off + n_lines * 64].view(np.int64), m


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes-mb", type=float, nargs="+",
                    default=[0.5, 1, 2, 4, 8, 12, 16, 32, 64, 256])
    ap.add_argument("--huge-pages", action="store_true")
    ap.add_argument("--steps", type=int, default=2_000_000)
    a = ap.parse_args()
    rng = np.random.default_rng(1)
    for mb in a.sizes_mb:
        n = max(2, int(mb * 2**20 / 64))
        nxt, keep = buffer(n, a.huge_pages)
        order = rng.permutation(n)
        nxt[order * 8] = np.roll(order, -1) * 8
        chase(nxt, 1000)
        t = time.perf_counter()
        chase(nxt, a.steps)
        dt = time.perf_counter() - t
        print(f"{mb:8.2f} MB  {dt / a.steps * 1e9:6.1f} ns per dependent load"
              f"{'  (huge pages)' if a.huge_pages else ''}", flush=True)
        del nxt, keep


if __name__ == "__main__":
    main()
