"""Time-varying LQR along the sampled plan, the model-based baseline of theory §6.

The reference ``x̄_k`` (``k = 0..K``), ``ū_k`` (``k = 0..K−1``) is the sampled expert run on the
nominal exact held-input step ``x_{k+1} = F(x_k, u_k)`` from the (measured) start, in the system's
own coordinates and input (``ξ, u`` for the chained form, ``χ, α`` for the manipulator). ``F`` is
linearised about it, ``A_k = ∂F/∂x (6×6)``, ``B_k = ∂F/∂u (6×2)`` at ``(x̄_k, ū_k)``, analytically:
the chained form's step is a polynomial, the manipulator's is a 4-point Gauss–Legendre formula
whose derivative is taken node by node. The backward Riccati recursion::

    P_K = Q_f,   G_k = (R + B_kᵀ P_{k+1} B_k)⁻¹ B_kᵀ P_{k+1} A_k,
    P_k = Q + A_kᵀ P_{k+1} (A_k − B_k G_k)

gives the gains of ``u_k = clip(ū_k − G_k (x_k − x̄_k))``. Every array function takes leading batch
axes (``N`` episodes at once), as the vector environment needs them at reset.

Pure numerics: numpy and scipy only, on top of :mod:`chainedform.dynamics`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from chainedform import _validation as check
from chainedform.dynamics._kernels import jit
from chainedform.dynamics.chained import chained_zoh, chained_zoh_step
from chainedform.dynamics.held_input import HeldInputModel, StepFunction
from chainedform.dynamics.manipulator import GL_NODES, GL_WEIGHTS, manipulator_zoh, manipulator_zoh_step
from chainedform.types import SampledController

__all__ = [
    "CHAINED_HOLD",
    "DEFAULT_Q",
    "DEFAULT_QF",
    "DEFAULT_R",
    "HELD_INPUT_MODELS",
    "MANIPULATOR_HOLD",
    "TVLQR",
    "HeldInputModel",
    "chained_zoh_jacobians",
    "check_weights",
    "held_input_model",
    "manipulator_zoh_jacobians",
    "reference_rollout",
    "reference_rollout_batch",
    "riccati_gains",
    "tvlqr_for",
    "tvlqr_rows",
    "tvlqr_from_reference",
]

N_STATE = 6
N_INPUT = 2

DEFAULT_Q = 1.0
"""Default running weight ``Q = I₆``: every position [m, rad] and velocity [m/s, rad/s] error counts
alike, as in the task's distance ``D`` with ``w_v = 1``."""
DEFAULT_R = 0.1
"""Default input weight ``R = 0.1·I₂``: on a double integrator ``(Q/R)^{1/4} ≈ 1.8`` rad/s is the
closed-loop bandwidth, above the paper's PD (``k_p = k_d = 1``, 1 rad/s) and below the plan's
``ω = 2π/T`` (so the feedback does not fight the feedforward), and a 1 m error asks ``≈ 3`` m/s²,
well inside the ±20 action bound."""
DEFAULT_QF = 100.0
"""Default terminal weight ``Q_f = 100·I₆``: the terminal error, which the task scores, weighs as much
as one period ``T`` of running cost at ``dt = 0.01`` (100 samples)."""


# ---------------------------------------------------------------------------------------------- Jacobians
def _template(dt: float) -> NDArray[np.float64]:
    """``[A | B]`` ``(6, 8)`` of a double integrator in each coordinate (the entries both steps share)."""
    J = np.zeros((N_STATE, N_STATE + N_INPUT))
    J[range(6), range(6)] = 1.0
    J[(0, 1, 2), (3, 4, 5)] = dt
    return J


def _chained_jacobian(x: ArrayLike, u: ArrayLike, dt: float) -> NDArray[np.float64]:
    """``[A | B]`` ``(..., 6, 8)`` of :func:`chained_zoh_jacobians`."""
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    h = float(dt)
    h2, h3 = h * h, h * h * h
    h4 = h2 * h2
    J = np.empty((*np.broadcast_shapes(x.shape[:-1], u.shape[:-1]), N_STATE, N_STATE + N_INPUT))
    t = _template(h)
    t[(0, 1), (6, 7)] = h2 / 2
    t[(3, 4), (6, 7)] = h
    J[...] = t
    p2, v2 = x[..., 1], x[..., 4]
    u1, u2 = u[..., 0], u[..., 1]
    J[..., 2, 1] = u1 * (h2 / 2)
    J[..., 2, 4] = u1 * (h3 / 6)
    J[..., 5, 1] = u1 * h
    J[..., 5, 4] = u1 * (h2 / 2)
    J[..., 2, 6] = p2 * (h2 / 2) + v2 * (h3 / 6) + u2 * (h4 / 24)
    J[..., 2, 7] = u1 * (h4 / 24)
    J[..., 5, 6] = p2 * h + v2 * (h2 / 2) + u2 * (h3 / 6)
    J[..., 5, 7] = u1 * (h3 / 6)
    return J


def chained_zoh_jacobians(x: ArrayLike, u: ArrayLike, dt: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Jacobians of the chained form's exact held-input step :func:`~chainedform.dynamics.chained_zoh`.

    The step is a polynomial; with ``h = dt``, its only state-dependent entries are those of
    ``ξ3, ξ̇3`` (the others are the double integrator's ``I + h·[0 I; 0 0]`` and ``[h²/2; h]``)::

        ∂ξ3'/∂(ξ2, ξ̇2) = u1 (h²/2, h³/6),        ∂ξ̇3'/∂(ξ2, ξ̇2) = u1 (h, h²/2)
        ∂ξ3'/∂(u1, u2)  = (ξ2 h²/2 + ξ̇2 h³/6 + u2 h⁴/24,  u1 h⁴/24)
        ∂ξ̇3'/∂(u1, u2) = (ξ2 h + ξ̇2 h²/2 + u2 h³/6,  u1 h³/6)

    Args:
        x: state ``(..., 6)``.
        u: held input ``(..., 2)``.
        dt: hold time [s].

    Returns:
        ``A = ∂F/∂x`` of shape ``(..., 6, 6)`` and ``B = ∂F/∂u`` of shape ``(..., 6, 2)`` (views of one
        ``(..., 6, 8)`` array ``[A | B]``).
    """
    J = _chained_jacobian(x, u, dt)
    return J[..., :N_STATE], J[..., N_STATE:]


@functools.lru_cache(maxsize=8)
def _gl_moments(dt: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Node times ``h_j = σ_j dt`` ``(4,)`` and the weights of the six node sums ``(4, 6)``, read-only.

    Columns: ``w_j``, ``w_j h_j``, ``w_j h_j²/2`` (velocity integral ``∫ f`` and its derivatives in
    ``θ̇``, ``α2``), then the same times ``(1 − σ_j)`` (position integral ``∫ (1 − s) f``).
    """
    s = np.array(GL_NODES)
    w = np.array(GL_WEIGHTS)
    h = s * dt
    base = np.stack([w, w * h, w * h * h / 2], axis=1)
    m = np.concatenate([base, base * (1.0 - s)[:, None]], axis=1)
    h.flags.writeable = m.flags.writeable = False
    return h, m


def _manipulator_jacobian(x: ArrayLike, alpha: ArrayLike, dt: float) -> NDArray[np.float64]:
    """``[A | B]`` ``(..., 6, 8)`` of :func:`manipulator_zoh_jacobians`."""
    x = np.asarray(x, dtype=float)
    alpha = np.asarray(alpha, dtype=float)
    dt = float(dt)
    h, m = _gl_moments(dt)
    a1, a2 = alpha[..., 0], alpha[..., 1]
    # cos θ_j, sin θ_j from t = tan(θ_j / 2), θ_j = θ + θ̇ h_j + α2 h_j²/2, as the step computes them (3x faster)
    t = np.tan(0.5 * x[..., 2, None] + (0.5 * h) * x[..., 5, None] + (0.25 * h * h) * a2[..., None])  # (..., 4)
    t2 = t * t
    den = 1.0 + t2
    # node sums (..., 6): Σ w cos, Σ w h cos, Σ w h²/2 cos, then the same with (1 − σ); likewise sin
    C = ((1.0 - t2) / den) @ m
    S = ((t + t) / den) @ m
    J = np.empty((*np.broadcast_shapes(x.shape[:-1], alpha.shape[:-1]), N_STATE, N_STATE + N_INPUT))
    tmpl = _template(dt)
    tmpl[2, 7] = dt * dt / 2
    tmpl[5, 7] = dt
    J[...] = tmpl
    for row, scale, o in ((0, dt * dt, 3), (3, dt, 0)):  # positions: position sums; velocities: velocity sums
        s = a1 * scale
        J[..., row, 2] = -s * S[..., o]  # x: ∂/∂θ, ∂/∂θ̇, ∂/∂α1, ∂/∂α2
        J[..., row, 5] = -s * S[..., o + 1]
        J[..., row, 6] = scale * C[..., o]
        J[..., row, 7] = -s * S[..., o + 2]
        J[..., row + 1, 2] = s * C[..., o]  # y
        J[..., row + 1, 5] = s * C[..., o + 1]
        J[..., row + 1, 6] = scale * S[..., o]
        J[..., row + 1, 7] = s * C[..., o + 2]
    return J


def manipulator_zoh_jacobians(
    x: ArrayLike, alpha: ArrayLike, dt: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Jacobians of the frictionless manipulator's held-α step :func:`~chainedform.dynamics.manipulator_zoh`.

    The exact derivative of the quadrature formula that the step evaluates (so it matches the step,
    not only the ODE): with ``θ_j = θ + θ̇ h_j + α2 h_j²/2`` at the nodes ``h_j = σ_j dt`` and the
    weights ``w_j`` of the velocity integral, ``w_j (1 − σ_j)`` of the position integral::

        ẋ' = ẋ + α1 dt Σ w_j cos θ_j,   x' = x + ẋ dt + α1 dt² Σ w_j (1 − σ_j) cos θ_j

    (``y`` with ``sin``), so ``∂/∂α1`` replaces ``α1`` by 1 and ``∂/∂(θ, θ̇, α2)`` multiplies each node
    by ``−α1 sin θ_j`` (``+α1 cos θ_j`` for ``y``) and ``(1, h_j, h_j²/2)``; ``θ, θ̇`` are the double
    integrator of ``α2``. The nominal model only: no centripetal term (``δ = 0``), no friction.
    (Complex-step differentiation of the step itself is not available: its float path calls
    ``math.cos`` and its array path writes into real arrays.)

    Args:
        x: state ``(x, y, θ, ẋ, ẏ, θ̇)`` of shape ``(..., 6)``.
        alpha: held input ``(α1, α2)`` of shape ``(..., 2)``.
        dt: hold time [s].

    Returns:
        ``A = ∂F/∂x`` of shape ``(..., 6, 6)`` and ``B = ∂F/∂α`` of shape ``(..., 6, 2)`` (views of one
        ``(..., 6, 8)`` array ``[A | B]``).
    """
    J = _manipulator_jacobian(x, alpha, dt)
    return J[..., :N_STATE], J[..., N_STATE:]


# ---------------------------------------------------------------------------------------------- models
CHAINED_HOLD = HeldInputModel(chained_zoh_step, chained_zoh, _chained_jacobian)
"""The chained form under a zero-order hold on ``u``."""
MANIPULATOR_HOLD = HeldInputModel(manipulator_zoh_step, manipulator_zoh, _manipulator_jacobian)
"""The frictionless reduced manipulator under a zero-order hold on ``α``."""
HELD_INPUT_MODELS: dict[Callable[..., Any], HeldInputModel] = {
    chained_zoh_step: CHAINED_HOLD,
    manipulator_zoh_step: MANIPULATOR_HOLD,
}
"""The models by their array step, so that a system's ``nominal_step`` names its model."""


def held_input_model(step: HeldInputModel | Callable[..., Any]) -> HeldInputModel:
    """The :class:`HeldInputModel` of ``step`` (a model, or an array step of :data:`HELD_INPUT_MODELS`).

    Raises:
        ValueError: ``step`` is neither; the message names the known steps.
    """
    if isinstance(step, HeldInputModel):
        return step
    try:
        return HELD_INPUT_MODELS[step]
    except (KeyError, TypeError):
        known = ", ".join(f.__name__ for f in HELD_INPUT_MODELS)
        raise ValueError(
            f"step must be a HeldInputModel or one of {known} (whose Jacobians are known), got {step!r}"
        ) from None


# ---------------------------------------------------------------------------------------------- reference
def reference_rollout(
    policy: SampledController,
    x0: ArrayLike,
    step: HeldInputModel | StepFunction,
    n_samples: int,
    dt: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The sampled reference: ``policy`` run on the nominal exact step from ``x0``.

    ``ū_k = policy.input_at(k, x̄_k)``, ``x̄_{k+1} = F(x̄_k, ū_k)``, ``x̄_0 = x0``. With the sampled-data-aware
    expert on its own nominal model the feedback terms vanish and this is the plan itself.

    Args:
        policy: a sampled expert (``input_at(k, x) -> (u1, u2)``).
        x0: start state ``(6,)``.
        step: the nominal step: a :class:`HeldInputModel` (stepped on floats) or any array step
            ``(x (..., 6), u (..., 2), dt) -> x'``.
        n_samples: ``K``, the number of held inputs.
        dt: sample time [s].

    Returns:
        ``x̄`` of shape ``(K + 1, 6)`` and ``ū`` of shape ``(K, 2)``.
    """
    x = tuple(check.vector("x0", x0, N_STATE).tolist())
    model = step if isinstance(step, HeldInputModel) else HELD_INPUT_MODELS.get(step)
    xs = [x]
    us = []
    for k in range(n_samples):
        u = policy.input_at(k, x)
        if model is not None:  # floats: ~30x faster than stepping (6,) arrays
            x = tuple(model.components(*x, u[0], u[1], dt))
        else:
            x = tuple(np.asarray(step(np.array(x), np.array(u, dtype=float), dt), dtype=float).tolist())
        xs.append(x)
        us.append(u)
    return np.array(xs, dtype=float), np.array(us, dtype=float).reshape(n_samples, N_INPUT)


def reference_rollout_batch(
    policies: Sequence[SampledController],
    x0: ArrayLike,
    step: HeldInputModel | StepFunction,
    n_samples: int,
    dt: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`reference_rollout` for ``N`` episodes at once, each with its own expert.

    The ``N`` states are stepped as one batch; the experts are asked one by one (``N·K`` calls of
    ``input_at``, which dominate the cost). One episode is :func:`reference_rollout`'s (on floats,
    where the model has them: numpy's per-call cost on one state would dominate).

    Args:
        policies: ``N`` sampled experts.
        x0: start states ``(N, 6)``.
        step: the nominal step (a :class:`HeldInputModel` or an array step).
        n_samples: ``K``.
        dt: sample time [s].

    Returns:
        ``x̄`` of shape ``(N, K + 1, 6)`` and ``ū`` of shape ``(N, K, 2)``.
    """
    if not isinstance(policies, Sequence):
        raise ValueError(f"policies must be a sequence of N experts (one per start), got {type(policies).__name__}")
    x0 = np.asarray(x0, dtype=float)
    n = len(policies)
    if x0.shape != (n, N_STATE):
        raise ValueError(f"x0 must have shape ({n}, {N_STATE}) for {n} policies, got {x0.shape}")
    if n == 1:
        x, u = reference_rollout(policies[0], x0[0], step, n_samples, dt)
        return x[None], u[None]
    xs = np.empty((n, n_samples + 1, N_STATE))
    us = np.empty((n, n_samples, N_INPUT))
    xs[:, 0] = x0
    for k in range(n_samples):
        us[:, k] = [p.input_at(k, row) for p, row in zip(policies, xs[:, k].tolist())]
        xs[:, k + 1] = step(xs[:, k], us[:, k], dt)
    return xs, us


# ---------------------------------------------------------------------------------------------- weights
_ALLOWED = {
    False: "a number >= 0, a ({n},) vector of them or a symmetric positive semidefinite ({n}, {n}) matrix",
    True: "a number > 0, a ({n},) vector of them or a symmetric positive definite ({n}, {n}) matrix",
}


def _weight(name: str, value: Any, n: int, definite: bool) -> NDArray[np.float64]:
    """One weight as a symmetric ``(n, n)`` matrix, or a one-line ValueError naming ``name``."""
    allowed = _ALLOWED[definite].format(n=n)

    def fail(what: str) -> ValueError:
        return ValueError(f"{name} must be {allowed}, got {what}")

    try:
        w = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise fail(repr(value)) from None
    if w.ndim == 0:
        w = np.full(n, float(w))
    if w.shape not in ((n,), (n, n)):
        raise fail(f"shape {w.shape}")
    if not np.all(np.isfinite(w)):
        raise fail("a non-finite entry")
    if w.ndim == 1:
        bad = w <= 0 if definite else w < 0
        if bad.any():
            raise fail(f"the entry {float(w[bad][0]):g}")
        return np.diag(w)
    scale = float(np.abs(w).max())
    if float(np.abs(w - w.T).max()) > 1e-10 * scale:
        raise fail("a non-symmetric matrix")
    w = (w + w.T) / 2
    eig = np.linalg.eigvalsh(w)
    tol = 1e-12 * max(scale, float(np.abs(eig).max()))
    if eig[0] < -tol:
        raise fail(f"a matrix with eigenvalue {eig[0]:.3g}")
    if definite and eig[0] <= tol:
        raise fail("a singular matrix")
    return w


def check_weights(
    Q: ArrayLike, R: ArrayLike, Qf: ArrayLike, n: int = N_STATE, m: int = N_INPUT
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Validate the LQR weights and return them as symmetric matrices.

    Each may be a scalar ``s`` (``s·I``), a vector (the diagonal) or a full matrix. ``Q`` and ``Q_f``
    must be positive semidefinite, ``R`` positive definite (the Riccati step solves with
    ``R + BᵀPB``).

    Args:
        Q: running state weight, ``n × n``.
        R: input weight, ``m × m``.
        Qf: terminal state weight ``Q_f``, ``n × n``.
        n: state size.
        m: input size.

    Returns:
        ``(Q (n, n), R (m, m), Q_f (n, n))``.

    Raises:
        ValueError: a weight is non-finite, of the wrong shape, negative, non-symmetric, indefinite
            (``Q``, ``Q_f``), or not positive definite (``R``); the message names it.
    """
    return _weight("Q", Q, n, False), _weight("R", R, m, True), _weight("Q_f", Qf, n, False)


# ---------------------------------------------------------------------------------------------- Riccati
_BLOCK_POINTS = 1 << 15
"""Jacobians are formed for about this many (episode, sample) points at a time (12 MB)."""


def _solve_spd(S: NDArray[np.float64], Y: NDArray[np.float64]) -> NDArray[np.float64]:
    """``S⁻¹ Y`` for symmetric positive definite ``S`` ``(..., m, m)``, by a solve, never an inverse.

    A batch of ``2 × 2`` systems takes the closed-form Cholesky factorisation ``S = L Lᵀ`` and two
    triangular substitutions (5x faster than ``np.linalg.solve``'s per-matrix LAPACK calls, equal to
    round-off); anything else ``np.linalg.solve``.
    """
    if S.shape[-1] != 2 or S.ndim == 2:
        return np.asarray(np.linalg.solve(S, Y), dtype=np.float64)
    l11 = np.sqrt(S[..., 0, 0])
    l21 = S[..., 1, 0] / l11
    l22 = np.sqrt(S[..., 1, 1] - l21 * l21)  # the Schur complement, > 0 for S > 0
    l11, l21, l22 = l11[..., None], l21[..., None], l22[..., None]
    G = np.empty(Y.shape)
    z1 = Y[..., 0, :] / l11  # L z = Y
    np.divide(Y[..., 1, :] - l21 * z1, l22 * l22, out=G[..., 1, :])  # Lᵀ g = z
    np.divide(z1 - l21 * G[..., 1, :], l11, out=G[..., 0, :])
    return G


def _backward(
    jacobian: Callable[[int, int], NDArray[np.float64]],
    n_samples: int,
    batch: tuple[int, ...],
    Q: NDArray[np.float64],
    R: NDArray[np.float64],
    Qf: NDArray[np.float64],
) -> NDArray[np.float64]:
    """The recursion of :func:`riccati_gains`; ``jacobian(k0, k1)`` is ``[A_k | B_k]`` ``(k1 − k0, *batch, n, n + m)``.

    Per step, with ``M = [A | B]``, the Hessian ``H = Mᵀ P M`` holds ``AᵀPA``, ``Y = BᵀPA``, ``BᵀPB``;
    then ``G = (R + BᵀPB)⁻¹ Y`` and ``P ← Q + AᵀPA − Yᵀ G``, which is ``Q + Aᵀ P (A − B G)``.
    """
    n, m = Q.shape[0], R.shape[0]
    gains = np.empty((n_samples, *batch, m, n))  # sample-major while filled: each G is one contiguous block
    P = np.broadcast_to(Qf, (*batch, n, n))
    block = max(1, _BLOCK_POINTS // max(1, math.prod(batch)))
    for k1 in range(n_samples, 0, -block):
        k0 = max(0, k1 - block)
        J = jacobian(k0, k1)
        for k in range(k1 - 1, k0 - 1, -1):
            M = J[k - k0]
            H = np.swapaxes(M, -1, -2) @ (P @ M)
            Y = H[..., n:, :n]
            G = _solve_spd(R + H[..., n:, n:], Y)
            P = Q + H[..., :n, :n] - np.swapaxes(Y, -1, -2) @ G
            P = 0.5 * (P + np.swapaxes(P, -1, -2))  # symmetric to round-off: keep it exactly so
            gains[k] = G
    return np.moveaxis(gains, 0, -3)


def riccati_gains(A: ArrayLike, B: ArrayLike, Q: ArrayLike, R: ArrayLike, Qf: ArrayLike) -> NDArray[np.float64]:
    """Time-varying LQR gains by the backward Riccati recursion (theory §6).

    The recursion, for ``k = K−1 .. 0``::

        P_K = Q_f,   G_k = (R + B_kᵀ P_{k+1} B_k)⁻¹ B_kᵀ P_{k+1} A_k,
        P_k = Q + A_kᵀ P_{k+1} (A_k − B_k G_k)

    (a linear solve, never an inverse; ``P_k`` symmetrised each step). It minimises
    ``Σ_k (δx_kᵀ Q δx_k + δu_kᵀ R δu_k) + δx_Kᵀ Q_f δx_K`` for ``δx_{k+1} = A_k δx_k + B_k δu_k``
    with ``δu_k = −G_k δx_k``.

    Args:
        A: ``(..., K, n, n)``.
        B: ``(..., K, n, m)``; leading axes broadcast with ``A``'s (``N`` episodes at once).
        Q: running weight (see :func:`check_weights`).
        R: input weight.
        Qf: terminal weight ``Q_f``.

    Returns:
        Gains ``G`` of shape ``(..., K, m, n)``.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    n, m = B.shape[-2], B.shape[-1]
    if A.ndim < 3 or B.ndim < 3 or A.shape[-2:] != (n, n) or A.shape[-3] != B.shape[-3]:
        raise ValueError(f"A must have shape (..., K, {n}, {n}) and B (..., K, {n}, m), got {A.shape}, {B.shape}")
    Qm, Rm, Qfm = check_weights(Q, R, Qf, n, m)
    batch = np.broadcast_shapes(A.shape[:-3], B.shape[:-3])
    A = np.broadcast_to(A, (*batch, *A.shape[-3:]))
    B = np.broadcast_to(B, (*batch, *B.shape[-3:]))
    J = np.moveaxis(np.concatenate([A, B], axis=-1), -3, 0)  # (K, ..., n, n + m)
    return _backward(lambda k0, k1: J[k0:k1], A.shape[-3], batch, Qm, Rm, Qfm)


# ---------------------------------------------------------------------------------------------- controller
def _bounds(low: ArrayLike, high: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    lo = np.broadcast_to(np.asarray(low, dtype=float), (N_INPUT,)).copy()
    hi = np.broadcast_to(np.asarray(high, dtype=float), (N_INPUT,)).copy()
    if np.isnan(lo).any() or np.isnan(hi).any() or not np.all(lo <= hi):
        raise ValueError(f"action bounds must satisfy low <= high (±inf allowed), got low {lo}, high {hi}")
    return lo, hi


@dataclass(frozen=True, eq=False)  # array fields: identity, not element-wise, equality
class TVLQR:
    """Time-varying LQR about a sampled reference (theory §6).

    The law at sample ``k`` (zero input once ``k ≥ K``)::

        u_k = clip(ū_k − G_k (x_k − x̄_k), low, high)

    One episode (arrays without a batch axis, :meth:`input_at`) or ``N`` (a leading ``N`` axis,
    :meth:`inputs_at`). Build it with :func:`tvlqr_for` or :func:`tvlqr_from_reference`.

    Attributes:
        x_ref: reference states ``x̄`` ``(K + 1, 6)`` or ``(N, K + 1, 6)``.
        u_ref: reference inputs ``ū`` ``(K, 2)`` or ``(N, K, 2)``.
        gains: ``G`` ``(K, 2, 6)`` or ``(N, K, 2, 6)``.
        low: lower action bound ``(2,)`` (``-inf``: none).
        high: upper action bound ``(2,)``.
    """

    x_ref: NDArray[np.float64]
    u_ref: NDArray[np.float64]
    gains: NDArray[np.float64]
    low: NDArray[np.float64]
    high: NDArray[np.float64]

    def __post_init__(self) -> None:
        x_ref = np.asarray(self.x_ref, dtype=float)
        u_ref = np.asarray(self.u_ref, dtype=float)
        gains = np.asarray(self.gains, dtype=float)
        K = u_ref.shape[-2] if u_ref.ndim >= 2 else -1
        batch = u_ref.shape[:-2]
        if (
            u_ref.ndim not in (2, 3)
            or u_ref.shape[-1] != N_INPUT
            or x_ref.shape != (*batch, K + 1, N_STATE)
            or gains.shape != (*batch, K, N_INPUT, N_STATE)
        ):
            raise ValueError(
                "TVLQR needs x_ref ([N,] K + 1, 6), u_ref ([N,] K, 2), gains ([N,] K, 2, 6), got "
                f"{x_ref.shape}, {u_ref.shape}, {gains.shape}"
            )
        lo, hi = _bounds(self.low, self.high)
        for name, value in (("x_ref", x_ref), ("u_ref", u_ref), ("gains", gains), ("low", lo), ("high", hi)):
            object.__setattr__(self, name, value)

    @property
    def n_samples(self) -> int:
        """``K``, the number of held inputs."""
        return int(self.u_ref.shape[-2])

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """``()`` for one episode, ``(N,)`` for ``N``."""
        return tuple(self.u_ref.shape[:-2])

    @functools.cached_property
    def law_table(self) -> NDArray[np.float64]:
        """Per sample ``k``: ``(ū1, ū2, x̄ (6), G row 1 (6), G row 2 (6))``, ``(K, 20)``; one episode only."""
        if self.batch_shape:
            raise ValueError(f"input_at is for one episode; this TVLQR holds {self.batch_shape[0]}: use inputs_at")
        K = self.n_samples
        return np.concatenate([self.u_ref, self.x_ref[:K], self.gains.reshape(K, 2 * N_STATE)], axis=1)

    @property
    def law_constants(self) -> NDArray[np.float64]:
        """What :func:`tvlqr_rows` reads besides the table: ``(low1, low2, high1, high2)``."""
        return np.array(self._float_bounds)

    @staticmethod
    def rows_law(tables: Any, k: Any, x: Any, constants: Any, out: Any) -> None:
        """:meth:`input_at` of many episodes at once (see :func:`tvlqr_rows`)."""
        tvlqr_rows(tables, k, x, constants, out)

    @functools.cached_property
    def _rows(self) -> list[tuple[float, ...]]:
        """:attr:`law_table` as tuples of floats, for :meth:`input_at`."""
        return [tuple(r) for r in self.law_table.tolist()]

    def input_at(self, k: int, x: Sequence[float]) -> tuple[float, float]:
        """The held input ``(u1, u2)`` at sample ``k`` for one state ``x`` (6 floats); one episode only.

        The fast path of a single environment (Python floats); the same law as :meth:`inputs_at`.
        """
        rows = self._rows
        if k >= len(rows):
            return (0.0, 0.0)
        u1, u2, r0, r1, r2, r3, r4, r5, a0, a1, a2, a3, a4, a5, b0, b1, b2, b3, b4, b5 = rows[k]
        x0, x1, x2, x3, x4, x5 = x
        d0, d1, d2, d3, d4, d5 = x0 - r0, x1 - r1, x2 - r2, x3 - r3, x4 - r4, x5 - r5
        u1 -= a0 * d0 + a1 * d1 + a2 * d2 + a3 * d3 + a4 * d4 + a5 * d5
        u2 -= b0 * d0 + b1 * d1 + b2 * d2 + b3 * d3 + b4 * d4 + b5 * d5
        lo1, lo2, hi1, hi2 = self._float_bounds
        # the clip as comparisons (half the time of min/max calls); a NaN passes through, as np.clip's
        u1 = lo1 if u1 < lo1 else hi1 if u1 > hi1 else u1
        u2 = lo2 if u2 < lo2 else hi2 if u2 > hi2 else u2
        return (u1, u2)

    @functools.cached_property
    def _float_bounds(self) -> tuple[float, float, float, float]:
        """``(low1, low2, high1, high2)`` as floats."""
        lo1, lo2 = self.low.tolist()
        hi1, hi2 = self.high.tolist()
        return lo1, lo2, hi1, hi2

    def inputs_at(self, k: ArrayLike, x: ArrayLike) -> NDArray[np.float64]:
        """Held inputs for ``N`` states at once.

        Args:
            k: sample index of each state ``(N,)`` (or one int for all), ``≥ 0``.
            x: states ``(N, 6)``; for a batched TVLQR row ``i`` is episode ``i``, for one episode
                every row shares its reference.

        Returns:
            ``u`` of shape ``(N, 2)``.
        """
        x = np.asarray(x, dtype=float)
        K = self.n_samples
        k = np.broadcast_to(np.asarray(k, dtype=np.int64), x.shape[:-1])
        kc = np.minimum(k, K - 1)
        idx = (np.arange(x.shape[0]), kc) if self.batch_shape else (kc,)
        d = x - self.x_ref[idx]
        u = self.u_ref[idx] - np.einsum("...ij,...j->...i", self.gains[idx], d)
        np.clip(u, self.low, self.high, out=u)
        u[k >= K] = 0.0
        return u


@jit
def tvlqr_rows(tables: Any, k: Any, x: Any, constants: Any, out: Any) -> None:  # pragma: no cover  (compiled)
    """:meth:`TVLQR.input_at` for many episodes, one row each.

    Episode ``r``'s :attr:`TVLQR.law_table` ``tables[r]`` at sample ``k[r]`` and state ``x[r]`` into
    ``out[r]``; the same operations in the same order (the same numbers bit for bit, held equal by
    tests/test_bases.py).
    """
    lo1, lo2, hi1, hi2 = constants[0], constants[1], constants[2], constants[3]
    K = tables.shape[1]
    for r in range(x.shape[0]):
        kr = k[r]
        if kr >= K:
            out[r, 0], out[r, 1] = 0.0, 0.0
            continue
        t = tables[r, kr]
        d0, d1, d2 = x[r, 0] - t[2], x[r, 1] - t[3], x[r, 2] - t[4]
        d3, d4, d5 = x[r, 3] - t[5], x[r, 4] - t[6], x[r, 5] - t[7]
        u1 = t[0] - (t[8] * d0 + t[9] * d1 + t[10] * d2 + t[11] * d3 + t[12] * d4 + t[13] * d5)
        u2 = t[1] - (t[14] * d0 + t[15] * d1 + t[16] * d2 + t[17] * d3 + t[18] * d4 + t[19] * d5)
        out[r, 0] = lo1 if u1 < lo1 else hi1 if u1 > hi1 else u1
        out[r, 1] = lo2 if u2 < lo2 else hi2 if u2 > hi2 else u2


def tvlqr_from_reference(
    x_ref: ArrayLike,
    u_ref: ArrayLike,
    step: HeldInputModel | StepFunction,
    dt: float,
    Q: ArrayLike = DEFAULT_Q,
    R: ArrayLike = DEFAULT_R,
    Qf: ArrayLike = DEFAULT_QF,
    low: ArrayLike = -math.inf,
    high: ArrayLike = math.inf,
) -> TVLQR:
    """TV-LQR about a given reference: Jacobians of ``step`` along it, then the Riccati gains.

    The Jacobians are formed a block of samples at a time inside the backward pass, so the memory is
    that of the gains (``N·K·12`` floats: 200 MB for ``N = 4096``, ``K = 500``) and of one 12 MB block,
    not that of every ``[A_k | B_k]`` (four times the gains).

    Args:
        x_ref: ``x̄`` ``([N,] K + 1, 6)``.
        u_ref: ``ū`` ``([N,] K, 2)``.
        step: the nominal model (a :class:`HeldInputModel`, or an array step of :data:`HELD_INPUT_MODELS`).
        dt: sample time [s].
        Q: running weight (scalar, diagonal or matrix; see :func:`check_weights`), default :data:`DEFAULT_Q`.
        R: input weight, default :data:`DEFAULT_R`.
        Qf: terminal weight, default :data:`DEFAULT_QF`.
        low: lower action bound (scalar or ``(2,)``).
        high: upper action bound.

    Returns:
        The :class:`TVLQR`.
    """
    model = held_input_model(step)
    Qm, Rm, Qfm = check_weights(Q, R, Qf)
    x_ref = np.asarray(x_ref, dtype=float)
    u_ref = np.asarray(u_ref, dtype=float)
    batch = u_ref.shape[:-2]
    K = u_ref.shape[-2]
    if x_ref.shape != (*batch, K + 1, N_STATE) or u_ref.shape[-1] != N_INPUT:
        raise ValueError(f"x_ref must be ([N,] K + 1, 6) and u_ref ([N,] K, 2), got {x_ref.shape}, {u_ref.shape}")

    def jacobian(k0: int, k1: int) -> NDArray[np.float64]:  # sample-major (k1 − k0, *batch, 6, 8)
        return model.jacobian(np.moveaxis(x_ref[..., k0:k1, :], -2, 0), np.moveaxis(u_ref[..., k0:k1, :], -2, 0), dt)

    gains = _backward(jacobian, K, batch, Qm, Rm, Qfm)
    lo, hi = _bounds(low, high)
    return TVLQR(x_ref, u_ref, gains, lo, hi)


def tvlqr_for(
    expert: SampledController | Sequence[SampledController],
    x0: ArrayLike,
    step: HeldInputModel | StepFunction,
    n_samples: int,
    dt: float,
    Q: ArrayLike = DEFAULT_Q,
    R: ArrayLike = DEFAULT_R,
    Qf: ArrayLike = DEFAULT_QF,
    low: ArrayLike = -math.inf,
    high: ArrayLike = math.inf,
) -> TVLQR:
    """TV-LQR along the expert's nominal rollout: reference → Jacobians → gains (theory §6).

    Args:
        expert: the sampled expert, re-planned from the measured start (one episode); or ``N`` of them.
        x0: start state ``(6,)``; ``(N, 6)`` with ``N`` experts.
        step: the nominal model (a :class:`HeldInputModel`, or ``chained_zoh_step`` /
            ``manipulator_zoh_step``).
        n_samples: ``K = 5T / dt``.
        dt: sample time [s].
        Q: running weight, default :data:`DEFAULT_Q`.
        R: input weight, default :data:`DEFAULT_R`.
        Qf: terminal weight, default :data:`DEFAULT_QF`.
        low: lower action bound (the env's action space).
        high: upper action bound.

    Returns:
        The :class:`TVLQR` (batched when ``x0`` is ``(N, 6)``).
    """
    model = held_input_model(step)
    check_weights(Q, R, Qf)  # before the rollout: a bad weight fails fast
    if np.ndim(x0) == 2:
        x_ref, u_ref = reference_rollout_batch(expert, x0, model, n_samples, dt)  # type: ignore[arg-type]
    else:
        x_ref, u_ref = reference_rollout(expert, x0, model, n_samples, dt)  # type: ignore[arg-type]
    return tvlqr_from_reference(x_ref, u_ref, model, dt, Q, R, Qf, low, high)
