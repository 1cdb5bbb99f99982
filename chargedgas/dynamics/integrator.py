"""ChargedDynamics: velocity Verlet with exact hard-sphere events inside Coulomb-driven flight.

One step of length h (units of d √(m/E), E any energy unit; with d = m = 1 and T ~ 1 the
thermal time), starting from positions r, velocities v and the force F0 = F(r):

1. every particle flies on the parabola r + v t + ½ (F0/m) t² (frozen acceleration);
2. hard-sphere contacts inside (0, h] are found as first roots of the pair quartic
   |r_ij + v_ij t + ½ a_ij t²| = σ_ij and processed in time order with the engine's rule
   (restitution e_n, TC model), see :mod:`chargedgas.dynamics.kernels`;
3. at t = h the new force F1 = F(r(h)) is evaluated and every velocity is kicked by
   (F1 − F0) h/(2m).

Without contacts this is exactly velocity Verlet (r(h) = r + v h + F0 h²/2m,
v(h) = v + (F0 + F1) h/2m); a contact at time t acts on v + F0 t/m, the velocity the exact
trajectory has there up to O(h²), so the energy error per collision is O(h²).

Multiple time stepping (r-RESPA).  With ``mts`` the Coulomb force is split into the
short-range pair part F_s from φ_s(r) = q_i q_j S(r)/r, S the C² switch from 1 at r_on to 0
at r_off (:func:`kernels.switch`), integrated as above on the inner step h together with the
events, and the smooth remainder F_l = F_Ewald − F_s applied as half-kicks F_l H/(2m) at the
start and end of each outer step H = k h.  The conserved energy is E_kin + E_Ewald in both
schemes.

The pass of one outer step: [MTS half-kick] → k × (flight + events, wrap, new inner force,
inner kick) → [Ewald, MTS half-kick] → energies recorded → thermostat (if any).
"""

from __future__ import annotations

import math
import time as _walltime
from dataclasses import dataclass, field

import numpy as np

from chargedgas import __version__
from chargedgas.dynamics import kernels as K
from chargedgas.dynamics.thermostat import BussiThermostat
from chargedgas.dynamics.timestep import default_time_step, mts_ratio
from chargedgas.state import State

#: switching region of the MTS short-range pair part, in diameters
MTS_R_ON = 2.0
MTS_R_OFF = 4.0
#: neighbour-list skin in units of the fastest particle's flight per inner step (rebuild cost
#: against list length; MTS at ν = 0.02, N = 10³: 20 → 1.75, 14 → 1.57, 10 → 1.52, 7 → 1.57
#: µs per particle-step, medians of 3, once the list build had become 3× cheaper)
SKIN_STEPS = 10.0
#: single stepping: the kink and curvature corrections run pair by pair over r < KINK_RANGE·σ
#: (+ skin), the rest isotropically (0: over the collision list only, as before 0.3.0)
KINK_RANGE = 2.5
SKIN_STEPS_MTS = 12.0
#: pairs per block of the batched MTS short force (kernels.short_range_forces_batched; 256 to
#: 16384 all within 5 %, 2048 best by a little at N = 10⁴)
SHORT_BLOCK = 2048
#: contact histogram: bins of width DR from σ to σ + N_HIST·DR
HIST_DR = 0.01
N_HIST = 20
#: correct the third-body kinks of a collision (kernels.stream_step); off only to measure
THIRD_BODY_KINKS = True
#: MTS: collisions act on velocities holding only the due share of the outer half-kick
OUTER_CONTACT_PHASE = True
#: MTS: ... including the long part's change over the outer step, Ḟ_l τ²/2 (backward difference)
OUTER_CONTACT_RATE = True
#: MTS: correct the long part's kinks at collisions on the outer step
#: (kernels._third_body_kinks with long_part)
LONG_KINKS = True
#: velocity at contact includes the smooth rest's curvature S̈ = −Φ·a (kernels.stream_step);
#: off only to measure
SMOOTH_CURVATURE = True
#: MTS: default Ewald accuracy of the outer (long-range) call, as a multiple of
#: ``ewald_accuracy``, at most MTS_LONG_ACCURACY_MAX (and never tighter than ewald_accuracy).
#: Why this is safe: the outer impulse H (F_l(0) + F_l(H))/2 itself differs from ∫F_l dt over
#: the outer step by 1.4–5.5 % RMS (ν = 0.02–0.05, Γ = 2–8, N = 10³; measured against the
#: trapezoid on the inner steps), while Ewald at 1e-3 errs by ≤ 6.5e-4 of RMS F_l — 20–85×
#: smaller; the Ewald call is 25–30 % cheaper (docs/performance.md, "Session 3").  Set the
#: factor to 1 for the single-step accuracy in the outer call too.
MTS_LONG_ACCURACY_FACTOR = 10.0
MTS_LONG_ACCURACY_MAX = 1e-3


@dataclass
class ChunkResult:
    """Accumulators of one :meth:`ChargedDynamics.advance` call.

    ``dissipated`` = Σ (1−e²) μ u²/2 over collisions (u the normal relative velocity),
    ``impact`` = Σ μ u²/2, ``virial`` = Σ r_ij·Δp_i (hard-core part: P_hc = virial/(3 V t)).
    ``times``, ``kinetic``, ``coulomb``, ``temperature`` are sampled at every outer step end;
    ``histogram`` counts pair distances in [σ, σ + N_HIST·HIST_DR) at the same instants
    (``histogram_samples`` of them).  ``thermostat_work`` is the kinetic energy the thermostat
    added (negative when it removed heat).
    """

    start_time: float
    end_time: float
    steps: int
    outer_steps: int
    collisions: int
    dissipated: float
    virial: float
    impact: float
    thermostat_work: float
    times: np.ndarray
    kinetic: np.ndarray
    coulomb: np.ndarray
    temperature: np.ndarray
    histogram: np.ndarray
    histogram_samples: int
    list_rebuilds: int
    wall_seconds: float
    force_seconds: float
    stream_seconds: float
    time_step: float
    mts_ratio: int
    extra: dict = field(default_factory=dict)

    @property
    def duration(self) -> float:
        return self.end_time - self.start_time

    @property
    def total(self) -> np.ndarray:
        """E_kin + E_Coulomb at the sample instants."""
        return self.kinetic + self.coulomb

    @property
    def mean_temperature(self) -> float:
        return float(np.mean(self.temperature)) if self.temperature.size else math.nan


def _check_state(state) -> State:
    if not isinstance(state, State):
        raise ValueError(f"state must be a chargedgas.state.State, got {type(state).__name__}")
    state.check()
    if np.any(state.diameters != state.diameters[0]):
        raise ValueError("ChargedDynamics supports equal diameters only")
    return state


class ChargedDynamics:
    """Charged hard spheres: velocity Verlet with exact events (module docstring).

    Parameters
    ----------
    state : State, advanced in place (positions, velocities, time).
    restitution : e_n in (0, 1].
    contact_duration : TC-model contact duration t_c ≥ 0 (0 = off).
    time_step : inner step h; ``None`` = the default rule of
        :func:`chargedgas.dynamics.timestep.default_time_step`, re-evaluated from the current
        temperature at the start of every :meth:`advance`.
    ewald_accuracy : relative force accuracy passed to :class:`chargedgas.ewald.Ewald`.
    long_accuracy : MTS only: the accuracy of the outer step's Ewald call (which gives the
        smooth part F_l = F_Ewald − F_s and the recorded Coulomb energy); ``None`` =
        max(ε, min(MTS_LONG_ACCURACY_FACTOR·ε, MTS_LONG_ACCURACY_MAX)), ε = ewald_accuracy
        (see MTS_LONG_ACCURACY_FACTOR for why).  Ignored without MTS or with ``coulomb``.
    mts : multiple time stepping; ``None`` = on when the outer/inner ratio is ≥ 3 (ν ≲ 0.07).
    seed : seeds the thermostat's random numbers.
    coulomb : optional object with ``energy_forces(positions, charges) -> (E, F)`` used instead
        of ``Ewald`` (tests use plain references).  If it also has ``hessian_trace(charges)
        -> tr ∂²E/∂r_i²`` per particle, that is used for the isotropic rest of the force
        Hessian at collisions (default: Ewald's 4π q_i Q/V).
    thermostat : optional :class:`BussiThermostat` applied at every outer step end.
    outer_ratio : force the MTS outer/inner ratio k (default: the rule of ``mts_ratio``).
    ewald_threads : numba threads of the Ewald sum (default 1: state points run in parallel
        processes, and oversubscribed threads are several times slower on a loaded machine).
    """

    def __init__(
        self,
        state: State,
        restitution: float = 1.0,
        contact_duration: float = 0.0,
        time_step: float | None = None,
        ewald_accuracy: float = 1e-4,
        mts: bool | None = None,
        seed: int = 0,
        *,
        coulomb=None,
        thermostat: BussiThermostat | None = None,
        ewald_threads: int | None = 1,
        outer_ratio: int | None = None,
        long_accuracy: float | None = None,
    ) -> None:
        self.state = _check_state(state)
        if not (isinstance(restitution, (int, float)) and 0.0 < restitution <= 1.0):
            raise ValueError(f"restitution must be a number in (0, 1], got {restitution!r}")
        if not (math.isfinite(contact_duration) and contact_duration >= 0.0):
            raise ValueError(f"contact_duration must be finite and ≥ 0, got {contact_duration!r}")
        if time_step is not None and not (math.isfinite(time_step) and time_step > 0.0):
            raise ValueError(f"time_step must be a finite number > 0 or None, got {time_step!r}")
        if not (math.isfinite(ewald_accuracy) and 0.0 < ewald_accuracy < 0.1):
            raise ValueError(f"ewald_accuracy must be in (0, 0.1), got {ewald_accuracy!r}")
        if long_accuracy is not None and not (math.isfinite(long_accuracy)
                                              and 0.0 < long_accuracy < 0.1):
            raise ValueError(f"long_accuracy must be None or in (0, 0.1), got {long_accuracy!r}")
        if mts is not None and not isinstance(mts, bool):
            raise ValueError(f"mts must be True, False or None, got {mts!r}")
        if isinstance(seed, bool) or int(seed) != seed:
            raise ValueError(f"seed must be an integer, got {seed!r}")
        self.restitution = float(restitution)
        self.contact_duration = float(contact_duration)
        self.fixed_time_step = None if time_step is None else float(time_step)
        self.ewald_accuracy = float(ewald_accuracy)
        self.seed = int(seed)
        self.thermostat = thermostat
        q = state.charges
        self.charge = float(np.max(np.abs(q)))
        self.charged = self.charge > 0.0
        self.sigma = float(state.diameters[0])
        self.box = state.box_length
        self.last_coll = np.full(state.n_particles, -np.inf)
        self.total_collisions = 0
        self.time_step = self._rule_time_step()
        ratio = mts_ratio(state.packing_fraction, self.time_step, state.number_density,
                          self.charge) if self.charged else 1
        if mts is None:
            mts = self.charged and ratio >= 3 and self._mts_fits()
        if mts and not self.charged:
            mts = False
        if mts and not self._mts_fits():
            raise ValueError(
                f"mts needs box_length > 2·({MTS_R_OFF} + skin) diameters; got L = {self.box:g}")
        self.mts = bool(mts)
        self.long_accuracy = None
        accuracy = self.ewald_accuracy
        if self.mts and coulomb is None:
            self.long_accuracy = (float(long_accuracy) if long_accuracy is not None else
                                  max(accuracy, min(MTS_LONG_ACCURACY_FACTOR * accuracy,
                                                    MTS_LONG_ACCURACY_MAX)))
            accuracy = self.long_accuracy
        if self.charged and coulomb is None:
            from chargedgas.ewald import Ewald

            coulomb = Ewald(self.box, charges=state.charges, accuracy=accuracy,
                            threads=ewald_threads)
        self.coulomb = coulomb
        if outer_ratio is not None and (isinstance(outer_ratio, bool) or int(outer_ratio) < 1
                                        or int(outer_ratio) != outer_ratio):
            raise ValueError(f"outer_ratio must be an integer ≥ 1, got {outer_ratio!r}")
        self.outer_ratio = None if outer_ratio is None else int(outer_ratio)
        self.mts_ratio = (self.outer_ratio or ratio) if self.mts else 1
        # neighbour list: pairs within r_list = r_need + skin; valid while every particle stays
        # within skin/2 of its position at the last build
        # collision (and contact-histogram) list: r < σ(1 + N_HIST·HIST_DR) + skin; a second
        # list, of which the first is a subset, carries the short-range force with MTS
        # (r < r_off + skin) and the pair-by-pair kink corrections of single stepping
        # (r < KINK_RANGE·σ + skin, set in _set_skin)
        self.r_contact = self.sigma * (1.0 + N_HIST * HIST_DR)
        self.r_need = self.r_contact
        if self.mts:
            self.r_need = max(self.r_need, MTS_R_OFF * self.sigma)
        self.skin = 0.0
        self._build_pos = state.positions.copy()
        self._nbr_start = np.zeros(state.n_particles + 1, dtype=np.int64)
        self._nbr_idx = np.zeros(0, dtype=np.int64)
        self._f_start = self._nbr_start
        self._f_idx = self._nbr_idx
        self.list_rebuilds = 0
        # work arrays of the batched short force (blocks of SHORT_BLOCK pairs, or the longest
        # row of the half list)
        self._short_work = np.empty((5, SHORT_BLOCK))
        self._short_work_j = np.empty(SHORT_BLOCK, dtype=np.int64)
        self._short_work_start = np.empty(state.n_particles + 1, dtype=np.int64)
        self._coulomb_energy = 0.0
        self._f_inner = np.zeros_like(state.positions)
        self._f_outer = np.zeros_like(state.positions)
        self._grow_log(max(64, state.n_particles))
        self._fdot = np.zeros_like(state.positions)
        self._zero_acc = np.zeros_like(state.positions)
        self._acc_long = self._zero_acc
        self._rate_long = self._zero_acc
        self._kink_dv = np.zeros_like(state.positions)
        self._tshift = np.zeros(state.n_particles)
        self._pos_bufs = (np.empty_like(state.positions), np.empty_like(state.positions))
        self._pos_prev = state.positions.copy()
        self._h_prev = 0.0
        # third-body kinks: isotropic Hessian of the Coulomb force not covered pair by pair
        # (kernels.stream_step); with MTS the list carries the whole inner force
        # (a ``coulomb`` object may say tr Φ_i itself through ``hessian_trace(charges)``; the
        # default is Ewald's, 4π q_i Q/V from the neutralising background)
        q_tot = float(np.sum(state.charges))
        self._hess_iso = np.zeros(state.n_particles)
        self._hess_iso_long = (4.0 * math.pi * state.charges * q_tot
                               / (3.0 * state.volume * state.masses))
        self._kink_long = np.zeros_like(state.positions)
        if self.charged and not self.mts:
            trace = getattr(coulomb, "hessian_trace", None)
            if trace is None:
                tr = 4.0 * math.pi * state.charges * q_tot / state.volume
            else:
                tr = np.broadcast_to(np.asarray(trace(state.charges), dtype=float),
                                     (state.n_particles,))
                if not np.all(np.isfinite(tr)):
                    raise ValueError("coulomb.hessian_trace(charges) must be finite")
            self._hess_iso = np.array(tr / (3.0 * state.masses), dtype=float)
        self._set_skin(self.time_step)
        self._rebuild()
        self._compute_forces_initial()

    # --- set-up helpers ---------------------------------------------------------------------
    def __repr__(self) -> str:
        return (f"ChargedDynamics(n_particles={self.state.n_particles}, "
                f"restitution={self.restitution!r}, contact_duration={self.contact_duration!r}, "
                f"time_step={self.fixed_time_step!r}, ewald_accuracy={self.ewald_accuracy!r}, "
                f"mts={self.mts!r}, seed={self.seed!r})")

    def _mts_fits(self) -> bool:
        return self.box > 2.0 * (MTS_R_OFF * self.sigma + 0.6)

    def _rule_time_step(self) -> float:
        if self.fixed_time_step is not None:
            return self.fixed_time_step
        temperature = self.state.temperature
        if not temperature > 0.0:
            raise ValueError("the default time step needs a temperature > 0; pass time_step")
        return default_time_step(self.state.number_density, self.charge, temperature,
                                 self.restitution, d=self.sigma)

    def _set_skin(self, h: float) -> None:
        _, flight = K.max_flight_bound(h, self.state.positions, self.state.velocities,
                                       self._f_inner / self.state.masses[:, None],
                                       self.state.positions, self.box)
        # a skin of ~10 steps of the fastest particle: rebuilds every few steps, short lists
        skin = max(0.1 * self.sigma, (SKIN_STEPS_MTS if self.mts else SKIN_STEPS) * flight)
        if self.charged and not self.mts:
            # the pair-by-pair Hessians of the kink and curvature corrections reach to
            # KINK_RANGE (as far as the box allows), whatever the skin
            self.r_need = max(self.r_contact,
                              min(KINK_RANGE * self.sigma, 0.5 * self.box - 2.5 * flight - 1e-9))
        skin = min(skin, 0.5 * self.box - self.r_need - 1e-9)
        if skin <= 2.0 * flight:
            raise ValueError(
                f"the box (L = {self.box:g}) is too small for the neighbour list at this time "
                "step; use more particles or a smaller time_step")
        self.skin = skin

    def _rebuild(self) -> None:
        pos = self.state.positions
        self._build_pos = pos.copy()
        if self.mts:
            # the short force visits each pair once: the j > i half, in the same order; the
            # collision list is the sub-list within r_contact + skin (one pair search for all)
            (self._f_start, self._f_idx, self._h_start, self._h_idx, self._nbr_start,
             self._nbr_idx) = K.build_mts_lists(pos, self.box, self.r_need + self.skin,
                                                self.r_contact + self.skin)
            longest = int(np.max(np.diff(self._h_start))) if self._h_idx.size else 0
            if self._short_work.shape[1] < longest:
                self._short_work = np.empty((5, max(SHORT_BLOCK, 2 * longest)))
                self._short_work_j = np.empty(self._short_work.shape[1], dtype=np.int64)
        else:
            if self.r_need > self.r_contact:
                # the kink list and the collision list within it, from one pair search
                (self._f_start, self._f_idx, _, _, self._nbr_start,
                 self._nbr_idx) = K.build_mts_lists(pos, self.box, self.r_need + self.skin,
                                                    self.r_contact + self.skin)
            else:
                start, idx = K.build_neighbor_list(pos, self.box, self.r_need + self.skin)
                self._nbr_start, self._nbr_idx = start, idx
                self._f_start, self._f_idx = start, idx
        self.list_rebuilds += 1

    def _ewald(self):
        energy, forces = self.coulomb.energy_forces(self.state.positions, self.state.charges)
        return float(energy), np.ascontiguousarray(forces, dtype=np.float64)

    def _short(self) -> np.ndarray:
        f = np.empty_like(self.state.positions)
        K.short_range_forces_batched(self.state.positions, self.state.charges, self.box,
                                     self._h_start, self._h_idx, MTS_R_ON * self.sigma,
                                     MTS_R_OFF * self.sigma, f, self._short_work,
                                     self._short_work_j, self._short_work_start)
        return f

    def _compute_forces_initial(self) -> None:
        if not self.charged:
            self._f_inner[:] = 0.0
            self._f_outer[:] = 0.0
            self._coulomb_energy = 0.0
            return
        energy, f = self._ewald()
        self._coulomb_energy = energy
        if self.mts:
            self._f_inner = self._short()
            self._f_outer = f - self._f_inner
        else:
            self._f_inner = f
            self._f_outer[:] = 0.0

    # --- observables --------------------------------------------------------------------
    @property
    def time(self) -> float:
        return self.state.time

    @property
    def kinetic_energy(self) -> float:
        return self.state.kinetic_energy

    @property
    def coulomb_energy(self) -> float:
        """Ewald energy (real + reciprocal + self + background) at the current positions."""
        return self._coulomb_energy

    @property
    def total_energy(self) -> float:
        return self.kinetic_energy + self._coulomb_energy

    @property
    def temperature(self) -> float:
        return self.state.temperature

    def parameters(self) -> dict:
        """The integrator's parameters (JSON-serialisable)."""
        return {
            "restitution": self.restitution,
            "contact_duration": self.contact_duration,
            "time_step": self.time_step,
            "time_step_fixed": self.fixed_time_step is not None,
            "ewald_accuracy": self.ewald_accuracy,
            "long_accuracy": self.long_accuracy,
            "mts": self.mts,
            "mts_ratio": self.mts_ratio,
            "mts_r_on": MTS_R_ON * self.sigma if self.mts else None,
            "mts_r_off": MTS_R_OFF * self.sigma if self.mts else None,
            "charge": self.charge,
            "seed": self.seed,
            "version": __version__,
        }

    # --- the step -----------------------------------------------------------------------
    def _ensure_list(self, h: float, acc: np.ndarray) -> None:
        st = self.state
        worst, flight = K.max_flight_bound(h, st.positions, st.velocities, acc,
                                           self._build_pos, self.box)
        if worst <= 0.5 * self.skin:
            return
        if flight > 0.4 * self.skin:
            self._set_skin(h)
        self._rebuild()

    def _grow_log(self, cap: int) -> None:
        self._log_ij = np.zeros((cap, 2), dtype=np.int64)
        self._log_t = np.zeros(cap)
        self._log_p0 = np.zeros((cap, 3))
        self._log_pc = np.zeros((cap, 3))
        self._log_dv = np.zeros((cap, 6))

    def _kink_range(self) -> tuple[float, float]:
        if self.mts:
            return MTS_R_ON * self.sigma, MTS_R_OFF * self.sigma
        return math.inf, math.inf

    def _inner_step(self, h: float, acc_out: np.ndarray, timing: np.ndarray,
                    tau0: float = 0.0, big_h: float = 0.0) -> None:
        st = self.state
        masses = st.masses
        acc_long = self._acc_long
        acc = self._f_inner / masses[:, None]
        # step-start positions (kept as the next step's pos_prev): two buffers in turn
        pos0 = self._pos_bufs[0] if self._pos_prev is self._pos_bufs[1] else self._pos_bufs[1]
        np.copyto(pos0, st.positions)
        r_on, r_off = self._kink_range()
        log_n = np.zeros(1, dtype=np.int64)
        # zero outside collisions (reset below after a step that used them)
        kink_dv = self._kink_dv
        tshift = self._tshift
        status = np.zeros(1, dtype=np.int64)
        t0 = _walltime.perf_counter()
        done = 0.0
        while True:
            rest = h - done
            self._ensure_list(rest, acc)
            t_stop = K.stream_step(
                st.positions, st.velocities, acc, st.diameters, masses, st.charges, self.box,
                rest, self._nbr_start, self._nbr_idx, self._build_pos, 0.5 * self.skin,
                self.restitution, self.contact_duration, self.last_coll, st.time + done,
                acc_out, pos0, done, r_on, r_off, self._log_ij, self._log_t, self._log_p0,
                self._log_pc, self._log_dv, log_n, status, self._fdot, self._pos_prev,
                self._h_prev, self._f_start, self._f_idx, kink_dv, self._hess_iso,
                THIRD_BODY_KINKS, tshift, acc_long, tau0, big_h, SMOOTH_CURVATURE,
                self._rate_long if OUTER_CONTACT_PHASE else self._zero_acc,
                self.mts and LONG_KINKS, self._kink_long, self._hess_iso_long)
            if status[0] == 0:
                break
            done += t_stop
            if status[0] == 1:
                self._rebuild()
            else:
                m = int(log_n[0])
                old = (self._log_ij[:m], self._log_t[:m], self._log_p0[:m], self._log_pc[:m],
                       self._log_dv[:m])
                self._grow_log(2 * self._log_t.shape[0])
                (self._log_ij[:m], self._log_t[:m], self._log_p0[:m], self._log_pc[:m],
                 self._log_dv[:m]) = old
        K.wrap(st.positions, self.box)
        t1 = _walltime.perf_counter()
        timing[1] += t1 - t0
        if self.charged:
            if self.mts:
                f_new = self._short()
            else:
                self._coulomb_energy, f_new = self._ewald()
            # the end kick, and the backward-difference force rate for the next step's contact
            # velocities
            K.end_kick(st.velocities, f_new, self._f_inner, masses, h, self._fdot)
            if log_n[0]:
                K.kink_end_correction(st.velocities, masses, st.charges, st.positions, self.box,
                                      h, r_on, r_off, self._log_ij, self._log_t, self._log_p0,
                                      self._log_pc, self._log_dv, int(log_n[0]))
                K.add_in_place(st.velocities, kink_dv)
                kink_dv[:] = 0.0
                tshift[:] = 0.0
            self._pos_prev = pos0
            self._h_prev = h
            self._f_inner = f_new
        timing[0] += _walltime.perf_counter() - t1
        st.time += h

    def _outer_step(self, big_h: float, k: int, acc_out: np.ndarray, timing: np.ndarray) -> None:
        st = self.state
        if self.mts:
            K.kick(st.velocities, self._f_outer, st.masses, 0.5 * big_h)
            self._acc_long = (self._f_outer / st.masses[:, None] if OUTER_CONTACT_PHASE
                              else self._zero_acc)
        h = big_h / k
        for step in range(k):
            self._inner_step(h, acc_out, timing, step * h, big_h)
        if self.mts:
            t1 = _walltime.perf_counter()
            self._coulomb_energy, f = self._ewald()
            f_outer = f - self._f_inner
            if OUTER_CONTACT_RATE:
                # backward-difference rate of the long part, for the next contacts (the
                # previous F_l is valid from the first step on: _compute_forces_initial)
                self._rate_long = (f_outer - self._f_outer) / (big_h * st.masses[:, None])
            self._f_outer = f_outer
            K.kick(st.velocities, self._f_outer, st.masses, 0.5 * big_h)
            K.add_in_place(st.velocities, self._kink_long)
            self._kink_long[:] = 0.0
            timing[0] += _walltime.perf_counter() - t1

    def advance(self, until: float) -> ChunkResult:
        """Integrate to the absolute time ``until`` (≥ current time) in equal outer steps no
        longer than the rule's (or the fixed) step; returns the chunk's :class:`ChunkResult`."""
        st = self.state
        until = float(until)
        if not math.isfinite(until):
            raise ValueError(f"until must be finite, got {until}")
        if until < st.time - 1e-12:
            raise ValueError(f"until = {until} is earlier than the current time {st.time}")
        wall0 = _walltime.perf_counter()
        self.time_step = self._rule_time_step()
        k = 1
        if self.mts:
            k = self.outer_ratio or mts_ratio(st.packing_fraction, self.time_step,
                                              st.number_density, self.charge)
        self.mts_ratio = k
        span = until - st.time
        n_outer = int(math.ceil(span / (k * self.time_step) - 1e-9)) if span > 0 else 0
        big_h = span / n_outer if n_outer else 0.0
        acc_out = np.zeros(K.N_ACC)
        timing = np.zeros(2)
        times = np.empty(n_outer)
        kin = np.empty(n_outer)
        cou = np.empty(n_outer)
        temp = np.empty(n_outer)
        hist = np.zeros(N_HIST)
        thermo_work = 0.0
        start = st.time
        rebuilds0 = self.list_rebuilds
        for s in range(n_outer):
            self._outer_step(big_h, k, acc_out, timing)
            if s == n_outer - 1:
                st.time = until  # no round-off drift of the clock across chunks
            if self.thermostat is not None:
                thermo_work += self.thermostat.apply(st.velocities, st.masses, big_h)
            times[s] = st.time
            kin[s] = st.kinetic_energy
            cou[s] = self._coulomb_energy
            temp[s] = st.temperature
            K.contact_histogram(st.positions, self.box, self._nbr_start, self._nbr_idx,
                                self.sigma, HIST_DR * self.sigma, hist)
        ncoll = int(acc_out[K.ACC_COLLISIONS])
        self.total_collisions += ncoll
        return ChunkResult(
            start_time=start,
            end_time=st.time,
            steps=n_outer * k,
            outer_steps=n_outer,
            collisions=ncoll,
            dissipated=float(acc_out[K.ACC_DISSIPATED]),
            virial=float(acc_out[K.ACC_VIRIAL]),
            impact=float(acc_out[K.ACC_IMPACT]),
            thermostat_work=thermo_work,
            times=times,
            kinetic=kin,
            coulomb=cou,
            temperature=temp,
            histogram=hist,
            histogram_samples=n_outer,
            list_rebuilds=self.list_rebuilds - rebuilds0,
            wall_seconds=_walltime.perf_counter() - wall0,
            force_seconds=float(timing[0]),
            stream_seconds=float(timing[1]),
            time_step=big_h / k if n_outer else self.time_step,
            mts_ratio=k,
        )
