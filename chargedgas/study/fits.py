"""Fits of the contact value g_chs(ν, Γ) with honest error bars.

Model (Scheffler & Wolf)::

    y ≡ ln(g_chs / g_hs(ν)) = −Γ f(ν),       f(ν) = 1 − c0 ν^(1/3) + c1 ν^(2/3)

with Γ = q²/(d m T) (dimensionless) and g_hs(ν) = (2 − ν)/(2(1 − ν)³).  Each measured contact
value g ± σ_g becomes y ± σ_y with σ_y = σ_g / g (first-order error propagation).

Primary protocol (stated in docs/study.md and in every fit.json):

1. per ν, weighted least squares of y = −Γ f through the origin over Γ ≤ 8 → f(ν) ± σ_f;
2. weighted least squares of f(ν) = 1 − c0 ν^(1/3) + c1 ν^(2/3) over ν ≤ 0.2 → c0, c1 with
   their covariance and χ²/dof.

Errors: every fit reports the covariance from the input errors (``covariance_stat``) and, when
χ²/dof > 1, the covariance multiplied by χ²/dof (Birge ratio; ``scale="auto"``) — the data then
scatter more than their error bars admit and the error bars are widened accordingly.  The
policy is a parameter (``"auto"``, ``"always"``, ``"never"``) so that the coverage of every
policy can be tested against its exact expectation (tests/test_fits.py).

Everything here is plain numpy/scipy; no function touches a simulation.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize, stats

from chargedgas._version import __version__
from chargedgas.theory import g_hs

__all__ = [
    "ESTIMATORS",
    "PAPER",
    "ContactData",
    "Fit",
    "BarrierTable",
    "weighted_linear_fit",
    "fit_barrier_per_nu",
    "fit_f_of_nu",
    "fit_global",
    "fit_constrained",
    "square_relation_test",
    "compare_nested",
    "BarrierModel",
    "BARRIER_MODELS",
    "fit_barrier_model",
    "PROTOCOLS",
    "run_protocol",
    "fit_study",
]

#: Estimators of g(d⁺) written by chargedgas.statepoint (key prefix ``g_contact_``).
ESTIMATORS = ("collisions", "virial", "structure")

#: The paper's numbers (eq. fit of the seed paper), for comparisons.
PAPER = {"c0": {"value": 2.40, "error": 0.15}, "c1": {"value": 1.44, "error": 0.15},
         "nu_max": 0.2, "gamma_max": 8.0}

_SCALES = ("auto", "always", "never")
_SCALE_TEXT = {"auto": "errors scaled by √(χ²/dof) when χ²/dof > 1",
               "always": "errors always scaled by √(χ²/dof)",
               "never": "errors from the input error bars only"}


# --------------------------------------------------------------------------------------------
# data
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ContactData:
    """Measured contact values at equilibrium state points.

    Arrays of equal length: packing fraction ν, coupling Γ = q²/(d m T), contact value g and its
    standard error.  ``y = ln(g/g_hs(ν))`` and ``y_error = g_error/g`` are derived.
    """

    packing_fraction: np.ndarray
    coupling: np.ndarray
    g: np.ndarray
    g_error: np.ndarray
    excluded: tuple = ()
    coupling_target: np.ndarray | None = None

    def __post_init__(self):
        arrays = [np.asarray(a, dtype=float).ravel() for a in
                  (self.packing_fraction, self.coupling, self.g, self.g_error)]
        if len({a.size for a in arrays}) != 1:
            raise ValueError("packing_fraction, coupling, g and g_error must have equal length, "
                             f"got {[a.size for a in arrays]}")
        nu, gam, g, err = arrays
        if np.any(~np.isfinite(np.concatenate(arrays))):
            raise ValueError("contact data contain NaN or inf; only finite values are allowed")
        if np.any((nu <= 0) | (nu >= 0.74)):
            raise ValueError("packing fractions must lie in (0, 0.74)")
        if np.any(gam < 0):
            raise ValueError("couplings must be >= 0")
        if np.any(g <= 0):
            raise ValueError("contact values g must be > 0 (ln g is fitted); drop points "
                             "without collisions before fitting")
        if np.any(err <= 0):
            raise ValueError("g_error must be > 0 for every point (weights are 1/σ²)")
        for name, a in zip(("packing_fraction", "coupling", "g", "g_error"), arrays,
                           strict=True):
            object.__setattr__(self, name, a)
        if self.coupling_target is not None:
            ct = np.asarray(self.coupling_target, dtype=float).ravel()
            if ct.size != nu.size or not np.all(np.isfinite(ct)):
                raise ValueError("coupling_target must be finite and as long as coupling")
            object.__setattr__(self, "coupling_target", ct)

    @property
    def selection_coupling(self) -> np.ndarray:
        """The Γ used to select points for a protocol (Γ ≤ 8 etc.): the target coupling of the
        grid when known — the measured Γ scatters around it by a few per cent, and a point
        must not drop out of a range because its run came out slightly colder — else the
        measured one.  Fits always use the measured Γ."""
        return self.coupling if self.coupling_target is None else self.coupling_target

    def __len__(self) -> int:
        return int(self.g.size)

    @property
    def y(self) -> np.ndarray:
        """ln(g / g_hs(ν))."""
        return np.log(self.g / g_hs(self.packing_fraction))

    @property
    def y_error(self) -> np.ndarray:
        """σ_y = σ_g / g."""
        return self.g_error / self.g

    def select(self, mask) -> ContactData:
        mask = np.asarray(mask, dtype=bool)
        ct = None if self.coupling_target is None else self.coupling_target[mask]
        return ContactData(self.packing_fraction[mask], self.coupling[mask], self.g[mask],
                           self.g_error[mask], self.excluded, ct)

    @classmethod
    def from_records(cls, records: Iterable[Mapping], estimator: str = "collisions",
                     measured_coupling: bool = True) -> ContactData:
        """Build from state-point dicts (``StatePointResult.to_dict()``).

        ``estimator`` is one of ESTIMATORS; the keys read are ``g_contact_<estimator>`` and
        ``g_contact_<estimator>_error``.  Γ is the measured coupling (``coupling``) unless
        ``measured_coupling=False`` (then ``coupling_target``); the target coupling is kept
        for selecting Γ ranges (``selection_coupling``).  Points whose value or error is
        missing, non-finite or non-positive cannot enter a fit of ln g; they are dropped and
        listed in ``excluded`` as (ν, Γ, reason).
        """
        if estimator not in ESTIMATORS:
            raise ValueError(f"estimator must be one of {ESTIMATORS}, got {estimator!r}")
        key = f"g_contact_{estimator}"
        gkey = "coupling" if measured_coupling else "coupling_target"
        cols: list[list[float]] = [[], [], [], []]
        targets: list[float] = []
        excluded = []
        for r in records:
            nu, gam = r.get("packing_fraction"), r.get(gkey)
            g, err = r.get(key), r.get(key + "_error")
            vals = [nu, gam, g, err]
            if any(v is None for v in vals) or not all(np.isfinite(np.asarray(vals, float))):
                excluded.append((nu, gam, f"{key} missing or not finite"))
                continue
            if g <= 0 or err <= 0:
                excluded.append((nu, gam, f"{key}={g}, error={err}: not > 0"))
                continue
            for c, v in zip(cols, vals, strict=True):
                c.append(float(v))
            tg = r.get("coupling_target")
            targets.append(float(gam) if tg is None else float(tg))
        return cls(*[np.array(c, dtype=float) for c in cols], excluded=tuple(excluded),
                   coupling_target=np.array(targets, dtype=float))


# --------------------------------------------------------------------------------------------
# generic weighted fits
# --------------------------------------------------------------------------------------------
@dataclass
class Fit:
    """Result of a weighted least-squares fit.

    ``covariance`` is the one to quote: ``covariance_stat`` (from the input errors alone)
    multiplied by χ²/dof when ``scaled`` is True.
    """

    names: tuple
    values: np.ndarray
    covariance: np.ndarray
    covariance_stat: np.ndarray
    chi2: float
    dof: int
    scaled: bool
    n_points: int
    extra: dict = field(default_factory=dict)

    @property
    def chi2_dof(self) -> float:
        return self.chi2 / self.dof if self.dof > 0 else float("nan")

    @property
    def p_value(self) -> float:
        """Probability of a χ² at least this large if the model and the errors are right."""
        return float(stats.chi2.sf(self.chi2, self.dof)) if self.dof > 0 else float("nan")

    def value(self, name: str) -> float:
        return float(self.values[self.names.index(name)])

    def error(self, name: str) -> float:
        i = self.names.index(name)
        return float(math.sqrt(self.covariance[i, i]))

    def error_stat(self, name: str) -> float:
        i = self.names.index(name)
        return float(math.sqrt(self.covariance_stat[i, i]))

    def correlation(self) -> np.ndarray:
        s = np.sqrt(np.diag(self.covariance))
        return self.covariance / np.outer(s, s)

    def to_dict(self) -> dict:
        out = {n: {"value": self.value(n), "error": self.error(n),
                   "error_stat": self.error_stat(n)} for n in self.names}
        out.update(covariance=self.covariance.tolist(), correlation=self.correlation().tolist(),
                   chi2=self.chi2, dof=self.dof, chi2_dof=_nan_to_none(self.chi2_dof),
                   p_value=_nan_to_none(self.p_value), errors_scaled_by_chi2_dof=self.scaled,
                   n_points=self.n_points)
        out.update(self.extra)
        return out


def _nan_to_none(x):
    return None if x is None or not np.isfinite(x) else float(x)


def _scale_covariance(cov: np.ndarray, chi2: float, dof: int, scale: str):
    if scale not in _SCALES:
        raise ValueError(f"scale must be one of {_SCALES}, got {scale!r}")
    if dof <= 0 or scale == "never":
        return cov, False
    r = chi2 / dof
    if scale == "always" or r > 1.0:
        return cov * r, True
    return cov, False


def weighted_linear_fit(design, target, sigma, names: Sequence[str], scale: str = "auto") -> Fit:
    """Weighted linear least squares, minimise χ² = Σ ((target − design·p)/σ)².

    ``design`` is (n_points, n_params).  Solved through an SVD of the whitened design matrix
    (``scipy.linalg.lstsq``), covariance (Aᵀ W A)⁻¹.
    """
    a = np.atleast_2d(np.asarray(design, dtype=float))
    b = np.asarray(target, dtype=float).ravel()
    s = np.asarray(sigma, dtype=float).ravel()
    if a.shape[0] != b.size or b.size != s.size:
        raise ValueError(f"design {a.shape}, target {b.shape}, sigma {s.shape} do not match")
    if a.shape[1] != len(names):
        raise ValueError(f"{a.shape[1]} columns but {len(names)} names")
    if b.size < a.shape[1]:
        raise ValueError(f"{b.size} points cannot determine {a.shape[1]} parameters")
    if np.any(s <= 0) or not np.all(np.isfinite(s)):
        raise ValueError("sigma must be finite and > 0")
    aw, bw = a / s[:, None], b / s
    from scipy import linalg

    p, _, rank, _ = linalg.lstsq(aw, bw)
    if rank < a.shape[1]:
        raise ValueError("the fit is degenerate (design matrix rank deficient); need points at "
                         "more distinct abscissae")
    cov = linalg.inv(aw.T @ aw)
    chi2 = float(np.sum((bw - aw @ p) ** 2))
    dof = b.size - a.shape[1]
    covq, scaled = _scale_covariance(cov, chi2, dof, scale)
    return Fit(tuple(names), p, covq, cov, chi2, dof, scaled, int(b.size))


def weighted_nonlinear_fit(model: Callable, x, target, sigma, p0, names: Sequence[str],
                           scale: str = "auto") -> Fit:
    """Weighted nonlinear least squares (``scipy.optimize.least_squares``, trust region),
    covariance from the Jacobian at the optimum, (Jᵀ J)⁻¹ of the whitened residuals."""
    b = np.asarray(target, dtype=float).ravel()
    s = np.asarray(sigma, dtype=float).ravel()
    if b.size < len(p0):
        raise ValueError(f"{b.size} points cannot determine {len(p0)} parameters")

    def resid(p):
        return (b - model(x, *p)) / s

    sol = optimize.least_squares(resid, np.asarray(p0, dtype=float), method="lm",
                                 xtol=1e-12, ftol=1e-12)
    if not sol.success:
        raise RuntimeError(f"nonlinear fit did not converge: {sol.message}")
    jac = sol.jac
    cov = np.linalg.pinv(jac.T @ jac)
    chi2 = float(np.sum(sol.fun**2))
    dof = b.size - len(p0)
    covq, scaled = _scale_covariance(cov, chi2, dof, scale)
    return Fit(tuple(names), sol.x, covq, cov, chi2, dof, scaled, int(b.size))


# --------------------------------------------------------------------------------------------
# stage 1: f(ν) per packing fraction
# --------------------------------------------------------------------------------------------
@dataclass
class BarrierTable:
    """f(ν) ± σ_f per packing fraction from stage 1 (and the intercept, if fitted)."""

    packing_fraction: np.ndarray
    f: np.ndarray
    f_error: np.ndarray
    chi2: np.ndarray
    dof: np.ndarray
    n_points: np.ndarray
    intercept: np.ndarray | None = None
    intercept_error: np.ndarray | None = None
    #: σ_f from the input errors alone (``f_error`` is widened by √(χ²/dof) under the policy)
    f_error_stat: np.ndarray | None = None

    def to_dict(self) -> dict:
        out = {k: np.asarray(getattr(self, k)).tolist() for k in
               ("packing_fraction", "f", "f_error", "chi2", "dof", "n_points")}
        if self.f_error_stat is not None:
            out["f_error_stat"] = np.asarray(self.f_error_stat).tolist()
        if self.intercept is not None:
            out["intercept"] = self.intercept.tolist()
            out["intercept_error"] = self.intercept_error.tolist()
        return out


def _group_nu(nu: np.ndarray, decimals: int = 6):
    keys = np.round(nu, decimals)
    return np.unique(keys), keys


def fit_barrier_per_nu(data: ContactData, gamma_min: float = 0.0, gamma_max: float = 8.0,
                       intercept: bool = False, scale: str = "auto",
                       min_points: int = 1) -> BarrierTable:
    """Stage 1: for each ν, weighted least squares of y = −Γ f (or y = b − Γ f with
    ``intercept=True``) over gamma_min ≤ Γ ≤ gamma_max.

    Through the origin the solution is f = −Σ(Γ y/σ²)/Σ(Γ²/σ²), σ_f² = 1/Σ(Γ²/σ²) (times
    χ²/dof under the scale policy).  Packing fractions with fewer than ``min_points`` points
    (or fewer than 2 with an intercept) are skipped.
    """
    sel = data.selection_coupling
    m = (sel >= gamma_min) & (sel <= gamma_max) & (data.coupling > 0)
    d = data.select(m)
    nus, keys = _group_nu(d.packing_fraction)
    need = max(min_points, 2 if intercept else 1)
    rows = []
    for nu in nus:
        sel = keys == nu
        if sel.sum() < need:
            continue
        gam, y, s = d.coupling[sel], d.y[sel], d.y_error[sel]
        if intercept:
            if np.unique(np.round(gam, 9)).size < 2:
                continue
            fit = weighted_linear_fit(np.column_stack([np.ones_like(gam), -gam]), y, s,
                                      ("b", "f"), scale)
            rows.append((nu, fit.value("f"), fit.error("f"), fit.chi2, fit.dof, fit.n_points,
                         fit.value("b"), fit.error("b"), fit.error_stat("f")))
        else:
            fit = weighted_linear_fit(-gam[:, None], y, s, ("f",), scale)
            rows.append((nu, fit.value("f"), fit.error("f"), fit.chi2, fit.dof, fit.n_points,
                         np.nan, np.nan, fit.error_stat("f")))
    if not rows:
        raise ValueError(f"no packing fraction has enough points with {gamma_min} <= Γ <= "
                         f"{gamma_max}")
    r = np.array(rows, dtype=float)
    return BarrierTable(r[:, 0], r[:, 1], r[:, 2], r[:, 3], r[:, 4].astype(int),
                        r[:, 5].astype(int),
                        r[:, 6] if intercept else None, r[:, 7] if intercept else None,
                        f_error_stat=r[:, 8])


# --------------------------------------------------------------------------------------------
# stage 2 and the global fit
# --------------------------------------------------------------------------------------------
def fit_f_of_nu(packing_fraction, f, f_error, nu_max: float = 0.2, scale: str = "auto") -> Fit:
    """Stage 2: weighted least squares of f(ν) = 1 − c0 ν^(1/3) + c1 ν^(2/3) over ν ≤ nu_max.

    Linear in (c0, c1): 1 − f = c0 x − c1 x², x = ν^(1/3).
    """
    nu = np.asarray(packing_fraction, dtype=float)
    m = nu <= nu_max + 1e-12
    x = np.cbrt(nu[m])
    fit = weighted_linear_fit(np.column_stack([x, -x * x]), 1.0 - np.asarray(f)[m],
                              np.asarray(f_error)[m], ("c0", "c1"), scale)
    fit.extra["nu_max"] = nu_max
    return fit


def fit_global(data: ContactData, gamma_min: float = 0.0, gamma_max: float = 8.0,
               nu_max: float = 0.2, scale: str = "auto") -> Fit:
    """One fit of every (ν, Γ, g) at once: y = −Γ (1 − c0 x + c1 x²), x = ν^(1/3).

    Linear in (c0, c1): y + Γ = c0 Γ x − c1 Γ x².
    """
    sel = data.selection_coupling
    m = ((sel >= gamma_min) & (sel <= gamma_max)
         & (data.packing_fraction <= nu_max + 1e-12))
    d = data.select(m)
    x, gam = np.cbrt(d.packing_fraction), d.coupling
    fit = weighted_linear_fit(np.column_stack([gam * x, -gam * x * x]), d.y + gam, d.y_error,
                              ("c0", "c1"), scale)
    fit.extra.update(nu_max=nu_max, gamma_min=gamma_min, gamma_max=gamma_max)
    return fit


def fit_constrained(packing_fraction, f, f_error, nu_max: float = 0.2,
                    scale: str = "auto") -> Fit:
    """The one-parameter form with c1 = (c0/2)²: f(ν) = (1 − a ν^(1/3))², a = c0/2.

    Nonlinear in a; fitted by ``weighted_nonlinear_fit`` started from the paper's a = 1.2.
    """
    nu = np.asarray(packing_fraction, dtype=float)
    m = nu <= nu_max + 1e-12
    x = np.cbrt(nu[m])
    fit = weighted_nonlinear_fit(lambda xx, a: (1.0 - a * xx) ** 2, x, np.asarray(f)[m],
                                 np.asarray(f_error)[m], [1.2], ("a",), scale)
    fit.extra["nu_max"] = nu_max
    return fit


def bootstrap_errors(data: ContactData, n_resamples: int = 200, seed: int = 20261212,
                     scale: str = "auto", **protocol) -> dict:
    """Statistical errors of the primary (or any ``run_protocol``) c0, c1 and constrained a by
    a parametric bootstrap: every resample draws y*_i = y_i + σ_i ε_i (ε ~ N(0, 1)) around the
    measured y = ln(g/g_hs) and runs the whole protocol again (stage-1 χ² widening and all);
    the errors are the standard deviations over resamples.

    Why: when the model does not fit (one f per ν, while f depends on Γ), the √(χ²/dof)-widened
    errors measure the lack of fit, and a fixed-weight propagation of the input errors
    understates the scatter of the estimates by 1.5–2× (the stage-1 weights fluctuate with the
    noise, and they multiply the lack of fit).  The bootstrap reproduces the scatter of
    independent data sets to within its 10 % test accuracy (tests/test_fits.py; ~9 % high
    because resampling around noisy data adds its noise once more)."""
    if isinstance(n_resamples, bool) or not isinstance(n_resamples, int) or n_resamples < 2:
        raise ValueError(f"n_resamples must be an integer >= 2, got {n_resamples!r}")
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n_resamples):
        g = data.g * np.exp(data.y_error * rng.standard_normal(len(data)))
        d = ContactData(data.packing_fraction, data.coupling, g, data.g_error * g / data.g,
                        coupling_target=data.coupling_target)
        r = run_protocol(d, scale=scale, **protocol)
        out.append((r["fit"].value("c0"), r["fit"].value("c1"),
                    r["constrained"].value("a") if r["constrained"] is not None else np.nan))
    sd = np.std(np.array(out), axis=0, ddof=1)
    return {"c0": float(sd[0]), "c1": float(sd[1]), "constrained_a": float(sd[2]),
            "n_resamples": n_resamples, "seed": seed}


def replica_scatter(records: Sequence[Mapping], estimator: str = "collisions",
                    scale: str = "auto", nu_max: float = 0.2) -> dict | None:
    """The primary protocol on each replica alone (``replica`` field of the records): values
    of c0, c1, a per replica, their standard deviation (the statistical error of one replica)
    and std/√R (that of the pooled fit).  None with fewer than two replicas that each cover at
    least three packing fractions ≤ nu_max."""
    reps: dict[int, list] = {}
    for r in records:
        reps.setdefault(int(r.get("replica", 0)), []).append(r)
    vals: dict[int, tuple] = {}
    for rep, recs in sorted(reps.items()):
        try:
            res = run_protocol(ContactData.from_records(recs, estimator), scale=scale,
                               nu_max=nu_max)
        except (ValueError, RuntimeError):
            continue
        if int(np.sum(res["table"].packing_fraction <= nu_max + 1e-12)) < 3:
            continue
        vals[rep] = (res["fit"].value("c0"), res["fit"].value("c1"),
                     res["constrained"].value("a"))
    if len(vals) < 2:
        return None
    arr = np.array(list(vals.values()))
    sd = arr.std(axis=0, ddof=1)
    out = {"replicas": sorted(vals), "n_replicas": len(vals),
           "note": "primary protocol on each replica alone; std = statistical error of one "
                   "replica, std/sqrt(R) = that of the pooled fit (itself uncertain by "
                   "~1/sqrt(2(R-1)) relative)"}
    for k, name in enumerate(("c0", "c1", "constrained_a")):
        out[name] = {"values": arr[:, k].tolist(), "std": float(sd[k]),
                     "std_of_mean": float(sd[k] / math.sqrt(len(vals)))}
    return out


def square_relation_test(fit: Fit) -> dict:
    """Test of c1 = (c0/2)²: δ = c1 − c0²/4 with σ_δ² = gᵀ C g, g = (−c0/2, 1), C the
    (quoted) covariance of (c0, c1); z = δ/σ_δ."""
    c0, c1 = fit.value("c0"), fit.value("c1")
    grad = np.array([-c0 / 2.0, 1.0])
    idx = [fit.names.index("c0"), fit.names.index("c1")]
    cov = fit.covariance[np.ix_(idx, idx)]
    err = float(math.sqrt(grad @ cov @ grad))
    delta = c1 - c0 * c0 / 4.0
    z = delta / err
    return {"difference": delta, "error": err, "z_score": z,
            "p_value_two_sided": float(2.0 * stats.norm.sf(abs(z)))}


def compare_nested(restricted: Fit, full: Fit) -> dict:
    """Is the restricted model (fewer parameters) statistically worse than the full one?

    Δχ² = χ²_r − χ²_f with k = dof_r − dof_f extra constraints; p from χ²(k) (errors taken as
    right) and the F-test F = (Δχ²/k)/(χ²_f/dof_f) (errors up to a common scale).  Both use
    the unscaled χ².
    """
    k = restricted.dof - full.dof
    if k <= 0:
        raise ValueError("the restricted fit must have more degrees of freedom than the full one")
    dchi2 = restricted.chi2 - full.chi2
    out = {"delta_chi2": dchi2, "extra_constraints": k,
           "p_value_delta_chi2": float(stats.chi2.sf(max(dchi2, 0.0), k))}
    if full.dof > 0 and full.chi2 > 0:
        fstat = (dchi2 / k) / (full.chi2 / full.dof)
        out.update(f_statistic=fstat,
                   p_value_f_test=float(stats.f.sf(max(fstat, 0.0), k, full.dof)))
    return out


# --------------------------------------------------------------------------------------------
# beyond the paper: Γ-dependent barriers f(ν, Γ)
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class BarrierModel:
    """A barrier form f(ν, Γ; p) for y = −Γ f; ``p0`` starts the fit (empty: no parameter)."""

    name: str
    function: Callable
    names: tuple
    p0: tuple
    formula: str


def _f_paper(nu, gam, c0, c1):
    x = np.cbrt(nu)
    return 1.0 - c0 * x + c1 * x * x


def _kappa_d(nu, gam):
    # Debye screening of a one-component plasma: (κd)² = 4π n d² q²/T = 24 ν Γ
    return np.sqrt(24.0 * nu * gam)


def _f_dh(nu, gam):
    return 1.0 / (1.0 + _kappa_d(nu, gam))


def _f_dh_ion_sphere(nu, gam, a):
    f_inf = (1.0 - a * np.cbrt(nu)) ** 2
    s = 1.0 - f_inf
    return f_inf + s / (1.0 + _kappa_d(nu, gam) / s)


def _f_screened_power(nu, gam, a, alpha, p):
    # |α|, |p|: the unbounded optimiser may wander through negative values
    f_inf = (1.0 - a * np.cbrt(nu)) ** 2
    return f_inf + (1.0 - f_inf) / (1.0 + abs(alpha) * _kappa_d(nu, gam)) ** abs(p)


BARRIER_MODELS: dict[str, BarrierModel] = {
    m.name: m for m in (
        BarrierModel("paper", _f_paper, ("c0", "c1"), (2.4, 1.44),
                     "f = 1 − c0 ν^(1/3) + c1 ν^(2/3)  (no Γ dependence)"),
        BarrierModel("debye_huckel", _f_dh, (), (),
                     "f = 1/(1 + κd), (κd)² = 24 ν Γ  (no free parameter)"),
        BarrierModel("dh_ion_sphere", _f_dh_ion_sphere, ("a",), (1.2,),
                     "f = f∞ + s/(1 + κd/s), f∞ = (1 − a ν^(1/3))², s = 1 − f∞: Debye–Hückel "
                     "f ≈ 1 − κd at small κd, ion-sphere-like f∞(ν) at strong coupling"),
        BarrierModel("screened_power", _f_screened_power, ("a", "alpha", "p"), (1.4, 5.0, 0.7),
                     "f = f∞ + (1 − f∞)/(1 + α κd)^p, f∞ = (1 − a ν^(1/3))² (empirical "
                     "screening interpolation)"),
    )
}


@functools.lru_cache(maxsize=8192)
def _g_hnc_one(nu: float, gam: float) -> float:
    from chargedgas.theory.hnc import HNCConvergenceError, hnc_contact_values

    try:
        return float(hnc_contact_values([nu], [gam])[0])
    except (HNCConvergenceError, ValueError):
        return float("nan")


def _f_hnc_one(nu: float, gam: float) -> float:
    # same definition as chargedgas.theory.hnc.f_hnc, with both contact values cached
    return -math.log(_g_hnc_one(nu, gam) / _g_hnc_one(nu, 0.0)) / gam


def f_hnc_points(packing_fraction, coupling) -> np.ndarray:
    """HNC barrier f_HNC(ν, Γ) = −ln[g^HNC(ν, Γ)/g^HNC(ν, 0)]/Γ point by point (NaN where the
    HNC iteration does not converge); needs chargedgas.theory.hnc."""
    nu, gam = np.broadcast_arrays(np.asarray(packing_fraction, float),
                                  np.asarray(coupling, float))
    return np.array([_f_hnc_one(round(float(a), 9), round(float(b), 9))
                     for a, b in zip(nu.ravel(), gam.ravel(), strict=True)]).reshape(nu.shape)


def hnc_available() -> bool:
    try:
        import chargedgas.theory.hnc  # noqa: F401
    except ImportError:
        return False
    return True


def _f_hnc_model(nu, gam):
    return f_hnc_points(nu, gam)


def _f_hnc_scaled(nu, gam, s):
    return s * f_hnc_points(nu, gam)


def _ocp():
    try:
        from chargedgas.theory import ocp
    except ImportError:
        return None
    return ocp


def _f_ion_sphere(nu, gam):
    return _ocp().f_ion_sphere(nu) + 0.0 * gam


def _f_ion_sphere_h0(nu, gam, h0):
    return 1.0 - 2.0 * h0 * np.cbrt(nu) + 2.0 * nu + 0.0 * gam


def _f_dh_background(nu, gam):
    return _ocp().f_debye_huckel(nu, gam)


BARRIER_MODELS["ion_sphere_h0"] = BarrierModel(
    "ion_sphere_h0", _f_ion_sphere_h0, ("h0",), (1.057,),
    "f = 1 − 2 h0 ν^(1/3) + 2ν (ion-sphere form, h0 free; Salpeter h0 = 1.057)")
if _ocp() is not None:
    BARRIER_MODELS["ion_sphere"] = BarrierModel(
        "ion_sphere", _f_ion_sphere, (), (),
        "f = 1 − 2 h0 ν^(1/3) + 2ν, Salpeter h0 = 1.0573 (chargedgas.theory.ocp; no free "
        "parameter)")
    BARRIER_MODELS["debye_huckel_background"] = BarrierModel(
        "debye_huckel_background", _f_dh_background, (), (),
        "f = (1 − 8ν)/(1 + κd) (chargedgas.theory.ocp, background inside the exclusion "
        "sphere; no free parameter)")

def _f_ion_sphere_mc(nu, gam):
    return _ocp().f_ion_sphere_mc(nu, gam)


if _ocp() is not None and hasattr(_ocp(), "f_ion_sphere_mc"):
    BARRIER_MODELS["ion_sphere_mc"] = BarrierModel(
        "ion_sphere_mc", _f_ion_sphere_mc, (), (),
        "f = 1 − 2 h0_MC(Γ_OCP) ν^(1/3) + 2ν, Γ_OCP = 2 ν^(1/3) Γ, Monte Carlo OCP screening "
        "(chargedgas.theory.ocp; no free parameter)")

def _f_hnc_bridge(nu, gam, b, c):
    x = np.cbrt(nu)
    g_ocp = 2.0 * x * gam
    return f_hnc_points(nu, gam) + b * x * (1.0 - c * x) * g_ocp / (1.0 + g_ocp)


if hnc_available():
    BARRIER_MODELS["hnc_bridge"] = BarrierModel(
        "hnc_bridge", _f_hnc_bridge, ("b", "c"), (0.1, 1.0),
        "f = f_HNC(ν, Γ) + b ν^(1/3) (1 − c ν^(1/3)) Γ_OCP/(1 + Γ_OCP), Γ_OCP = 2 ν^(1/3) Γ "
        "(HNC plus an empirical bridge correction that grows ∝ Γ_OCP and saturates)")
    BARRIER_MODELS["hnc"] = BarrierModel(
        "hnc", _f_hnc_model, (), (),
        "f = f_HNC(ν, Γ): HNC contact value of charged hard spheres in a neutralising "
        "background (no free parameter)")
    BARRIER_MODELS["hnc_scaled"] = BarrierModel(
        "hnc_scaled", _f_hnc_scaled, ("s",), (1.0,), "f = s · f_HNC(ν, Γ)")


def fit_barrier_model(data: ContactData, model: BarrierModel | str, gamma_min: float = 0.0,
                      gamma_max: float = np.inf, nu_max: float = np.inf,
                      scale: str = "auto") -> Fit:
    """Fit y = −Γ f(ν, Γ; p) to every selected point at once (nonlinear least squares).

    A model without parameters is only evaluated: its χ² over all points (dof = n).
    """
    model = BARRIER_MODELS[model] if isinstance(model, str) else model
    sel = data.selection_coupling
    m = ((sel >= gamma_min) & (sel <= gamma_max) & (data.coupling > 0)
         & (data.packing_fraction <= nu_max + 1e-12))
    d = data.select(m)
    # points where a parameter-free reference (HNC) has no value are left out and counted
    probe = model.function(d.packing_fraction, d.coupling, *model.p0)
    ok = np.isfinite(probe)
    d = d.select(ok)
    if len(d) == 0:
        raise ValueError(f"model {model.name!r}: no point left to compare with")
    x = (d.packing_fraction, d.coupling)

    def y_model(xx, *p):
        return -xx[1] * model.function(xx[0], xx[1], *p)

    if not model.names:
        r = (d.y - y_model(x)) / d.y_error
        chi2 = float(np.sum(r**2))
        fit = Fit((), np.zeros(0), np.zeros((0, 0)), np.zeros((0, 0)), chi2, len(d), False,
                  len(d))
    else:
        fit = weighted_nonlinear_fit(y_model, x, d.y, d.y_error, list(model.p0), model.names,
                                     scale)
    fit.extra.update(model=model.name, formula=model.formula, gamma_min=gamma_min,
                     n_points_without_model_value=int(np.sum(~ok)),
                     gamma_max=_nan_to_none(gamma_max) if np.isfinite(gamma_max) else None,
                     nu_max=float(nu_max) if np.isfinite(nu_max) else None)
    return fit


def barrier_points(data: ContactData) -> dict:
    """f(ν, Γ) = −y/Γ point by point, with σ_f = σ_y/Γ (what figure f(ν, Γ) shows)."""
    m = data.coupling > 0
    d = data.select(m)
    return {"packing_fraction": d.packing_fraction, "coupling": d.coupling,
            "coupling_target": d.selection_coupling,
            "f": -d.y / d.coupling, "f_error": d.y_error / d.coupling}


# --------------------------------------------------------------------------------------------
# protocols
# --------------------------------------------------------------------------------------------
#: Fit protocols: name → (description, keyword arguments of run_protocol).
PROTOCOLS: dict[str, tuple[str, dict]] = {
    "primary": ("two-stage: per ν fit of ln(g/g_hs) = −Γ f through the origin over Γ ≤ 8, then "
                "f(ν) over ν ≤ 0.2", {}),
    "global": ("one global fit of all (ν, Γ ≤ 8, ν ≤ 0.2) points", {"method": "global"}),
    "gamma_le_2": ("two-stage, only Γ ≤ 2", {"gamma_max": 2.0}),
    "gamma_ge_4": ("two-stage, only 4 ≤ Γ ≤ 8", {"gamma_min": 4.0}),
    "intercept": ("two-stage with a free intercept, ln(g/g_hs) = b − Γ f", {"intercept": True}),
}


def run_protocol(data: ContactData, method: str = "two_stage", gamma_min: float = 0.0,
                 gamma_max: float = 8.0, nu_max: float = 0.2, intercept: bool = False,
                 scale: str = "auto") -> dict:
    """c0, c1 (and for two-stage the constrained a and the f(ν) table) under one protocol."""
    if method not in ("two_stage", "global"):
        raise ValueError(f"method must be 'two_stage' or 'global', got {method!r}")
    out: dict = {"method": method, "gamma_min": gamma_min, "gamma_max": gamma_max,
                 "nu_max": nu_max, "intercept": intercept, "scale": scale}
    if method == "global":
        fit = fit_global(data, gamma_min, gamma_max, nu_max, scale)
        out.update(fit=fit, table=None, constrained=None)
    else:
        table = fit_barrier_per_nu(data, gamma_min, gamma_max, intercept, scale)
        fit = fit_f_of_nu(table.packing_fraction, table.f, table.f_error, nu_max, scale)
        con = fit_constrained(table.packing_fraction, table.f, table.f_error, nu_max, scale)
        out.update(fit=fit, table=table, constrained=con)
    return out


def _vp(value: float, error: float) -> dict:
    return {"value": float(value), "error": float(error)}


def fit_study(records: Sequence[Mapping], estimator: str = "collisions", scale: str = "auto",
              parameters: Mapping | None = None, hnc: bool = True) -> dict:
    """The whole analysis of a sweep, as one JSON-ready dict (the content of fit.json).

    Top level: ``c0``, ``c1`` ({value, error}), ``covariance``, ``chi2_dof``, ``z_score``
    (of c1 = (c0/2)²), ``constrained_a`` — all of the primary protocol with the ``estimator``;
    then ``protocols`` (every variant), ``systematic`` (spread between protocols),
    ``estimators`` (primary protocol per estimator), ``barrier_models`` (Γ-dependent f),
    ``paper``, ``parameters``, ``version``.  ``hnc=False`` leaves out the (slower) HNC
    comparisons.
    """
    data = ContactData.from_records(records, estimator)
    runs, failed = {}, {}
    for name, (_, kw) in PROTOCOLS.items():
        try:
            runs[name] = run_protocol(data, scale=scale, **kw)
        except (ValueError, RuntimeError) as exc:
            if name == "primary":
                raise
            failed[name] = {"description": PROTOCOLS[name][0], "error_message": str(exc)}
    prim = runs["primary"]
    fit, table, con = prim["fit"], prim["table"], prim["constrained"]
    sq = square_relation_test(fit)
    c0, c1 = fit.value("c0"), fit.value("c1")

    protocols = {}
    for name, r in runs.items():
        entry = {"description": PROTOCOLS[name][0], **r["fit"].to_dict()}
        if r["table"] is not None:
            entry["f_table"] = r["table"].to_dict()
            entry["constrained_a"] = _vp(r["constrained"].value("a"), r["constrained"].error("a"))
        protocols[name] = entry
    protocols.update(failed)
    others = [r["fit"] for n, r in runs.items() if n != "primary"]
    sys_c0 = max((abs(f.value("c0") - c0) for f in others), default=0.0)
    sys_c1 = max((abs(f.value("c1") - c1) for f in others), default=0.0)
    a_others = [r["constrained"].value("a") for n, r in runs.items()
                if n != "primary" and r["constrained"] is not None]
    sys_a = max(abs(a - con.value("a")) for a in a_others) if a_others else 0.0

    est = {}
    for e in ESTIMATORS:
        try:
            de = ContactData.from_records(records, e)
            r = run_protocol(de, scale=scale)
        except (ValueError, RuntimeError) as exc:
            est[e] = {"error_message": str(exc)}
            continue
        est[e] = {**r["fit"].to_dict(), "f_table": r["table"].to_dict(),
                  "constrained_a": _vp(r["constrained"].value("a"), r["constrained"].error("a")),
                  "square_relation": square_relation_test(r["fit"])}

    models = {}
    for name, model in BARRIER_MODELS.items():
        if name.startswith("hnc") and not hnc:
            continue
        for label, kw in (("gamma_le_8_nu_le_0.2", {"gamma_max": 8.0, "nu_max": 0.2}),
                          ("all", {})):
            try:
                models.setdefault(name, {})[label] = fit_barrier_model(data, model, scale=scale,
                                                                       **kw).to_dict()
            except (ValueError, RuntimeError) as exc:
                models.setdefault(name, {})[label] = {"error_message": str(exc)}

    fp = barrier_points(data)
    f_points = {k: np.asarray(v).tolist() for k, v in fp.items()}
    if hnc and hnc_available():
        f_points["f_hnc"] = [_nan_to_none(v) for v in f_hnc_points(fp["packing_fraction"],
                                                                   fp["coupling"])]
    hnc_protocol = None
    if hnc and hnc_available():
        # the primary protocol applied to HNC contact values at the data's (ν, Γ), with the
        # data's relative errors as weights: what c0, c1 HNC itself implies
        fh = np.asarray([np.nan if v is None else v for v in f_points["f_hnc"]])
        ok = np.isfinite(fh)
        try:
            dh = ContactData(fp["packing_fraction"][ok], fp["coupling"][ok],
                             g_hs(fp["packing_fraction"][ok])
                             * np.exp(-fp["coupling"][ok] * fh[ok]),
                             fp["f_error"][ok] * fp["coupling"][ok]
                             * g_hs(fp["packing_fraction"][ok])
                             * np.exp(-fp["coupling"][ok] * fh[ok]),
                             coupling_target=fp["coupling_target"][ok])
            rh = run_protocol(dh, scale="never")
            hnc_protocol = {"c0": _vp(rh["fit"].value("c0"), rh["fit"].error("c0")),
                            "c1": _vp(rh["fit"].value("c1"), rh["fit"].error("c1")),
                            "constrained_a": _vp(rh["constrained"].value("a"),
                                                 rh["constrained"].error("a")),
                            "f_table": rh["table"].to_dict(),
                            "note": "primary protocol on HNC g(d+) at the data's (ν, Γ); "
                                    "errors = the data's, so only their relative weights "
                                    "matter (HNC has no noise)"}
        except (ValueError, RuntimeError) as exc:
            hnc_protocol = {"error_message": str(exc)}
    nested = compare_nested(con, fit)
    boot = bootstrap_errors(data, scale=scale, **PROTOCOLS["primary"][1])
    reps = replica_scatter(records, estimator, scale)

    def _entry(name, value, err, err_stat):
        e = {"value": float(value), "error": float(err), "error_stat": float(err_stat),
             "error_lack_of_fit": float(math.sqrt(max(err * err - err_stat * err_stat, 0.0)))}
        if reps is not None:
            e["error_replicas"] = reps[name]["std_of_mean"]
        return e

    paper_z = {k: (v - PAPER[k]["value"]) / math.hypot(err, PAPER[k]["error"])
               for k, v, err in (("c0", c0, fit.error("c0")), ("c1", c1, fit.error("c1")))}
    return {
        "c0": _entry("c0", c0, fit.error("c0"), boot["c0"]),
        "c1": _entry("c1", c1, fit.error("c1"), boot["c1"]),
        "errors": "error: quoted (input errors widened by √(χ²/dof) at each stage where it "
                  "exceeds 1 — statistics plus the lack of fit of the model); error_stat: "
                  "parametric bootstrap of the whole protocol from the input errors (what "
                  "independent repeats scatter by); error_lack_of_fit = "
                  "√(error² − error_stat²); error_replicas: std/√R of the primary protocol "
                  "on each replica alone (if ≥ 2 replicas); systematic: protocol spread",
        "covariance": fit.covariance.tolist(),
        "bootstrap": boot,
        "replica_scatter": reps,
        "correlation_c0_c1": float(fit.correlation()[0, 1]),
        "chi2": fit.chi2, "dof": fit.dof, "chi2_dof": _nan_to_none(fit.chi2_dof),
        "errors_scaled_by_chi2_dof": fit.scaled,
        "z_score": sq["z_score"],
        "square_relation": sq,
        "constrained_a": _entry("constrained_a", con.value("a"), con.error("a"),
                                boot["constrained_a"]),
        "constrained_fit": con.to_dict(),
        "constrained_vs_free": nested,
        "systematic": {"definition": "largest |value(variant) − value(primary)| over the "
                                     "protocol variants",
                       "c0": sys_c0, "c1": sys_c1, "constrained_a": sys_a},
        "protocol": f"{PROTOCOLS['primary'][0]}; estimator g_contact_{estimator}; "
                    + _SCALE_TEXT[scale],
        "estimator": estimator,
        "f_table": table.to_dict(),
        "protocols": protocols,
        "estimators": est,
        "barrier_models": models,
        "f_points": f_points,
        "hnc_primary_protocol": hnc_protocol,
        "paper": {**PAPER, "z_c0": paper_z["c0"], "z_c1": paper_z["c1"],
                  "constrained_a": 1.20},
        "n_points_used": len(data),
        "excluded_points": [list(x) for x in data.excluded],
        "parameters": dict(parameters or {}),
        "version": __version__,
    }
