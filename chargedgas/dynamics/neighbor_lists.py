"""Neighbour lists of the charged integrator, built on one or two threads.

The pair search (cells of side ≥ r_list/2 or ≥ r_list, a half stencil, see
:func:`kernels.build_neighbor_list`) visits the cells slab by slab (cx = const) and writes
the pairs in that order, so it splits into two consecutive ranges of slabs: the first runs
here, the second on the process's helper thread (:mod:`chargedgas.helper_thread`), and the
two pair lists joined in order are those of one search.  The lists are therefore bitwise the
same on any number of threads, and so are trajectories.
"""

from __future__ import annotations

import numpy as np

from chargedgas.dynamics import kernels as K
from chargedgas.helper_thread import helper_pool


def _pairs_two_threads(pos: np.ndarray, box: float, rlist: float, r_sub: float):
    """(pi, pj, code, m) of ``kernels._neighbor_pairs_sub``, the slabs split in two halves of
    equal particle count, the second half searched on the helper thread."""
    n = pos.shape[0]
    nc, reach = K.search_grid(n, box, rlist)
    if nc < 3:
        return K._neighbor_pairs_sub(pos, box, rlist, r_sub)
    cstart, order, xs, ys, zs, offs = K.cell_sort(pos, box, nc, reach)
    # the first slab boundary at or past half the particles (in ncells per slab)
    per_slab = nc * nc
    split = int(np.searchsorted(cstart[::per_slab], n // 2))
    split = min(max(split, 1), nc - 1)
    n_lo = int(cstart[split * per_slab])
    fut = helper_pool().submit(K.slab_search, split, nc, nc, cstart, order, xs, ys, zs, offs,
                               box, rlist, r_sub, K.pair_capacity(n - n_lo, n, box, rlist))
    try:
        lo = K.slab_search(0, split, nc, cstart, order, xs, ys, zs, offs, box, rlist, r_sub,
                           K.pair_capacity(n_lo, n, box, rlist))
    finally:
        hi = fut.result()  # never leave the helper running
    m_lo, m_hi = lo[3], hi[3]
    return (np.concatenate((lo[0][:m_lo], hi[0][:m_hi])),
            np.concatenate((lo[1][:m_lo], hi[1][:m_hi])),
            np.concatenate((lo[2][:m_lo], hi[2][:m_hi])), m_lo + m_hi)


def build_lists(pos: np.ndarray, box: float, rlist: float, r_sub: float, *,
                with_half: bool, threads: int = 1):
    """The full list within ``rlist``, its half list (only ``with_half``, else empty) and its
    sub-list within ``r_sub`` from one pair search, as (start, idx, h_start, h_idx, s_start,
    s_idx) (CSR: the neighbours of i are idx[start[i]:start[i+1]]); lengths in d.  Exactly
    ``kernels.build_mts_lists``; ``threads`` ≥ 2: the search on two threads."""
    if threads >= 2:
        pi, pj, code, m = _pairs_two_threads(pos, box, rlist, r_sub)
    else:
        pi, pj, code, m = K._neighbor_pairs_sub(pos, box, rlist, r_sub)
    return K.lists_from_pairs(pos, box, r_sub, pi, pj, code, m, with_half)
