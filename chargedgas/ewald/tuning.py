"""Error estimates and parameter tuning for Ewald summation (formulas: docs/ewald.md).

Accuracy is the *relative RMS force error*

    ε = sqrt(Σ_i |F_i − F_i^ref|²) / sqrt(Σ_i |F_i^ref|²).

Kolafa–Perram (Mol. Sim. 9, 351 (1992)) absolute RMS force errors, Q₂ = Σ q_i², V = L³:

    ΔF_real ≈ 2 Q₂ / sqrt(N r_c V) · exp(−α² r_c²)
    ΔF_k    ≈ 2 Q₂ α / L · sqrt(1/(π k_max N)) · exp(−(π k_max/(α L))²)      (classic Ewald)

SPME (analytic differentiation): the measured model of ``spme_error`` (pair error plus
self-force, tabulated in x = αh and p); the Deserno–Holm P3M-ik closed form is kept as
``deserno_holm_error`` for comparison (it underestimates ad-SPME by 2–9×).

Force scale: relative to the uncorrelated-gas RMS force F_gas² = (Q₂/N) 4π Q₂/(V d) the
estimates are intensive,

    ε_real = exp(−α² r_c²) sqrt(d/(π r_c)),
    ε_k    = (α/π) sqrt(L d / k_max) exp(−(π k_max/(α L))²),
    ε_mesh = sqrt(α d c_p(x)/(4π) + α⁴ σ_p(x)² d V Σq⁴/(4π Q₂²)),

and every estimate is multiplied by F_gas / F_rms, with F_rms = F_gas · sqrt(S_CS(0))
a priori (``packing_factor``), the measured value after ``Ewald.calibrate``, or the caller's
``force_scale``.

Tuning: ε_real = ε_k = SAFETY · ε/√2; over a grid of α (and of p for SPME) r_c, k_max or K
follow from the estimates, and the candidate with the least modelled time is kept
(constants measured by CPU time on the development machine):

    t_real  = cell-list model ``realspace.cell_cost`` (or the image kernel)
    t_k     = C_KVEC · N · M_k,           M_k ≈ (2π/3) k_max³ half-space vectors
    t_mesh  = (C_SPLINE p³ + C_SPLINE0) N + C_FFT K³ log₂ K³ + T_OVERHEAD
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass

import numpy as np
import scipy.fft

from chargedgas.ewald.realspace import cell_cost, cell_grid

# Deserno–Holm coefficients a_m^{(p)}, p = 1..7 (exact rationals).
_ACONS = {
    1: [2.0 / 3.0],
    2: [1.0 / 50.0, 5.0 / 294.0],
    3: [1.0 / 588.0, 7.0 / 1440.0, 21.0 / 3872.0],
    4: [1.0 / 4320.0, 3.0 / 1936.0, 7601.0 / 2271360.0, 143.0 / 28800.0],
    5: [1.0 / 23232.0, 7601.0 / 13628160.0, 143.0 / 69120.0, 517231.0 / 106536960.0,
        106640677.0 / 11737571328.0],
    6: [691.0 / 68140800.0, 13.0 / 57600.0, 47021.0 / 35512320.0, 9694607.0 / 2095994880.0,
        733191589.0 / 59609088000.0, 326190917.0 / 11700633600.0],
    7: [1.0 / 345600.0, 3617.0 / 35512320.0, 745739.0 / 838397952.0,
        56399353.0 / 12773376000.0, 25091609.0 / 1560084480.0,
        1755948832039.0 / 36229939200000.0, 4887769399.0 / 37838389248.0],
}
AUTO_ORDERS = (4, 5, 6, 7, 8)
# Tune so that the estimated error is SAFETY × accuracy: the estimates are statistical (for a
# random configuration) and scatter by ~±30 % (docs/ewald.md); measured errors on the test
# configurations stay ≤ 0.8 × accuracy with this value (docs/performance.md; 0.5 gave
# 0.3–0.6 ×, paid for on every step).
SAFETY = 0.65
# shares ε_real²/(ε_real² + ε_k²) of the error budget tried by the tuner
SPLITS = (0.2, 0.35, 0.5, 0.65, 0.8)
MAX_ORDER = 16
MAX_MESH = 320
MAX_KMAX = 100

# Cost-model constants in seconds (2-core development machine, 1 thread; docs/ewald.md);
# the SPME ones fitted by ``benchmarks/ewald_forces.py --calibrate`` (docs/performance.md).
# (the cell-list kernel's constants live in realspace.py)
C_CANDIDATE = 1.3e-9   # image kernel: per pair-image inspected
C_PAIR_EXACT = 4.0e-8  # image kernel: per pair-image inside r_cut (libm erfc)
C_KVEC = 3.2e-9        # classic: per particle per half-space k-vector
C_SPLINE = 2.30e-9     # SPME: spread + gather, per particle per p³ mesh point
C_SPLINE0 = 5.45e-7    # SPME: spread + gather, per particle (weights, indexing)
C_FFT = 1.19e-9        # SPME: forward + inverse real FFT, per K³ log₂ K³
T_OVERHEAD = 1.0e-4    # Python-level work per call


@dataclass(frozen=True)
class EwaldParameters:
    """Tuned (or overridden) parameters and their estimated relative RMS force errors."""

    method: str
    alpha: float
    r_cut: float
    k_max: int | None
    mesh: int | None
    order: int | None
    accuracy: float
    estimated_error: float
    estimated_real_error: float
    estimated_reciprocal_error: float
    estimated_cost_seconds: float
    force_scale: float
    closest_approach: float

    def as_dict(self) -> dict:
        return asdict(self)


def gas_force_scale(charges_sq_sum: float, n_particles: int, volume: float,
                    closest_approach: float) -> float:
    """F_gas = sqrt((Q₂/N) · 4π Q₂/(V d)): RMS force of uncorrelated charges beyond d."""
    return math.sqrt(charges_sq_sum / n_particles * 4.0 * math.pi * charges_sq_sum
                     / (volume * closest_approach))


def packing_factor(n_particles: int, volume: float, closest_approach: float) -> float:
    """sqrt(S_CS(0)) = (1−ν)² / sqrt(1 + 4ν + 4ν² − 4ν³ + ν⁴), ν = (π/6) n d³.

    Empirical correction of the gas force scale for hard-sphere packing: measured
    F_rms/F_gas on random non-overlapping spheres (N = 2000) is 0.95, 0.65, 0.35 at
    ν = 0.01, 0.1, 0.3, against 0.98, 0.67, 0.31 from this formula (docs/ewald.md).  The
    Carnahan–Starling S(0) is used for its shape, not derived.  Capped to ν ≤ 0.6.
    """
    nu = min(math.pi / 6.0 * n_particles / volume * closest_approach**3, 0.6)
    return (1.0 - nu) ** 2 / math.sqrt(1.0 + 4.0 * nu + 4.0 * nu**2 - 4.0 * nu**3 + nu**4)


def ocp_force_scale(temperature: float, charge_sum: float, n_particles: int,
                    volume: float) -> float:
    """F_T = sqrt(4π T Q² / (N V)): equilibrium RMS force of a one-component plasma.

    From ⟨|F_i|²⟩ = T ⟨∇_i² U⟩ (canonical equilibrium, k_B = 1) and ∇²φ = 4π Q/V at any
    point not occupied by a charge (the neutralising background); hard-core contact terms
    are neglected.  Measured at Γ = 8, ν = 0.1 (N = 500, Bussi thermostat): F_rms/F_T =
    0.9–1.1.  Zero for neutral systems (the identity then carries only contact terms).
    """
    return math.sqrt(4.0 * math.pi * temperature * charge_sum**2 / (n_particles * volume))


def combined_force_scale(f_packing: float, f_temperature: float) -> float:
    """(F_pk⁻² + F_T⁻²)^(−1/2): F_pk at weak coupling, F_T at strong coupling, below both."""
    if f_temperature <= 0.0:
        return f_packing
    return 1.0 / math.sqrt(f_packing**-2 + f_temperature**-2)


def force_scale_estimate(charges_sq_sum: float, n_particles: int, volume: float,
                         closest_approach: float) -> float:
    """A-priori RMS force: F_gas · sqrt(S_CS(0)) (see ``packing_factor``)."""
    return gas_force_scale(charges_sq_sum, n_particles, volume, closest_approach) * \
        packing_factor(n_particles, volume, closest_approach)


def real_error(alpha, r_cut, d):
    """ε_real = exp(−α² r_c²) sqrt(d/(π r_c)) (relative, Kolafa–Perram)."""
    alpha = np.asarray(alpha, float)
    r_cut = np.asarray(r_cut, float)
    return np.exp(-(alpha * r_cut) ** 2) * np.sqrt(d / (np.pi * r_cut))


def classic_error(alpha, k_max, box_length, d):
    """ε_k = (α/π) sqrt(L d/k_max) exp(−(π k_max/(α L))²) (relative, Kolafa–Perram)."""
    alpha = np.asarray(alpha, float)
    k_max = np.asarray(k_max, float)
    return (alpha / np.pi) * np.sqrt(box_length * d / k_max) * np.exp(
        -((np.pi * k_max / (alpha * box_length)) ** 2))


def deserno_holm_error(alpha, mesh, order, box_length, d):
    """ε_DH = (hα)^p sqrt(α d √(2π) Σ a_m (hα)^{2m} / (4π)) (relative; P3M-ik, p ≤ 7).

    Reported for comparison only: SPME with analytic differentiation is measured to be
    2–9× worse (docs/ewald.md), so the tuner uses ``mesh_error``.
    """
    if order not in _ACONS:
        raise ValueError(f"Deserno–Holm coefficients are tabulated for p = 1..7, got {order}")
    alpha = np.asarray(alpha, float)
    x = alpha * box_length / np.asarray(mesh, float)
    s = sum(a * x ** (2 * m) for m, a in enumerate(_ACONS[order]))
    return x**order * np.sqrt(alpha * d * math.sqrt(2.0 * math.pi) * s / (4.0 * np.pi))


@functools.cache
def _log_table(order: int):
    """(log x grid, [(log values, low slope, high slope) for c_p and σ_p])."""
    from chargedgas.ewald._spme_table import TABLE, X_GRID

    p = min(max(order, min(TABLE)), max(TABLE))
    lx = np.log(np.asarray(X_GRID))
    cols = []
    for col in TABLE[p]:
        ly = np.log(np.maximum(np.asarray(col), 1e-300))
        cols.append((ly, (ly[1] - ly[0]) / (lx[1] - lx[0]),
                     (ly[-1] - ly[-2]) / (lx[-1] - lx[-2])))
    return lx, cols


def _table_lookup(order: int, x):
    """log-log interpolation (linear extrapolation at the ends) of (c_p, σ_p) at x = αh."""
    lx, cols = _log_table(int(order))
    xv = np.log(np.asarray(x, float))
    out = []
    for ly, lo_slope, hi_slope in cols:
        y = np.interp(xv, lx, ly)
        y = np.where(xv < lx[0], ly[0] + lo_slope * (xv - lx[0]), y)
        y = np.where(xv > lx[-1], ly[-1] + hi_slope * (xv - lx[-1]), y)
        out.append(np.exp(y))
    return out[0], out[1]


def mesh_error(alpha, mesh, order, box_length, d, self_weight):
    """ε_mesh = sqrt(α d c_p(x)/(4π) + α⁴ σ_p(x)² d · self_weight/(4π)), x = αL/K.

    ``self_weight`` = V Σq⁴/Q₂² (= 1/n for equal charges); c_p, σ_p from the measured
    table (``spme_error``).  Relative to the gas force scale.
    """
    alpha = np.asarray(alpha, float)
    x = alpha * box_length / np.asarray(mesh, float)
    c, sigma = _table_lookup(int(order), x)
    return np.sqrt(alpha * d * c / (4.0 * np.pi)
                   + alpha**4 * sigma**2 * d * self_weight / (4.0 * np.pi))


def _solve_r_cut(alpha, target, d):
    """r_c with ε_real(α, r_c) = target (fixed point on r_c = sqrt(−ln(t sqrt(π r_c/d)))/α)."""
    rc = np.sqrt(-np.log(target)) / alpha
    for _ in range(30):
        arg = target * np.sqrt(np.pi * rc / d)
        rc = np.where(arg < 1.0, np.sqrt(-np.log(np.minimum(arg, 1.0 - 1e-16))) / alpha, rc * 0.5)
    return rc


def _solve_k_max(alpha, target, box_length, d):
    """Smallest integer k_max ≥ 1 with ε_k ≤ target (a number or one per α; scan,
    vectorised over α)."""
    alpha = np.atleast_1d(alpha)
    out = np.full(alpha.shape, MAX_KMAX + 1, dtype=np.int64)
    for k in range(MAX_KMAX, 0, -1):
        ok = classic_error(alpha, k, box_length, d) <= target
        out[ok] = k
    return out


def _real_cost(n, box_length, r_cut):
    nc, reach = cell_grid(box_length, r_cut, n)
    if nc:
        return cell_cost(box_length, r_cut, n, nc, reach)
    density = n / box_length**3
    inside = n * (4.0 / 3.0) * math.pi * density * r_cut**3
    n_img = math.ceil(r_cut / box_length + 0.5)
    return C_CANDIDATE * n * n * (2 * n_img + 1) ** 3 + C_PAIR_EXACT * inside


def _fast_mesh(k_needed: float, order: int) -> int:
    return _next_fast_len(max(int(math.ceil(k_needed)), order, 4))


@functools.lru_cache(maxsize=1024)
def _next_fast_len(k: int) -> int:
    """scipy's next FFT-friendly length ≥ k (cached: the tuner asks for ~10⁴ per call)."""
    return int(scipy.fft.next_fast_len(k, real=True))


def tune(box_length: float, n_particles: int, accuracy: float, method: str,
         closest_approach: float = 1.0, force_scale_ratio: float = 1.0, alpha=None,
         r_cut=None, k_max=None, mesh=None, order=None, force_scale: float = 1.0,
         self_weight: float | None = None):
    """Cheapest parameters meeting ``accuracy`` by the estimates above.

    ``force_scale_ratio`` = F_rms(estimate)/F_rms(actual) multiplies every relative
    estimate (1 when the gas estimate is used).  Fixed parameters (not None) are kept; the
    others are tuned around them.  If the fixed ones make the accuracy unreachable the best
    candidate is still returned and its ``estimated_error`` exceeds ``accuracy``.
    """
    L = float(box_length)
    d = float(closest_approach)
    if self_weight is None:
        self_weight = L**3 / n_particles
    total = SAFETY * accuracy / force_scale_ratio
    # the real/reciprocal split of the error budget ε_real² + ε_k² = total² is tuned too
    free = alpha is None and r_cut is None and k_max is None and mesh is None
    shares = SPLITS if free else (0.5,)
    if method != "auto":
        methods = [method]
    elif mesh is not None or order is not None:
        methods = ["spme"]
    elif k_max is not None:
        methods = ["classic"]
    else:
        methods = ["classic", "spme"]
    orders = [int(order)] if order is not None else list(AUTO_ORDERS)
    # the (α, r_c) grid of every share first, so that the k_max / mesh searches run once over
    # all shares (elementwise the same arithmetic as one share at a time) and each r_c's
    # real-space cost is modelled once, not once per method and order
    grid = []
    for share in shares:
        t_real = total * math.sqrt(share)
        t_k = total * math.sqrt(1.0 - share)
        if alpha is not None:
            alphas = np.array([float(alpha)])
        elif r_cut is not None:
            # α from the real-space budget at the given cutoff
            alphas = np.array([math.sqrt(max(-math.log(
                min(t_real * math.sqrt(math.pi * r_cut / d), 0.5)), 1e-6)) / r_cut])
        else:
            alphas = np.geomspace(0.3 / L, 20.0 / d, 240)
        if r_cut is not None:
            rcs = np.full(alphas.shape, float(r_cut))
        else:
            rcs = _solve_r_cut(alphas, t_real, d)
        grid.append((alphas, rcs, t_k))
    all_alphas = np.concatenate([g[0] for g in grid])
    all_targets = np.concatenate([np.full(g[0].shape, g[2]) for g in grid])
    bounds = np.cumsum([0] + [g[0].shape[0] for g in grid])
    real_costs: dict = {}

    def real_cost(rc):
        c = real_costs.get(rc)
        if c is None:
            c = real_costs[rc] = _real_cost(n_particles, L, rc)
        return c

    k_all = {}
    # a fixed k_max or mesh: only the α whose reciprocal estimate meets its budget are
    # candidates (without this check the cheapest α is the largest on the grid, whatever
    # the error); ``rec_err`` keeps the estimates for the fallback below
    rec_ok = {}
    rec_err = {}
    for meth in methods:
        if meth == "classic":
            if k_max is not None:
                k_all["classic"] = np.full(all_alphas.shape, int(k_max), dtype=np.int64)
                rec_err["classic"] = classic_error(all_alphas, int(k_max), L, d)
                rec_ok["classic"] = rec_err["classic"] <= all_targets
            else:
                k_all["classic"] = _solve_k_max(all_alphas, all_targets, L, d)
        elif mesh is not None:
            for p in orders:
                k_all[p] = np.full(all_alphas.shape, int(mesh), dtype=np.int64)
                rec_err[p] = mesh_error(all_alphas, int(mesh), p, L, d, self_weight)
                rec_ok[p] = rec_err[p] <= all_targets
        else:
            k_all.update(_mesh_for_orders(all_alphas, all_targets, orders, L, d, self_weight))
    best = None
    for s, (alphas, rcs, _) in enumerate(grid):
        sl = slice(bounds[s], bounds[s + 1])
        for meth in methods:
            if meth == "classic":
                kms = k_all["classic"][sl]
                ok = rec_ok["classic"][sl] if "classic" in rec_ok else None
                for t, (a, rc, km) in enumerate(zip(alphas, rcs, kms, strict=True)):
                    if km > MAX_KMAX or (ok is not None and not ok[t]):
                        continue
                    mk = (2.0 * math.pi / 3.0) * km**3
                    cost = real_cost(rc) + C_KVEC * n_particles * mk + T_OVERHEAD
                    cand = (cost, meth, a, rc, int(km), None, None)
                    if best is None or cand[0] < best[0]:
                        best = cand
            else:
                for p in orders:
                    kks = k_all[p][sl]
                    ok = rec_ok[p][sl] if p in rec_ok else None
                    for t, (a, rc, kk) in enumerate(zip(alphas, rcs, kks, strict=True)):
                        if kk == 0 or (ok is not None and not ok[t]):
                            continue
                        kk = int(kk)
                        cost = _spme_cost(real_cost(rc), p, kk, n_particles)
                        cand = (cost, meth, a, rc, None, kk, p)
                        if best is None or cand[0] < best[0]:
                            best = cand
    if best is None and rec_err:
        # the fixed k_max/mesh cannot meet the budget at any α: the least estimated error
        best_err = math.inf
        for key, errs in rec_err.items():
            for s, (alphas, rcs, _) in enumerate(grid):
                for t, (a, rc) in enumerate(zip(alphas, rcs, strict=True)):
                    e = math.hypot(float(real_error(a, rc, d)), float(errs[bounds[s] + t]))
                    if e < best_err:
                        best_err = e
                        kk = int(k_all[key][bounds[s] + t])
                        if key == "classic":
                            mk = (2.0 * math.pi / 3.0) * kk**3
                            cost = real_cost(rc) + C_KVEC * n_particles * mk + T_OVERHEAD
                            best = (cost, "classic", a, rc, kk, None, None)
                        else:
                            cost = (real_cost(rc) + (C_SPLINE * key**3 + C_SPLINE0) * n_particles
                                    + C_FFT * kk**3 * math.log2(kk**3) + T_OVERHEAD)
                            best = (cost, "spme", a, rc, None, kk, key)
    if best is None:
        raise ValueError(
            f"accuracy {accuracy:g} is out of reach within k_max ≤ {MAX_KMAX} / mesh ≤ "
            f"{MAX_MESH} for box length {L:g}; fix alpha/r_cut or use another method")
    cost, meth, a, rc, km, kk, p = best
    e_real = float(real_error(a, rc, d)) * force_scale_ratio
    if meth == "classic":
        e_k = float(classic_error(a, km, L, d)) * force_scale_ratio
    else:
        e_k = float(mesh_error(a, kk, p, L, d, self_weight)) * force_scale_ratio
    return EwaldParameters(
        method=meth, alpha=float(a), r_cut=float(rc), k_max=km, mesh=kk, order=p,
        accuracy=float(accuracy), estimated_error=math.hypot(e_real, e_k),
        estimated_real_error=e_real, estimated_reciprocal_error=e_k,
        estimated_cost_seconds=float(cost), force_scale=float(force_scale),
        closest_approach=d)


def _mesh_for_orders(alphas, target, orders, box_length: float, d: float,
                     self_weight: float) -> dict:
    """``_mesh_for`` for several orders at once: {p: K per α}.  One bisection over the
    stacked (order, α) elements, with ``_table_lookup`` and ``mesh_error`` written out
    elementwise (the same operations on each element, the order's table for its segment),
    so every K is bitwise the one ``_mesh_for`` gives (tests/test_ewald.py); numpy's
    per-call overhead, most of the tuner's time, is paid once instead of once per order."""
    alphas = np.atleast_1d(np.asarray(alphas, float))
    target = np.broadcast_to(np.asarray(target, float), alphas.shape)
    orders = [int(p) for p in orders]
    n = alphas.shape[0]
    seg = [r * n for r in range(len(orders) + 1)]
    a = np.tile(alphas, len(orders))
    tgt = np.tile(target, len(orders))
    lx = None
    cols = []  # per column (c_p, σ_p): (ly per order, ly[0], low slope, ly[-1], high slope)
    for k in range(2):
        lys, y0, s0, y1, s1 = [], [], [], [], []
        for r, p in enumerate(orders):
            lx, tab = _log_table(p)
            ly, lo_slope, hi_slope = tab[k]
            m = seg[r + 1] - seg[r]
            lys.append(ly)
            y0.append(np.full(m, ly[0]))
            s0.append(np.full(m, lo_slope))
            y1.append(np.full(m, ly[-1]))
            s1.append(np.full(m, hi_slope))
        cols.append((lys, np.concatenate(y0), np.concatenate(s0), np.concatenate(y1),
                     np.concatenate(s1)))
    # the α-only factors of mesh_error, hoisted out of the loop (the same values)
    ad = a * d
    a4 = a**4
    lo = np.full(a.shape, 1e-6)
    hi = np.full(a.shape, 4.0)
    for _ in range(60):
        mid = np.sqrt(lo * hi)
        x = a * box_length / (box_length * a / mid)  # mesh_error's x at K = Lα/mid
        xv = np.log(x)
        vals = []
        for lys, y0, s0, y1, s1 in cols:
            y = np.empty(a.shape)
            for r, ly in enumerate(lys):
                y[seg[r]:seg[r + 1]] = np.interp(xv[seg[r]:seg[r + 1]], lx, ly)
            y = np.where(xv < lx[0], y0 + s0 * (xv - lx[0]), y)
            y = np.where(xv > lx[-1], y1 + s1 * (xv - lx[-1]), y)
            vals.append(np.exp(y))
        c, sigma = vals
        err = np.sqrt(ad * c / (4.0 * np.pi)
                      + a4 * sigma**2 * d * self_weight / (4.0 * np.pi))
        ok = err <= tgt
        lo = np.where(ok, mid, lo)
        hi = np.where(ok, hi, mid)
    k_needed = box_length * a / lo
    out = {}
    for r, p in enumerate(orders):
        kr = np.zeros(n, dtype=np.int64)
        for i, kn in enumerate(k_needed[seg[r]:seg[r + 1]]):
            if kn <= MAX_MESH:
                k = _fast_mesh(kn, p)
                kr[i] = k if k <= MAX_MESH else 0
        out[p] = kr
    return out


def _spme_cost(real, order: int, mesh: int, n_particles: int) -> float:
    """Modelled SPME call: real-space cost + splines + FFT + overhead (module docstring)."""
    return (real + (C_SPLINE * order**3 + C_SPLINE0) * n_particles
            + C_FFT * mesh**3 * math.log2(mesh**3) + T_OVERHEAD)


def _mesh_for(alphas, target, order: int, box_length: float, d: float,
              self_weight: float):
    """Smallest FFT-friendly K per α with ε_mesh ≤ target (a number or one per α); 0 where
    beyond MAX_MESH."""
    alphas = np.atleast_1d(np.asarray(alphas, float))
    # ε_mesh grows monotonically with x = hα: bisect on log x, vectorised over α
    lo = np.full(alphas.shape, 1e-6)
    hi = np.full(alphas.shape, 4.0)
    for _ in range(60):
        mid = np.sqrt(lo * hi)
        ok = mesh_error(alphas, box_length * alphas / mid, order, box_length, d,
                        self_weight) <= target
        lo = np.where(ok, mid, lo)
        hi = np.where(ok, hi, mid)
    k_needed = box_length * alphas / lo
    out = np.zeros(alphas.shape, dtype=np.int64)
    for i, kn in enumerate(k_needed):
        if kn <= MAX_MESH:
            k = _fast_mesh(kn, order)
            out[i] = k if k <= MAX_MESH else 0
    return out
