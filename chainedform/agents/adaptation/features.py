"""What the adaptation module sees of an episode's history: least-squares fits that make the plant visible.

Per sample ``i`` of the window (the last ``W`` samples before sample ``k``) and per candidate delay
``d = 0..D``, the nominal model's one-step residual of the input sent ``d`` samples before,

    r_i^d = ẋ_{i+1} − F_nom(m_i, u_{i−d})   (the velocity rows; zero input before the first sample),

is regressed on the identifier's columns ``Φ(m_i, u_{i−d})``
(:func:`~chainedform.controllers.identification.regressor`: the gain errors, the CoP offset, viscous
and Coulomb friction, and the rates of the first three over the episode, their columns times ``i / K``:
a drift) and two more: the gain columns of the small part of the input ``u·1[|u| < c b]`` (``c`` =
:data:`SMALL_INPUT`, a dead zone removes it). The features of the window are, per ``d``, the ridge
solution of those ten columns and the log of its residual sum of squares (the delay shows as the
``d`` that fits best; the dead zone as the small input's coefficient; the noise as the floor of the
fit), then the log of the nominal model's sum of squares, ``k / K`` and ``W_k / K`` (the window's
length there). Pure numpy, batch-first: ``(N, F)`` for ``N`` episodes at one sample ``k``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from chainedform.controllers.identification import N_PARAMS, regressor
from chainedform.controllers.tvlqr import held_input_model

__all__ = ["MAX_DELAY", "N_COLUMNS", "N_FEATURES", "SMALL_INPUT", "FeatureMap", "feature_map"]

MAX_DELAY = 4
"""The candidate delays ``d = 0..MAX_DELAY`` [samples]: the longest a ``-v1`` scenario draws."""

SMALL_INPUT = 0.04
"""``c``: the fraction of the action bound below which an input counts as small (the widest dead zone drawn)."""

NOISE = 2e-3
"""The residual rows' scale (m/s, rad/s), the identifier's default (``RLSSettings.noise``)."""

RIDGE = 1e-6
"""The ridge on the normal equations of the columns scaled to unit norm: a column never excited stays at 0."""

N_COLUMNS = N_PARAMS + 2
"""Regressor columns per candidate delay: the identifier's (their drift rates among them), two small-input columns."""

N_FEATURES = (MAX_DELAY + 1) * (N_COLUMNS + 1) + 3
"""Features of one window."""


@dataclass(frozen=True)
class FeatureMap:
    """The features of one system's windows (:func:`feature_map`).

    Attributes:
        columns: the identifier's regressor ``(x (n, 6), u (n, 2), dt, v_c) -> Φ (n, 3, 5)``.
        model: the nominal model's exact held-input step ``(x (n, 6), u (n, 2), dt) -> (n, 6)``.
        dt: the sample time [s].
        n_samples: ``K = 5T / dt``.
        bound: the action bound per input ``(2,)`` (the larger magnitude of its two bounds).
        coulomb_speed: the friction law's ``v_c``.
        fields: the identifier's map from ``φ`` to a perturbation's fields ``(φ, params, t) -> dict``.
        params: the system's parameters (what ``fields`` reads).
    """

    columns: Any
    model: Any
    dt: float
    n_samples: int
    bound: tuple[float, float]
    coulomb_speed: float
    fields: Any = None
    params: Any = None

    def __call__(self, measured: NDArray[np.float64], applied: NDArray[np.float64], window: int) -> NDArray[np.float64]:
        """The features ``(N, F)`` at sample ``k`` from the history of ``N`` episodes.

        Args:
            measured: the measured states ``(N, k + 1, 6)`` of samples ``0..k``.
            applied: the inputs applied ``(N, k, 2)`` (the actions sent, clipped to the bounds) of samples ``0..k−1``.
            window: ``W``: the samples fitted are the last ``min(W, k)``.
        """
        N, k1, _ = measured.shape
        k = k1 - 1
        w = min(window, k)
        out = np.zeros((N, N_FEATURES))
        out[:, -2], out[:, -1] = k / self.n_samples, w / self.n_samples
        if w == 0:
            return out
        lo = k - w
        x = measured[:, lo:k].reshape(-1, 6)
        v_next = measured[:, lo + 1 : k + 1, 3:].reshape(-1, 3)
        padded = np.concatenate([np.zeros((N, MAX_DELAY, 2)), applied], axis=1)  # zero before the first input
        t = np.broadcast_to(np.arange(lo, k, dtype=np.float64) / self.n_samples, (N, w)).reshape(-1)
        b = np.asarray(self.bound)
        nominal = 0.0
        for d in range(MAX_DELAY + 1):
            u = padded[:, MAX_DELAY + lo - d : MAX_DELAY + k - d].reshape(-1, 2)
            r = (v_next - self.model(x, u, self.dt)[:, 3:]) / NOISE
            Phi = self.columns(x, u, self.dt, self.coulomb_speed, t) / NOISE
            small = self.columns(x, np.where(np.abs(u) < SMALL_INPUT * b, u, 0.0), self.dt, self.coulomb_speed, t)
            A = np.concatenate([Phi, small[:, :, :2] / NOISE], axis=2)
            A = A.reshape(N, w * 3, N_COLUMNS)
            r = r.reshape(N, w * 3)
            phi, rss = _ridge(A, r)
            first = d * (N_COLUMNS + 1)
            out[:, first : first + N_COLUMNS] = phi
            out[:, first + N_COLUMNS] = np.log10(rss / (3 * w) + 1e-12)
            if d == 0:
                nominal = np.log10((r * r).sum(1) / (3 * w) + 1e-12)
        out[:, -3] = nominal
        return out


def _ridge(A: NDArray[np.float64], r: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The ridge solutions ``(N, p)`` of ``A φ ≈ r`` (``A`` ``(N, m, p)``, columns scaled to unit norm), their RSS."""
    scale = np.sqrt((A * A).sum(1)) + 1e-12  # (N, p)
    As = A / scale[:, None, :]
    G = np.swapaxes(As, 1, 2) @ As + RIDGE * np.eye(A.shape[2])
    phi_s = np.linalg.solve(G, np.einsum("nmp,nm->np", As, r)[..., None])[..., 0]
    e = r - np.einsum("nmp,np->nm", As, phi_s)
    return phi_s / scale, (e * e).sum(1)


def feature_map(view: Any) -> FeatureMap:
    """The :class:`FeatureMap` of the system and task of ``view`` (an env or a sub-env view)."""
    system, cfg = view.system, view.cfg
    columns, fields = regressor(system.nominal_step)
    bound = tuple(max(-lo, hi) for lo, hi in zip(cfg.action_low, cfg.action_high, strict=True))
    return FeatureMap(
        columns,
        held_input_model(system.nominal_step),
        float(cfg.dt),
        int(cfg.n_samples),
        (float(bound[0]), float(bound[1])),
        float(view.params.coulomb_speed),
        fields,
        view.params,
    )
