"""Options of the charged integrator: one dataclass, passed to the constructor.

Nothing outside :mod:`chargedgas.dynamics.integrator` changes how it integrates except through
these fields.  Lengths in diameters d, times in d √(m/E).  The switches that turn a correction
off exist to measure what the correction does (docs/dynamics.md); the defaults are the
integrator as validated.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields


@dataclass(frozen=True)
class ChargedOptions:
    """How :class:`~chargedgas.dynamics.ChargedDynamics` integrates.

    time_step : inner step h; ``None`` = the rule of
        :func:`chargedgas.dynamics.timestep.default_time_step`, re-evaluated from the current
        temperature at the start of every ``advance``.
    ewald_accuracy : relative RMS force accuracy requested from :class:`chargedgas.ewald.Ewald`.
    long_accuracy : MTS only: accuracy of the outer (long-range) Ewald call; ``None`` =
        max(ε, min(mts_long_accuracy_factor·ε, mts_long_accuracy_max)), ε = ewald_accuracy.
        The outer impulse H (F_l(0) + F_l(H))/2 itself differs from ∫F_l dt over the outer
        step by 1.4–5.5 % RMS (ν = 0.02–0.05, Γ = 2–8, N = 10³), 20–85× more than Ewald's
        error at 1e-3, so the looser outer call costs no accuracy (docs/performance.md).
    mts : multiple time stepping (r-RESPA); ``None`` = on when the outer/inner ratio is ≥ 3.
    outer_ratio : force the MTS outer/inner ratio k (``None``: the rule of ``mts_ratio``).
    ewald_threads : numba threads (and FFT workers) of the Ewald sum, and from 2 on the
        neighbour-list search on two threads; ``None`` (default) =
        numba's thread count at each call for N ≥ ``ewald.summation.PARALLEL_MIN_N``
        (1000), one thread below: every core of a lone process (numba's default
        NUMBA_NUM_THREADS), cores/jobs in the workers of ``study.sweep.run_sweep``'s local
        pool and 1 on other executors (``sweep._run_point`` sets it per point), so that
        state points run in parallel processes never oversubscribe the cores
        (oversubscribed threads are several times slower on a loaded machine).  Give 1 when
        several processes are started by hand on the same cores.  The forces do not depend
        on the thread count (bitwise; tests/test_ewald.py), so neither do trajectories.
    mts_r_on, mts_r_off : switching region of the MTS short-range pair part (d).
    kink_range : single stepping: the kink and curvature corrections run pair by pair over
        r < kink_range·d (+ skin), the rest isotropically (0: over the collision list only).
    skin_steps, skin_steps_mts : neighbour-list skin in units of the fastest particle's flight
        per inner step (rebuild cost against list length).
    short_block : pairs per block of the batched MTS short force.
    third_body_kinks : correct the third-body kinks of a collision.
    smooth_curvature : the contact velocity includes the smooth rest's curvature S̈ = −Φ·a.
    outer_contact_phase : MTS: collisions act on velocities holding only the due share of the
        outer half-kick.
    outer_contact_rate : MTS: ... including the long part's change over the outer step,
        Ḟ_l τ²/2 (backward difference).
    long_kinks : MTS: correct the long part's kinks at collisions on the outer step.
    """

    time_step: float | None = None
    ewald_accuracy: float = 1e-4
    long_accuracy: float | None = None
    mts: bool | None = None
    outer_ratio: int | None = None
    ewald_threads: int | None = None
    mts_r_on: float = 2.0
    mts_r_off: float = 4.0
    kink_range: float = 2.5
    skin_steps: float = 10.0
    skin_steps_mts: float = 12.0
    short_block: int = 2048
    mts_long_accuracy_factor: float = 10.0
    mts_long_accuracy_max: float = 1e-3
    third_body_kinks: bool = True
    smooth_curvature: bool = True
    outer_contact_phase: bool = True
    outer_contact_rate: bool = True
    long_kinks: bool = True

    def __post_init__(self) -> None:
        def positive(name, allow_none=False):
            v = getattr(self, name)
            if v is None and allow_none:
                return
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) \
                    or v <= 0:
                raise ValueError(f"{name} must be a finite number > 0"
                                 f"{' or None' if allow_none else ''}, got {v!r}")

        positive("time_step", allow_none=True)
        for name in ("ewald_accuracy", "long_accuracy"):
            v = getattr(self, name)
            if v is None and name == "long_accuracy":
                continue
            if isinstance(v, bool) or not isinstance(v, int | float) \
                    or not (math.isfinite(v) and 0.0 < v < 0.1):
                raise ValueError(f"{name} must be a number in (0, 0.1)"
                                 f"{' or None' if name == 'long_accuracy' else ''}, got {v!r}")
        if self.mts is not None and not isinstance(self.mts, bool):
            raise ValueError(f"mts must be True, False or None, got {self.mts!r}")
        for name in ("outer_ratio", "ewald_threads", "short_block"):
            v = getattr(self, name)
            if v is None and name != "short_block":
                continue
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an integer ≥ 1"
                                 f"{'' if name == 'short_block' else ' or None'}, got {v!r}")
        for name in ("mts_r_on", "mts_r_off", "skin_steps", "skin_steps_mts",
                     "mts_long_accuracy_factor", "mts_long_accuracy_max"):
            positive(name)
        if not self.mts_r_on < self.mts_r_off:
            raise ValueError(f"mts_r_on ({self.mts_r_on}) must be < mts_r_off ({self.mts_r_off})")
        if isinstance(self.kink_range, bool) or not (math.isfinite(self.kink_range)
                                                     and self.kink_range >= 0):
            raise ValueError(f"kink_range must be a finite number ≥ 0, got {self.kink_range!r}")
        for name in ("third_body_kinks", "smooth_curvature", "outer_contact_phase",
                     "outer_contact_rate", "long_kinks"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be True or False, got {getattr(self, name)!r}")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> ChargedOptions:
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"unknown ChargedOptions fields {unknown}; allowed: {sorted(names)}")
        return cls(**d)
