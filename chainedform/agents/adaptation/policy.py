"""``tvlqr-learned``: ``tvlqr-oracle``'s law on the adaptation module's estimate of the plant.

Until the first plan-step boundary the policy is ``tvlqr``. At each boundary ``k = jT/dt``
(``j = 1..4``) the module estimates the episode's plant vector from the history so far
(:meth:`~chainedform.agents.adaptation.estimator.PlantEstimator.estimate`; from boundary
:data:`POSTERIOR_FROM` on, it is refined by the least-squares fit of the whole history, its delay and dead zone
chosen as the identifier's bank chooses them, with the network's estimate as the prior,
:mod:`~chainedform.agents.adaptation.refine`), the vector is read as a perturbation
(:func:`~chainedform.agents.adaptation.estimator.vector_perturbation`) and, where it moved, the
controller is rebuilt on it as ``tvlqr-adaptive`` rebuilds its own:
:func:`~chainedform.agents.policies.adaptive.compensated_tvlqrs` from the measured start, aimed
from the current sample and state, followed from the current sample, its predictor seeded with the
inputs in flight. Given the true vector from the start (``estimator=TruePlant(...)``, ``first=0``)
it is ``tvlqr-oracle``, input for input.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from chainedform.agents.adaptation.estimator import (
    Estimator,
    check_plant_vector,
    env_id_of,
    load_estimator,
    shipped_estimator,
    vector_perturbation,
)
from chainedform.agents.policies.adaptive import compensated_tvlqrs
from chainedform.agents.policies.baselines import ObservedTVLQRPolicy, measured_start
from chainedform.envs.task import plan_step_at
from chainedform.scenarios import PLANT_FIELDS
from chainedform.types import SampledController

__all__ = ["POSTERIOR_FROM", "LearnedTVLQRPolicy"]

BOUNDARIES = 4
"""The plan-step boundaries ``k = jT/dt``, ``j = 1..BOUNDARIES``, at which the estimate is renewed."""


POSTERIOR_FROM = 2
"""The first boundary at which a network's estimate is refined (:func:`~chainedform.agents.adaptation.refine.posterior`;
chosen on validation episodes, see the theory page of the adaptation module)."""


class LearnedTVLQRPolicy(ObservedTVLQRPolicy):
    """``tvlqr-learned``: ``tvlqr``, then ``tvlqr-oracle``'s law on the estimated plant from the first boundary.

    It records every sample's measurement and applied input, so it must be asked at every sample of an
    episode (as ``tvlqr-observer``).

    Args:
        env: the env (see :func:`~chainedform.agents.policies.expert.expert_views`).
        estimator: the adaptation module: an :class:`~chainedform.agents.adaptation.estimator.Estimator`,
            the path of an estimator file, or None: the one shipped for the env id.
        first: the first boundary ``j`` at which the estimate is used, in ``0..4`` (0: from the start, on the
            estimate of the empty history: with :class:`~chainedform.agents.adaptation.estimator.TruePlant`,
            ``tvlqr-oracle``).
        posterior_from: the first boundary at which a shipped or loaded module's estimate is refined
            (:class:`~chainedform.agents.adaptation.refine.PosteriorEstimator`), in ``1..5`` (5: never);
            an estimator object given is used as it is.
        Q, R, Qf: ``tvlqr``'s weights.
    """

    kind = "tvlqr-learned"

    def __init__(
        self,
        env: Any,
        estimator: Estimator | str | Path | None = None,
        first: int = 1,
        Q: ArrayLike | None = None,
        R: ArrayLike | None = None,
        Qf: ArrayLike | None = None,
        posterior_from: int = POSTERIOR_FROM,
    ) -> None:
        from chainedform.agents.adaptation.refine import PosteriorEstimator

        super().__init__(env, 1.0, Q, R, Qf)
        if isinstance(posterior_from, bool) or posterior_from not in range(1, BOUNDARIES + 2):
            raise ValueError(f"posterior_from must be a boundary in 1..{BOUNDARIES + 1}, got {posterior_from!r}")
        if isinstance(first, bool) or first not in range(BOUNDARIES + 1):
            raise ValueError(f"first must be a boundary in 0..{BOUNDARIES}, got {first!r}")
        self.first = int(first)
        if estimator is None:
            env_id = env_id_of(env)
            if env_id is None:
                raise ValueError("tvlqr-learned needs a registered env (its id names the shipped estimator)")
            estimator = shipped_estimator(env_id, env)
        elif isinstance(estimator, (str, Path)):
            estimator = load_estimator(estimator, env)
        else:
            posterior_from = BOUNDARIES + 1
        if posterior_from <= BOUNDARIES:
            per_step = self.views[0].cfg.n_samples // 5
            estimator = PosteriorEstimator(estimator, posterior_from * per_step)
        self.estimator: Estimator = estimator
        cfg = self.views[0].cfg
        n, K = len(self.views), cfg.n_samples
        self._rows = {id(v): i for i, v in enumerate(self.views)}
        self._m = np.zeros((n, K + 1, 6))  # the measurements of the episode so far
        self._u = np.zeros((n, K, 2))  # the inputs applied (sent, clipped)
        self._start_m = np.zeros((n, 3))
        self._planned = np.full((n, len(PLANT_FIELDS)), np.nan)  # the vector the current plan is on (nan: tvlqr's)

    def _key(self, view: Any) -> Hashable | None:
        return None  # re-planned within the episode: never reused

    def planned(self, i: int = 0) -> NDArray[np.float64] | None:
        """The plant vector sub-env ``i``'s current controller is built on (None: ``tvlqr``'s nominal plan)."""
        v = self._planned[i]
        return None if np.isnan(v).any() else v.copy()

    def history(self, i: int = 0) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Sub-env ``i``'s history: the measurements ``(K + 1, 6)``, the applied inputs ``(K, 2)`` (zeros ahead)."""
        return self._m[i].copy(), self._u[i].copy()

    def _make_many(self, views: list[Any]) -> list[SampledController]:
        rows = [self._rows[id(v)] for v in views]
        self._planned[rows] = np.nan  # (a vector env's episodes are built before their first sample is recorded)
        if self.first > 0:
            return super()._make_many(views)
        for v, i in zip(views, rows, strict=True):
            self._m[i, 0] = v.measured_state
        vectors = self._estimates(rows, 0)
        starts = [measured_start(v, self.kind) for v in views]
        perts = [vector_perturbation(v) for v in vectors]
        self._planned[rows] = vectors
        return compensated_tvlqrs(views, perts, starts, self.Q, self.R, self.Qf)  # type: ignore[return-value]

    def _estimates(self, rows: list[int], k: int) -> NDArray[np.float64]:
        """The estimator's vectors ``(n, 9)`` of sub-envs ``rows`` at sample ``k``, checked."""
        r = np.asarray(rows)
        return check_plant_vector(self.estimator.estimate(self._m[r, : k + 1], self._u[r, :k], r)).reshape(len(r), -1)

    def _start(self, rows: NDArray[np.int64]) -> None:
        for i in rows.tolist():
            m = self.views[i].measured_state
            self._m[i] = 0.0
            self._u[i] = 0.0
            self._m[i, 0] = m
            self._start_m[i] = m[:3]

    def _advance(
        self,
        rows: NDArray[np.int64],
        applied: NDArray[np.float64],
        measured: NDArray[np.float64],
        system: Any,
        dt: float,
    ) -> NDArray[np.float64]:
        """Record the samples of sub-envs ``rows``; at a boundary, estimate and re-plan."""
        cfg = self.views[0].cfg
        k = np.array([self.views[i].sample_index for i in rows.tolist()])
        self._u[rows, k - 1] = applied
        self._m[rows, k] = measured
        due = plan_step_at(k, cfg.n_samples) >= max(self.first, 1)
        for kb in np.unique(k[due]).tolist():
            self._replan(rows[due & (k == kb)].tolist(), int(kb))
        return measured

    def _replan(self, rows: list[int], k: int) -> None:
        """Rebuild sub-envs ``rows``' controllers at sample ``k`` on their estimates, where these moved."""
        vectors = self._estimates(rows, k)
        moved = [j for j, i in enumerate(rows) if not np.array_equal(vectors[j], self._planned[i])]
        if not moved:
            return
        which = [rows[j] for j in moved]
        for i in which:
            self.controller(i)  # the episode's own controller slot, before it is replaced
        views = [self.views[i] for i in which]
        perts = [vector_perturbation(vectors[j]) for j in moved]
        starts = [tuple(self._start_m[i]) for i in which]
        now: list[tuple[int, Sequence[float]]] = [(k, tuple(map(float, self._m[i, k]))) for i in which]
        flights = [self._in_flight(i, k, p.delay) for i, p in zip(which, perts, strict=True)]
        built = compensated_tvlqrs(views, perts, starts, self.Q, self.R, self.Qf, now, flights)
        for j, i, c in zip(moved, which, built, strict=True):
            self._controllers[i] = c
            self._planned[i] = vectors[j]

    def _in_flight(self, i: int, k: int, d: int) -> dict[int, tuple[float, float]]:
        """The inputs sub-env ``i`` sent (clipped) over the ``d`` samples before ``k``: acting still, with a delay."""
        return {s: (float(self._u[i, s, 0]), float(self._u[i, s, 1])) for s in range(max(k - d, 0), k)}
