"""Kernels of the multiple-time-step inner step against their plain references: the fused list
build against build_neighbor_list + half_list + filter_neighbor_list, the batched short-range
force against the one-pass kernel (bitwise) and against a dense numpy sum."""

from __future__ import annotations

import numpy as np
import pytest

from chargedgas.dynamics import kernels as K
from chargedgas.state import random_fluid


@pytest.mark.parametrize("n, nu, rlist, rsub", [(1000, 0.02, 5.4, 2.3), (500, 0.15, 2.6, 1.4),
                                                (64, 0.15, 2.4, 1.3), (300, 0.05, 5.0, 2.2)])
def test_mts_lists_are_exactly_the_separate_lists(n, nu, rlist, rsub):
    s = random_fluid(n, nu, seed=5)
    pos = s.positions.copy()
    pos[:7] -= 0.02  # a mid-step rebuild sees positions slightly outside [0, L)
    pos[7:11] += 0.03
    box = s.box_length
    start, idx = K.build_neighbor_list(pos, box, rlist)
    want = (start, idx) + K.half_list(start, idx) + K.filter_neighbor_list(pos, box, start, idx,
                                                                          rsub)
    got = K.build_mts_lists(pos, box, rlist, rsub)
    assert idx.size > 0 and want[5].size > 0
    for w, g in zip(want, got, strict=True):
        assert w.dtype == g.dtype
        np.testing.assert_array_equal(w, g)


@pytest.mark.parametrize("n, nu, rlist, rsub", [(1000, 0.02, 5.4, 2.3), (2000, 0.15, 2.6, 1.4),
                                                (64, 0.15, 2.4, 1.3), (300, 0.05, 5.0, 2.2)])
@pytest.mark.parametrize("clustered", [False, True])
def test_lists_searched_on_two_threads_are_those_of_one(n, nu, rlist, rsub, clustered):
    # the search's slabs split between this thread and the helper, joined in order: the same
    # lists bit for bit, also when a dense cluster overflows one half's first guess of its
    # pair count (its retry) and for boxes too small for cells (all pairs)
    from chargedgas.dynamics.neighbor_lists import build_lists

    s = random_fluid(n, nu, seed=8)
    pos = s.positions.copy()
    box = s.box_length
    if clustered:
        pos[: n // 3] *= 0.25  # a third of the gas in 1/64 of the box, in the first slabs
    pos[:5] -= 0.02
    want = K.build_mts_lists(pos, box, rlist, rsub)
    assert want[1].size > 0 and want[5].size > 0
    for with_half in (True, False):
        got = build_lists(pos, box, rlist, rsub, with_half=with_half, threads=2)
        for k, (w, g) in enumerate(zip(want, got, strict=True)):
            if not with_half and k in (2, 3):  # no half list
                assert k == 2 or g.size == 0
                continue
            assert w.dtype == g.dtype
            np.testing.assert_array_equal(w, g)


def _dense_short_forces(pos, q, box, r_on, r_off):
    d = pos[:, None, :] - pos[None, :, :]
    d -= box * np.round(d / box)
    r = np.sqrt((d**2).sum(-1))
    np.fill_diagonal(r, np.inf)
    x = np.clip((r - r_on) / (r_off - r_on), 0.0, 1.0)
    s = 1.0 - x**3 * (10.0 - 15.0 * x + 6.0 * x * x)
    ds = -30.0 * x * x * (1.0 - x) ** 2 / (r_off - r_on)
    fr = np.outer(q, q) * (s / r**2 - ds / r) / r
    return (fr[:, :, None] * d).sum(axis=1)


@pytest.mark.parametrize("n, nu, skin", [(1000, 0.02, 1.0), (400, 0.05, 0.3), (300, 0.2, 0.5)])
def test_batched_short_force_is_bitwise_the_one_pass_force(n, nu, skin):
    s = random_fluid(n, nu, seed=6)
    rng = np.random.default_rng(7)
    pos = s.positions
    q = rng.choice([-1.3, 0.7, 1.0], size=n)
    box = s.box_length
    r_on, r_off = 2.0, 4.0
    start, idx, hs, hi, _, _ = K.build_mts_lists(pos, box, r_off + skin, 1.2 + skin)
    f1 = np.empty_like(pos)
    f2 = np.full_like(pos, np.nan)
    K.short_range_forces(pos, q, box, hs, hi, r_on, r_off, f1)
    longest = int(np.max(np.diff(hs)))
    wst = np.empty(n + 1, dtype=np.int64)
    # one block; blocks of about the longest row (many blocks, some rows exactly filling one)
    for cap in (hi.size, longest, longest + 1, 2 * longest):
        work = np.empty((5, cap))
        wj = np.empty(cap, dtype=np.int64)
        f2[:] = np.nan
        m = K.short_range_forces_batched(pos, q, box, hs, hi, r_on, r_off, f2, work, wj, wst)
        assert 0 < m < hi.size
        np.testing.assert_array_equal(f1, f2)
    ref = _dense_short_forces(pos, q, box, r_on, r_off)
    scale = np.abs(ref).max()
    assert np.abs(f2 - ref).max() <= 1e-12 * scale
    # forces of a pair sum: the total is zero to round-off
    assert np.abs(f2.sum(axis=0)).max() <= 1e-12 * scale * n
    with pytest.raises(ValueError, match="longer than the work arrays"):
        K.short_range_forces_batched(pos, q, box, hs, hi, r_on, r_off, f2,
                                     work[:, :longest - 1], wj, wst)
    with pytest.raises(ValueError, match="wrong shape"):
        K.short_range_forces_batched(pos, q, box, hs, hi, r_on, r_off, f2, work, wj, wst[:n])


def test_mts_outer_call_accuracy():
    """The outer Ewald call of MTS runs at max(ε, min(10 ε, 1e-3)) unless long_accuracy is
    given; single stepping keeps ε; bad values are refused."""
    from chargedgas.dynamics import ChargedDynamics, set_charges

    s = random_fluid(400, 0.02, seed=8)
    set_charges(s, coupling=8.0)
    mts = ChargedDynamics(s.copy(), mts=True)
    assert mts.mts and mts.long_accuracy == 1e-3 and mts.coulomb.accuracy == 1e-3
    assert mts.parameters()["long_accuracy"] == 1e-3
    tight = ChargedDynamics(s.copy(), mts=True, ewald_accuracy=1e-6)
    assert tight.coulomb.accuracy == pytest.approx(1e-5)
    assert ChargedDynamics(s.copy(), mts=True, ewald_accuracy=0.05).coulomb.accuracy == 0.05
    assert ChargedDynamics(s.copy(), mts=True, long_accuracy=2e-4).coulomb.accuracy == 2e-4
    single = ChargedDynamics(s.copy(), mts=False, long_accuracy=2e-3)
    assert single.long_accuracy is None and single.coulomb.accuracy == 1e-4
    from chargedgas.ewald import Ewald

    own = Ewald(s.box_length, charges=s.charges, accuracy=1e-4)
    given = ChargedDynamics(s.copy(), mts=True, coulomb=own)
    assert given.coulomb is own and given.long_accuracy is None and own.accuracy == 1e-4
    for bad in (0.0, -1e-3, 0.5, float("nan")):
        with pytest.raises(ValueError, match="long_accuracy"):
            ChargedDynamics(s.copy(), mts=True, long_accuracy=bad)


def test_neighbor_list_of_a_cluster_overflows_the_first_estimate():
    """All particles in one corner of the box: far more pairs than the uniform-density
    estimate the pair buffers are sized by (the search must retry, not lose pairs)."""
    rng = np.random.default_rng(10)
    box, n, rlist = 40.0, 400, 3.0
    pos = rng.uniform(0.0, 5.0, size=(n, 3))
    start, idx = K.build_neighbor_list(pos, box, rlist)
    d = pos[:, None, :] - pos[None, :, :]
    d -= box * np.round(d / box)
    close = ((d**2).sum(-1) < rlist**2) & ~np.eye(n, dtype=bool)
    expected_uniform = 4.0 / 3.0 * np.pi * rlist**3 * n / box**3 * n
    assert close.sum() > 10 * expected_uniform
    for i in range(n):
        row = idx[start[i]:start[i + 1]]
        assert row.size == len(set(row.tolist()))
        assert set(row.tolist()) == set(np.flatnonzero(close[i]).tolist()), i
