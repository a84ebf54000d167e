"""The second-order chained form (theory §1) and its exact zero-order-hold step (theory §5).

State ``x = (ξ1, ξ2, ξ3, ξ̇1, ξ̇2, ξ̇3)`` of shape ``(..., 6)``, input ``u = (u1, u2)`` of shape
``(..., 2)``::

    ξ̈1 = u1,   ξ̈2 = u2,   ξ̈3 = ξ2 · u1
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from chainedform.dynamics._batch import StackedRows, nonzero, one_plant
from chainedform.dynamics._kernels import jit, kernels
from chainedform.dynamics.integrate import register_one_state
from chainedform.types import Component

__all__ = ["NOMINAL_CHAINED", "ChainedParams", "chained_f", "chained_zoh", "chained_zoh_rows", "chained_zoh_step"]


@dataclass(frozen=True)
class ChainedParams:
    """Unmodelled effects of a true chained-form plant (all zero for the nominal model).

    A field may also be an array over a batch of plants (shape ``(...)`` of the state's batch),
    as the vector environment uses it.

    Attributes:
        viscous: viscous damping on each velocity, ``ξ̈ -= viscous · ξ̇`` [1/s].
        coulomb: Coulomb friction on each velocity, ``ξ̈ -= coulomb · tanh(ξ̇ / coulomb_speed)``.
        coulomb_speed: velocity scale of the Coulomb smoothing.
        input_gain: multiplicative actuator gain on ``(u1, u2)`` [-], nominal ``(1, 1)``.
    """

    viscous: float = 0.0
    coulomb: float = 0.0
    coulomb_speed: float = 1e-2
    input_gain: tuple[float, float] = (1.0, 1.0)

    @property
    def is_frictionless(self) -> bool:
        """True without damping or friction, so :func:`chained_zoh` (with the gains) is exact."""
        return not nonzero(self.viscous, self.coulomb)


NOMINAL_CHAINED = ChainedParams()


def chained_f(t: float, x: ArrayLike, u: ArrayLike, params: ChainedParams = NOMINAL_CHAINED) -> NDArray[np.float64]:
    """Right-hand side ``ẋ = f(t, x, u)`` of the chained form, batch-capable.

    Args:
        t: time [s] (the system is time-invariant; kept for the ``f(t, x, u, params)`` convention).
        x: state ``(..., 6)``.
        u: input ``(..., 2)``.
        params: unmodelled effects of the true plant; the default is the exact chained form.

    Returns:
        ``ẋ`` of shape ``broadcast(x, u)[..., 6]``.
    """
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    if x.shape == (6,) and u.shape == (2,) and _scalar_plant(params):
        return np.array(_f_floats(x.tolist(), u.tolist(), params))
    return np.stack(np.broadcast_arrays(*_rhs(np.moveaxis(x, -1, 0), np.moveaxis(u, -1, 0), params)), axis=-1)


def _rhs(x: Any, u: Any, params: ChainedParams) -> tuple[Any, ...]:
    """The right-hand side on components: ``x`` 6 and ``u`` 2 floats or arrays (a batch), 6 out.

    The one implementation of the model, for a batch (arrays) and for one state (floats, the single
    env's RK4): numpy's ``tanh`` on both, so that one state's entries are a batch row's, bit for bit.
    """
    _, p2, _, v1, v2, v3 = x
    u1 = u[0] * params.input_gain[0]
    u2 = u[1] * params.input_gain[1]
    a1, a2, a3 = u1, u2, p2 * u1
    b, c = params.viscous, params.coulomb
    if nonzero(b, c):
        cs = params.coulomb_speed
        a1 = a1 - b * v1 - c * np.tanh(v1 / cs)
        a2 = a2 - b * v2 - c * np.tanh(v2 / cs)
        a3 = a3 - b * v3 - c * np.tanh(v3 / cs)
    return v1, v2, v3, a1, a2, a3


def _scalar_plant(params: ChainedParams) -> bool:
    """One plant (no parameter given per plant): what :func:`_f_floats` takes."""
    return one_plant(*params.input_gain, params.viscous, params.coulomb, params.coulomb_speed)


def _f_floats(x: Any, u: Any, params: ChainedParams) -> tuple[float, ...]:
    """:func:`_rhs` of one state as floats (the batch path's stacking dominated the single env's RK4 step)."""
    return tuple(map(float, _rhs(x, u, params)))


register_one_state(chained_f, _f_floats, _scalar_plant)


def chained_zoh(
    p1: Component,
    p2: Component,
    p3: Component,
    v1: Component,
    v2: Component,
    v3: Component,
    u1: Component,
    u2: Component,
    dt: Component,
) -> tuple[Any, Any, Any, Any, Any, Any]:
    """Exact state after holding ``(u1, u2)`` for ``dt``, component-wise (theory §5).

    Pure arithmetic, so the components may be Python floats (the single env's fast path) or
    arrays of one batch shape (the vector env). Under a held input ``ξ1``, ``ξ2`` are quadratics
    in time and ``ξ3`` is a quartic::

        ξ2(τ)  = ξ2 + ξ̇2 τ + u2 τ²/2
        ξ̇3(τ) = ξ̇3 + u1 (ξ2 τ + ξ̇2 τ²/2 + u2 τ³/6)
        ξ3(τ)  = ξ3 + ξ̇3 τ + u1 (ξ2 τ²/2 + ξ̇2 τ³/6 + u2 τ⁴/24)

    Returns:
        ``(ξ1, ξ2, ξ3, ξ̇1, ξ̇2, ξ̇3)`` at ``t + dt``.
    """
    dt2 = dt * dt
    dt3 = dt2 * dt
    return (
        p1 + v1 * dt + u1 * dt2 / 2,
        p2 + v2 * dt + u2 * dt2 / 2,
        p3 + v3 * dt + u1 * (p2 * dt2 / 2 + v2 * dt3 / 6 + u2 * dt3 * dt / 24),
        v1 + u1 * dt,
        v2 + u2 * dt,
        v3 + u1 * (p2 * dt + v2 * dt2 / 2 + u2 * dt3 / 6),
    )


_chained_zoh_compiled = jit(chained_zoh)


@jit
def _zoh_rows_kernel(x: Any, u1: Any, u2: Any, dt: float, out: Any) -> None:  # pragma: no cover  (compiled)
    for i in range(x.shape[1]):
        r = _chained_zoh_compiled(x[0, i], x[1, i], x[2, i], x[3, i], x[4, i], x[5, i], u1[i], u2[i], dt)
        for j in range(6):
            out[j, i] = r[j]


def chained_zoh_rows(x: NDArray[np.float64], u1: NDArray[np.float64], u2: NDArray[np.float64], dt: float) -> Any:
    """:func:`chained_zoh` over a batch: the state ``(6, N)``, inputs ``(N,)``; returns the rows of a ``(6, N)``.

    With the numba kernels (:mod:`chainedform.dynamics._kernels`), :func:`chained_zoh` compiled, in
    a loop over the plants (the same operations, the same numbers); else numpy on the rows.
    """
    if kernels() == "numba" and x.ndim == 2 and x.dtype == np.float64 and np.ndim(dt) == 0:
        out = np.empty(x.shape)
        u1, u2 = np.broadcast_to(u1, x.shape[1:]), np.broadcast_to(u2, x.shape[1:])
        _zoh_rows_kernel(x, np.asarray(u1, dtype=np.float64), np.asarray(u2, dtype=np.float64), float(dt), out)
        return StackedRows(out, list(out))
    p1, p2, p3, v1, v2, v3 = x
    return chained_zoh(p1, p2, p3, v1, v2, v3, u1, u2, dt)


def chained_zoh_step(x: ArrayLike, u: ArrayLike, dt: float | ArrayLike) -> NDArray[np.float64]:
    """Exact state after holding a constant ``u`` for ``dt`` (array form of :func:`chained_zoh`).

    Args:
        x: state ``(..., 6)``.
        u: held input ``(..., 2)``.
        dt: hold time [s], scalar or broadcastable to the batch.

    Returns:
        The state at ``t + dt``, shape ``(..., 6)``.
    """
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    p1, p2, p3, v1, v2, v3 = np.moveaxis(x, -1, 0)
    u1, u2 = np.moveaxis(u, -1, 0)
    out = chained_zoh(p1, p2, p3, v1, v2, v3, u1, u2, np.asarray(dt, dtype=float))
    return np.stack(np.broadcast_arrays(*out), axis=-1)
