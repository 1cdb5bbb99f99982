"""The Python driver of the 3D event-driven hard-sphere engine.

:class:`HardSphereEngine` owns the engine arrays (see ``loop.py``) and advances them in
chunks with the compiled loop; between chunks Python can log, show progress, checkpoint,
thermostat or kick.  Units: d = 1, m = 1, T = per-component velocity variance (k_B = 1).
"""

from __future__ import annotations

import math
import mmap
import time as _walltime

import numpy as np

from chargedgas._version import __version__
from chargedgas.dynamics.base import Chunk
from chargedgas.engine.calendar import tree_build
from chargedgas.engine.cells import build_cells, cells_per_side
from chargedgas.engine.flight import RADIUS, RECORD_WIDTH, T_LOCAL, VX, VZ
from chargedgas.engine.loop import (
    E_COUNT,
    E_LAST,
    EVENT_WIDTH,
    NO_EVENTS,
    REACHED_COLLISIONS,
    REACHED_TIME,
    init_events,
    positions_at,
    run_events,
)
from chargedgas.state import State

#: default minimum cell side in units of the largest diameter (tuned in benchmarks/edmd_events.py)
DEFAULT_CELL_FACTOR = 1.0

_PARTICLE_ARRAYS = ("p", "ev", "diam", "mass", "charges", "perm")
_EVENT_ARRAYS = ("head", "nxt", "prv", "tree", "keys")


def _aligned(a: np.ndarray) -> np.ndarray:
    """A C-contiguous copy of ``a`` whose data start on a 64-byte boundary, so that each
    64-byte particle or event record lies in one cache line."""
    buf = np.empty(a.nbytes + 64, dtype=np.uint8)
    off = (-buf.ctypes.data) % 64
    out = buf[off:off + a.nbytes].view(a.dtype).reshape(a.shape)
    out[...] = a
    return out


#: arrays the event loop reads at random (one or more per event), placed in one memory map
_HOT_ARRAYS = ("p", "ev", "tree", "keys", "head", "nxt", "prv")
_HUGE_PAGE = 2 << 20
#: below this total size the hot arrays stay ordinary (64-byte aligned) numpy arrays
_ARENA_MIN_BYTES = 2 << 20
#: from this total size of the hot arrays on (about the 2 MB L2 cache and more), the event loop
#: requests the next event's records one event ahead (``run_events(lookahead=True)``);
#: measured in docs/performance.md ("One event ahead"): 0.78–0.95× at 1.9 MB, 1.01–1.12× at
#: 3.7 MB, 1.15–1.29× at 18 MB
LOOKAHEAD_MIN_BYTES = 3 << 20


def _arena(arrays: list) -> list:
    """Copies of ``arrays`` (each C-contiguous, 64-byte aligned) in one anonymous memory map
    that the kernel is asked to back with 2 MB pages (``madvise(MADV_HUGEPAGE)``; without
    that support the pages stay 4 kB and nothing else changes).

    Why: the event loop touches a few random records of these arrays per event, and with
    4 kB pages nearly every such touch also misses the TLB.  The arrays keep the map alive
    (numpy holds a reference to the buffer).  Returns the arrays unchanged (aligned copies)
    if their total is below ``_ARENA_MIN_BYTES``.
    """
    total = sum(a.nbytes + 64 for a in arrays)
    if total < _ARENA_MIN_BYTES or not hasattr(mmap, "MAP_ANONYMOUS"):  # (or not POSIX)
        return [_aligned(a) for a in arrays]
    size = -(-total // _HUGE_PAGE) * _HUGE_PAGE + _HUGE_PAGE  # whole pages + alignment slack
    m = mmap.mmap(-1, size, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS)
    if hasattr(m, "madvise") and hasattr(mmap, "MADV_HUGEPAGE"):
        try:
            m.madvise(mmap.MADV_HUGEPAGE)
        except OSError:  # kernel without transparent huge pages
            pass
    buf = np.frombuffer(m, dtype=np.uint8)
    off = (-buf.ctypes.data) % _HUGE_PAGE
    out = []
    for a in arrays:
        a = np.ascontiguousarray(a)
        off += (-(buf.ctypes.data + off)) % 64
        view = buf[off:off + a.nbytes].view(a.dtype).reshape(a.shape)
        view[...] = a
        out.append(view)
        off += a.nbytes
    return out


def _check_restitution(e) -> float:
    e = float(e)
    if not (math.isfinite(e) and 0.0 <= e <= 1.0):
        raise ValueError(f"restitution must be a number in [0, 1], got {e}")
    return e


def _check_contact_duration(tc) -> float:
    tc = float(tc)
    if not (math.isfinite(tc) and tc >= 0.0):
        raise ValueError(f"contact_duration must be a finite number ≥ 0, got {tc}")
    return tc


class HardSphereEngine:
    """Exact event-driven dynamics of hard spheres in a periodic cube.

    Parameters
    ----------
    state:
        Initial :class:`~chargedgas.state.State` (no overlaps, L ≥ 3 cells).  The engine keeps
        a reference and writes into it in :meth:`synchronize`.
    restitution:
        Normal coefficient of restitution e ∈ [0, 1] (1 = elastic).
    contact_duration:
        TC-model contact duration t_c ≥ 0: a collision within t_c of either partner's previous
        collision is elastic (0 switches the TC model off).
    cell_factor:
        Minimum cell side in units of the largest diameter (≥ 1).
    """

    def __init__(
        self,
        state: State,
        restitution: float = 1.0,
        contact_duration: float = 0.0,
        cell_factor: float = DEFAULT_CELL_FACTOR,
    ) -> None:
        self.restitution = _check_restitution(restitution)
        self.contact_duration = _check_contact_duration(contact_duration)
        cell_factor = float(cell_factor)
        if not (math.isfinite(cell_factor) and cell_factor >= 1.0):
            raise ValueError(f"cell_factor must be a finite number ≥ 1, got {cell_factor}")
        self.cell_factor = cell_factor
        state.check()
        self.state = state
        self.box = float(state.box_length)
        self.nc = cells_per_side(self.box, cell_factor * float(state.diameters.max()))
        n = state.n_particles
        self.diam = state.diameters.astype(np.float64).copy()
        self.mass = state.masses.astype(np.float64).copy()
        self.charges = state.charges.astype(np.float64).copy()
        self._clock = np.array([float(state.time)])
        self.p = np.empty((n, RECORD_WIDTH))
        self.p[:, 0:3] = state.positions
        self.p[:, T_LOCAL] = float(state.time)
        self.p[:, VX:VZ + 1] = state.velocities
        self.p[:, RADIUS] = 0.5 * self.diam
        self.ev = np.zeros((n, EVENT_WIDTH))
        self.ev[:, E_LAST] = -np.inf
        self.evi[:, E_COUNT] = 0
        self.perm = np.arange(n, dtype=np.int64)
        self.total_collisions = 0
        self._rebuild_all()

    # --- bookkeeping -------------------------------------------------------------------------
    def _rebuild_all(self) -> None:
        """Synchronise every particle to the clock, renumber the particles in cell order and
        predict all events afresh.

        The renumbering (internal index k is the state's particle ``perm[k]``) keeps particles
        that are neighbours in space close in memory, so a neighbour search touches few cache
        lines; it is undone in every output (positions, velocities, last_collision).
        """
        self._drift_all()
        pos = self.pos
        pos %= self.box
        pos[pos >= self.box] -= self.box
        cellc, _, _, _ = build_cells(self.p, self.box, self.nc)
        cid = (cellc[:, 0].astype(np.int64) * self.nc + cellc[:, 1]) * self.nc + cellc[:, 2]
        order = np.argsort(cid, kind="stable")
        for name in _PARTICLE_ARRAYS:
            setattr(self, name, _aligned(getattr(self, name)[order]))
        cellc, self.head, self.nxt, self.prv = build_cells(self.p, self.box, self.nc)
        tree, keys = init_events(
            self.p, self.ev, self.evi, cellc, self.head, self.nxt, self.nc, self.box,
            self._clock[0],
        )
        self.tree, self.keys = tree, keys
        self._place_hot_arrays()

    def _place_hot_arrays(self) -> None:
        """Move the arrays the event loop reads at random into one huge-page memory map
        (:func:`_arena`; same values, only the memory changes)."""
        for name, a in zip(_HOT_ARRAYS, _arena([getattr(self, n) for n in _HOT_ARRAYS]),
                           strict=True):
            setattr(self, name, a)
        #: whether the event loop prefetches one event ahead (see ``loop.run_events``)
        self.lookahead = (sum(getattr(self, n).nbytes for n in _HOT_ARRAYS)
                          >= LOOKAHEAD_MIN_BYTES)

    def _drift_all(self) -> None:
        """Bring every particle to the clock (r_i += v_i (t − t_i), t_i = t)."""
        now = self._clock[0]
        self.p[:, 0:3] += self.vel * (now - self.tloc)[:, None]
        self.p[:, T_LOCAL] = now

    @property
    def pos(self) -> np.ndarray:
        """View of the positions at the particles' local times (lazy; see :meth:`positions`)."""
        return self.p[:, 0:3]

    @property
    def evi(self) -> np.ndarray:
        """int64 view of the event records (same memory as ``ev``)."""
        return self.ev.view(np.int64)

    @property
    def counter(self) -> np.ndarray:
        """View of the per-particle collision counters (internal order)."""
        return self.evi[:, E_COUNT]

    @property
    def last_coll(self) -> np.ndarray:
        """View of the per-particle last-collision times (internal order)."""
        return self.ev[:, E_LAST]

    @property
    def vel(self) -> np.ndarray:
        """View of the velocities."""
        return self.p[:, VX:VZ + 1]

    @property
    def tloc(self) -> np.ndarray:
        """View of the particles' local times."""
        return self.p[:, T_LOCAL]

    @property
    def time(self) -> float:
        """The engine clock (time of the last processed event, or the last target time)."""
        return float(self._clock[0])

    @property
    def n_particles(self) -> int:
        return self.p.shape[0]

    charged = False
    coulomb_energy = 0.0
    thermostat = None

    def parameters(self) -> dict:
        """The engine's parameters and the package version (for results and logs)."""
        return {
            "n_particles": self.n_particles,
            "box_length": self.box,
            "restitution": self.restitution,
            "contact_duration": self.contact_duration,
            "cell_factor": self.cell_factor,
            "cells_per_side": self.nc,
            "version": __version__,
        }

    def __repr__(self) -> str:
        return (
            f"HardSphereEngine(N={self.n_particles}, L={self.box:g}, "
            f"restitution={self.restitution:g}, contact_duration={self.contact_duration:g}, "
            f"cell_factor={self.cell_factor:g}; time={self.time:g}, "
            f"collisions={self.total_collisions})"
        )

    # --- running -----------------------------------------------------------------------------
    def advance(self, until: float | None = None, max_collisions: int | None = None,
                wall_deadline: float | None = None) -> Chunk:
        """Process events up to the absolute time ``until`` (inclusive) or until
        ``max_collisions`` binary collisions happened, whichever comes first.

        With ``until`` the clock ends exactly at ``until``; with only a collision budget it ends
        at the last collision.  ``wall_deadline`` (a ``time.perf_counter()`` value): stop
        early, at an event, once it has passed (checked every ~200 N events;
        ``diagnostics["wall_stopped"]``).  Returns the chunk's
        :class:`~chargedgas.dynamics.base.Chunk` (temperature and kinetic-energy samples at
        its start and end).
        """
        if until is None and max_collisions is None:
            raise ValueError("advance needs a target time `until` and/or `max_collisions`")
        t0 = self.time
        if until is not None:
            until = float(until)
            if not math.isfinite(until) or until < 0.0:
                raise ValueError(f"until must be a finite time ≥ 0, got {until}")
            if until < t0:
                raise ValueError(f"until = {until} is earlier than the engine time {t0}")
        t_end = np.inf if until is None else until
        if max_collisions is None:
            budget = np.iinfo(np.int64).max
        else:
            if isinstance(max_collisions, bool) or int(max_collisions) != max_collisions:
                raise ValueError(f"max_collisions must be an integer, got {max_collisions!r}")
            budget = int(max_collisions)
            if budget < 1:
                raise ValueError(f"max_collisions must be ≥ 1, got {budget}")
        self._rij = np.empty(3)
        temp0, kin0 = self.temperature, self.kinetic_energy
        acc = np.zeros(3)
        cnt = np.zeros(5, dtype=np.int64)
        last_pair = np.full(2, -1, dtype=np.int64)
        # events per kernel call: returns to Python now and then so a run without collisions
        # (e.g. particles on parallel lines) ends in an error instead of a hang
        max_events = 200 * self.n_particles + 10**6
        wall = _walltime.perf_counter()
        deadline = math.inf if wall_deadline is None else float(wall_deadline)
        wall_stopped = False
        while True:
            done = int(cnt[0])
            clock_before = self._clock[0]
            status = run_events(
                self.p, self.mass, self.ev, self.evi, self.head, self.nxt, self.prv, self.nc,
                self.box, self.tree, self.keys, self.restitution, self.contact_duration,
                self._clock, t_end, budget - done, max_events, acc, cnt, last_pair, self._rij,
                self.lookahead,
            )
            if status in (REACHED_TIME, REACHED_COLLISIONS):
                break
            if status == NO_EVENTS:
                self.total_collisions += int(cnt[0])
                raise RuntimeError(
                    f"no further events at t = {self.time}: the particles are at rest, "
                    "so a collision budget cannot be reached; pass `until`"
                )
            if self._clock[0] == clock_before:
                self.total_collisions += int(cnt[0])
                raise RuntimeError(
                    f"{max_events} events without the clock moving from t = {self.time}: "
                    "inelastic collapse (infinitely many collisions in finite time); use the "
                    "TC model (contact_duration > 0) or a larger restitution"
                )
            if until is None and int(cnt[0]) == done:
                self.total_collisions += int(cnt[0])
                raise RuntimeError(
                    f"{max_events} events without a collision at t = {self.time}; "
                    "the configuration does not collide, pass `until`"
                )
            if _walltime.perf_counter() > deadline:
                wall_stopped = True
                break
        wall = _walltime.perf_counter() - wall
        self.total_collisions += int(cnt[0])
        if last_pair[0] >= 0:
            # in the state's numbering
            self.last_collision = (int(self.perm[last_pair[0]]), int(self.perm[last_pair[1]]))
        temp1, kin1 = self.temperature, self.kinetic_energy
        return Chunk(
            start_time=t0,
            end_time=self.time,
            collisions=int(cnt[0]),
            tc_elastic_collisions=int(cnt[1]),
            dissipated_energy=float(acc[0]),
            virial=float(acc[1]),
            normal_velocity_sq=float(acc[2]),
            times=np.array([t0, self.time]),
            temperature=np.array([temp0, temp1]),
            kinetic=np.array([kin0, kin1]),
            coulomb=np.zeros(2),
            wall_seconds=wall,
            diagnostics=dict(cell_crossings=int(cnt[2]), stale_events=int(cnt[3]),
                             events=int(cnt[4]), wall_stopped=wall_stopped),
        )

    last_collision: tuple[int, int] | None = None

    # --- state in and out --------------------------------------------------------------------
    def positions(self) -> np.ndarray:
        """Positions of all particles at the engine time, wrapped into [0, L), in the state's
        particle order (a new array)."""
        out = np.empty((self.n_particles, 3))
        out[self.perm] = positions_at(self.p, self.time, self.box)
        return out

    def velocities(self) -> np.ndarray:
        """Velocities in the state's particle order (a new array)."""
        out = np.empty((self.n_particles, 3))
        out[self.perm] = self.vel
        return out

    def synchronize(self) -> State:
        """Write positions (at the engine time, wrapped into [0, L)), velocities and time into
        the state object and return it.  The engine's own arrays are not changed, so calling
        this never alters the trajectory."""
        self.state.positions = self.positions()
        self.state.velocities = self.velocities()
        self.state.time = self.time
        return self.state

    @property
    def kinetic_energy(self) -> float:
        """Σ m |v|²/2."""
        return float(0.5 * np.sum(self.mass[:, None] * self.vel**2))

    @property
    def temperature(self) -> float:
        """T = Σ m |v − V|² / (3N − 3), V the centre-of-mass velocity (as State.temperature)."""
        vcm = (self.mass[:, None] * self.vel).sum(axis=0) / self.mass.sum()
        return float(np.sum(self.mass[:, None] * (self.vel - vcm) ** 2)
                     / (3 * self.n_particles - 3))

    def set_velocities(self, velocities: np.ndarray) -> None:
        """Replace all velocities (in the state's particle order) at the current time and
        reschedule every event."""
        v = np.ascontiguousarray(np.asarray(velocities, dtype=np.float64))
        if v.shape != self.vel.shape:
            raise ValueError(f"velocities must have shape {self.vel.shape}, got {v.shape}")
        if not np.all(np.isfinite(v)):
            raise ValueError("velocities must be finite (no NaN or inf)")
        self._drift_all()
        self.p[:, VX:VZ + 1] = v[self.perm]
        self._rebuild_all()

    def rescale_velocities(self, factor: float) -> None:
        """Scale the peculiar velocities, v → v_cm + factor·(v − v_cm), and reschedule every
        event.  The centre-of-mass velocity v_cm = Σ m v / Σ m (the total momentum) is kept,
        so the temperature (which is measured about v_cm) scales by factor²."""
        factor = float(factor)
        if not (math.isfinite(factor) and factor > 0.0):
            raise ValueError(f"factor must be a finite number > 0, got {factor}")
        # Σ m v is independent of the internal (cell) ordering, so internal arrays suffice
        vcm = (self.mass[:, None] * self.vel).sum(axis=0) / self.mass.sum()
        self.set_velocities(vcm + (self.velocities() - vcm) * factor)

    def set_restitution(self, restitution: float) -> None:
        """Change e_n from the next collision on (pending events keep their times: a
        collision's time does not depend on e_n)."""
        self.restitution = _check_restitution(restitution)

    def set_thermostat(self, thermostat) -> None:
        """The event-driven engine has no thermostat (it would break the exact flight)."""
        if thermostat is not None:
            raise ValueError("the event-driven hard-sphere engine runs without a thermostat")

    def reset_clock(self, time: float = 0.0) -> None:
        """Set the clock to ``time`` and forget the previous collision times (TC model)."""
        self._drift_all()
        self._clock[0] = float(time)
        self.p[:, T_LOCAL] = self._clock[0]
        self.last_coll[:] = -np.inf
        self._rebuild_all()

    # --- checkpoints -------------------------------------------------------------------------
    def get_checkpoint(self) -> dict:
        """All engine arrays and parameters (copies); :meth:`from_checkpoint` resumes with a
        bitwise identical continuation."""
        ck = {name: getattr(self, name).copy() for name in _PARTICLE_ARRAYS + _EVENT_ARRAYS}
        ck.update(
            clock=float(self._clock[0]),
            box=self.box,
            nc=self.nc,
            restitution=self.restitution,
            contact_duration=self.contact_duration,
            cell_factor=self.cell_factor,
            total_collisions=self.total_collisions,
            version=__version__,
        )
        return ck

    @classmethod
    def from_checkpoint(cls, checkpoint: dict) -> HardSphereEngine:
        """Rebuild an engine from :meth:`get_checkpoint` output (exact continuation)."""
        scalars = ("clock", "box", "nc", "restitution", "contact_duration", "cell_factor",
                   "total_collisions")
        missing = [k for k in _PARTICLE_ARRAYS + _EVENT_ARRAYS + scalars if k not in checkpoint]
        if missing:
            raise ValueError(f"checkpoint lacks {missing}")
        self = cls.__new__(cls)
        self.restitution = _check_restitution(checkpoint["restitution"])
        self.contact_duration = _check_contact_duration(checkpoint["contact_duration"])
        self.cell_factor = float(checkpoint["cell_factor"])
        self.box = float(checkpoint["box"])
        self.nc = int(checkpoint["nc"])
        for name in _PARTICLE_ARRAYS + _EVENT_ARRAYS:
            setattr(self, name, _aligned(np.asarray(checkpoint[name])))
        self._place_hot_arrays()
        self._clock = np.array([float(checkpoint["clock"])])
        self.total_collisions = int(checkpoint["total_collisions"])
        inv = np.argsort(self.perm)
        self.state = State(
            self.positions(), self.velocities(), self.box, self.diam[inv].copy(),
            self.mass[inv].copy(), self.charges[inv].copy(), self.time,
        )
        n = self.p.shape[0]
        size = self.tree.shape[0] // 2
        if size < n or not np.array_equal(self.tree, tree_build(self.keys[size:size + n])):
            raise ValueError("checkpoint is inconsistent: event tree does not match event times")
        return self
