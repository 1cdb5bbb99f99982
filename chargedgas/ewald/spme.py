"""Smooth particle-mesh Ewald (Essmann et al., J. Chem. Phys. 103, 8577 (1995)).

Scaled coordinates u_i = K r_i / L on a K³ mesh; cardinal B-spline of order p, M_p, with
M_1 = 1 on [0, 1) and M_n(x) = [x M_{n−1}(x) + (n−x) M_{n−1}(x−1)]/(n−1), M_n' (x) =
M_{n−1}(x) − M_{n−1}(x−1).  Charge mesh (periodic)

    Q(k) = Σ_i q_i Π_d M_p(u_id − k_d − n_d K).

With m the integer wave vector (m_d in (−K/2, K/2]), |m/L|² = m²/L² and

    B(m) = Π_d |b_d(m_d)|²,   |b(m)|² = 1 / |Σ_{k=0}^{p−2} M_p(k+1) exp(2πi m k / K)|²,
    G(m) = B(m) exp(−π² m²/(α² L²)) / (π V m²/L²),   G(0) = 0,

    E_rec = ½ Σ_m G(m) |Q̂(m)|² = ½ Σ_k Q(k) φ(k),   φ = K³ · IFFT[G · FFT(Q)],
    F_i = −Σ_k φ(k) ∂Q(k)/∂r_i   (analytic differentiation of the B-splines, factor K/L).

For odd p the sum in |b(m)|² vanishes at m = K/2; there |b|² is replaced by the mean of its
neighbours (as in Essmann et al.).  Analytic differentiation does not conserve momentum
exactly; the caller removes the mean force (exact result: Σ F = 0), which can only lower the
RMS error.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.fft
from numba import njit, prange

from chargedgas.ewald._spme_kernels import BSPLINE, GATHER, SPREAD


@njit(cache=True)
def bspline_weights(w, order, c, dc):
    """c[j] = M_p(w + j), dc[j] = M_p'(w + j) for j = 0..p−1, 0 ≤ w < 1 (p = order ≥ 2)."""
    c[0] = 1.0
    for j in range(1, order):
        c[j] = 0.0
    for n in range(2, order):
        # one division per level, not per weight (divisions dominate this function)
        inv = 1.0 / (n - 1)
        for j in range(n - 1, 0, -1):
            c[j] = ((w + j) * c[j] + (n - w - j) * c[j - 1]) * inv
        c[0] = w * c[0] * inv
    dc[0] = c[0]
    for j in range(1, order):
        dc[j] = c[j] - c[j - 1]
    inv = 1.0 / (order - 1)
    for j in range(order - 1, 0, -1):
        c[j] = ((w + j) * c[j] + (order - w - j) * c[j - 1]) * inv
    c[0] = w * c[0] * inv


@njit(cache=True, nogil=True)
def mesh_order(positions, box_length, mesh):
    """(perm, row_start): particles sorted by mesh column (⌊u_x⌋, ⌊u_y⌋), counting sort.

    ``perm[row_start[r]:row_start[r+1]]`` are the particles with ⌊u_x⌋ = r.  Spreading and
    gathering in this order touch the mesh locally (cache) and let the spread run in
    parallel over slabs of rows.
    """
    n = positions.shape[0]
    scale = mesh / box_length
    nb = mesh * mesh
    key = np.empty(n, np.int64)
    start = np.zeros(nb + 1, np.int64)
    for i in range(n):
        a = min(int(positions[i, 0] * scale), mesh - 1)
        b = min(int(positions[i, 1] * scale), mesh - 1)
        key[i] = a * mesh + b
        start[key[i] + 1] += 1
    for c in range(nb):
        start[c + 1] += start[c]
    row_start = np.empty(mesh + 1, np.int64)
    for r in range(mesh + 1):
        row_start[r] = start[r * mesh]
    perm = np.empty(n, np.int64)
    for i in range(n):
        perm[start[key[i]]] = i
        start[key[i]] += 1
    return perm, row_start


def spread_blocks(mesh: int, order: int) -> int:
    """Number of x-slabs for the parallel spread: even, each at least ``order`` rows wide.

    A particle in row r writes rows r−p+1 … r, i.e. into its own slab and the tail of the
    previous one, so all even slabs can be filled at once, then all odd ones.  The count
    depends only on (K, p), so the summation order, hence the result, does not depend on the
    number of threads.  1 means serial.
    """
    nb = mesh // order
    nb -= nb % 2
    return nb if nb >= 2 else 1


@njit(parallel=True, cache=True, nogil=True)
def bspline_all(positions, scale, order, w_all, d_all, first, perm):
    """B-spline weights of every particle and axis, computed once per call, stored in the
    slots of ``perm`` (mesh order, ``mesh_order``): slot t holds particle i = perm[t], so the
    spread and the gather, which visit the particles in that order, read them contiguously.

    For slot t, axis k, u = scale · r_ik, w = u − ⌊u⌋: ``first[t, k]`` = ⌊u⌋ − p + 1 (the
    lowest mesh index touched, before wrapping) and, at o = (3t + k)·p, ``w_all[o + j]`` =
    M_p(w + p−1−j), ``d_all[o + j]`` = M_p'(w + p−1−j), i.e. the weights of mesh points
    first + j in increasing order (contiguous innermost loops).  Same recursion as
    ``bspline_weights``, written on the flat arrays (helper calls with array arguments cost
    several times the arithmetic here).
    """
    n = positions.shape[0]
    for t in prange(n):
        i = perm[t]
        for k in range(3):
            u = positions[i, k] * scale
            f = math.floor(u)
            w = u - f
            first[t, k] = int(f) - order + 1
            o = (t * 3 + k) * order
            w_all[o] = 1.0
            for j in range(1, order):
                w_all[o + j] = 0.0
            for m in range(2, order):
                inv = 1.0 / (m - 1)
                for j in range(m - 1, 0, -1):
                    w_all[o + j] = ((w + j) * w_all[o + j]
                                    + (m - w - j) * w_all[o + j - 1]) * inv
                w_all[o] = w * w_all[o] * inv
            d_all[o] = w_all[o]
            for j in range(1, order):
                d_all[o + j] = w_all[o + j] - w_all[o + j - 1]
            inv = 1.0 / (order - 1)
            for j in range(order - 1, 0, -1):
                w_all[o + j] = ((w + j) * w_all[o + j]
                                + (order - w - j) * w_all[o + j - 1]) * inv
            w_all[o] = w * w_all[o] * inv
            # reverse: index j ↔ mesh point ⌊u⌋ − (p−1−j)
            for j in range(order // 2):
                jj = order - 1 - j
                tmp = w_all[o + j]
                w_all[o + j] = w_all[o + jj]
                w_all[o + jj] = tmp
                tmp = d_all[o + j]
                d_all[o + j] = d_all[o + jj]
                d_all[o + jj] = tmp


@njit(parallel=True, cache=True, nogil=True)
def spread(w_all, first, charges, mesh, order, grid, perm, row_start, n_blocks):
    """Fill ``grid`` (K, K, K) with the B-spline charge mesh Q (weights from ``bspline_all``,
    in the slots of ``perm``).

    Particles in the order ``perm`` (``mesh_order``); x-slabs of rows in two parallel phases
    (even slabs, then odd slabs; see ``spread_blocks``), so no two threads write the same
    mesh point at the same time and the order of additions is fixed.
    """
    g = grid.reshape(-1)
    g[:] = 0.0
    n_phases = 2 if n_blocks >= 2 else 1
    for phase in range(n_phases):
        n_here = n_blocks // 2 if n_blocks >= 2 else 1
        for hb in prange(n_here):
            blk = 2 * hb + phase if n_blocks >= 2 else 0
            lo = blk * mesh // n_blocks
            hi = (blk + 1) * mesh // n_blocks
            iy = np.empty(order, np.int64)
            iz = np.empty(order, np.int64)
            for t in range(row_start[lo], row_start[hi]):
                i = perm[t]
                ox = 3 * t * order
                oy = ox + order
                oz = oy + order
                y0 = first[t, 1]
                z0 = first[t, 2]
                for j in range(order):
                    m = y0 + j
                    iy[j] = m + mesh if m < 0 else m
                    m = z0 + j
                    iz[j] = m + mesh if m < 0 else m
                q = charges[i]
                for a in range(order):
                    wa = q * w_all[ox + a]
                    ia = first[t, 0] + a
                    if ia < 0:
                        ia += mesh
                    ra = ia * mesh
                    for b in range(order):
                        wab = wa * w_all[oy + b]
                        row = (ra + iy[b]) * mesh
                        if z0 >= 0:
                            base = row + z0
                            for c in range(order):
                                g[base + c] += wab * w_all[oz + c]
                        else:
                            for c in range(order):
                                g[row + iz[c]] += wab * w_all[oz + c]


GATHER_CHUNK = 256


@njit(parallel=True, cache=True, nogil=True)
def gather(w_all, d_all, first, charges, scale, mesh, order, phi, forces, perm, t_lo, t_hi,
           e_part):
    """F_i = −q_i Σ_k φ(k) ∇_i Π_d M_p(u_id − k_d) for the particles i = perm[t] of the slots
    t_lo ≤ t < t_hi; writes those rows of ``forces`` (N, 3) and of ``e_part`` (N), the
    energy share ½ q_i Σ_k φ(k) Π_d M_p(u_id − k_d) (Σ_i of it = ½ Σ_k Q(k) φ(k): sum it
    with :func:`ordered_sum`); ``scale`` = K/L (∂u/∂r).  The triple sum is contracted one axis
    at a time (z, then y, then x), so each mesh point costs one load and two multiply-adds.
    Each particle's result does not depend on the chunking or on how the slots are split
    between calls, so neither do the forces or the energy summed in particle order.
    """
    g = phi.reshape(-1)
    n_chunks = (t_hi - t_lo + GATHER_CHUNK - 1) // GATHER_CHUNK
    for ch in prange(n_chunks):
        iy = np.empty(order, np.int64)
        iz = np.empty(order, np.int64)
        for t in range(t_lo + ch * GATHER_CHUNK, min(t_hi, t_lo + (ch + 1) * GATHER_CHUNK)):
            i = perm[t]
            ox = 3 * t * order
            oy = ox + order
            oz = oy + order
            y0 = first[t, 1]
            z0 = first[t, 2]
            for j in range(order):
                m = y0 + j
                iy[j] = m + mesh if m < 0 else m
                m = z0 + j
                iz[j] = m + mesh if m < 0 else m
            fx = 0.0
            fy = 0.0
            fz = 0.0
            e = 0.0
            for a in range(order):
                ia = first[t, 0] + a
                if ia < 0:
                    ia += mesh
                ra = ia * mesh
                t0 = 0.0
                t1 = 0.0
                t2 = 0.0
                for b in range(order):
                    row = (ra + iy[b]) * mesh
                    s0 = 0.0
                    s1 = 0.0
                    if z0 >= 0:
                        base = row + z0
                        for c in range(order):
                            v = g[base + c]
                            s0 += w_all[oz + c] * v
                            s1 += d_all[oz + c] * v
                    else:
                        for c in range(order):
                            v = g[row + iz[c]]
                            s0 += w_all[oz + c] * v
                            s1 += d_all[oz + c] * v
                    t0 += w_all[oy + b] * s0
                    t1 += d_all[oy + b] * s0
                    t2 += w_all[oy + b] * s1
                fx += d_all[ox + a] * t0
                fy += w_all[ox + a] * t1
                fz += w_all[ox + a] * t2
                e += w_all[ox + a] * t0
            gq = -charges[i] * scale
            forces[i, 0] = gq * fx
            forces[i, 1] = gq * fy
            forces[i, 2] = gq * fz
            e_part[i] = 0.5 * charges[i] * e


@njit(cache=True, nogil=True)
def ordered_sum(x):
    """Σ_i x_i in index order (the gather's energy: the same bits however it was split)."""
    total = 0.0
    for i in range(x.shape[0]):
        total += x[i]
    return total


def bspline_moduli(mesh: int, order: int) -> np.ndarray:
    """|b(m)|² for m = 0..K−1 (Essmann et al. eq. 4.4), zeros (odd p, m = K/2) interpolated."""
    c = np.empty(order + 1)
    dc = np.empty(order + 1)
    # M_p at the integers 0..p: weights of order p at w = 0 give M_p(j), j = 0..p-1
    bspline_weights(0.0, order, c[:order], dc[:order])
    m_at_int = c[:order]  # M_p(0..p-1); M_p(k+1) for k = 0..p-2 is m_at_int[1:p]
    m = np.arange(mesh)
    k = np.arange(order - 1)
    den = (m_at_int[1:order][None, :] * np.exp(2j * np.pi * np.outer(m, k) / mesh)).sum(axis=1)
    d2 = np.abs(den) ** 2
    mod = np.empty(mesh)
    tiny = d2 < 1e-10
    mod[~tiny] = 1.0 / d2[~tiny]
    for idx in np.flatnonzero(tiny):
        mod[idx] = 0.5 * (1.0 / d2[(idx - 1) % mesh] + 1.0 / d2[(idx + 1) % mesh])
    return mod


def influence_function(mesh: int, order: int, box_length: float, alpha: float) -> np.ndarray:
    """K³ · G(m) on the rfftn half spectrum, shape (K, K, K//2+1) (G(0) = 0)."""
    mod = bspline_moduli(mesh, order)
    mfull = np.fft.fftfreq(mesh, 1.0 / mesh)
    mhalf = np.arange(mesh // 2 + 1, dtype=float)
    volume = box_length**3
    m2 = (
        mfull[:, None, None] ** 2 + mfull[None, :, None] ** 2 + mhalf[None, None, :] ** 2
    ) / box_length**2
    b = mod[:, None, None] * mod[None, :, None] * mod[None, None, : mesh // 2 + 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        g = b * np.exp(-(np.pi**2) * m2 / alpha**2) / (np.pi * volume * m2)
    g[0, 0, 0] = 0.0
    return np.ascontiguousarray(g * float(mesh) ** 3)


class SPMEReciprocal:
    """Reusable SPME reciprocal part: mesh, influence function and work array allocated once."""

    def __init__(self, box_length: float, alpha: float, mesh: int, order: int):
        self.box_length = float(box_length)
        self.alpha = float(alpha)
        self.mesh = int(mesh)
        self.order = int(order)
        self._g = influence_function(self.mesh, self.order, self.box_length, self.alpha)
        self._grid = np.zeros((self.mesh,) * 3)
        self._n_blocks = spread_blocks(self.mesh, self.order)
        self._w = self._d = self._first = None
        self._e_part = None
        self._staged = None

    def weights(self, positions, perm):
        """(w_all, d_all, first) of ``bspline_all`` (slots of ``perm``) in work arrays reused
        between calls."""
        n = positions.shape[0]
        if self._w is None or self._first.shape[0] != n:
            self._w = np.empty(3 * n * self.order)
            self._d = np.empty(3 * n * self.order)
            self._first = np.empty((n, 3), np.int64)
        bs = BSPLINE.get(self.order)
        if bs is not None:  # unrolled for this p (``_spme_gen``), bitwise the same weights
            bs(positions, self.mesh / self.box_length, self._w, self._d, self._first, perm)
        else:
            bspline_all(positions, self.mesh / self.box_length, self.order, self._w, self._d,
                        self._first, perm)
        return self._w, self._d, self._first

    def mesh_potential(self, positions, charges, workers: int = 1) -> None:
        """First stage of a call: B-spline weights, the charge mesh Q and the potential
        mesh φ = K³ IFFT[G · FFT(Q)] of these positions (wrapped into [0, L)) and charges,
        kept for :meth:`gather_slots`."""
        perm, row_start = mesh_order(positions, self.box_length, self.mesh)
        w, d, first = self.weights(positions, perm)
        sp = SPREAD.get(self.order)
        if sp is not None:  # kernels specialised to this p (``_spme_gen``)
            sp(w, first, charges, self.mesh, self._grid, perm, row_start, self._n_blocks)
        else:
            spread(w, first, charges, self.mesh, self.order, self._grid, perm, row_start,
                   self._n_blocks)
        qhat = scipy.fft.rfftn(self._grid, workers=workers)
        qhat *= self._g
        # overwrite_x: qhat is scratch, which saves pocketfft a copy of the half spectrum
        phi = scipy.fft.irfftn(qhat, s=self._grid.shape, workers=workers, overwrite_x=True)
        n = positions.shape[0]
        if self._e_part is None or self._e_part.shape[0] != n:
            self._e_part = np.empty(n)
        self._staged = (w, d, first, charges, phi, perm)

    @property
    def n_slots(self) -> int:
        """Slots (particles) of the staged call: :meth:`gather_slots` covers 0..n_slots."""
        return self._staged[2].shape[0]

    def gather_slots(self, t_lo: int, t_hi: int, forces) -> None:
        """Second stage, for the particles of the mesh-order slots [t_lo, t_hi) (any split of
        0..N over calls, from any threads at once, gives the same bits): writes their rows
        of ``forces`` and their energy shares."""
        w, d, first, charges, phi, perm = self._staged
        scale = self.mesh / self.box_length
        ga = GATHER.get(self.order)
        if ga is not None:
            ga(w, d, first, charges, scale, self.mesh, phi, forces, perm, t_lo, t_hi,
               self._e_part)
        else:
            gather(w, d, first, charges, scale, self.mesh, self.order, phi, forces, perm,
                   t_lo, t_hi, self._e_part)

    def energy(self) -> float:
        """E_rec = ½ Σ_k Q(k) φ(k) of the staged call, once every slot is gathered."""
        # E = ½ Σ_i q_i φ(r_i), summed from the gather's shares (no BLAS call here: BLAS
        # threads fight numba's OpenMP threads for the cores)
        return ordered_sum(self._e_part)

    def __call__(self, positions, charges, forces, workers: int = 1) -> float:
        """Reciprocal energy; writes reciprocal forces (positions wrapped into [0, L))."""
        self.mesh_potential(positions, charges, workers)
        self.gather_slots(0, positions.shape[0], forces)
        return self.energy()
