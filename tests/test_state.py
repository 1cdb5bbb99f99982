"""State construction, ASE round trip and input validation."""

import math

import numpy as np
import pytest

from chargedgas.state import State, random_fluid


@pytest.mark.parametrize(
    "n,nu", [(200, 0.01), (500, 0.1), (1000, 0.3), (1000, 0.45), (300, 0.45), (2, 0.001),
             (37, 0.3),
             # the densest case is a 7 s melt: with the long runs (the default suite keeps
             # N = 1000 at ν = 0.45 and stays under its 5-minute budget)
             pytest.param(4096, 0.49, marks=pytest.mark.slow)]
)
def test_random_fluid_is_a_valid_fluid(n, nu):
    s = random_fluid(n, nu, temperature=1.7, seed=3)
    assert s.n_particles == n
    assert s.packing_fraction == pytest.approx(nu, rel=1e-12)
    assert len(s.overlaps(tolerance=0.0)) == 0
    assert s.temperature == pytest.approx(1.7, rel=1e-12)
    assert np.allclose(s.momentum, 0.0, atol=1e-10)
    assert np.all((s.positions >= 0) & (s.positions < s.box_length))


def test_random_fluid_has_melted():
    # Structure factor at the reciprocal vectors of the starting fcc lattice: a crystal gives
    # S ~ N; a fluid gives an exponentially distributed |ρ_k|²/N of mean S(k) ≲ 3, so a
    # value above 25 (probability < e^-8 for a fluid) means the lattice survived.
    n, nu = 1000, 0.45
    s = random_fluid(n, nu, seed=5)
    from chargedgas.state import _fcc_sites

    sites = _fcc_sites(n, s.box_length, nu)
    # an fcc cell holds two lattice planes per axis: cell side = 2 L / (distinct coordinates)
    cell = np.array([s.box_length / len(np.unique(np.round(sites[:, k], 9))) * 2
                     for k in range(3)])
    for kv in [(1, 1, 1), (2, 0, 0), (2, 2, 0), (1, -1, 1)]:
        k = 2 * np.pi / cell * np.array(kv)
        assert abs(np.exp(1j * s.positions @ k).sum()) ** 2 / n < 25


def test_same_seed_same_state():
    a = random_fluid(300, 0.2, seed=11)
    b = random_fluid(300, 0.2, seed=11)
    c = random_fluid(300, 0.2, seed=12)
    assert np.array_equal(a.positions, b.positions) and np.array_equal(a.velocities, b.velocities)
    assert not np.array_equal(a.positions, c.positions)


def test_ase_round_trip():
    s = random_fluid(100, 0.1, seed=1, charge=0.5)
    s.time = 3.25
    atoms = s.to_atoms()
    assert np.allclose(atoms.get_initial_charges(), 0.5)
    assert np.allclose(atoms.arrays["radius"], 0.5)
    back = State.from_atoms(atoms)
    assert np.allclose(back.positions, s.positions)
    assert np.allclose(back.velocities, s.velocities)
    assert back.time == 3.25
    assert np.allclose(back.charges, 0.5)


def test_ase_overlap_and_cell_errors():
    from ase import Atoms

    atoms = Atoms("X2", positions=[[1, 1, 1], [1.5, 1, 1]], cell=[5, 5, 5], pbc=True)
    with pytest.raises(ValueError, match="overlapping"):
        State.from_atoms(atoms)
    atoms = Atoms("X2", positions=[[1, 1, 1], [3, 1, 1]], cell=[5, 6, 5], pbc=True)
    with pytest.raises(ValueError, match="cubic"):
        State.from_atoms(atoms)
    atoms = Atoms("X2", positions=[[1, 1, 1], [3, 1, 1]], cell=[5, 5, 5], pbc=False)
    with pytest.raises(ValueError, match="periodic"):
        State.from_atoms(atoms)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(n_particles=1, packing_fraction=0.1), "≥ 2"),
        (dict(n_particles=100, packing_fraction=0.0), "packing_fraction"),
        (dict(n_particles=100, packing_fraction=-0.1), "packing_fraction"),
        (dict(n_particles=100, packing_fraction=0.6), "packing_fraction"),
        (dict(n_particles=100, packing_fraction=math.nan), "finite"),
        (dict(n_particles=100, packing_fraction=0.1, temperature=0.0), "temperature"),
        (dict(n_particles=100, packing_fraction=0.1, temperature=math.inf), "finite"),
        (dict(n_particles=4, packing_fraction=0.4), "box"),
        (dict(n_particles=2.5, packing_fraction=0.1), "integer"),
    ],
)
def test_random_fluid_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        random_fluid(**kwargs)


def test_state_bad_arrays():
    with pytest.raises(ValueError, match="shape"):
        State(np.zeros((3, 2)), np.zeros((3, 2)), 5.0)
    with pytest.raises(ValueError, match="non-finite"):
        State(np.array([[0, 0, 0], [np.nan, 1, 1.0]]), np.zeros((2, 3)), 5.0)
    with pytest.raises(ValueError, match="box_length"):
        State(np.zeros((2, 3)), np.zeros((2, 3)), -1.0)


def test_temperature_counts_3n_minus_3_degrees_of_freedom():
    """The total momentum is fixed, so T = Σ m|v − V|²/(3N − 3): two spheres moving apart at
    ±1 carry Σ m v² = 2 over 3 degrees of freedom, T = 2/3 (with 3N it would be 1/3)."""
    import numpy as np

    from chargedgas.state import State

    s = State(np.array([[1.0, 1, 1], [3.0, 1, 1]]), np.array([[1.0, 0, 0], [-1.0, 0, 0]]), 5.0)
    assert s.temperature == 2.0 / 3.0
    # a drift of the centre of mass does not count
    s.velocities += 7.0
    assert abs(s.temperature - 2.0 / 3.0) < 1e-12
