"""``chargedgas cool``: free cooling of inelastic charged hard spheres from a small starting Γ;
writes the windowed time series (``cooling.csv``) and a JSON summary (``cooling.json``)."""

from __future__ import annotations

import argparse
import json
import sys

from chargedgas.state import MAX_PACKING_FRACTION


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "cool",
        help="free cooling run: T, Γ(t), energies, collision/dissipation rates, g_chs",
        description="Equilibrate N charged spheres (d = m = 1) elastically at T = 1, then let "
        "them cool with restitution e < 1 until --stop-coupling or --duration.  One CSV row "
        "per window of --window-collisions collisions per particle.",
    )
    p.add_argument("--particles", type=int, default=500, help="number of spheres N (≥ 2)")
    p.add_argument("--packing-fraction", type=float, default=0.1,
                   help=f"ν = (π/6) n d³, in (0, {MAX_PACKING_FRACTION}]")
    p.add_argument("--restitution", type=float, default=0.95, help="restitution e in (0, 1)")
    p.add_argument("--coupling", type=float, default=0.5,
                   help="Γ0 = q²/(d m T0) at the start (T0 = 1), ≥ 0")
    p.add_argument("--stop-coupling", type=float, default=None,
                   help="stop when the window's Γ reaches this value")
    p.add_argument("--duration", type=float, default=None, help="stop at this simulated time")
    p.add_argument("--contact-duration", type=float, default=0.0,
                   help="TC-model contact duration t_c ≥ 0 (0: off)")
    p.add_argument("--window-collisions", type=float, default=0.5,
                   help="collisions per particle per window (> 0)")
    p.add_argument("--window-time", type=float, default=None,
                   help="also close a window after this much simulated time (> 0; for runs "
                   "where collisions become rare)")
    p.add_argument("--time-step", type=float, default=None,
                   help="force a fixed inner time step (> 0; default: the rule of "
                   "docs/dynamics.md)")
    p.add_argument("--seed", type=int, default=0, help="random seed")
    p.add_argument("--max-wall-seconds", type=float, default=3600.0,
                   help="wall-time cap (checked inside windows; it ends the run, the finished "
                   "windows are kept)")
    p.add_argument("--out", default="cooling", help="output directory (created)")
    p.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
    return p


def main(args) -> int:
    from chargedgas.cooling import WindowWriter, run_cooling

    if args.stop_coupling is None and args.duration is None:
        raise ValueError("give --stop-coupling and/or --duration")
    # cooling.csv grows window by window, so a run that is stopped keeps what it finished
    writer = WindowWriter(args.out)
    try:
        result = _run(run_cooling, args, writer)
    finally:
        writer.close()
    csv_path, json_path = result.write(args.out)
    summary = dict(result.summary, csv=str(csv_path), json=str(json_path))
    print(json.dumps(summary), file=sys.stdout)
    return 0


def _run(run_cooling, args, writer):
    return run_cooling(
        n_particles=args.particles,
        packing_fraction=args.packing_fraction,
        restitution=args.restitution,
        coupling=args.coupling,
        stop_coupling=args.stop_coupling,
        duration=args.duration,
        seed=args.seed,
        contact_duration=args.contact_duration,
        window_collisions=args.window_collisions,
        window_time=args.window_time,
        time_step=args.time_step,
        max_wall_seconds=args.max_wall_seconds,
        progress=not args.quiet,
        on_window=writer,
    )
