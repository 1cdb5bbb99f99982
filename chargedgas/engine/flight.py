"""Free flight between events: straight lines, and the pair-contact time they imply.

This is the replaceable piece of the engine: the event loop (``loop.py``) only asks
"where is particle i at time t" (:func:`drift`) and "when do i and j touch" (:func:`pair_time`).
Particle data live in one record per particle, ``p[i] = (x, y, z, t_i, vx, vy, vz, radius)``.
A parabolic or quartic law (frozen accelerations, gravity) replaces these two functions.

Straight lines: r_i(t) = r_i + v_i (t − t_i), with (r_i, t_i) the position at the particle's
local time (lazy update: a particle is only moved when it takes part in an event).

Contact time of a pair with relative position r = r_i − r_j and velocity v = v_i − v_j at a
common time, contact distance σ = (σ_i + σ_j)/2:

    |r + v Δt|² = σ²  ⇔  v² Δt² + 2 b Δt + c = 0,   b = r·v,  c = r² − σ².

An approaching pair (b < 0) with real roots (b² − v² c ≥ 0) touches first at the smaller root,
written in the cancellation-free form Δt = c / (−b + √(b² − v² c)) (no subtraction of nearly
equal numbers for grazing or distant pairs).  Robustness: an approaching pair already at
c ≤ 0 (overlapping by round-off) collides at once, Δt = 0, so no pair ever goes deeper into
overlap — unless its approach is itself round-off, |b| ≤ 10⁻¹⁰ σ |v| (the pair just collided
with e ≈ 0), which is not a collision.  "No collision" is +inf.
Units: lengths in d, times in d √(m / T_unit).
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: columns of the particle record ``p`` (N, 8): position at the local time, local time,
#: velocity, radius — one 64-byte cache line per particle, read once per neighbour check
X, Y, Z, T_LOCAL, VX, VY, VZ, RADIUS = range(8)
RECORD_WIDTH = 8


@njit(cache=True, inline="always")
def drift(p, i, t):
    """Move particle ``i`` along its straight line to time ``t``: r_i += v_i (t − t_i), t_i = t."""
    dt = t - p[i, 3]
    p[i, 0] += p[i, 4] * dt
    p[i, 1] += p[i, 5] * dt
    p[i, 2] += p[i, 6] * dt
    p[i, 3] = t


@njit(cache=True, inline="always")
def pair_time(rx, ry, rz, vx, vy, vz, sigma):
    """Time Δt ≥ 0 until |r + v Δt| = σ for an approaching pair, else +inf.

    ``(rx, ry, rz)`` = r_i − r_j and ``(vx, vy, vz)`` = v_i − v_j at the same instant.
    Δt = c / (−b + √(b² − v² c)) with b = r·v, c = r² − σ²; Δt = 0 if c ≤ 0 and
    b < −10⁻¹⁰ σ |v|.
    """
    b = rx * vx + ry * vy + rz * vz
    c = rx * rx + ry * ry + rz * rz - sigma * sigma
    v2 = vx * vx + vy * vy + vz * vz
    disc = b * b - v2 * c
    # every quantity is computed before any test and the cases are combined by max/select
    # at the end, so the compiler emits no branch: whether a neighbour approaches (b < 0)
    # or hits (disc ≥ 0) is a coin flip that a branch predictor cannot learn.  (A plain
    # ``root if disc >= 0 else inf`` is turned back into a branch around the sqrt/div.)
    den = np.sqrt(max(disc, 0.0)) - b
    # den > 0 whenever the root is used (b < 0); the guard only keeps the discarded
    # lanes from dividing by zero (numba raises on that)
    root = c / (den if den > 0.0 else 1.0)
    hit = max(root, np.inf if disc < 0.0 else -np.inf)
    # in contact or overlapping by round-off (c ≤ 0): collide at once if really approaching.
    # |b| ≤ 1e-10 σ |v| is round-off of an e ≈ 0 collision that just happened (u' ≈ 0):
    # treating it as approaching would repeat that collision forever at the same time.
    touch = 0.0 if b * b > 1e-20 * v2 * sigma * sigma else np.inf
    dt = touch if c <= 0.0 else hit
    return max(dt, np.inf if b >= 0.0 else -np.inf)
