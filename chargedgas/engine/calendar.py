"""Event calendar: a complete binary tournament tree over one scheduled event per particle.

Each of the ``n`` particles owns exactly one scheduled event time ``times[i]`` (``+inf`` means
"no event").  The tree stores, at each internal node, the index of the leaf with the smaller
time among its two children, so the earliest event is ``tree[1]`` and rescheduling one particle
costs O(log n) comparisons — no re-sort of all events.

Layout: ``size`` is the smallest power of two ≥ n; leaves live at ``tree[size + i]``
(value ``i`` for real particles, ``-1`` for padding); internal node ``k`` has children
``2k`` and ``2k+1``; ``tree[0]`` is unused.  Padding leaves behave as ``+inf``.

Kernels here are ``@njit(cache=True)`` and take plain arrays, so the 3D engine, the charged
integrator and the 2D pipe share them.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from chargedgas.engine.prefetch import prefetch


@njit(cache=True)
def _leaf_time(times, j):
    if j < 0:
        return np.inf
    return times[j]


@njit(cache=True)
def tree_build(times):
    """Return a tournament tree (int64 array) for the event times ``times`` (float64, n)."""
    n = times.shape[0]
    size = 1
    while size < n:
        size *= 2
    tree = np.full(2 * size, -1, dtype=np.int64)
    for i in range(n):
        tree[size + i] = i
    for k in range(size - 1, 0, -1):
        a = tree[2 * k]
        b = tree[2 * k + 1]
        # ties go to the left child so the order of equal-time events is deterministic
        if _leaf_time(times, b) < _leaf_time(times, a):
            tree[k] = b
        else:
            tree[k] = a
    return tree


@njit(cache=True)
def tree_update(tree, times, i):
    """Re-establish the tree after ``times[i]`` changed (O(log n))."""
    size = tree.shape[0] // 2
    k = (size + i) // 2
    while k >= 1:
        a = tree[2 * k]
        b = tree[2 * k + 1]
        if _leaf_time(times, b) < _leaf_time(times, a):
            w = b
        else:
            w = a
        tree[k] = w
        k //= 2


@njit(cache=True)
def tree_min(tree):
    """Index of the particle with the earliest event (−1 for an empty tree)."""
    return tree[1]


# --- the same tournament tree with the times stored in the nodes -----------------------------
# ``keys[k]`` is the time of the winner ``tree[k]``: climbing the tree reads the two children's
# times from adjacent slots instead of through the index (one cache line instead of two random
# loads per level).
# Same tie rule (left child wins), so the tree is the same pure function of the times as
# :func:`tree_build` and ``tree`` equals ``tree_build(times)`` at all times.


@njit(cache=True)
def keyed_tree_build(times):
    """Return ``(tree, keys)``: the tournament tree of :func:`tree_build` (as int32, half the
    memory) and the node times."""
    tree = tree_build(times).astype(np.int32)
    keys = np.empty(tree.shape[0])
    for k in range(tree.shape[0]):
        keys[k] = _leaf_time(times, tree[k])
    return tree, keys


@njit(cache=True, inline="always")
def keyed_tree_update(tree, keys, i, t):
    """Set the event time of particle ``i`` to ``t`` and restore the tree (log2 n steps).

    Each level compares the climbing winner with its sibling (k ^ 1); on equal times the
    left child (even index) wins, as in :func:`tree_build`.  The winner's time and index are
    carried in registers: the time by a plain minimum, the index by an integer blend, so no
    load waits on a comparison and there is no branch (whether the sibling wins is a coin
    flip that a branch predictor cannot learn).
    """
    size = tree.shape[0] // 2
    k = size + i
    keys[k] = t
    wi = np.int32(i)
    wt = t
    while k > 1:
        sib = k ^ 1
        ks = keys[sib]
        ts = tree[sib]
        # the sibling wins if earlier, or equal and the left child (k odd), as integer
        # arithmetic: written with `or`/`if`, LLVM emits branches (measured 2× slower)
        take = np.int32(ks < wt) | (np.int32(ks == wt) & np.int32(k & 1))
        m = -take
        wi = (ts & m) | (wi & ~m)
        wt = ks if ks < wt else wt
        k >>= 1
        tree[k] = wi
        keys[k] = wt


#: tree levels above the leaves whose lines :func:`keyed_tree_prefetch` requests
PREFETCH_LEVELS = 6


@njit(cache=True, inline="always")
def keyed_tree_prefetch(tree, keys, i):
    """Ask for the cache lines of the lowest tree levels on particle i's path (a hint: no
    effect on any value).  The upper levels are few and stay cached."""
    k = tree.shape[0] // 2 + i
    for _ in range(PREFETCH_LEVELS):
        prefetch(keys, k)
        prefetch(tree, k)
        k >>= 1
