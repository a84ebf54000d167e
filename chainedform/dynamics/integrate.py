"""Fixed-step integration of a held input (zero-order hold)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["rk4_hold"]

Dynamics = Callable[[float, NDArray[np.float64], NDArray[np.float64], Any], NDArray[np.float64]]


def rk4_hold(
    f: Dynamics,
    t: float,
    x: ArrayLike,
    u: ArrayLike,
    dt: float,
    params: Any,
    substeps: int = 4,
) -> NDArray[np.float64]:
    """State after holding ``u`` for ``dt``, by classical RK4 with ``substeps`` equal substeps.

    Args:
        f: dynamics ``f(t, x, u, params)``, batch-capable.
        t: time at the start of the hold [s].
        x: state ``(..., n)``.
        u: held input ``(..., m)``.
        dt: hold time [s].
        params: passed to ``f``.
        substeps: number of RK4 substeps (local error ``O((dt/substeps)⁵)``).

    Returns:
        The state at ``t + dt``.
    """
    x = np.asarray(x, dtype=float)
    h = dt / substeps
    for i in range(substeps):
        ti = t + i * h
        k1 = f(ti, x, u, params)
        k2 = f(ti + h / 2, x + (h / 2) * k1, u, params)
        k3 = f(ti + h / 2, x + (h / 2) * k2, u, params)
        k4 = f(ti + h, x + h * k3, u, params)
        x = x + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
    return x
