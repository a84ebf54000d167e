"""The network's estimate as the prior of a least-squares fit of the history, the identifier's bank around it.

The identifier's regressor is linear in ``φ = (γ1, γ2, η, b, c, γ1', γ2', η')``
(:func:`~chainedform.controllers.identification.regressor`) once the input that acted is known; the
delay and the dead zone make it unknown. Per episode and candidate ``(d, f)``: the input that acted is
``ũ_i = dz(u_{i−d}, f b)``, the residuals ``r_i = ẋ_{i+1} − F_nom(m_i, ũ_i)`` of every sample of the
history (divided by ``σ_0`` = :data:`~chainedform.agents.adaptation.features.NOISE`) are regressed on
``A_i = Φ(m_i, ũ_i, i / K) / σ_0`` with the network's estimate ``φ_0`` as a Gaussian prior of standard
deviations ``s`` (the network's validation error per entry, carried into ``φ``):

    φ̂ = (AᵀA / σ̂² + S⁻²)⁻¹ (Aᵀr / σ̂² + S⁻² φ_0),

``σ̂²`` the history's own noise (:func:`_fit`): a noise-free history decides what it excites, the prior
keeps what it does not (the first gain before step 2). The candidates (:data:`BANK`) are the network's
delay ``d̂`` and its neighbours, each through the network's dead zone and through none; the fit with the
smallest residual is taken, its dead zone read from the history as the identifier reads its own
(:func:`~chainedform.controllers.identification.dead_zone_width`), and the chosen candidate fitted again
with the Coulomb friction's column at the fitted CoP offset. The fit's plant (the identifier's map from
``φ``, a drift's line read at the history's centre) replaces the mismatch, the drift, the gains and the
friction, the candidate's delay and dead zone the network's.

:class:`FamilyPrior` puts ``family``'s prior in the network's place: the same fit with no learning.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from chainedform.agents.adaptation.features import MAX_DELAY, NOISE, FeatureMap
from chainedform.controllers.identification import DEADZONE_LIMIT, N_PARAMS, dead_zone_width
from chainedform.scenarios import PLANT_FIELDS, PLANT_SCALES, plant_vector

__all__ = ["BANK", "FamilyPrior", "PosteriorEstimator", "posterior", "prior_in_phi"]

WEAK = 1e-6
"""The prior's precision is multiplied by this in the fit that estimates the rows' noise."""

NOISE_FLOOR = 1e-6
"""The smallest noise of the rows assumed, in the units of :data:`~chainedform.agents.adaptation.features.NOISE`."""

OFFSET_PASSES = 1
"""Fits with the Coulomb friction's column at the last fit's CoP offset (on the validation `family` episodes
one: 3.2e-5 median, three: 3.8e-5)."""

BANK: dict[str, Any] = {"delays": 1, "dead_zones": True}
"""The candidates :class:`PosteriorEstimator` fits (chosen on validation episodes, see the theory page)."""

_LOW = np.array([-0.9, -0.9, -np.inf, 0.0, 0.0, -np.inf, -np.inf, -np.inf])
"""The identifier's clip of ``φ``: gains above 0.1, friction non-negative."""


def prior_in_phi(
    vectors: NDArray[np.float64], sd: NDArray[np.float64], L: float, t: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``φ_0`` ``(N, 8)`` of plant vectors and its standard deviations ``(8,)``, linearised at ``t``.

    ``g2' = g2 / (1 + ρ(t))``, ``η = −ρ(t) g2'(t) L`` with ``ρ(t) = ρ_0 + R t``; ``sd`` is the vectors'
    error per entry (9,) in the vector's units.
    """
    v = vectors * np.asarray(PLANT_SCALES)
    s = sd * np.asarray(PLANT_SCALES)
    rho0, R, g1, g2 = v[:, 0], v[:, 8], 1.0 + v[:, 3], 1.0 + v[:, 4]
    rho = rho0 + R * t
    g2p = g2 / (1.0 + rho)
    g2p_rate = -g2 * R / (1.0 + rho) ** 2
    eta = -rho * g2p * L
    eta_rate = -g2 * L * R / (1.0 + rho) ** 2
    phi = np.stack(
        [g1 - 1.0, g2p - 1.0 - g2p_rate * t, eta - eta_rate * t, v[:, 1], v[:, 2],
         np.zeros_like(g1), g2p_rate, eta_rate], axis=1,
    )  # fmt: skip
    s_phi = np.array([s[3], np.hypot(s[4], s[0]), L * s[0], s[1], s[2], 1e-4, s[8], L * s[8]])
    return phi, s_phi


def _fit(
    A: NDArray[np.float64], r: NDArray[np.float64], phi0: NDArray[np.float64], prec: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The posterior means ``(N, p)`` of ``A φ ≈ r`` under the prior ``N(φ_0, diag(1/prec))``, the noise estimated.

    The rows' noise is the residual's (``σ̂² = RSS / (m − p)`` of the fit with the prior's precision
    times :data:`WEAK`, at least :data:`NOISE_FLOOR`² in the rows' units): the history's own noise
    weighs the data against the prior, so a noise-free history decides every parameter it excites.
    Returns the means and their residual sums of squares ``(N,)``.
    """
    AtA = np.swapaxes(A, 1, 2) @ A
    Atr = np.einsum("nmp,nm->np", A, r)

    def solve(scale: NDArray[np.float64]) -> NDArray[np.float64]:
        G = AtA / scale[:, None, None] + prec[:, None, :] * np.eye(A.shape[2])
        return np.linalg.solve(G, (Atr / scale[:, None] + phi0 * prec)[..., None])[..., 0]

    def rss(phi: NDArray[np.float64]) -> NDArray[np.float64]:
        e = r - np.einsum("nmp,np->nm", A, phi)
        return np.asarray((e * e).sum(1), dtype=np.float64)

    weak = solve(np.full(len(A), WEAK))  # the data weighed 1/WEAK times the prior: the prior times WEAK
    s2 = np.maximum(rss(weak) / max(A.shape[1] - A.shape[2], 1), NOISE_FLOOR**2)
    phi = solve(s2)
    return phi, rss(phi)


def _acted(
    applied: NDArray[np.float64], delay: NDArray[np.int64], width: NDArray[np.float64], bound: Any
) -> NDArray[np.float64]:
    """The inputs that acted ``(N, k, 2)``: ``dz(u_{i−d}, f b)`` per episode (zero before the first)."""
    N, k, _ = applied.shape
    padded = np.concatenate([np.zeros((N, MAX_DELAY, 2)), applied], axis=1)
    idx = MAX_DELAY + np.arange(k)[None, :] - delay[:, None]  # (N, k): u_{i−d}
    u = np.take_along_axis(padded, idx[:, :, None], axis=1)
    return np.where(np.abs(u) < width[:, None, None] * np.asarray(bound), 0.0, u)


def _rows(
    fmap: FeatureMap, measured: NDArray[np.float64], u: NDArray[np.float64], offset: NDArray[np.float64] | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The regressor ``A`` ``(N, 3k, 8)`` and residuals ``r`` ``(N, 3k)`` of the inputs ``u`` ``(N, k, 2)`` that acted.

    ``r_i = ẋ_{i+1} − F_nom(m_i, u_i)``, ``A_i = Φ(m_i, u_i, i / K)`` (at the CoP offsets ``offset``
    ``(N k,)`` of the rows when given), both divided by :data:`NOISE`.
    """
    N, k, _ = u.shape
    x, u = measured[:, :k].reshape(-1, 6), u.reshape(-1, 2)
    t = np.broadcast_to(np.arange(k, dtype=np.float64) / fmap.n_samples, (N, k)).reshape(-1)
    r = (measured[:, 1:, 3:].reshape(-1, 3) - fmap.model(x, u, fmap.dt)[:, 3:]) / NOISE
    A = fmap.columns(x, u, fmap.dt, fmap.coulomb_speed, t, offset) / NOISE
    return A.reshape(N, 3 * k, N_PARAMS), r.reshape(N, 3 * k)


def _width_read(
    fmap: FeatureMap, measured: NDArray[np.float64], u0: NDArray[np.float64], phi: NDArray[np.float64]
) -> NDArray[np.float64]:
    """The dead zone ``(N,)`` the identifier reads (:func:`~chainedform.controllers.identification.dead_zone_width`).

    The evidence of each input component of ``u0`` ``(N, k, 2)`` (the inputs before a dead zone) below
    :data:`~chainedform.controllers.identification.DEADZONE_LIMIT` of its bound: how much worse the fit
    ``φ`` ``(N, 8)`` predicts the sample with it removed than with it acting.
    """
    N, k, _ = u0.shape

    def errors(u: NDArray[np.float64]) -> NDArray[np.float64]:  # each sample's squared error (N, k)
        A, r = _rows(fmap, measured, u)
        e = (r - np.einsum("nmp,np->nm", A, phi)).reshape(N, k, 3)
        return np.asarray((e * e).sum(-1), dtype=np.float64)

    on = errors(u0)
    magnitude, worse = [], []
    for i in range(2):
        off = u0.copy()
        off[:, :, i] = 0.0
        a = np.abs(u0[:, :, i]) / fmap.bound[i]
        kept = (a > 0) & (a < DEADZONE_LIMIT)
        magnitude.append(np.where(kept, a, DEADZONE_LIMIT))  # the rest: no evidence (w = 0) at the limit
        worse.append(np.where(kept, errors(off) - on, 0.0))
    return dead_zone_width(np.concatenate(magnitude, 1), np.concatenate(worse, 1), np.full(N, 2 * k))


def posterior(
    fmap: FeatureMap,
    measured: NDArray[np.float64],
    applied: NDArray[np.float64],
    vectors: NDArray[np.float64],
    sd: NDArray[np.float64],
    delays: int = 0,
    dead_zones: bool = False,
) -> NDArray[np.float64]:
    """The estimates ``vectors`` ``(N, 9)`` with their linear entries the posterior mean (see the module).

    Each fit weighs the history by its own noise (:func:`_fit`); a drift's line is read at the
    history's centre (the identifier's tangent). With ``delays`` or ``dead_zones`` the delay and
    the dead zone are chosen too, as the identifier's bank chooses them: the candidate whose fit
    leaves the smallest residual; then the Coulomb friction's column is taken at the fitted CoP
    offset and the chosen candidate fitted again.

    Args:
        fmap: the feature map of the env (its regressor, nominal model and map to a perturbation).
        measured: the measured states ``(N, k + 1, 6)``.
        applied: the inputs applied ``(N, k, 2)``.
        vectors: the network's estimates ``(N, 9)``.
        sd: the network's error per entry ``(9,)`` (the vector's units): the prior's spread.
        delays: the candidate delays are the network's ``d̂`` and those within ``delays`` samples of it
            (in ``0..MAX_DELAY``; 0: ``d̂`` alone).
        dead_zones: each candidate delay through the network's dead zone ``f̂`` and through none; then
            the chosen one's width read from the history as the identifier reads it
            (:func:`~chainedform.controllers.identification.dead_zone_width`), kept where its fit is
            no worse.
    """
    from chainedform.agents.adaptation.estimator import vector_perturbation

    N, k1, _ = measured.shape
    k = k1 - 1
    if k == 0 or fmap.fields is None:
        return vectors
    scales = np.asarray(PLANT_SCALES)
    d_hat = np.clip(np.rint(vectors[:, 6] * scales[6]), 0, MAX_DELAY).astype(np.int64)
    width = np.clip(vectors[:, 7] * scales[7], 0.0, 0.5)
    tc = (k - 1) / (2 * fmap.n_samples)  # the history's centre: where a line fitted to a curve is its tangent
    phi0, s_phi = prior_in_phi(vectors, sd, float(fmap.params.L_cop), tc)
    prec = np.broadcast_to(1.0 / s_phi**2, (N, N_PARAMS))
    best_rss, best_phi = np.full(N, np.inf), np.zeros((N, N_PARAMS))
    best_delay, best_width = d_hat.copy(), width.copy()
    zero = np.zeros(N)
    for offset in range(-delays, delays + 1):
        d = np.clip(d_hat + offset, 0, MAX_DELAY)
        for f in (width, zero) if dead_zones else (width,):
            phi, rss = _fit(*_rows(fmap, measured, _acted(applied, d, f, fmap.bound)), phi0, prec)
            take = rss < best_rss
            best_rss[take], best_phi[take], best_delay[take], best_width[take] = rss[take], phi[take], d[take], f[take]
    if dead_zones:
        read = _width_read(fmap, measured, _acted(applied, best_delay, zero, fmap.bound), best_phi)
        phi, rss = _fit(*_rows(fmap, measured, _acted(applied, best_delay, read, fmap.bound)), phi0, prec)
        take = rss <= best_rss
        best_phi[take], best_width[take] = phi[take], read[take]
    # the Coulomb friction acts on the true CoP: its column at the fitted offsets δ_i = η(t_i) / g2'(t_i)
    t = np.arange(k, dtype=np.float64)[None, :] / fmap.n_samples
    acted = _acted(applied, best_delay, best_width, fmap.bound)
    for _ in range(OFFSET_PASSES):
        g2p = np.maximum(1.0 + best_phi[:, 1, None] + best_phi[:, 6, None] * t, 0.1)
        delta = ((best_phi[:, 2, None] + best_phi[:, 7, None] * t) / g2p).reshape(-1)
        best_phi, _ = _fit(*_rows(fmap, measured, acted, delta), phi0, prec)
    out = vectors.copy()
    out[:, 6], out[:, 7] = best_delay / scales[6], best_width / scales[7]
    for n in range(N):
        pert = vector_perturbation(out[n])
        fields = fmap.fields(np.clip(best_phi[n], _LOW, np.inf), fmap.params, tc)
        fitted = plant_vector(replace(pert, **fields))
        out[n, [0, 1, 2, 3, 4, 8]] = fitted[[0, 1, 2, 3, 4, 8]]
    return out


class PosteriorEstimator:
    """An estimator whose linear entries are :func:`posterior`'s from sample ``start`` on.

    Args:
        base: the network (:class:`~chainedform.agents.adaptation.estimator.PlantEstimator`); its
            metadata's ``validation_errors`` (times the prior's spread) are the prior's spread.
        start: the first sample at which the posterior replaces the network's linear entries.
        bank: :func:`posterior`'s ``delays`` and ``dead_zones`` (default :data:`BANK`).
    """

    def __init__(self, base: Any, start: int, **bank: Any) -> None:
        self.base = base
        self.start = int(start)
        self.bank = {**BANK, **bank}
        errors = np.array([base.meta["validation_errors"][f] for f in PLANT_FIELDS])
        self.sd = errors * np.asarray(base.meta["prior_spread"])

    def estimate(self, measured: Any, applied: Any, rows: Any = None) -> NDArray[np.float64]:
        """As the network's, refined where the history reaches ``start``."""
        v = self.base.estimate(measured, applied, rows)
        m, u = np.asarray(measured, dtype=np.float64), np.asarray(applied, dtype=np.float64)
        one = m.ndim == 2
        if m.shape[-2] - 1 < self.start:
            return v
        if one:
            return posterior(self.base.features, m[None], u[None], v[None], self.sd, **self.bank)[0]
        return posterior(self.base.features, m, u, v, self.sd, **self.bank)


class FamilyPrior:
    """No network: the family's prior itself as the estimate (its mean, its spread as the error).

    :class:`PosteriorEstimator` over it is the refinement's least squares with the family's prior in
    place of the network's estimate: a model-based identifier, the ablation that says what the
    network adds.

    Args:
        features: the env's feature map (:func:`~chainedform.agents.adaptation.features.feature_map`).
        mean: the prior's mean plant vector ``(9,)``; its delay entry is rounded to a whole delay.
        spread: the prior's standard deviation per entry ``(9,)``.
    """

    def __init__(self, features: FeatureMap, mean: Any, spread: Any) -> None:
        self.features = features
        self.mean = np.asarray(mean, dtype=np.float64).copy()
        scale = PLANT_SCALES[6]
        self.mean[6] = np.rint(self.mean[6] * scale) / scale
        self.meta = {"validation_errors": dict.fromkeys(PLANT_FIELDS, 1.0), "prior_spread": list(map(float, spread))}

    def estimate(self, measured: Any, applied: Any, rows: Any = None) -> NDArray[np.float64]:
        """The prior's mean, whatever the history: ``(N, 9)`` (``(9,)`` for one episode)."""
        m = np.asarray(measured)
        return self.mean.copy() if m.ndim == 2 else np.tile(self.mean, (m.shape[0], 1))
