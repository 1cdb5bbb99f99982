"""Tests of chargedgas.ewald: kernels against plain-numpy references, exact lattice sums,
consistency (−∇E, α independence, invariances) and the accuracy contract.

Accuracy contract: the relative RMS force error ε = RMS|F − F_ref| / RMS|F_ref| must not
exceed the requested accuracy.  F_ref is classic Ewald at accuracy 1e-11, itself checked
against a second reference with a different α (their difference must be < 1e-9, far below
the smallest accuracy tested, 1e-7).  No statistical tolerance is involved in that
comparison: the requirement is a hard bound per configuration.
"""

from __future__ import annotations

import functools
import math
import os
import time

import numba
import numpy as np
import pytest
from ase import Atoms
from ase.calculators.fd import calculate_numerical_forces
from scipy.special import erfc

from chargedgas.ewald import Ewald, EwaldCalculator, energy_forces, tuning
from chargedgas.ewald.classic import classic_reciprocal, half_space_kvectors, kspace_coefficients
from chargedgas.ewald.realspace import (
    N_CHUNKS,
    erfc_interp,
    erfc_table,
    real_space,
    real_space_cells,
    real_space_cells_half,
    real_space_images,
)
from chargedgas.ewald.spme import SPMEReciprocal, bspline_weights

METHODS = ("classic", "spme")


# --------------------------------------------------------------------------- helpers
@functools.cache
def random_spheres(n: int, nu: float, seed: int = 0):
    """Random sequential insertion of n non-overlapping unit spheres at packing fraction ν."""
    box = (n * math.pi / (6.0 * nu)) ** (1.0 / 3.0)
    rng = np.random.default_rng(seed)
    nc = max(1, int(box // 1.0))
    cells: dict = {}
    pos = np.empty((n, 3))
    k = 0
    while k < n:
        x = rng.random(3) * box
        c = tuple(int(v) % nc for v in x * nc / box)
        ok = True
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                for dz in (-1, 0, 1):
                    key = ((c[0] + dx) % nc, (c[1] + dy) % nc, (c[2] + dz) % nc)
                    for j in cells.get(key, ()):
                        r = x - pos[j]
                        r -= box * np.round(r / box)
                        if r @ r < 1.0:
                            ok = False
                            break
                    if not ok:
                        break
                if not ok:
                    break
            if not ok:
                break
        if ok:
            pos[k] = x
            cells.setdefault(c, []).append(k)
            k += 1
    pos.setflags(write=False)
    return pos, box


def rel_rms(f, fref) -> float:
    return float(np.sqrt(((f - fref) ** 2).sum(axis=1).mean() / (fref**2).sum(axis=1).mean()))


@functools.cache
def reference_forces(n: int, nu: float, seed: int = 0):
    """Converged classic Ewald (ε = 1e-11), verified against a second α."""
    pos, box = random_spheres(n, nu, seed)
    q = np.ones(n)
    ref = Ewald(box, q, accuracy=1e-11, method="classic")
    e, f = ref.energy_forces(pos)
    ref2 = Ewald(box, q, accuracy=1e-11, method="classic", alpha=1.25 * ref.alpha)
    e2, f2 = ref2.energy_forces(pos)
    assert rel_rms(f2, f) < 1e-9
    assert abs(e2 - e) < 1e-9 * abs(e)
    return e, f


def direct_real(pos, q, box, alpha, r_cut):
    """Plain-numpy real-space sum over all pairs and images within r_cut."""
    n = len(q)
    n_img = int(math.ceil(r_cut / box + 0.5))
    rng = np.arange(-n_img, n_img + 1)
    shifts = box * np.stack(np.meshgrid(rng, rng, rng, indexing="ij"), -1).reshape(-1, 3)
    e = 0.0
    f = np.zeros((n, 3))
    for i in range(n):
        d = pos[i] - pos  # (n, 3)
        d -= box * np.round(d / box)
        r = d[:, None, :] + shifts[None, :, :]
        r2 = (r**2).sum(-1)
        mask = (r2 < r_cut**2) & (r2 > 0)
        rr = np.sqrt(r2[mask])
        qq = np.broadcast_to(q[:, None], r2.shape)[mask]
        e += 0.5 * q[i] * np.sum(qq * erfc(alpha * rr) / rr)
        fs = qq * (erfc(alpha * rr) / rr + 2 * alpha / math.sqrt(math.pi)
                   * np.exp(-(alpha * rr) ** 2)) / rr**2
        f[i] = q[i] * (fs[:, None] * r[mask]).sum(0)
    return e, f


def direct_reciprocal(pos, q, box, alpha, k_max):
    """Plain-numpy classic reciprocal sum over the full sphere |m| ≤ k_max."""
    rng = np.arange(-k_max, k_max + 1)
    m = np.stack(np.meshgrid(rng, rng, rng, indexing="ij"), -1).reshape(-1, 3)
    m2 = (m**2).sum(1)
    m = m[(m2 > 0) & (m2 <= k_max**2)]
    k = 2 * np.pi * m / box
    k2 = (k**2).sum(1)
    a = np.exp(-k2 / (4 * alpha**2)) / k2
    ph = np.exp(1j * pos @ k.T)  # (n, M)
    s = (q[:, None] * ph).sum(0)
    vol = box**3
    e = 2 * np.pi / vol * np.sum(a * np.abs(s) ** 2)
    f = 4 * np.pi / vol * q[:, None] * ((a * (ph * np.conj(s)).imag) @ k)
    return e, f


def bspline_ref(x: float, p: int) -> float:
    """Cardinal B-spline M_p(x) by its defining recursion."""
    if p == 1:
        return 1.0 if 0.0 <= x < 1.0 else 0.0
    return (x * bspline_ref(x, p - 1) + (p - x) * bspline_ref(x - 1, p - 1)) / (p - 1)


def nacl():
    pos, q = [], []
    for x in range(2):
        for y in range(2):
            for z in range(2):
                pos.append((x, y, z))
                q.append(1.0 if (x + y + z) % 2 == 0 else -1.0)
    return np.array(pos, float), np.array(q), 2.0


# --------------------------------------------------------------------------- kernels
@pytest.mark.parametrize("order", [3, 4, 5, 7, 10])
def test_bspline_weights_match_recursion(order):
    rng = np.random.default_rng(order)
    c = np.empty(order)
    dc = np.empty(order)
    for w in rng.random(5):
        bspline_weights(w, order, c, dc)
        ref = [bspline_ref(w + j, order) for j in range(order)]
        np.testing.assert_allclose(c, ref, rtol=0, atol=1e-14)
        assert abs(c.sum() - 1.0) < 1e-14  # partition of unity
        h = 1e-6
        fd = [(bspline_ref(w + j + h, order) - bspline_ref(w + j - h, order)) / (2 * h)
              for j in range(order)]
        np.testing.assert_allclose(dc, fd, rtol=0, atol=1e-8)


def test_erfc_table_accuracy():
    tab = erfc_table(6.5)
    inv_h = tab.shape[0] / 6.5
    x = np.random.default_rng(1).random(20000) * 6.5
    v = np.array([erfc_interp(xx, tab, inv_h) for xx in x])
    assert np.abs(v[:, 0] - erfc(x)).max() < 5e-15
    assert np.abs(v[:, 1] + 2 / math.sqrt(math.pi) * np.exp(-x * x)).max() < 1e-12


def test_real_space_kernels_match_numpy():
    pos, box = random_spheres(80, 0.05, 3)
    q = np.random.default_rng(3).choice([-1.0, 2.0], size=80)
    alpha, r_cut = 0.9, 0.45 * box
    e_ref, f_ref = direct_real(pos, q, box, alpha, r_cut)
    f1 = np.zeros((80, 3))
    e1, _ = real_space_images(pos, q, box, alpha, r_cut, f1)
    f2 = np.zeros((80, 3))
    for nc, reach in [(3, 1), (4, 1), (5, 2), (7, 3)]:
        rc = min(r_cut, box / nc * reach)
        e_r, f_r = direct_real(pos, q, box, alpha, rc)
        tab = erfc_table(alpha * rc)
        e2, _ = real_space_cells(pos, q, box, alpha, rc, nc, reach, tab, f2)
        assert abs(e2 - e_r) < 1e-12 * abs(e_r)
        np.testing.assert_allclose(f2, f_r, rtol=0, atol=1e-12 * np.abs(f_r).max())
        work = np.full((N_CHUNKS, 80, 3), np.nan)  # stale work space must not leak in
        e2, _ = real_space_cells_half(pos, q, box, alpha, rc, nc, reach, tab, f2, work)
        assert abs(e2 - e_r) < 1e-12 * abs(e_r)
        np.testing.assert_allclose(f2, f_r, rtol=0, atol=1e-12 * np.abs(f_r).max())
    assert abs(e1 - e_ref) < 1e-12 * abs(e_ref)
    np.testing.assert_allclose(f1, f_ref, rtol=0, atol=1e-12 * np.abs(f_ref).max())
    # r_cut > L: the image kernel includes self-images
    e3, _ = real_space_images(pos[:5], q[:5], 2.0, 1.0, 3.3, f1[:5])
    e3_ref, f3_ref = direct_real(pos[:5] % 2.0, q[:5], 2.0, 1.0, 3.3)
    assert abs(e3 - e3_ref) < 1e-12 * abs(e3_ref)


def test_real_space_dispatch_uses_cells_for_large_boxes():
    pos, box = random_spheres(300, 0.1, 4)
    q = np.ones(300)
    f_cells = np.zeros((300, 3))
    f_img = np.zeros((300, 3))
    e_c, _ = real_space(pos, q, box, 1.0, 3.0, f_cells)
    e_i, _ = real_space_images(pos, q, box, 1.0, 3.0, f_img)
    assert abs(e_c - e_i) < 1e-12 * abs(e_i)
    np.testing.assert_allclose(f_cells, f_img, rtol=0, atol=1e-12 * np.abs(f_img).max())


def test_classic_reciprocal_matches_numpy():
    pos, box = random_spheres(50, 0.05, 5)
    q = np.random.default_rng(5).normal(size=50)
    alpha, k_max = 0.8, 7
    mv = half_space_kvectors(k_max)
    f = np.zeros((50, 3))
    e = classic_reciprocal(pos, q, box, mv, kspace_coefficients(mv, box, alpha), k_max, f)
    e_ref, f_ref = direct_reciprocal(pos, q, box, alpha, k_max)
    assert abs(e - e_ref) < 1e-12 * abs(e_ref)
    np.testing.assert_allclose(f, f_ref, rtol=0, atol=1e-12 * np.abs(f_ref).max())


def test_spme_reciprocal_converges_to_classic():
    pos, box = random_spheres(60, 0.05, 6)
    q = np.random.default_rng(6).normal(size=60)
    alpha = 0.7
    k_max = int(6.5 * alpha * box / math.pi) + 1
    e_ref, f_ref = direct_reciprocal(pos, q, box, alpha, k_max)
    errs = []
    for mesh in (16, 32, 64):
        f = np.zeros((60, 3))
        e = SPMEReciprocal(box, alpha, mesh, 8)(pos, q, f)
        errs.append(rel_rms(f - f.mean(0), f_ref))
        if mesh == 64:
            assert abs(e - e_ref) < 1e-9 * abs(e_ref)
    # the mesh error falls by orders of magnitude per halving of h (p = 8)
    assert errs[2] < 1e-8 and errs[1] < errs[0] / 50 and errs[2] < errs[1] / 50


# --------------------------------------------------------------------------- exact sums
MADELUNG = {"nacl": 1.747564594633, "cscl": 1.762674773070, "bcc_ocp": -0.895929255682}


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("crystal", sorted(MADELUNG))
def test_madelung_constants(method, crystal):
    if crystal == "nacl":
        pos, q, box = nacl()
        ew = Ewald(box, q, accuracy=1e-12, method=method)
        e, f = ew.energy_forces(pos)
        value = -2.0 * e / len(q)  # per ion pair, nearest-neighbour distance 1
    elif crystal == "cscl":
        pos, q = np.array([[0, 0, 0], [0.5, 0.5, 0.5]]), np.array([1.0, -1.0])
        rnn = math.sqrt(3) / 2
        ew = Ewald(1.0, q, accuracy=1e-12, method=method, closest_approach=rnn)
        e, f = ew.energy_forces(pos)
        value = -e * rnn
    else:
        pos, q = np.array([[0, 0, 0], [0.5, 0.5, 0.5]]), np.array([1.0, 1.0])
        a_ws = (3.0 / (4.0 * math.pi * 2.0)) ** (1.0 / 3.0)
        ew = Ewald(1.0, q, accuracy=1e-12, method=method, closest_approach=math.sqrt(3) / 2)
        e, f = ew.energy_forces(pos)
        value = e / 2 * a_ws
        assert ew.last_components["background"] < 0.0
    assert abs(value - MADELUNG[crystal]) < 1e-10
    assert np.abs(f).max() < 1e-10  # lattice sites are force free by symmetry


# --------------------------------------------------------------------------- consistency
@pytest.mark.parametrize("method", METHODS)
def test_forces_are_minus_gradient(method):
    pos, box = random_spheres(24, 0.05, 7)
    q = np.random.default_rng(7).choice([-1.0, 1.0, 2.0], size=24)
    atoms = Atoms(positions=pos, cell=[box] * 3, pbc=True, charges=q)
    atoms.calc = EwaldCalculator(accuracy=1e-10, method=method)
    f = atoms.get_forces()
    some = [0, 5, 11, 17]
    f_num = calculate_numerical_forces(atoms, eps=1e-4, iatoms=some)
    # central differences: truncation ~ d² |∂³E| ~ 1e-8 · |F| near contact
    np.testing.assert_allclose(f[some], f_num, rtol=0, atol=2e-7 * np.abs(f).max())


@pytest.mark.parametrize("method", METHODS)
def test_total_force_zero_and_translation_invariance(method):
    pos, box = random_spheres(200, 0.1, 8)
    q = np.ones(200)
    acc = 1e-6
    ew = Ewald(box, q, accuracy=acc, method=method)
    e, f = ew.energy_forces(pos)
    rms = np.sqrt((f**2).sum(1).mean())
    assert np.abs(f.sum(0)).max() < 1e-10 * rms * 200
    shift = np.array([0.37, -1.91, 5.3])
    e2, f2 = ew.energy_forces(pos + shift)
    if method == "classic":
        # exact invariance up to rounding
        assert abs(e2 - e) < 1e-11 * abs(e)
        assert rel_rms(f2, f) < 1e-11
    else:
        # the mesh breaks invariance; both results are within ε of the exact one, so their
        # difference is within 2ε (triangle inequality)
        _, fref = reference_forces(200, 0.1, 8)
        assert rel_rms(f, fref) <= acc and rel_rms(f2, fref) <= acc
        assert rel_rms(f2, f) <= 2 * acc


@pytest.mark.parametrize("method", METHODS)
def test_energy_independent_of_alpha(method):
    pos, box = random_spheres(100, 0.1, 9)
    q = np.ones(100)
    energies = []
    for alpha in (0.6, 0.9, 1.3):
        ew = Ewald(box, q, accuracy=1e-10, method=method, alpha=alpha)
        energies.append(ew.energy(pos))
        assert ew.alpha == alpha
    # energy error ~ ε · |E_pair| per pair scale; here |E| ~ 10² q²/d
    assert np.ptp(energies) < 1e-8 * abs(energies[0])


@pytest.mark.parametrize("method", METHODS)
def test_energy_scales_as_charge_squared(method):
    pos, box = random_spheres(100, 0.1, 10)
    q = np.random.default_rng(10).choice([0.5, 1.0], size=100)
    e1, f1 = Ewald(box, q, accuracy=1e-6, method=method).energy_forces(pos)
    e3, f3 = Ewald(box, 3 * q, accuracy=1e-6, method=method).energy_forces(pos)
    assert abs(e3 - 9 * e1) < 1e-12 * abs(9 * e1)
    np.testing.assert_allclose(f3, 9 * f1, rtol=0, atol=1e-12 * np.abs(f3).max())


def test_neutral_bipolar_system_has_no_background_and_methods_agree():
    pos, box = random_spheres(200, 0.1, 11)
    q = np.where(np.arange(200) % 2 == 0, 1.0, -1.0)
    acc = 1e-5
    ec = Ewald(box, q, accuracy=acc, method="classic")
    es = Ewald(box, q, accuracy=acc, method="spme")
    e1, f1 = ec.energy_forces(pos)
    e2, f2 = es.energy_forces(pos)
    assert ec.last_components["background"] == 0.0
    assert rel_rms(f2, f1) <= acc
    assert abs(e2 - e1) < acc * abs(e1)


def test_results_independent_of_thread_count():
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs 2 numba threads")
    pos, box = random_spheres(300, 0.1, 12)
    q = np.ones(300)
    for method in METHODS:
        out = []
        for threads in (1, 2):
            ew = Ewald(box, q, accuracy=1e-5, method=method, threads=threads)
            out.append(ew.energy_forces(pos))
        assert out[0][0] == out[1][0]
        assert np.array_equal(out[0][1], out[1][1])


def _ion_gas_and_its_one_thread_sum():
    """2000 alternating ±1 charges at ν = 0.1 and their SPME sum on one thread (the bits the
    two-thread paths must reproduce)."""
    pos, box = random_spheres(2000, 0.1, 3)
    q = np.where(np.arange(2000) % 2 == 0, 1.0, -1.0)
    e1, f1 = Ewald(box, q, accuracy=1e-4, method="spme", threads=1).energy_forces(pos)
    return pos, box, q, e1, f1


def test_concurrent_real_space_is_bitwise_and_reports_overlaps():
    # SPME on ≥ 2 threads: real space on a helper thread beside the mesh part
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs 2 numba threads")
    from chargedgas import helper_thread

    pos, box, q, e1, f1 = _ion_gas_and_its_one_thread_sum()
    ew = Ewald(box, q, accuracy=1e-4, method="spme", threads=2)
    assert ew.parameters.r_cut < box / 3  # the cell kernel, not the image sum
    for _ in range(2):
        e2, f2 = ew.energy_forces(pos)
        assert e2 == e1 and np.array_equal(f2, f1)
    from chargedgas.ewald.summation import _threadsafe_layer

    if not _threadsafe_layer():
        pytest.skip("numba's threading layer (workqueue) runs parallel kernels from one "
                    "Python thread only: no helper thread here")
    assert helper_thread._POOL and helper_thread._POOL[0][0] == os.getpid()
    bad = pos.copy()
    bad[1] = bad[0]
    with pytest.raises(ValueError, match="coincide"):
        ew.energy_forces(bad)
    assert np.array_equal(ew.energy_forces(pos)[1], f1)  # the helper is free again


def test_overlap_work_runs_once_and_changes_nothing():
    # the caller's overlap task runs exactly once on either path (beside the real-space
    # helper with SPME on 2 threads, after the sum on 1), the sum is unchanged, and an error
    # in the task surfaces only after the helper has finished
    pos, box, q, e1, f1 = _ion_gas_and_its_one_thread_sum()
    for threads in (1, 2) if numba.config.NUMBA_NUM_THREADS >= 2 else (1,):
        ew = Ewald(box, q, accuracy=1e-4, method="spme", threads=threads)
        calls = []
        e2, f2 = ew.energy_forces(pos, overlap=lambda calls=calls: calls.append(1))
        assert calls == [1] and e2 == e1 and np.array_equal(f2, f1)

        def failing():
            raise RuntimeError("overlap task failed")

        with pytest.raises(RuntimeError, match="overlap task failed"):
            ew.energy_forces(pos, overlap=failing)
        assert np.array_equal(ew.energy_forces(pos)[1], f1)


def test_gather_in_any_split_from_two_threads_is_bitwise():
    # the SPME gather handed out in blocks (Ewald on 2 threads shares it with the real-space
    # helper): any split of the slots, gathered from two Python threads at once, gives the
    # forces and energy of one whole call, bit for bit
    import threading

    from chargedgas.ewald.spme import SPMEReciprocal
    from chargedgas.ewald.summation import _SharedGather

    pos, box = random_spheres(1500, 0.1, 5)
    q = np.where(np.arange(1500) % 3 == 0, 2.0, -1.0)
    sp = SPMEReciprocal(box, 0.8, 32, 7)
    f1 = np.zeros((1500, 3))
    e1 = sp(pos, q, f1)
    from chargedgas.ewald.summation import _threadsafe_layer

    if not _threadsafe_layer():  # known from here on: sp ran parallel kernels
        pytest.skip("numba's threading layer (workqueue) runs parallel kernels from one "
                    "Python thread only; Ewald then does not share the gather")
    for min_block in (1, 7, 256, 5000):
        f2 = np.full((1500, 3), np.nan)
        sp.mesh_potential(pos, q)
        share = _SharedGather(sp, f2, min_block=min_block)
        helper = threading.Thread(target=share.work)
        helper.start()  # waits until the share is open
        share.open()
        share.work()
        helper.join()
        assert sp.energy() == e1 and np.array_equal(f2, f1)


def test_failed_mesh_stage_releases_the_helper():
    # an error before the gather is shared must not leave the helper waiting for it: the
    # call raises (no hang) and the next call is right
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs 2 numba threads")
    pos, box, q, e1, f1 = _ion_gas_and_its_one_thread_sum()
    ew = Ewald(box, q, accuracy=1e-4, method="spme", threads=2)
    ew.energy_forces(pos)  # the threading layer is known from here on: the shared path

    def broken(*args, **kwargs):
        raise RuntimeError("mesh stage failed")

    ew._spme.mesh_potential = broken
    with pytest.raises(RuntimeError, match="mesh stage failed"):
        ew.energy_forces(pos)
    del ew._spme.mesh_potential
    e2, f2 = ew.energy_forces(pos, overlap=lambda: time.sleep(0.05))
    assert e2 == e1 and np.array_equal(f2, f1)


# --------------------------------------------------------------------------- accuracy
ACCURACIES = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7)


def _check_accuracy(n, nu, method, acc, calibrated):
    pos, box = random_spheres(n, nu, 0)
    _, fref = reference_forces(n, nu, 0)
    q = np.ones(n)
    ew = Ewald(box, q, accuracy=acc, method=method)
    if calibrated:
        ew.calibrate(pos)
    _, f = ew.energy_forces(pos)
    err = rel_rms(f, fref)
    assert err <= acc, (err, ew)
    # the estimate should describe the measured error (within a factor 3 either way)
    est = ew.achieved_error_estimate
    assert est / 3 < err < 3 * est, (err, est, ew)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("nu", (0.01, 0.1, 0.3))
def test_accuracy_contract_n100(method, nu):
    for acc in ACCURACIES:
        for calibrated in (False, True):
            _check_accuracy(100, nu, method, acc, calibrated)


@pytest.mark.parametrize("method", METHODS)
def test_accuracy_contract_n2000_nu01(method):
    for acc in (1e-3, 1e-5):
        _check_accuracy(2000, 0.1, method, acc, calibrated=False)


@pytest.mark.slow
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("nu", (0.01, 0.1, 0.3))
def test_accuracy_contract_n2000(method, nu):
    for acc in ACCURACIES:
        for calibrated in (False, True):
            _check_accuracy(2000, nu, method, acc, calibrated)


@pytest.mark.parametrize("nu", (0.01, 0.3))
def test_spme_and_classic_agree_within_accuracy(nu):
    pos, box = random_spheres(100, nu, 0)
    q = np.ones(100)
    for acc in (1e-3, 1e-5, 1e-7):
        _, fc = energy_forces(pos, q, box, accuracy=acc, method="classic")
        _, fs = energy_forces(pos, q, box, accuracy=acc, method="spme")
        assert rel_rms(fs, fc) <= acc


# --------------------------------------------------------------------------- API
def test_parameters_readable_and_overridable():
    pos, box = random_spheres(100, 0.1, 0)
    ew = Ewald(box, np.ones(100), accuracy=1e-4, method="spme", order=6, mesh=32)
    p = ew.parameters
    assert (p.method, p.order, p.mesh) == ("spme", 6, 32)
    assert p.alpha > 0 and p.r_cut > 0 and p.estimated_error > 0
    assert "mesh=32" in repr(ew)
    ew2 = ew.with_parameters(r_cut=3.0)
    assert ew2.r_cut == 3.0
    meta = ew.metadata()
    assert "version" in meta and meta["n_particles"] == 100
    assert Ewald(box, n_particles=100, mesh=24).parameters.method == "spme"
    assert Ewald(box, n_particles=100, k_max=7).parameters.method == "classic"
    auto = Ewald(box, n_particles=100, accuracy=1e-4)
    assert auto.parameters.method in METHODS
    # tuning balances the estimated real and reciprocal errors below the accuracy
    assert auto.estimated_error <= auto.accuracy


def test_fixed_mesh_or_k_max_tunes_alpha_to_the_accuracy():
    # a fixed mesh (or k_max) used to leave α at the top of the grid (α = 20: the cheapest
    # real space, whatever the reciprocal error); now α is the cheapest that meets the budget
    pos, box = random_spheres(100, 0.1, 0)
    _, fref = reference_forces(100, 0.1, 0)
    q = np.ones(100)
    base = Ewald(box, q, accuracy=1e-4)
    for kw in (dict(method="spme", order=5, mesh=24), dict(method="spme", mesh=20),
               dict(method="classic", k_max=8)):
        ew = base.with_parameters(**kw)
        p = ew.parameters
        assert p.alpha < 5.0 and p.estimated_error <= ew.accuracy, (kw, p)
        assert rel_rms(ew.forces(pos), fref) <= ew.accuracy, (kw, p)
    # unreachable with this mesh at any α: the least estimated error is returned, flagged
    # by an estimate above the accuracy
    ew = Ewald(box, q, accuracy=1e-7, method="spme", order=3, mesh=8)
    assert ew.parameters.estimated_error > ew.accuracy and ew.parameters.alpha < 5.0


def test_mesh_search_over_orders_is_bitwise_the_per_order_search():
    box = (10000 * math.pi / 0.6) ** (1 / 3)
    alphas = np.geomspace(0.3 / box, 20.0, 240)
    targets = np.repeat([3e-5, 6e-5, 1e-3], 80)
    for sw in (box**3 / 10000, 2.5 * box**3 / 10000):
        stacked = tuning._mesh_for_orders(alphas, targets, tuning.AUTO_ORDERS, box, 1.0, sw)
        for p in tuning.AUTO_ORDERS:
            assert np.array_equal(stacked[p],
                                  tuning._mesh_for(alphas, targets, p, box, 1.0, sw)), p


def test_auto_picks_spme_for_large_n():
    box = (10000 * math.pi / 0.6) ** (1 / 3)
    assert Ewald(box, n_particles=10000, accuracy=1e-4).parameters.method == "spme"


def test_ase_calculator_matches_ewald_and_checks_cell():
    pos, box = random_spheres(50, 0.1, 13)
    q = np.ones(50)
    atoms = Atoms(positions=pos, cell=[box] * 3, pbc=True, charges=q)
    atoms.calc = EwaldCalculator(accuracy=1e-8, method="classic")
    e = atoms.get_potential_energy()
    e_ref, f_ref = Ewald(box, q, accuracy=1e-8, method="classic").energy_forces(pos)
    assert e == pytest.approx(e_ref, rel=1e-12)
    np.testing.assert_allclose(atoms.get_forces(), f_ref, rtol=0, atol=1e-12)
    bad = atoms.copy()
    bad.set_cell([box, box, 1.1 * box])
    bad.calc = EwaldCalculator()
    with pytest.raises(ValueError, match="cubic"):
        bad.get_potential_energy()
    bad = atoms.copy()
    bad.pbc = [True, True, False]
    bad.calc = EwaldCalculator()
    with pytest.raises(ValueError, match="periodic"):
        bad.get_potential_energy()
    bad = atoms.copy()
    bad.set_cell([[box, 0, 0], [0.1, box, 0], [0, 0, box]])
    bad.calc = EwaldCalculator()
    with pytest.raises(ValueError, match="cubic"):
        bad.get_potential_energy()


def test_bad_input_is_rejected():
    pos, box = random_spheres(10, 0.05, 14)
    q = np.ones(10)
    with pytest.raises(ValueError, match="accuracy"):
        Ewald(box, q, accuracy=1.0)
    with pytest.raises(ValueError, match="accuracy"):
        Ewald(box, q, accuracy=1e-13)
    with pytest.raises(ValueError, match="box_length"):
        Ewald(-1.0, q)
    with pytest.raises(ValueError, match="box_length"):
        Ewald(float("nan"), q)
    with pytest.raises(ValueError, match="method"):
        Ewald(box, q, method="p3m")
    with pytest.raises(ValueError, match="empty"):
        Ewald(box, np.ones(0))
    with pytest.raises(ValueError, match="empty"):
        energy_forces(np.zeros((0, 3)), np.zeros(0), box)
    with pytest.raises(ValueError, match="match"):
        energy_forces(pos, np.ones(9), box)
    with pytest.raises(ValueError, match="finite"):
        energy_forces(pos, np.array([np.nan] + [1.0] * 9), box)
    bad = pos.copy()
    bad[3, 1] = np.inf
    with pytest.raises(ValueError, match="finite"):
        energy_forces(bad, q, box)
    with pytest.raises(ValueError, match="shape"):
        energy_forces(pos[:, :2], q, box)
    ew = Ewald(box, q, accuracy=1e-4)
    with pytest.raises(ValueError, match="rows"):
        ew.energy_forces(pos[:5])
    same = pos.copy()
    same[1] = same[0]
    with pytest.raises(ValueError, match="coincide"):
        ew.energy_forces(same)
    with pytest.raises(ValueError, match="order"):
        Ewald(box, q, method="spme", order=2)
    with pytest.raises(ValueError, match="spme"):
        Ewald(box, q, method="classic", mesh=32)


def test_one_shot_and_estimates_are_consistent():
    pos, box = random_spheres(100, 0.3, 0)
    q = np.ones(100)
    e, f = energy_forces(pos, q, box, accuracy=1e-4)
    e_ref, f_ref = reference_forces(100, 0.3, 0)
    assert rel_rms(f, f_ref) <= 1e-4
    assert abs(e - e_ref) < 1e-4 * abs(e_ref)
    # the relative estimates are intensive (independent of N at fixed density)
    a = tuning.real_error(0.8, 4.0, 1.0)
    assert float(a) == pytest.approx(math.exp(-(3.2**2)) * math.sqrt(1 / (math.pi * 4.0)))


def test_spme_error_table_is_reproducible():
    """The tabulated SPME error model is what ``spme_error`` measures (deterministic seed)."""
    from chargedgas.ewald._spme_table import TABLE, X_GRID
    from chargedgas.ewald.spme_error import measure_coefficients

    k = 7  # x = 0.4: a 24³ proxy mesh, fast
    c, sigma = measure_coefficients(X_GRID[k], 6)
    # the table is printed with 7 significant digits
    assert c == pytest.approx(TABLE[6][0][k], rel=1e-6)
    assert sigma == pytest.approx(TABLE[6][1][k], rel=1e-6)
    # and the model is monotone in x (finer mesh, smaller error) for every order
    for cs, _ in TABLE.values():
        assert np.all(np.diff(np.log(cs)) > 0)


def test_adaptive_retunes_when_the_force_scale_is_wrong():
    """A 5× too large force_scale makes ε exceed the accuracy; adaptive re-tuning fixes it
    from the next call on, and the temperature option sets the scale a priori."""
    pos, box = random_spheres(100, 0.1, 0)
    q = np.ones(100)
    _, fref = reference_forces(100, 0.1, 0)
    rms = float(np.sqrt((fref**2).sum(1).mean()))
    acc = 1e-5
    for method in METHODS:
        ew = Ewald(box, q, accuracy=acc, method=method, force_scale=5 * rms, adaptive=True)
        _, f1 = ew.energy_forces(pos)
        assert rel_rms(f1, fref) > acc  # the wrong scale really breaks the contract
        assert ew.n_retunes == 1
        _, f2 = ew.energy_forces(pos)
        assert rel_rms(f2, fref) <= acc and ew.n_retunes == 1
        fixed = Ewald(box, q, accuracy=acc, method=method, force_scale=5 * rms, adaptive=False)
        before = fixed.parameters
        fixed.energy_forces(pos)
        assert fixed.parameters == before and fixed.n_retunes == 0
    # temperature: F_T = sqrt(4π T Q²/(N V)) combined with the packing estimate
    ew_t = Ewald(box, q, accuracy=acc, temperature=0.5)
    f_t = tuning.ocp_force_scale(0.5, 100.0, 100, box**3)
    f_pk = Ewald(box, q, accuracy=acc).parameters.force_scale
    assert ew_t.parameters.force_scale == pytest.approx((f_pk**-2 + f_t**-2) ** -0.5)
    with pytest.raises(ValueError, match="temperature"):
        Ewald(box, n_particles=100, temperature=1.0)


@pytest.mark.parametrize("method", METHODS)
def test_edge_cases(method):
    # one charge in a box: only self, background and self-image terms; no force
    one = Ewald(3.0, np.array([2.0]), accuracy=1e-10, method=method)
    e1, f1 = one.energy_forces(np.array([[0.3, 1.0, 2.9]]))
    assert np.all(f1 == 0.0) or np.abs(f1).max() < 1e-12
    # = q²/2 · (Madelung-like self-image sum of a simple cubic OCP) = q² ξ/(2L), ξ = −2.837297
    assert e1 == pytest.approx(4.0 * -2.837297479 / (2 * 3.0), rel=1e-8)
    # all charges zero: zero energy and forces
    pos, box = random_spheres(20, 0.05, 15)
    e0, f0 = Ewald(box, np.zeros(20), method=method).energy_forces(pos)
    assert e0 == 0.0 and np.all(f0 == 0.0)
    # r_cut beyond L/2 (image kernel) agrees with the cell kernel result
    q = np.ones(20)
    e_a, f_a = Ewald(box, q, accuracy=1e-9, method=method).energy_forces(pos)
    e_b, f_b = Ewald(box, q, accuracy=1e-9, method=method, r_cut=0.8 * box).energy_forces(pos)
    assert e_b == pytest.approx(e_a, rel=1e-8)
    assert rel_rms(f_b, f_a) < 2e-9
    # positions outside the box are wrapped
    e_w, f_w = Ewald(box, q, accuracy=1e-9, method=method).energy_forces(pos + 3 * box)
    assert e_w == pytest.approx(e_a, rel=1e-12)


def test_total_forces_match_numpy_bitwise():
    # the fused pass reproduces NumPy's arithmetic order (the adaptive re-tune and the
    # checkpointed tuning see the same RMS force bit for bit)
    from chargedgas.ewald.summation import _pairwise_sum, _total_forces

    rng = np.random.default_rng(7)
    for n in (1, 2, 7, 8, 9, 127, 128, 129, 1000, 4099, 40000):
        a = rng.standard_normal(n) * 10.0 ** rng.uniform(-3, 3, n)
        assert _pairwise_sum(a, 0, n) == np.add.reduce(a)
        fr = rng.standard_normal((n, 3))
        fq = rng.standard_normal((n, 3)) * 1e-2
        for remove in (True, False):
            want = fq - fq.mean(axis=0) if remove else fq.copy()
            want = fr + want
            out = np.empty((n, 3))
            rms = _total_forces(fr, fq, remove, out, np.empty(n))
            assert np.array_equal(out, want)
            assert rms == float(np.sqrt((want**2).sum(axis=1).mean()))
