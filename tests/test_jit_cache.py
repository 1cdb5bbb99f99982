"""The numba cache guard: a kernel's cache is dropped when a kernel module it imports is newer."""

import os

from chargedgas import _jit_cache


def _touch(path, t, text=""):
    if text:
        with open(path, "w") as fh:
            fh.write(text)
    elif not os.path.exists(path):
        open(path, "w").close()
    os.utime(path, (t, t))


def test_a_cache_older_than_an_imported_kernel_module_is_stale(tmp_path):
    pkg = tmp_path / "chargedgas"
    (pkg / "sub" / "__pycache__").mkdir(parents=True)
    (pkg / "__pycache__").mkdir()
    _touch(pkg / "__init__.py", 100, "\n")
    _touch(pkg / "sub" / "__init__.py", 100, "\n")
    kernel = "from numba import njit\n@njit\ndef f():\n    return 1\n"
    _touch(pkg / "sub" / "callee.py", 300, kernel)
    # multi-line parenthesised import, then a second import on the next line
    _touch(pkg / "caller.py", 100, "from numba import njit\n"
           "from chargedgas.sub.callee import (\n    f,  # the callee\n)\n"
           "from chargedgas.plain import g\n@njit\ndef h():\n    return f()\n")
    _touch(pkg / "plain.py", 900, "def g():\n    return 2\n")  # no kernels: not a dependency
    _touch(pkg / "other.py", 100, "from numba import njit\n@njit\ndef k():\n    return 3\n")
    old = pkg / "__pycache__" / "caller.h-6.py311.nbi"
    fresh_other = pkg / "__pycache__" / "other.k-2.py311.nbi"
    callee_cache = pkg / "sub" / "__pycache__" / "callee.f-2.py311.nbc"
    _touch(old, 200)            # newer than caller.py, older than the callee it compiled in
    _touch(fresh_other, 200)    # newer than other.py, which imports no kernel
    _touch(callee_cache, 400)   # newer than callee.py
    assert _jit_cache.stale_cache_files(str(pkg)) == [str(old)]
    _touch(old, 500)
    assert _jit_cache.stale_cache_files(str(pkg)) == []


def test_the_package_import_graph_sees_every_kernel_import():
    pkg = _jit_cache._PACKAGE
    deps = {os.path.relpath(d, pkg) for d in _jit_cache.imports(os.path.join(pkg, "engine",
                                                                              "loop.py"), pkg)}
    assert {"engine/calendar.py", "engine/cells.py", "engine/collide.py",
            "engine/flight.py"} <= deps
