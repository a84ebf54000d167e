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
  for ``i = 1, 2`` and ``γ1 u1 (ξ2 dt + ξ̇2 dt²/2 + u2 dt³/6) + γ2 u1 u2 dt³/6 − …`` for ``ξ3`` (the
  mismatch is the gains there);
* a drift: ``ρ`` moving during the episode moves ``γ1, γ2, η`` (the chained form: ``γ1, γ2``, by
  ``G_i (1 + ρ)`` exactly linear in ``t = k / K``; the manipulator: ``γ2, η`` through ``1 / (1 + ρ)``, to first
  order): each of them has a rate ``γ'`` beside it, its column times ``t`` (:data:`DRIFTING`), so that
  ``φ = (γ1, γ2, η, b, c, γ1', γ2', η')`` and the entry at ``t`` is ``γ + γ' t``.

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
from chainedform.dynamics.manipulator import _GL_NODES, _GL_WEIGHTS, manipulator_zoh_step

__all__ = [
    "DEADZONE_LIMIT",
    "DELAYS",
    "DRIFTING",
    "Identifier",
    "N_PARAMS",
    "PARAMETERS",
    "REGRESSORS",
    "RLSSettings",
    "check_rls_settings",
    "dead_zone_width",
    "regressor",
    "rls_update",
]

PARAMETERS = ("gamma1", "gamma2", "eta", "viscous", "coulomb", "gamma1_rate", "gamma2_rate", "eta_rate")
"""The names of ``φ``'s entries, in order: the last three the rates of the first three over ``5T``."""
N_PARAMS = len(PARAMETERS)
DRIFTING = {"gamma1": "gamma1_rate", "gamma2": "gamma2_rate", "eta": "eta_rate"}
"""The entries a drift moves, each with its rate: its column times ``t = k / K``."""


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


def _with_rates(Phi: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
    """``Φ`` with the drift's columns: each drifting entry's column times ``t`` ``(n,)`` (:data:`DRIFTING`)."""
    for name, rate in DRIFTING.items():
        Phi[:, :, PARAMETERS.index(rate)] = Phi[:, :, PARAMETERS.index(name)] * t[:, None]
    return Phi


def _manipulator_regressor(
    x: NDArray[np.float64], u: NDArray[np.float64], dt: float, coulomb_speed: float, t: NDArray[np.float64]
) -> NDArray[np.float64]:
    """``Φ`` ``(n, 3, 8)`` of the manipulator's velocity rows at ``x`` ``(n, 6)`` (measured), ``u`` ``(n, 2)``."""
    n = x.shape[0]
    a1, a2 = u[:, 0], u[:, 1]
    h = np.asarray(_GL_NODES) * dt  # the nominal angle at the quadrature nodes, as the step's
    th = x[:, 2, None] + x[:, 5, None] * h + 0.5 * a2[:, None] * h * h
    w = np.asarray(_GL_WEIGHTS) * dt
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
    return _with_rates(Phi, t)


def _friction_columns(
    v: NDArray[np.float64], w: NDArray[np.float64], coulomb_speed: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(−∫ v, −∫ tanh(v / v_c))`` over the sample: ``v`` ``(n, 3, nodes)`` at the nodes, ``w`` their weights."""
    return -(v @ w), -(np.tanh(v / coulomb_speed) @ w)


def _chained_regressor(
    x: NDArray[np.float64], u: NDArray[np.float64], dt: float, coulomb_speed: float, t: NDArray[np.float64]
) -> NDArray[np.float64]:
    """``Φ`` ``(n, 3, 8)`` of the chained form's velocity rows."""
    Phi = np.zeros((x.shape[0], 3, N_PARAMS))
    Phi[:, 0, 0] = u[:, 0] * dt
    Phi[:, 1, 1] = u[:, 1] * dt
    # ξ̈3 = ξ2 g1 u1 along ξ2 = ξ2 + ξ̇2 s + g2 u2 s² / 2: exact but for the term γ1 γ2 u1 u2 dt³ / 6
    Phi[:, 2, 0] = u[:, 0] * (x[:, 1] * dt + x[:, 4] * dt * dt / 2 + u[:, 1] * dt**3 / 6)
    Phi[:, 2, 1] = u[:, 0] * u[:, 1] * dt**3 / 6
    h = np.asarray(_GL_NODES) * dt
    u1, u2 = u[:, 0, None], u[:, 1, None]
    v = np.stack(
        [
            x[:, 3, None] + u1 * h,
            x[:, 4, None] + u2 * h,
            x[:, 5, None] + u1 * (x[:, 1, None] + 0.5 * x[:, 4, None] * h) * h,
        ],
        axis=1,
    )  # the nominal velocities at the nodes (ξ̈3 = ξ2 u1 by the midpoint of [0, h])
    Phi[:, :, 3], Phi[:, :, 4] = _friction_columns(v, np.asarray(_GL_WEIGHTS) * dt, coulomb_speed)
    return _with_rates(Phi, t)


def _manipulator_fields(phi: NDArray[np.float64], params: Any, t: float) -> dict[str, Any]:
    """The perturbation's fields of ``φ̂`` (8,) on the manipulator, its drift linearised at ``t``.

    At ``t``: ``g2' = 1 + γ2 + γ2' t``, ``η = η_0 + η' t``, ``ρ = −η / (g2' L_CoP)``, ``g2 = g2' (1 + ρ)``
    and the drift ``R = dρ/dt = −(η' g2' − η γ2') / (g2'² L_CoP)``, ``ρ_0 = ρ − R t``.
    """
    L = params.L_cop
    g1 = 1.0 + phi[0]
    g2p, eta = 1.0 + phi[1] + phi[6] * t, phi[2] + phi[7] * t
    rho = -eta / (g2p * L)
    R = -(phi[7] * g2p - eta * phi[6]) / (g2p * g2p * L)
    return {
        "model_error": rho - R * t,
        "drift": R,
        "input_gain": (g1, g2p * (1.0 + rho)),
        "viscous": phi[3],
        "coulomb": phi[4],
    }


def _chained_fields(phi: NDArray[np.float64], params: Any, t: float) -> dict[str, Any]:
    """The perturbation's fields of ``φ̂`` on the chained form (its mismatch is in the gains).

    The gains are ``g_i (1 + R t) = 1 + γ_i + γ_i' t`` (a drift scales both alike, from ``ρ_0 = 0``: a
    mismatch is a gain error there): ``g_i = 1 + γ_i`` and ``R`` the mean of ``γ_i' / g_i``, whatever ``t``.
    """
    g = (1.0 + phi[0], 1.0 + phi[1])
    R = 0.5 * (phi[5] / g[0] + phi[6] / g[1])
    return {"model_error": 0.0, "drift": R, "input_gain": g, "viscous": phi[3], "coulomb": phi[4]}


REGRESSORS: dict[Callable[..., Any], tuple[Callable[..., NDArray[np.float64]], Callable[..., dict[str, Any]]]] = {
    manipulator_zoh_step: (_manipulator_regressor, _manipulator_fields),
    chained_zoh_step: (_chained_regressor, _chained_fields),
}
"""By the system's nominal step (as :data:`~chainedform.controllers.tvlqr.HELD_INPUT_MODELS`): the
regressor ``(x (n, 6), u (n, 2), dt, v_c, t (n,)) -> Φ (n, 3, 8)`` (``t = k / K`` the sample's time over
``5T``) and the map ``(φ̂, params, t) -> fields`` of the perturbation that names the identified plant
at ``t``."""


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


DELAYS = 5
"""The identifier's candidate delays ``d = 0 .. DELAYS − 1`` [samples]: one estimate each."""

DEADZONE_LIMIT = 0.1
"""The widest dead zone the identifier considers (a fraction of the action bound): an input component
above it is taken to act, and is not kept as evidence on the width."""

VARIANTS = np.array([[1.0, 1.0], [0.0, 1.0], [1.0, 0.0], [0.0, 0.0]])
"""The inputs a dead zone can leave of ``(u1, u2)``: both, ``u2`` alone, ``u1`` alone, neither (index
``(1 − on_1) + 2 (1 − on_2)``)."""


def dead_zone_width(
    a: NDArray[np.float64], w: NDArray[np.float64], count: NDArray[np.int64], limit: float = DEADZONE_LIMIT
) -> NDArray[np.float64]:
    """The width ``f`` that best explains the evidence: a batch of rows ``(N, M)``, the first ``count`` valid.

    Each entry is an input component's magnitude ``a = |u_i| / b_i`` (``0 < a < limit``) and ``w``, how
    much worse the sample's prediction is with the component removed than with it acting (``w > 0``: it
    acted). A width ``f`` removes every component with ``a < f``, which changes the squared prediction
    error by ``S(f) = Σ_{a < f} w``; ``f`` minimises ``S``, midway between the magnitudes it separates
    (``limit`` above the largest), and is 0 where no width lowers ``S``. Noise-free, ``f`` lies between
    the largest magnitude that had no effect and the smallest that had one.
    """
    N, M = a.shape
    valid = np.arange(M) < count[:, None]
    order = np.argsort(np.where(valid, a, np.inf), axis=1)
    a_s = np.take_along_axis(a, order, axis=1)
    w_s = np.where(np.take_along_axis(valid, order, axis=1), np.take_along_axis(w, order, axis=1), 0.0)
    S = np.cumsum(w_s, axis=1)
    j = np.argmin(S, axis=1)
    rows = np.arange(N)
    upper = np.where(j + 1 < count, a_s[rows, np.minimum(j + 1, M - 1)], limit)
    return np.where(S[rows, j] < 0, 0.5 * (a_s[rows, j] + upper), 0.0)


class Identifier:
    """A bank of :func:`rls_update` estimates, one per candidate delay, each with its dead zone (batch ``n``).

    Candidate ``d`` (``0 .. D − 1``, :data:`DELAYS`) takes the input sent ``d`` samples before each
    transition (``u_{k−d}``, zero before the first) through its dead zone ``f̂_d``: its residual is
    ``r_k = x_{k+1} − F_nom(x_k, dz(u_{k−d}, f̂_d))`` on its regressor ``Φ(x_k, dz(u_{k−d}, f̂_d), t_k)``
    (with the drift's columns, ``t_k = k / K``), and its a-priori squared error ``|e|²`` is forgotten
    as the estimate is, ``E_d ← λ E_d + |e|²``. The delay is the candidate of the smallest ``E_d``.

    The dead zone: at each transition candidate ``d`` predicts the sample with each input component
    present and removed; where a component's magnitude ``a = |u_i| / b_i`` is below
    :data:`DEADZONE_LIMIT`, ``(a, w)`` is kept, ``w`` the squared error removing it adds, and
    ``f̂_d`` is :func:`dead_zone_width` of what was kept (not forgotten: the width is fixed). The
    estimate is then updated with the input of the new width.

    Attributes:
        phi: ``φ̂`` ``(n, D, p)``.
        P: the covariances ``(n, D, p, p)``.
        errors: ``E_d`` ``(n, D)``.
        nominal: the nominal model's forgotten squared error ``(n,)`` (``d = 0``, ``φ = 0``, no dead zone).
        width: ``f̂_d`` ``(n, D)``.
        sent: the inputs sent, newest first ``(n, D, 2)`` (clipped: what the env's delay line holds).
        normal: per candidate the forgotten normal equations ``(Σ ΦᵀΦ, Σ Φᵀr, Σ |r|²)``: the squared
            error of any ``φ`` over the past samples.
    """

    def __init__(
        self,
        n: int,
        settings: RLSSettings,
        step: Callable[..., Any],
        bound: tuple[float, float],
        coulomb_speed: float,
        capacity: int,
        delays: int = DELAYS,
    ) -> None:
        from chainedform.controllers.tvlqr import held_input_model

        self.settings = settings
        self._regressor, self._fields = regressor(step)
        self._model = held_input_model(step)
        self.bound = np.asarray(bound, dtype=float)
        self.coulomb_speed = coulomb_speed
        D, p = delays, N_PARAMS
        self.phi = np.zeros((n, D, p))
        self.P = np.zeros((n, D, p, p))
        self.errors = np.zeros((n, D))
        self.nominal = np.zeros(n)
        self.width = np.zeros((n, D))
        self.sent = np.zeros((n, D, 2))
        self.normal = (np.zeros((n, D, p, p)), np.zeros((n, D, p)), np.zeros((n, D)))
        self._a = np.zeros((n, D, capacity))  # the dead zone's evidence: magnitudes and their weights
        self._w = np.zeros((n, D, capacity))
        self._count = np.zeros((n, D), dtype=np.int64)

    def start(self, rows: NDArray[np.int64]) -> None:
        """Sub-envs ``rows`` start an episode: the prior, nothing sent."""
        self.phi[rows] = 0.0
        self.P[rows] = self.settings.prior * np.eye(N_PARAMS)
        for a in (self.errors, self.nominal, self.width, self.sent, self._count, *self.normal):
            a[rows] = 0
        # the dead zone's evidence is read only below its count

    def delay(self, i: int) -> int:
        """Sub-env ``i``'s identified delay: the candidate of the smallest forgotten error."""
        return int(np.argmin(self.errors[i]))

    def fields(self, i: int, params: Any, t: float) -> dict[str, Any]:
        """The perturbation's fields of sub-env ``i``'s identified plant at ``t`` (delay and dead zone included)."""
        d = self.delay(i)
        phi = np.clip(self.phi[i, d], [-0.9, -0.9, -np.inf, 0.0, 0.0, -np.inf, -np.inf, -np.inf], np.inf)
        return {**self._fields(phi, params, t), "delay": d, "deadzone": float(self.width[i, d])}

    def update(
        self,
        rows: NDArray[np.int64],
        x: NDArray[np.float64],
        u: NDArray[np.float64],
        m: NDArray[np.float64],
        t: NDArray[np.float64],
        dt: float,
    ) -> None:
        """One transition of sub-envs ``rows``.

        From the measured ``x`` ``(r, 6)`` under the input ``u`` sent (clipped, ``(r, 2)``) to the
        measured ``m`` ``(r, 6)``, at times ``t = k / K`` ``(r,)`` (``k`` the sample it starts from).
        """
        r, D = len(rows), self.phi.shape[1]
        sent = np.concatenate([u[:, None], self.sent[rows, :-1]], axis=1)  # u_{k−d}, (r, D, 2)
        self.sent[rows] = sent
        sigma, lam = self.settings.noise, self.settings.forgetting
        V = sent[:, :, None, :] * VARIANTS  # (r, D, 4, 2)
        X = np.broadcast_to(x[:, None, None], (r, D, 4, 6)).reshape(-1, 6)
        T = np.broadcast_to(t[:, None, None], (r, D, 4)).reshape(-1)
        flat = V.reshape(-1, 2)
        Mv = np.broadcast_to(m[:, None, None, 3:], (r, D, 4, 3)).reshape(-1, 3)
        R = ((Mv - self._model(X, flat, dt)[:, 3:]) / sigma).reshape(r, D, 4, 3)
        Phi = (self._regressor(X, flat, dt, self.coulomb_speed, T) / sigma).reshape(r, D, 4, 3, N_PARAMS)
        phi = self.phi[rows]
        err = ((R - np.einsum("rdvmp,rdp->rdvm", Phi, phi)) ** 2).sum(-1)  # (r, D, 4)
        a = np.abs(sent) / self.bound  # (r, D, 2)

        def variant(width: NDArray[np.float64]) -> NDArray[np.int64]:
            off = a < width[:, :, None]
            return (off[:, :, 0] * 1 + off[:, :, 1] * 2).astype(np.int64)

        before = variant(self.width[rows])
        self.errors[rows] = lam * self.errors[rows] + np.take_along_axis(err, before[:, :, None], 2)[:, :, 0]
        self.nominal[rows] = lam * self.nominal[rows] + (R[:, 0, 0] ** 2).sum(-1)
        self._evidence(rows, a, err, before)
        v = variant(self.width[rows])[:, :, None, None]
        Rv = np.take_along_axis(R, v, 2)[:, :, 0]  # (r, D, 3)
        Pv = np.take_along_axis(Phi, v[..., None], 2)[:, :, 0]  # (r, D, 3, p)
        flatP = Pv.reshape(r * D, 3, N_PARAMS)
        new, P, _ = rls_update(
            phi.reshape(r * D, -1), self.P[rows].reshape(r * D, N_PARAMS, N_PARAMS), flatP, Rv.reshape(r * D, 3), lam
        )
        self.phi[rows], self.P[rows] = new.reshape(r, D, -1), P.reshape(r, D, N_PARAMS, N_PARAMS)
        A, b, c = self.normal
        A[rows] = lam * A[rows] + np.swapaxes(Pv, -1, -2) @ Pv
        b[rows] = lam * b[rows] + np.einsum("rdmp,rdm->rdp", Pv, Rv)
        c[rows] = lam * c[rows] + (Rv * Rv).sum(-1)

    def _evidence(
        self, rows: NDArray[np.int64], a: NDArray[np.float64], err: NDArray[np.float64], before: NDArray[np.int64]
    ) -> None:
        """Keep each small component's ``(a, w)``; re-estimate the widths that the new evidence contradicts."""
        on = np.stack([before % 2 == 0, before < 2], axis=-1)  # (r, D, 2): acting under the current width
        changed = np.zeros(a.shape[:2], dtype=bool)
        for i in range(2):
            other = (1 - on[:, :, 1 - i]).astype(np.int64) * (2 if i == 0 else 1)  # the other component as classified
            with_i = np.take_along_axis(err, other[:, :, None], 2)[:, :, 0]
            without_i = np.take_along_axis(err, (other + (1 if i == 0 else 2))[:, :, None], 2)[:, :, 0]
            w = without_i - with_i
            keep = (a[:, :, i] > 0) & (a[:, :, i] < DEADZONE_LIMIT) & (self._count[rows] < self._a.shape[2])
            r_i, d_i = np.nonzero(keep)
            n_i = self._count[rows[r_i], d_i]
            self._a[rows[r_i], d_i, n_i] = a[r_i, d_i, i]
            self._w[rows[r_i], d_i, n_i] = w[r_i, d_i]
            self._count[rows[r_i], d_i] += 1
            changed[r_i, d_i] |= (w[r_i, d_i] > 0) != on[r_i, d_i, i]
        r_c, d_c = np.nonzero(changed)
        if len(r_c):
            g = rows[r_c]
            self.width[g, d_c] = dead_zone_width(self._a[g, d_c], self._w[g, d_c], self._count[g, d_c])
