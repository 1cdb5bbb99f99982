"""Spot check of the full preset with the current code: six state points run again (N = 500,
±1 %, new seeds 9000+) and compared, estimator by estimator, with the mean of the three
replicas in data/full/points (z = difference / combined error).  One line of JSON per point;
all of them in /tmp/spot/spot.json.

    python studies/spot_check_version.py
"""

import glob
import json
import math
import time
from pathlib import Path

import numpy as np

from chargedgas.statepoint import run_state_point

POINTS = [(0.1, 4), (0.2, 8), (0.1, 8), (0.05, 4), (0.05, 8), (0.02, 8)]


def main() -> None:
    out = []
    for i, (nu, g) in enumerate(POINTS):
        t0 = time.time()
        r = run_state_point(nu, g, n_particles=500, seed=9000 + i, target_error=0.01,
                            max_wall_seconds=3600).to_dict()
        pattern = f"data/full/points/nu{nu:g}_G{g:g}_N500_dtauto_r*_err0.01_cap3600.json"
        ref = [json.load(open(f))["result"] for f in sorted(glob.glob(pattern))]
        row = {"nu": nu, "G": g, "mts": r["mts"], "wall": time.time() - t0,
               "version": r["version"]}
        for est in ("collisions", "virial", "structure"):
            k = f"g_contact_{est}"
            gm = float(np.mean([x[k] for x in ref]))
            em = math.sqrt(sum(x[k + "_error"] ** 2 for x in ref)) / len(ref)
            z = (r[k] - gm) / math.hypot(r[k + "_error"], em)
            # (value, error, replicas' mean, its error, z)
            row[est] = (round(r[k], 5), round(r[k + "_error"], 5), round(gm, 5), round(em, 5),
                        round(z, 2))
        row["coupling"] = (r["coupling"], float(np.mean([x["coupling"] for x in ref])))
        row["drift"] = r["energy_drift"]
        out.append(row)
        print(json.dumps(row), flush=True)
    Path("/tmp/spot").mkdir(exist_ok=True)
    json.dump(out, open("/tmp/spot/spot.json", "w"), indent=1)


if __name__ == "__main__":
    main()
