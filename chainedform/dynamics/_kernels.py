"""Compiled loops over a batch (numba), with the numpy code as the fallback.

The chained form's batch plant step (:func:`~chainedform.dynamics.chained.chained_zoh_rows`) runs
as a numba loop over the sub-envs that calls the single env's scalar code, ``chained_zoh``,
compiled: one implementation, the same numbers bit for bit, 2-3x faster than numpy on its rows.
(A compiled manipulator step and a compiled observation were tried and were slower than numpy:
scalar ``cos``/``sin``/``log`` against numpy's SIMD ones, and too many memory streams per loop.)
Numba is optional (``pip install chainedform[fast]``); without it, with the environment variable
``CHAINEDFORM_KERNELS=numpy`` (read at import), or after ``set_kernels("numpy")``, numpy runs.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

try:  # optional: the numpy path is complete without it
    import numba
except ImportError:  # pragma: no cover
    numba = None

__all__ = ["KERNELS", "jit", "kernels", "set_kernels"]

KERNELS = ("numba", "numpy")
"""The paths :func:`set_kernels` takes."""

_state = {"kernels": "numba" if numba is not None and os.environ.get("CHAINEDFORM_KERNELS") != "numpy" else "numpy"}


def kernels() -> str:
    """The batch path in use: ``"numba"`` or ``"numpy"``."""
    return _state["kernels"]


def set_kernels(name: str) -> str:
    """Select the batch path (``"numba"`` needs numba installed); returns the previous one."""
    if name not in KERNELS:
        raise ValueError(f"kernels must be one of {', '.join(KERNELS)}, got {name!r}")
    if name == "numba" and numba is None:
        raise ValueError("kernels='numba' needs numba installed (pip install numba)")
    previous = _state["kernels"]
    _state["kernels"] = name
    return previous


def jit(f: Callable[..., Any]) -> Callable[..., Any]:
    """``numba.njit(cache=True)`` of ``f``, compiled on its first call; ``f`` itself without numba."""
    if numba is None:  # pragma: no cover
        return f
    return numba.njit(cache=True)(f)  # type: ignore[no-any-return]
