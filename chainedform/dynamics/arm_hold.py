"""The arm's nominal model in ``χ`` under a held torque, closed form (no MuJoCo): what ``tvlqr`` linearises.

The step is :func:`~chainedform.dynamics.arm3link.arm_step_chi` (RK4 substeps of the closed-form
dynamics) with central-difference Jacobians, and the maps of the arm's CoP pose to the chained form.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from chainedform.dynamics.arm3link import (
    NOMINAL_ARM,
    ArmParams,
    arm_f,
    arm_step_chi,
    arm_step_components,
    forward_kinematics_components,
    inverse_kinematics,
    inverse_kinematics_components,
)
from chainedform.dynamics.held_input import HeldInputModel
from chainedform.dynamics.maps import chi_to_xi, chi_to_xi_components, xi_to_chi
from chainedform.types import Component

__all__ = ["ARM_HOLD", "arm_chi_to_xi_components", "arm_f_chi", "arm_from_chained", "arm_hold", "arm_to_chained"]


def _hold_step(params: ArmParams, x: ArrayLike, u: ArrayLike, dt: float) -> NDArray[np.float64]:
    return arm_step_chi(x, u, dt, params)


def _hold_components(params: ArmParams, *args: float) -> tuple[float, ...]:
    qs = inverse_kinematics_components(args[:6], params)
    q1, q2, q3, qd1, qd2, qd3 = arm_step_components(qs, args[6], args[7], args[8], params)
    return forward_kinematics_components(q1, q2, q3, qd1, qd2, qd3, params)


def _hold_jacobian(params: ArmParams, x: ArrayLike, u: ArrayLike, dt: float) -> NDArray[np.float64]:
    x = np.asarray(x, dtype=float)
    z = np.concatenate([x, np.broadcast_to(np.asarray(u, dtype=float), x.shape[:-1] + (2,))], axis=-1)
    h = 1e-6 * (1.0 + np.abs(z))  # (..., 8)
    E = np.eye(8)
    both = np.concatenate([z[..., None, :] + E * h[..., None, :], z[..., None, :] - E * h[..., None, :]], -2)
    out = arm_step_chi(both[..., :6], both[..., 6:], dt, params)  # (..., 16, 6)
    d = (out[..., :8, :] - out[..., 8:, :]) / (2 * h[..., :, None])  # (..., 8 inputs, 6 outputs)
    return np.swapaxes(d, -1, -2)


@functools.lru_cache(maxsize=16)
def arm_hold(params: ArmParams) -> HeldInputModel:
    """The arm ``params`` under a held torque, in χ coordinates, with central-difference Jacobians.

    The step is :func:`~chainedform.dynamics.arm3link.arm_step_chi` (RK4 substeps of the closed-form
    dynamics), on floats :func:`~chainedform.dynamics.arm3link.arm_step_components`; the Jacobian
    ``[∂F/∂x | ∂F/∂u]`` ``(..., 6, 8)`` by central differences of relative step 1e-6. Module-level
    functions with ``params`` bound, so that an env holding it pickles.
    """
    bind = functools.partial
    return HeldInputModel(bind(_hold_step, params), bind(_hold_components, params), bind(_hold_jacobian, params))


ARM_HOLD = arm_hold(NOMINAL_ARM)
"""The nominal arm (:data:`~chainedform.dynamics.arm3link.NOMINAL_ARM`) under a held torque (:func:`arm_hold`)."""


def arm_f_chi(t: float, x: ArrayLike, u: ArrayLike, params: ArmParams = NOMINAL_ARM) -> NDArray[np.float64]:
    """``χ̇`` ``(..., 6)`` of the frictionless arm under torques ``u``.

    The joint accelerations, then ``p̈ = Σ_k r_k (φ̈_k e⊥(φ_k) − φ̇_k² e(φ_k))`` (``r = (l1, l2, L_CoP)``)
    and ``θ̈ = φ̈3``.
    """
    qs = inverse_kinematics(x, params)
    qdd = arm_f(t, qs, u, params)[..., 3:]
    phi = np.cumsum(qs[..., :3], axis=-1)
    w = np.cumsum(qs[..., 3:], axis=-1)
    a = np.cumsum(qdd, axis=-1)
    r = np.array([params.l1, params.l2, params.L_cop])
    c, s = np.cos(phi), np.sin(phi)
    xdd = (r * (-a * s - w * w * c)).sum(axis=-1)
    ydd = (r * (a * c - w * w * s)).sum(axis=-1)
    return np.concatenate([np.asarray(x, dtype=float)[..., 3:], np.stack([xdd, ydd, a[..., 2]], axis=-1)], axis=-1)


def arm_to_chained(x: ArrayLike, params: ArmParams) -> NDArray[np.float64]:
    """``χ`` ``(..., 6)`` of link 3's CoP to the chained form's ``ξ``."""
    return chi_to_xi(x, params.link3)


def arm_from_chained(xi: ArrayLike, params: ArmParams) -> NDArray[np.float64]:
    """``ξ`` ``(..., 6)`` back to link 3's CoP pose ``χ``."""
    return xi_to_chi(xi, params.link3)


def arm_chi_to_xi_components(
    x: Component, y: Component, th: Component, xd: Component, yd: Component, thd: Component, params: ArmParams
) -> Any:
    """:func:`arm_to_chained` on components (floats or arrays)."""
    return chi_to_xi_components(x, y, th, xd, yd, thd, params.L_cop)
