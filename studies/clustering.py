"""Does charge of either sign enhance clustering?  Freely cooling neutral, monopolar, bipolar
and Gaussian-charged gases side by side (issue 15; protocol in chargedgas.study.clustering,
results and figures in docs/clustering.md).

    # the runs (finished runs are skipped, interrupted ones resume from their checkpoint)
    python studies/clustering.py run --preset main
    python studies/clustering.py run --restitution 0.7 --packing-fraction 0.1 --seeds 1 2 3
    # k workers on one machine share the run list (a lock per run); give each cores/k threads
    python studies/clustering.py run --preset main --threads 1 &
    python studies/clustering.py run --preset main --threads 1 &
    # frame analysis, onsets, figures → data/clustering/summary.json, docs/figures/clustering_*
    python studies/clustering.py analyse
    # a run's frames as extended XYZ for OVITO (charge as a particle property)
    python studies/clustering.py export data/clustering/bipolar_nu0.1_e0.7_N10000_seed1

Presets (Γ0 chosen so that Γ = ⟨q²⟩/T reaches ~1 in the homogeneous cooling state when the
neutral gas of the same box starts to cluster, see docs/clustering.md):

* ``main``: N = 10⁴; e = 0.7 (Γ0 = 1e-3; the neutral gas to 150 collisions per particle, the
  charged ones to Γ = 10) at ν = 0.1 (seeds 1–3) and ν = 0.2 (seeds 1–2); e = 0.9 (Γ0 = 1e-4,
  neutral to 400) at ν = 0.1, seeds 1–2.
* ``stability``: neutral gases at ν = 0.1 in boxes on both sides of the critical sizes of the
  linear stability of the homogeneous cooling state: e = 0.95, N = 10⁴ (both modes stable);
  e = 0.9, N = 10⁴ and 2·10⁴ (shear unstable, heat stable) and 10⁵ (both unstable); seeds 1–2.
* ``smoke``: N = 1000, e = 0.7, ν = 0.1, one seed, ≤ 20 collisions per particle (minutes).

Runs go to data/clustering/<case>_nu<ν>_e<e>_N<N>_seed<s>/ (cooling.csv, run.json, charges.npy,
and frames/ — the frames are not kept in git; `analyse` writes each run's frames.csv from them).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "data" / "clustering"
FIG = ROOT / "docs" / "figures"

#: restitution → (Γ0, max collisions per particle of the neutral gas, of the charged gases);
#: the charged runs stop at Γ = 10, their cap is only a guard (the bound ± pairs of the
#: bipolar gas collide ~1/t_c times per unit time each, so τ_c runs far ahead there)
E_SETTINGS = {0.7: (1e-3, 150.0, 3000.0), 0.9: (1e-4, 400.0, 5000.0),
              0.95: (1e-5, 400.0, 8000.0)}


def _cap(e: float, kind: str) -> float:
    g0, neutral, charged = E_SETTINGS[e]
    return neutral if kind == "neutral" else charged


def preset_cases(name: str) -> list:
    from chargedgas.study.clustering import CASES, ClusteringCase

    cases = []
    if name == "smoke":
        for c in CASES:
            cases.append(ClusteringCase(c, 0.1, 0.7, 1000, 1, 1e-2,
                                        max_collisions_per_particle=20.0))
        return cases
    if name == "stability":
        # neutral gases on both sides of the critical boxes of the linear theory
        for e, n, cmax in ((0.95, 10_000, 400.0), (0.9, 10_000, 400.0), (0.9, 20_000, 400.0),
                           (0.9, 100_000, 250.0)):
            for seed in (1, 2):
                cases.append(ClusteringCase("neutral", 0.1, e, n, seed, E_SETTINGS[e][0],
                                            max_collisions_per_particle=cmax))
        return cases
    if name != "main":
        raise ValueError(f"unknown preset {name!r}; allowed: main, stability, smoke")
    # (ν, e, N, seeds, cases).  At e = 0.9 the box of 10⁴ grains is shear-unstable but
    # heat-stable (L/L_c = 1.31 and 0.73): the neutral gas forms vortices without clustering,
    # so a charged case that clusters there is an enhancement.  (The neutral gas clusters at
    # N = 5·10⁴; the charged runs there cost ~10 h of one core, left for a longer session.)
    plan = [(0.1, 0.7, 10_000, (1, 2, 3), CASES), (0.1, 0.9, 10_000, (1, 2), CASES),
            (0.2, 0.7, 10_000, (1, 2), CASES)]
    for nu, e, n, seeds, kinds in plan:
        for seed in seeds:
            for c in kinds:
                cases.append(ClusteringCase(c, nu, e, n, seed, E_SETTINGS[e][0],
                                            max_collisions_per_particle=_cap(e, c)))
    return cases


def cmd_run(args) -> int:
    import numba

    from chargedgas.study.clustering import CASES, ClusteringCase, run_case

    if args.threads is not None:
        # the charged runs' Ewald sums use numba's thread count (ChargedOptions.ewald_threads
        # = None); several workers with all cores each would oversubscribe the machine
        top = numba.config.NUMBA_NUM_THREADS
        if not 1 <= args.threads <= top:
            print(f"clustering.py run: --threads must be in 1..{top}, got {args.threads}",
                  file=sys.stderr)
            return 2
        numba.set_num_threads(args.threads)
    if args.preset:
        cases = preset_cases(args.preset)
    else:
        if args.restitution is None or args.packing_fraction is None:
            print("clustering.py run: give --preset or --restitution and --packing-fraction",
                  file=sys.stderr)
            return 2
        cases = []
        for nu in args.packing_fraction:
            for e in args.restitution:
                if e not in E_SETTINGS and not (args.coupling_start and args.max_collisions):
                    print(f"clustering.py run: no settings for e = {e}; give --coupling-start "
                          "and --max-collisions", file=sys.stderr)
                    return 2
                for seed in args.seeds:
                    for c in args.cases or CASES:
                        cases.append(ClusteringCase(
                            c, nu, e, args.n, seed,
                            args.coupling_start or E_SETTINGS[e][0],
                            max_collisions_per_particle=args.max_collisions or _cap(e, c),
                            frames_per_decade=args.frames_per_decade))
    print(f"{len(cases)} runs into {args.out}", flush=True)
    for k, case in enumerate(cases, 1):
        t0 = time.perf_counter()
        info = run_case(case, args.out, max_wall_seconds=args.max_wall_seconds,
                        progress=args.progress)
        fin = info.get("final") or {}
        print(f"[{k}/{len(cases)}] {case.name}: {info['stop_reason']}, "
              f"τ_c = {fin.get('tau_c', float('nan')):.1f}, Γ = {fin.get('coupling', 0):.3g}, "
              f"{time.perf_counter() - t0:.0f} s", flush=True)
    return 0


def cmd_analyse(args) -> int:
    from chargedgas.study.clustering_analysis import analyse_study

    analyse_study(args.out, fig_dir=args.fig_dir)
    return 0


def cmd_export(args) -> int:
    from chargedgas.study.clustering import export_extxyz

    print(export_extxyz(args.run_dir, args.output, args.every))
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run (or resume) the cooling runs")
    r.add_argument("--preset", choices=("main", "stability", "smoke"))
    r.add_argument("--restitution", type=float, nargs="+")
    r.add_argument("--packing-fraction", type=float, nargs="+")
    r.add_argument("--cases", nargs="+", choices=("neutral", "equal", "bipolar", "gaussian"))
    r.add_argument("--seeds", type=int, nargs="+", default=[1])
    r.add_argument("--n", type=int, default=10_000)
    r.add_argument("--coupling-start", type=float)
    r.add_argument("--max-collisions", type=float)
    r.add_argument("--frames-per-decade", type=float, default=8.0,
                   help="frames per decade of T (default 8)")
    r.add_argument("--max-wall-seconds", type=float, default=None,
                   help="per run: ends the run there (recorded as its stop reason); "
                        "a killed run resumes")
    r.add_argument("--progress", action="store_true")
    r.add_argument("--threads", type=int, default=None,
                   help="numba threads of this worker (default: all cores; cores/k for k "
                        "workers on one machine)")
    r.add_argument("--out", type=Path, default=OUT)
    a = sub.add_parser("analyse", help="frame analysis, onsets and figures")
    a.add_argument("--out", type=Path, default=OUT)
    a.add_argument("--fig-dir", type=Path, default=FIG)
    x = sub.add_parser("export", help="a run's frames as extended XYZ (OVITO)")
    x.add_argument("run_dir", type=Path)
    x.add_argument("--output", type=Path)
    x.add_argument("--every", type=int, default=1, help="every k-th frame")
    args = p.parse_args(argv)
    try:
        return {"run": cmd_run, "analyse": cmd_analyse, "export": cmd_export}[args.cmd](args)
    except ValueError as exc:
        print(f"clustering.py: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
