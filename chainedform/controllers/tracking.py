"""PD trajectory tracking of the active coordinate (theory §3)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from chainedform import _validation as check
from chainedform.controllers.planner import ACTIVE, INPUT_OF_STEP, N_STEPS
from chainedform.types import Component

__all__ = ["PDGains", "pd", "pd_input"]


@dataclass(frozen=True)
class PDGains:
    """Gains of the PD tracking law; both must be > 0 for ``ë + k_d ė + k_p e = 0`` to be stable.

    Attributes:
        kp: proportional gain [1/s²].
        kd: derivative gain [1/s].
    """

    kp: float = 1.0
    kd: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "kp", check.positive("kp", self.kp))
        object.__setattr__(self, "kd", check.positive("kd", self.kd))


def pd(q_ref: Component, e: Component, e_dot: Component, gains: PDGains) -> Any:
    """The PD law on one coordinate, ``q = q_ref + k_p e + k_d ė`` (floats or arrays).

    Args:
        q_ref: feedforward (the reference sinusoid).
        e: position error, reference minus state.
        e_dot: velocity error, reference minus state.
        gains: the PD gains.
    """
    return q_ref + gains.kp * e + gains.kd * e_dot


_ACTIVE6 = np.append(np.asarray(ACTIVE), 0)
_INPUT6 = np.append(np.asarray(INPUT_OF_STEP), 0)


def pd_input(
    q_ref: ArrayLike,
    xi_ref: ArrayLike,
    xi_dot_ref: ArrayLike,
    x: ArrayLike,
    step: ArrayLike,
    gains: PDGains,
) -> NDArray[np.float64]:
    """The chained-form input of the PD law on the step's active coordinate ``i``.

    The law::

        q_i = q_ref,i + k_p (ξ_ref,i − ξ_i) + k_d (ξ̇_ref,i − ξ̇_i)

    with ``u1 = q_i`` in steps 2 (``i = 3``, not divided by ξ2) and 4 (``i = 1``), ``u2 = q_2``
    in steps 1, 3, 5, the other input zero, and ``u = 0`` once the motion is over (step 6).

    Args:
        q_ref: reference sinusoid of each coordinate ``(..., 3)``.
        xi_ref: reference positions ``(..., 3)``.
        xi_dot_ref: reference velocities ``(..., 3)``.
        x: state ``(ξ, ξ̇)`` ``(..., 6)``.
        step: plan step 1..6, broadcastable to the batch.
        gains: the PD gains.

    Returns:
        ``u`` of shape ``(..., 2)``.
    """
    x = np.asarray(x, dtype=float)
    k = np.asarray(step) - 1
    if x.ndim == 1 and k.ndim == 0 and np.ndim(q_ref) == np.ndim(xi_ref) == np.ndim(xi_dot_ref) == 1:
        # one state (an ODE's right-hand side): the same operations on floats, without the broadcasting
        u = np.zeros(2)
        s = int(k)
        if s < N_STEPS:
            i = int(_ACTIVE6[s])
            qr, xr, vr = np.asarray(q_ref), np.asarray(xi_ref), np.asarray(xi_dot_ref)
            u[_INPUT6[s]] = pd(float(qr[i]), float(xr[i]) - float(x[i]), float(vr[i]) - float(x[i + 3]), gains)
        return u
    i = _ACTIVE6[k]
    shape = np.broadcast_shapes(np.shape(x)[:-1], np.shape(q_ref)[:-1], np.shape(k))

    def pick(a: ArrayLike, offset: int = 0) -> NDArray[np.float64]:
        a = np.broadcast_to(np.asarray(a, dtype=float), shape + np.shape(a)[-1:])
        return np.take_along_axis(a, np.broadcast_to(i + offset, shape)[..., None], axis=-1)[..., 0]

    q = pd(pick(q_ref), pick(xi_ref) - pick(x), pick(xi_dot_ref) - pick(x, 3), gains)
    q = np.where(k < N_STEPS, q, 0.0)
    which = np.broadcast_to(_INPUT6[k], shape)
    return np.stack([np.where(which == 0, q, 0.0), np.where(which == 1, q, 0.0)], axis=-1)
