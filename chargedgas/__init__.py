"""chargedgas — event-driven simulation of inelastic, equally charged hard spheres.

Units and conventions (used everywhere in the package): diameter d = 1, mass m = 1,
Gaussian units (E_q = q²/d), T = per-component velocity variance, ν = (π/6) n d³.
See docs/theory.md.  Public names are imported lazily, so ``import chargedgas`` is cheap.
"""

from __future__ import annotations

import importlib

from chargedgas._jit_cache import drop_stale_caches as _drop_stale_caches
from chargedgas._version import __version__

# numba caches only see their own file's edits; see chargedgas/_jit_cache.py
_drop_stale_caches()

_LAZY = {
    "State": "chargedgas.state",
    "random_fluid": "chargedgas.state",
    "Simulation": "chargedgas.simulation",
    "RunResult": "chargedgas.simulation",
    "HardSphereEngine": "chargedgas.engine",
    "PairCorrelation": "chargedgas.observables",
    "Ewald": "chargedgas.ewald",
    "EwaldCalculator": "chargedgas.ewald",
    "ChargedDynamics": "chargedgas.dynamics",
    "run_state_point": "chargedgas.statepoint",
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'chargedgas' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
