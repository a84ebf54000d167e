"""The manipulator's true plant under a perturbation: its parameters, held-input step, measurement and inverse.

The hooks of :class:`~chainedform.systems.Plant` that the episode transition calls
(:mod:`chainedform.envs.transition`). Component-wise: each state component is a Python float (one
env) or an array over the sub-envs of a batch.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from chainedform.dynamics._batch import nonzero
from chainedform.dynamics.integrate import rk4_components
from chainedform.dynamics.manipulator import ManipulatorParams, manipulator_f, manipulator_zoh, manipulator_zoh_one
from chainedform.dynamics.maps import chi_to_xi_components

if TYPE_CHECKING:
    from chainedform.scenarios import Perturbation

__all__ = ["chained_components", "compensate", "make_plant", "measure", "plant_step", "to_true", "true_start"]


def make_plant(p: Perturbation, params: ManipulatorParams) -> ManipulatorParams:
    """The true link: ``L_CoP`` scaled by ``1 + ρ``, with damping, friction and gains.

    The CoP offset ``δ = L_model − L_true`` enters as the centripetal term, and
    ``θ̈ = (L_model / L_true) α2``.
    """
    r = 1 + p.model_error
    true = replace(params, d3=params.d3 * r, I3=params.I3 * r * r)  # L_CoP scales by r
    g = p.input_gain
    return replace(
        true,
        viscous=(p.viscous, p.viscous),
        coulomb=(p.coulomb, p.coulomb),
        input_gain=(g[0], g[1] * params.L_cop / true.L_cop),
        centripetal=params.L_cop - true.L_cop,
    )


def plant_step(
    state: Sequence[Any], u1: Any, u2: Any, plant: ManipulatorParams, frictionless: bool, dt: float
) -> Sequence[Any]:
    """Exact under the hold when frictionless (:func:`manipulator_zoh`), RK4 otherwise."""
    if frictionless:
        g = plant.input_gain
        x, y, theta, xd, yd, thetad = state
        if isinstance(state, np.ndarray):  # a batch (6, N)
            return manipulator_zoh(x, y, theta, xd, yd, thetad, g[0] * u1, g[1] * u2, dt, centripetal=plant.centripetal)
        return manipulator_zoh_one(x, y, theta, xd, yd, thetad, g[0] * u1, g[1] * u2, dt, plant.centripetal)
    return rk4_components(manipulator_f, state, u1, u2, plant, dt)


def _cos_sin(th: Any) -> tuple[Any, Any]:
    """Numpy's ``cos θ``, ``sin θ`` (floats for a float): one env's numbers are those of a batch's sub-env."""
    if isinstance(th, np.ndarray):
        return np.cos(th), np.sin(th)
    return float(np.cos(th)), float(np.sin(th))


def measure(state: Sequence[Any], plant: ManipulatorParams) -> Sequence[Any]:
    """What the arm measures: the model's CoP, ``δ`` along link 3 from the true one."""
    d = plant.centripetal
    if not nonzero(d):
        return state
    x, y, th, xd, yd, thd = state
    c, s = _cos_sin(th)
    return (x + d * c, y + d * s, th, xd - d * s * thd, yd + d * c * thd, thd)


def to_true(m: Sequence[Any], plant: ManipulatorParams) -> Sequence[Any]:
    """The true CoP's state of the measured one (the inverse of :func:`measure`)."""
    d = plant.centripetal
    if not nonzero(d):
        return m
    x, y, th, xd, yd, thd = m
    c, s = _cos_sin(th)
    return (x - d * c, y - d * s, th, xd + d * s * thd, yd - d * c * thd, thd)


def compensate(b1: float, b2: float, x: Sequence[float], plant: ManipulatorParams) -> tuple[float, float]:
    """The ``α`` that gives the true link the nominal model's ``β`` at its true CoP state ``x`` (floats).

    The true CoP gets ``g1 α1 + δ θ̇²`` along the link and ``θ̈ = g2 α2`` (``g2`` with the CoP's
    factor), less the friction: ``α1 = (β1 − δ θ̇² + e_θ · f(v)) / g1``, ``α2 = (β2 + f_θ(θ̇)) / g2``.
    The friction across the link is out of the input's reach (the feedback sees it).
    """
    _, _, th, xd, yd, w = x
    g1, g2 = plant.input_gain
    (bl, ba), (fl, fa), cs = plant.viscous, plant.coulomb, plant.coulomb_speed
    along = math.cos(th) * (bl * xd + fl * math.tanh(xd / cs)) + math.sin(th) * (bl * yd + fl * math.tanh(yd / cs))
    return (b1 - plant.centripetal * w * w + along) / g1, (b2 + ba * w + fa * math.tanh(w / cs)) / g2


def true_start(start: Sequence[Any], p: Perturbation, plant: ManipulatorParams) -> list[Any]:
    """``χ(0)``: ``θ0 (1 + ε)`` plus the start offset, the true CoP ``δ`` behind the measured one."""
    o = p.start_offset
    th = start[2] * (1 + p.theta_error) + o[2]
    d = plant.centripetal
    zero = np.zeros_like(th) if isinstance(th, np.ndarray) else 0.0
    c, s = _cos_sin(th)
    return [start[0] + o[0] - d * c, start[1] + o[1] - d * s, th, zero, zero, zero]


def chained_components(x: Any, y: Any, th: Any, xd: Any, yd: Any, thd: Any, params: ManipulatorParams) -> Any:
    """The chained-form state ``ξ`` of the components of ``χ`` (:func:`~chainedform.dynamics.chi_to_xi_components`)."""
    return chi_to_xi_components(x, y, th, xd, yd, thd, params.L_cop)
