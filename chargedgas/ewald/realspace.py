"""Real-space part of the Ewald sum (numba kernels).

For the screened pair interaction (Gaussian units, energy in q²/d)

    E_real = Σ_{i<j} Σ_n' q_i q_j erfc(α |r_ij + nL|) / |r_ij + nL|      (|r_ij + nL| < r_cut)

(plus the self-image terms i = j, n ≠ 0, which matter only when r_cut > L), the force on i is

    F_i = q_i Σ_j q_j [erfc(α r)/r + (2α/√π) exp(−α² r²)] r_vec / r²,   r_vec = r_i − r_j − nL.

Kernels: a cell list (cells of side ≥ r_cut/reach scanned ±reach, reach chosen by the cost
model; needs ≥ 2·reach+1 cells per side so that the scanned cells are distinct and the
minimum image is the only image within r_cut; erfc from a quintic-Hermite table) in two
variants — ``real_space_cells_half`` (used: each pair once, fixed chunks with private force
buffers summed in order) and ``real_space_cells`` (full shell per particle, kept as a
cross-check) — and a brute-force loop over all pairs and all periodic images
(``real_space_images``: any r_cut, libm erfc; small boxes and the Madelung tests).  All are
parallel with a fixed summation order, so results do not depend on the thread count.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

_TWO_OVER_SQRT_PI = 2.0 / math.sqrt(math.pi)


@njit(cache=True)
def build_cells(positions, box_length, n_cells):
    """Counting-sort cell list: ``(start, order, cell_of)``.

    Particles of cell c are ``order[start[c]:start[c+1]]`` in increasing index order (so the
    summation order is fixed).  Positions must lie in [0, L).
    """
    n = positions.shape[0]
    nc3 = n_cells * n_cells * n_cells
    cell_of = np.empty(n, np.int64)
    start = np.zeros(nc3 + 1, np.int64)
    scale = n_cells / box_length
    for i in range(n):
        c = 0
        for d in range(3):
            k = int(positions[i, d] * scale)
            if k >= n_cells:
                k = n_cells - 1
            elif k < 0:
                k = 0
            c = c * n_cells + k
        cell_of[i] = c
        start[c + 1] += 1
    for c in range(nc3):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, np.int64)
    for i in range(n):
        c = cell_of[i]
        order[fill[c]] = i
        fill[c] += 1
    return start, order, cell_of


def erfc_table(x_max: float, spacing: float = 0.01) -> np.ndarray:
    """Quintic-Hermite coefficients of erfc on [0, x_max], shape (n_intervals, 6).

    On interval k, erfc(x_k + t·h) = Σ_m c[k, m] t^m (t ∈ [0, 1]) matches erfc, erfc' and
    erfc'' at both ends; the interpolation error is ≤ h⁶ max|erfc⁽⁶⁾| / 46080 ≈ 1e-16 for
    h = 0.01 (checked against math.erfc in the tests), and the derivative of the interpolant
    (which gives the force) is accurate to ~1e-14.
    """
    n = max(int(math.ceil(x_max / spacing)), 1)
    h = x_max / n
    x = np.linspace(0.0, x_max, n + 1)
    from scipy.special import erfc

    f0 = erfc(x)
    g = np.exp(-x * x)
    f1 = -_TWO_OVER_SQRT_PI * g * h
    f2 = 2.0 * _TWO_OVER_SQRT_PI * x * g * h * h
    a0, a1, a2 = f0[:-1], f1[:-1], f2[:-1]
    b0, b1, b2 = f0[1:], f1[1:], f2[1:]
    c = np.empty((n, 6))
    c[:, 0] = a0
    c[:, 1] = a1
    c[:, 2] = 0.5 * a2
    c[:, 3] = 10.0 * (b0 - a0) - 6.0 * a1 - 4.0 * b1 - 1.5 * a2 + 0.5 * b2
    c[:, 4] = -15.0 * (b0 - a0) + 8.0 * a1 + 7.0 * b1 + 1.5 * a2 - b2
    c[:, 5] = 6.0 * (b0 - a0) - 3.0 * (a1 + b1) - 0.5 * a2 + 0.5 * b2
    return c


@njit(cache=True)
def erfc_interp(x, table, inv_h):
    """(erfc(x), −(2/√π) exp(−x²)) from ``erfc_table`` (x must be in its range)."""
    u = x * inv_h
    k = int(u)
    if k >= table.shape[0]:
        k = table.shape[0] - 1
    t = u - k
    c0 = table[k, 0]
    c1 = table[k, 1]
    c2 = table[k, 2]
    c3 = table[k, 3]
    c4 = table[k, 4]
    c5 = table[k, 5]
    val = c0 + t * (c1 + t * (c2 + t * (c3 + t * (c4 + t * c5))))
    der = c1 + t * (2.0 * c2 + t * (3.0 * c3 + t * (4.0 * c4 + t * 5.0 * c5)))
    return val, der * inv_h


# --- erfc and exp(−x²) without a table (vectorisable: no indexed loads, no branches) -------
# erfc(x) = exp(−x²) · erfcx(x), 0 ≤ x ≤ ERFC_FAST_XMAX.  erfcx is a degree-16 polynomial in
# s = A t + B, t = 1/(1 + 0.3 x) (least-squares Chebyshev fit on 40 001 points of
# [0, ERFC_FAST_XMAX], converted to powers of s; s ∈ [−1, 1]): max relative error 7.5e-15.
# exp(−x²) = P(z)^32, z = −x²/32 ∈ [−0.662, 0], P the degree-12 Taylor polynomial of exp
# about −0.33 (truncation ≤ 0.332¹³/13! ≈ 1e-16; the 5 squarings multiply the relative
# error by 32).  Checked against scipy.special.erfc / math.exp on a dense grid in
# tests/test_ewald.py indirectly and by ``_fast_erfc_max_error`` (max relative error of
# erfc(x)/r and of the force factor over [0, ERFC_FAST_XMAX]: < 5e-14, so the real-space
# sum is unchanged at the 1e-12 level of the Madelung tests.)
ERFC_FAST_XMAX = 4.6
_ERFCX_C = 0.3
_ERFCX_A = 3.449275362318841
_ERFCX_B = -2.449275362318841
_ERFCX_S = (
    0.3459039823687262, 0.3581460836575624, 0.19021776896900927, 0.07698780104393195,
    0.023293397754221307, 0.004918788077428551, 0.0005697012852623896,
    -1.985972349672825e-05, -1.717013644229386e-05, -9.892391025085547e-07,
    4.645423902533451e-07, 4.7817387352627093e-08, -1.5447723066595747e-08,
    -1.5652075168728277e-09, 5.663973120389503e-10, 3.730430721563294e-11,
    -7.647811633440887e-12,
)
_EXP_Z0 = -0.33
_EXP_T = (
    0.7189237334319262, 0.7189237334319262, 0.3594618667159631, 0.11982062223865436,
    0.02995515555966359, 0.005991031111932718, 0.0009985051853221196,
    0.00014264359790315995, 1.7830449737894994e-05, 1.981161081988333e-06,
    1.9811610819883328e-07, 1.8010555290803026e-08, 1.5008796075669188e-09,
)


@njit(cache=True, inline="always", error_model="numpy")
def erfc_exp_fast(x):
    """(erfc(x), exp(−x²)) for 0 ≤ x ≤ ERFC_FAST_XMAX, polynomials only (see above)."""
    w = -x * x * (1.0 / 32.0) - _EXP_Z0
    c = _EXP_T
    p = c[12]
    p = p * w + c[11]
    p = p * w + c[10]
    p = p * w + c[9]
    p = p * w + c[8]
    p = p * w + c[7]
    p = p * w + c[6]
    p = p * w + c[5]
    p = p * w + c[4]
    p = p * w + c[3]
    p = p * w + c[2]
    p = p * w + c[1]
    p = p * w + c[0]
    p = p * p
    p = p * p
    p = p * p
    p = p * p
    g = p * p
    s = _ERFCX_A / (1.0 + _ERFCX_C * x) + _ERFCX_B
    a = _ERFCX_S
    h = a[16]
    h = h * s + a[15]
    h = h * s + a[14]
    h = h * s + a[13]
    h = h * s + a[12]
    h = h * s + a[11]
    h = h * s + a[10]
    h = h * s + a[9]
    h = h * s + a[8]
    h = h * s + a[7]
    h = h * s + a[6]
    h = h * s + a[5]
    h = h * s + a[4]
    h = h * s + a[3]
    h = h * s + a[2]
    h = h * s + a[1]
    h = h * s + a[0]
    return g * h, g


def _fast_erfc_max_error(n: int = 200001) -> tuple[float, float]:
    """Max relative error of erfc and exp(−x²) from ``erfc_exp_fast`` on [0, XMAX]."""
    from scipy.special import erfc

    x = np.linspace(0.0, ERFC_FAST_XMAX, n)
    e1 = e2 = 0.0
    for v in x:
        a, b = erfc_exp_fast(v)
        e1 = max(e1, abs(a / erfc(v) - 1.0))
        e2 = max(e2, abs(b / math.exp(-v * v) - 1.0))
    return e1, e2


@njit(parallel=True, cache=True, nogil=True)
def real_space_cells(positions, charges, box_length, alpha, r_cut, n_cells, reach, table,
                     forces):
    """Cell-list real-space sum; writes ``forces`` (N, 3), returns (energy, min pair r²).

    Cells have side ℓ = L/n_cells ≥ r_cut/reach and each particle scans the
    (2·reach+1)³ cells around its own, so n_cells ≥ 2·reach+1 is required (distinct cells,
    and r_cut ≤ L/2 so the minimum image is the only image within r_cut).  erfc comes from
    the quintic-Hermite ``table`` on [0, α r_cut].  Particles are copied in cell order so
    the inner loop reads contiguous memory.  The returned minimum r² is over the pairs
    inspected; 0 flags coinciding particles.
    """
    n = positions.shape[0]
    start, order, cell_of = build_cells(positions, box_length, n_cells)
    xs = np.empty(n)
    ys = np.empty(n)
    zs = np.empty(n)
    qs = np.empty(n)
    for t in range(n):
        j = order[t]
        xs[t] = positions[j, 0]
        ys[t] = positions[j, 1]
        zs[t] = positions[j, 2]
        qs[t] = charges[j]
    rc2 = r_cut * r_cut
    inv_h = (table.shape[0]) / (alpha * r_cut)
    e_part = np.zeros(n)
    min_r2 = np.full(n, np.inf)
    nc = n_cells
    # neighbour cell indices along one axis and the periodic image shift of each
    nb = 2 * reach + 1
    nidx = np.empty((nc, nb), np.int64)
    nshift = np.empty((nc, nb))
    for c0 in range(nc):
        for a in range(nb):
            g = c0 + a - reach
            nidx[c0, a] = (g + nc) % nc
            nshift[c0, a] = -box_length if g >= nc else (box_length if g < 0 else 0.0)
    # visit particles in cell order: consecutive iterations scan the same cells (cache)
    for t0 in prange(n):
        i = order[t0]
        ci = cell_of[i]
        cx = ci // (nc * nc)
        cy = (ci // nc) % nc
        cz = ci % nc
        xi = xs[t0]
        yi = ys[t0]
        zi = zs[t0]
        fx = 0.0
        fy = 0.0
        fz = 0.0
        e = 0.0
        mr2 = np.inf
        for a in range(nb):
            ax = nidx[cx, a] * nc
            sx = nshift[cx, a]
            for b in range(nb):
                ay = (ax + nidx[cy, b]) * nc
                sy = nshift[cy, b]
                for cc in range(nb):
                    c = ay + nidx[cz, cc]
                    sz = nshift[cz, cc]
                    ox = xi + sx
                    oy = yi + sy
                    oz = zi + sz
                    for t in range(start[c], start[c + 1]):
                        rx = ox - xs[t]
                        ry = oy - ys[t]
                        rz = oz - zs[t]
                        r2 = rx * rx + ry * ry + rz * rz
                        if r2 < rc2:
                            if order[t] == i:
                                continue
                            if r2 < mr2:
                                mr2 = r2
                            if r2 > 0.0:
                                r = math.sqrt(r2)
                                inv_r = 1.0 / r
                                val, der = erfc_interp(alpha * r, table, inv_h)
                                pot = val * inv_r
                                e += qs[t] * pot
                                fs = qs[t] * (pot - alpha * der) * (inv_r * inv_r)
                                fx += fs * rx
                                fy += fs * ry
                                fz += fs * rz
        qi = charges[i]
        forces[i, 0] = qi * fx
        forces[i, 1] = qi * fy
        forces[i, 2] = qi * fz
        e_part[i] = 0.5 * qi * e
        min_r2[i] = mr2
    energy = 0.0
    mr = np.inf
    for i in range(n):
        energy += e_part[i]
        if min_r2[i] < mr:
            mr = min_r2[i]
    return energy, mr


N_CHUNKS = 8


@njit(cache=True, inline="always")
def _layer_d2(u, reach, margin, out):
    """out[reach + k] = (max(0, δ_k − margin))², δ_k the distance (in cells) from a point at
    fractional position u ∈ [0, 1) of its cell to the layer of cells k = −reach … reach
    along one axis: k − u for k > 0, u − 1 − k for k < 0, 0 for k = 0.  Lowered by
    ``margin`` (≫ the rounding of positions and cell indices), so a cell whose bound
    is ≥ r_cut holds no pair inside r_cut."""
    u = min(max(u, 0.0), 1.0)
    for k in range(-reach, reach + 1):
        if k > 0:
            d = k - u
        elif k < 0:
            d = u - 1.0 - k
        else:
            d = 0.0
        d = max(d - margin, 0.0)
        out[reach + k] = d * d


@njit(cache=True, inline="always")
def _collect(ox, oy, oz, xs, ys, zs, t_lo, t_hi, rc2, bt, brx, bry, brz, br2, k):
    """Append the candidates t in [t_lo, t_hi) with |r| < r_cut to the buffers (branch-free
    store, so the unpredictable cutoff test costs no mispredicted jumps); returns new k."""
    for t in range(t_lo, t_hi):
        rx = ox - xs[t]
        ry = oy - ys[t]
        rz = oz - zs[t]
        r2 = rx * rx + ry * ry + rz * rz
        bt[k] = t
        brx[k] = rx
        bry[k] = ry
        brz[k] = rz
        br2[k] = r2
        if r2 < rc2:
            k += 1
    return k


@njit(parallel=True, cache=True, nogil=True, error_model="numpy")
def real_space_cells_half(positions, charges, box_length, alpha, r_cut, n_cells, reach,
                          table, forces, fbuf, fast=False):
    """Cell-list real-space sum, each pair once (Newton's third law); same contract as
    ``real_space_cells``.

    Particles, in cell order (cells z-fastest), are split into ``N_CHUNKS`` fixed contiguous
    chunks.  For each particle i a chunk scans the half shell of neighbour columns
    (Δx, Δy) > 0 lexicographically, each over the stripe of cells Δz = −reach … reach (one
    or two contiguous runs of the cell-ordered arrays: cells are z-fastest, and a stripe
    that crosses the box face is split there), plus its own column from the next particle
    to cell Δz = +reach; pairs
    inside r_cut are collected first, then evaluated, and ±F_ij is added to the chunk's force
    buffer.  Cells that cannot hold a pair inside r_cut are not scanned: with δ_x, δ_y, δ_z
    the distances from particle i to the layers of cells along each axis (``_layer_d2``), a
    column with δ_x² + δ_y² ≥ r_cut² is skipped and its stripe is cut to the cells with
    δ_x² + δ_y² + δ_z² < r_cut² (the same pairs in the same order, fewer candidates).
    The buffers are summed in chunk order, so the result does not depend on the
    number of threads (only on N_CHUNKS).  ``fbuf`` is caller-owned work space of shape
    (N_CHUNKS, N, 3) (reused between calls: no page faults from a fresh allocation).

    ``fast`` (needs α r_cut ≤ ERFC_FAST_XMAX): erfc and exp(−x²) from ``erfc_exp_fast``
    instead of the table, so the pair-factor loop has no indexed loads and LLVM vectorises
    it (``error_model="numpy"``: no ZeroDivisionError checks, which also block vectorising;
    r = 0 never reaches a division, see r2s).  Same result to ~1e-14 relative.
    """
    n = positions.shape[0]
    start, order, cell_of = build_cells(positions, box_length, n_cells)
    xs = np.empty(n)
    ys = np.empty(n)
    zs = np.empty(n)
    qs = np.empty(n)
    for t in range(n):
        j = order[t]
        xs[t] = positions[j, 0]
        ys[t] = positions[j, 1]
        zs[t] = positions[j, 2]
        qs[t] = charges[j]
    rc2 = r_cut * r_cut
    inv_h = (table.shape[0]) / (alpha * r_cut)
    c_gauss = _TWO_OVER_SQRT_PI * alpha
    nc = n_cells
    nb = 2 * reach + 1
    nidx = np.empty((nc, nb), np.int64)
    nshift = np.empty((nc, nb))
    for c0 in range(nc):
        for a in range(nb):
            g = c0 + a - reach
            nidx[c0, a] = (g + nc) % nc
            nshift[c0, a] = -box_length if g >= nc else (box_length if g < 0 else 0.0)
    # cell units for the per-particle trimming of the stripes (``_layer_d2``)
    cscale = nc / box_length
    rc2c = (r_cut * cscale) ** 2
    margin = 1e-9 * nc
    # half of the (Δx, Δy) columns: Δx > 0, or Δx = 0 and Δy > 0
    n_cols = (nb * nb - 1) // 2
    cols = np.empty((n_cols, 2), np.int64)
    k = 0
    for a in range(nb):
        for b in range(nb):
            if a > reach or (a == reach and b > reach):
                cols[k, 0] = a
                cols[k, 1] = b
                k += 1
    # the largest number of particles a particle can see (for the candidate buffers)
    nc3 = nc * nc * nc
    cmax = 0
    for c in range(nc3):
        cmax = max(cmax, start[c + 1] - start[c])
    cap = min(n, cmax * (n_cols * nb + reach + 1))
    per = (n + N_CHUNKS - 1) // N_CHUNKS
    for ch in prange(N_CHUNKS):
        for t in range(n):
            fbuf[ch, t, 0] = 0.0
            fbuf[ch, t, 1] = 0.0
            fbuf[ch, t, 2] = 0.0
    ebuf = np.zeros(N_CHUNKS)
    mbuf = np.full(N_CHUNKS, np.inf)
    for ch in prange(N_CHUNKS):
        bt = np.empty(cap, np.int64)
        brx = np.empty(cap)
        bry = np.empty(cap)
        brz = np.empty(cap)
        br2 = np.empty(cap)
        bpot = np.empty(cap)
        bene = np.empty(cap)
        lo = ch * per
        hi = min(n, lo + per)
        e = 0.0
        mr2 = np.inf
        dx2 = np.empty(nb)
        dy2 = np.empty(nb)
        dz2 = np.empty(nb)
        for ti in range(lo, hi):
            ci = cell_of[order[ti]]
            cx = ci // (nc * nc)
            cy = (ci // nc) % nc
            cz = ci % nc
            xi = xs[ti]
            yi = ys[ti]
            zi = zs[ti]
            qi = qs[ti]
            # squared distances (in cells, lowered by a margin) from particle i to the cell
            # layers at offsets −reach … reach along each axis (see the docstring)
            _layer_d2(xi * cscale - cx, reach, margin, dx2)
            _layer_d2(yi * cscale - cy, reach, margin, dy2)
            _layer_d2(zi * cscale - cz, reach, margin, dz2)
            m = 0
            # own column: later particles of the own cell, then cells cz+1 … cz+top
            col = (cx * nc + cy) * nc
            up = reach
            for c in range(reach + 1, nb):
                up -= dz2[c] >= rc2c
            top = cz + up
            if top < nc:
                m = _collect(xi, yi, zi, xs, ys, zs, ti + 1, start[col + top + 1], rc2,
                             bt, brx, bry, brz, br2, m)
            else:
                m = _collect(xi, yi, zi, xs, ys, zs, ti + 1, start[col + nc], rc2,
                             bt, brx, bry, brz, br2, m)
                m = _collect(xi, yi, zi - box_length, xs, ys, zs, start[col],
                             start[col + top - nc + 1], rc2, bt, brx, bry, brz, br2, m)
            for o in range(n_cols):
                a = cols[o, 0]
                b = cols[o, 1]
                dxy = dx2[a] + dy2[b]
                if dxy >= rc2c:
                    continue
                # the stripe's cells cz+clo … cz+chi that can hold a pair inside r_cut
                # (branch-free counts: the layer distances grow away from the own layer)
                clo = 0
                chi = nb - 1
                for c in range(reach):
                    clo += dxy + dz2[c] >= rc2c
                    chi -= dxy + dz2[nb - 1 - c] >= rc2c
                col = (nidx[cx, a] * nc + nidx[cy, b]) * nc
                ox = xi + nshift[cx, a]
                oy = yi + nshift[cy, b]
                zlo = cz + clo - reach
                zhi = cz + chi - reach
                if zlo < 0:
                    m = _collect(ox, oy, zi + box_length, xs, ys, zs, start[col + zlo + nc],
                                 start[col + nc], rc2, bt, brx, bry, brz, br2, m)
                    m = _collect(ox, oy, zi, xs, ys, zs, start[col], start[col + zhi + 1],
                                 rc2, bt, brx, bry, brz, br2, m)
                elif zhi >= nc:
                    m = _collect(ox, oy, zi, xs, ys, zs, start[col + zlo], start[col + nc],
                                 rc2, bt, brx, bry, brz, br2, m)
                    m = _collect(ox, oy, zi - box_length, xs, ys, zs, start[col],
                                 start[col + zhi - nc + 1], rc2, bt, brx, bry, brz, br2, m)
                else:
                    m = _collect(ox, oy, zi, xs, ys, zs, start[col + zlo],
                                 start[col + zhi + 1], rc2, bt, brx, bry, brz, br2, m)
            # pair factors (without the charges) in a loop with no reduction and no
            # indexed load: vectorised in the fast variant
            if fast:
                for u in range(m):
                    r2 = br2[u]
                    # r = 0 (coinciding particles) is flagged by the caller via min r²
                    r2s = r2 if r2 > 0.0 else rc2
                    inv_r = 1.0 / math.sqrt(r2s)
                    val, gau = erfc_exp_fast(alpha * (r2s * inv_r))
                    pot = val * inv_r
                    bene[u] = pot
                    bpot[u] = (pot + c_gauss * gau) * (inv_r * inv_r)
            else:
                for u in range(m):
                    r2 = br2[u]
                    r2s = r2 if r2 > 0.0 else rc2
                    r = math.sqrt(r2s)
                    inv_r = 1.0 / r
                    val, der = erfc_interp(alpha * r, table, inv_h)
                    pot = val * inv_r
                    bene[u] = pot
                    bpot[u] = (pot - alpha * der) * (inv_r * inv_r)
            fx = 0.0
            fy = 0.0
            fz = 0.0
            for u in range(m):
                t = bt[u]
                r2 = br2[u]
                mr2 = min(mr2, r2)
                qq = qi * qs[t] if r2 > 0.0 else 0.0
                e += qq * bene[u]
                fs = qq * bpot[u]
                gx = fs * brx[u]
                gy = fs * bry[u]
                gz = fs * brz[u]
                fx += gx
                fy += gy
                fz += gz
                fbuf[ch, t, 0] -= gx
                fbuf[ch, t, 1] -= gy
                fbuf[ch, t, 2] -= gz
            fbuf[ch, ti, 0] += fx
            fbuf[ch, ti, 1] += fy
            fbuf[ch, ti, 2] += fz
        ebuf[ch] = e
        mbuf[ch] = mr2
    for t in prange(n):
        i = order[t]
        gx = 0.0
        gy = 0.0
        gz = 0.0
        for ch in range(N_CHUNKS):
            gx += fbuf[ch, t, 0]
            gy += fbuf[ch, t, 1]
            gz += fbuf[ch, t, 2]
        forces[i, 0] = gx
        forces[i, 1] = gy
        forces[i, 2] = gz
    energy = 0.0
    mr = np.inf
    for ch in range(N_CHUNKS):
        energy += ebuf[ch]
        if mbuf[ch] < mr:
            mr = mbuf[ch]
    return energy, mr


@njit(parallel=True, cache=True, nogil=True)
def real_space_images(positions, charges, box_length, alpha, r_cut, forces):
    """All pairs and all periodic images within ``r_cut`` (any r_cut, including > L/2).

    Includes the self-image terms ½ q_i² Σ_{n≠0} erfc(α|nL|)/|nL| (zero force).  Writes
    ``forces``; returns (energy, min minimum-image pair r²).
    """
    n = positions.shape[0]
    rc2 = r_cut * r_cut
    c_gauss = _TWO_OVER_SQRT_PI * alpha
    n_img = int(math.ceil(r_cut / box_length + 0.5))
    e_part = np.zeros(n)
    min_r2 = np.full(n, np.inf)
    inv_l = 1.0 / box_length
    for i in prange(n):
        fx = 0.0
        fy = 0.0
        fz = 0.0
        e = 0.0
        mr2 = np.inf
        for j in range(n):
            x0 = positions[i, 0] - positions[j, 0]
            y0 = positions[i, 1] - positions[j, 1]
            z0 = positions[i, 2] - positions[j, 2]
            x0 -= box_length * math.floor(x0 * inv_l + 0.5)
            y0 -= box_length * math.floor(y0 * inv_l + 0.5)
            z0 -= box_length * math.floor(z0 * inv_l + 0.5)
            if j != i:
                r2 = x0 * x0 + y0 * y0 + z0 * z0
                if r2 < mr2:
                    mr2 = r2
            for a in range(-n_img, n_img + 1):
                rx = x0 + a * box_length
                for b in range(-n_img, n_img + 1):
                    ry = y0 + b * box_length
                    for c in range(-n_img, n_img + 1):
                        rz = z0 + c * box_length
                        r2 = rx * rx + ry * ry + rz * rz
                        if r2 < rc2 and r2 > 0.0:
                            r = math.sqrt(r2)
                            ar = alpha * r
                            pot = math.erfc(ar) / r
                            e += charges[j] * pot
                            fs = charges[j] * (pot + c_gauss * math.exp(-ar * ar)) / r2
                            fx += fs * rx
                            fy += fs * ry
                            fz += fs * rz
        qi = charges[i]
        forces[i, 0] = qi * fx
        forces[i, 1] = qi * fy
        forces[i, 2] = qi * fz
        e_part[i] = 0.5 * qi * e
        min_r2[i] = mr2
    energy = 0.0
    mr = np.inf
    for i in range(n):
        energy += e_part[i]
        if min_r2[i] < mr:
            mr = min_r2[i]
    return energy, mr


# Cost of the half-shell cell kernel (seconds, wall time of one thread on the development
# machine, fitted by ``benchmarks/ewald_forces.py --calibrate``; docs/performance.md), per
# particle per full-shell z-stripe of cells ((2·reach+1)² of them), candidate and pair inside
# r_cut (the half-shell kernel visits about half of each).
C_STRIPE = 1.35e-8
C_CANDIDATE = 2.52e-9
C_PAIR = 3.86e-9


def cell_grid_options(box_length: float, r_cut: float, n_particles: int):
    """Admissible (n_cells, reach): sub-cells of side ≥ r_cut/reach scanned ±reach."""
    out = []
    if not (r_cut > 0 and r_cut <= 0.5 * box_length):
        return out
    cap = max(3, int(round(n_particles ** (1.0 / 3.0))) * 2)
    for reach in (1, 2, 3):
        nc = int(box_length * reach // r_cut)
        while nc > 0 and box_length / nc * reach < r_cut:
            nc -= 1
        nc = min(nc, cap * reach)
        if nc >= 2 * reach + 1:
            out.append((nc, reach))
    return out


def cell_cost(box_length: float, r_cut: float, n_particles: int, n_cells: int,
              reach: int) -> float:
    """Modelled seconds of one cell-kernel call:
    N (C_STRIPE nb² + C_CANDIDATE nb³ n ℓ³ + C_PAIR (4π/3) n r_c³), nb = 2·reach+1, ℓ = L/n_c."""
    density = n_particles / box_length**3
    side = box_length / n_cells
    nb = 2 * reach + 1
    inside = (4.0 / 3.0) * math.pi * density * r_cut**3
    return n_particles * (C_STRIPE * nb * nb + C_CANDIDATE * nb**3 * density * side**3
                          + C_PAIR * inside)


def cell_grid(box_length: float, r_cut: float, n_particles: int) -> tuple[int, int]:
    """Cheapest (n_cells, reach) by ``cell_cost``, or (0, 0) if the image kernel is needed
    (fewer than 2·reach+1 cells fit, i.e. r_cut > L/3, or r_cut > L/2)."""
    opts = cell_grid_options(box_length, r_cut, n_particles)
    if not opts:
        return 0, 0
    return min(opts, key=lambda o: cell_cost(box_length, r_cut, n_particles, *o))


_TABLES: dict = {}


def _erfc_table_for(x_max: float) -> np.ndarray:
    key = round(x_max, 12)
    tab = _TABLES.get(key)
    if tab is None:
        if len(_TABLES) > 32:
            _TABLES.clear()
        tab = _TABLES[key] = erfc_table(x_max)
    return tab


def real_space(positions, charges, box_length, alpha, r_cut, forces, work=None):
    """Dispatch to the cell-list or the image kernel; returns (energy, min pair r²).

    ``work``: optional reusable (N_CHUNKS, N, 3) buffer for the half-shell kernel.
    """
    n = positions.shape[0]
    nc, reach = cell_grid(box_length, r_cut, n)
    if nc:
        table = _erfc_table_for(alpha * r_cut)
        if work is None or work.shape != (N_CHUNKS, n, 3):
            work = np.empty((N_CHUNKS, n, 3))
        return real_space_cells_half(positions, charges, box_length, alpha, r_cut, nc, reach,
                                     table, forces, work, alpha * r_cut <= ERFC_FAST_XMAX)
    return real_space_images(positions, charges, box_length, alpha, r_cut, forces)
