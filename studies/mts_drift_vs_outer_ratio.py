"""MTS NVE drift against the outer/inner ratio k at fixed inner step (docs/dynamics.md):
ν = 0.05, Γ = 4, N = 200, 8 starts × 20 collisions per particle, forced ``outer_ratio``.

    python studies/mts_drift_vs_outer_ratio.py 1 3 6
"""
import sys

import numpy as np

from chargedgas.dynamics import ChargedDynamics, set_charges
from chargedgas.dynamics.thermostat import BussiThermostat
from chargedgas.state import random_fluid
from chargedgas.statepoint import equilibrate

s = random_fluid(200, 0.05, seed=7)
set_charges(s, coupling=4)
equilibrate(ChargedDynamics(s, mts=True), 1.0, 3600.0, seed=7)
dt = ChargedDynamics(s.copy(), mts=True).time_step
starts = []
for r in range(8):
    ChargedDynamics(s, mts=True, thermostat=BussiThermostat(1.0, 0.1, seed=100 + r)).advance(
        s.time + 3.0)
    starts.append(s.copy())
for k in [int(a) for a in sys.argv[1:]]:
    per = []
    for st in starts:
        x = st.copy()
        dyn = ChargedDynamics(x, time_step=dt, mts=True, outer_ratio=k)
        e0 = dyn.total_energy
        temp = []
        while 2 * dyn.total_collisions < 20 * 200:
            c = dyn.advance(x.time + 2.0)
            temp.extend(c.temperature)
        cpp = 2 * dyn.total_collisions / 200
        per.append((dyn.total_energy - e0) / (200 * np.mean(temp)) / cpp)
    print(k, "drift per collision per particle", np.mean(per), "+-",
          np.std(per, ddof=1) / np.sqrt(len(per)), flush=True)
