"""numba kernels of the charged integrator: parabolic flight, the quartic contact time, the
in-step event loop, neighbour lists, the short-range (MTS) pair force and the contact histogram.

Units: d = 1, m = 1 by default (diameters and masses are per-particle arrays); times are
local to the current step (0 ≤ s ≤ h).  Every kernel takes and returns plain float64/int64
arrays.  No fastmath: +inf means "no event".

Flight.  Inside one step every particle i moves on a parabola with its frozen acceleration
a_i = F_i/m_i,

    r_i(t) = r_i(t_i) + v_i (t − t_i) + ½ a_i (t − t_i)²,   v_i(t) = v_i(t_i) + a_i (t − t_i),

where t_i is the particle's own reference time (particles are updated lazily, only when they
collide or when the step ends).

Contact time.  For a pair with r = r_i − r_j, v = v_i − v_j, a = a_i − a_j (all at the same
time) and contact distance σ = (σ_i + σ_j)/2, contact is a root of the quartic

    f(s) = |r + v s + ½ a s²|² − σ² = c4 s⁴ + c3 s³ + c2 s² + c1 s + c0,
    c0 = r·r − σ²,  c1 = 2 r·v,  c2 = v·v + r·a,  c3 = v·a,  c4 = a·a/4.

The first contact in (0, h] is the first sign change of f from + to − (from apart to
overlapping).  It is found without any closed-form quartic formula: the roots of the
quadratic f'' give the monotone pieces of the cubic f'; bracketed roots of f' on those pieces
give the monotone pieces of f; the first piece on which f goes from > 0 to ≤ 0 holds the
contact, refined by safeguarded Newton–bisection to a bracket of width ~1e-15.  The time
returned is the left end of the bracket, where f > 0, so a contact is never processed with
the spheres overlapping by more than round-off.  A grazing contact (f dipping below zero
between two critical points) is never missed because f is evaluated at every critical point.
A pair found overlapping and approaching (c0 ≤ 0, c1 < 0) collides at once (s = 0).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from chargedgas.engine.calendar import tree_build, tree_min, tree_update
from chargedgas.engine.collide import effective_restitution, resolve_collision

INF = np.inf

#: index of each accumulator in the ``acc_out`` array filled by :func:`stream_step`
ACC_COLLISIONS = 0  # number of collisions (pairs that actually exchanged momentum)
ACC_DISSIPATED = 1  # Σ (1−e²) μ u²/2
ACC_VIRIAL = 2  # Σ r_ij·Δp_i  (hard-core virial, > 0)
ACC_IMPACT = 3  # Σ μ u²/2  (normal kinetic energy of approach at contact)
ACC_REBUILDS = 4  # neighbour-list rebuilds forced inside a step
ACC_TC_ELASTIC = 5  # collisions made elastic by the TC model
# per pair type t (0: ++, 1: −−, 2: +−; a zero charge counts as +), slots
# ACC_TYPED + 4 t + (0: collisions, 1: Σ r_ij·Δp_i, 2: Σ (1−e²) μu²/2, 3: Σ μu²/2)
ACC_TYPED = 6
N_PAIR_TYPES = 3
ACC_TYPE_FIELDS = 4
ACC_QQ = ACC_TYPED + N_PAIR_TYPES * ACC_TYPE_FIELDS  # Σ q_i q_j over collisions
ACC_QQ_VIRIAL = ACC_QQ + 1  # Σ q_i q_j r_ij·Δp_i over collisions
N_ACC = ACC_QQ_VIRIAL + 1


# ---------------------------------------------------------------------------------------
# polynomials and roots
# ---------------------------------------------------------------------------------------
@njit(cache=True)
def _poly(p0, p1, p2, p3, p4, s):
    """Value and derivative of p0 + p1 s + p2 s² + p3 s³ + p4 s⁴ (Horner)."""
    f = (((p4 * s + p3) * s + p2) * s + p1) * s + p0
    df = ((4.0 * p4 * s + 3.0 * p3) * s + 2.0 * p2) * s + p1
    return f, df


@njit(cache=True)
def quadratic_roots(a, b, c):
    """Real roots of a x² + b x + c = 0, sorted: (count, x1, x2).  Stable (no cancellation);
    a = 0 falls back to the linear equation; a degenerate 0 = 0 has no isolated root."""
    if a == 0.0:
        if b == 0.0:
            return 0, 0.0, 0.0
        return 1, -c / b, 0.0
    disc = b * b - 4.0 * a * c
    if disc < 0.0:
        return 0, 0.0, 0.0
    sq = math.sqrt(disc)
    q = -0.5 * (b + sq) if b >= 0.0 else -0.5 * (b - sq)
    if q == 0.0:
        return 1, 0.0, 0.0
    x1 = q / a
    x2 = c / q
    if x1 > x2:
        x1, x2 = x2, x1
    return 2, x1, x2


@njit(cache=True)
def _bracketed_root(p0, p1, p2, p3, p4, lo, hi, sign_lo):
    """Shrink [lo, hi] around the root of the polynomial p, where sign(p(lo)) = sign_lo and
    p(hi) has the other sign or is 0, by safeguarded Newton–bisection.  Returns (lo, hi)
    with the same sign property and hi − lo ≤ ~1e-15·max(1, |hi|)."""
    tol = 1e-15 * max(1.0, abs(hi))
    x = 0.5 * (lo + hi)
    for _ in range(200):
        f, df = _poly(p0, p1, p2, p3, p4, x)
        if f * sign_lo > 0.0:
            lo = x
        else:
            hi = x
        if hi - lo <= tol:
            break
        xn = 0.5 * (lo + hi)
        if df != 0.0:
            xt = x - f / df
            step = xt - x
            if abs(step) < tol:
                # Newton has converged: step a little past the root so the bracket closes
                xt = xt + tol if step >= 0.0 else xt - tol
            if lo < xt < hi:
                xn = xt
        x = xn
    return lo, hi


@njit(cache=True)
def first_contact_time(c0, c1, c2, c3, c4, horizon):
    """First s in [0, horizon] at which f(s) = c0 + c1 s + … + c4 s⁴ crosses from > 0 to ≤ 0,
    or +inf.  s = 0 if the pair already overlaps (c0 ≤ 0) and approaches (c1 < 0)."""
    if c0 <= 0.0 and c1 < 0.0:
        return 0.0
    if horizon <= 0.0:
        return INF
    if c3 == 0.0 and c4 == 0.0:
        # straight lines (no force): the classic EDMD root, written without cancellation
        if c1 >= 0.0 or c0 <= 0.0:
            return INF
        disc = c1 * c1 - 4.0 * c2 * c0
        if disc < 0.0:
            return INF
        s = 2.0 * c0 / (-c1 + math.sqrt(disc))
        return s if s <= horizon else INF
    # critical points of f' (roots of f'' = 12 c4 s² + 6 c3 s + 2 c2) split f' into monotone
    # pieces; at most 2 inside (0, horizon)
    knots = np.empty(6)
    nk = 0
    knots[nk] = 0.0
    nk += 1
    m, x1, x2 = quadratic_roots(12.0 * c4, 6.0 * c3, 2.0 * c2)
    if m >= 1 and 0.0 < x1 < horizon:
        knots[nk] = x1
        nk += 1
    if m == 2 and 0.0 < x2 < horizon and x2 > x1:
        knots[nk] = x2
        nk += 1
    knots[nk] = horizon
    nk += 1
    # roots of f' = c1 + 2 c2 s + 3 c3 s² + 4 c4 s³ in (0, horizon): the critical points of f
    crit = np.empty(6)
    nc = 0
    crit[nc] = 0.0
    nc += 1
    b0, b1, b2, b3 = c1, 2.0 * c2, 3.0 * c3, 4.0 * c4
    for k in range(nk - 1):
        a = knots[k]
        b = knots[k + 1]
        ga, _ = _poly(b0, b1, b2, b3, 0.0, a)
        gb, _ = _poly(b0, b1, b2, b3, 0.0, b)
        if ga == 0.0:
            if a > 0.0:
                crit[nc] = a
                nc += 1
            continue
        if gb == 0.0 or (ga > 0.0) != (gb > 0.0):
            lo, hi = _bracketed_root(b0, b1, b2, b3, 0.0, a, b, 1.0 if ga > 0.0 else -1.0)
            r = 0.5 * (lo + hi)
            if 0.0 < r < horizon:
                crit[nc] = r
                nc += 1
    crit[nc] = horizon
    nc += 1
    # f is monotone between consecutive critical points: the first piece going from > 0 to ≤ 0
    # holds the contact
    fa = c0
    for k in range(nc - 1):
        b = crit[k + 1]
        fb, _ = _poly(c0, c1, c2, c3, c4, b)
        if fa > 0.0 and fb <= 0.0:
            lo, _hi = _bracketed_root(c0, c1, c2, c3, c4, crit[k], b, 1.0)
            return lo
        fa = fb
    return INF


# ---------------------------------------------------------------------------------------
# lazy parabolic flight
# ---------------------------------------------------------------------------------------
@njit(cache=True)
def _min_image(x, box):
    # one conditional shift covers |x| < 1.5 box (positions are wrapped at every step end and
    # move less than a step's flight inside it); a division only as a fallback
    half = 0.5 * box
    if x > half:
        x -= box
    elif x < -half:
        x += box
    if x > half or x < -half:
        x -= box * math.floor(x / box + 0.5)
    return x


@njit(cache=True)
def _advance(i, t, pos, vel, acc, tref):
    """Move particle i along its parabola to local time t (in place)."""
    dt = t - tref[i]
    if dt != 0.0:
        for k in range(3):
            pos[i, k] += vel[i, k] * dt + 0.5 * acc[i, k] * dt * dt
            vel[i, k] += acc[i, k] * dt
        tref[i] = t


@njit(cache=True)
def synchronize(t, pos, vel, acc, tref):
    """Bring every particle to local time t."""
    for i in range(pos.shape[0]):
        _advance(i, t, pos, vel, acc, tref)


@njit(cache=True)
def _predict(i, t_now, h, pos, vel, acc, tref, diam, box, nbr_start, nbr_idx):
    """Earliest contact of particle i with any listed neighbour in [t_now, h]: (time, j)."""
    best = INF
    bj = -1
    dti = t_now - tref[i]
    ri0 = pos[i, 0] + vel[i, 0] * dti + 0.5 * acc[i, 0] * dti * dti
    ri1 = pos[i, 1] + vel[i, 1] * dti + 0.5 * acc[i, 1] * dti * dti
    ri2 = pos[i, 2] + vel[i, 2] * dti + 0.5 * acc[i, 2] * dti * dti
    vi0 = vel[i, 0] + acc[i, 0] * dti
    vi1 = vel[i, 1] + acc[i, 1] * dti
    vi2 = vel[i, 2] + acc[i, 2] * dti
    for k in range(nbr_start[i], nbr_start[i + 1]):
        j = nbr_idx[k]
        horizon = min(h, best) - t_now
        dtj = t_now - tref[j]
        x = _min_image(ri0 - (pos[j, 0] + vel[j, 0] * dtj + 0.5 * acc[j, 0] * dtj * dtj), box)
        y = _min_image(ri1 - (pos[j, 1] + vel[j, 1] * dtj + 0.5 * acc[j, 1] * dtj * dtj), box)
        z = _min_image(ri2 - (pos[j, 2] + vel[j, 2] * dtj + 0.5 * acc[j, 2] * dtj * dtj), box)
        u0 = vi0 - (vel[j, 0] + acc[j, 0] * dtj)
        u1 = vi1 - (vel[j, 1] + acc[j, 1] * dtj)
        u2 = vi2 - (vel[j, 2] + acc[j, 2] * dtj)
        a0 = acc[i, 0] - acc[j, 0]
        a1 = acc[i, 1] - acc[j, 1]
        a2 = acc[i, 2] - acc[j, 2]
        sig = 0.5 * (diam[i] + diam[j])
        r2 = x * x + y * y + z * z
        v2 = u0 * u0 + u1 * u1 + u2 * u2
        aa = a0 * a0 + a1 * a1 + a2 * a2
        c1 = 2.0 * (x * u0 + y * u1 + z * u2)
        c0 = r2 - sig * sig
        # cheap exclusion: the gap cannot close by more than |v| s + |a| s²/2
        if c0 > 0.0 or c1 >= 0.0:
            reach = math.sqrt(v2) * horizon + 0.5 * math.sqrt(aa) * horizon * horizon
            if math.sqrt(r2) - sig > reach:
                continue
        c2 = v2 + x * a0 + y * a1 + z * a2
        c3 = u0 * a0 + u1 * a1 + u2 * a2
        c4 = 0.25 * aa
        s = first_contact_time(c0, c1, c2, c3, c4, horizon)
        if t_now + s < best:
            best = t_now + s
            bj = j
    return best, bj


@njit(cache=True)
def _predict_all(h, pos, vel, acc, diam, box, nbr_start, nbr_idx, ev_t, ev_j):
    """Earliest contact of every particle in [0, h] from synchronized positions, each listed
    pair evaluated once (j > i) and offered to both partners."""
    n = pos.shape[0]
    ev_t[:] = INF
    ev_j[:] = -1
    for i in range(n):
        for k in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr_idx[k]
            if j <= i:
                continue
            x = _min_image(pos[i, 0] - pos[j, 0], box)
            y = _min_image(pos[i, 1] - pos[j, 1], box)
            z = _min_image(pos[i, 2] - pos[j, 2], box)
            u0 = vel[i, 0] - vel[j, 0]
            u1 = vel[i, 1] - vel[j, 1]
            u2 = vel[i, 2] - vel[j, 2]
            a0 = acc[i, 0] - acc[j, 0]
            a1 = acc[i, 1] - acc[j, 1]
            a2 = acc[i, 2] - acc[j, 2]
            sig = 0.5 * (diam[i] + diam[j])
            r2 = x * x + y * y + z * z
            v2 = u0 * u0 + u1 * u1 + u2 * u2
            aa = a0 * a0 + a1 * a1 + a2 * a2
            c1 = 2.0 * (x * u0 + y * u1 + z * u2)
            c0 = r2 - sig * sig
            horizon = min(h, max(ev_t[i], ev_t[j]))
            if c0 > 0.0 or c1 >= 0.0:
                reach = math.sqrt(v2) * horizon + 0.5 * math.sqrt(aa) * horizon * horizon
                if math.sqrt(r2) - sig > reach:
                    continue
            c2 = v2 + x * a0 + y * a1 + z * a2
            c3 = u0 * a0 + u1 * a1 + u2 * a2
            c4 = 0.25 * aa
            s = first_contact_time(c0, c1, c2, c3, c4, horizon)
            if s < ev_t[i]:
                ev_t[i] = s
                ev_j[i] = j
            if s < ev_t[j]:
                ev_t[j] = s
                ev_j[j] = i


@njit(cache=True, inline="always")
def _distance2(pos, a, b, box):
    """Squared minimum-image distance of particles a and b."""
    d2 = 0.0
    for k in range(3):
        x = _min_image(pos[a, k] - pos[b, k], box)
        d2 += x * x
    return d2


@njit(cache=True)
def filter_neighbor_list(pos, box, nbr_start, nbr_idx, rlist):
    """The sub-list of pairs closer than ``rlist`` (CSR, same layout)."""
    n = pos.shape[0]
    r2max = rlist * rlist
    keep = np.zeros(nbr_idx.shape[0], dtype=np.bool_)
    start = np.zeros(n + 1, dtype=np.int64)
    for i in range(n):
        c = 0
        for k in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr_idx[k]
            if _distance2(pos, i, j, box) < r2max:
                keep[k] = True
                c += 1
        start[i + 1] = start[i] + c
    return start, nbr_idx[keep].copy()


@njit(cache=True)
def _bound(i, t, h, pos, vel, acc, tref, build_pos, box):
    """Upper bound on |r_i(s) − r_i(build)| for s in [t, h] if i flies freely from t on."""
    dt = t - tref[i]
    d2 = 0.0
    v2 = 0.0
    a2 = 0.0
    for k in range(3):
        x = pos[i, k] + vel[i, k] * dt + 0.5 * acc[i, k] * dt * dt
        dx = _min_image(x - build_pos[i, k], box)
        vk = vel[i, k] + acc[i, k] * dt
        d2 += dx * dx
        v2 += vk * vk
        a2 += acc[i, k] * acc[i, k]
    rest = h - t
    return math.sqrt(d2) + math.sqrt(v2) * rest + 0.5 * math.sqrt(a2) * rest * rest


@njit(cache=True)
def max_flight_bound(h, pos, vel, acc, build_pos, box):
    """max over particles of the displacement bound for a whole step of length h from
    synchronized positions: (largest bound, largest |v| h + |a| h²/2)."""
    worst = 0.0
    worst_flight = 0.0
    for i in range(pos.shape[0]):
        d2 = 0.0
        v2 = 0.0
        a2 = 0.0
        for k in range(3):
            dx = _min_image(pos[i, k] - build_pos[i, k], box)
            d2 += dx * dx
            v2 += vel[i, k] * vel[i, k]
            a2 += acc[i, k] * acc[i, k]
        fl = math.sqrt(v2) * h + 0.5 * math.sqrt(a2) * h * h
        b = math.sqrt(d2) + fl
        if b > worst:
            worst = b
        if fl > worst_flight:
            worst_flight = fl
    return worst, worst_flight


@njit(cache=True)
def pair_force(x, y, z, qq, r_on, r_off):
    """Force on i from j of the pair part whose kink at a contact is corrected:
    qq (S/r² − S'/r) r̂ with r = (x, y, z) = r_i − r_j; S ≡ 1 for r_on = r_off = +inf (bare
    Coulomb, single time stepping), the MTS switch otherwise."""
    r = math.sqrt(x * x + y * y + z * z)
    s, ds = switch(r, r_on, r_off)
    fr = qq * (s / (r * r) - ds / r) / r
    return fr * x, fr * y, fr * z


# ---------------------------------------------------------------------------------------
# the in-step event loop (stream_step) and the corrections it applies at a contact
# ---------------------------------------------------------------------------------------
#: columns of the float64 parameter record ``par`` of :func:`stream_step` (times local to the
#: inner step unless said otherwise; lengths in d)
P_BOX = 0  # box length L
P_H = 1  # length of flight asked for (the rest of the inner step)
P_HALF_SKIN = 2  # half the neighbour-list skin
P_RESTITUTION = 3  # normal restitution e
P_CONTACT_DURATION = 4  # TC model's contact duration (0 = off)
P_T_GLOBAL = 5  # absolute time of local time 0 (for ``last_coll``)
P_T_OFFSET = 6  # inner-step time already flown by earlier calls (t_c = t_offset + t)
P_R_ON = 7  # MTS switch start (+inf: single stepping, bare Coulomb)
P_R_OFF = 8  # MTS switch end (+inf: single stepping)
P_H_PREV = 9  # previous inner step (0 = no backward differences yet)
P_TAU_OFFSET = 10  # MTS: inner-step start from the outer step start
P_BIG_H = 11  # MTS: outer step H (0: single stepping)
N_PAR = 12
#: columns of the int64 switch record ``ipar`` of :func:`stream_step` (1 = on, 0 = off)
I_THIRD_BODY = 0  # third-body kinks on the inner trapezoid
I_CURVATURE = 1  # curvature of the smooth rest at contact
I_LONG_KINKS = 2  # MTS: third-body kinks of the long part on the outer trapezoid
N_IPAR = 3


@njit(cache=True, inline="always")
def _pair_force_between(a, b, x, box, qq, r_on, r_off):
    """P_ab of :func:`pair_force` at the minimum-image separation x_a − x_b of the positions
    ``x`` (the step start ``pos0``, the previous step start ``pos_prev``, or now)."""
    return pair_force(_min_image(x[a, 0] - x[b, 0], box),
                      _min_image(x[a, 1] - x[b, 1], box),
                      _min_image(x[a, 2] - x[b, 2], box), qq, r_on, r_off)


@njit(cache=True, inline="always")
def _pair_rate(a, b, p0x, p0y, p0z, pos_prev, box, qq, r_on, r_off, h_prev):
    """Backward-difference rate of the pair force, Ṗ_ab ≈ [P_ab(0) − P_ab(−h_prev)]/h_prev
    (force per time), P_ab(0) = (p0x, p0y, p0z)."""
    qx, qy, qz = _pair_force_between(a, b, pos_prev, box, qq, r_on, r_off)
    return (p0x - qx) / h_prev, (p0y - qy) / h_prev, (p0z - qz) / h_prev


@njit(cache=True, inline="always")
def _add_signed(sd, a, b, p, e0, e1, e2):
    """sd += e if p is a of the pair (a, b), sd −= e if p is b (the rate on p of a pair force
    that acts on a as +P, on b as −P)."""
    if a == p:
        sd[0] += e0
        sd[1] += e1
        sd[2] += e2
    elif b == p:
        sd[0] -= e0
        sd[1] -= e1
        sd[2] -= e2


@njit(cache=True, inline="always")
def _pair_kink_open(m, i, j, tc, p0x, p0y, p0z, pcx, pcy, pcz, dp, vel, acc, masses, log):
    """Pair-force kink, a new pair.  At a contact of i and j at step time t_c the pair force
    P (:func:`pair_force`) has a kink in time; the trapezoidal impulse of velocity Verlet would
    miss (|Ṗ⁻| + |Ṗ⁺|) t_c (h − t_c)/2, an O(h²) energy error of one sign per collision.  So the
    pair force is treated as piecewise linear with a node at t_c: before the collision

        v_i += ΔP t_c/(2 m_i),   a_i += ΔP/m_i for the rest of the step,   ΔP = P(t_c) − P(0)

    (opposite for j), and the collision is logged as entry m, (i, j, t_c, P(0), P(t_c)), so
    that the end kick can add [P(0) h − P(h) t_c − P(t_c)(h − t_c)]/(2 m_i)
    (:func:`kink_end_correction`).  P(0) is taken at the step start ``pos0``."""
    log_ij, log_t, log_p0, log_pc, _, log_n = log
    for k in range(3):
        vel[i, k] += 0.5 * tc * dp[k] / masses[i]
        vel[j, k] += -0.5 * tc * dp[k] / masses[j]
        acc[i, k] += dp[k] / masses[i]
        acc[j, k] -= dp[k] / masses[j]
    log_ij[m, 0] = i
    log_ij[m, 1] = j
    log_t[m] = tc
    log_p0[m, 0] = p0x
    log_p0[m, 1] = p0y
    log_p0[m, 2] = p0z
    log_pc[m, 0] = pcx
    log_pc[m, 1] = pcy
    log_pc[m, 2] = pcz
    log_n[0] = m + 1


@njit(cache=True, inline="always")
def _pair_kink_node(m, a, b, tc, px, py, pz, vel, acc, masses, log_t, log_pc):
    """Pair-force kink, a pair (a, b) logged earlier in this step whose particle a or b takes
    part in an event at t_c (a collision of its own or of its partner): its force, linear
    from P(t_m) (t_m the pair's last node, ``log_t``; P(t_m) in ``log_pc``) on, gets a node
    at t_c, so it stays piecewise linear when a particle collides twice in one step:

        v_a += (t_c − t_m) ΔP/(2 m_a),   a_a += ΔP/m_a,   ΔP = P_ab(t_c) − P(t_m)

    (opposite for b), and the log's node moves to (t_c, P_ab(t_c) = (px, py, pz))."""
    dtn = tc - log_t[m]
    d0 = px - log_pc[m, 0]
    d1 = py - log_pc[m, 1]
    d2 = pz - log_pc[m, 2]
    vel[a, 0] += 0.5 * dtn * d0 / masses[a]
    vel[a, 1] += 0.5 * dtn * d1 / masses[a]
    vel[a, 2] += 0.5 * dtn * d2 / masses[a]
    vel[b, 0] -= 0.5 * dtn * d0 / masses[b]
    vel[b, 1] -= 0.5 * dtn * d1 / masses[b]
    vel[b, 2] -= 0.5 * dtn * d2 / masses[b]
    acc[a, 0] += d0 / masses[a]
    acc[a, 1] += d1 / masses[a]
    acc[a, 2] += d2 / masses[a]
    acc[b, 0] -= d0 / masses[b]
    acc[b, 1] -= d1 / masses[b]
    acc[b, 2] -= d2 / masses[b]
    log_t[m] = tc
    log_pc[m, 0] = px
    log_pc[m, 1] = py
    log_pc[m, 2] = pz


@njit(cache=True, inline="always")
def _curvature_shifts(i, j, t, tc, h_prev, dp, fly, part, lists, tshift, r_on, r_off, box,
                      mark, markj, stamp, cvi, cvj):
    """Curvature of the smooth rest.  The backward-difference Ṡ (:func:`_smooth_rest_shift`) is
    Ṡ at −h_prev/2, and S also bends within the step: S̈_i = −Σ_k Φ_ik·(a_i − a_k) + (terms in
    ∇Φ:vv, of no definite sign), and near a contact a_i holds the pair force P_ij/m_i along
    n̂, so n̂·Φ_i·a_i has the sign of tr Φ_i (> 0 with Ewald's background).  The parabola's
    velocity at contact then lacks

        M_i = S̈_i (t_c³/6 + h_prev t_c²/4)/m_i      (both brought up from tshift_i, the
                                                      particle's last event in this step);

    the collision reverses that normal-velocity error and the step ends with 2M along n̂: an
    energy loss of one sign, O(h³) per collision (in a harmonic trap, tr Φ = 3κ:
    ⟨ΔE⟩ ≈ −2μ u_n κ a_n h³/8 per collision, a_n the pair force's relative acceleration).
    M_i → ``cvi``, M_j → ``cvj``, added before the collision with the Ṡ shift and, like it,
    taken off at the step end (:func:`_curvature_shift`)."""
    pos, vel, acc, tref = fly
    _, masses, charges, hess_iso, _ = part
    _, _, f_start, f_idx, _ = lists
    w3c = (tc * tc * tc - tshift[i] ** 3) / 6.0
    w3p = 0.25 * h_prev * (tc * tc - tshift[i] * tshift[i])
    _curvature_shift(i, t, w3c, w3p, 0.25 / masses[i], dp, pos, vel, acc, tref,
                     masses, charges, box, f_start, f_idx, r_on, r_off,
                     hess_iso, mark, stamp, cvi)
    w3c = (tc * tc * tc - tshift[j] ** 3) / 6.0
    w3p = 0.25 * h_prev * (tc * tc - tshift[j] * tshift[j])
    _curvature_shift(j, t, w3c, w3p, -0.25 / masses[j], dp, pos, vel, acc, tref,
                     masses, charges, box, f_start, f_idx, r_on, r_off,
                     hess_iso, markj, stamp, cvj)


@njit(cache=True, inline="always")
def _smooth_rest_shift(m, i, j, tc, pdot, sdi, sdj, cvi, cvj, vel, masses, fdot, tshift,
                       log_dv):
    """Smooth remainder at contact.  The parabola's velocity at t_c lacks Ṡ t_c²/2 of the rest
    of the force S_i = F_i − P_ij (velocity Verlet's mid-step velocity error, O(h²), which the
    collision would turn into a lasting error).  Ṡ_i is estimated by the backward difference

        Ṡ_i ≈ fdot_i − Ṗ_ij − Σ_(logged pairs (i, k), k ≠ j) ±Ṗ_ik  (= ``sdi``),

    ``fdot`` = (F(0) − F(−h_prev))/h_prev, Ṗ = ``pdot`` of :func:`_pair_rate` (the logged pairs'
    forces are integrated piecewise linearly, not part of the smooth rest), and the shift

        Δv_i = (t_c² − tshift_i²)/2 · Ṡ_i/m_i + M_i    (M_i = ``cvi``: :func:`_curvature_shifts`)

    (tshift_i: i's last event in this step, where it was brought up to date) is added to v_i
    before the collision and logged in ``log_dv[m]`` to be taken off again at the step end, so
    that the step's total impulse is unchanged.  The same for j with −Ṗ_ij."""
    # the smooth rest's Ṡ t²/2 is brought up to date from the particle's last event
    wi = 0.5 * (tc * tc - tshift[i] * tshift[i])
    wj = 0.5 * (tc * tc - tshift[j] * tshift[j])
    for k in range(3):
        xi = wi * (fdot[i, k] - pdot[k] - sdi[k]) / masses[i] + cvi[k]
        xj = wj * (fdot[j, k] + pdot[k] - sdj[k]) / masses[j] + cvj[k]
        log_dv[m, k] += xi
        log_dv[m, 3 + k] += xj
        vel[i, k] += xi
        vel[j, k] += xj


@njit(cache=True, inline="always")
def _contact_phase_shift(i, j, tau, big_h, vel, rij, acc_long, rate_long, shi, shj):
    """MTS contact phase.  The outer half-kick at the outer step start gave every velocity
    F_l H/2 (F_l = ``acc_long``·m), of which only ∫F_l ≈ F_l τ + Ḟ_l τ²/2 is due at a contact
    at τ = tau_offset + t_c from the outer step start (Ḟ_l/m = ``rate_long``, a backward
    difference).  So the collision acts on

        v_i + shi,   shi = (τ − H/2) a_l,i + (τ²/2) ȧ_l,i      (H = ``big_h``; the same for j)

    and the shift is taken off right after it, so the outer impulse is unchanged and a contact
    sees the velocity of the continuous force to O(H²) (without it, an O(H) error in the
    velocity at contact, reflected by the collision, gave an energy *gain*
    ⟨μ f² (2τ − H)²/2⟩ = μ f² H²/6 per collision, f the normal relative long-range
    acceleration).  Not applied (shi = shj = 0) when the shifted pair would look separating:
    it must collide.  ``acc_long`` = 0 for single stepping.  Adds the shift to ``vel``."""
    wl = tau - 0.5 * big_h
    wq = 0.5 * tau * tau
    ul = 0.0
    for k in range(3):
        shi[k] = wl * acc_long[i, k] + wq * rate_long[i, k]
        shj[k] = wl * acc_long[j, k] + wq * rate_long[j, k]
        ul += (vel[i, k] - vel[j, k] + shi[k] - shj[k]) * rij[k]
    if ul >= 0.0:
        for k in range(3):
            shi[k] = 0.0
            shj[k] = 0.0
    for k in range(3):
        vel[i, k] += shi[k]
        vel[j, k] += shj[k]


@njit(cache=True, inline="always")
def _third_body(i, j, t, w, dvi, dvj, fly, part, lists, kink, hess, r_on, r_off, box,
                mark, markj, stamp, long_part):
    """Third-body kinks.  The velocity jump Δv_i of a collision also kinks in time every other
    force on i: dS_i/dt jumps by −Φ_i·Δv_i, Φ_i = ∂²V/∂r_i² of all pair terms except (i, j),
    and the trapezoid then misses the impulse

        w Φ_i·Δv_i,   w = t_c (h − t_c)/2   (h: the whole inner step)

    — an O(h²) energy error of *one sign* (its isotropic part alone gives
    −tr Φ_i/3 · Σ v'·Δv < 0 per collision).  It is added to ``kink`` (applied by the caller at
    the step end): exactly for every pair (i, k) in the list ``f_start``/``f_idx`` (recoil
    −Φ_ik·Δv_i on k, so momentum is conserved), and for the rest of the Coulomb force through
    its isotropic mean, ``hess``_i = (tr Φ_i^rest)/(3 m_i).  With Ewald tr Φ_i = 4π q_i Q/V
    exactly (periodic Poisson equation with the neutralising background; a bare 1/r pair is
    traceless), so for single stepping hess_iso = 4π q_i Q/(3 V m_i); with MTS the list holds
    the whole short-range force and hess_iso = 0.  MTS (``long_part``): the same for the long
    part F_l = F − F_s on the outer trapezoid, w = τ(H − τ)/2, into ``kink_long`` with
    ``hess_iso_long`` (:func:`_third_body_kinks`).  The same for j with Δv_j."""
    pos, vel, acc, tref = fly
    masses = part[1]
    charges = part[2]
    f_start = lists[2]
    f_idx = lists[3]
    _third_body_kinks(i, t, w, pos, vel, acc, tref, masses, charges, box, f_start,
                      f_idx, r_on, r_off, dvi, kink, hess, mark, stamp, long_part)
    _third_body_kinks(j, t, w, pos, vel, acc, tref, masses, charges, box, f_start,
                      f_idx, r_on, r_off, dvj, kink, hess, markj, stamp, long_part)


@njit(cache=True, inline="always")
def pair_type(qi, qj):
    """Pair type of charges (qi, qj): 0 = ++, 1 = −−, 2 = +− (q = 0 counts as +)."""
    si = qi < 0.0
    sj = qj < 0.0
    if si != sj:
        return 2
    return 1 if si else 0


@njit(cache=True, inline="always")
def _tally(acc_out, dissipated, virial, un, r2, mu, e, restitution, qi, qj):
    """Add one collision to the accumulators (ACC_*): count, Σ (1−e²) μ u²/2, Σ r_ij·Δp_i,
    Σ μ u²/2 with u = v_ij·r_ij/|r_ij| before impact (μ u²/2 = μ un²/(2 r²)), and the TC
    model's elastic ones (e = 1 while the restitution is < 1); the same four sums per pair
    type (ACC_TYPED + 4·:func:`pair_type`), Σ q_i q_j and Σ q_i q_j r_ij·Δp_i."""
    impact = 0.5 * mu * un * un / r2
    acc_out[ACC_COLLISIONS] += 1.0
    acc_out[ACC_DISSIPATED] += dissipated
    acc_out[ACC_VIRIAL] += virial
    acc_out[ACC_IMPACT] += impact
    if e == 1.0 and restitution < 1.0:
        acc_out[ACC_TC_ELASTIC] += 1.0
    base = ACC_TYPED + ACC_TYPE_FIELDS * pair_type(qi, qj)
    acc_out[base] += 1.0
    acc_out[base + 1] += virial
    acc_out[base + 2] += dissipated
    acc_out[base + 3] += impact
    acc_out[ACC_QQ] += qi * qj
    acc_out[ACC_QQ_VIRIAL] += qi * qj * virial


@njit(cache=True, inline="always")
def _repredict(p, t, h, fly, diam, box, nbr_start, nbr_idx, ev_t, ev_j, ev_cnt, cnt, tree):
    """Re-predict p's next collision in [t, h] and file it in the tree (partner j's collision
    counter is stored with it: the event is stale once j has changed course)."""
    pos, vel, acc, tref = fly
    t2, j2 = _predict(p, t, h, pos, vel, acc, tref, diam, box, nbr_start, nbr_idx)
    ev_t[p] = t2
    ev_j[p] = j2
    ev_cnt[p] = cnt[j2] if j2 >= 0 else 0
    tree_update(tree, ev_t, p)


@njit(cache=True)
def stream_step(pos, vel, acc, part, lists, past, carry, log, par, ipar, acc_out, status):
    """Fly all particles on their parabolas for local time h = ``par[P_H]``, processing every
    hard-sphere collision in time order with the engine's restitution/TC rule, and apply the
    corrections of the force's time dependence at every contact.

    Records (tuples of arrays, read-only unless said; N particles):

    * ``pos``, ``vel``, ``acc`` (N, 3): the flight r, v, a = F/m (in/out; ``acc`` gains the
      pair-kink slopes);
    * ``part`` = (diam, masses, charges, hess_iso, hess_iso_long), each (N,);
    * ``lists`` = (nbr_start, nbr_idx, f_start, f_idx, build_pos): the collision list, the
      force/kink list (CSR) and the positions at their build;
    * ``past`` = (pos0, pos_prev, fdot, acc_long, rate_long), each (N, 3): positions at this
      and the previous inner step start, the backward-difference rate
      (F(0) − F(−h_prev))/h_prev, and (MTS) the long-range acceleration F_l/m and its rate;
    * ``carry`` = (last_coll, tshift, kink_dv, kink_long), in/out: absolute time of each
      particle's last collision (TC model), local time of its last event in this step, and the
      third-body impulses (per mass) owed at the inner and outer step end;
    * ``log`` = (log_ij, log_t, log_p0, log_pc, log_dv, log_n), in/out: the pairs logged in
      this step — (i, j), last node t_m, P(0), P(t_m), the smooth-rest shifts of i and j —
      and their number (int64[1]);
    * ``par`` (N_PAR,) float64 scalars (P_*), ``ipar`` (N_IPAR,) int64 switches (I_*);
    * ``acc_out`` (N_ACC,) accumulators (ACC_*), added to; ``status`` int64[1], out.

    Input positions/velocities are synchronized at local time 0; on return they are
    synchronized at the returned local time t_stop.  t_stop = h normally (status[0] = 0).
    status[0] = 1: a particle that just collided could leave its neighbour-list skin before h
    (its bound |r − r_build| + |v|(h−t) + |a|(h−t)²/2 exceeds ``half_skin``): the caller
    rebuilds the list and calls again for the remaining h − t_stop.  status[0] = 2: the
    collision log is full; the caller enlarges it and calls again.  Positions are not wrapped.

    One collision of i and j at local time t (step time t_c = t_offset + t), in this order:

    1. pair-force kink (:func:`_pair_kink_node` for the pairs logged earlier in the step that
       hold i or j, :func:`_pair_kink_open` for (i, j)), with the smooth remainder's shift
       (:func:`_smooth_rest_shift`, if h_prev > 0) and its curvature
       (:func:`_curvature_shifts`, ``ipar[I_CURVATURE]``) before the pair's own node;
    2. MTS contact phase (:func:`_contact_phase_shift`) around the collision itself;
    3. third-body kinks of the velocity jump (:func:`_third_body`, ``ipar[I_THIRD_BODY]``;
       MTS ``ipar[I_LONG_KINKS]`` for the long part), only for pairs that exchanged momentum;
    4. tally, skin check, re-prediction of i, j and the partners of their logged pairs.

    Pairs logged earlier that hold i or j are marked (``mark`` for i's partners, ``markj`` for
    j's, by ``stamp``): they are integrated piecewise linearly, so the pair-by-pair Hessian
    sums of the curvature and third-body corrections skip them.
    """
    pos0, pos_prev, fdot, acc_long, rate_long = past
    last_coll, tshift, kink_dv, kink_long = carry
    diam, masses, charges, hess_iso, hess_iso_long = part
    nbr_start, nbr_idx, _, _, build_pos = lists
    log_ij, log_t, log_p0, log_pc, log_dv, log_n = log
    box = par[P_BOX]
    h = par[P_H]
    half_skin = par[P_HALF_SKIN]
    restitution = par[P_RESTITUTION]
    contact_duration = par[P_CONTACT_DURATION]
    t_global = par[P_T_GLOBAL]
    t_offset = par[P_T_OFFSET]
    r_on = par[P_R_ON]
    r_off = par[P_R_OFF]
    h_prev = par[P_H_PREV]
    tau_offset = par[P_TAU_OFFSET]
    big_h = par[P_BIG_H]
    third_body = ipar[I_THIRD_BODY] != 0
    curvature = ipar[I_CURVATURE] != 0
    long_kinks = ipar[I_LONG_KINKS] != 0

    n = pos.shape[0]
    tref = np.zeros(n)
    fly = (pos, vel, acc, tref)
    ev_t = np.empty(n)
    ev_j = np.empty(n, dtype=np.int64)
    ev_cnt = np.empty(n, dtype=np.int64)
    cnt = np.zeros(n, dtype=np.int64)
    rij = np.empty(3)
    dvi = np.empty(3)
    dvj = np.empty(3)
    cvi = np.zeros(3)
    cvj = np.zeros(3)
    shi = np.zeros(3)
    shj = np.zeros(3)
    sdi = np.zeros(3)
    sdj = np.zeros(3)
    # marks of the pairs logged in this step (per event), partners whose course changed
    mark = np.full(n, -1, dtype=np.int64)
    markj = np.full(n, -1, dtype=np.int64)
    stamp = 0
    others = np.empty(log_t.shape[0] + 2, dtype=np.int64)
    cap = log_t.shape[0]
    status[0] = 0
    _predict_all(h, pos, vel, acc, diam, box, nbr_start, nbr_idx, ev_t, ev_j)
    ev_cnt[:] = 0
    tree = tree_build(ev_t)
    t_stop = h
    while True:
        i = tree_min(tree)
        t = ev_t[i]
        if not t <= h:
            break
        j = ev_j[i]
        if cnt[j] != ev_cnt[i]:
            # --- stale candidate: the partner changed course since this was predicted -------
            _repredict(i, t, h, fly, diam, box, nbr_start, nbr_idx, ev_t, ev_j, ev_cnt, cnt,
                       tree)
            continue
        if log_n[0] >= cap:
            status[0] = 2
            t_stop = t
            break
        # --- collision of i and j at local time t -----------------------------------------
        _advance(i, t, pos, vel, acc, tref)
        _advance(j, t, pos, vel, acc, tref)
        for k in range(3):
            rij[k] = _min_image(pos[i, k] - pos[j, k], box)
        qq = charges[i] * charges[j]
        tc = t_offset + t
        n_other = 0
        stamp += 1
        if qq != 0.0:
            # 1. pair-force kink: pairs logged earlier in this step that contain i or j get a
            # node at tc, their partners are brought to t (their course changes)
            same = -1
            for k in range(3):
                sdi[k] = 0.0
                sdj[k] = 0.0
            for m2 in range(log_n[0]):
                a = log_ij[m2, 0]
                b = log_ij[m2, 1]
                if a != i and a != j and b != i and b != j:
                    continue
                if (a == i and b == j) or (a == j and b == i):
                    same = m2
                o = -1
                if a != i and a != j:
                    o = a
                elif b != i and b != j:
                    o = b
                if o >= 0:
                    _advance(o, t, pos, vel, acc, tref)
                    others[n_other] = o
                    n_other += 1
                    cnt[o] += 1
                if a == i or b == i:
                    mark[b if a == i else a] = stamp
                if a == j or b == j:
                    markj[b if a == j else a] = stamp
                qab = charges[a] * charges[b]
                px, py, pz = _pair_force_between(a, b, pos, box, qab, r_on, r_off)
                _pair_kink_node(m2, a, b, tc, px, py, pz, vel, acc, masses, log_t, log_pc)
                if h_prev > 0.0 and m2 != same:
                    # this pair's rate is not part of the smooth rest of i (or j)
                    e0, e1, e2 = _pair_rate(a, b, log_p0[m2, 0], log_p0[m2, 1], log_p0[m2, 2],
                                            pos_prev, box, qab, r_on, r_off, h_prev)
                    _add_signed(sdi, a, b, i, e0, e1, e2)
                    _add_signed(sdj, a, b, j, e0, e1, e2)
            mark[j] = stamp
            markj[i] = stamp
            p0x, p0y, p0z = _pair_force_between(i, j, pos0, box, qq, r_on, r_off)
            pcx, pcy, pcz = pair_force(rij[0], rij[1], rij[2], qq, r_on, r_off)
            dp = (pcx - p0x, pcy - p0y, pcz - p0z)
            m = log_n[0] if same < 0 else same
            if same < 0:
                for k in range(6):
                    log_dv[m, k] = 0.0
            if h_prev > 0.0:
                pdot = _pair_rate(i, j, p0x, p0y, p0z, pos_prev, box, qq, r_on, r_off, h_prev)
                if curvature:
                    _curvature_shifts(i, j, t, tc, h_prev, dp, fly, part, lists, tshift,
                                      r_on, r_off, box, mark, markj, stamp, cvi, cvj)
                _smooth_rest_shift(m, i, j, tc, pdot, sdi, sdj, cvi, cvj, vel, masses, fdot,
                                   tshift, log_dv)
            tshift[i] = tc
            tshift[j] = tc
            if same < 0:
                _pair_kink_open(m, i, j, tc, p0x, p0y, p0z, pcx, pcy, pcz, dp, vel, acc,
                                masses, log)
        # 2. MTS contact phase: the collision sees the velocity with only the due share of the
        # outer half-kick, which is given back right after it
        tau = tau_offset + tc
        _contact_phase_shift(i, j, tau, big_h, vel, rij, acc_long, rate_long, shi, shj)
        e = effective_restitution(t_global + t, last_coll[i], last_coll[j], restitution,
                                  contact_duration)
        # μ u²/2 before the collision, for the per-collision loss statistics
        r2 = 0.0
        un = 0.0
        for k in range(3):
            r2 += rij[k] * rij[k]
            un += (vel[i, k] - vel[j, k]) * rij[k]
            dvi[k] = vel[i, k]
            dvj[k] = vel[j, k]
        dissipated, virial = resolve_collision(vel, masses, i, j, rij, e)
        for k in range(3):
            dvi[k] = vel[i, k] - dvi[k]
            dvj[k] = vel[j, k] - dvj[k]
            vel[i, k] -= shi[k]
            vel[j, k] -= shj[k]
        # 3. third-body kinks of the velocity jumps Δv_i = dvi, Δv_j = dvj
        if third_body and qq != 0.0 and virial > 0.0:
            w = 0.5 * tc * (t_offset + h - tc)
            _third_body(i, j, t, w, dvi, dvj, fly, part, lists, kink_dv, hess_iso, r_on,
                        r_off, box, mark, markj, stamp, False)
        if long_kinks and qq != 0.0 and virial > 0.0 and big_h > 0.0:
            # MTS: the same for the long part F_l = F − F_s on the outer trapezoid
            wl2 = 0.5 * tau * (big_h - tau)
            _third_body(i, j, t, wl2, dvi, dvj, fly, part, lists, kink_long, hess_iso_long,
                        r_on, r_off, box, mark, markj, stamp, True)
        # 4. bookkeeping
        if virial > 0.0:
            mu = masses[i] * masses[j] / (masses[i] + masses[j])
            _tally(acc_out, dissipated, virial, un, r2, mu, e, restitution, charges[i],
                   charges[j])
            last_coll[i] = t_global + t
            last_coll[j] = t_global + t
        cnt[i] += 1
        cnt[j] += 1
        if (_bound(i, t, h, pos, vel, acc, tref, build_pos, box) > half_skin
                or _bound(j, t, h, pos, vel, acc, tref, build_pos, box) > half_skin):
            acc_out[ACC_REBUILDS] += 1.0
            status[0] = 1
            t_stop = t
            break
        _repredict(i, t, h, fly, diam, box, nbr_start, nbr_idx, ev_t, ev_j, ev_cnt, cnt, tree)
        _repredict(j, t, h, fly, diam, box, nbr_start, nbr_idx, ev_t, ev_j, ev_cnt, cnt, tree)
        rebuild = False
        for q in range(n_other):
            p = others[q]
            if _bound(p, t, h, pos, vel, acc, tref, build_pos, box) > half_skin:
                rebuild = True
            _repredict(p, t, h, fly, diam, box, nbr_start, nbr_idx, ev_t, ev_j, ev_cnt, cnt,
                       tree)
        if rebuild:
            acc_out[ACC_REBUILDS] += 1.0
            status[0] = 1
            t_stop = t
            break
    synchronize(t_stop, pos, vel, acc, tref)
    return t_stop


@njit(cache=True)
def pair_hessian_dot(x, y, z, qq, r_on, r_off, dv):
    """Φ·dv, Φ = ∂²φ/∂r_i² of the pair part φ = qq S(r)/r at r = (x, y, z) = r_i − r_j:
    Φ = f'' r̂r̂ + (f'/r)(I − r̂r̂), f = qq S/r (S ≡ 1, bare Coulomb: qq (3 r̂r̂ − I)/r³)."""
    r = math.sqrt(x * x + y * y + z * z)
    sv, ds = switch(r, r_on, r_off)
    d2s = 0.0
    if r_on < r < r_off:
        wd = r_off - r_on
        u = (r - r_on) / wd
        d2s = -60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / (wd * wd)
    f1 = qq * (ds / r - sv / (r * r))
    f2 = qq * (d2s / r - 2.0 * ds / (r * r) + 2.0 * sv / (r * r * r))
    nx = x / r
    ny = y / r
    nz = z / r
    nd = nx * dv[0] + ny * dv[1] + nz * dv[2]
    a = f2 - f1 / r
    b = f1 / r
    return a * nd * nx + b * dv[0], a * nd * ny + b * dv[1], a * nd * nz + b * dv[2]


@njit(cache=True, inline="always")
def _position_at(p, t, pos, vel, acc, tref):
    """Particle p on its parabola at local time t."""
    dt = t - tref[p]
    return (pos[p, 0] + vel[p, 0] * dt + 0.5 * acc[p, 0] * dt * dt,
            pos[p, 1] + vel[p, 1] * dt + 0.5 * acc[p, 1] * dt * dt,
            pos[p, 2] + vel[p, 2] * dt + 0.5 * acc[p, 2] * dt * dt)


@njit(cache=True, inline="always")
def _separation(rp0, rp1, rp2, k, t, pos, vel, acc, tref, box):
    """Minimum-image r_p − r_k at local time t (r_p given, k on its parabola)."""
    rk0, rk1, rk2 = _position_at(k, t, pos, vel, acc, tref)
    return _min_image(rp0 - rk0, box), _min_image(rp1 - rk1, box), _min_image(rp2 - rk2, box)


@njit(cache=True)
def _third_body_kinks(p, t, w, pos, vel, acc, tref, masses, charges, box, f_start, f_idx,
                      r_on, r_off, dvp, kink_dv, hess_iso, mark, stamp, long_part):
    """Add the missed impulse w·Φ·Δv_p (w = t_c(h − t_c)/2) of p's velocity jump Δv_p to
    ``kink_dv``: pair by pair over p's list (recoil on each k) plus the isotropic rest
    hess_iso_p·Δv_p (see :func:`_third_body`).  Pairs with mark[k] == stamp (logged pairs,
    integrated piecewise linearly with a node here) are skipped.

    ``long_part`` (MTS, outer step: w = τ(H − τ)/2): Φ is that of the long part F_l = F − F_s,
    Φ_bare − Φ_switched pair by pair (zero inside r_on), and hess_iso the neutralising
    background's 4π q_p Q/(3 V m_p) (pairs beyond the list are bare and traceless: left out)."""
    rp0, rp1, rp2 = _position_at(p, t, pos, vel, acc, tref)
    wp = w / masses[p]
    for kk in range(f_start[p], f_start[p + 1]):
        k = f_idx[kk]
        if mark[k] == stamp:
            continue
        x, y, z = _separation(rp0, rp1, rp2, k, t, pos, vel, acc, tref, box)
        qq = charges[p] * charges[k]
        if long_part:
            if x * x + y * y + z * z <= r_on * r_on:
                continue
            bx, by, bz = pair_hessian_dot(x, y, z, qq, math.inf, math.inf, dvp)
            sx, sy, sz = pair_hessian_dot(x, y, z, qq, r_on, r_off, dvp)
            hx = bx - sx
            hy = by - sy
            hz = bz - sz
        else:
            hx, hy, hz = pair_hessian_dot(x, y, z, qq, r_on, r_off, dvp)
        wk = w / masses[k]
        kink_dv[p, 0] += wp * hx
        kink_dv[p, 1] += wp * hy
        kink_dv[p, 2] += wp * hz
        kink_dv[k, 0] -= wk * hx
        kink_dv[k, 1] -= wk * hy
        kink_dv[k, 2] -= wk * hz
    for c in range(3):
        kink_dv[p, c] += w * hess_iso[p] * dvp[c]


@njit(cache=True)
def _curvature_shift(p, t, w3c, w3p, dp_sign, dp, pos, vel, acc, tref, masses, charges, box,
                     f_start, f_idx, r_on, r_off, hess_iso, mark, stamp, out):
    """Velocity the parabola lacks at a contact from the curvature of p's smooth rest S_p:
    ``out`` = [S̈_c w3c + S̈_p w3p]/m_p, S̈ = −Σ_k Φ_pk·(a_p − a_k) − m_p hess_iso_p a_p.
    w3c = t_c³/6 weights this step's S̈, with a_p^c = ``acc``_p + ``dp_sign``·dp (dp_sign =
    ±1/(4 m_p): the pair force P(t) linear from P(0) to P(t_c), whose triple time integral
    weights its change by 1/4); w3p = h_prev t_c²/4 is the bias of the backward-difference Ṡ
    (the previous step's S̈, a_p = ``acc``_p).  The third-derivative terms ∇Φ:vv are left
    out: integrating the listed pairs exactly along the flight, which includes them, gave a
    one-sign loss of its own (docs/dynamics.md).  Pairs with mark[k] == stamp are skipped
    (see :func:`stream_step`)."""
    rp0, rp1, rp2 = _position_at(p, t, pos, vel, acc, tref)
    b = np.empty(3)
    for c in range(3):
        b[c] = w3c * (acc[p, c] + dp_sign * dp[c]) + w3p * acc[p, c]
        out[c] = -hess_iso[p] * b[c]
    wsum = w3c + w3p
    rel = np.empty(3)
    for kk in range(f_start[p], f_start[p + 1]):
        k = f_idx[kk]
        if mark[k] == stamp:
            continue
        x, y, z = _separation(rp0, rp1, rp2, k, t, pos, vel, acc, tref, box)
        for c in range(3):
            rel[c] = b[c] - wsum * acc[k, c]
        hx, hy, hz = pair_hessian_dot(x, y, z, charges[p] * charges[k], r_on, r_off, rel)
        out[0] -= hx / masses[p]
        out[1] -= hy / masses[p]
        out[2] -= hz / masses[p]


@njit(cache=True)
def kink_end_correction(vel, masses, charges, pos, box, h, r_on, r_off, log_ij, log_t, log_p0,
                        log_pc, log_dv, n_log):
    """End-of-step part of the pair-kink correction (see :func:`stream_step`):
    v_i += [P(0) h − P(h) t_c − P(t_c)(h − t_c)]/(2 m_i), v_j −= the same·m_i/m_j, and the
    smooth-remainder shifts ``log_dv`` are taken off again."""
    for m in range(n_log):
        i = log_ij[m, 0]
        j = log_ij[m, 1]
        tc = log_t[m]
        qq = charges[i] * charges[j]
        p1 = pair_force(_min_image(pos[i, 0] - pos[j, 0], box),
                        _min_image(pos[i, 1] - pos[j, 1], box),
                        _min_image(pos[i, 2] - pos[j, 2], box), qq, r_on, r_off)
        for k in range(3):
            c = 0.5 * (log_p0[m, k] * h - p1[k] * tc - log_pc[m, k] * (h - tc))
            vel[i, k] += c / masses[i] - log_dv[m, k]
            vel[j, k] -= c / masses[j] + log_dv[m, 3 + k]



@njit(cache=True)
def wrap(pos, box):
    """Wrap positions into [0, box) in place."""
    for i in range(pos.shape[0]):
        for k in range(3):
            x = pos[i, k] - box * math.floor(pos[i, k] / box)
            if x >= box:
                x -= box
            pos[i, k] = x


# ---------------------------------------------------------------------------------------
# neighbour lists (full, CSR layout: neighbours of i are nbr_idx[nbr_start[i]:nbr_start[i+1]])
# ---------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _periodic_cell(e, nc, box):
    """Cell index e (at most one box out of range) wrapped into [0, nc), and the shift of
    the positions in that cell (−box, 0 or +box) that makes the pair vector direct."""
    if e < 0:
        return e + nc, -box
    if e >= nc:
        return e - nc, box
    return e, 0.0


@njit(cache=True)
def _neighbor_pairs(pos, box, rlist):
    """All pairs closer than ``rlist`` (minimum image) as (pi, pj, m): pair p < m is
    (pi[p], pj[p]), each pair once, in the order :func:`build_neighbor_list` lists them
    (the method is described there)."""
    pi, pj, _, m = _neighbor_pairs_sub(pos, box, rlist, 0.0)
    return pi, pj, m


@njit(cache=True)
def search_grid(n, box, rlist):
    """Cells of the pair search: (nc, reach), cells of side box/nc searched ±reach cells;
    nc < 3: all pairs.  Half-size cells only pay when they are populated (mean occupancy
    ≥ 1)."""
    reach = 2
    nc = int(2.0 * box // rlist)
    if nc < 5 or n / nc**3 < 1.0:
        reach = 1
        nc = int(box // rlist)
    return nc, reach


@njit(cache=True)
def _all_pairs_sub(pos, box, rlist, sure_in, sure_out):
    """:func:`_neighbor_pairs_sub` for boxes of fewer than 3 cells a side: every pair."""
    n = pos.shape[0]
    r2max = rlist * rlist
    m = 0
    for i in range(n):
        for j in range(i + 1, n):
            m += _distance2(pos, i, j, box) < r2max
    pi = np.empty(m, dtype=np.int64)
    pj = np.empty(m, dtype=np.int64)
    pd = np.empty(m, dtype=np.uint8)
    m = 0
    for i in range(n):
        for j in range(i + 1, n):
            d2 = _distance2(pos, i, j, box)
            if d2 < r2max:
                pi[m] = i
                pj[m] = j
                pd[m] = (d2 < sure_out) + (d2 < sure_in)
                m += 1
    return pi, pj, pd, m


@njit(cache=True)
def cell_sort(pos, box, nc, reach):
    """Counting sort of the particles by cell, with wrapped coordinates (mid-step rebuilds
    see positions a little outside [0, box)): (cstart, order, xs, ys, zs, offs), the
    particles of cell c = (cx nc + cy) nc + cz being order[cstart[c]:cstart[c+1]] at the
    sorted coordinates xs, ys, zs of the same slots, and offs the half stencil (offsets
    > (0, 0, 0) within ±reach, in lexicographic order)."""
    n = pos.shape[0]
    w = box / nc
    ncell = nc * nc * nc
    cell = np.empty(n, dtype=np.int64)
    cstart = np.zeros(ncell + 1, dtype=np.int64)
    wx = np.empty((n, 3))
    for i in range(n):
        c = 0
        for k in range(3):
            x = pos[i, k] - box * math.floor(pos[i, k] / box)
            if x >= box:
                x -= box
            wx[i, k] = x
            ck = int(x / w)
            if ck >= nc:
                ck = nc - 1
            c = c * nc + ck
        cell[i] = c
        cstart[c + 1] += 1
    for c in range(ncell):
        cstart[c + 1] += cstart[c]
    fill = cstart[:ncell].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        order[fill[cell[i]]] = i
        fill[cell[i]] += 1
    xs = np.empty(n)
    ys = np.empty(n)
    zs = np.empty(n)
    for p in range(n):
        xs[p] = wx[order[p], 0]
        ys[p] = wx[order[p], 1]
        zs[p] = wx[order[p], 2]
    span = 2 * reach + 1
    offs = np.empty(((span * span * span - 1) // 2, 3), dtype=np.int64)
    no = 0
    for dx in range(-reach, reach + 1):
        for dy in range(-reach, reach + 1):
            for dz in range(-reach, reach + 1):
                if dx > 0 or (dx == 0 and (dy > 0 or (dy == 0 and dz > 0))):
                    offs[no, 0] = dx
                    offs[no, 1] = dy
                    offs[no, 2] = dz
                    no += 1
    return cstart, order, xs, ys, zs, offs


@njit(cache=True, nogil=True)
def slab_search(cx_lo, cx_hi, nc, cstart, order, xs, ys, zs, offs, box, rlist, r_sub, cap):
    """The pairs of :func:`_slab_pairs` over the cells cx_lo ≤ cx < cx_hi, as (pi, pj, code,
    m) with ``cap`` slots first (one retry at the exact count if they were too few).  Any
    split of 0..nc into consecutive ranges, joined in order, gives the pairs of the whole
    search: :func:`_neighbor_pairs_sub`, bitwise."""
    sure_in = r_sub * r_sub * (1.0 - 1e-9)
    sure_out = r_sub * r_sub * (1.0 + 1e-9)
    m = 0
    pi = np.empty(0, dtype=np.int64)
    pj = np.empty(0, dtype=np.int64)
    pd = np.empty(0, dtype=np.uint8)
    for _attempt in range(2):
        pi = np.empty(cap + 1, dtype=np.int64)
        pj = np.empty(cap + 1, dtype=np.int64)
        pd = np.empty(cap + 1, dtype=np.uint8)
        m = _slab_pairs(cx_lo, cx_hi, nc, cstart, order, xs, ys, zs, offs, box, rlist * rlist,
                        sure_in, sure_out, pi, pj, pd, cap)
        if m <= cap:
            break
        cap = m
    return pi, pj, pd, m


@njit(cache=True, nogil=True)
def _slab_pairs(cx_lo, cx_hi, nc, cstart, order, xs, ys, zs, offs, box, r2max, sure_in,
                sure_out, pi, pj, pd, cap):
    """The pair search over the cells cx_lo ≤ cx < cx_hi (each with the same cell and the
    half stencil ``offs``, the periodic shift added instead of a minimum image per pair):
    the pairs (and their r_sub codes) written to pi, pj, pd (≥ cap + 1 slots) in the order
    of the cells, of the particles in a cell and of the stencil.  Returns the number of
    pairs m; only min(m, cap) are written (slot cap is the spare)."""
    m = 0
    slot = 0
    no = offs.shape[0]
    # every candidate is written (at slot m, or the spare slot once full) and kept by
    # advancing m: no branch on the distance test, which is taken for ~1/4 of them at random
    for cx in range(cx_lo, cx_hi):
        for cy in range(nc):
            for cz in range(nc):
                c = (cx * nc + cy) * nc + cz
                a0 = cstart[c]
                a1 = cstart[c + 1]
                for p in range(a0, a1):
                    for q in range(p + 1, a1):
                        x = xs[p] - xs[q]
                        y = ys[p] - ys[q]
                        z = zs[p] - zs[q]
                        d2 = x * x + y * y + z * z
                        pi[slot] = order[p]
                        pj[slot] = order[q]
                        pd[slot] = (d2 < sure_out) + (d2 < sure_in)
                        m += d2 < r2max
                        slot = min(m, cap)
                for o in range(no):
                    ex, sx = _periodic_cell(cx + offs[o, 0], nc, box)
                    ey, sy = _periodic_cell(cy + offs[o, 1], nc, box)
                    ez, sz = _periodic_cell(cz + offs[o, 2], nc, box)
                    c2 = (ex * nc + ey) * nc + ez
                    b0 = cstart[c2]
                    b1 = cstart[c2 + 1]
                    for p in range(a0, a1):
                        px = xs[p] - sx
                        py = ys[p] - sy
                        pz = zs[p] - sz
                        for q in range(b0, b1):
                            x = px - xs[q]
                            y = py - ys[q]
                            z = pz - zs[q]
                            d2 = x * x + y * y + z * z
                            pi[slot] = order[p]
                            pj[slot] = order[q]
                            pd[slot] = (d2 < sure_out) + (d2 < sure_in)
                            m += d2 < r2max
                            slot = min(m, cap)
    return m


@njit(cache=True)
def pair_capacity(n_here, n, box, rlist):
    """Slots for the pairs of ``n_here`` particles of a uniform gas of n (~1.5× the mean
    count, so a retry is rare)."""
    expected = 4.0 * math.pi / 3.0 * rlist**3 * n / box**3
    return int(n_here * (0.75 * expected + 4.0)) + 16


@njit(cache=True)
def _neighbor_pairs_sub(pos, box, rlist, r_sub):
    """:func:`_neighbor_pairs` and, per pair, where the search's distance puts it against
    ``r_sub``: 2 below r_sub²(1 − 1e-9), 0 above r_sub²(1 + 1e-9), 1 in between, as (pi, pj,
    code, m).  The search's r² (wrapped, shifted coordinates) is within ~1e-13 of the
    minimum-image ``_distance2`` but not bitwise equal to it: code 1 means "ask
    ``_distance2``".  One byte per candidate, so the search slows little."""
    n = pos.shape[0]
    sure_in = r_sub * r_sub * (1.0 - 1e-9)
    sure_out = r_sub * r_sub * (1.0 + 1e-9)
    nc, reach = search_grid(n, box, rlist)
    if nc < 3:
        return _all_pairs_sub(pos, box, rlist, sure_in, sure_out)
    cstart, order, xs, ys, zs, offs = cell_sort(pos, box, nc, reach)
    return slab_search(0, nc, nc, cstart, order, xs, ys, zs, offs, box, rlist, r_sub,
                       pair_capacity(n, n, box, rlist))


@njit(cache=True, nogil=True)
def _pairs_to_csr(n, pi, pj, m):
    """Full CSR list of the pairs (each twice), row i in the order of the pairs."""
    start = np.zeros(n + 1, dtype=np.int64)
    for p in range(m):
        start[pi[p] + 1] += 1
        start[pj[p] + 1] += 1
    for i in range(n):
        start[i + 1] += start[i]
    idx = np.empty(start[n], dtype=np.int64)
    fill = start[:n].copy()
    for p in range(m):
        a = pi[p]
        b = pj[p]
        idx[fill[a]] = b
        fill[a] += 1
        idx[fill[b]] = a
        fill[b] += 1
    return start, idx


@njit(cache=True)
def build_neighbor_list(pos, box, rlist):
    """All pairs closer than ``rlist`` (minimum image), as a full CSR list (each pair twice).
    Uses a cell list with cells of side ≥ rlist/2 searched ±2 cells (1.7× fewer candidate pairs
    than cells of side rlist) when the box holds ≥ 5 of them per direction and they hold ≥ 1
    particle on average, else cells of side ≥ rlist (≥ 3 per direction), else all pairs.
    The particles are counting-sorted by cell (wrapped coordinates in contiguous arrays), and
    each pair of cells is visited once (same cell, and a half stencil of offsets with the
    periodic shift added instead of a minimum image per pair): 3× faster than a linked-cell
    scan of every particle's full neighbourhood, the same pairs.  Requires rlist < box/2."""
    pi, pj, m = _neighbor_pairs(pos, box, rlist)
    return _pairs_to_csr(pos.shape[0], pi, pj, m)


@njit(cache=True)
def build_mts_lists(pos, box, rlist, r_sub):
    """The three lists of a multiple-time-step rebuild from one pair search: the full list of
    :func:`build_neighbor_list`, its half list (:func:`half_list`) and its sub-list of pairs
    closer than ``r_sub`` (:func:`filter_neighbor_list`), each exactly (entries and order) as
    those functions give them, as (start, idx, h_start, h_idx, s_start, s_idx).  Why: the
    two extra passes over the full list cost half as much as the search itself."""
    pi, pj, code, m = _neighbor_pairs_sub(pos, box, rlist, r_sub)
    return lists_from_pairs(pos, box, r_sub, pi, pj, code, m, True)


@njit(cache=True, nogil=True)
def lists_from_pairs(pos, box, r_sub, pi, pj, code, m, with_half):
    """The lists of :func:`build_mts_lists` from the search's pairs (pi, pj, code, m of
    :func:`_neighbor_pairs_sub`): (start, idx, h_start, h_idx, s_start, s_idx), the half
    list only if ``with_half`` (else empty arrays)."""
    n = pos.shape[0]
    start, idx = _pairs_to_csr(n, pi, pj, m)
    r2sub = r_sub * r_sub
    keep = np.zeros(m, dtype=np.bool_)
    h_start = np.zeros(n + 1, dtype=np.int64)
    s_start = np.zeros(n + 1, dtype=np.int64)
    for p in range(m):
        a = pi[p]
        b = pj[p]
        if with_half:
            h_start[min(a, b) + 1] += 1
        # the search's r² (read in order) decides every pair clear of r_sub: its round-off
        # against the filter's minimum image is ~1e-13 relative, so only pairs within 1e-9
        # of r_sub² need the filter's own distance (random reads of pos): the same sub-list
        c = code[p]
        if c == 1:
            # the filter's distance (row a's sign; the minimum image is odd, so row b's is
            # equal)
            inside = _distance2(pos, a, b, box) < r2sub
        else:
            inside = c == 2
        if inside:
            keep[p] = True
            s_start[a + 1] += 1
            s_start[b + 1] += 1
    for i in range(n):
        h_start[i + 1] += h_start[i]
        s_start[i + 1] += s_start[i]
    h_idx = np.empty(h_start[n], dtype=np.int64)
    s_idx = np.empty(s_start[n], dtype=np.int64)
    h_fill = h_start[:n].copy()
    s_fill = s_start[:n].copy()
    for p in range(m):
        a = pi[p]
        b = pj[p]
        if with_half:
            if a < b:
                h_idx[h_fill[a]] = b
                h_fill[a] += 1
            else:
                h_idx[h_fill[b]] = a
                h_fill[b] += 1
        if keep[p]:
            s_idx[s_fill[a]] = b
            s_fill[a] += 1
            s_idx[s_fill[b]] = a
            s_fill[b] += 1
    return start, idx, h_start, h_idx, s_start, s_idx


# ---------------------------------------------------------------------------------------
# short-range pair part of the Coulomb force (multiple time stepping) and the contact histogram
# ---------------------------------------------------------------------------------------
@njit(cache=True)
def switch(r, r_on, r_off):
    """S(r) = 1 − x³(10 − 15x + 6x²), x = (r − r_on)/(r_off − r_on) clipped to [0, 1]
    (C² at both ends), and dS/dr."""
    if r <= r_on:
        return 1.0, 0.0
    if r >= r_off:
        return 0.0, 0.0
    w = r_off - r_on
    x = (r - r_on) / w
    s = 1.0 - x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)
    ds = -30.0 * x * x * (1.0 - x) * (1.0 - x) / w
    return s, ds


@njit(cache=True)
def short_range_forces(pos, charges, box, nbr_start, nbr_idx, r_on, r_off, forces):
    """Short-range pair part of the Coulomb interaction, φ_s(r) = q_i q_j S(r)/r (Gaussian
    units), F_i = −∇_i Σ φ_s.  Fills ``forces`` (N, 3) and returns Σ_{i<j} φ_s."""
    n = pos.shape[0]
    forces[:, :] = 0.0
    energy = 0.0
    # pairs at r ≥ r_off add exactly 0 (S = S' = 0), so the cheaper r² test may drop them
    r2off = r_off * r_off
    for i in range(n):
        for kk in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr_idx[kk]
            if j <= i:
                continue
            x = _min_image(pos[i, 0] - pos[j, 0], box)
            y = _min_image(pos[i, 1] - pos[j, 1], box)
            z = _min_image(pos[i, 2] - pos[j, 2], box)
            r2 = x * x + y * y + z * z
            if r2 >= r2off:
                continue
            r = math.sqrt(r2)
            if r >= r_off:
                continue
            s, ds = switch(r, r_on, r_off)
            qq = charges[i] * charges[j]
            energy += qq * s / r
            # −dφ/dr = qq (S/r² − S'/r); force on i along +r̂
            fr = qq * (s / (r * r) - ds / r) / r
            forces[i, 0] += fr * x
            forces[i, 1] += fr * y
            forces[i, 2] += fr * z
            forces[j, 0] -= fr * x
            forces[j, 1] -= fr * y
            forces[j, 2] -= fr * z
    return energy


@njit(cache=True, error_model="numpy")
def short_range_forces_batched(pos, charges, box, nbr_start, nbr_idx, r_on, r_off, forces,
                               work, work_j, work_start):
    """The forces of :func:`short_range_forces` (bitwise the same), in blocks of consecutive
    rows of the half list, each in three passes: the block's pairs closer than r_off are
    gathered into ``work`` (5, C) and ``work_j`` (C) (C ≥ the longest row), their radial
    factors qq (S/r² − S'/r)/r are computed in one branch-free loop that the compiler
    vectorises, and the forces are added in the order of the list.  ``work_start`` (N + 1)
    holds each row's start in its block.  Returns the number of pairs within r_off (the
    energy is not computed).

    Why: the one-pass loop is bound by the scalar square root and divisions and by the
    unpredictable r < r_off branch (about half of the listed pairs lie in the skin); blocks
    of ~10³ pairs keep the work arrays in the L1/L2 cache.  ``error_model="numpy"``: a
    division never raises (pairs have r ≥ σ > 0), which is what lets the radial loop
    vectorise; the arithmetic is the same IEEE operations in the same order as
    :func:`switch` and :func:`short_range_forces`, so every pair's force is too.
    """
    n = pos.shape[0]
    cap = work.shape[1]
    if work.shape[0] < 5 or work_j.shape[0] < cap or work_start.shape[0] < n + 1:
        raise ValueError("short_range_forces_batched: work arrays of the wrong shape")
    r2off = r_off * r_off
    w = r_off - r_on
    wx = work[0]
    wy = work[1]
    wz = work[2]
    wr = work[3]
    wq = work[4]
    forces[:, :] = 0.0
    total = 0
    i0 = 0
    while i0 < n:
        if nbr_start[i0 + 1] - nbr_start[i0] > cap:
            raise ValueError("short_range_forces_batched: a list row is longer than the work "
                             "arrays")
        m = 0
        i1 = i0
        while i1 < n and m + nbr_start[i1 + 1] - nbr_start[i1] <= cap:
            i = i1
            work_start[i] = m
            xi = pos[i, 0]
            yi = pos[i, 1]
            zi = pos[i, 2]
            qi = charges[i]
            for kk in range(nbr_start[i], nbr_start[i + 1]):
                j = nbr_idx[kk]
                x = _min_image(xi - pos[j, 0], box)
                y = _min_image(yi - pos[j, 1], box)
                z = _min_image(zi - pos[j, 2], box)
                r2 = x * x + y * y + z * z
                # written always, kept only if inside r_off (no branch on r2)
                wx[m] = x
                wy[m] = y
                wz[m] = z
                wr[m] = r2
                wq[m] = qi * charges[j]
                work_j[m] = j
                m += r2 < r2off
            i1 += 1
        work_start[i1] = m
        for p in range(m):
            r = math.sqrt(wr[p])
            # switch(): x = 0 gives exactly (1, −0), x = 1 exactly (0, 0)
            x = (r - r_on) / w
            x = x if x > 0.0 else 0.0
            x = x if x < 1.0 else 1.0
            s = 1.0 - x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)
            ds = -30.0 * x * x * (1.0 - x) * (1.0 - x) / w
            wr[p] = wq[p] * (s / (r * r) - ds / r) / r
        for i in range(i0, i1):
            for p in range(work_start[i], work_start[i + 1]):
                j = work_j[p]
                fr = wr[p]
                forces[i, 0] += fr * wx[p]
                forces[i, 1] += fr * wy[p]
                forces[i, 2] += fr * wz[p]
                forces[j, 0] -= fr * wx[p]
                forces[j, 1] -= fr * wy[p]
                forces[j, 2] -= fr * wz[p]
        total += m
        i0 = i1
    return total


@njit(cache=True)
def half_list(nbr_start, nbr_idx):
    """The entries j > i of a full CSR list, in the same order (each pair once)."""
    n = nbr_start.shape[0] - 1
    start = np.zeros(n + 1, dtype=np.int64)
    for i in range(n):
        c = 0
        for k in range(nbr_start[i], nbr_start[i + 1]):
            if nbr_idx[k] > i:
                c += 1
        start[i + 1] = start[i] + c
    idx = np.empty(start[n], dtype=np.int64)
    m = 0
    for i in range(n):
        for k in range(nbr_start[i], nbr_start[i + 1]):
            if nbr_idx[k] > i:
                idx[m] = nbr_idx[k]
                m += 1
    return start, idx


@njit(cache=True)
def end_kick(vel, f_new, f_old, masses, h, fdot):
    """Step end: v += (F1 − F0) h/(2m) and fdot = (F1 − F0)/h in place (the arithmetic of
    :func:`kick` on the difference array)."""
    for i in range(vel.shape[0]):
        w = 0.5 * h / masses[i]
        for k in range(3):
            d = f_new[i, k] - f_old[i, k]
            vel[i, k] += w * d
            fdot[i, k] = d / h


@njit(cache=True)
def add_in_place(a, b):
    """a += b (2-D arrays)."""
    for i in range(a.shape[0]):
        for k in range(a.shape[1]):
            a[i, k] += b[i, k]


@njit(cache=True, inline="always")
def _contact_bin(pos, i, j, box, r_min, dr, nb):
    """The bin b of the minimum-image distance r_ij in [r_min, r_min + nb·dr), b =
    ⌊(r − r_min)/dr⌋, or −1 outside."""
    x = _min_image(pos[i, 0] - pos[j, 0], box)
    y = _min_image(pos[i, 1] - pos[j, 1], box)
    z = _min_image(pos[i, 2] - pos[j, 2], box)
    r = math.sqrt(x * x + y * y + z * z)
    if r_min <= r < r_min + nb * dr:
        b = int((r - r_min) / dr)
        if b < nb:
            return b
    return -1


@njit(cache=True)
def contact_histogram(pos, box, nbr_start, nbr_idx, r_min, dr, hist):
    """Add the pair distances r in [r_min, r_min + len(hist)·dr) to ``hist`` (each pair once)."""
    nb = hist.shape[0]
    for i in range(pos.shape[0]):
        for kk in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr_idx[kk]
            if j > i:
                b = _contact_bin(pos, i, j, box, r_min, dr, nb)
                if b >= 0:
                    hist[b] += 1.0


@njit(cache=True)
def contact_histogram_typed(pos, charges, box, nbr_start, nbr_idx, r_min, dr, hist):
    """As :func:`contact_histogram`, one row per pair type (:func:`pair_type`): ``hist`` has
    shape (3, nbins)."""
    nb = hist.shape[1]
    for i in range(pos.shape[0]):
        for kk in range(nbr_start[i], nbr_start[i + 1]):
            j = nbr_idx[kk]
            if j > i:
                b = _contact_bin(pos, i, j, box, r_min, dr, nb)
                if b >= 0:
                    hist[pair_type(charges[i], charges[j]), b] += 1.0


@njit(cache=True)
def kick(vel, forces, masses, factor):
    """v_i += factor · F_i / m_i (in place)."""
    for i in range(vel.shape[0]):
        w = factor / masses[i]
        for k in range(3):
            vel[i, k] += w * forces[i, k]
