"""Compiled loops over a batch (numba), with the numpy code as the fallback.

The chained form's batch plant step (:func:`~chainedform.dynamics.chained.chained_zoh_rows`) runs
as a numba loop over the sub-envs that calls the single env's scalar code, ``chained_zoh``,
compiled: one implementation, the same numbers bit for bit, 2-3x faster than numpy on its rows.
The manipulator's (:func:`~chainedform.dynamics.manipulator.manipulator_zoh` on rows) is one
vectorised loop too, with one ``tan`` per plant from numpy instead of scalar ``cos``/``sin`` at the
four nodes (those made an earlier compiled step slower than numpy's SIMD ones): within rounding of
the numpy step, 1.5-3x faster. The rest of the vector env's step (the actions' clip, the errors,
failure, reward and observation: :mod:`chainedform.envs.transition`) is a few compiled loops
around numpy's ``log``, each simple enough to vectorise (one fused loop over all of it, with its
many memory streams and branches, was 2-3x slower than these).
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

__all__ = ["KERNELS", "jit", "jit_inline", "jit_loop", "kernels", "set_kernels"]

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


def jit_inline(f: Callable[..., Any]) -> Callable[..., Any]:
    """As :func:`jit`, inlined into the kernels that call it (so that their loops vectorise)."""
    if numba is None:  # pragma: no cover
        return f
    return numba.njit(cache=True, inline="always")(f)  # type: ignore[no-any-return]


def jit_loop(f: Callable[..., Any]) -> Callable[..., Any]:
    """As :func:`jit`, without the checks for a zero divisor (``f`` has none), which keep a loop scalar.

    With them (numba's default, Python's ``ZeroDivisionError``), LLVM does not vectorise a loop
    that divides: the manipulator's step runs 3x slower.
    """
    if numba is None:  # pragma: no cover
        return f
    return numba.njit(cache=True, error_model="numpy")(f)  # type: ignore[no-any-return]
