"""The Ewald object: validated input, tuned parameters, cached work arrays.

Total energy of point charges q_i in a periodic cube of side L with a uniform neutralising
background (one-component plasma) and tin-foil boundary conditions (Gaussian units):

    E = E_real + E_rec + E_self + E_bg,
    E_self = −(α/√π) Σ q_i²,      E_bg = −π Q² / (2 V α²),   Q = Σ q_i,

E_real and E_rec as in ``realspace`` and ``classic``/``spme``.  E is independent of α; the
background term vanishes for neutral systems and does not change the forces.
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import threading
from collections.abc import Callable

import numba
import numpy as np

from chargedgas.ewald import tuning
from chargedgas.ewald.classic import classic_reciprocal, half_space_kvectors, kspace_coefficients
from chargedgas.ewald.realspace import N_CHUNKS, real_space
from chargedgas.ewald.spme import SPMEReciprocal
from chargedgas.ewald.tuning import EwaldParameters
from chargedgas.helper_thread import helper_pool

METHODS = ("auto", "classic", "spme")
ACCURACY_RANGE = (1e-12, 1e-1)


def _check_box(box_length) -> float:
    try:
        L = float(box_length)
    except (TypeError, ValueError):
        raise ValueError(
            f"box_length must be a positive finite number, got {box_length!r}") from None
    if not (math.isfinite(L) and L > 0.0):
        raise ValueError(f"box_length must be a positive finite number, got {box_length!r}")
    return L


def _check_accuracy(accuracy) -> float:
    a = float(accuracy)
    if not (ACCURACY_RANGE[0] <= a <= ACCURACY_RANGE[1]):
        raise ValueError(
            f"accuracy (relative RMS force error) must lie in [{ACCURACY_RANGE[0]:g}, "
            f"{ACCURACY_RANGE[1]:g}], got {accuracy!r}")
    return a


def _check_charges(charges, n_expected=None) -> np.ndarray:
    q = np.ascontiguousarray(np.asarray(charges, dtype=np.float64))
    if q.ndim != 1:
        raise ValueError(f"charges must be a 1-D array of length N, got shape {q.shape}")
    if q.shape[0] == 0:
        raise ValueError("empty system: at least one charged particle is required")
    if n_expected is not None and q.shape[0] != n_expected:
        raise ValueError(
            f"charges has length {q.shape[0]} but positions has {n_expected} rows; "
            "they must match")
    if not np.all(np.isfinite(q)):
        raise ValueError("charges must be finite (found NaN or inf)")
    return q


@numba.njit(cache=True)
def _inside_box(x, box_length):
    """True if every coordinate is finite and in [0, L) (+0.0, not −0.0, at the lower end):
    then ``np.mod(x, L)`` would return x unchanged and the copy can be skipped."""
    for i in range(x.shape[0]):
        for k in range(3):
            v = x[i, k]
            if not (v > 0.0 and v < box_length):
                if not (v == 0.0 and math.copysign(1.0, v) > 0.0):
                    return False
    return True


@numba.njit(cache=True, inline="always")
def _pairwise_block(a, lo, n):
    """Σ a[lo:lo+n], n ≤ 128, as NumPy sums a block (8 interleaved partial sums)."""
    if n < 8:
        res = -0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0 = a[lo]
    r1 = a[lo + 1]
    r2 = a[lo + 2]
    r3 = a[lo + 3]
    r4 = a[lo + 4]
    r5 = a[lo + 5]
    r6 = a[lo + 6]
    r7 = a[lo + 7]
    i = 8
    stop = n - n % 8
    while i < stop:
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@numba.njit(cache=True)
def _pairwise_sum(a, lo, n):
    """Σ a[lo:lo+n] in NumPy's pairwise order (``np.add.reduce`` of a contiguous float64
    array: blocks of ≤ 128 in 8 interleaved partial sums; longer runs split in two at
    n2 = ⌊n/2⌋ rounded down to a multiple of 8 and the halves' sums added), so the result is
    bitwise NumPy's (checked in tests/test_ewald.py).  The split tree is walked with an
    explicit stack (no recursion in a cached kernel)."""
    t_lo = np.empty(128, np.int64)
    t_n = np.empty(128, np.int64)
    t_stage = np.empty(128, np.int64)
    vals = np.empty(128)
    nv = 0
    t_lo[0] = lo
    t_n[0] = n
    t_stage[0] = 0
    top = 1
    while top > 0:
        top -= 1
        lo_ = t_lo[top]
        n_ = t_n[top]
        if n_ <= 128:
            vals[nv] = _pairwise_block(a, lo_, n_)
            nv += 1
        elif t_stage[top] == 0:
            n2 = n_ // 2
            n2 -= n2 % 8
            t_stage[top] = 1  # revisited after both halves: add them
            top += 1
            t_lo[top] = lo_ + n2
            t_n[top] = n_ - n2
            t_stage[top] = 0
            top += 1
            t_lo[top] = lo_
            t_n[top] = n2
            t_stage[top] = 0
            top += 1
        else:
            nv -= 1
            vals[nv - 1] = vals[nv - 1] + vals[nv]
    return vals[0]


@numba.njit(cache=True)
def _total_forces(f_real, f_rec, remove_mean, out, work):
    """out = F_real + (F_rec − ⟨F_rec⟩) (the mean only if ``remove_mean``); returns the RMS
    force sqrt(⟨|F_i|²⟩), in one pass and in NumPy's arithmetic order (column sums in row
    order; |F|² = (F_x² + F_y²) + F_z²; the mean of |F|² by ``_pairwise_sum``), so forces
    and RMS are bitwise those of ``f_rec - f_rec.mean(axis=0)``, ``f_real + f_rec`` and
    ``np.sqrt((F**2).sum(axis=1).mean())``."""
    n = f_real.shape[0]
    m0 = 0.0
    m1 = 0.0
    m2 = 0.0
    if remove_mean:
        s0 = f_rec[0, 0]
        s1 = f_rec[0, 1]
        s2 = f_rec[0, 2]
        for i in range(1, n):
            s0 += f_rec[i, 0]
            s1 += f_rec[i, 1]
            s2 += f_rec[i, 2]
        m0 = s0 / n
        m1 = s1 / n
        m2 = s2 / n
    for i in range(n):
        a = f_real[i, 0] + (f_rec[i, 0] - m0)
        b = f_real[i, 1] + (f_rec[i, 1] - m1)
        c = f_real[i, 2] + (f_rec[i, 2] - m2)
        out[i, 0] = a
        out[i, 1] = b
        out[i, 2] = c
        work[i] = (a * a + b * b) + c * c
    return math.sqrt(_pairwise_sum(work, 0, n) / n)


#: ``threads=None`` uses numba's thread count from this N on, one thread below: a call of
#: N < 1000 takes ≲ 2 ms, where a second thread gains ≤ 30 % on an idle machine but a parallel
#: region can wait a whole time slice for a core another process holds (a 2-particle test:
#: 1 s on one thread, 45 s on two under load)
PARALLEL_MIN_N = 1000

def _threadsafe_layer() -> bool:
    """True once numba's threading layer is known to allow parallel kernels launched from two
    Python threads at once (omp, tbb; not workqueue).  Unknown before the first parallel
    kernel has run: then False, and that call runs its parts one after the other."""
    try:
        return numba.threading_layer() in ("omp", "tbb")
    except ValueError:  # no parallel kernel has run yet in this process
        return False


def _real_space_on(threads, x, q, box_length, alpha, r_cut, forces, work, share=None):
    """``real_space`` with ``threads`` numba threads (numba's count is per Python thread);
    then, with ``share`` (a :class:`_SharedGather`), a hand in the SPME gather."""
    numba.set_num_threads(threads)
    result = real_space(x, q, box_length, alpha, r_cut, forces, work)
    if share is not None:
        share.work()
    return result


class _SharedGather:
    """The SPME gather of one call, handed out in blocks of mesh-order slots to the calling
    thread and the real-space helper, whichever is free: the helper joins when its real-space
    sum is done, instead of idling while the calling thread gathers alone.  Blocks shrink
    (a quarter of what is left, at least ``min_block``), so the two finish within one small
    block of each other.  Each particle's force and energy share do not depend on the split
    (``SPMEReciprocal.gather_slots``): the result is bitwise that of one call."""

    def __init__(self, spme: SPMEReciprocal, forces: np.ndarray, min_block: int = 256):
        self._spme = spme
        self._forces = forces
        self._min_block = min_block
        self._lock = threading.Lock()
        self._ready = threading.Event()
        self._cancelled = False
        self._next = 0
        self._n = 0

    def open(self) -> None:
        """The mesh potential is staged: blocks may be gathered from now on."""
        self._n = self._spme.n_slots
        self._ready.set()

    def close(self) -> None:
        """Release a helper still waiting if the call failed before :meth:`open`."""
        if not self._ready.is_set():
            self._cancelled = True
            self._ready.set()

    def _claim(self):
        with self._lock:
            lo = self._next
            if lo >= self._n:
                return None
            hi = min(self._n, lo + max(self._min_block, (self._n - lo) // 4))
            self._next = hi
        return lo, hi

    def work(self) -> None:
        """Gather blocks until none is left (after waiting for :meth:`open`)."""
        self._ready.wait()
        if self._cancelled:
            return
        while (block := self._claim()) is not None:
            self._spme.gather_slots(block[0], block[1], self._forces)


def _check_positions(positions, box_length: float) -> np.ndarray:
    x = np.asarray(positions, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"positions must have shape (N, 3), got {x.shape}")
    if x.shape[0] == 0:
        raise ValueError("empty system: at least one charged particle is required")
    if x.flags.c_contiguous and _inside_box(x, box_length):
        return x  # what np.mod below would return, without the copy
    if not np.all(np.isfinite(x)):
        raise ValueError("positions must be finite (found NaN or inf)")
    # wrap into [0, L); np.mod can return L for tiny negative inputs
    x = np.mod(x, box_length)
    x[x >= box_length] = 0.0
    return np.ascontiguousarray(x)


class Ewald:
    """Ewald summation in a periodic cube, tuned once and called every time step.

    Parameters
    ----------
    box_length : side L of the cube (units of d).
    charges : per-particle charges (sets N and is used when ``energy_forces`` gets none).
    n_particles : N, if ``charges`` is not given now.
    accuracy : requested relative RMS force error ε = RMS|F − F_ref| / RMS|F_ref|, in
        [1e-12, 1e-1].
    method : "classic", "spme" or "auto" (cheapest by the cost model).
    alpha, r_cut, k_max, mesh, order : override any tuned parameter; the rest are tuned
        around them.
    closest_approach : smallest pair distance d in the system (hard-sphere diameter), used
        in the RMS-force estimate that converts ε into an absolute error.
    force_scale : the true RMS force, if known (e.g. strongly coupled systems); by default
        the uncorrelated-gas estimate sqrt((Q₂/N) 4π Q₂/(V d)) times the packing factor
        sqrt(S_CS(0)) (``tuning.packing_factor``).  ``calibrate(positions)`` replaces it
        by the RMS force measured on a configuration.
    temperature : T (k_B = 1) of a (near-)equilibrium one-component plasma; combines the
        packing estimate with the equilibrium value sqrt(4π T Q²/(N V)), which is the
        right scale at strong coupling (``tuning.ocp_force_scale``).  Ignored if
        ``force_scale`` is given or the system is neutral.
    adaptive : (default True) after every call, compare the estimated error with the RMS
        force just computed; if it left [SAFETY/4, 1] × accuracy, re-tune (≈ 0.2 s) with that
        RMS force for the following calls (counted in ``n_retunes``; overridden parameters
        stay fixed).  Keeps the accuracy contract when the force scale drifts (cooling,
        growing Coulomb correlations); the call that detects the drift still used the old
        parameters.  False: parameters never change after construction/``calibrate``.
    threads : numba threads and scipy.fft workers (default: ``numba.get_num_threads()`` at
        each call for N ≥ ``PARALLEL_MIN_N``, 1 below; :meth:`call_threads`).  With SPME and
        ≥ 2 threads the real-space part runs on a helper thread (⌊threads/2⌋ numba threads)
        while the mesh part runs on the others; the results do not depend on the thread
        count (bitwise).

    The energy/forces follow the module docstring; ``parameters`` holds α, r_cut, k_max or
    (mesh, order) and the estimated errors.  The real-space part includes every pair with
    |r_ij + nL| < r_cut screened by erfc(α r); ``alpha`` and ``r_cut`` tell a caller which.
    """

    def __init__(self, box_length: float, charges=None, *, n_particles: int | None = None,
                 accuracy: float = 1e-5, method: str = "auto", alpha: float | None = None,
                 r_cut: float | None = None, k_max: int | None = None, mesh: int | None = None,
                 order: int | None = None, closest_approach: float = 1.0,
                 force_scale: float | None = None, temperature: float | None = None,
                 adaptive: bool = True, threads: int | None = None):
        self.box_length = _check_box(box_length)
        self.accuracy = _check_accuracy(accuracy)
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}")
        if charges is not None:
            self.charges = _check_charges(charges)
            n = self.charges.shape[0]
            if n_particles is not None and int(n_particles) != n:
                raise ValueError(
                    f"n_particles={n_particles} does not match len(charges)={n}")
        else:
            self.charges = None
            if n_particles is None or int(n_particles) < 1:
                raise ValueError("give charges or n_particles ≥ 1 (empty systems are not allowed)")
            n = int(n_particles)
        self.n_particles = n
        if not (math.isfinite(closest_approach) and closest_approach > 0):
            raise ValueError(f"closest_approach must be positive, got {closest_approach!r}")
        self._check_overrides(alpha, r_cut, k_max, mesh, order, method)
        if threads is not None and int(threads) < 1:
            raise ValueError(f"threads must be ≥ 1, got {threads!r}")
        self.threads = None if threads is None else int(threads)
        volume = self.box_length**3
        # relative estimates are charge independent; the absolute scale needs Q₂ (1 if absent)
        q2 = float(np.sum(self.charges**2)) if self.charges is not None else float(n)
        gas = tuning.gas_force_scale(q2, n, volume, closest_approach) if q2 > 0 else 1.0
        if force_scale is not None:
            if not (math.isfinite(force_scale) and force_scale > 0):
                raise ValueError(f"force_scale must be positive, got {force_scale!r}")
            scale = float(force_scale)
        else:
            scale = gas * tuning.packing_factor(n, volume, closest_approach)
            if temperature is not None:
                if self.charges is None:
                    raise ValueError("temperature needs the charges (the equilibrium force "
                                     "scale depends on Q = Σq)")
                if not (math.isfinite(temperature) and temperature > 0):
                    raise ValueError(f"temperature must be positive and finite, got "
                                     f"{temperature!r}")
                qsum = float(np.sum(self.charges)) if self.charges is not None else float(n)
                scale = tuning.combined_force_scale(
                    scale, tuning.ocp_force_scale(float(temperature), qsum, n, volume))
        self.temperature = None if temperature is None else float(temperature)
        ratio = gas / scale
        if self.charges is not None and q2 > 0:
            self_weight = volume * float(np.sum(self.charges**4)) / q2**2
        else:
            self_weight = volume / n
        self._gas_scale = gas
        self._tune_args = dict(
            box_length=self.box_length, n_particles=n, accuracy=self.accuracy, method=method,
            closest_approach=closest_approach, alpha=alpha, r_cut=r_cut, k_max=k_max,
            mesh=mesh, order=order, self_weight=self_weight)
        self._params = tuning.tune(**self._tune_args, force_scale_ratio=ratio,
                                   force_scale=scale)
        self._setup()
        self.last_components: dict[str, float] = {}
        self.last_force_rms: float | None = None
        self.adaptive = bool(adaptive)
        self.n_retunes = 0

    def calibrate(self, positions, charges=None, margin: float = 1.0) -> Ewald:
        """Re-tune with the RMS force measured on this configuration; returns ``self``.

        The a-priori force scale (uncorrelated gas) overestimates the RMS force of dense or
        strongly coupled systems (hard-sphere packing makes neighbour forces cancel: measured
        F_rms/F_gas ≈ 0.35 at ν = 0.3, 0.65 at ν = 0.1), which would make the relative error
        larger than requested.  Calibrating sets ``force_scale`` = measured RMS/``margin``.
        Call it once on a representative configuration (e.g. the initial state).
        """
        self.energy_forces(positions, charges)
        self._retune_to(self.last_force_rms / float(margin))
        return self

    def _retune_to(self, scale: float) -> bool:
        """Re-tune for RMS force ``scale``; False (and no change) for F_rms ≈ 0."""
        # a (near-)perfect crystal has F_rms ≈ 0: a relative force error means nothing there
        if not (math.isfinite(scale) and scale > 1e-6 * self._gas_scale):
            return False
        self._params = tuning.tune(**self._tune_args, force_scale_ratio=self._gas_scale / scale,
                                   force_scale=scale)
        self._setup()
        return True

    @property
    def achieved_error_estimate(self) -> float | None:
        """Estimated relative error w.r.t. the RMS force of the last evaluated configuration."""
        if self.last_force_rms is None or self.last_force_rms == 0.0:
            return None
        return self._params.estimated_error * self._params.force_scale / self.last_force_rms

    @staticmethod
    def _check_overrides(alpha, r_cut, k_max, mesh, order, method):
        for name, v in (("alpha", alpha), ("r_cut", r_cut)):
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive finite number, got {v!r}")
        if k_max is not None and not (1 <= int(k_max) <= tuning.MAX_KMAX):
            raise ValueError(f"k_max must be an integer in [1, {tuning.MAX_KMAX}], got {k_max!r}")
        if mesh is not None and not (4 <= int(mesh) <= 512):
            # 512³ doubles are 1 GB already
            raise ValueError(f"mesh must be an integer in [4, 512], got {mesh!r}")
        if order is not None and not (3 <= int(order) <= tuning.MAX_ORDER):
            raise ValueError(f"order must be an integer in [3, {tuning.MAX_ORDER}], got {order!r}")
        if method == "classic" and (mesh is not None or order is not None):
            raise ValueError("mesh/order apply to method='spme' only")
        if method == "spme" and k_max is not None:
            raise ValueError("k_max applies to method='classic' only")
        if k_max is not None and (mesh is not None or order is not None):
            raise ValueError("give k_max (classic) or mesh/order (spme), not both")

    def _setup(self):
        p = self._params
        if p.method == "classic":
            self._mvec = half_space_kvectors(p.k_max)
            self._coef = kspace_coefficients(self._mvec, self.box_length, p.alpha)
            self._spme = None
        else:
            self._spme = SPMEReciprocal(self.box_length, p.alpha, p.mesh, p.order)
        self._f_real = np.zeros((self.n_particles, 3))
        self._work = np.empty((N_CHUNKS, self.n_particles, 3))
        self._f_rec = np.zeros((self.n_particles, 3))
        self._rms_work = np.empty(self.n_particles)

    # ----------------------------------------------------------------- properties
    @property
    def parameters(self) -> EwaldParameters:
        """α, r_cut, k_max or (mesh, order), method and the estimated relative errors."""
        return self._params

    @property
    def alpha(self) -> float:
        """Splitting parameter α (1/d): real space carries erfc(α r)/r."""
        return self._params.alpha

    @property
    def r_cut(self) -> float:
        """Real-space cutoff (d)."""
        return self._params.r_cut

    @property
    def estimated_error(self) -> float:
        """Estimated relative RMS force error (Kolafa–Perram / Deserno–Holm)."""
        return self._params.estimated_error

    def metadata(self) -> dict:
        """Parameters plus the package version, for result files."""
        from chargedgas import __version__

        out = self._params.as_dict()
        out.update(box_length=self.box_length, n_particles=self.n_particles,
                   temperature=self.temperature, adaptive=self.adaptive,
                   n_retunes=self.n_retunes, version=__version__)
        return out

    def tuning_state(self) -> dict:
        """The force scale the current parameters were tuned for, the last RMS force and the
        retune count (JSON-serialisable; :meth:`restore_tuning` inverts it)."""
        return {"force_scale": float(self._params.force_scale),
                "last_force_rms": self.last_force_rms, "n_retunes": self.n_retunes}

    def restore_tuning(self, state: dict) -> None:
        """Re-tune for the saved force scale (tuning is deterministic, so the parameters are
        those of the saved object) and restore the adaptive bookkeeping."""
        scale = float(state["force_scale"])
        if scale != self._params.force_scale:
            self._retune_to(scale)
        self.last_force_rms = state["last_force_rms"]
        self.n_retunes = int(state["n_retunes"])

    def with_parameters(self, **overrides) -> Ewald:
        """A new Ewald with some parameters overridden (the others re-tuned)."""
        kw = dict(accuracy=self.accuracy, method=self._params.method,
                  closest_approach=self._params.closest_approach, threads=self.threads,
                  temperature=self.temperature, adaptive=self.adaptive)
        kw.update(overrides)
        return Ewald(self.box_length, self.charges, n_particles=self.n_particles, **kw)

    def __repr__(self) -> str:
        p = self._params
        mesh = f"k_max={p.k_max}" if p.method == "classic" else f"mesh={p.mesh}, order={p.order}"
        return (f"Ewald(box_length={self.box_length!r}, n_particles={self.n_particles}, "
                f"accuracy={self.accuracy:g}, method={p.method!r}, alpha={p.alpha:.6g}, "
                f"r_cut={p.r_cut:.6g}, {mesh})")

    # ----------------------------------------------------------------- evaluation
    def call_threads(self) -> int:
        """Threads of the next call: ``threads`` if given, else numba's current count for
        N ≥ ``PARALLEL_MIN_N`` and 1 below; at most NUMBA_NUM_THREADS."""
        if self.threads is not None:
            threads = self.threads
        elif self.n_particles >= PARALLEL_MIN_N:
            threads = numba.get_num_threads()
        else:
            threads = 1
        return min(threads, numba.config.NUMBA_NUM_THREADS)

    def energy_forces(self, positions, charges=None, *,
                      overlap: Callable[[], object] | None = None) -> tuple[float, np.ndarray]:
        """Total energy (q²/d) and forces (N, 3) (q²/d²) of the configuration.

        ``overlap``: optional work of the caller's, independent of this sum, called once on
        the calling thread: with the real-space part on the helper thread, after the mesh
        part while the helper finishes real space (time this thread would otherwise spend
        gathering alone); otherwise after the sum.  Its result is discarded; an exception
        from it propagates once the helper has finished.
        """
        x = _check_positions(positions, self.box_length)
        if x.shape[0] != self.n_particles:
            raise ValueError(
                f"positions has {x.shape[0]} rows but this Ewald was set up for "
                f"{self.n_particles} particles")
        if charges is None:
            if self.charges is None:
                raise ValueError("no charges: pass charges here or to the constructor")
            q = self.charges
        else:
            q = _check_charges(charges, self.n_particles)
        threads = self.call_threads()
        prev = numba.get_num_threads()
        p = self._params
        if threads >= 2 and p.method == "spme" and _threadsafe_layer():
            # real space and the SPME mesh part are independent: real space runs on a helper
            # thread (⌊T/2⌋ numba threads) while the mesh part runs here on the rest, because
            # the mesh part (FFTs, the K³ passes) scales poorly over threads; the gather, last,
            # is shared with the helper once its real space is done; every kernel is
            # thread-count and split independent, so the sums are bitwise those of one thread
            n_real = threads // 2
            share = _SharedGather(self._spme, self._f_rec)
            fut = helper_pool().submit(_real_space_on, n_real, x, q, self.box_length, p.alpha,
                                       p.r_cut, self._f_real, self._work, share)
            n_rec = threads - n_real
            if n_rec != prev:
                numba.set_num_threads(n_rec)
            try:
                self._spme.mesh_potential(x, q, workers=n_rec)
                share.open()
                if overlap is not None:
                    # before this thread's share of the gather: the helper, still in real
                    # space, then takes its part of the gather when it is free
                    overlap()
                share.work()
            finally:
                share.close()
                cf.wait([fut])  # the helper writes self._f_real, self._f_rec: never leave it
                if n_rec != prev:
                    numba.set_num_threads(prev)
            e_real, min_r2 = fut.result()
            e_rec = self._spme.energy()
        else:
            if threads != prev:
                numba.set_num_threads(threads)
            try:
                e_real, min_r2 = real_space(x, q, self.box_length, p.alpha, p.r_cut,
                                            self._f_real, self._work)
                if p.method == "classic":
                    e_rec = classic_reciprocal(x, q, self.box_length, self._mvec, self._coef,
                                               p.k_max, self._f_rec)
                else:
                    e_rec = self._spme(x, q, self._f_rec, workers=threads)
            finally:
                if threads != prev:
                    numba.set_num_threads(prev)
            if overlap is not None:
                overlap()
        if min_r2 == 0.0:
            raise ValueError("two particles coincide (zero separation): Coulomb energy is "
                             "infinite")
        q2 = float((q * q).sum())
        qsum = float(q.sum())
        volume = self.box_length**3
        e_self = -p.alpha / math.sqrt(math.pi) * q2
        e_bg = -math.pi * qsum * qsum / (2.0 * volume * p.alpha**2)
        self.last_components = {"real": float(e_real), "reciprocal": float(e_rec),
                                "self": e_self, "background": e_bg}
        energy = float(e_real) + float(e_rec) + e_self + e_bg
        # F_real + F_rec and the RMS force; with SPME the mean reciprocal force is removed
        # first (exact forces sum to zero; analytic differentiation leaves a small net force)
        forces = np.empty((self.n_particles, 3))
        self.last_force_rms = float(_total_forces(self._f_real, self._f_rec,
                                                  p.method != "classic", forces, self._rms_work))
        if self.adaptive:
            est = self.achieved_error_estimate
            # re-tune for the next call when the force scale has drifted: the estimate left
            # [SAFETY/4, 1] × accuracy (1/SAFETY above or 4× below the tuning point)
            if est is not None and not (tuning.SAFETY / 4 <= est / self.accuracy <= 1.0):
                if self._retune_to(self.last_force_rms):
                    self.n_retunes += 1
        return energy, forces

    def forces(self, positions, charges=None) -> np.ndarray:
        """Forces (N, 3) only."""
        return self.energy_forces(positions, charges)[1]

    def energy(self, positions, charges=None) -> float:
        """Total energy only."""
        return self.energy_forces(positions, charges)[0]


def energy_forces(positions, charges, box_length: float, accuracy: float = 1e-5,
                  method: str = "auto", calibrate: bool = True,
                  **overrides) -> tuple[float, np.ndarray]:
    """One-shot Ewald energy and forces; see ``Ewald`` for the parameters.

    With ``calibrate`` (default) the parameters are re-tuned to the measured RMS force of
    this configuration (``Ewald.calibrate``), so the relative RMS force error refers to it.
    Builds and tunes an ``Ewald`` each call: in a time loop keep an ``Ewald`` instead.
    """
    L = _check_box(box_length)
    x = np.asarray(positions, dtype=np.float64)
    q = _check_charges(charges, x.shape[0] if x.ndim == 2 else None)
    ew = Ewald(L, q, accuracy=accuracy, method=method, **overrides)
    if calibrate and "force_scale" not in overrides:
        ew.calibrate(x)
    return ew.energy_forces(x)


__all__ = ["Ewald", "EwaldParameters", "energy_forces"]
