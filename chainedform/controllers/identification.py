"""Online identification of a plant's structured errors: recursive least squares with forgetting (theory §8).

The one-step residual of the nominal exact held step, ``r_k = x_{k+1} − F_nom(x_k, u_k)``, is (to
first order in the sample) linear in a small parameter vector ``φ``: ``r_k ≈ Φ(x_k, u_k) φ``. Its
velocity rows are regressed on:

* the manipulator, measured at the model's CoP (what its env measures), ``φ = (γ1, γ2, η, b, c)``:
  input-gain errors ``g1 = 1 + γ1`` on ``α1`` and ``g2' = 1 + γ2`` on ``θ̈`` (the true link's gain
  with the CoP's factor), ``η = δ g2'`` the CoP offset ``δ = L_model − L_true`` times it, viscous
  damping ``b`` and Coulomb friction ``c`` on every velocity. At the measured point the true
  link's acceleration is exactly ``g1 α1 e_θ + δ θ̈ e_θ⊥`` (the centripetal terms of the true CoP
  and of the offset cancel), so per sample, with the nominal model's ``∫ e_θ ds`` over it::

      Δẋ − Δẋ_nom = γ1 α1 ∫cos θ − η α2 ∫sin θ − b ẋ dt − c tanh(ẋ/v_c) dt
      Δẏ − Δẏ_nom = γ1 α1 ∫sin θ + η α2 ∫cos θ − b ẏ dt − c tanh(ẏ/v_c) dt
      Δθ̇ − Δθ̇_nom = γ2 α2 dt − b θ̇ dt − c tanh(θ̇/v_c) dt

  (the mismatch ``ρ = −δ / L_CoP``, the true gain ``g2 = g2' (1 + ρ)``);
* the chained form, ``φ = (γ1, γ2, 0, b, c)``: ``Δξ̇_i − Δξ̇_i,nom = γ_i u_i dt − b ξ̇_i dt − c tanh(ξ̇_i/v_c) dt``
  for ``i = 1, 2`` and ``γ1 ξ2 u1 dt − …`` for ``ξ3`` (the mismatch is the gains there).

The law, each row scaled by the assumed residual noise ``σ`` so that ``P`` is the covariance of
``φ̂`` (for ``λ = 1``)::

    K = P Φᵀ (λ I + Φ P Φᵀ)⁻¹,   φ ← φ + K (r − Φ φ),   P ← (P − K Φ P) / λ

Excitation: a sample without input or motion has ``Φ ≈ 0`` and leaves ``φ̂, P`` as they were
(``K → 0``); a parameter is known once its variance ``P_ii`` has shrunk. Batch-capable: leading
axis ``n`` (one estimate per sub-env). Pure numpy.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from chainedform.dynamics.chained import chained_zoh_step
from chainedform.dynamics.manipulator import GL_NODES, GL_WEIGHTS, manipulator_zoh_step

__all__ = [
    "N_PARAMS",
    "PARAMETERS",
    "REGRESSORS",
    "RLSSettings",
    "check_rls_settings",
    "regressor",
    "rls_update",
]

PARAMETERS = ("gamma1", "gamma2", "eta", "viscous", "coulomb")
"""The names of ``φ``'s entries, in order."""
N_PARAMS = len(PARAMETERS)


@dataclass(frozen=True)
class RLSSettings:
    """The identifier's settings.

    ``forgetting`` and ``margin`` were chosen on validation episodes (seeds 5000 + j) of eight
    scenarios over the grid ``λ ∈ {0.99, 0.995, 0.999, 1}`` × ``μ ∈ {2, 4, 10}``
    (``experiments/tune_adaptive.py``, ``results/reference/tune_adaptive/tune_adaptive.json``): every
    ``μ = 2`` made ``delay`` 18-35x worse than ``tvlqr`` (a fit that predicts a delayed plant a little
    better than the nominal model, used); ``μ ≥ 4`` never worse; among those ``λ = 0.99, μ = 4`` scores
    best (0.033, the geometric mean of the ratios to ``tvlqr``; ``λ = 1``: 0.047): forgetting the first
    samples' estimate, fitted before every parameter was excited, takes ``mismatch`` from 4.7e-6 to
    1.9e-7 of ``tvlqr``'s error. ``noise`` is the residual's standard deviation on ``noisy``
    (measurement noise 1e-3 on two velocities, actuator noise 0.15 m/s² over 0.01 s: about 2e-3),
    ``prior`` a parameter of order 1.

    Attributes:
        forgetting: ``λ`` in ``(0, 1]``: past samples weigh ``λ^age`` (``1 / (1 − λ)`` samples of memory).
        noise: ``σ`` > 0, the assumed standard deviation of a residual row (m/s, rad/s).
        prior: ``p0`` > 0, the prior variance of each parameter (``P_0 = p0 I``).
        margin: ``μ ≥ 1``: the identified model replaces the nominal one when its one-step prediction
            error (forgotten as the estimate is) is below the nominal model's divided by this.
    """

    forgetting: float = 0.99
    noise: float = 2e-3
    prior: float = 1.0
    margin: float = 4.0


def check_rls_settings(**settings: Any) -> RLSSettings:
    """The settings validated: each finite and positive, ``forgetting ≤ 1``, ``margin ≥ 1``.

    Raises:
        ValueError: one line naming the setting, its value and the allowed range.
    """
    allowed = {
        "forgetting": ("in (0, 1]", lambda v: 0 < v <= 1),
        "noise": ("a finite number > 0", lambda v: 0 < v < math.inf),
        "prior": ("a finite number > 0", lambda v: 0 < v < math.inf),
        "margin": ("a finite number >= 1", lambda v: 1 <= v < math.inf),
    }
    values = {}
    for name, value in settings.items():
        if name not in allowed:
            raise ValueError(f"unknown identifier setting {name!r}: allowed {', '.join(allowed)}")
        what, ok = allowed[name]
        try:
            v = float(value)
        except (TypeError, ValueError):
            v = math.nan
        if not ok(v):
            raise ValueError(f"identifier setting {name} must be {what}, got {value!r}")
        values[name] = v
    return RLSSettings(**values)


def _manipulator_regressor(
    x: NDArray[np.float64], u: NDArray[np.float64], dt: float, coulomb_speed: float
) -> NDArray[np.float64]:
    """``Φ`` ``(n, 3, 5)`` of the manipulator's velocity rows at ``x`` ``(n, 6)`` (measured), ``u`` ``(n, 2)``."""
    n = x.shape[0]
    a1, a2 = u[:, 0], u[:, 1]
    h = np.asarray(GL_NODES) * dt  # the nominal angle at the quadrature nodes, as the step's
    th = x[:, 2, None] + x[:, 5, None] * h + 0.5 * a2[:, None] * h * h
    w = np.asarray(GL_WEIGHTS) * dt
    C, S = np.cos(th) @ w, np.sin(th) @ w  # ∫ cos θ, ∫ sin θ over the sample
    Phi = np.zeros((n, 3, N_PARAMS))
    Phi[:, 0, 0], Phi[:, 1, 0] = a1 * C, a1 * S
    Phi[:, 2, 1] = a2 * dt
    Phi[:, 0, 2], Phi[:, 1, 2] = -a2 * S, a2 * C
    # the nominal velocity at the nodes (its acceleration α1 e_θ by the midpoint of [0, h], α2): the
    # friction's integral over the sample along the nominal motion, not at its start only (that would
    # leave a bias of b dt / 2 on the gains: the friction of the velocity the input adds)
    mid = x[:, 2, None] + 0.5 * x[:, 5, None] * h + 0.125 * a2[:, None] * h * h
    v = np.stack(
        [
            x[:, 3, None] + a1[:, None] * np.cos(mid) * h,
            x[:, 4, None] + a1[:, None] * np.sin(mid) * h,
            x[:, 5, None] + a2[:, None] * h,
        ],
        axis=1,
    )  # (n, 3, nodes)
    Phi[:, :, 3], Phi[:, :, 4] = _friction_columns(v, w, coulomb_speed)
    return Phi


def _friction_columns(
    v: NDArray[np.float64], w: NDArray[np.float64], coulomb_speed: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(−∫ v, −∫ tanh(v / v_c))`` over the sample: ``v`` ``(n, 3, nodes)`` at the nodes, ``w`` their weights."""
    return -(v @ w), -(np.tanh(v / coulomb_speed) @ w)


def _chained_regressor(
    x: NDArray[np.float64], u: NDArray[np.float64], dt: float, coulomb_speed: float
) -> NDArray[np.float64]:
    """``Φ`` ``(n, 3, 5)`` of the chained form's velocity rows."""
    Phi = np.zeros((x.shape[0], 3, N_PARAMS))
    Phi[:, 0, 0] = u[:, 0] * dt
    Phi[:, 1, 1] = u[:, 1] * dt
    Phi[:, 2, 0] = x[:, 1] * u[:, 0] * dt  # ξ̈3 = ξ2 g1 u1
    h = np.asarray(GL_NODES) * dt
    u1, u2 = u[:, 0, None], u[:, 1, None]
    v = np.stack(
        [
            x[:, 3, None] + u1 * h,
            x[:, 4, None] + u2 * h,
            x[:, 5, None] + u1 * (x[:, 1, None] + 0.5 * x[:, 4, None] * h) * h,
        ],
        axis=1,
    )  # the nominal velocities at the nodes (ξ̈3 = ξ2 u1 by the midpoint of [0, h])
    Phi[:, :, 3], Phi[:, :, 4] = _friction_columns(v, np.asarray(GL_WEIGHTS) * dt, coulomb_speed)
    return Phi


def _manipulator_fields(phi: NDArray[np.float64], params: Any) -> dict[str, Any]:
    """The perturbation's fields of ``φ̂`` (5,) on the manipulator: ``ρ = −η / (g2' L_CoP)``, ``g2 = g2' (1 + ρ)``."""
    g1, g2p = 1.0 + phi[0], 1.0 + phi[1]
    rho = -phi[2] / (g2p * params.L_cop)
    return {"model_error": rho, "input_gain": (g1, g2p * (1.0 + rho)), "viscous": phi[3], "coulomb": phi[4]}


def _chained_fields(phi: NDArray[np.float64], params: Any) -> dict[str, Any]:
    """The perturbation's fields of ``φ̂`` on the chained form (its mismatch is in the gains)."""
    return {"input_gain": (1.0 + phi[0], 1.0 + phi[1]), "viscous": phi[3], "coulomb": phi[4]}


REGRESSORS: dict[Callable[..., Any], tuple[Callable[..., NDArray[np.float64]], Callable[..., dict[str, Any]]]] = {
    manipulator_zoh_step: (_manipulator_regressor, _manipulator_fields),
    chained_zoh_step: (_chained_regressor, _chained_fields),
}
"""By the system's nominal step (as :data:`~chainedform.controllers.tvlqr.HELD_INPUT_MODELS`): the
regressor ``(x (n, 6), u (n, 2), dt, v_c) -> Φ (n, 3, 5)`` and the map ``(φ̂, params) -> fields`` of
the perturbation that names the identified plant."""


def regressor(
    step: Callable[..., Any],
) -> tuple[Callable[..., NDArray[np.float64]], Callable[..., dict[str, Any]]]:
    """The regressor and the map to a perturbation of the system whose nominal step is ``step``.

    Raises:
        ValueError: none is known for it.
    """
    try:
        return REGRESSORS[step]
    except (KeyError, TypeError):
        raise ValueError(f"no identification regressor for the nominal step {step!r}") from None


def rls_update(
    phi: NDArray[np.float64],
    P: NDArray[np.float64],
    Phi: NDArray[np.float64],
    r: NDArray[np.float64],
    forgetting: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """One recursive-least-squares step with forgetting, for rows ``(n, ...)``.

    Args:
        phi: ``φ̂`` ``(n, p)``.
        P: its covariance ``(n, p, p)`` (in the units of the rows' noise).
        Phi: ``Φ`` ``(n, m, p)``, rows scaled by the noise.
        r: the residuals ``(n, m)``, scaled alike.
        forgetting: ``λ`` in ``(0, 1]``.

    Returns:
        ``(φ̂, P, e)``: the new estimate and covariance and the a-priori error ``e = r − Φ φ̂`` ``(n, m)``.
    """
    e = r - np.einsum("nmp,np->nm", Phi, phi)
    PPt = P @ np.swapaxes(Phi, -1, -2)  # (n, p, m)
    S = forgetting * np.eye(Phi.shape[1]) + Phi @ PPt
    K = np.swapaxes(np.linalg.solve(S, np.swapaxes(PPt, -1, -2)), -1, -2)  # P Φᵀ S⁻¹ (S symmetric)
    phi = phi + np.einsum("npm,nm->np", K, e)
    P = (P - K @ Phi @ P) / forgetting
    return phi, 0.5 * (P + np.swapaxes(P, -1, -2)), e
