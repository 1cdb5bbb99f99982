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

import dataclasses
import math
import time as _walltime

import numba
import numpy as np

from chargedgas import __version__
from chargedgas.dynamics import kernels as K
from chargedgas.dynamics.base import Chunk
from chargedgas.dynamics.neighbor_lists import build_lists
from chargedgas.dynamics.options import ChargedOptions
from chargedgas.dynamics.thermostat import BussiThermostat
from chargedgas.dynamics.timestep import default_time_step, mts_ratio
from chargedgas.state import State

#: contact histogram: bins of width DR (in σ) from σ to σ + N_HIST·DR
HIST_DR = 0.01
N_HIST = 20


#: attributes that get_checkpoint stores in their own way (or that are rebuilt)
_NOT_SAVED = frozenset({"state", "options", "coulomb", "_thermostat", "_pos_bufs",
                        "_pos_prev", "_restitution", "_contact_duration", "seed"})


def _check_restitution(e) -> float:
    from chargedgas import validation

    return validation.restitution(e, allow_zero=False)


def _check_attraction(charges, restitution: float, contact_duration: float) -> None:
    """Refuse attracting pairs (charges of both signs) at e < 1 without the TC model.

    A bound ± pair at e < 1 bounces with relative speeds u_k = e^k u_0 and flight times
    ∝ u_k: infinitely many collisions in a finite time (inelastic collapse).  Once u is at
    round-off the event search no longer sees the pair approach and the attraction pulls it
    into overlap (measured: r = 0.954 d after 20 time units, Γ = 10, e = 0.9; docs/bipolar.md).
    The TC model (contact_duration t_c > 0: collisions within t_c of a partner's last one are
    elastic) stops the collapse at a bounce period ≈ t_c.
    """
    q = np.asarray(charges)
    if restitution < 1.0 and contact_duration == 0.0 and q.size and q.min() < 0.0 < q.max():
        raise ValueError(
            f"charges of both signs at restitution e = {restitution:g} < 1 need the TC model: "
            "bound ± pairs collapse inelastically (and then overlap) without it; give "
            "contact_duration > 0 (e.g. 0.01–0.05 d√(m/T)) or e = 1")


def _check_state(state) -> State:
    if not isinstance(state, State):
        raise ValueError(f"state must be a chargedgas.state.State, got {type(state).__name__}")
    state.check()
    if np.any(state.diameters != state.diameters[0]):
        raise ValueError("ChargedDynamics supports equal diameters only")
    if np.any(state.masses != state.masses[0]):
        raise ValueError("ChargedDynamics supports equal masses only")
    return state


class ChargedDynamics:
    """Charged hard spheres: velocity Verlet with exact events (module docstring).

    Parameters
    ----------
    state : State, advanced in place (positions, velocities, time).
    restitution : e_n in (0, 1].
    contact_duration : TC-model contact duration t_c ≥ 0 (0 = off).
    options : :class:`~chargedgas.dynamics.options.ChargedOptions` (time step, Ewald accuracy,
        MTS, the corrections); the keywords ``time_step``, ``ewald_accuracy``, ``mts``,
        ``ewald_threads``, ``outer_ratio``, ``long_accuracy`` override single fields of it.
    seed : seeds the thermostat's random numbers.
    coulomb : optional object with ``energy_forces(positions, charges) -> (E, F)`` used instead
        of ``Ewald`` (tests use plain references).  If it also has ``hessian_trace(charges)
        -> tr ∂²E/∂r_i²`` per particle, that is used for the isotropic rest of the force
        Hessian at collisions (default: Ewald's 4π q_i Q/V).
    thermostat : optional :class:`BussiThermostat` applied at every outer step end.
    """

    def __init__(
        self,
        state: State,
        restitution: float = 1.0,
        contact_duration: float = 0.0,
        time_step: float | None = None,
        ewald_accuracy: float | None = None,
        mts: bool | None = None,
        seed: int = 0,
        *,
        options: ChargedOptions | None = None,
        coulomb=None,
        thermostat: BussiThermostat | None = None,
        ewald_threads: int | None = None,
        outer_ratio: int | None = None,
        long_accuracy: float | None = None,
    ) -> None:
        self.state = _check_state(state)
        if options is None:
            options = ChargedOptions()
        if not isinstance(options, ChargedOptions):
            raise ValueError(f"options must be a ChargedOptions, got {type(options).__name__}")
        overrides = {k: v for k, v in dict(
            time_step=time_step, ewald_accuracy=ewald_accuracy, mts=mts,
            ewald_threads=ewald_threads, outer_ratio=outer_ratio,
            long_accuracy=long_accuracy).items() if v is not None}
        self.options = dataclasses.replace(options, **overrides) if overrides else options
        opt = self.options
        _check_restitution(restitution)
        if isinstance(contact_duration, bool) or not isinstance(contact_duration, int | float) \
                or not (math.isfinite(contact_duration) and contact_duration >= 0.0):
            raise ValueError(f"contact_duration must be finite and ≥ 0, got {contact_duration!r}")
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
            raise ValueError(f"seed must be an integer, got {seed!r}")
        self._restitution = float(restitution)
        self._contact_duration = float(contact_duration)
        _check_attraction(state.charges, self._restitution, self._contact_duration)
        self.fixed_time_step = opt.time_step
        self.ewald_accuracy = float(opt.ewald_accuracy)
        self.seed = int(seed)
        self._thermostat = thermostat
        q = state.charges
        self.charge = float(np.max(np.abs(q)))
        self.charged = self.charge > 0.0
        self.sigma = float(state.diameters[0])
        self._mass = float(state.masses[0])
        self.box = state.box_length
        self.last_coll = np.full(state.n_particles, -np.inf)
        self.total_collisions = 0
        self.time_step = self._rule_time_step()
        ratio = mts_ratio(state.packing_fraction, self.time_step, state.number_density,
                          self.charge) if self.charged else 1
        mts = opt.mts
        if mts is None:
            mts = self.charged and ratio >= 3 and self._mts_fits()
        if mts and not self.charged:
            mts = False
        if mts and not self._mts_fits():
            raise ValueError(
                f"mts needs box_length > 2·({opt.mts_r_off} + skin) diameters; "
                f"got L = {self.box:g}")
        self.mts = bool(mts)
        self.long_accuracy = None
        accuracy = self.ewald_accuracy
        if self.mts and coulomb is None:
            self.long_accuracy = (float(opt.long_accuracy) if opt.long_accuracy is not None else
                                  max(accuracy, min(opt.mts_long_accuracy_factor * accuracy,
                                                    opt.mts_long_accuracy_max)))
            accuracy = self.long_accuracy
        if self.charged and coulomb is None:
            from chargedgas.ewald import Ewald

            coulomb = Ewald(self.box, charges=state.charges, accuracy=accuracy,
                            threads=opt.ewald_threads)
        self.coulomb = coulomb
        if coulomb is not None:
            from chargedgas.ewald import Ewald

            self._coulomb_takes_overlap = isinstance(coulomb, Ewald)
        else:
            self._coulomb_takes_overlap = False
        self.outer_ratio = opt.outer_ratio
        self.mts_ratio = (self.outer_ratio or ratio) if self.mts else 1
        # neighbour list: pairs within r_list = r_need + skin; valid while every particle stays
        # within skin/2 of its position at the last build
        # collision (and contact-histogram) list: r < σ(1 + N_HIST·HIST_DR) + skin; a second
        # list, of which the first is a subset, carries the short-range force with MTS
        # (r < r_off + skin) and the pair-by-pair kink corrections of single stepping
        # (r < kink_range·σ + skin, set in _set_skin)
        self.r_contact = self.sigma * (1.0 + N_HIST * HIST_DR)
        self.r_need = self.r_contact
        if self.mts:
            self.r_need = max(self.r_need, self.options.mts_r_off * self.sigma)
        self.skin = 0.0
        self._build_pos = state.positions.copy()
        self._nbr_start = np.zeros(state.n_particles + 1, dtype=np.int64)
        self._nbr_idx = np.zeros(0, dtype=np.int64)
        self._f_start = self._nbr_start
        self._f_idx = self._nbr_idx
        self.list_rebuilds = 0
        # work arrays of the batched short force (blocks of options.short_block pairs, or the
        # longest row of the half list)
        self._short_work = np.empty((5, self.options.short_block))
        self._short_work_j = np.empty(self.options.short_block, dtype=np.int64)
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
        if abs(q_tot) <= 1e-12 * float(np.sum(np.abs(state.charges))):
            q_tot = 0.0  # a neutral gas (±q): no background, not its round-off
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
        return self.box > 2.0 * (self.options.mts_r_off * self.sigma + 0.6)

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
        opt = self.options
        skin = max(0.1 * self.sigma, (opt.skin_steps_mts if self.mts else opt.skin_steps) * flight)
        if self.charged and not self.mts:
            # the pair-by-pair Hessians of the kink and curvature corrections reach to
            # options.kink_range (as far as the box allows), whatever the skin
            self.r_need = max(self.r_contact,
                              min(opt.kink_range * self.sigma,
                                  0.5 * self.box - 2.5 * flight - 1e-9))
        skin = min(skin, 0.5 * self.box - self.r_need - 1e-9)
        if skin <= 2.0 * flight:
            raise ValueError(
                f"the box (L = {self.box:g}) is too small for the neighbour list at this time "
                "step; use more particles or a smaller time_step")
        self.skin = skin

    def _list_threads(self) -> int:
        """Threads of the pair search: those of the Ewald sum's next call (the same rule
        without one: ``options.ewald_threads``, else numba's count from
        ``ewald.summation.PARALLEL_MIN_N`` particles on), so that a sweep's per-point count
        holds here too."""
        from chargedgas.ewald.summation import PARALLEL_MIN_N, Ewald

        if isinstance(self.coulomb, Ewald):
            return self.coulomb.call_threads()
        threads = self.options.ewald_threads
        if threads is None:
            threads = (numba.get_num_threads() if self.state.n_particles >= PARALLEL_MIN_N
                       else 1)
        return min(threads, numba.config.NUMBA_NUM_THREADS)

    def _rebuild(self) -> None:
        pos = self.state.positions
        self._build_pos = pos.copy()
        # the pair search on two threads where the Ewald sum uses them (same lists)
        threads = self._list_threads()
        if self.mts:
            # the short force visits each pair once: the j > i half, in the same order; the
            # collision list is the sub-list within r_contact + skin (one pair search for all)
            (self._f_start, self._f_idx, self._h_start, self._h_idx, self._nbr_start,
             self._nbr_idx) = build_lists(pos, self.box, self.r_need + self.skin,
                                          self.r_contact + self.skin, with_half=True,
                                          threads=threads)
            longest = int(np.max(np.diff(self._h_start))) if self._h_idx.size else 0
            if self._short_work.shape[1] < longest:
                self._short_work = np.empty((5, max(self.options.short_block, 2 * longest)))
                self._short_work_j = np.empty(self._short_work.shape[1], dtype=np.int64)
        else:
            if self.r_need > self.r_contact:
                # the kink list and the collision list within it, from one pair search
                (self._f_start, self._f_idx, _, _, self._nbr_start,
                 self._nbr_idx) = build_lists(pos, self.box, self.r_need + self.skin,
                                              self.r_contact + self.skin, with_half=False,
                                              threads=threads)
            else:
                start, idx = K.build_neighbor_list(pos, self.box, self.r_need + self.skin)
                self._nbr_start, self._nbr_idx = start, idx
                self._f_start, self._f_idx = start, idx
        self.list_rebuilds += 1

    def _ewald(self, overlap=None):
        # ``overlap`` goes only to our own Ewald (a caller's calculator needs no such
        # argument); when it is not passed, the caller runs that work after the step
        if overlap is not None and self._coulomb_takes_overlap:
            energy, forces = self.coulomb.energy_forces(self.state.positions,
                                                        self.state.charges, overlap=overlap)
        else:
            energy, forces = self.coulomb.energy_forces(self.state.positions,
                                                        self.state.charges)
        return float(energy), np.ascontiguousarray(forces, dtype=np.float64)

    def short_range_forces(self) -> np.ndarray:
        """MTS: the short-range pair part F_s of the Coulomb force at the current positions
        (φ_s(r) = q_i q_j S(r)/r, S the C² switch from 1 at mts_r_on to 0 at mts_r_off)."""
        if not self.mts:
            raise ValueError("short_range_forces() exists with multiple time stepping only")
        return self._short()

    def _short(self) -> np.ndarray:
        f = np.empty_like(self.state.positions)
        K.short_range_forces_batched(self.state.positions, self.state.charges, self.box,
                                     self._h_start, self._h_idx, self.options.mts_r_on * self.sigma,
                                     self.options.mts_r_off * self.sigma, f, self._short_work,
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

    # --- the dynamics interface (chargedgas.dynamics.base) -------------------------------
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

    @property
    def restitution(self) -> float:
        return self._restitution

    @property
    def contact_duration(self) -> float:
        return self._contact_duration

    @property
    def thermostat(self) -> BussiThermostat | None:
        return self._thermostat

    def set_restitution(self, restitution: float) -> None:
        """Change e_n from the next collision on."""
        e = _check_restitution(restitution)
        _check_attraction(self.state.charges, e, self._contact_duration)
        self._restitution = e

    def set_thermostat(self, thermostat: BussiThermostat | None) -> None:
        """Apply ``thermostat`` at every outer step end from now on (``None``: none)."""
        if thermostat is not None and not hasattr(thermostat, "apply"):
            raise ValueError(f"thermostat must have an apply() method, got {thermostat!r}")
        self._thermostat = thermostat

    def reset_clock(self, time: float = 0.0) -> None:
        """Set the clock to ``time`` and forget the previous collision times (the TC model
        then treats the next collision of every particle as a first one)."""
        self.state.time = float(time)
        self.last_coll[:] = -np.inf

    def rescale_velocities(self, factor: float) -> None:
        """v → v_cm + factor·(v − v_cm) (the temperature scales by factor²)."""
        from chargedgas import validation

        factor = validation.number("factor", factor, 0.0, lo_open=True)
        st = self.state
        vcm = st.momentum / st.masses.sum()
        st.velocities[:] = vcm + (st.velocities - vcm) * factor

    def synchronize(self) -> State:
        """The state (the integrator advances it in place; positions wrapped into [0, L))."""
        return self.state

    def next_outer_step(self) -> float:
        """The outer step H = k h the next :meth:`advance` will take at most."""
        h = self._rule_time_step()
        if not self.mts:
            return h
        st = self.state
        return h * (self.outer_ratio or mts_ratio(st.packing_fraction, h, st.number_density,
                                                  self.charge))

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
            "mts_r_on": self.options.mts_r_on * self.sigma if self.mts else None,
            "mts_r_off": self.options.mts_r_off * self.sigma if self.mts else None,
            "charge": self.charge,
            "seed": self.seed,
            "version": __version__,
        }

    # --- checkpoints ----------------------------------------------------------------------
    def get_checkpoint(self) -> dict:
        """Everything an exact continuation needs: the state, every integrator array (forces,
        rates, neighbour lists, collision times), the Ewald tuning, the thermostat's random
        state.  Values are arrays or JSON-serialisable; :meth:`from_checkpoint` inverts it."""
        if self.charged and not hasattr(self.coulomb, "tuning_state"):
            raise ValueError("a checkpoint needs the default Ewald Coulomb solver (a custom "
                             "`coulomb` object cannot be saved)")
        st = self.state
        ck: dict = {"kind": "ChargedDynamics", "version": __version__}
        for name in ("positions", "velocities", "diameters", "masses", "charges"):
            ck[f"state_{name}"] = getattr(st, name).copy()
        ck.update(state_box=st.box_length, state_time=st.time,
                  restitution=self._restitution, contact_duration=self._contact_duration,
                  options=self.options.to_dict(), seed=self.seed)
        for name, v in vars(self).items():
            if name in _NOT_SAVED:
                continue
            if isinstance(v, np.ndarray):
                ck[f"a:{name}"] = v.copy()
            elif v is None or isinstance(v, bool | int | float | np.integer | np.floating):
                ck[f"s:{name}"] = v.item() if isinstance(v, np.generic) else v
        ck["pos_prev"] = self._pos_prev.copy()
        ck["coulomb"] = self.coulomb.tuning_state() if self.charged else None
        th = self._thermostat
        ck["thermostat"] = None if th is None else th.get_state()
        return ck

    @classmethod
    def from_checkpoint(cls, ck: dict) -> ChargedDynamics:
        """Rebuild from :meth:`get_checkpoint` output; the continuation is bitwise the one
        the saved run would have made."""
        if ck.get("kind") != "ChargedDynamics":
            raise ValueError("not a ChargedDynamics checkpoint")
        try:
            state = State(np.asarray(ck["state_positions"]), np.asarray(ck["state_velocities"]),
                          float(ck["state_box"]), np.asarray(ck["state_diameters"]),
                          np.asarray(ck["state_masses"]), np.asarray(ck["state_charges"]),
                          float(ck["state_time"]))
            options = ChargedOptions.from_dict(dict(ck["options"]))
            self = cls(state, ck["restitution"], ck["contact_duration"], options=options,
                       seed=int(ck["seed"]))
            for key, v in ck.items():
                if key[:2] in ("a:", "s:"):
                    name = key[2:]
                    if name not in vars(self):
                        raise ValueError(f"unknown integrator field {name!r}")
                    setattr(self, name, np.array(v) if key[0] == "a" else v)
            self._pos_bufs = (np.empty_like(state.positions), np.empty_like(state.positions))
            self._pos_prev = np.array(ck["pos_prev"])
            if self.charged:
                self.coulomb.restore_tuning(ck["coulomb"])
            if ck["thermostat"] is not None:
                self._thermostat = BussiThermostat.from_state(ck["thermostat"])
        except KeyError as exc:
            raise ValueError(f"the checkpoint lacks {exc}") from None
        return self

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
            return self.options.mts_r_on * self.sigma, self.options.mts_r_off * self.sigma
        return math.inf, math.inf

    def _inner_step(self, h: float, acc_out: np.ndarray, timing: np.ndarray,
                    tau0: float = 0.0, big_h: float = 0.0, overlap=None) -> None:
        st = self.state
        masses = st.masses
        acc_long = self._acc_long
        acc = self._f_inner / masses[:, None]
        # step-start positions (kept as the next step's pos_prev): two buffers in turn
        pos0 = self._pos_bufs[0] if self._pos_prev is self._pos_bufs[1] else self._pos_bufs[1]
        np.copyto(pos0, st.positions)
        r_on, r_off = self._kink_range()
        opt = self.options
        log_n = np.zeros(1, dtype=np.int64)
        # zero outside collisions (reset below after a step that used them)
        kink_dv = self._kink_dv
        tshift = self._tshift
        status = np.zeros(1, dtype=np.int64)
        part = (st.diameters, masses, st.charges, self._hess_iso, self._hess_iso_long)
        past = (pos0, self._pos_prev, self._fdot, acc_long,
                self._rate_long if opt.outer_contact_phase else self._zero_acc)
        carry = (self.last_coll, tshift, kink_dv, self._kink_long)
        par = np.zeros(K.N_PAR)
        par[K.P_BOX] = self.box
        par[K.P_RESTITUTION] = self.restitution
        par[K.P_CONTACT_DURATION] = self.contact_duration
        par[K.P_R_ON] = r_on
        par[K.P_R_OFF] = r_off
        par[K.P_H_PREV] = self._h_prev
        par[K.P_TAU_OFFSET] = tau0
        par[K.P_BIG_H] = big_h
        ipar = np.zeros(K.N_IPAR, dtype=np.int64)
        ipar[K.I_THIRD_BODY] = opt.third_body_kinks
        ipar[K.I_CURVATURE] = opt.smooth_curvature
        ipar[K.I_LONG_KINKS] = self.mts and opt.long_kinks
        t0 = _walltime.perf_counter()
        done = 0.0
        while True:
            rest = h - done
            self._ensure_list(rest, acc)
            # the records of kernels.stream_step (same arrays, no copies; par/ipar: P_*, I_*)
            par[K.P_H] = rest
            par[K.P_HALF_SKIN] = 0.5 * self.skin
            par[K.P_T_GLOBAL] = st.time + done
            par[K.P_T_OFFSET] = done
            lists = (self._nbr_start, self._nbr_idx, self._f_start, self._f_idx, self._build_pos)
            log = (self._log_ij, self._log_t, self._log_p0, self._log_pc, self._log_dv, log_n)
            t_stop = K.stream_step(st.positions, st.velocities, acc, part, lists, past, carry,
                                   log, par, ipar, acc_out, status)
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
                self._coulomb_energy, f_new = self._ewald(overlap)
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

    def _outer_step(self, big_h: float, k: int, acc_out: np.ndarray, timing: np.ndarray,
                    overlap=None) -> None:
        """One outer step.  ``overlap`` (optional): work on the step-end positions, handed to
        the step's last Ewald call to run beside its helper thread (see
        ``Ewald.energy_forces``); it is not called if the step makes no Ewald call."""
        st = self.state
        if self.mts:
            K.kick(st.velocities, self._f_outer, st.masses, 0.5 * big_h)
            self._acc_long = (self._f_outer / st.masses[:, None] if self.options.outer_contact_phase
                              else self._zero_acc)
        h = big_h / k
        for step in range(k):
            last = step == k - 1 and not self.mts
            self._inner_step(h, acc_out, timing, step * h, big_h, overlap if last else None)
        if self.mts:
            t1 = _walltime.perf_counter()
            self._coulomb_energy, f = self._ewald(overlap)
            f_outer = f - self._f_inner
            if self.options.outer_contact_rate:
                # backward-difference rate of the long part, for the next contacts (the
                # previous F_l is valid from the first step on: _compute_forces_initial)
                self._rate_long = (f_outer - self._f_outer) / (big_h * st.masses[:, None])
            self._f_outer = f_outer
            K.kick(st.velocities, self._f_outer, st.masses, 0.5 * big_h)
            K.add_in_place(st.velocities, self._kink_long)
            self._kink_long[:] = 0.0
            timing[0] += _walltime.perf_counter() - t1

    def advance(self, until: float | None = None, max_collisions: int | None = None,
                wall_deadline: float | None = None) -> Chunk:
        """Integrate to the absolute time ``until`` (≥ current time) in equal outer steps no
        longer than the rule's (or the fixed) step, or, with only ``max_collisions``, outer
        step by outer step until at least that many collisions happened (the clock then ends
        at an outer-step end).  ``wall_deadline`` (a ``time.perf_counter()`` value): stop
        early at the first outer-step end after it (``diagnostics["wall_stopped"]``).
        Returns the chunk's :class:`~chargedgas.dynamics.base.Chunk`."""
        st = self.state
        if until is None and max_collisions is None:
            raise ValueError("advance needs a target time `until` and/or `max_collisions`")
        if max_collisions is not None:
            from chargedgas import validation

            max_collisions = validation.integer("max_collisions", max_collisions, lo=1)
        deadline = math.inf if wall_deadline is None else float(wall_deadline)
        if until is None:
            return self._advance_collisions(max_collisions, deadline=deadline)
        until = float(until)
        if not math.isfinite(until):
            raise ValueError(f"until must be finite, got {until}")
        if until < st.time - 1e-12:
            raise ValueError(f"until = {until} is earlier than the current time {st.time}")
        if max_collisions is not None:
            return self._advance_collisions(max_collisions, until, deadline)
        return self._advance_to(until, deadline)

    def _advance_collisions(self, budget: int, until: float = math.inf,
                            deadline: float = math.inf) -> Chunk:
        """Outer steps of the rule's length until ``budget`` collisions or ``until``."""
        done = None
        while True:
            target = min(until, self.state.time + self.next_outer_step())
            c = self._advance_to(target)
            done = c if done is None else _merge(done, c)
            if done.collisions >= budget or self.state.time >= until - 1e-12:
                return done
            if _walltime.perf_counter() > deadline:
                done.diagnostics["wall_stopped"] = True
                return done

    def _outer_ratio_now(self) -> int:
        if not self.mts:
            return 1
        st = self.state
        return self.outer_ratio or mts_ratio(st.packing_fraction, self.time_step,
                                             st.number_density, self.charge)

    def _advance_to(self, until: float, deadline: float = math.inf) -> Chunk:
        st = self.state
        wall0 = _walltime.perf_counter()
        self.time_step = self._rule_time_step()
        k = self._outer_ratio_now()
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
        hist_typed = np.zeros((K.N_PAIR_TYPES, N_HIST))
        thermo_work = 0.0
        start = st.time
        rebuilds0 = self.list_rebuilds
        wall_stopped = False
        histogram_done = [False]

        def contact_histogram():
            # the step-end positions and lists (nothing after the step's last Ewald call
            # moves a particle or rebuilds a list; the thermostat changes velocities only)
            K.contact_histogram_typed(st.positions, st.charges, self.box, self._nbr_start,
                                      self._nbr_idx, self.sigma, HIST_DR * self.sigma,
                                      hist_typed)
            histogram_done[0] = True

        for s in range(n_outer):
            histogram_done[0] = False
            # the histogram runs inside the step's last Ewald call, while that call waits
            # for its real-space helper thread (or after the step if it made none)
            self._outer_step(big_h, k, acc_out, timing, contact_histogram)
            if not histogram_done[0]:
                contact_histogram()
            if s == n_outer - 1:
                st.time = until  # no round-off drift of the clock across chunks
            if self._thermostat is not None:
                thermo_work += self._thermostat.apply(st.velocities, st.masses, big_h)
            times[s] = st.time
            kin[s] = st.kinetic_energy
            cou[s] = self._coulomb_energy
            temp[s] = st.temperature
            if s < n_outer - 1 and _walltime.perf_counter() > deadline:
                # the caller's wall cap: stop at this outer-step end
                wall_stopped = True
                n_outer = s + 1
                times, kin, cou, temp = times[:n_outer], kin[:n_outer], cou[:n_outer], \
                    temp[:n_outer]
                break
        # integer counts summed in float64: the total equals the untyped histogram exactly
        hist = hist_typed.sum(axis=0)
        ncoll = int(acc_out[K.ACC_COLLISIONS])
        self.total_collisions += ncoll
        # equal masses (checked): μ = m/2, so Σ u² = 4 Σ μu²/2 / m
        return Chunk(
            start_time=start,
            end_time=st.time,
            collisions=ncoll,
            tc_elastic_collisions=int(acc_out[K.ACC_TC_ELASTIC]),
            dissipated_energy=float(acc_out[K.ACC_DISSIPATED]),
            virial=float(acc_out[K.ACC_VIRIAL]),
            normal_velocity_sq=4.0 * float(acc_out[K.ACC_IMPACT]) / self._mass,
            times=times,
            temperature=temp,
            kinetic=kin,
            coulomb=cou,
            wall_seconds=_walltime.perf_counter() - wall0,
            thermostat_work=thermo_work,
            histogram=hist,
            histogram_dr=HIST_DR * self.sigma,
            histogram_samples=n_outer,
            diagnostics=dict(
                steps=n_outer * k, outer_steps=n_outer, list_rebuilds=self.list_rebuilds
                - rebuilds0, force_seconds=float(timing[0]), stream_seconds=float(timing[1]),
                time_step=big_h / k if n_outer else self.time_step, mts_ratio=k,
                impact=float(acc_out[K.ACC_IMPACT]), wall_stopped=wall_stopped),
            pair_sums=tuple(float(x) for x in acc_out[K.ACC_TYPED:]),
            pair_histogram=tuple(tuple(float(x) for x in row) for row in hist_typed),
        )


def _merge(a: Chunk, b: Chunk) -> Chunk:
    """One chunk covering ``a`` then ``b`` (sums of the accumulators, joined samples)."""
    hist = a.histogram + b.histogram
    diag = {k: a.diagnostics.get(k, 0) + b.diagnostics.get(k, 0)
            for k in ("steps", "outer_steps", "list_rebuilds", "force_seconds",
                      "stream_seconds", "impact")}
    diag.update(time_step=b.diagnostics.get("time_step"), mts_ratio=b.diagnostics.get("mts_ratio"))
    return Chunk(
        start_time=a.start_time, end_time=b.end_time, collisions=a.collisions + b.collisions,
        tc_elastic_collisions=a.tc_elastic_collisions + b.tc_elastic_collisions,
        dissipated_energy=a.dissipated_energy + b.dissipated_energy,
        virial=a.virial + b.virial, normal_velocity_sq=a.normal_velocity_sq
        + b.normal_velocity_sq, times=np.concatenate([a.times, b.times]),
        temperature=np.concatenate([a.temperature, b.temperature]),
        kinetic=np.concatenate([a.kinetic, b.kinetic]),
        coulomb=np.concatenate([a.coulomb, b.coulomb]),
        wall_seconds=a.wall_seconds + b.wall_seconds,
        thermostat_work=a.thermostat_work + b.thermostat_work, histogram=hist,
        histogram_dr=a.histogram_dr, histogram_samples=a.histogram_samples
        + b.histogram_samples, diagnostics=diag,
        pair_sums=_sum_tuples(a.pair_sums, b.pair_sums),
        pair_histogram=(tuple(_sum_tuples(x, y) for x, y in zip(a.pair_histogram,
                                                                  b.pair_histogram,
                                                                  strict=True))
                        if a.pair_histogram and b.pair_histogram else ()))


def _sum_tuples(a: tuple, b: tuple) -> tuple:
    """Element-wise a + b of two tuples of floats (empty if either is empty)."""
    if not a or not b:
        return ()
    return tuple(x + y for x, y in zip(a, b, strict=True))
