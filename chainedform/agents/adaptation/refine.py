"""The network's estimate as the prior of a least-squares fit of the linear parameters (a posterior mean).

The identifier's regressor is linear in ``φ = (γ1, γ2, η, b, c, γ1', γ2', η')``
(:func:`~chainedform.controllers.identification.regressor`) once the input that acted is known; the
delay and the dead zone make it unknown, and the network reads them. So, per episode, with the
estimate's delay ``d̂`` and dead zone ``f̂``: the input that acted is ``ũ_i = dz(u_{i−d̂}, f̂ b)``, the
residuals ``r_i = ẋ_{i+1} − F_nom(m_i, ũ_i)`` of every sample of the history (divided by ``σ``) are
regressed on ``Φ(m_i, ũ_i, i / K) / σ`` with the network's estimate ``φ_0`` as a Gaussian prior of
standard deviations ``s`` (the network's validation error per entry, carried into ``φ``):

    φ̂ = (AᵀA + S⁻²)⁻¹ (Aᵀr + S⁻² φ_0),

and the fit's plant (the identifier's map from ``φ`` to the mismatch, the drift, the gains and the
friction at ``t = k / K``) replaces those entries. Where the history excites a parameter the data
decide; where it does not (the first gain before step 2), the network does.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from chainedform.agents.adaptation.features import MAX_DELAY, NOISE, FeatureMap
from chainedform.controllers.identification import N_PARAMS
from chainedform.scenarios import PLANT_FIELDS, PLANT_SCALES, plant_vector

__all__ = ["PosteriorEstimator", "posterior", "prior_in_phi"]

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


def posterior(
    fmap: FeatureMap,
    measured: NDArray[np.float64],
    applied: NDArray[np.float64],
    vectors: NDArray[np.float64],
    sd: NDArray[np.float64],
) -> NDArray[np.float64]:
    """The estimates ``vectors`` ``(N, 9)`` with their linear entries the posterior mean (see the module).

    Args:
        fmap: the feature map of the env (its regressor, nominal model and map to a perturbation).
        measured: the measured states ``(N, k + 1, 6)``.
        applied: the inputs applied ``(N, k, 2)``.
        vectors: the network's estimates ``(N, 9)``.
        sd: the network's error per entry ``(9,)`` (the vector's units): the prior's spread.
    """
    from chainedform.agents.adaptation.estimator import vector_perturbation

    N, k1, _ = measured.shape
    k = k1 - 1
    if k == 0 or fmap.fields is None:
        return vectors
    scales = np.asarray(PLANT_SCALES)
    delay = np.clip(np.rint(vectors[:, 6] * scales[6]), 0, MAX_DELAY).astype(np.int64)
    width = np.clip(vectors[:, 7] * scales[7], 0.0, 0.5)
    padded = np.concatenate([np.zeros((N, MAX_DELAY, 2)), applied], axis=1)
    idx = MAX_DELAY + np.arange(k)[None, :] - delay[:, None]  # (N, k): u_{i−d̂}
    u = np.take_along_axis(padded, idx[:, :, None], axis=1)
    u = np.where(np.abs(u) < width[:, None, None] * np.asarray(fmap.bound), 0.0, u).reshape(-1, 2)
    x = measured[:, :k].reshape(-1, 6)
    t = np.broadcast_to(np.arange(k, dtype=np.float64) / fmap.n_samples, (N, k)).reshape(-1)
    r = ((measured[:, 1:, 3:].reshape(-1, 3) - fmap.model(x, u, fmap.dt)[:, 3:]) / NOISE).reshape(N, 3 * k)
    A = (fmap.columns(x, u, fmap.dt, fmap.coulomb_speed, t) / NOISE).reshape(N, 3 * k, N_PARAMS)
    tk = k / fmap.n_samples
    phi0, s_phi = prior_in_phi(vectors, sd, float(fmap.params.L_cop), tk)
    prec = 1.0 / s_phi**2
    G = np.swapaxes(A, 1, 2) @ A + np.diag(prec)
    b = np.einsum("nmp,nm->np", A, r) + phi0 * prec
    phi = np.linalg.solve(G, b[..., None])[..., 0]
    out = vectors.copy()
    for n in range(N):
        pert = vector_perturbation(vectors[n])
        fields = fmap.fields(np.clip(phi[n], _LOW, np.inf), fmap.params, tk)
        fitted = plant_vector(replace(pert, **fields))
        out[n, [0, 1, 2, 3, 4, 8]] = fitted[[0, 1, 2, 3, 4, 8]]
    return out


class PosteriorEstimator:
    """An estimator whose linear entries are :func:`posterior`'s from sample ``start`` on.

    Args:
        base: the network (:class:`~chainedform.agents.adaptation.estimator.PlantEstimator`); its
            metadata's ``validation_errors`` (times the prior's spread) are the prior's spread.
        start: the first sample at which the posterior replaces the network's linear entries.
    """

    def __init__(self, base: Any, start: int) -> None:
        self.base = base
        self.start = int(start)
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
            return posterior(self.base.features, m[None], u[None], v[None], self.sd)[0]
        return posterior(self.base.features, m, u, v, self.sd)
