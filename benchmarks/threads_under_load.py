"""The charged step on one thread and on the default threads, alternating, at N = argv[1]
(ν = 0.1, Γ = 4, from an unrelaxed random fluid; 30 steps after 3).  Start busy loops
beside it to see what the default costs on a loaded machine:

    (timeout 60 python -c "while True: pass" &); python benchmarks/threads_under_load.py 4000
"""

import sys
import time

from chargedgas.dynamics import ChargedDynamics, ChargedOptions, set_charges
from chargedgas.state import random_fluid

n = int(sys.argv[1]) if len(sys.argv) > 1 else 4000
s = random_fluid(n, 0.1, seed=1)
set_charges(s, coupling=4.0)
for _round in range(2):
    for threads in (1, None):
        st = s.copy()
        dyn = ChargedDynamics(st, options=ChargedOptions(ewald_threads=threads))
        h = dyn.time_step
        dyn.advance(st.time + 3 * h)
        w0 = time.perf_counter()
        c0 = time.process_time()
        c = dyn.advance(st.time + 30 * h)
        wall = time.perf_counter() - w0
        cpu = time.process_time() - c0
        ps = c.diagnostics["steps"] * n
        print(f"N={n} threads={threads}: {1e6 * wall / ps:.2f} us wall, "
              f"{1e6 * cpu / ps:.2f} us CPU per particle-step", flush=True)
