"""Sweep over equilibrium state points (ν, Γ), in parallel, resumable.

Every state point is a :class:`PointSpec`.  ``run_sweep`` runs the points that have no result
file yet on a ``concurrent.futures`` executor — local processes by default (``jobs`` of them,
all cores unless told), or a Dask distributed cluster when given its scheduler address — and
writes each finished point at once, atomically (temporary file + ``os.replace``), to
``<out>/points/<key>.json``.  A sweep that is interrupted (Ctrl-C, kill -9, a crashed worker)
and started again skips every point with a result file and loses nothing that was finished.

Seeds: the seed of a point is drawn from ``numpy.random.SeedSequence(sweep_seed,
spawn_key=(crc32(identity),))`` where the identity is (ν, Γ, N, time step, replica), so the
same sweep seed gives the same numbers on any executor, in any order, and adding points to a
grid does not change the seeds of the others.

Run length: each point runs until the relative standard error of its contact value reaches
``target_error`` or its wall time reaches ``max_wall_seconds`` (both handed to the point
function, ``chargedgas.statepoint.run_state_point`` by default).
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import math
import multiprocessing
import os
import sys
import time
import tomllib
import zlib
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np

from chargedgas import validation
from chargedgas._version import __version__

__all__ = [
    "PointSpec",
    "SweepResult",
    "point_seed",
    "grid_points",
    "load_grid_file",
    "run_sweep",
    "load_results",
]

#: ν above which random_fluid cannot build a start configuration.
MAX_PACKING_FRACTION = 0.45


@dataclass(frozen=True)
class PointSpec:
    """One equilibrium state point of a sweep.

    packing_fraction ν = (π/6) n d³, coupling Γ = q²/(d m T) (target), n_particles N,
    target_error (relative standard error of g at which the run stops), max_wall_seconds (cap),
    time_step (None: the dynamics chooses), replica (independent repeat), tag (what the point
    is for: ``grid`` enters the fits; ``finite_size``, ``time_step`` are checks).
    """

    packing_fraction: float
    coupling: float
    n_particles: int = 500
    target_error: float = 0.03
    max_wall_seconds: float = 600.0
    time_step: float | None = None
    ewald_accuracy: float = 1e-4
    replica: int = 0
    tag: str = "grid"

    def __post_init__(self):
        nu, gam = self.packing_fraction, self.coupling
        for name in ("packing_fraction", "coupling", "target_error", "max_wall_seconds",
                     "ewald_accuracy"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"{name} must be a finite number, got {v!r}")
            object.__setattr__(self, name, float(v))
        if not 0.0 < nu <= MAX_PACKING_FRACTION:
            raise ValueError(f"packing_fraction must be in (0, {MAX_PACKING_FRACTION}], got {nu}")
        validation.coupling(gam)
        if isinstance(self.n_particles, bool) or not isinstance(self.n_particles, int | np.integer):
            raise ValueError(f"n_particles must be an integer, got {self.n_particles!r}")
        object.__setattr__(self, "n_particles", validation.particle_number(self.n_particles))
        if not 0.0 < self.target_error < 1.0:
            raise ValueError(f"target_error must be in (0, 1), got {self.target_error}")
        if self.max_wall_seconds <= 0.0:
            raise ValueError(f"max_wall_seconds must be > 0, got {self.max_wall_seconds}")
        if not 0.0 < self.ewald_accuracy < 1.0:
            raise ValueError(f"ewald_accuracy must be in (0, 1), got {self.ewald_accuracy}")
        if self.time_step is not None:
            ts = self.time_step
            if isinstance(ts, bool) or not isinstance(ts, int | float) or not ts > 0 \
                    or not math.isfinite(ts):
                raise ValueError(f"time_step must be None or a finite number > 0, got {ts!r}")
            object.__setattr__(self, "time_step", float(ts))
        if isinstance(self.replica, bool) or not isinstance(self.replica, int) or self.replica < 0:
            raise ValueError(f"replica must be an integer >= 0, got {self.replica!r}")
        if not isinstance(self.tag, str) or not self.tag.isidentifier():
            raise ValueError(f"tag must be a short identifier string, got {self.tag!r}")

    @property
    def identity(self) -> str:
        """What makes two points the same simulation (the seed depends on this only)."""
        dt = "auto" if self.time_step is None else f"{self.time_step:.6g}"
        return (f"nu{self.packing_fraction:.6g}_G{self.coupling:.6g}_N{self.n_particles}"
                f"_dt{dt}_r{self.replica}")

    @property
    def key(self) -> str:
        """File stem of the result: identity plus the target error and the cap."""
        return f"{self.identity}_err{self.target_error:.3g}_cap{self.max_wall_seconds:.6g}"

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> PointSpec:
        allowed = {f.name for f in fields(cls)}
        bad = set(d) - allowed
        if bad:
            raise ValueError(f"unknown point keys {sorted(bad)}; allowed: {sorted(allowed)}")
        return cls(**d)


def point_seed(spec: PointSpec, sweep_seed: int) -> int:
    """Seed of one point: SeedSequence(sweep_seed, spawn_key=(crc32(identity),)) → 32 bits."""
    if isinstance(sweep_seed, bool) or not isinstance(sweep_seed, int | np.integer) \
            or sweep_seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {sweep_seed!r}")
    ss = np.random.SeedSequence(int(sweep_seed),
                                spawn_key=(zlib.crc32(spec.identity.encode()),))
    return int(ss.generate_state(1, dtype=np.uint32)[0])


def estimated_cost(spec: PointSpec) -> float:
    """Rough wall-time proxy of a point (arbitrary units), used only to order the work.

    Collisions needed ∝ 1/target_error²; collisions per unit time ∝ N ν g; integration cost
    per unit time ∝ N/Δt with Δt ∝ 1/√(1 + Γ) (contact rule) — so cost ∝
    √(1 + Γ)/(ν g_chs ε²), g_chs from the paper's model; capped by max_wall_seconds.
    """
    from chargedgas.theory import g_chs_model

    g = float(g_chs_model(spec.packing_fraction, spec.coupling))
    raw = math.sqrt(1.0 + spec.coupling) / (spec.packing_fraction * max(g, 1e-12)
                                             * spec.target_error ** 2)
    # N enters through the Ewald cost per particle (≈ N^(1/2) for classic Ewald)
    raw *= math.sqrt(spec.n_particles / 500.0)
    return min(raw * 1e-4, spec.max_wall_seconds)


def grid_points(packing_fractions: Iterable[float], couplings: Iterable[float],
                **common) -> list[PointSpec]:
    """The Cartesian product ν × Γ with shared settings (keywords of PointSpec)."""
    return [PointSpec(float(nu), float(g), **common) for nu in packing_fractions
            for g in couplings]


# --------------------------------------------------------------------------------------------
# grid files (TOML)
# --------------------------------------------------------------------------------------------
_POINT_SETTINGS = ("n_particles", "target_error", "max_wall_seconds", "time_step",
                   "ewald_accuracy", "replica", "tag")
_TOP_KEYS = {"name", "seed", "grid", "point", *_POINT_SETTINGS}
_GRID_KEYS = {"packing_fraction", "coupling", *_POINT_SETTINGS}

GRID_FILE_EXAMPLE = """\
name = "my-sweep"          # optional
seed = 0                   # optional sweep seed
n_particles = 500          # defaults for every point (optional)
target_error = 0.03
max_wall_seconds = 600

[[grid]]                   # a product ν × Γ; any of the defaults may be overridden here
packing_fraction = [0.02, 0.05]
coupling = [2, 4, 8]

[[point]]                  # a single point
packing_fraction = 0.05
coupling = 2
n_particles = 2000
tag = "finite_size"
"""


def _as_list(v, where: str, what: str) -> list:
    vals = v if isinstance(v, list) else [v]
    if not vals:
        raise ValueError(f"{where}: {what} is an empty list")
    for x in vals:
        if isinstance(x, bool) or not isinstance(x, int | float):
            raise ValueError(f"{where}: {what} must be numbers, got {x!r}")
    return [float(x) for x in vals]


def parse_grid(doc: dict, source: str = "grid") -> tuple[list[PointSpec], dict]:
    """Points and sweep settings (``name``, ``seed``) from a parsed grid document."""
    if not isinstance(doc, dict):
        raise ValueError(f"{source}: expected a table at the top level")
    bad = set(doc) - _TOP_KEYS
    if bad:
        raise ValueError(f"{source}: unknown keys {sorted(bad)}; allowed: {sorted(_TOP_KEYS)}.\n"
                         f"Example:\n{GRID_FILE_EXAMPLE}")
    defaults = {k: doc[k] for k in _POINT_SETTINGS if k in doc}
    grids, singles = doc.get("grid", []), doc.get("point", [])
    if not isinstance(grids, list) or not isinstance(singles, list):
        raise ValueError(f"{source}: 'grid' and 'point' must be arrays of tables "
                         "([[grid]], [[point]])")
    if not grids and not singles:
        raise ValueError(f"{source}: no [[grid]] or [[point]] tables, so no state points.\n"
                         f"Example:\n{GRID_FILE_EXAMPLE}")
    points: list[PointSpec] = []
    for kind, tables in (("grid", grids), ("point", singles)):
        for i, t in enumerate(tables):
            where = f"{source}: [[{kind}]] #{i + 1}"
            if not isinstance(t, dict):
                raise ValueError(f"{where}: expected a table")
            bad = set(t) - _GRID_KEYS
            if bad:
                raise ValueError(f"{where}: unknown keys {sorted(bad)}; allowed: "
                                 f"{sorted(_GRID_KEYS)}")
            for req in ("packing_fraction", "coupling"):
                if req not in t:
                    raise ValueError(f"{where}: '{req}' is required")
            nus = _as_list(t["packing_fraction"], where, "packing_fraction")
            gams = _as_list(t["coupling"], where, "coupling")
            if kind == "point" and (len(nus) != 1 or len(gams) != 1):
                raise ValueError(f"{where}: a [[point]] takes one packing_fraction and one "
                                 "coupling; use [[grid]] for lists")
            settings = {**defaults, **{k: t[k] for k in _POINT_SETTINGS if k in t}}
            try:
                points += grid_points(nus, gams, **settings)
            except (ValueError, TypeError) as exc:
                raise ValueError(f"{where}: {exc}") from None
    keys = [p.key for p in points]
    dup = sorted({k for k in keys if keys.count(k) > 1})
    if dup:
        raise ValueError(f"{source}: duplicate state points {dup[:5]}; give them different "
                         "'replica' numbers if repeats are meant")
    seed = doc.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"{source}: seed must be an integer >= 0, got {seed!r}")
    name = doc.get("name", Path(source).stem)
    if not isinstance(name, str):
        raise ValueError(f"{source}: name must be a string")
    return points, {"name": name, "seed": seed}


def load_grid_file(path: str | os.PathLike) -> tuple[list[PointSpec], dict]:
    """Read a TOML grid file (format: ``GRID_FILE_EXAMPLE``); ValueError on any mistake."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"grid file {str(p)!r} does not exist (or is not a file)")
    try:
        doc = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{p}: not valid TOML: {exc}") from None
    return parse_grid(doc, str(p))


# --------------------------------------------------------------------------------------------
# running
# --------------------------------------------------------------------------------------------
@dataclass
class SweepResult:
    """What a sweep did: records of every finished point (old and new), the failures."""

    out_dir: Path
    records: list[dict]
    computed: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)
    wall_seconds: float = 0.0

    @property
    def complete(self) -> bool:
        return not self.failed


def _atomic_write_json(path: Path, obj) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w") as fh:
        json.dump(obj, fh, indent=1, sort_keys=True, allow_nan=True)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _read_record(path: Path) -> dict | None:
    try:
        with open(path) as fh:
            rec = json.load(fh)
    except (OSError, json.JSONDecodeError):
        return None
    return rec if isinstance(rec, dict) and "result" in rec and "spec" in rec else None


def _die_with_parent() -> None:
    """Linux: the kernel sends SIGKILL to this worker when its parent dies (kill -9 of the
    sweep included), so no worker is left behind; elsewhere a no-op."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes
    import signal

    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
    except OSError:  # pragma: no cover - unusual libc
        return
    pr_set_pdeathsig = 1
    libc.prctl(pr_set_pdeathsig, signal.SIGKILL, 0, 0, 0)
    if os.getppid() == 1:  # the parent died before prctl took effect
        os._exit(1)


def _init_worker(threads: int) -> None:
    _die_with_parent()
    # several processes on few cores: keep numba's thread pool per worker small
    os.environ["NUMBA_NUM_THREADS"] = str(threads)
    if "numba" in sys.modules:
        import numba

        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))


def _run_point(point_function: Callable | None, spec: dict, seed: int,
               threads: int = 1) -> dict:
    """Worker side: run one point and return its record (written by the caller).

    ``threads``: numba threads for this point, set here explicitly (the Ewald sum's default,
    ``ChargedOptions.ewald_threads = None``, takes numba's current count): cores/jobs for
    the local pool, 1 on an external or Dask executor, whose workers share the machine with
    others this process cannot see."""
    import numba

    numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
    if point_function is None:
        from chargedgas.statepoint import run_state_point as point_function
    s = PointSpec.from_dict(spec)
    t0 = time.perf_counter()
    res = point_function(s.packing_fraction, s.coupling, n_particles=s.n_particles, seed=seed,
                         target_error=s.target_error, max_wall_seconds=s.max_wall_seconds,
                         time_step=s.time_step, ewald_accuracy=s.ewald_accuracy, progress=False)
    wall = time.perf_counter() - t0
    result = res.to_dict() if hasattr(res, "to_dict") else dict(res)
    return {"key": s.key, "spec": spec, "seed": seed, "result": result, "wall_seconds": wall,
            "version": __version__}


def _make_executor(jobs: int | None, scheduler: str | None):
    if scheduler is not None:
        try:
            from distributed import Client
        except ImportError:
            raise ValueError("a Dask scheduler was given but dask.distributed is not installed; "
                             "pip install 'chargedgas[dask]'") from None
        client = Client(scheduler)
        return client.get_executor(), client.close, 1
    n = (os.cpu_count() or 1) if jobs is None else jobs
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
    threads = max(1, (os.cpu_count() or 1) // n)
    ex = cf.ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("spawn"),
                                initializer=_init_worker, initargs=(threads,))
    return ex, None, threads


def run_sweep(points: Sequence[PointSpec], out_dir: str | os.PathLike, seed: int = 0,
              point_function: Callable | None = None, jobs: int | None = None,
              scheduler: str | None = None, executor: cf.Executor | None = None,
              progress: bool = True, metadata: dict | None = None) -> SweepResult:
    """Run every point of ``points`` that has no result in ``out_dir`` yet.

    ``point_function`` has the signature of ``chargedgas.statepoint.run_state_point`` (the
    default, imported in the worker) and must be picklable for process/Dask executors.
    Executor: ``executor`` if given (not shut down here), else a Dask cluster at ``scheduler``,
    else ``jobs`` local processes (default: all cores).  A failing point (exception, killed
    worker) is reported in ``SweepResult.failed`` and the others go on; run again to retry.
    Returns the records of every finished point of ``points``.
    """
    points = list(points)
    if not points:
        raise ValueError("no state points to run")
    for p in points:
        if not isinstance(p, PointSpec):
            raise ValueError(f"points must be PointSpec objects, got {type(p).__name__}")
    keys = [p.key for p in points]
    if len(set(keys)) != len(keys):
        raise ValueError("duplicate state points in the sweep (use 'replica' for repeats)")
    seeds = {p.key: point_seed(p, seed) for p in points}
    out = Path(out_dir)
    pdir = out / "points"
    pdir.mkdir(parents=True, exist_ok=True)
    for stale in pdir.glob(".*.tmp"):  # left by a run killed while writing
        stale.unlink(missing_ok=True)
    _atomic_write_json(out / "sweep.json", {
        "seed": seed, "n_points": len(points), "points": [p.to_dict() for p in points],
        "version": __version__, **(metadata or {})})

    t0 = time.perf_counter()
    result = SweepResult(out, [])
    records: dict[str, dict] = {}
    todo = []
    for p in points:
        rec = _read_record(pdir / f"{p.key}.json")
        if rec is not None and rec.get("seed") == seeds[p.key]:
            records[p.key] = rec
            result.skipped.append(p.key)
        else:
            todo.append(p)
    # cheap points first: an interrupted sweep then holds as many finished points as possible
    # (spread over every ν), and the expensive tail is bounded by the wall-time cap
    todo.sort(key=estimated_cost)

    if todo:
        from tqdm.auto import tqdm

        shutdown = None
        # numba threads per point (``_run_point``): the cores a local worker has to itself,
        # 1 on a caller's or Dask executor
        threads = 1
        if executor is None:
            executor, shutdown, threads = _make_executor(jobs, scheduler)
            own = True
        else:
            own = False
        bar = tqdm(total=len(points), initial=len(records), unit="point", file=sys.stderr,
                   disable=not progress, desc="state points", dynamic_ncols=True)
        try:
            futs = {executor.submit(_run_point, point_function, p.to_dict(), seeds[p.key],
                                    threads): p
                    for p in todo}
            for fut in cf.as_completed(futs):
                p = futs[fut]
                try:
                    rec = fut.result()
                except Exception as exc:  # noqa: BLE001 — any failure of a point is reported
                    result.failed[p.key] = f"{type(exc).__name__}: {exc}"
                else:
                    _atomic_write_json(pdir / f"{p.key}.json", rec)
                    records[p.key] = rec
                    result.computed.append(p.key)
                bar.update(1)
                bar.set_postfix(failed=len(result.failed), refresh=False)
        finally:
            bar.close()
            if own:
                try:
                    executor.shutdown(wait=True, cancel_futures=True)
                except TypeError:  # dask's ClientExecutor has no cancel_futures
                    executor.shutdown(wait=True)
                if shutdown is not None:
                    shutdown()
    result.records = [records[k] for k in keys if k in records]
    result.wall_seconds = time.perf_counter() - t0
    return result


def flatten_record(rec: dict) -> dict:
    """One flat dict per point: the state-point result plus ``key``, ``tag``, ``replica``,
    ``target_error``, ``max_wall_seconds``, ``time_step_requested``, ``point_wall_seconds``."""
    spec = rec["spec"]
    flat = dict(rec["result"])
    flat.update(key=rec["key"], tag=spec.get("tag", "grid"), replica=spec.get("replica", 0),
                target_error=spec.get("target_error"),
                max_wall_seconds=spec.get("max_wall_seconds"),
                time_step_requested=spec.get("time_step"),
                point_wall_seconds=rec.get("wall_seconds"))
    flat.setdefault("packing_fraction", spec["packing_fraction"])
    flat.setdefault("coupling_target", spec["coupling"])
    flat.setdefault("n_particles", spec["n_particles"])
    flat.setdefault("seed", rec.get("seed"))
    return flat


def load_results(out_dir: str | os.PathLike, flat: bool = True) -> list[dict]:
    """Every finished point under ``<out_dir>/points`` (sorted by key)."""
    pdir = Path(out_dir) / "points"
    if not pdir.is_dir():
        raise ValueError(f"{str(out_dir)!r} holds no sweep results (no 'points' directory)")
    recs = [r for r in (_read_record(f) for f in sorted(pdir.glob("*.json"))) if r is not None]
    return [flatten_record(r) for r in recs] if flat else recs
