"""The 3D event-driven engine against exact results: brute-force event prediction, conservation
laws, no overlaps, determinism, checkpoints, the TC model and input validation."""

from __future__ import annotations

import itertools
import math
import mmap

import numpy as np
import pytest

from chargedgas.dynamics.base import Chunk
from chargedgas.engine import HardSphereEngine
from chargedgas.engine.flight import pair_time
from chargedgas.state import State, random_fluid

# ---------------------------------------------------------------------------------------------
# plain-numpy references


def ref_pair_time(r, v, sigma):
    """Smallest root Δt ≥ 0 of |r + v Δt| = σ for an approaching pair (textbook formula)."""
    b = float(np.dot(r, v))
    c = float(np.dot(r, r)) - sigma**2
    a = float(np.dot(v, v))
    if b >= 0:
        return math.inf
    if c <= 0:
        return 0.0
    disc = b * b - a * c
    if disc < 0:
        return math.inf
    return (-b - math.sqrt(disc)) / a


def brute_next_collision(pos, vel, box, diam):
    """Earliest contact over all pairs and all 27 periodic images: (Δt, i, j)."""
    n = len(pos)
    best = (math.inf, -1, -1)
    iu, ju = np.triu_indices(n, 1)
    sigma = 0.5 * (diam[iu] + diam[ju])
    v = vel[iu] - vel[ju]
    a = np.einsum("ij,ij->i", v, v)
    for shift in itertools.product((-box, 0.0, box), repeat=3):
        r = pos[iu] - pos[ju] + np.array(shift)
        b = np.einsum("ij,ij->i", r, v)
        c = np.einsum("ij,ij->i", r, r) - sigma**2
        disc = b * b - a * c
        ok = (b < 0) & (disc >= 0)
        with np.errstate(invalid="ignore", divide="ignore"):
            root = np.sqrt(np.where(ok, disc, 0.0))
            dt = np.where(ok, (-b - root) / np.where(ok, a, 1.0), np.inf)
        dt = np.where(ok & (c <= 0), 0.0, dt)
        k = int(np.argmin(dt))
        if dt[k] < best[0]:
            best = (float(dt[k]), int(iu[k]), int(ju[k]))
    return best


def min_pair_distance_ratio(state):
    """min over pairs of |r_ij| / σ_ij (minimum image)."""
    pos, box, diam = state.positions, state.box_length, state.diameters
    d = pos[:, None, :] - pos[None, :, :]
    d -= box * np.round(d / box)
    r = np.sqrt((d**2).sum(-1))
    s = 0.5 * (diam[:, None] + diam[None, :])
    np.fill_diagonal(r, np.inf)
    return float((r / s).min())


def line_state(x, v, box=10.0):
    """Spheres on the x axis (y = z = box/2) with x-velocities v."""
    n = len(x)
    pos = np.full((n, 3), box / 2)
    pos[:, 0] = x
    vel = np.zeros((n, 3))
    vel[:, 0] = v
    return State(pos, vel, box)


# ---------------------------------------------------------------------------------------------
# flight kernel


def test_pair_time_matches_reference_including_grazing():
    rng = np.random.default_rng(11)
    for _ in range(3000):
        r = rng.uniform(-3, 3, 3)
        v = rng.normal(size=3)
        got = pair_time(*r, *v, 1.0)
        want = ref_pair_time(r, v, 1.0)
        if math.isinf(want):
            assert math.isinf(got)
        else:
            assert got == pytest.approx(want, rel=1e-10, abs=1e-12)
    # grazing: impact parameter b = 1 − ε hits (late root → the stable form is exact),
    # b = 1 + ε misses
    for eps in (1e-4, 1e-8, 1e-12):
        for sign, hits in ((-1, True), (1, False)):
            bimp = 1.0 + sign * eps
            r = np.array([-5.0, bimp, 0.0])
            v = np.array([1.0, 0.0, 0.0])
            got = pair_time(*r, *v, 1.0)
            if hits:
                root = math.sqrt(1.0 - bimp**2)
                want = 5.0 - root
                # grazing contact times are ill-conditioned: c = r² − σ² carries an absolute
                # round-off of a few ulp(r²) ≈ 4·2.2e-16·25, and ∂Δt/∂c = 1/(2√disc)
                tol = 4 * 2.2e-16 * 25.0 / (2 * root) + 1e-14
                assert abs(got - want) < tol
                # at the contact time the distance is σ to round-off
                assert np.linalg.norm(r + v * got) == pytest.approx(1.0, abs=1e-12)
            else:
                assert math.isinf(got)
    # overlapping by round-off and approaching: collide at once; separating: never
    assert pair_time(0.999999, 0, 0, -1.0, 0, 0, 1.0) == 0.0
    assert math.isinf(pair_time(0.999999, 0, 0, 1.0, 0, 0, 1.0))


# ---------------------------------------------------------------------------------------------
# the event loop against brute force


@pytest.mark.parametrize("n,nu", [(30, 0.3), (80, 0.2), (60, 0.05)])
def test_collision_sequence_matches_brute_force(n, nu):
    """Each next collision (time and pair) equals the O(N²) all-image search; (30, 0.3) has only
    3 cells per side, where a minimum-image rule would miss collisions."""
    eng = HardSphereEngine(random_fluid(n, nu, seed=3))
    for _ in range(300):
        s = eng.synchronize()
        dt, i, j = brute_next_collision(s.positions, s.velocities, s.box_length, s.diameters)
        t0 = eng.time
        eng.advance(max_collisions=1)
        # times agree to the round-off of the lazy (per-particle) position updates
        assert eng.time - t0 == pytest.approx(dt, rel=1e-9, abs=1e-11)
        assert sorted(eng.last_collision) == [i, j]


def test_polydisperse_unequal_masses_match_brute_force_and_conserve():
    """Per-particle diameters (contact at (σ_i+σ_j)/2) and masses: brute-force event order,
    exact energy and momentum conservation."""
    rng = np.random.default_rng(21)
    s = random_fluid(80, 0.25, seed=6)
    s = State(s.positions, s.velocities, s.box_length, diameters=rng.uniform(0.7, 1.0, 80),
              masses=rng.uniform(0.5, 2.0, 80))
    eng = HardSphereEngine(s)
    e0 = eng.kinetic_energy
    p0 = (s.masses[:, None] * s.velocities).sum(axis=0)
    for _ in range(200):
        st = eng.synchronize()
        dt, i, j = brute_next_collision(st.positions, st.velocities, st.box_length, st.diameters)
        t0 = eng.time
        eng.advance(max_collisions=1)
        assert eng.time - t0 == pytest.approx(dt, rel=1e-9, abs=1e-11)
        assert sorted(eng.last_collision) == [i, j]
    st = eng.synchronize()
    assert eng.kinetic_energy == pytest.approx(e0, rel=1e-13)
    assert np.allclose((st.masses[:, None] * st.velocities).sum(axis=0), p0, atol=1e-13)


def test_grazing_and_near_miss_in_engine():
    box = 12.0
    # a grazing hit (impact parameter 1 − 1e-9) and a near miss (1 + 1e-9) far from each other
    pos = np.array([[1.0, 2.0, 2.0], [6.0, 2.0 + 1 - 1e-9, 2.0],
                    [1.0, 8.0, 8.0], [6.0, 8.0 + 1 + 1e-9, 8.0]])
    vel = np.array([[1.0, 0, 0], [0, 0, 0], [1.0, 0, 0], [0, 0, 0]])
    eng = HardSphereEngine(State(pos, vel, box))
    eng.advance(until=7.0)
    assert eng.total_collisions == 1
    assert sorted(eng.last_collision) == [0, 1]
    assert min_pair_distance_ratio(eng.synchronize()) > 1 - 1e-12


def test_elastic_conservation_and_no_overlap_over_a_million_collisions():
    state = random_fluid(1000, 0.25, seed=5)
    eng = HardSphereEngine(state)
    e0 = eng.kinetic_energy
    n_chunks, per_chunk = 10, 100_000
    for _ in range(n_chunks):
        st = eng.advance(max_collisions=per_chunk)
        assert st.collisions == per_chunk
        # elastic: every collision conserves energy and momentum exactly up to round-off
        # (~1e-16 per collision, random-walk growth → ≪ 1e-11 after 1e6)
        assert abs(eng.kinetic_energy / e0 - 1) < 1e-11
        assert np.abs(eng.vel.sum(axis=0)).max() < 1e-10
        assert st.dissipated_energy == 0.0
        s = eng.synchronize()
        assert len(s.overlaps(tolerance=1e-9)) == 0
    assert eng.total_collisions == n_chunks * per_chunk


def test_overlap_free_dense_inelastic_run():
    eng = HardSphereEngine(random_fluid(500, 0.45, seed=8), restitution=0.5,
                           contact_duration=1e-4)
    for _ in range(5):
        eng.advance(max_collisions=20_000)
        eng.rescale_velocities(math.sqrt(1.0 / eng.temperature))  # thermostat kick
        assert len(eng.synchronize().overlaps(tolerance=1e-9)) == 0


def test_perfectly_inelastic_run_keeps_moving():
    """e = 0 leaves touching pairs with u' = round-off; those must not collide again and again
    at the same instant (an earlier version froze the clock there)."""
    eng = HardSphereEngine(random_fluid(500, 0.3, seed=2), restitution=0.0)
    e_prev = eng.kinetic_energy
    for _ in range(5):
        t0 = eng.time
        st = eng.advance(max_collisions=20_000)
        assert eng.time > t0
        assert st.dissipated_energy > 0
        assert eng.kinetic_energy == pytest.approx(e_prev - st.dissipated_energy, rel=1e-9)
        e_prev = eng.kinetic_energy
        assert len(eng.synchronize().overlaps(tolerance=1e-9)) == 0


# ---------------------------------------------------------------------------------------------
# reproducibility and checkpoints


def _arrays(eng):
    return [eng.p, eng.evi, eng.tree, eng.keys, eng.head, eng.nxt, eng.perm]


def test_same_seed_same_trajectory():
    a = HardSphereEngine(random_fluid(400, 0.2, seed=9), restitution=0.9)
    b = HardSphereEngine(random_fluid(400, 0.2, seed=9), restitution=0.9)
    sa = a.advance(max_collisions=30_000)
    sb = b.advance(max_collisions=30_000)
    assert sa.dissipated_energy == sb.dissipated_energy and sa.virial == sb.virial
    for x, y in zip(_arrays(a), _arrays(b), strict=True):
        assert np.array_equal(x, y)
    c = HardSphereEngine(random_fluid(400, 0.2, seed=10), restitution=0.9)
    c.advance(max_collisions=30_000)
    assert not np.array_equal(a.vel, c.vel)


def test_huge_page_arena_is_invisible(monkeypatch):
    # the hot arrays in one memory map (normally only for ≥ 2 MB of them) give the same
    # trajectory, and a checkpoint of such an engine resumes exactly
    import chargedgas.engine.core as core

    plain = HardSphereEngine(random_fluid(300, 0.2, seed=5), restitution=0.9)
    monkeypatch.setattr(core, "_ARENA_MIN_BYTES", 0)
    mapped = HardSphereEngine(random_fluid(300, 0.2, seed=5), restitution=0.9)
    base = mapped.p
    while isinstance(base.base, np.ndarray):
        base = base.base
    buffer = getattr(base.base, "obj", base.base)  # (a memoryview of the map)
    assert isinstance(buffer, mmap.mmap) and mapped.p.ctypes.data % 64 == 0
    for eng in (plain, mapped):
        eng.advance(max_collisions=5_000)
    resumed = HardSphereEngine.from_checkpoint(mapped.get_checkpoint())
    for eng in (plain, mapped, resumed):
        eng.advance(max_collisions=5_000)
    for eng in (mapped, resumed):
        for x, y in zip(_arrays(plain), _arrays(eng), strict=True):
            assert np.array_equal(x, y)


def test_lookahead_prefetch_is_invisible(monkeypatch):
    # the one-event-ahead prefetch (normally only for >= 3 MB of hot arrays) takes the popped
    # particle out of the tree and puts it back: the same trajectory, bit for bit, inelastic
    # with the TC model and through a time-limited stop; and a large engine switches it on
    import chargedgas.engine.core as core

    def run(state, lookahead):
        eng = HardSphereEngine(state, restitution=0.7, contact_duration=0.01)
        eng.lookahead = lookahead
        eng.advance(max_collisions=4_000)
        eng.advance(until=eng.time + 0.5)
        return eng

    off = run(random_fluid(400, 0.25, seed=8), False)
    on = run(random_fluid(400, 0.25, seed=8), True)
    assert on.total_collisions == off.total_collisions and on.time == off.time
    for x, y in zip(_arrays(off), _arrays(on), strict=True):
        assert np.array_equal(x, y)
    assert not off.lookahead and not HardSphereEngine(random_fluid(400, 0.25, seed=8)).lookahead
    monkeypatch.setattr(core, "LOOKAHEAD_MIN_BYTES", 0)
    assert HardSphereEngine(random_fluid(400, 0.25, seed=8)).lookahead


def test_chunks_synchronize_and_checkpoint_resume_are_invisible():
    def fresh():
        return HardSphereEngine(random_fluid(300, 0.2, seed=4), restitution=0.8,
                                contact_duration=1e-3)

    ref = fresh()
    ref.advance(until=20.0)
    # same run in chunks, with synchronize() and a checkpoint/resume in the middle
    eng = fresh()
    eng.advance(until=3.0)
    eng.synchronize()
    eng.advance(max_collisions=1234)
    ck = eng.get_checkpoint()
    eng2 = HardSphereEngine.from_checkpoint(ck)
    del eng
    eng2.advance(until=11.0)
    eng2.synchronize()
    eng2.advance(until=20.0)
    assert eng2.time == ref.time == 20.0
    assert eng2.total_collisions == ref.total_collisions
    for x, y in zip(_arrays(ref), _arrays(eng2), strict=True):
        assert np.array_equal(x, y)
    assert np.array_equal(ref.synchronize().positions, eng2.synchronize().positions)


def test_rescale_velocities_reschedules():
    eng = HardSphereEngine(random_fluid(80, 0.2, seed=2))
    eng.advance(max_collisions=500)
    e0 = eng.kinetic_energy
    eng.rescale_velocities(2.0)
    assert eng.kinetic_energy == pytest.approx(4 * e0, rel=1e-14)
    for _ in range(50):
        s = eng.synchronize()
        dt, i, j = brute_next_collision(s.positions, s.velocities, s.box_length, s.diameters)
        t0 = eng.time
        eng.advance(max_collisions=1)
        assert eng.time - t0 == pytest.approx(dt, rel=1e-9, abs=1e-11)
        assert sorted(eng.last_collision) == [i, j]
    # a gas with a net drift: only the peculiar velocities are scaled, the momentum is kept
    vel = eng.velocities() + np.array([0.3, -0.2, 0.1])
    eng.set_velocities(vel)
    p0, t0 = eng.state.masses @ vel, eng.temperature
    eng.rescale_velocities(0.5)
    assert np.allclose(eng.state.masses @ eng.velocities(), p0, rtol=0, atol=1e-12)
    assert eng.temperature == pytest.approx(0.25 * t0, rel=1e-12)
    v = np.zeros_like(eng.vel)
    v[:, 0] = 1.0
    eng.set_velocities(v)  # all parallel: nothing collides any more
    with pytest.raises(RuntimeError, match="without a collision"):
        eng.advance(max_collisions=1)
    eng.set_velocities(np.zeros_like(v))
    with pytest.raises(RuntimeError, match="at rest"):
        eng.advance(max_collisions=1)
    t = eng.time
    assert eng.advance(until=t + 5.0).collisions == 0
    assert eng.time == t + 5.0


# ---------------------------------------------------------------------------------------------
# collision rule and TC model


def test_restitution_and_tc_window():
    """A (v = 1) hits B at rest at t = 0.5; B (now (1+e)/2) hits C 0.1 later.  Outside the TC
    window the second collision is inelastic, inside (t_c = 0.2 > 0.1/v_B) it is elastic."""
    e = 0.6
    x = [2.0, 3.5, 4.6]
    vb = (1 + e) / 2
    t2 = 0.5 + 0.1 / vb
    for tc, e2 in ((0.0, e), (0.05, e), (0.2, 1.0)):
        eng = HardSphereEngine(line_state(x, [1.0, 0.0, 0.0]), restitution=e, contact_duration=tc)
        # (in the elastic case A, left at (1−e)/2, catches the stopped B at t = 1.0)
        st = eng.advance(until=0.9)
        assert st.collisions == 2
        assert st.tc_elastic_collisions == (1 if e2 == 1.0 else 0)
        want = np.array([(1 - e) / 2, vb * (1 - e2) / 2, vb * (1 + e2) / 2])
        assert np.allclose(eng.velocities()[:, 0], want, rtol=0, atol=1e-14)
        # dissipation (1−e²)(m/4)u² and virial (1+e)(m/2)|u| σ of each collision
        diss = (1 - e**2) / 4 * 1.0 + (1 - e2**2) / 4 * vb**2
        vir = (1 + e) / 2 * 1.0 + (1 + e2) / 2 * vb
        assert st.dissipated_energy == pytest.approx(diss, rel=1e-13)
        assert st.virial == pytest.approx(vir, rel=1e-13)
        assert st.normal_velocity_sq == pytest.approx(1.0 + vb**2, rel=1e-13)
        assert eng.time == 0.9 and t2 < 0.9


# ---------------------------------------------------------------------------------------------
# bad input


def test_bad_input_raises_value_error():
    s = random_fluid(100, 0.2, seed=1)
    for e in (-0.1, 1.5, math.nan):
        with pytest.raises(ValueError, match="restitution"):
            HardSphereEngine(s, restitution=e)
    for tc in (-1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="contact_duration"):
            HardSphereEngine(s, contact_duration=tc)
    with pytest.raises(ValueError, match="cell_factor"):
        HardSphereEngine(s, cell_factor=0.5)
    with pytest.raises(ValueError, match="cell"):
        HardSphereEngine(s, cell_factor=s.box_length / 2.5)  # fewer than 3 cells per side
    eng = HardSphereEngine(s)
    for until in (-1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="until"):
            eng.advance(until=until)
    eng.advance(until=1.0)
    with pytest.raises(ValueError, match="earlier"):
        eng.advance(until=0.5)
    for m in (0, -3, 2.5):
        with pytest.raises(ValueError, match="max_collisions"):
            eng.advance(max_collisions=m)
    with pytest.raises(ValueError):
        eng.advance()
    with pytest.raises(ValueError, match="shape"):
        eng.set_velocities(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="finite"):
        eng.set_velocities(np.full(eng.vel.shape, np.nan))
    with pytest.raises(ValueError, match="factor"):
        eng.rescale_velocities(0.0)
    # box smaller than 3 diameters
    small = State(np.array([[0.5, 0.5, 0.5], [2.0, 2.0, 2.0]]), np.zeros((2, 3)), 2.9)
    with pytest.raises(ValueError, match="box"):
        HardSphereEngine(small)
    # overlapping input
    ov = line_state([2.0, 2.5], [1.0, 0.0])
    with pytest.raises(ValueError, match="overlap"):
        HardSphereEngine(ov)


def test_chunk_stats_and_repr():
    eng = HardSphereEngine(random_fluid(100, 0.2, seed=1))
    st = eng.advance(until=2.0)
    assert isinstance(st, Chunk)
    assert st.start_time == 0.0 and st.duration == 2.0 and st.end_time == 2.0
    d = st.diagnostics
    assert d["events"] == st.collisions + d["cell_crossings"] + d["stale_events"]
    with pytest.raises(AttributeError):
        st.collisions = 3  # frozen
    assert "HardSphereEngine(N=100" in repr(eng)
    par = eng.parameters()
    assert par["restitution"] == 1.0 and par["n_particles"] == 100 and "version" in par
