"""The one helper thread of a process, shared by the parts of a step that split their work in
two: the Ewald sum (real space beside the mesh part) and the neighbour-list search (one half
of the cell slabs each).  A plain Python thread running nogil numba kernels: unlike a numba
parallel region it does not spin on a core after its work is done, so it never competes with
the work that follows."""

from __future__ import annotations

import concurrent.futures as cf
import os

_POOL: list = []  # [(pid, ThreadPoolExecutor)]


def helper_pool() -> cf.ThreadPoolExecutor:
    """The process's helper thread (re-made after a fork, whose child has the pool object but
    not its thread)."""
    pid = os.getpid()
    if not _POOL or _POOL[0][0] != pid:
        _POOL[:] = [(pid, cf.ThreadPoolExecutor(max_workers=1,
                                                thread_name_prefix="chargedgas-helper"))]
    return _POOL[0][1]
