"""The chained form's true plant under a perturbation: its parameters, held-input step and measurement.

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
from numpy.typing import NDArray

from chainedform.dynamics.chained import ChainedParams, chained_f, chained_zoh, chained_zoh_rows
from chainedform.dynamics.integrate import rk4_components

if TYPE_CHECKING:
    from chainedform.scenarios import Perturbation

__all__ = ["compensate", "identity", "identity_components", "make_plant", "measure", "plant_step", "true_start"]


def make_plant(p: Perturbation, params: ChainedParams) -> ChainedParams:
    """The true plant: damping and friction of ``p``, input gains ``g (1 + ρ)``."""
    g = p.input_gain
    return replace(
        params,
        viscous=p.viscous,
        coulomb=p.coulomb,
        input_gain=(g[0] * (1 + p.model_error), g[1] * (1 + p.model_error)),
    )


def plant_step(
    state: Sequence[Any], u1: Any, u2: Any, plant: ChainedParams, frictionless: bool, dt: float
) -> Sequence[Any]:
    """Exact under the hold when frictionless (:func:`chained_zoh`), RK4 otherwise."""
    if frictionless:
        if isinstance(state, np.ndarray):  # a batch (6, N): one loop over it
            return chained_zoh_rows(state, plant.input_gain[0] * u1, plant.input_gain[1] * u2, dt)
        p1, p2, p3, v1, v2, v3 = state
        return chained_zoh(p1, p2, p3, v1, v2, v3, plant.input_gain[0] * u1, plant.input_gain[1] * u2, dt)
    return rk4_components(chained_f, state, u1, u2, plant, dt)


def true_start(start: Sequence[Any], p: Perturbation, plant: ChainedParams) -> list[Any]:
    """``ξ(0)``: ``ξ2 = tan((1 + ε) arctan ξ2_0)`` (the θ error), plus the start offset, at rest."""
    batch = isinstance(p.theta_error, np.ndarray)
    xi2 = np.tan((1 + p.theta_error) * np.arctan(start[1]))  # numpy's on floats too: the batch's numbers
    xi2 = xi2 if batch else float(xi2)
    o = p.start_offset
    zero = np.zeros_like(xi2) if batch else 0.0
    return [start[0] + o[0], xi2 + o[1], start[2] + o[2], zero, zero, zero]


def measure(state: Sequence[Any], plant: ChainedParams) -> Sequence[Any]:
    """The chained form is measured as it is."""
    return state


def compensate(b1: float, b2: float, x: Sequence[float], plant: ChainedParams) -> tuple[float, float]:
    """The ``u`` that gives the true plant the nominal ``β``: gains divided out, friction on ``ξ1, ξ2`` cancelled."""
    g1, g2 = plant.input_gain
    b, c, cs = plant.viscous, plant.coulomb, plant.coulomb_speed
    v1, v2 = x[3], x[4]
    return (b1 + b * v1 + c * math.tanh(v1 / cs)) / g1, (b2 + b * v2 + c * math.tanh(v2 / cs)) / g2


def identity(x: Any, params: Any = None) -> NDArray[np.float64]:
    """The state as a float array: the chained form is its own chained form (``to_chained``, ``from_chained``)."""
    return np.asarray(x, dtype=np.float64)


def identity_components(*state_and_params: Any) -> tuple[Any, ...]:
    """The 6 state components as they are (``chained_components``; the parameters after them ignored)."""
    return state_and_params[:6]
