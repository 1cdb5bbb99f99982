"""Keep numba's on-disk cache honest across edits of the kernels a cached kernel calls.

numba keys the cache of a ``@njit(cache=True)`` function on its *own* source file only.  A
kernel that calls (or inlines) a kernel from another module is compiled together with that
callee, so after an edit of the callee's file (a ``git checkout``, a new version in an
editable install) the caller's cache would still load and silently run the old callee.

:func:`drop_stale_caches` removes those files: for every module of the package that holds
numba kernels, the cache files in its ``__pycache__`` that are older than the module itself
or than any package module holding kernels it imports, directly or through other such
modules.  The import graph is read from the source text (``from chargedgas.x import …`` and
``import chargedgas.x``), so no module is imported to build it.  Only numba's default cache
location (``__pycache__`` beside the source) is checked; with ``NUMBA_CACHE_DIR`` set nothing
is removed.

Called once per process when the package is imported (``chargedgas/__init__.py``), i.e.
before any kernel's first call, when numba reads its cache; ~15 ms.
"""

from __future__ import annotations

import functools
import glob
import os
import re

_PACKAGE = os.path.dirname(os.path.abspath(__file__))
_FROM = re.compile(r"^[ \t]*from[ \t]+(chargedgas(?:\.\w+)*)[ \t]+import[ \t]*"
                   r"(?:\(([^)]*)\)|([^\n]*))", re.M)
_IMPORT = re.compile(r"^[ \t]*import[ \t]+(chargedgas(?:\.\w+)+)", re.M)


def _module_file(dotted: str, package_dir: str) -> str | None:
    parts = dotted.split(".")[1:]
    base = os.path.join(package_dir, *parts)
    for f in (base + ".py", os.path.join(base, "__init__.py")):
        if os.path.isfile(f):
            return f
    return None


def imports(path: str, package_dir: str = _PACKAGE) -> set[str]:
    """Package source files that ``path`` imports (a module, or ``from package import
    module``)."""
    with open(path, encoding="utf-8") as fh:
        text = fh.read()
    out = set()
    for m in _IMPORT.finditer(text):
        f = _module_file(m.group(1), package_dir)
        if f:
            out.add(f)
    for m in _FROM.finditer(text):
        pkg = m.group(1)
        names = re.sub(r"#[^\n]*", "", m.group(2) or m.group(3)).replace("\n", " ").split(",")
        for name in (n.split()[0] for n in names if n.strip()):
            f = _module_file(f"{pkg}.{name}", package_dir)
            if f:  # ``from chargedgas.pipe import kernels``: the module kernels
                out.add(f)
        f = _module_file(pkg, package_dir)
        if f:
            out.add(f)
    out.discard(path)
    return out


def _has_kernels(path: str) -> bool:
    with open(path, encoding="utf-8") as fh:
        return "@njit" in fh.read()


def stale_cache_files(package_dir: str = _PACKAGE) -> list[str]:
    """Cache files (``.nbi``/``.nbc``) older than their module or one of its kernel
    dependencies (see the module docstring)."""
    sources = glob.glob(os.path.join(package_dir, "**", "*.py"), recursive=True)
    kernels = {f for f in sources if _has_kernels(f)}
    direct = {f: {d for d in imports(f, package_dir) if d in kernels} for f in kernels}

    @functools.cache
    def newest(f: str, _seen: frozenset = frozenset()) -> float:
        t = os.path.getmtime(f)
        for d in direct[f]:
            if d not in _seen:
                t = max(t, newest(d, _seen | {f}))
        return t

    stale = []
    for f in kernels:
        stem = os.path.splitext(os.path.basename(f))[0]
        pattern = os.path.join(os.path.dirname(f), "__pycache__", f"{stem}.*.nb[ic]")
        t_src = newest(f)
        for c in glob.glob(pattern):
            try:
                if os.path.getmtime(c) < t_src:
                    stale.append(c)
            except OSError:  # removed meanwhile by another process
                pass
    return sorted(stale)


_checked = False


def drop_stale_caches() -> None:
    """Remove :func:`stale_cache_files` once per process (numba then recompiles them)."""
    global _checked
    if _checked:
        return
    _checked = True
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    for c in stale_cache_files():
        try:
            os.remove(c)
        except OSError:  # another process removed it first
            pass
