"""State estimators on a system's nominal held-input step: a constant-gain observer and an extended Kalman filter.

Rows ``(n, ...)`` over a batch of episodes; the ``tvlqr-observer`` and ``tvlqr-kalman`` policies
(:mod:`chainedform.agents.policies.baselines`) act on their estimates.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from chainedform.controllers.tvlqr import held_input_model

__all__ = ["kalman_step", "kalman_update", "observer_update"]


def observer_update(
    system: Any,
    estimate: NDArray[np.float64],
    applied: NDArray[np.float64],
    measured: NDArray[np.float64],
    gain: float,
    dt: float,
) -> NDArray[np.float64]:
    """``x̂_k = (1 − λ) F(x̂_{k−1}, u_{k−1}) + λ m_k`` for rows ``(n, 6)``: ``F`` the system's nominal held-input step.

    ``applied`` is the input the env applied at the last sample (clipped to its bounds). ``λ = 1`` gives
    ``measured`` exactly.
    """
    prior = system.nominal_step(estimate, applied, dt)
    return (1.0 - gain) * prior + gain * measured


def kalman_update(
    prior: NDArray[np.float64],
    A: NDArray[np.float64],
    B: NDArray[np.float64],
    P: NDArray[np.float64],
    measured: NDArray[np.float64],
    q: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """One extended-Kalman step of rows ``(n, ...)``, the whole state measured with unit noise.

    ``P⁻ = A P Aᵀ + q² B Bᵀ`` (the inputs' noise, ``q`` per unit of the measurement's), ``K = P⁻ (P⁻ + I)⁻¹``,
    ``x̂ = x̂⁻ + K (m − x̂⁻)``, ``P = (I − K) P⁻ (I − K)ᵀ + K Kᵀ`` (Joseph's form: symmetric, positive).

    Args:
        prior: ``x̂⁻ = F(x̂, u)`` ``(n, 6)``, the model's step from the last estimate.
        A: ``∂F/∂x`` ``(n, 6, 6)`` at the last estimate and input.
        B: ``∂F/∂u`` ``(n, 6, 2)`` there.
        P: the last estimate's covariance ``(n, 6, 6)``, in units of the measurement noise's variance.
        measured: ``m`` ``(n, 6)``.
        q: the inputs' noise per unit of the measurement's.

    Returns:
        ``(x̂, P)``.
    """
    P_prior = A @ P @ np.swapaxes(A, -1, -2) + (q * q) * (B @ np.swapaxes(B, -1, -2))
    eye = np.eye(P.shape[-1])
    K = np.swapaxes(np.linalg.solve(P_prior + eye, P_prior), -1, -2)  # P⁻ S⁻¹ = (S⁻¹ P⁻)ᵀ, both symmetric
    x = prior + (K @ (measured - prior)[..., None])[..., 0]
    IK = eye - K
    return x, IK @ P_prior @ np.swapaxes(IK, -1, -2) + K @ np.swapaxes(K, -1, -2)


def kalman_step(
    system: Any,
    estimate: NDArray[np.float64],
    applied: NDArray[np.float64],
    P: NDArray[np.float64],
    measured: NDArray[np.float64],
    q: float,
    dt: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`kalman_update` on the system's nominal held-input step ``F`` and its Jacobians at ``(x̂, u)``.

    Rows ``(n, ...)``: the estimates ``x̂``, the inputs ``applied`` at the last sample (clipped), their
    covariances ``P`` and the measurements. Returns the next ``(x̂, P)``.
    """
    model = held_input_model(system.nominal_step)
    A, B = model.jacobians(estimate, applied, dt)
    return kalman_update(model(estimate, applied, dt), A, B, P, measured, q)
