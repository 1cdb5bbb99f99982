"""Named sweeps: ``quick`` (minutes) and ``full`` (the paper's range at ±1 %, and beyond).

``quick``: ν ∈ {0.02, 0.05, 0.1, 0.2} × Γ ∈ {2, 4, 8}, N = 500, target ±3 % per point.

``full``: ν ∈ {0.01, 0.02, 0.03, 0.05, 0.075, 0.1, 0.15, 0.2} × Γ ∈ {0.5, 1, 2, 3, 4, 6, 8} at
±1 % (±2 % at ν = 0.01, Γ = 8, where collisions are rarest) in ``FULL_REPLICAS`` = 3
independent replicas (other seeds), Γ ∈ {12, 16} for ν ≥ 0.05, and
ν ∈ {0.3, 0.4} × Γ ∈ {1, 2, 4, 8, 12, 16} (beyond the paper's ν < 0.2, Γ < 8); plus checks:
finite size (N = 2000 against N = 500 at (0.05, 4) and (0.2, 8), tag ``finite_size``) and
time step (half the automatic step at (0.05, 8) and (0.2, 8), tag ``time_step``).
Only ``tag == "grid"`` points enter the fits.

Why three replicas of the paper's range: one replica at ±1 % per point gives a statistical
error of c1 of 0.057 (c0 and c1 are 98.5 % correlated and the f(ν) fit has χ²/dof ≈ 1.3);
the issue asks ≤ 0.05 and aims at 0.03, i.e. about three times the statistics.  Extra
replicas cost 2 × 24 CPU-minutes; halving the per-point error instead would cost 4×.
"""

from __future__ import annotations

from chargedgas.study.sweep import PointSpec, grid_points

__all__ = ["PRESETS", "preset_points", "quick", "full"]

QUICK_NU = (0.02, 0.05, 0.1, 0.2)
QUICK_GAMMA = (2.0, 4.0, 8.0)
FULL_NU = (0.01, 0.02, 0.03, 0.05, 0.075, 0.1, 0.15, 0.2)
FULL_GAMMA = (0.5, 1.0, 2.0, 3.0, 4.0, 6.0, 8.0)
BEYOND_NU = (0.3, 0.4)
BEYOND_GAMMA = (1.0, 2.0, 4.0, 8.0, 12.0, 16.0)
STRONG_GAMMA = (12.0, 16.0)
CHECK_POINTS = ((0.05, 4.0), (0.2, 8.0))
TIME_STEP_POINTS = ((0.05, 8.0), (0.2, 8.0))
#: independent repeats of the paper's-range grid (ν ≤ 0.2, Γ ≤ 8) in the full preset
FULL_REPLICAS = 3


def quick(n_particles: int = 500, target_error: float = 0.03,
          max_wall_seconds: float = 120.0) -> list[PointSpec]:
    """The quick preset (12 points)."""
    return grid_points(QUICK_NU, QUICK_GAMMA, n_particles=n_particles, target_error=target_error,
                       max_wall_seconds=max_wall_seconds)


def full(n_particles: int = 500, target_error: float = 0.01, max_wall_seconds: float = 3600.0,
         auto_time_step=None, replicas: int = FULL_REPLICAS) -> list[PointSpec]:
    """The full preset.  ``auto_time_step(ν, Γ, N) -> float`` gives the dynamics' automatic
    step, halved for the time-step check; without it the check points are left out.
    ``replicas``: independent repeats of the paper's-range grid (≥ 1)."""
    if isinstance(replicas, bool) or not isinstance(replicas, int) or replicas < 1:
        raise ValueError(f"replicas must be an integer >= 1, got {replicas!r}")
    common = dict(n_particles=n_particles, max_wall_seconds=max_wall_seconds)
    pts = []
    for nu in FULL_NU:
        for rep in range(replicas):
            for g in FULL_GAMMA:
                err = 2 * target_error if (nu, g) == (0.01, 8.0) else target_error
                pts.append(PointSpec(nu, g, target_error=err, replica=rep, **common))
        if nu >= 0.05:
            pts += grid_points([nu], STRONG_GAMMA, target_error=target_error, **common)
    pts += grid_points(BEYOND_NU, BEYOND_GAMMA, target_error=target_error, **common)
    for nu, g in CHECK_POINTS:
        pts.append(PointSpec(nu, g, n_particles=4 * n_particles, target_error=target_error,
                             max_wall_seconds=max_wall_seconds, tag="finite_size"))
    if auto_time_step is not None:
        for nu, g in TIME_STEP_POINTS:
            dt = 0.5 * float(auto_time_step(nu, g, n_particles))
            pts.append(PointSpec(nu, g, time_step=dt, tag="time_step", target_error=target_error,
                                 **common))
    return pts


PRESETS = {"quick": quick, "full": full}


def preset_points(name: str, **kwargs) -> list[PointSpec]:
    """Points of a named preset (``quick`` or ``full``)."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; presets: {sorted(PRESETS)} (or a TOML "
                         "grid file)")
    return PRESETS[name](**kwargs)


def statepoint_time_step(packing_fraction: float, coupling: float, n_particles: int) -> float:
    """The automatic time step of the dynamics at (ν, Γ) in the state-point convention
    T = 1, q = √Γ (``chargedgas.dynamics.timestep.default_time_step``)."""
    import math

    from chargedgas.dynamics.timestep import default_time_step
    from chargedgas.theory import number_density

    return float(default_time_step(float(number_density(packing_fraction)), math.sqrt(coupling),
                                   1.0))
