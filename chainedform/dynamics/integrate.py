"""Fixed-step integration of a held input (zero-order hold)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["register_one_state", "rk4_components", "rk4_hold", "rk4_hold_one"]

Dynamics = Callable[[float, NDArray[np.float64], ArrayLike, Any], NDArray[np.float64]]
"""``f(t, x, u, params)``: the time derivative of the state ``x`` under the input ``u``."""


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


# f -> (its one-state version on floats, whether a plant's parameters are those of one plant)
_ONE_STATE: dict[Any, tuple[Callable[..., tuple[float, ...]], Callable[[Any], bool]]] = {}


def register_one_state(f: Any, floats: Callable[..., tuple[float, ...]], applies: Callable[[Any], bool]) -> None:
    """Give ``f(t, x, u, params)`` a one-state version ``floats(x, u, params)`` on floats for :func:`rk4_hold_one`.

    ``floats`` must do ``f``'s operations in ``f``'s order (numpy's ufuncs for the transcendental
    ones), so that its entries are ``f``'s, bit for bit; ``applies(params)`` says when it can
    (the parameters of one plant, not of a batch).
    """
    _ONE_STATE[f] = (floats, applies)


def rk4_hold_one(
    f: Dynamics, x: list[float], u: tuple[float, float], dt: float, params: Any, substeps: int = 4
) -> list[float]:
    """:func:`rk4_hold` of one state, on floats when ``f`` has a one-state version (else on arrays).

    The same operations in the same order as the array path (``x + (h/2) k1``, ...,
    ``x + (h/6) (k1 + 2 k2 + 2 k3 + k4)``), so the same numbers, bit for bit, without numpy's cost
    per call on 6 entries: the single env's step under friction (16 right-hand sides).
    """
    one = _ONE_STATE.get(f)
    if one is None or not one[1](params):
        return rk4_hold(f, 0.0, np.array(x), np.array(u), dt, params, substeps).tolist()
    g = one[0]
    h = dt / substeps
    h2, h6 = h / 2, h / 6
    for _ in range(substeps):
        k1 = g(x, u, params)
        k2 = g([a + h2 * b for a, b in zip(x, k1)], u, params)
        k3 = g([a + h2 * b for a, b in zip(x, k2)], u, params)
        k4 = g([a + h * b for a, b in zip(x, k3)], u, params)
        x = [a + h6 * (p + 2 * q + 2 * r + w) for a, p, q, r, w in zip(x, k1, k2, k3, k4)]
    return x


def rk4_components(f: Any, state: Sequence[Any], u1: Any, u2: Any, params: Any, dt: float) -> Sequence[Any]:
    """:func:`~chainedform.dynamics.rk4_hold` of ``f`` on a component-wise state.

    The state is 6 floats (returns a list) or 6 arrays over the batch (returns a tuple of 6
    contiguous arrays).
    """
    if isinstance(state[0], np.ndarray):
        x = np.stack(state, axis=-1)
        u = np.stack(np.broadcast_arrays(u1, u2), axis=-1)
        return tuple(rk4_hold(f, 0.0, x, u, dt, params).T.copy())
    return rk4_hold_one(f, [float(v) for v in state], (float(u1), float(u2)), dt, params)
