"""The 3D engine of a git revision against the working tree's, in one process, alternating.

The old ``chargedgas/engine`` is copied from ``git show REV:...`` into a throw-away package under
/tmp (imports rewritten), both engines start from the same ``random_fluid`` configuration and
relax 5 collisions per particle, then chunks of ``--pp`` collisions per particle are run
alternately (old, new, new, old, ...), timed by process CPU time (the machine is shared; the
order alternates so that a change of load hits both).  Prints the best rate of each and the
median of the per-round ratios; with ``--check`` also whether every engine array (particle
and event records, tree, cells, permutation) is bitwise equal after the same collisions.

    flock /tmp/chargedgas-bench.lock python benchmarks/edmd_ab.py --rev main --check \\
        --cases 10000:0.1,10000:0.3,100000:0.1
"""

from __future__ import annotations

import argparse
import importlib
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from chargedgas.engine import HardSphereEngine as New
from chargedgas.state import random_fluid

ROOT = Path(__file__).resolve().parents[1]
ARRAYS = ("p", "ev", "tree", "keys", "head", "nxt", "prv", "perm")


def old_engine(rev: str):
    sha = subprocess.check_output(["git", "-C", str(ROOT), "rev-parse", "--short", rev],
                                  text=True).strip()
    pkg = f"cgold_{sha}"
    base = Path("/tmp") / "chargedgas-edmd-ab" / pkg
    if not base.exists():
        base.mkdir(parents=True)
        files = subprocess.check_output(["git", "-C", str(ROOT), "ls-tree", "--name-only", sha,
                                         "chargedgas/engine/"], text=True).split()
        for f in files:
            src = subprocess.check_output(["git", "-C", str(ROOT), "show", f"{sha}:{f}"],
                                          text=True)
            src = src.replace("chargedgas.engine.", f"{pkg}.")
            src = src.replace("from chargedgas.engine import", f"from {pkg} import")
            (base / Path(f).name).write_text(src)
    sys.path.insert(0, str(base.parent))
    return importlib.import_module(f"{pkg}.core").HardSphereEngine, sha


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rev", default="main")
    ap.add_argument("--cases", default="10000:0.1,10000:0.3")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--pp", type=float, default=40.0, help="collisions per particle per chunk")
    ap.add_argument("--check", action="store_true")
    a = ap.parse_args()
    Old, sha = old_engine(a.rev)
    for case in a.cases.split(","):
        n, nu = int(case.split(":")[0]), float(case.split(":")[1])
        engs = {"old": Old(random_fluid(n, nu, seed=1)), "new": New(random_fluid(n, nu, seed=1))}
        for e in engs.values():
            e.advance(max_collisions=5 * n // 2)
        ncoll = int(a.pp * n / 2)
        rates = {"old": [], "new": []}
        events = {}
        for r in range(a.repeats):
            for name in (("old", "new") if r % 2 == 0 else ("new", "old")):
                c0 = time.process_time()
                st = engs[name].advance(max_collisions=ncoll)
                rates[name].append(st.collisions / (time.process_time() - c0))
                events[name] = st.diagnostics["events"] / st.collisions
        ratio = np.median(np.array(rates["new"]) / np.array(rates["old"]))
        print(f"N={n} nu={nu} {sha} best {max(rates['old']) / 1e6:.3f} M, working tree best "
              f"{max(rates['new']) / 1e6:.3f} M coll/CPU s: best-ratio "
              f"{max(rates['new']) / max(rates['old']):.3f}, median round ratio {ratio:.3f}; "
              f"events/coll {events['old']:.3f} / {events['new']:.3f}; "
              f"load {os.getloadavg()[0]:.2f}", flush=True)
        if a.check:
            eo, en = engs["old"], engs["new"]
            same = all(np.array_equal(getattr(eo, k).view(np.uint8), getattr(en, k).view(np.uint8))
                       for k in ARRAYS)
            print(f"  after {eo.total_collisions} collisions each: clock equal "
                  f"{eo.time == en.time}, every engine array bitwise equal {same}", flush=True)


if __name__ == "__main__":
    main()
