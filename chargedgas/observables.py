"""Estimators of the gas's observables from engine accumulators and configurations.

Everything here returns plain floats, numpy arrays or small dataclasses.  Error bars are
standard errors of the mean from blocking (Flyvbjerg & Petersen, J. Chem. Phys. 91, 461
(1989)): correlated series are averaged in blocks of doubling length until the block means
are independent; the error estimate is read at the plateau.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


def block_average(series, n_blocks: int | None = None) -> tuple[float, float]:
    """Mean of a (possibly correlated) time series and its standard error.

    With ``n_blocks`` given, the series is cut into that many equal consecutive blocks and the
    error is std(block means, ddof=1)/√n_blocks (plain batch means).  Otherwise the
    Flyvbjerg–Petersen blocking transformation is applied and the largest error estimate
    among levels that still have ≥ 16 blocks is returned (a conservative plateau value).
    A series of fewer than 2 values has error ``nan``.
    """
    x = np.asarray(series, dtype=float).ravel()
    if x.size == 0:
        raise ValueError("block_average needs a non-empty series")
    mean = float(x.mean())
    if x.size < 2:
        return mean, math.nan
    if n_blocks is not None:
        if n_blocks < 2 or n_blocks > x.size:
            raise ValueError(f"n_blocks must be in [2, {x.size}], got {n_blocks}")
        m = x.size // n_blocks
        means = x[: m * n_blocks].reshape(n_blocks, m).mean(axis=1)
        return mean, float(means.std(ddof=1) / math.sqrt(n_blocks))
    errors = []
    y = x.copy()
    while y.size >= 16:
        errors.append(y.std(ddof=1) / math.sqrt(y.size))
        if y.size % 2:
            y = y[:-1]
        y = 0.5 * (y[0::2] + y[1::2])
    if not errors:
        return mean, float(x.std(ddof=1) / math.sqrt(x.size))
    return mean, float(max(errors))


def ratio_error(num, den, num_err, den_err, cov: float = 0.0) -> float:
    """Standard error of num/den by linear error propagation."""
    r = num / den
    rel2 = (num_err / num) ** 2 + (den_err / den) ** 2 - 2 * cov / (num * den)
    return float(abs(r) * math.sqrt(max(rel2, 0.0)))


# --- pair distribution near contact -------------------------------------------------------

@njit(cache=True, inline="always")
def _bin_pair(pos, i, j, box, r_min, r_max2, dr, nbins, hist):
    """Add the minimum-image distance of the pair (i, j) to ``hist`` if r_min ≤ r < r_max."""
    r2 = 0.0
    for k in range(3):
        dx = pos[i, k] - pos[j, k]
        dx -= box * np.floor(dx / box + 0.5)
        r2 += dx * dx
    if r2 < r_max2:
        b = int((r2**0.5 - r_min) / dr)
        if 0 <= b < nbins:
            hist[b] += 1


@njit(cache=True)
def _pair_histogram(pos, box, r_min, r_max, nbins, hist):
    """Add the minimum-image pair distances r_min ≤ r < r_max (each pair once) to ``hist``."""
    n = pos.shape[0]
    nc = int(box / r_max)
    dr = (r_max - r_min) / nbins
    r_max2 = r_max * r_max
    if nc < 3:
        for i in range(n):
            for j in range(i + 1, n):
                _bin_pair(pos, i, j, box, r_min, r_max2, dr, nbins, hist)
        return
    cell = box / nc
    head = np.full(nc * nc * nc, -1, dtype=np.int64)
    nxt = np.full(n, -1, dtype=np.int64)
    ci = np.empty((n, 3), dtype=np.int64)
    for i in range(n):
        for k in range(3):
            ci[i, k] = int(pos[i, k] / cell) % nc
        c = (ci[i, 0] * nc + ci[i, 1]) * nc + ci[i, 2]
        nxt[i] = head[c]
        head[c] = i
    for i in range(n):
        for ax in range(-1, 2):
            for ay in range(-1, 2):
                for az in range(-1, 2):
                    c = (((ci[i, 0] + ax) % nc) * nc + (ci[i, 1] + ay) % nc) * nc + (
                        ci[i, 2] + az
                    ) % nc
                    j = head[c]
                    while j >= 0:
                        if j > i:
                            _bin_pair(pos, i, j, box, r_min, r_max2, dr, nbins, hist)
                        j = nxt[j]


class PairCorrelation:
    """Radial distribution function g(r) on r ∈ [r_min, r_max) and its contact value g(d⁺).

    ``compute(system, reset=True)`` histograms pair distances of one configuration (a
    :class:`~chargedgas.state.State`, an ``ase.Atoms`` or a ``(box_length, positions)`` tuple)
    and accumulates over calls with ``reset=False``.  Normalisation, for N particles in V:

        g(r_b) = H_b / (M · (N(N−1)/2) · v_b / V),   v_b = (4π/3)(r_{b+1}³ − r_b³),

    with M the number of frames.  ``contact_value`` fits a quadratic in r − d (weighted by the
    Poisson counting error of each bin) to ln y(r), y(r) = g(r)·exp(Γ d/r), in the bins within
    ``width`` of contact and evaluates it at r = d, then returns y(d)·exp(−Γ): with
    Γ = q²/(d m T) the factor removes the Boltzmann factor of the bare pair repulsion, whose
    steep fall near contact a low-order polynomial would not follow (Γ = 0 for hard spheres).
    Bias: the neglected cubic term of ln y over the window.  Measured on elastic hard spheres
    (studies/enskog_limits.py): ≤ 0.5 % for width 0.15 d up to ν = 0.45, where a straight
    line in g over 0.1 d is 5 % low.  Frames from one run are correlated, so the counting
    error is a lower bound of the true error.
    """

    def __init__(self, bins: int = 50, r_max: float = 1.5, r_min: float = 1.0) -> None:
        if bins < 2 or not (r_max > r_min >= 0):
            raise ValueError(
                "need bins ≥ 2 and r_max > r_min ≥ 0, "
                f"got bins={bins}, r_min={r_min}, r_max={r_max}"
            )
        self.bins, self.r_max, self.r_min = int(bins), float(r_max), float(r_min)
        self._hist = np.zeros(self.bins, dtype=np.int64)
        self._frames = 0
        self._pairs_per_volume = 0.0

    def __repr__(self) -> str:
        return f"PairCorrelation(bins={self.bins}, r_max={self.r_max}, r_min={self.r_min})"

    @staticmethod
    def _coerce(system) -> tuple[float, np.ndarray]:
        if isinstance(system, tuple):
            box, pos = system
            return float(box), np.ascontiguousarray(pos, dtype=float)
        if hasattr(system, "box_length"):
            return system.box_length, np.ascontiguousarray(system.positions, dtype=float)
        if hasattr(system, "get_cell"):
            from chargedgas.state import State

            s = State.from_atoms(system)
            return s.box_length, s.positions
        raise ValueError("system must be a State, an ase.Atoms or a (box_length, positions) tuple")

    def compute(self, system, reset: bool = True) -> PairCorrelation:
        box, pos = self._coerce(system)
        if self.r_max > box / 2:
            raise ValueError(f"r_max={self.r_max} must be ≤ half the box length {box / 2:g}")
        if reset:
            self._hist[:] = 0
            self._frames = 0
            self._pairs_per_volume = 0.0
        pos = pos % box
        _pair_histogram(pos, box, self.r_min, self.r_max, self.bins, self._hist)
        n = pos.shape[0]
        self._frames += 1
        self._pairs_per_volume += 0.5 * n * (n - 1) / box**3
        return self

    def _require(self) -> None:
        if self._frames == 0:
            raise ValueError("call compute() first")

    @property
    def edges(self) -> np.ndarray:
        return np.linspace(self.r_min, self.r_max, self.bins + 1)

    @property
    def r(self) -> np.ndarray:
        """Volume-weighted bin centres, ((r_b³ + r_{b+1}³)/2)^(1/3)."""
        e = self.edges
        return np.cbrt(0.5 * (e[1:] ** 3 + e[:-1] ** 3))

    @property
    def _ideal(self) -> np.ndarray:
        e = self.edges
        return self._pairs_per_volume * 4.0 * np.pi / 3.0 * (e[1:] ** 3 - e[:-1] ** 3)

    @property
    def counts(self) -> np.ndarray:
        self._require()
        return self._hist.copy()

    @property
    def rdf(self) -> np.ndarray:
        self._require()
        return self._hist / self._ideal

    def contact_value(self, width: float = 0.15, coupling: float = 0.0, d: float = 1.0,
                      order: int = 2):
        """g(d⁺) and its counting standard error from a weighted polynomial fit (degree
        ``order``) of ln y(r), y = g(r) e^{Γ d/r}, over d ≤ r < d + width (class docstring)."""
        self._require()
        if order not in (1, 2):
            raise ValueError(f"order must be 1 or 2, got {order}")
        r = self.r
        sel = (self.edges[:-1] >= d - 1e-12) & (self.edges[1:] <= d + width + 1e-12)
        sel &= self._hist > 0
        if sel.sum() < order + 2:
            raise ValueError(
                f"the contact fit window must hold at least {order + 2} non-empty bins"
            )
        boltz = np.exp(coupling * d / r[sel])
        y = self.rdf[sel] * boltz
        # relative counting error of a bin = 1/√H, which is the absolute error of ln y
        sigma = 1.0 / np.sqrt(self._hist[sel])
        x = r[sel] - d
        a = np.vander(x, order + 1, increasing=True) / sigma[:, None]
        b = np.log(y) / sigma
        cov = np.linalg.inv(a.T @ a)
        coef = cov @ (a.T @ b)
        g0 = math.exp(coef[0] - coupling)
        return float(g0), float(g0 * math.sqrt(cov[0, 0]))

    def plot(self, ax=None):
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots()
        ax.plot(self.r, self.rdf, drawstyle="steps-mid")
        ax.set_xlabel("r / d")
        ax.set_ylabel("g(r)")
        return ax
