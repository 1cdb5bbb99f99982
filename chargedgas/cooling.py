"""Free cooling of inelastic charged hard spheres: one run sweeps Γ upward as T falls.

Units d = m = 1.  The gas is equilibrated elastically (e_n = 1, Bussi thermostat, see
:func:`chargedgas.statepoint.equilibrate`, capped in simulated time) at T0 = 1 with
q = √(Γ0 d m T0), then cools freely with restitution e_n < 1.

Windows.  The run is cut into windows that close when they hold ``window_collisions``
collisions per particle (N·window_collisions/2 collisions) or when they have lasted
``window_time`` of simulated time (if given), whichever comes first, or at ``duration``.
A window is integrated in sub-chunks of at most ``SUB_CHUNK_STEPS`` outer steps, each sized
from the collision rate seen so far (a deterministic function of the trajectory), so the
window boundaries and everything in a finished window depend only on the seed and the
parameters.  The wall-time cap is checked after every sub-chunk: it can end a run (the
unfinished window is dropped), never change a finished window.  (Before, the span of a window
was fixed in advance as window_collisions / previous rate and the cap was checked only between
windows, so one window could run for an unbounded wall time; see docs/cooling_route.md.)

Each window records

* t, T (time-weighted mean over the window's outer steps), Γ = q²/(d m T), E_kin and E_C
  (Ewald) at its end;
* collisions, collisions per particle τ_c (cumulative), collision rate per particle ω;
* loss = Σ (1 − e²) μ u²/2 and loss_ratio = loss / (N_coll (1 − e²) m T) (in the homogeneous
  cooling state (1 + 3a2/16)/(1 − a2/16) = 0.9976 at e = 0.95, independent of q);
* g_collisions = ω/(4√π n d² √T);
* g_dissipation = (loss/(t V)) / (k0 n² d² m T^{3/2}), k0 = 2√π(1 − e²), and
  g_dissipation_kinetic, the same with −ΔE_kin/Δt.  Energy balance d(E_kin + E_C)/dt = −Ė_loss
  gives −dE_kin/dt = Ė_loss + dE_C/dt: the Coulomb energy released as correlations grow
  (dE_C/dt < 0) makes the kinetic cooling slower than the collisional loss;
* exposure_collisions = ∫ √T dt and exposure_loss = ∫ T^{3/2} dt over the window (trapezoid
  over outer steps), so that pooled estimates over many windows are ratios of sums:
  g_coll = Σ 2N_coll/N ÷ (4√π n Σ ∫√T dt), g_diss = Σ loss ÷ (V k0 n² Σ ∫T^{3/2} dt);
* energy_balance = −Δ(E_kin + E_C)/Δτ_c ÷ ((1 − e²) N m T/2), which equals loss_ratio when
  the integrator conserves energy apart from collisions (``energy_error_fraction`` in the
  summary measures the difference over the run);
* flow_fraction: kinetic energy of the mean flow (velocities averaged over 3×3×3 cells, the
  centre-of-mass motion removed) ÷ E_kin at the window end.  For a homogeneous gas it is
  ≈ 26/(N − 1) (27 cells, one constraint); a shear or clustering instability shows as a
  growing excess;
* wall_seconds, outer_steps, list_rebuilds, ewald_retunes (cost diagnostics of the window).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import time as _walltime
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from chargedgas import __version__, theory
from chargedgas.dynamics import ChargedDynamics, charge_for
from chargedgas.dynamics.estimators import dissipation_value
from chargedgas.dynamics.timestep import mts_ratio
from chargedgas.observables import block_average
from chargedgas.state import random_fluid
from chargedgas.statepoint import _check, equilibrate

SQRT_PI = math.sqrt(math.pi)
#: a window is integrated in sub-chunks of at most this many outer steps; the wall-time cap is
#: checked between them (≈ 0.1–1 s of wall time at N = 500)
SUB_CHUNK_STEPS = 50
#: cells per box side for the mean-flow diagnostic
FLOW_CELLS = 3
WINDOW_FIELDS = [
    "time", "duration", "temperature", "coupling", "kinetic_energy", "coulomb_energy",
    "total_energy", "collisions", "tau_c", "collision_rate", "loss", "loss_ratio",
    "g_collisions", "g_dissipation", "g_dissipation_kinetic", "energy_balance", "time_step",
    "exposure_collisions", "exposure_loss", "flow_fraction", "outer_steps", "list_rebuilds",
    "ewald_retunes", "wall_seconds",
]


@dataclass
class CoolingResult:
    """Windowed time series of a free-cooling run and its parameters."""

    parameters: dict
    windows: list[dict] = field(default_factory=list)
    summary: dict = field(default_factory=dict)

    def column(self, name: str) -> np.ndarray:
        return np.array([w[name] for w in self.windows], dtype=float)

    def write(self, out_dir: str | Path) -> tuple[Path, Path]:
        """Write ``cooling.csv`` (one row per window) and ``cooling.json`` (parameters and
        summary) into ``out_dir``; returns both paths."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        csv_path = out / "cooling.csv"
        with csv_path.open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=WINDOW_FIELDS)
            w.writeheader()
            for row in self.windows:
                w.writerow({k: row[k] for k in WINDOW_FIELDS})
        json_path = out / "cooling.json"
        json_path.write_text(json.dumps({"parameters": self.parameters,
                                         "summary": self.summary}, indent=2))
        return csv_path, json_path


class WindowWriter:
    """Append each finished window to ``<out_dir>/cooling.csv`` as it comes (flushed), so a
    run that is stopped keeps every finished window; use as ``on_window`` of
    :func:`run_cooling`."""

    def __init__(self, out_dir: str | Path) -> None:
        self.path = Path(out_dir) / "cooling.csv"
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = self.path.open("w", newline="")
        self._w = csv.DictWriter(self._fh, fieldnames=WINDOW_FIELDS)
        self._w.writeheader()
        self._fh.flush()

    def __call__(self, row: dict) -> None:
        self._w.writerow({k: row[k] for k in WINDOW_FIELDS})
        self._fh.flush()

    def close(self) -> None:
        self._fh.close()


def _mean_error(x: np.ndarray) -> tuple[float, float]:
    x = x[np.isfinite(x)]
    if x.size == 0:
        return math.nan, math.nan
    m, e = block_average(x)
    return float(m), float(e)


def flow_fraction(positions: np.ndarray, velocities: np.ndarray, masses: np.ndarray,
                  box: float, cells: int = FLOW_CELLS) -> float:
    """Σ_cells M_c |V_c − V_cm|²/2 ÷ Σ m_i |v_i − V_cm|²/2 with V_c the mean velocity of the
    particles in cell c (``cells``³ cubic cells of the periodic box)."""
    vcm = (masses[:, None] * velocities).sum(0) / masses.sum()
    v = velocities - vcm
    idx = np.floor(np.mod(positions, box) / box * cells).astype(np.int64)
    idx = np.clip(idx, 0, cells - 1)
    flat = (idx[:, 0] * cells + idx[:, 1]) * cells + idx[:, 2]
    m_c = np.bincount(flat, weights=masses, minlength=cells**3)
    p_c = np.stack([np.bincount(flat, weights=masses * v[:, k], minlength=cells**3)
                    for k in range(3)], axis=1)
    ok = m_c > 0
    e_flow = 0.5 * float(np.sum((p_c[ok] ** 2).sum(1) / m_c[ok]))
    e_kin = 0.5 * float(np.sum(masses[:, None] * v * v))
    return e_flow / e_kin if e_kin > 0 else math.nan


def _trapezoid(t: np.ndarray, y: np.ndarray) -> float:
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def _outer_step(dyn: ChargedDynamics) -> float:
    """The outer step the next ``dyn.advance`` will take (the same rule as in advance)."""
    h = dyn._rule_time_step()
    if not dyn.mts:
        return h
    st = dyn.state
    k = dyn.outer_ratio or mts_ratio(st.packing_fraction, h, st.number_density, dyn.charge)
    return h * k


def run_cooling(
    n_particles: int,
    packing_fraction: float,
    restitution: float,
    coupling: float,
    stop_coupling: float | None = None,
    duration: float | None = None,
    seed: int = 0,
    contact_duration: float = 0.0,
    window_collisions: float = 0.5,
    window_time: float | None = None,
    time_step: float | None = None,
    ewald_accuracy: float = 1e-4,
    mts: bool | None = None,
    max_wall_seconds: float = 3600.0,
    progress: bool = False,
    on_window: Callable[[dict], None] | None = None,
) -> CoolingResult:
    """Free cooling from Γ0 = ``coupling`` at T0 = 1 until Γ ≥ ``stop_coupling`` or the
    simulated time ``duration`` (at least one of them), see the module docstring.

    ``window_collisions`` (> 0): collisions per particle that close a window;
    ``window_time`` (> 0 or None): simulated time that closes a window when collisions are
    rare; ``max_wall_seconds``: wall-time cap, checked inside windows (ends the run, drops the
    unfinished window; the elastic equilibration is capped in simulated time and only ended by
    the wall cap as a safety net, flagged in ``summary['stop_reason']``); ``on_window``:
    called with each finished window's row (e.g. a :class:`WindowWriter`).
    """
    if isinstance(n_particles, bool) or int(n_particles) != n_particles or n_particles < 2:
        raise ValueError(f"n_particles must be an integer ≥ 2, got {n_particles!r}")
    n_particles = int(n_particles)
    nu = _check("packing_fraction", packing_fraction, 0.0, 0.49, lo_open=True)
    e = _check("restitution", restitution)
    if not 0.0 < e < 1.0:
        raise ValueError(f"restitution must be in (0, 1) for a cooling run, got {restitution!r}")
    gamma0 = _check("coupling", coupling, 0.0)
    if stop_coupling is None and duration is None:
        raise ValueError("give stop_coupling and/or duration to end the cooling run")
    if stop_coupling is not None:
        stop_coupling = _check("stop_coupling", stop_coupling, 0.0, lo_open=True)
        if stop_coupling <= gamma0:
            raise ValueError(f"stop_coupling ({stop_coupling}) must exceed the starting "
                             f"coupling ({gamma0})")
        if gamma0 == 0.0:
            raise ValueError("an uncharged run (coupling 0) never reaches a stop_coupling; "
                             "give duration instead")
    if duration is not None:
        duration = _check("duration", duration, 0.0, lo_open=True)
    window_collisions = _check("window_collisions", window_collisions, 0.0, lo_open=True)
    if window_time is not None:
        window_time = _check("window_time", window_time, 0.0, lo_open=True)
    max_wall = _check("max_wall_seconds", max_wall_seconds, 0.0, lo_open=True)
    if isinstance(seed, bool) or int(seed) != seed:
        raise ValueError(f"seed must be an integer, got {seed!r}")
    if on_window is not None and not callable(on_window):
        raise ValueError(f"on_window must be callable or None, got {on_window!r}")
    wall0 = _walltime.perf_counter()
    t0 = 1.0
    q = charge_for(coupling=gamma0, temperature=t0)
    state = random_fluid(n_particles, nu, temperature=t0, seed=int(seed), charge=q)
    dyn = ChargedDynamics(state, restitution=1.0, contact_duration=contact_duration,
                          time_step=time_step, ewald_accuracy=ewald_accuracy, mts=mts,
                          seed=int(seed))
    # equilibration ends by its own simulated-time rule (reproducible); the wall cap is only a
    # safety net there, and a run it cuts short has no windows
    settled = equilibrate(dyn, t0, max_wall, seed=int(seed))
    eq_wall = _walltime.perf_counter() - wall0
    dyn.restitution = e
    state.time = 0.0
    dyn.last_coll[:] = -np.inf
    params = {
        "n_particles": n_particles, "packing_fraction": nu, "restitution": e,
        "coupling_start": gamma0, "stop_coupling": stop_coupling, "duration": duration,
        "seed": int(seed), "contact_duration": float(contact_duration), "charge": q,
        "window_collisions": window_collisions, "window_time": window_time,
        "ewald_accuracy": float(ewald_accuracy), "time_step": time_step, "mts": dyn.mts,
        "equilibrated": settled, "sub_chunk_steps": SUB_CHUNK_STEPS, "version": __version__,
    }
    result = CoolingResult(parameters=params)
    n = state.number_density
    volume = state.volume
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(desc=f"cooling ν={nu:g} e={e:g}", unit=" windows", leave=False)
    kin_prev = dyn.kinetic_energy
    tot_prev = dyn.total_energy
    temp_prev = state.temperature
    e_initial = tot_prev
    tau_c = 0.0
    one_m_e2 = 1.0 - e * e
    target = 0.5 * window_collisions * n_particles  # collisions that close a window
    rate_prev = None  # collisions (all pairs) per unit time in the previous window
    stop_reason = "wall-time cap"
    wall_capped = eq_wall > max_wall
    if wall_capped:
        stop_reason = "wall-time cap (during equilibration)"
    while not wall_capped:
        w_wall0 = _walltime.perf_counter()
        t_start = state.time
        coll = 0
        dissipated = 0.0
        steps = 0
        rebuilds = 0
        retunes0 = getattr(dyn.coulomb, "n_retunes", 0)
        ts = [np.array([t_start])]
        temps = [np.array([temp_prev])]
        finished = False
        while True:
            dur = state.time - t_start
            if coll >= target or (window_time is not None and dur >= window_time * (1 - 1e-12)):
                finished = True
                break
            if duration is not None and state.time >= duration - 1e-12:
                finished = True
                break
            # the next sub-chunk: as many outer steps as the remaining collisions need at the
            # rate seen so far (a function of the trajectory only), 1 … SUB_CHUNK_STEPS
            if coll > 0:
                rate = coll / dur
            elif rate_prev is not None and rate_prev > 0:
                rate = rate_prev
            else:
                # Enskog guess (first window, or a window without collisions so far)
                temp = state.temperature
                g_guess = float(theory.g_chs_model(nu, q * q / temp))
                rate = 0.5 * n_particles * float(theory.enskog_collision_frequency(
                    nu, temp, g=max(g_guess, 1e-4)))
            h_outer = _outer_step(dyn)
            want = (target - coll) / rate
            if window_time is not None:
                want = min(want, window_time - dur)
            if duration is not None:
                want = min(want, duration - state.time)
            m = int(min(SUB_CHUNK_STEPS, max(1, math.ceil(want / h_outer - 1e-9))))
            until = state.time + m * h_outer
            if duration is not None:
                until = min(until, duration)
            c = dyn.advance(until)
            coll += c.collisions
            dissipated += c.dissipated
            steps += c.outer_steps
            rebuilds += c.list_rebuilds
            ts.append(c.times)
            temps.append(c.temperature)
            if _walltime.perf_counter() - wall0 > max_wall:
                break
        if not finished:
            break  # wall cap inside the window: drop it, keep the finished ones
        t_arr = np.concatenate(ts)
        temp_arr = np.concatenate(temps)
        dur = state.time - t_start
        temp_w = _trapezoid(t_arr, temp_arr) / dur
        exp_coll = _trapezoid(t_arr, np.sqrt(temp_arr))
        exp_loss = _trapezoid(t_arr, temp_arr**1.5)
        kin = dyn.kinetic_energy
        cou = dyn.coulomb_energy
        d_tau = 2.0 * coll / n_particles
        tau_c += d_tau
        rate_prev = coll / dur if coll else 0.0
        row = {
            "time": state.time,
            "duration": dur,
            "temperature": temp_w,
            "coupling": q * q / temp_w,
            "kinetic_energy": kin,
            "coulomb_energy": cou,
            "total_energy": kin + cou,
            "collisions": coll,
            "tau_c": tau_c,
            "collision_rate": d_tau / dur,
            "loss": dissipated,
            "loss_ratio": dissipated / (coll * one_m_e2 * temp_w) if coll else math.nan,
            "g_collisions": d_tau / dur / (4.0 * SQRT_PI * n * math.sqrt(temp_w)),
            "g_dissipation": dissipation_value(dissipated, dur, n_particles, volume, temp_w, e),
            "g_dissipation_kinetic": dissipation_value(kin_prev - kin, dur, n_particles,
                                                       volume, temp_w, e),
            "energy_balance": ((tot_prev - (kin + cou)) / (d_tau * one_m_e2 * n_particles
                                                          * temp_w / 2.0)
                               if coll else math.nan),
            "time_step": dyn.time_step,
            "exposure_collisions": exp_coll,
            "exposure_loss": exp_loss,
            "flow_fraction": flow_fraction(state.positions, state.velocities, state.masses,
                                           state.box_length),
            "outer_steps": steps,
            "list_rebuilds": rebuilds,
            "ewald_retunes": getattr(dyn.coulomb, "n_retunes", 0) - retunes0,
            "wall_seconds": _walltime.perf_counter() - w_wall0,
        }
        result.windows.append(row)
        if on_window is not None:
            on_window(row)
        kin_prev = kin
        tot_prev = kin + cou
        temp_prev = float(temp_arr[-1])
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str(f"Γ={row['coupling']:.3g} T={temp_w:.3g}")
        if stop_coupling is not None and row["coupling"] >= stop_coupling:
            stop_reason = "stop_coupling reached"
            break
        if duration is not None and state.time >= duration - 1e-12:
            stop_reason = "duration reached"
            break
        if _walltime.perf_counter() - wall0 > max_wall:
            break
    if bar is not None:
        bar.close()
    result.summary = _summary(result, stop_reason, state.time, tau_c, e_initial, tot_prev,
                              _walltime.perf_counter() - wall0, eq_wall)
    return result


def _summary(result: CoolingResult, stop_reason: str, final_time: float, tau_c: float,
             e_initial: float, e_final: float, wall: float, eq_wall: float) -> dict:
    has = bool(result.windows)
    loss = float(result.column("loss").sum()) if has else 0.0
    lr, lr_err = _mean_error(result.column("loss_ratio")) if has else (math.nan, math.nan)
    eb, eb_err = (_mean_error(result.column("energy_balance")) if has
                  else (math.nan, math.nan))
    return {
        "windows": len(result.windows),
        "stop_reason": stop_reason,
        "final_time": final_time,
        "final_temperature": result.windows[-1]["temperature"] if has else math.nan,
        "final_coupling": result.windows[-1]["coupling"] if has else math.nan,
        "tau_c": tau_c,
        "initial_total_energy": e_initial,
        "final_total_energy": e_final,
        "total_loss": loss,
        # (E_initial − E_final − loss)/loss: the integrator's own energy error in the run
        "energy_error_fraction": float((e_initial - e_final) / loss - 1.0) if loss > 0
        else math.nan,
        "loss_ratio": lr,
        "loss_ratio_error": lr_err,
        "energy_balance": eb,
        "energy_balance_error": eb_err,
        "max_flow_fraction": float(np.nanmax(result.column("flow_fraction"))) if has
        else math.nan,
        "max_window_wall_seconds": float(result.column("wall_seconds").max()) if has
        else math.nan,
        "equilibration_wall_seconds": eq_wall,
        "wall_seconds": wall,
        "version": __version__,
    }


def as_dict(result: CoolingResult) -> dict:
    return dataclasses.asdict(result)
