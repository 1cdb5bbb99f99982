"""The event loop of the 3D hard-sphere engine — the whole loop in one place.

State of the engine (structure of arrays, owned by :class:`~chargedgas.engine.HardSphereEngine`):

* particles: the record ``p`` (N, 8) = (x, y, z, t_i, vx, vy, vz, radius), the position at
  the particle's local time t_i (lazy update; see ``flight.py``), and ``mass``;
* one event record per particle, ``ev`` (N, 8) float64 with an int64 view ``evi`` of the same
  memory (one 64-byte line, so handling the popped particle touches one line):
  ``ev[i, E_COLL]`` time of the best collision candidate, ``ev[i, E_CROSS]`` time of the next
  cell crossing, ``ev[i, E_LAST]`` time of i's last collision (TC model; −inf before the
  first), ``evi[i, E_PARTNER]`` the candidate partner j, ``evi[i, E_PCOUNT]`` j's collision
  counter when predicted, ``evi[i, E_COUNT]`` i's own collision counter, ``evi[i, E_FACE]``
  the crossing face 2·axis + (v > 0), ``evi[i, E_CELL]`` i's packed cell coordinates;
* cells (``cells.py``): ``head``, ``nxt``, ``prv``;
* the keyed tournament tree (``tree``, ``keys``; ``calendar.py``) over the event times
  min(E_COLL, E_CROSS).

One pass of the loop (:func:`run_events`):

1. i = particle with the earliest event, t its time.  Stop if t > t_end (the clock is
   set to t_end; no particle is touched, so stopping and continuing is invisible).  With
   ``lookahead`` (large systems), i leaves the tree until step 2–4 reschedules it, and the
   records of the new earliest particle, most often the next event's, are prefetched.
2. Cell crossing (cross_t ≤ coll_t): move i to t, into the neighbour cell (position shifted by
   ±L through a box face), compute its next crossing, and look for collisions only in the 9
   cells that just became neighbours; keep the old candidate if it is earlier (the union still
   covers all 27 neighbours).
3. Collision candidate with a stale partner (j's counter ≠ the stored one: j collided since
   the prediction): re-predict i against its 27 neighbour cells.  Events are never deleted.
4. Valid collision: move i and j to t, apply the restitution rule (``collide.py``; e = 1 inside
   the TC window), add to the accumulators, bump both counters (which makes every event that
   names i or j as partner stale), and re-predict i and j fully (collisions and crossing).

Why this is exact: for every pair (a, b) in neighbouring cells, the earlier of their two event
times is never later than their true next contact, because whenever a trajectory changes the
particle is re-predicted against all its neighbours, and a stale event is only ever *early*.

Accumulators (per call): acc = [Σ ΔE, Σ r_ij·Δp_i, Σ (v_ij·n̂)²], cnt = [collisions,
TC-window collisions, crossings, stale events, events].
"""

from __future__ import annotations

import numpy as np
from numba import njit

from chargedgas.engine.calendar import keyed_tree_build, keyed_tree_prefetch, keyed_tree_update
from chargedgas.engine.cells import (
    cell_id,
    cell_insert,
    cell_remove,
    crossing_time,
    pack_cell,
    unpack_cell,
)
from chargedgas.engine.collide import effective_restitution, resolve_collision
from chargedgas.engine.flight import drift, pair_time
from chargedgas.engine.prefetch import prefetch

#: status codes returned by :func:`run_events`
REACHED_TIME = 0
REACHED_COLLISIONS = 1
REACHED_EVENTS = 2
NO_EVENTS = 3

#: columns of the event record: float64 ones (``ev``) ...
E_COLL, E_CROSS, E_LAST = 0, 1, 2
#: ... and int64 ones (``evi``, the same memory)
E_PARTNER, E_PCOUNT, E_COUNT, E_FACE, E_CELL = 3, 4, 5, 6, 7
EVENT_WIDTH = 8


@njit(cache=True, inline="always")
def predict_block(i, now, p, head, nxt, nc, box, c0x, c0y, c0z,
                  lox, hix, loy, hiy, loz, hiz):
    """Earliest contact of i (in cell (c0x, c0y, c0z)) with the particles in the cells at
    offsets lo..hi (each in −1..1), all at time ``now``.  Returns (time, partner) or
    (+inf, −1).

    Periodic images follow from the cell offset (a neighbour cell across the box face is
    shifted by ±L), not from a minimum-image rule, which would be wrong for nc = 3.
    """
    dti = now - p[i, 3]
    vix = p[i, 4]
    viy = p[i, 5]
    viz = p[i, 6]
    rix = p[i, 0] + vix * dti
    riy = p[i, 1] + viy * dti
    riz = p[i, 2] + viz * dti
    rad = p[i, 7]
    best = np.inf
    bj = -1
    for ox in range(lox, hix + 1):
        cx = c0x + ox
        sx = rix
        if cx < 0:
            cx += nc
            sx += box
        elif cx >= nc:
            cx -= nc
            sx -= box
        for oy in range(loy, hiy + 1):
            cy = c0y + oy
            sy = riy
            if cy < 0:
                cy += nc
                sy += box
            elif cy >= nc:
                cy -= nc
                sy -= box
            base = (cx * nc + cy) * nc
            for oz in range(loz, hiz + 1):
                cz = c0z + oz
                sz = riz
                if cz < 0:
                    cz += nc
                    sz += box
                elif cz >= nc:
                    cz -= nc
                    sz -= box
                j = head[base + cz]
                while j >= 0:
                    if j != i:
                        dtj = now - p[j, 3]
                        # (s − r_j(now)) = r_i − (r_j + image shift)
                        dt = pair_time(sx - (p[j, 0] + p[j, 4] * dtj),
                                       sy - (p[j, 1] + p[j, 5] * dtj),
                                       sz - (p[j, 2] + p[j, 6] * dtj),
                                       vix - p[j, 4], viy - p[j, 5], viz - p[j, 6],
                                       rad + p[j, 7])
                        if now + dt < best:
                            best = now + dt
                            bj = j
                    j = nxt[j]
    return best, bj


@njit(cache=True, inline="always")
def _schedule_full(i, now, p, ev, evi, head, nxt, nc, box):
    """Re-predict i's collision candidate against all 27 neighbour cells; return the event
    time min(collision, crossing)."""
    cx, cy, cz = unpack_cell(evi[i, E_CELL])
    t, j = predict_block(i, now, p, head, nxt, nc, box, cx, cy, cz, -1, 1, -1, 1, -1, 1)
    ev[i, E_COLL] = t
    evi[i, E_PARTNER] = j
    evi[i, E_PCOUNT] = evi[j, E_COUNT] if j >= 0 else -1
    tc = ev[i, E_CROSS]
    return t if t < tc else tc


@njit(cache=True, inline="always")
def _schedule_crossing(i, p, ev, evi, w):
    cx, cy, cz = unpack_cell(evi[i, E_CELL])
    tc, f = crossing_time(p, i, cx, cy, cz, w)
    ev[i, E_CROSS] = tc
    evi[i, E_FACE] = f
    return tc


@njit(cache=True)
def init_events(p, ev, evi, cellc, head, nxt, nc, box, now):
    """Fill the event records (cells from ``cellc``, counters and last-collision times must
    already be set) and predict every particle's first event at time ``now``; return the
    keyed tree."""
    n = p.shape[0]
    w = box / nc
    times = np.empty(n)
    for i in range(n):
        evi[i, E_CELL] = pack_cell(cellc[i, 0], cellc[i, 1], cellc[i, 2])
        _schedule_crossing(i, p, ev, evi, w)
    for i in range(n):
        times[i] = _schedule_full(i, now, p, ev, evi, head, nxt, nc, box)
    return keyed_tree_build(times)


@njit(cache=True, _nrt=False)
def run_events(p, mass, ev, evi, head, nxt, prv, nc, box, tree, keys,
               restitution, contact_duration, clock, t_end, max_coll, max_events,
               acc, cnt, last_pair, rij, lookahead):
    """Process events in time order until the next one is later than ``t_end``, ``max_coll``
    collisions or ``max_events`` events have been processed, or no event is left.

    ``clock`` (float64[1]) holds the engine time, in and out.  Accumulators ``acc``, ``cnt``
    are added to (see module docstring); ``last_pair`` receives the last colliding pair;
    ``rij`` is a float64[3] work array.  Returns REACHED_TIME, REACHED_COLLISIONS,
    REACHED_EVENTS or NO_EVENTS.  Compiled without NRT reference counting (``_nrt=False``:
    the loop allocates nothing), which was 30 % of the run time with it.
    """
    w = box / nc
    half = 0.5 * box
    vel = p[:, 4:7]
    ncoll = 0
    nev = 0
    while True:
        i = tree[1]
        t = keys[1]
        if t > t_end:
            clock[0] = t_end
            return REACHED_TIME
        if t == np.inf:
            return NO_EVENTS
        if nev >= max_events:
            return REACHED_EVENTS
        if lookahead:
            # Take i out of the tree for the event's duration: the new root is the runner-up,
            # which is the next event unless this one schedules an earlier one.  Its records
            # are requested now, so that they arrive while this event is handled instead of
            # after it (one memory latency less per event once the hot arrays outgrow the
            # cache).  The tree ends the same: it is a function of the times alone.
            keyed_tree_update(tree, keys, i, np.inf)
            r = tree[1]
            if r >= 0:
                prefetch(ev, r)
                prefetch(p, r)
                prefetch(nxt, r)
                prefetch(prv, r)
                keyed_tree_prefetch(tree, keys, r)
        nev += 1
        cnt[4] += 1
        clock[0] = t
        if ev[i, E_CROSS] <= ev[i, E_COLL]:
            # --- cell crossing -------------------------------------------------------------
            drift(p, i, t)
            f = evi[i, E_FACE]
            k = f >> 1
            step = 1 if (f & 1) else -1
            cx, cy, cz = unpack_cell(evi[i, E_CELL])
            cell_remove(i, cell_id(cx, cy, cz, nc), head, nxt, prv)
            c = (cx if k == 0 else (cy if k == 1 else cz)) + step
            if c >= nc:
                c = 0
                p[i, k] -= box
            elif c < 0:
                c = nc - 1
                p[i, k] += box
            if k == 0:
                cx = c
            elif k == 1:
                cy = c
            else:
                cz = c
            evi[i, E_CELL] = pack_cell(cx, cy, cz)
            cell_insert(i, cell_id(cx, cy, cz, nc), head, nxt, prv)
            tc, f2 = crossing_time(p, i, cx, cy, cz, w)
            ev[i, E_CROSS] = tc
            evi[i, E_FACE] = f2
            # only the 9 cells beyond the face are new neighbours
            if k == 0:
                tn, jn = predict_block(i, t, p, head, nxt, nc, box, cx, cy, cz,
                                       step, step, -1, 1, -1, 1)
            elif k == 1:
                tn, jn = predict_block(i, t, p, head, nxt, nc, box, cx, cy, cz,
                                       -1, 1, step, step, -1, 1)
            else:
                tn, jn = predict_block(i, t, p, head, nxt, nc, box, cx, cy, cz,
                                       -1, 1, -1, 1, step, step)
            tcoll = ev[i, E_COLL]
            if tn < tcoll:
                tcoll = tn
                ev[i, E_COLL] = tn
                evi[i, E_PARTNER] = jn
                evi[i, E_PCOUNT] = evi[jn, E_COUNT]
            keyed_tree_update(tree, keys, i, tcoll if tcoll < tc else tc)
            cnt[2] += 1
            continue
        j = evi[i, E_PARTNER]
        if evi[j, E_COUNT] != evi[i, E_PCOUNT]:
            # --- stale candidate: the partner has collided since --------------------------
            keyed_tree_update(tree, keys, i,
                              _schedule_full(i, t, p, ev, evi, head, nxt, nc, box))
            cnt[3] += 1
            continue
        # --- binary collision ----------------------------------------------------------------
        drift(p, i, t)
        drift(p, j, t)
        r2 = 0.0
        u = 0.0
        for a in range(3):
            d = p[i, a] - p[j, a]
            if d > half:
                d -= box
            elif d < -half:
                d += box
            rij[a] = d
            r2 += d * d
            u += (p[i, 4 + a] - p[j, 4 + a]) * d
        last_i = ev[i, E_LAST]
        last_j = ev[j, E_LAST]
        e_eff = effective_restitution(t, last_i, last_j, restitution, contact_duration)
        if contact_duration > 0.0 and (t - last_i < contact_duration
                                       or t - last_j < contact_duration):
            cnt[1] += 1
        diss, vir = resolve_collision(vel, mass, i, j, rij, e_eff)
        acc[0] += diss
        acc[1] += vir
        acc[2] += u * u / r2
        ev[i, E_LAST] = t
        ev[j, E_LAST] = t
        evi[i, E_COUNT] += 1
        evi[j, E_COUNT] += 1
        last_pair[0] = i
        last_pair[1] = j
        _schedule_crossing(i, p, ev, evi, w)
        _schedule_crossing(j, p, ev, evi, w)
        keyed_tree_update(tree, keys, i, _schedule_full(i, t, p, ev, evi, head, nxt, nc, box))
        keyed_tree_update(tree, keys, j, _schedule_full(j, t, p, ev, evi, head, nxt, nc, box))
        cnt[0] += 1
        ncoll += 1
        if ncoll >= max_coll:
            return REACHED_COLLISIONS


@njit(cache=True)
def positions_at(p, t, box):
    """Positions of all particles at time t, wrapped into [0, L) (the engine is not changed)."""
    n = p.shape[0]
    out = np.empty((n, 3))
    for i in range(n):
        dt = t - p[i, 3]
        for k in range(3):
            x = p[i, k] + p[i, 4 + k] * dt
            x -= box * np.floor(x / box)
            if x >= box:
                x -= box
            out[i, k] = x
    return out
