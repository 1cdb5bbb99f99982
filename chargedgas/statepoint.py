"""One equilibrium state point (ν, Γ) of charged elastic hard spheres and its contact value.

``run_state_point`` builds a random hard-sphere fluid at temperature T = 1, gives every
particle the charge q = √(Γ d m T) (d = m = 1), then

1. equilibrates with the Bussi thermostat (τ = 10 outer steps, i.e. fast) in short chunks
   until the Coulomb energy has relaxed: the least-squares slope of the chunk means of E_C over
   the last ``EQ_WINDOW`` chunks, times the window length, is smaller than twice its
   standard error (no significant trend left), after at least ``EQ_MIN_TIME`` (in units of
   max(1/ω_p, d/√T));
2. rescales the velocities so that E_kin + E_C equals the mean of the settled window, then
   runs production (e_n = 1) with a weak Bussi thermostat (τ = 0.5, which does not bias the
   contact statistics; without it the residual O(Δt²) energy error per collision makes T drift
   by tens of percent over thousands of collisions per particle) in chunks sized for ~100
   collisions each, until the collision estimator's relative standard error is
   ≤ ``target_error`` (at least ``MIN_PRODUCTION_CHUNKS`` chunks) or a cap is hit;
3. reports the three estimators of g(d⁺) (:mod:`chargedgas.dynamics.estimators`), Γ from the
   mean measured temperature, the energy drift and fluctuation of E_kin + E_Coulomb − (work
   done by the thermostat), i.e. of the integrator itself.

Caps.  The run's length is set in simulated units so that the same seed gives the same result
on any machine: equilibration stops after at most ``EQ_MAX_TIME`` time units t_unit =
max(d/√T, 1/ω_p) (longest seen in the full preset: 47), production after at most
``max_collisions`` collisions (default ``PRODUCTION_COLLISION_FACTOR``/target_error²: the
collision estimator's relative error is ≈ √(κ/N_coll) with a statistical inefficiency κ
between 0.7 and 2.1 over the full preset, so the default is a ≥ 10× margin).  The wall-time
cap ``max_wall_seconds`` stays as a safety net only; a run it ends is machine dependent and is
marked ``capped_by = "wall"`` (``"collisions"`` / ``"equilibration_time"`` for the
deterministic caps, ``None`` when the target was reached).
"""

from __future__ import annotations

import dataclasses
import math
import time as _walltime
from dataclasses import dataclass, field

import numpy as np

from chargedgas import __version__, theory
from chargedgas.dynamics import BussiThermostat, ChargedDynamics, charge_for
from chargedgas.dynamics.estimators import contact_estimates
from chargedgas.state import random_fluid

EQ_WINDOW = 8
EQ_MIN_TIME = 10.0
MIN_PRODUCTION_CHUNKS = 16
#: Bussi relaxation time in production (time units d √(m/T))
PRODUCTION_TAU = 0.5
COLLISIONS_PER_CHUNK = 100.0
#: cap of the equilibration, in units of t_unit = max(d/√T, 1/ω_p)
EQ_MAX_TIME = 200.0
#: default production cap: this many / target_error² collisions
PRODUCTION_COLLISION_FACTOR = 20.0


@dataclass
class StatePointResult:
    """Result of :func:`run_state_point`; ``to_dict()`` is flat and JSON-serialisable."""

    packing_fraction: float
    coupling_target: float
    coupling: float
    temperature: float
    charge: float
    n_particles: int
    seed: int
    g_hs: float
    g_contact_collisions: float
    g_contact_collisions_error: float
    g_contact_virial: float
    g_contact_virial_error: float
    g_contact_structure: float
    g_contact_structure_error: float
    g_chs_model: float
    collisions: int
    simulated_time: float
    time_step: float
    mts: bool
    coulomb_energy: float
    energy_drift: float
    wall_seconds: float
    version: str = __version__
    mts_ratio: int = 1
    ewald_accuracy: float = 1e-4
    target_error: float = 0.03
    equilibration_time: float = 0.0
    equilibrated: bool = True
    energy_fluctuation: float = 0.0
    reached_target: bool = True
    production_chunks: int = 0
    production: str = "thermostat"
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        extra = d.pop("extra")
        for k, v in extra.items():
            d.setdefault(k, v)
        return {k: _plain(v) for k, v in d.items()}

    @classmethod
    def from_dict(cls, d: dict) -> StatePointResult:
        names = {f.name for f in dataclasses.fields(cls)}
        kwargs = {k: v for k, v in d.items() if k in names and k != "extra"}
        extra = {k: v for k, v in d.items() if k not in names}
        missing = [f.name for f in dataclasses.fields(cls)
                   if f.name not in kwargs and f.default is dataclasses.MISSING
                   and f.default_factory is dataclasses.MISSING and f.name != "extra"]
        if missing:
            raise ValueError(f"state-point dict lacks the fields {missing}")
        return cls(**kwargs, extra=extra)


def _plain(v):
    if isinstance(v, (np.floating,)):
        return float(v)
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.bool_,)):
        return bool(v)
    return v


def _check(name, value, lo=None, hi=None, lo_open=False):
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if lo is not None and (x < lo or (lo_open and x == lo)):
        raise ValueError(f"{name} must be {'>' if lo_open else '≥'} {lo}, got {value!r}")
    if hi is not None and x > hi:
        raise ValueError(f"{name} must be ≤ {hi}, got {value!r}")
    return x


def _trend_settled(values: np.ndarray) -> bool:
    """True when the linear trend over the window is below twice its standard error."""
    k = len(values)
    x = np.arange(k, dtype=float)
    x -= x.mean()
    slope = float(np.dot(x, values - values.mean()) / np.dot(x, x))
    resid = values - values.mean() - slope * x
    s2 = float(np.dot(resid, resid)) / max(k - 2, 1)
    se = math.sqrt(s2 / float(np.dot(x, x)))
    return abs(slope) <= 2.0 * se


def equilibration_time_unit(packing_fraction: float, charge: float, temperature: float) -> float:
    """max(d/√T, 1/ω_p): the slower of the thermal crossing time and the plasma period/2π."""
    t_unit = 1.0 / math.sqrt(temperature)
    if charge != 0.0:
        t_unit = max(t_unit, 1.0 / float(theory.plasma_frequency(packing_fraction, charge)))
    return t_unit


def equilibrate(dyn: ChargedDynamics, temperature: float, max_wall_seconds: float,
                seed: int = 0, max_time: float | None = None,
                info: dict | None = None) -> bool:
    """Bussi thermostat at ``temperature`` (τ = 10 outer steps) in chunks of
    max(t_unit, 20 outer steps) until the Coulomb energy has relaxed (see module docstring;
    uncharged: after EQ_MIN_TIME·t_unit), then microcanonical from the window's mean total
    energy.  Returns whether the criterion was met within ``max_time`` (simulated; default
    ``EQ_MAX_TIME``·t_unit) and ``max_wall_seconds``; ``info`` (if given) gets
    ``stopped_by``: None (settled), ``"equilibration_time"`` or ``"wall"``."""
    wall0 = _walltime.perf_counter()
    state = dyn.state
    t_unit = equilibration_time_unit(state.packing_fraction, dyn.charge, temperature)
    outer = dyn.time_step * dyn.mts_ratio
    dyn.thermostat = BussiThermostat(temperature, tau=10.0 * outer, seed=int(seed) + 7919)
    chunk = max(t_unit, 20 * outer)
    t_start = state.time
    t_max = EQ_MAX_TIME * t_unit if max_time is None else float(max_time)
    means: list[float] = []
    kin_means: list[float] = []
    settled = False
    stopped_by = None
    while True:
        c = dyn.advance(state.time + chunk)
        means.append(float(np.mean(c.coulomb)) if c.coulomb.size else 0.0)
        kin_means.append(float(np.mean(c.kinetic)) if c.kinetic.size else 0.0)
        if (state.time - t_start >= EQ_MIN_TIME * t_unit and len(means) >= EQ_WINDOW
                and (not dyn.charged or _trend_settled(np.array(means[-EQ_WINDOW:])))):
            settled = True
            break
        if state.time - t_start >= t_max:
            stopped_by = "equilibration_time"
            break
        if _walltime.perf_counter() - wall0 > max_wall_seconds:
            stopped_by = "wall"
            break
    if info is not None:
        info["stopped_by"] = stopped_by
    dyn.thermostat = None
    # start the microcanonical run at the canonical mean total energy of the settled window
    # (not at the last, randomly fluctuating one): rescale the peculiar velocities
    k_now = dyn.kinetic_energy
    k_want = (np.mean(kin_means[-EQ_WINDOW:]) + np.mean(means[-EQ_WINDOW:])
              - dyn.coulomb_energy)
    if k_want > 0.25 * k_now:
        vcm = state.momentum / state.masses.sum()
        state.velocities[:] = vcm + (state.velocities - vcm) * math.sqrt(k_want / k_now)
    return settled


def run_state_point(
    packing_fraction: float,
    coupling: float,
    n_particles: int = 500,
    seed: int = 0,
    target_error: float = 0.03,
    max_wall_seconds: float = 600.0,
    time_step: float | None = None,
    ewald_accuracy: float = 1e-4,
    mts: bool | None = None,
    progress: bool = False,
    max_collisions: int | None = None,
    production: str = "thermostat",
) -> StatePointResult:
    """Equilibrium contact value of charged elastic hard spheres at (ν, Γ) (module docstring).

    ``coupling`` Γ = q²/(d m T) is the target at T = 1; the reported ``coupling`` uses the mean
    measured temperature.  ``target_error`` is the relative standard error of the collision
    estimator at which production stops; ``max_collisions`` (default
    ``PRODUCTION_COLLISION_FACTOR``/target_error²) caps production reproducibly and
    ``max_wall_seconds`` caps the whole run as a machine-dependent safety net (module
    docstring, "Caps").  ``production``: ``"thermostat"`` (weak Bussi rescaling, τ =
    PRODUCTION_TAU; the study's choice) or ``"nve"`` (microcanonical; ``energy_drift``
    then is the whole change of E_kin + E_C).
    """
    if production not in ("thermostat", "nve"):
        raise ValueError(f"production must be 'thermostat' or 'nve', got {production!r}")
    nu = _check("packing_fraction", packing_fraction, 0.0, 0.49, lo_open=True)
    gamma = _check("coupling", coupling, 0.0)
    if isinstance(n_particles, bool) or int(n_particles) != n_particles or n_particles < 2:
        raise ValueError(f"n_particles must be an integer ≥ 2, got {n_particles!r}")
    if isinstance(seed, bool) or int(seed) != seed:
        raise ValueError(f"seed must be an integer, got {seed!r}")
    target_error = _check("target_error", target_error, 0.0, lo_open=True)
    max_wall = _check("max_wall_seconds", max_wall_seconds, 0.0, lo_open=True)
    if max_collisions is None:
        max_collisions = math.ceil(PRODUCTION_COLLISION_FACTOR / target_error ** 2)
    if isinstance(max_collisions, bool) or int(max_collisions) != max_collisions \
            or max_collisions < 1:
        raise ValueError(f"max_collisions must be an integer ≥ 1 or None, got {max_collisions!r}")
    max_collisions = int(max_collisions)
    wall0 = _walltime.perf_counter()
    n_particles = int(n_particles)
    temperature = 1.0
    q = charge_for(coupling=gamma, temperature=temperature)
    state = random_fluid(n_particles, nu, temperature=temperature, seed=int(seed), charge=q)
    dyn = ChargedDynamics(state, restitution=1.0, time_step=time_step,
                          ewald_accuracy=ewald_accuracy, mts=mts, seed=int(seed))
    t_unit = equilibration_time_unit(nu, q, temperature)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=100, desc=f"ν={nu:g} Γ={gamma:g}", unit="%", leave=False)

    # --- equilibration with a fast thermostat --------------------------------------------
    if bar is not None:
        bar.set_postfix_str("equilibrating")
    eq_info: dict = {}
    settled = equilibrate(dyn, temperature, 0.4 * max_wall, seed=int(seed), info=eq_info)
    t_eq = state.time
    outer = dyn.time_step * dyn.mts_ratio

    # --- production with a weak thermostat (or microcanonical) -----------------------------
    # (Bussi rescaling with τ = PRODUCTION_TAU does not bias the contact statistics — slow test
    # in test_dynamics — and holds T fixed against the integrator's residual drift, larger
    # with MTS: docs/dynamics.md)
    dyn.thermostat = None
    if production == "thermostat":
        dyn.thermostat = BussiThermostat(temperature, tau=PRODUCTION_TAU,
                                         seed=int(seed) + 104729)
    g_guess = float(theory.g_chs_model(nu, gamma))
    omega = float(theory.enskog_collision_frequency(nu, temperature, g=max(g_guess, 1e-3)))
    prod_chunk = 2.0 * COLLISIONS_PER_CHUNK / (n_particles * omega)
    prod_chunk = min(max(prod_chunk, 5 * outer), 50.0 * t_unit)
    chunks = []
    e_start = dyn.total_energy
    est = None
    reached = False
    capped_by = None
    n_coll = 0
    while True:
        chunks.append(dyn.advance(state.time + prod_chunk))
        n_coll += int(chunks[-1].collisions)
        if len(chunks) >= MIN_PRODUCTION_CHUNKS:
            est = contact_estimates(chunks, n_particles, state.volume, q)
            g, err = est["g_contact_collisions"], est["g_contact_collisions_error"]
            rel = err / g if g > 0 else math.inf
            if bar is not None:
                bar.n = min(99, int(100 * min(1.0, (target_error / rel) ** 2)))
                bar.refresh()
            if rel <= target_error:
                reached = True
                break
        if n_coll >= max_collisions:
            capped_by = "collisions"
            break
        if _walltime.perf_counter() - wall0 > max_wall:
            capped_by = "wall"
            break
    if bar is not None:
        bar.close()
    if est is None or len(chunks) < MIN_PRODUCTION_CHUNKS:
        est = contact_estimates(chunks, n_particles, state.volume, q)
    dyn.thermostat = None
    # the integrator's own energy error, at chunk ends: E_kin + E_C minus the work the
    # thermostat did up to then
    work = np.cumsum([c.thermostat_work for c in chunks])
    totals = np.array([c.total[-1] for c in chunks]) - work
    kin_scale = n_particles * est["temperature"]
    result = StatePointResult(
        packing_fraction=nu,
        coupling_target=gamma,
        coupling=est["coupling"],
        temperature=est["temperature"],
        charge=q,
        n_particles=n_particles,
        seed=int(seed),
        g_hs=float(theory.g_hs(nu)),
        g_contact_collisions=est["g_contact_collisions"],
        g_contact_collisions_error=est["g_contact_collisions_error"],
        g_contact_virial=est["g_contact_virial"],
        g_contact_virial_error=est["g_contact_virial_error"],
        g_contact_structure=est["g_contact_structure"],
        g_contact_structure_error=est["g_contact_structure_error"],
        g_chs_model=float(theory.g_chs_model(nu, est["coupling"])),
        collisions=est["collisions"],
        simulated_time=est["simulated_time"],
        time_step=dyn.time_step,
        mts=dyn.mts,
        coulomb_energy=float(np.mean(np.concatenate([c.coulomb for c in chunks]))),
        # (E(end) − E(start)) per particle in units of T
        energy_drift=float((totals[-1] - e_start) / kin_scale),
        wall_seconds=_walltime.perf_counter() - wall0,
        mts_ratio=dyn.mts_ratio,
        ewald_accuracy=float(ewald_accuracy),
        target_error=target_error,
        equilibration_time=t_eq,
        equilibrated=settled,
        energy_fluctuation=float(np.std(totals) / kin_scale),
        reached_target=reached,
        production_chunks=len(chunks),
        production=production,
    )
    if capped_by is None:
        capped_by = eq_info["stopped_by"]
    result.extra.update(capped_by=capped_by, max_collisions=max_collisions)
    return result
