"""Tests of the charged integrator (chargedgas.dynamics): exact results, Δt scaling, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import erfc

from chargedgas.dynamics import (
    BussiThermostat,
    ChargedDynamics,
    charge_for,
    default_time_step,
    set_charges,
)
from chargedgas.dynamics import kernels as K
from chargedgas.state import State, random_fluid

# ---------------------------------------------------------------------------------------
# plain-numpy classic Ewald reference
# ---------------------------------------------------------------------------------------


class ReferenceEwald:
    """Plain-numpy classic Ewald sum (test reference for the charged integrator).

    E = Σ_{i<j} q_i q_j erfc(α r_ij)/r_ij  (minimum image, r_cut ≤ L/2)
      + (2π/V) Σ_{k≠0} exp(−k²/4α²)/k² |Σ_j q_j e^{i k·r_j}|²
      − α/√π Σ q_i²  − π Q²/(2 V α²)          (Gaussian units)
    """

    def __init__(self, box_length: float, accuracy: float = 1e-6) -> None:
        self.box = float(box_length)
        self.r_cut = 0.5 * self.box
        p = math.sqrt(-math.log(accuracy))
        self.alpha = p / self.r_cut
        self.k_max = int(math.ceil(p * self.alpha * self.box / math.pi)) + 1
        m = np.arange(-self.k_max, self.k_max + 1)
        mm = np.stack(np.meshgrid(m, m, m, indexing="ij"), axis=-1).reshape(-1, 3)
        m2 = (mm**2).sum(1)
        mm = mm[(m2 > 0) & (m2 <= self.k_max**2)]
        self.k = 2 * np.pi * mm / self.box
        k2 = (self.k**2).sum(1)
        self.coef = 2 * np.pi / self.box**3 * np.exp(-k2 / (4 * self.alpha**2)) / k2

    def energy_forces(self, positions, charges):
        pos = np.asarray(positions, float)
        q = np.asarray(charges, float)
        L, a = self.box, self.alpha
        d = pos[:, None, :] - pos[None, :, :]
        d -= L * np.round(d / L)
        r = np.sqrt((d**2).sum(-1))
        np.fill_diagonal(r, np.inf)
        qq = q[:, None] * q[None, :]
        inside = r < self.r_cut
        e_real = 0.5 * np.sum(np.where(inside, qq * erfc(a * r) / r, 0.0))
        fr = np.where(inside, qq * (erfc(a * r) / r + 2 * a / math.sqrt(math.pi)
                                    * np.exp(-(a * r) ** 2)) / r**2, 0.0)
        f = (fr[:, :, None] * d).sum(1)
        phase = pos @ self.k.T  # (N, K)
        c, s = np.cos(phase), np.sin(phase)
        sc, ss = q @ c, q @ s
        e_rec = np.sum(self.coef * (sc**2 + ss**2))
        # F_i = −∂E/∂r_i = 2 q_i Σ_k coef k (sin(k·r_i) Sc − cos(k·r_i) Ss)
        f += 2 * q[:, None] * ((self.coef * (s * sc - c * ss)) @ self.k)
        e_self = -a / math.sqrt(math.pi) * np.sum(q**2)
        e_bg = -math.pi * q.sum() ** 2 / (2 * L**3 * a**2)
        return float(e_real + e_rec + e_self + e_bg), f


# ---------------------------------------------------------------------------------------
# the quartic contact time
# ---------------------------------------------------------------------------------------
def _dense_first_crossing(c, horizon, n=200_001):
    """Brute force: first sample where f ≤ 0 after a sample with f > 0 (or s = 0 if the pair
    overlaps and approaches); the true root lies in the sample interval before it."""
    s = np.linspace(0.0, horizon, n)
    f = (((c[4] * s + c[3]) * s + c[2]) * s + c[1]) * s + c[0]
    if c[0] <= 0 and c[1] < 0:
        return 0.0, s[1]
    pos = f > 0
    k = np.flatnonzero(pos[:-1] & ~pos[1:])
    if k.size == 0:
        return math.inf, math.inf
    return s[k[0]], s[k[0] + 1]


def _coefficients(r, v, a, sigma=1.0):
    return np.array([r @ r - sigma**2, 2 * r @ v, v @ v + r @ a, v @ a, 0.25 * a @ a])


def test_quartic_root_matches_dense_sampling_on_random_parabolas():
    rng = np.random.default_rng(11)
    horizon = 1.0
    found = 0
    for _ in range(400):
        r = rng.normal(size=3)
        r *= rng.uniform(1.0, 2.5) / np.linalg.norm(r)
        v = rng.normal(size=3) * rng.uniform(0.1, 3.0)
        a = rng.normal(size=3) * rng.uniform(0.0, 8.0)
        c = _coefficients(r, v, a)
        s = K.first_contact_time(*c, horizon)
        lo, hi = _dense_first_crossing(c, horizon)
        if math.isinf(lo):
            # no sampled crossing: the finder may only report a contact inside a dip
            # narrower than the sampling (then f at its time must be ~0)
            if not math.isinf(s):
                f = np.polyval(c[::-1], s)
                assert abs(f) < 1e-9
            continue
        found += 1
        # the root lies in the sample interval before the first sample with f ≤ 0
        assert lo - 1e-12 <= s <= hi + 1e-12
        f_at = np.polyval(c[::-1], s)
        assert f_at >= -1e-12  # never an overlap beyond round-off
    assert found > 25


def test_quartic_root_finds_grazing_contacts():
    """A parabola whose closest approach is σ(1 − ε): the dip below σ is tiny but must be
    found, and a miss by ε must not be."""
    for eps in (1e-3, 1e-6, 1e-9):
        for sign in (+1, -1):
            b = 1.0 - sign * eps  # impact parameter
            r = np.array([-2.0, b, 0.0])
            v = np.array([2.0, 0.0, 0.0])
            a = np.array([0.0, 1e-3, 0.0])  # slight curvature
            c = _coefficients(r, v, a)
            s = K.first_contact_time(*c, 2.0)
            # minimum distance over the path by dense sampling
            t = np.linspace(0, 2, 400_001)
            p = r[None, :] + v[None, :] * t[:, None] + 0.5 * a[None, :] * t[:, None] ** 2
            dmin = np.sqrt((p**2).sum(1)).min()
            if dmin < 1.0 - 1e-12:
                assert math.isfinite(s), (eps, sign)
                f_at = np.polyval(c[::-1], s)
                assert -1e-12 <= f_at < 1e-9
            elif dmin > 1.0 + 1e-12:
                assert math.isinf(s), (eps, sign)


def test_quartic_root_accelerated_return():
    """A pair at contact and separating whose acceleration brings it back: the second contact
    is found (c0 = 0, c1 > 0); an overlapping approaching pair collides at once."""
    r = np.array([1.0, 0.0, 0.0])
    v = np.array([0.5, 0.0, 0.0])
    a = np.array([-2.0, 0.0, 0.0])  # 1 + 0.5 s − s² = 1 → s = 0.5
    s = K.first_contact_time(*_coefficients(r, v, a), 1.0)
    assert s == pytest.approx(0.5, abs=1e-12)
    assert K.first_contact_time(*_coefficients(0.999 * r, -v, 0 * a), 1.0) == 0.0
    assert K.first_contact_time(*_coefficients(0.999 * r, v, 0 * a), 1.0) == math.inf


# ---------------------------------------------------------------------------------------
# neighbour list
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("n, nu, rlist", [(1000, 0.02, 5.4), (500, 0.15, 1.6), (64, 0.15, 2.4),
                                          (300, 0.3, 1.9)])
def test_neighbor_list_holds_exactly_the_pairs_within_range(n, nu, rlist):
    s = random_fluid(n, nu, seed=2)
    pos = s.positions.copy()
    pos[:7] -= 0.02  # a mid-step rebuild sees positions slightly outside [0, L)
    start, idx = K.build_neighbor_list(pos, s.box_length, rlist)
    d = pos[:, None, :] - pos[None, :, :]
    d -= s.box_length * np.round(d / s.box_length)
    close = ((d**2).sum(-1) < rlist**2) & ~np.eye(n, dtype=bool)
    for i in range(n):
        row = idx[start[i]:start[i + 1]]
        assert len(set(row.tolist())) == row.size  # no duplicates
        assert set(row.tolist()) == set(np.flatnonzero(close[i]).tolist()), i


# ---------------------------------------------------------------------------------------
# q = 0: the charged path is the pure event-driven engine
# ---------------------------------------------------------------------------------------
def test_uncharged_path_reproduces_hard_sphere_engine():
    from chargedgas.engine.core import HardSphereEngine

    s1 = random_fluid(150, 0.25, seed=4)
    s2 = s1.copy()
    dyn = ChargedDynamics(s1, restitution=0.9)
    c = dyn.advance(1.5)
    eng = HardSphereEngine(s2, restitution=0.9)
    st = eng.advance(until=1.5)
    eng.synchronize()
    assert c.collisions == st.collisions > 300
    d = s1.positions - s2.positions
    d -= s1.box_length * np.round(d / s1.box_length)
    # same trajectory within round-off (chaos amplifies 1e-16 to ~1e-11 over ~4 coll./particle)
    assert np.abs(d).max() < 1e-8
    assert np.abs(s1.velocities - s2.velocities).max() < 1e-8
    assert c.dissipated_energy == pytest.approx(st.dissipated_energy, rel=1e-9)
    assert c.virial == pytest.approx(st.virial, rel=1e-9)


# ---------------------------------------------------------------------------------------
# two spheres head-on: Coulomb barrier and the contact speed
# ---------------------------------------------------------------------------------------
L2 = 10.0
Q2 = 2.0
_EW2 = ReferenceEwald(L2, 1e-9)


def _pair_energy(r):
    pos = np.array([[L2 / 2 - r / 2, L2 / 2, L2 / 2], [L2 / 2 + r / 2, L2 / 2, L2 / 2]])
    return _EW2.energy_forces(pos, [Q2, Q2])[0]


def _head_on(r0, u0, dt, until):
    pos = np.array([[L2 / 2 - r0 / 2, L2 / 2, L2 / 2], [L2 / 2 + r0 / 2, L2 / 2, L2 / 2]])
    vel = np.array([[u0 / 2, 0, 0], [-u0 / 2, 0, 0]])
    s = State(pos, vel, L2, charges=np.array([Q2, Q2]))
    dyn = ChargedDynamics(s, time_step=dt, coulomb=_EW2, mts=False)
    return dyn.advance(until), s


def test_two_spheres_below_the_barrier_turn_back():
    r0, mu = 4.0, 0.5
    barrier = _pair_energy(1.0) - _pair_energy(r0)
    u0 = 0.97 * math.sqrt(2 * barrier / mu)
    c, s = _head_on(r0, u0, 0.02, 2.0)
    assert c.collisions == 0
    # it turned back: moving apart again, closest approach never below d
    assert s.velocities[0, 0] < 0 < s.velocities[1, 0]


def test_two_spheres_above_the_barrier_touch_with_energy_conserving_speed():
    """u_c² = u0² − 2 ΔE_Ewald/μ; the RMS error over contact phases falls ∝ Δt²."""
    u0, mu = 4.1, 0.5
    rms = []
    for dt in (0.04, 0.01):
        errs = []
        # starting gaps spanning > 1 step of approach, so the contact falls at all phases
        for r0 in np.linspace(3.0, 3.25, 9):
            pred = math.sqrt(u0**2 - 2 * (_pair_energy(1.0) - _pair_energy(r0)) / mu)
            c, _ = _head_on(r0, u0, dt, 1.0)
            assert c.collisions == 1
            errs.append(math.sqrt(2 * c.diagnostics["impact"] / mu) - pred)
        rms.append(float(np.sqrt(np.mean(np.square(errs)))))
    assert rms[1] < 2e-3 * u0
    # Δt² scaling predicts a factor 16 for a 4× smaller step (first order would give 4); with
    # the pair-kink correction the error hardly depends on the contact phase (±10 %)
    assert 12.0 < rms[0] / rms[1] < 22.0, rms


def test_pair_hessian_is_minus_the_derivative_of_the_pair_force():
    """Φ·dv (kernels.pair_hessian_dot, used by the kink and curvature corrections) equals
    −d/dε P(r + ε dv) (central differences, ε = 1e-5: error ~ ε² |P‴| ≈ 1e-9), for the bare
    Coulomb pair and the MTS switched pair [2, 4], inside, across and beyond the switch."""
    rng = np.random.default_rng(4)
    eps = 1e-5
    for r_on, r_off in ((math.inf, math.inf), (2.0, 4.0)):
        for r in (1.0, 1.7, 2.3, 3.0, 3.9, 4.5):
            n = rng.normal(size=3)
            x = r * n / np.linalg.norm(n)
            dv = rng.normal(size=3)
            got = np.array(K.pair_hessian_dot(*x, 3.0, r_on, r_off, dv))
            fp = np.array(K.pair_force(*(x + eps * dv), 3.0, r_on, r_off))
            fm = np.array(K.pair_force(*(x - eps * dv), 3.0, r_on, r_off))
            np.testing.assert_allclose(got, -(fp - fm) / (2 * eps), rtol=1e-6, atol=1e-8,
                                       err_msg=f"r = {r}, switch [{r_on}, {r_off}]")


# ---------------------------------------------------------------------------------------
# two spheres bouncing in a harmonic trap: the smooth rest's curvature at contact
# ---------------------------------------------------------------------------------------
class TrapCoulomb:
    """E = q_i q_j/r (bare pair, minimum image) + Σ_i κ|r_i − c|²/2 (c the box centre): a
    smooth rest of the force whose Hessian is exactly isotropic, tr Φ_i = 3κ, like the
    isotropic part of Ewald's (4π q Q/V)."""

    def __init__(self, box, kappa):
        self.box, self.kappa = box, kappa

    def energy_forces(self, positions, charges):
        d = positions[0] - positions[1]
        d -= self.box * np.round(d / self.box)
        r = math.sqrt(d @ d)
        qq = charges[0] * charges[1]
        x = positions - 0.5 * self.box
        f = -self.kappa * x
        f[0] += qq * d / r**3
        f[1] -= qq * d / r**3
        return qq / r + 0.5 * self.kappa * np.sum(x * x), f

    def hessian_trace(self, charges):
        return np.full(len(charges), 3.0 * self.kappa)


def _trap_bounces(h, curvature, kappa=2.4, q=2.0, until=400.0):
    from chargedgas.dynamics import ChargedOptions

    L = 20.0
    pos = np.array([[L / 2 - 1.5, L / 2, L / 2], [L / 2 + 1.5, L / 2, L / 2]])
    vel = np.array([[1.3, 0.1, 0.0], [-1.3, 0.0, 0.05]])
    s = State(pos, vel, L, charges=np.array([q, q]))
    opts = ChargedOptions(time_step=h, mts=False, smooth_curvature=curvature)
    dyn = ChargedDynamics(s, coulomb=TrapCoulomb(L, kappa), options=opts)
    e0 = dyn.total_energy
    c = dyn.advance(until)
    mu = 0.5
    # RMS normal speed at contact
    u_n = math.sqrt(2.0 * c.diagnostics["impact"] / (mu * c.collisions))
    return (dyn.total_energy - e0) / c.collisions, u_n, c.collisions


def test_curvature_of_the_smooth_rest_at_contact():
    """Two spheres (q = 2) bouncing ≈ 220 times in a trap with tr Φ = 3κ, κ = 2.4 (ω_p²/3 at
    ν = 0.15, Γ = 2), h = 0.04.  Without the curvature term the parabola's velocity at contact
    lacks S̈ (t³/6 + h t²/4), S̈_n = −κ a_n (a_n the relative normal acceleration, at contact
    2q²/d² − κd), which the collision turns into ⟨ΔE⟩ = −2μ u_n κ a_n h³/8 per bounce (⟨w3⟩ =
    h³/8 over contact phases).  The term must remove most of that one-sign loss."""
    h, kappa, q = 0.04, 2.4, 2.0
    off, u_n, n = _trap_bounces(h, False, kappa, q)
    on, _, _ = _trap_bounces(h, True, kappa, q)
    assert n > 150
    mu, a_n = 0.5, 2.0 * q * q - kappa  # relative normal acceleration at r = d
    predicted = -2.0 * mu * u_n * kappa * a_n * h**3 / 8.0
    # over the last step of the approach (u_n h ≈ 0.15 d) the pair force is 0.75–1 of its
    # contact value, so the effective a_n is 0.75–1 of a_n(d); the O(h²) rest of the error
    # (the 'on' value) is ≈ 0.1 of the prediction: measured/predicted ∈ [0.55, 1.1]
    assert 0.55 < off / predicted < 1.1, (off, predicted, u_n)
    # measured 0.8 → 0.1 of the prediction; the half step: the loss falls ∝ h³ (÷ 8; the
    # O(h²) rest makes it ≈ 6)
    assert abs(on) < 0.25 * abs(off), (on, off)
    off2, _, _ = _trap_bounces(h / 2, False, kappa, q)
    assert 4.5 < off / off2 < 9.0, (off, off2)


# ---------------------------------------------------------------------------------------
# no overlaps, energy conservation, time-step rule
# ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def charged_liquid():
    """64 spheres at ν = 0.15, Γ = 4, relaxed with the thermostat (Ewald, force error 1e-7:
    smooth enough that the force error does not add to the Δt² energy error)."""
    from chargedgas.ewald import Ewald

    s = random_fluid(64, 0.15, seed=5)
    set_charges(s, coupling=4.0)
    ew = Ewald(s.box_length, charges=s.charges, accuracy=1e-7, method="classic")
    dyn = ChargedDynamics(s, coulomb=ew, mts=False, thermostat=BussiThermostat(1.0, 0.1, 1))
    dyn.advance(3.0)
    s.time = 0.0
    return s, ew


def test_no_overlap_and_energy_fluctuation_scales_as_dt_squared(charged_liquid):
    s0, ew = charged_liquid
    stds = []
    for dt in (0.02, 0.01, 0.005):
        s = s0.copy()
        dyn = ChargedDynamics(s, time_step=dt, coulomb=ew, mts=False)
        e0 = dyn.total_energy
        c = dyn.advance(2.0)
        assert c.collisions > 30
        s.check(tolerance=1e-9)  # no overlap
        tot = np.concatenate([[e0], c.total])
        # the fluctuation about the straight-line fit: a residual drift (which falls faster
        # than Δt², see test_nve_drift_*) would otherwise dominate the std at the largest step
        t = np.concatenate([[0.0], c.times])
        stds.append((tot - np.polyval(np.polyfit(t, tot, 1), t)).std())
    # Δt² scaling: ÷ 4 per halving, ÷ 16 over two (first order: ÷ 2 and ÷ 4).  Single halvings
    # scatter (measured 5.1 then 3.3 here), so the two-halving ratio is the test
    assert 9.0 < stds[0] / stds[2] < 28.0, stds
    assert stds[0] / stds[1] > 2.3 and stds[1] / stds[2] > 2.3, stds


def test_default_time_step_rule():
    nu, q, temp = 0.02, math.sqrt(8.0), 1.0
    n = 6 * nu / math.pi
    dt = default_time_step(n, q, temp)
    assert dt == pytest.approx(min(0.05 / q, 0.05, 0.2 / math.sqrt(4 * math.pi * n * q * q)))
    assert default_time_step(n, 0.0, 4.0) == pytest.approx(0.05 / 2.0)
    e = 0.95
    assert default_time_step(n, q, temp, e) == pytest.approx(
        min(dt, 0.12 * math.sqrt(1 - e * e) / q))
    # 0.2/ω_p < 0.05 √(m d³/q²) would need n d³ > 16/(4π) (ν > 0.67): for fluids the plasma
    # bound only matters for the MTS outer step
    for nu in (0.02, 0.2, 0.45):
        n = 6 * nu / math.pi
        assert 0.2 / math.sqrt(4 * math.pi * n) > 0.05


def test_bussi_thermostat_samples_canonical_kinetic_energy():
    rng = np.random.default_rng(3)
    th = BussiThermostat(2.0, tau=0.5, seed=9)
    v = rng.normal(size=(20, 3))
    v -= v.mean(axis=0)
    m = np.ones(20)
    ks = []
    for _ in range(4000):
        th.apply(v, m, 0.1)
        ks.append(0.5 * np.sum(v * v))
    ks = np.array(ks[200:])
    nf = 3 * 20 - 3
    # canonical: <K> = N_f T/2, var K = N_f T²/2; correlation time ~ τ/Δt = 5 samples, so the
    # error of the mean over 3800 samples is ≈ √(var·2·5/3800)
    assert abs(ks.mean() - nf) < 4 * math.sqrt(nf * 2.0 * 10 / len(ks))
    assert ks.var() == pytest.approx(nf * 4.0 / 2, rel=0.25)
    assert np.allclose((m[:, None] * v).sum(0), 0.0, atol=1e-10)


def test_thermostat_target_is_the_sampled_temperature():
    """The mean of State.temperature right after Bussi steps is the target (both over 3N − 3:
    in 0.3.0 T was Σmv²/3N, so thermostatted runs read T (1 − 1/N) low, docs/dynamics.md
    "Thermostat temperature offset"), and the rescaling's conditional mean is exact,
    E[α² K] = c K + (1 − c) K̄ — which makes ⟨T⟩ − T0 = thermostat noise + τ·(its work rate)."""
    from chargedgas.dynamics.thermostat import bussi_factor

    rng = np.random.default_rng(5)
    n = 10
    s = State(rng.uniform(0, 5, (n, 3)), rng.normal(size=(n, 3)), 5.0, np.ones(n), np.ones(n),
              np.zeros(n))
    th = BussiThermostat(1.3, tau=0.0, seed=2)  # c = 0: independent canonical draws of K
    temps = [(th.apply(s.velocities, s.masses, 0.1), s.temperature)[1] for _ in range(3000)]
    # σ(T)/T = √(2/N_f) per draw; a 3N estimator would read 1.3·27/30 = 1.17 (≈ 25σ off)
    assert abs(np.mean(temps) - 1.3) < 4 * 1.3 * math.sqrt(2 / 27 / 3000)
    nf, kin, dt, tau = 27, 9.0, 0.05, 0.5
    c = math.exp(-dt / tau)
    a2 = np.array([bussi_factor(kin, 1.0, nf, dt, tau, rng) ** 2 for _ in range(20000)])
    expected = c + (1 - c) * 0.5 * nf / kin
    assert abs(a2.mean() - expected) < 4 * a2.std() / math.sqrt(a2.size)


# ---------------------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------------------
def test_bad_input_raises_clear_errors():
    s = random_fluid(32, 0.1, seed=1)
    with pytest.raises(ValueError, match="coupling"):
        charge_for(coupling=-1.0)
    with pytest.raises(ValueError, match="charge"):
        charge_for(charge=float("nan"))
    with pytest.raises(ValueError, match="exactly one"):
        charge_for(charge=1.0, coupling=1.0)
    with pytest.raises(ValueError, match="time_step"):
        ChargedDynamics(s.copy(), time_step=0.0)
    with pytest.raises(ValueError, match="time_step"):
        ChargedDynamics(s.copy(), time_step=-1e-3)
    with pytest.raises(ValueError, match="restitution"):
        ChargedDynamics(s.copy(), restitution=1.5)
    with pytest.raises(ValueError, match="contact_duration"):
        ChargedDynamics(s.copy(), contact_duration=-1.0)
    with pytest.raises(ValueError, match="mts"):
        ChargedDynamics(s.copy(), mts="yes")
    with pytest.raises(ValueError, match="state"):
        ChargedDynamics(s.positions)
    dyn = ChargedDynamics(s.copy())
    dyn.advance(0.1)
    with pytest.raises(ValueError, match="earlier"):
        dyn.advance(0.05)
    with pytest.raises(ValueError, match="finite"):
        dyn.advance(float("nan"))
    with pytest.raises(ValueError):
        BussiThermostat(-1.0, 0.1)


# ---------------------------------------------------------------------------------------
# multiple time stepping and the thermostat leave the contact statistics unchanged
# ---------------------------------------------------------------------------------------
def _production(state, chunks, span, **kw):
    from chargedgas.observables import run_estimates

    dyn = ChargedDynamics(state, **kw)
    out = [dyn.advance(state.time + span) for _ in range(chunks)]
    est = run_estimates(out, state.n_particles, state.volume, 1.0, charge_sq=dyn.charge**2)
    coul = np.array([c.coulomb.mean() for c in out]) / state.n_particles
    return est, coul, dyn


def _equilibrated(n, nu, gamma, seed):
    from chargedgas.dynamics import ChargedOptions
    from chargedgas.simulation import Simulation

    s = random_fluid(n, nu, seed=seed)
    set_charges(s, coupling=gamma)
    sim = Simulation(s, seed=seed, options=ChargedOptions(mts=False))
    # a generous wall cap: the relaxation criterion, not the machine speed, must end it
    assert sim.equilibrate(1.0, max_wall_seconds=600.0)["settled"]
    return s


def _mts_comparison(n, chunks, seed, keys):
    from chargedgas.observables import block_average

    s0 = _equilibrated(n, 0.05, 4.0, seed=seed)
    res = {}
    for mts in (False, True):
        # both at the same temperature (Bussi, τ = 0.5; it does not bias the contact statistics,
        # slow test below): NVE runs would differ in T by their different energy drifts
        est, coul, dyn = _production(s0.copy(), chunks, 2.0, mts=mts,
                                     thermostat=BussiThermostat(1.0, 0.5, seed=seed))
        assert dyn.mts is mts
        res[mts] = (est, block_average(coul))
    assert ChargedDynamics(s0.copy(), mts=True).mts_ratio >= 3
    (a, ca), (b, cb) = res[False], res[True]
    for key in keys:
        ga, gb = a[f"g_contact_{key}"], b[f"g_contact_{key}"]
        err = math.hypot(a[f"g_contact_{key}_error"], b[f"g_contact_{key}_error"])
        assert abs(ga - gb) <= 2.5 * err, (key, ga, gb, err)
    assert abs(ca[0] - cb[0]) <= 2.5 * math.hypot(ca[1], cb[1]), (ca, cb)


def test_mts_gives_the_single_step_results():
    """ν = 0.05, Γ = 4: r-RESPA (outer/inner ≈ 0.8/√ν) and single stepping agree in the
    collision estimator of g(d⁺) and in the mean Coulomb energy within 2.5 block-averaged
    standard errors (N = 200, 96 time units each).  (With 24 chunks the blocked error of
    E_C rests on too few blocks to be trusted: after the 0.4.0 Ewald retune, seed 21 gave
    z = −2.55 for E_C while seeds 22, 24, 25 gave +1.82, −0.46, +1.01 and the slow N = 400
    comparison passes — chance, not a bias; 48 chunks make the error estimate itself sound.)"""
    _mts_comparison(200, 48, 21, ("collisions",))


@pytest.mark.slow
def test_mts_gives_the_single_step_results_precisely():
    """The same with N = 400 and 4× longer runs, all three estimators."""
    _mts_comparison(400, 96, 23, ("collisions", "virial", "structure"))


@pytest.mark.slow
def test_thermostat_does_not_bias_contact_statistics():
    """Bussi rescaling (τ = 0.5) during production vs microcanonical: same g(d⁺) within 2.5σ."""
    s0 = _equilibrated(300, 0.1, 4.0, seed=31)
    a, _, _ = _production(s0.copy(), 40, 2.0)
    b, _, _ = _production(s0.copy(), 40, 2.0, thermostat=BussiThermostat(1.0, 0.5, seed=3))
    for key in ("collisions", "virial", "structure"):
        ga, gb = a[f"g_contact_{key}"], b[f"g_contact_{key}"]
        # compare at the same Γ: first order in the small temperature difference
        err = math.hypot(a[f"g_contact_{key}_error"], b[f"g_contact_{key}_error"])
        assert abs(ga - gb) <= 2.5 * err + abs(a["coupling"] - b["coupling"]) * ga, key


# ---------------------------------------------------------------------------------------
# microcanonical energy drift over ≥ 50 collisions per particle
# ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def nve_runs():
    """ν = 0.15, Γ = 2, N = 64, ≥ 50 collisions per particle at the default Δt and at Δt/2
    from the same equilibrated state, and (negative control) at the default Δt with the
    third-body kink correction off."""
    from chargedgas.drift import drift_significance
    from chargedgas.dynamics import ChargedOptions

    s0 = _equilibrated(64, 0.15, 2.0, seed=41)
    dt = ChargedDynamics(s0.copy()).time_step
    out = {}
    for key, h in (("default", dt), ("half", dt / 2), ("no third-body kinks", dt)):
        s = s0.copy()
        opts = ChargedOptions(time_step=h, third_body_kinks=key != "no third-body kinks")
        dyn = ChargedDynamics(s, options=opts)
        e0 = dyn.total_energy
        chunks = []
        while sum(c.collisions for c in chunks) < 25 * s.n_particles:  # 50 per particle
            chunks.append(dyn.advance(s.time + 1.0))
        s.check(tolerance=1e-9)
        tot = np.concatenate([c.total for c in chunks])
        t = np.concatenate([c.times for c in chunks])
        t_mean = np.mean(np.concatenate([c.temperature for c in chunks]))
        per_particle = 2.0 * sum(c.collisions for c in chunks) / s.n_particles
        detrended = tot - np.polyval(np.polyfit(t, tot, 1), t)
        ends = [e0] + [c.total[-1] for c in chunks]
        out[key] = {"drift": (tot[-1] - e0) / (s.n_particles * t_mean),
                    "fluct": np.std(tot) / (s.n_particles * t_mean),
                    "fluct_detrended": np.std(detrended) / (s.n_particles * t_mean),
                    "t": drift_significance(ends), "chunks": len(chunks),
                    "collisions_per_particle": per_particle}
    return out


def test_nve_drift_is_a_dt_squared_integration_error(nve_runs):
    a, b = nve_runs["default"], nve_runs["half"]
    assert a["collisions_per_particle"] >= 50
    # small: the drift of a run is a random walk of per-collision errors, ±2.5e-5 T per
    # collision per particle run to run at the default Δt (96 starts, docs/dynamics.md); the
    # bound 1e-4 (4 run-to-run σ) catches a regression to the uncorrected third-body kinks
    # (−3.4e-4) or pair kink (≈ −4e-3)
    assert abs(a["drift"]) / a["collisions_per_particle"] < 1e-4, a
    # the fluctuation about the trend falls at least ∝ Δt² (÷ 4; measured ÷ 9–12: over 50
    # collisions per particle it holds the random walk of the per-collision errors, which
    # are of higher order; the short-run Δt² law is test_no_overlap_and_energy_…)
    assert a["fluct_detrended"] / b["fluct_detrended"] > 2.5, (a, b)


def test_nve_no_drift_beyond_noise(nve_runs):
    """No drift beyond noise over ≥ 50 collisions per particle: the mean energy change per
    chunk (1 time unit, ≈ 2 collisions per particle) is zero within its standard error,
    t = mean/(s/√n) over the n chunk increments (nve_drift.drift_significance).  Without a
    drift the increments are independent (the per-collision errors are), t is ≈ Student-t
    with n − 1 ≥ 19 dof and |t| ≤ 3 holds with ≥ 99 % probability.  (|E_end − E_0| ≤
    2 std(E), the criterion used before, fails for a zero-mean random walk in about half of
    the runs: docs/dynamics.md, 'The drift criterion'.)"""
    for key in ("default", "half"):
        r = nve_runs[key]
        assert r["chunks"] >= 20, r
        assert abs(r["t"]) <= 3.0, (key, r)
    # the criterion has power: the one-sign loss of the uncorrected third-body kinks
    # (−3.4e-4 T per collision per particle) gives t ≈ −11
    assert nve_runs["no third-body kinks"]["t"] < -5.0, nve_runs["no third-body kinks"]


@pytest.mark.slow
def test_mts_nve_drift_stays_small():
    """MTS at ν = 0.05, Γ = 4 (k = 3), 4 starts × 20 collisions per particle: the drift per
    collision per particle is +2.3e-4 ± 0.7e-4 here (+1.2e-4 ± 0.6e-4 over 8 starts,
    docs/dynamics.md).  The bound 5e-4 is 3.8 standard errors above it; it guards against a
    regression to the outer kick without its contact phase (+2.1e-3 in session 2).  (No
    negative control in the same test: with the other corrections in, switching one piece off
    moves the drift by less than the 4-start noise.)"""
    from chargedgas.drift import measure_drift

    (on,) = measure_drift(200, 0.05, 4.0, 7, factors=(1.0,), variants=("on",), starts=4,
                          collisions_per_particle=20, mts=True)
    assert abs(on["drift_per_collision"]) < 5e-4, on


def test_default_ewald_threads_one_below_the_parallel_size():
    # ewald_threads = None: numba's count from PARALLEL_MIN_N particles on, 1 below (the
    # rule lives in Ewald, so a directly used Ewald follows it too)
    import numba

    from chargedgas.ewald import summation

    for n, expect in ((200, 1), (summation.PARALLEL_MIN_N, numba.get_num_threads())):
        s = random_fluid(n, 0.1, seed=1)
        set_charges(s, coupling=1.0)
        assert ChargedDynamics(s).coulomb.call_threads() == expect
        assert ChargedDynamics(s, ewald_threads=2).coulomb.call_threads() == \
            min(2, numba.config.NUMBA_NUM_THREADS)


@pytest.mark.parametrize("mts", [False, True])
def test_contact_histogram_is_of_the_step_end_positions(mts):
    # the histogram is taken inside the step's last Ewald call (beside its real-space helper
    # thread): it must count exactly the step-end configuration, as a separate pass does
    from chargedgas.dynamics.integrator import HIST_DR, N_HIST

    s = random_fluid(1000, 0.2, seed=3)
    set_charges(s, coupling=2.0, kind="bipolar", seed=3)
    dyn = ChargedDynamics(s, mts=mts)
    big_h = dyn.time_step * dyn.mts_ratio
    total = np.zeros((K.N_PAIR_TYPES, N_HIST))
    for _ in range(6):
        c = dyn.advance(s.time + big_h)
        want = np.zeros((K.N_PAIR_TYPES, N_HIST))
        K.contact_histogram_typed(s.positions, s.charges, dyn.box, dyn._nbr_start,
                                  dyn._nbr_idx, dyn.sigma, HIST_DR * dyn.sigma, want)
        assert np.array_equal(np.array(c.pair_histogram), want)
        total += want
    assert total.sum() > 0  # the test saw contacts
