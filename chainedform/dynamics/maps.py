"""The change of coordinates and inputs from the manipulator to the chained form (theory §4).

The maps::

    ξ1 = x − L_CoP      ξ̇1 = ẋ
    ξ2 = tan θ          ξ̇2 = θ̇ sec²θ
    ξ3 = y              ξ̇3 = ẏ
    α1 = u1 sec θ
    α2 = u2 cos²θ − 2 θ̇² tan θ

Both maps are singular at ``θ = ±π/2``; every function here raises :class:`SingularityError`
when ``|θ| > π/2 − margin`` (or θ is not finite) instead of returning inf or NaN.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from chainedform.dynamics.manipulator import NOMINAL_MANIPULATOR, ManipulatorParams
from chainedform.types import Component

__all__ = [
    "THETA_MARGIN",
    "SingularityError",
    "check_theta",
    "chi_to_xi",
    "chi_to_xi_components",
    "u_to_alpha_components",
    "xi_to_chi",
    "alpha_to_u",
    "u_to_alpha",
]

THETA_MARGIN = 1e-3
"""Default distance [rad] that θ must keep from ``±π/2``."""


class SingularityError(ValueError):
    """θ is at (or within the margin of) the singularity ``|θ| = π/2`` of the maps."""


def check_theta(theta: ArrayLike, margin: float = THETA_MARGIN, name: str = "theta") -> None:
    """Raise :class:`SingularityError` unless every ``|θ| ≤ π/2 − margin``.

    Args:
        theta: angle(s) of link 3 [rad].
        margin: required distance from ``±π/2`` [rad].
        name: how the caller calls θ, for the message.
    """
    theta = np.asarray(theta, dtype=float)
    limit = np.pi / 2 - margin
    ok = np.abs(theta) <= limit
    if not np.all(ok):
        bad = float(theta[~ok].flat[0]) if theta.ndim else float(theta)
        raise SingularityError(
            f"{name} = {bad!r} rad is outside the domain of the map χ ↔ ξ: allowed "
            f"|{name}| <= π/2 − margin = {limit:.6g} rad (margin {margin:g} rad from the "
            f"singularity θ = ±π/2)"
        )


def _trig(theta: Any) -> tuple[Callable[[Any], Any], Callable[[Any], Any]]:
    return (np.cos, np.tan) if isinstance(theta, np.ndarray) else (math.cos, math.tan)


def chi_to_xi_components(
    x: Component, y: Component, theta: Component, xd: Component, yd: Component, thetad: Component, L_cop: float
) -> tuple[Any, Any, Any, Any, Any, Any]:
    """Component-wise ``χ → ξ`` (floats or arrays of one shape); θ is assumed in the domain."""
    cos, tan = _trig(theta)
    c = cos(theta)
    return (x - L_cop, tan(theta), y, xd, thetad / (c * c), yd)


def u_to_alpha_components(u1: Component, u2: Component, theta: Component, thetad: Component) -> tuple[Any, Any]:
    """Component-wise ``u → α`` at ``(θ, θ̇)``: ``α1 = u1 sec θ``, ``α2 = u2 cos²θ − 2 θ̇² tan θ``."""
    cos, tan = _trig(theta)
    c = cos(theta)
    return (u1 / c, u2 * c * c - 2.0 * thetad * thetad * tan(theta))


def chi_to_xi(
    chi: ArrayLike, params: ManipulatorParams = NOMINAL_MANIPULATOR, margin: float = THETA_MARGIN
) -> NDArray[np.float64]:
    """Manipulator state ``(x, y, θ, ẋ, ẏ, θ̇)`` → chained-form state ``(ξ, ξ̇)``, shape ``(..., 6)``."""
    chi = np.asarray(chi, dtype=float)
    check_theta(chi[..., 2], margin)
    x, y, theta, xd, yd, thetad = np.moveaxis(chi, -1, 0)
    return np.stack(chi_to_xi_components(x, y, theta, xd, yd, thetad, params.L_cop), axis=-1)


def xi_to_chi(
    xi: ArrayLike, params: ManipulatorParams = NOMINAL_MANIPULATOR, margin: float = THETA_MARGIN
) -> NDArray[np.float64]:
    """Chained-form state ``(ξ, ξ̇)`` → manipulator state ``(x, y, θ, ẋ, ẏ, θ̇)``, shape ``(..., 6)``."""
    xi = np.asarray(xi, dtype=float)
    p1, p2, p3, v1, v2, v3 = np.moveaxis(xi, -1, 0)
    theta = np.arctan(p2)
    check_theta(theta, margin, name="arctan(xi2)")
    return np.stack([p1 + params.L_cop, p3, theta, v1, v3, v2 / (1.0 + p2 * p2)], axis=-1)


def u_to_alpha(u: ArrayLike, chi: ArrayLike, margin: float = THETA_MARGIN) -> NDArray[np.float64]:
    """Chained-form input ``u`` → manipulator input ``α`` at state ``χ``, shape ``(..., 2)``."""
    u = np.asarray(u, dtype=float)
    chi = np.asarray(chi, dtype=float)
    check_theta(chi[..., 2], margin)
    out = u_to_alpha_components(u[..., 0], u[..., 1], chi[..., 2], chi[..., 5])
    return np.stack(np.broadcast_arrays(*out), axis=-1)


def alpha_to_u(alpha: ArrayLike, chi: ArrayLike, margin: float = THETA_MARGIN) -> NDArray[np.float64]:
    """Manipulator input ``α`` → chained-form input ``u`` at state ``χ``, shape ``(..., 2)``."""
    alpha = np.asarray(alpha, dtype=float)
    chi = np.asarray(chi, dtype=float)
    theta, thetad = chi[..., 2], chi[..., 5]
    check_theta(theta, margin)
    cos = np.cos(theta)
    u1 = alpha[..., 0] * cos
    u2 = (alpha[..., 1] + 2.0 * thetad**2 * np.tan(theta)) / cos**2
    return np.stack(np.broadcast_arrays(u1, u2), axis=-1)
