"""The model-based baselines a control engineer tries first (SPEC §6), as policies on chainedform envs.

* :class:`ReplanPolicy` (``replan``): the sampled-data-aware expert (SPEC §5) planned at reset from
  the *measured* start instead of the nominal one. It removes every error whose only cause is a
  wrong belief about the start (``theta-error``, ``start-error``).
* :class:`TVLQRPolicy` (``tvlqr``): time-varying LQR along the re-planned expert's nominal rollout
  ``x̄_k, ū_k``: the exact held-input step linearised about it, the backward Riccati recursion,
  and ``u_k = clip(ū_k − G_k (x_k − x̄_k))`` (:mod:`chainedform.controllers.tvlqr`). Every
  coordinate's error is corrected over the horizon, not only the active one.

Both read the env like :class:`~chainedform.agents.ExpertPolicy` (single envs, native and sync
vector envs, SB3 ``VecEnv``) and build their controller once per episode, at its first step.
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from chainedform.agents.expert_policy import ExpertPolicy, ViewPolicy
from chainedform.controllers.tvlqr import TVLQR, held_input_model, tvlqr_for
from chainedform.types import SampledController

__all__ = ["ReplanPolicy", "TVLQRPolicy", "measured_start"]


def measured_start(view: Any, policy: str) -> tuple[float, float, float]:
    """The positions measured at the start of ``view``'s episode (where a baseline plans from).

    Raises:
        ValueError: the episode has already begun (the start is no longer measured).
    """
    if view.sample_index != 0:
        raise ValueError(
            f"{policy} plans from the measured start, so it must act from the first step of an episode "
            f"(this one is at sample {view.sample_index}): build the policy before the episode's first step"
        )
    m = view.measured_state
    return (float(m[0]), float(m[1]), float(m[2]))


class ReplanPolicy(ExpertPolicy):
    """``replan``: the sampled-data-aware expert planned from the measured start at reset.

    Args:
        env: the env (see :func:`~chainedform.agents.expert_views`).
        kp: PD proportional gain.
        kd: PD derivative gain.
        c: transition value of the plan.
    """

    def __init__(self, env: Any, kp: float = 1.0, kd: float = 1.0, c: float = 1.0) -> None:
        super().__init__(env, theta_aware=True, kp=kp, kd=kd, c=c)

    def _key(self, view: Any) -> Hashable | None:
        cfg = view.cfg
        return (measured_start(view, "replan"), tuple(map(float, view.target)), cfg.T, cfg.dt)

    def _make(self, view: Any) -> SampledController:
        start = measured_start(view, "replan")
        return view.make_expert(self.theta_aware, self.kp, self.kd, self.c, start=start)  # type: ignore[no-any-return]


class TVLQRPolicy(ViewPolicy):
    """``tvlqr``: time-varying LQR along the re-planned expert's nominal rollout (SPEC §6).

    The reference ``x̄, ū`` is the sampled-data-aware expert, planned from the measured start (at
    rest), run on the nominal model's exact held-input step; the gains come from the Riccati
    recursion of the step's Jacobians along it, with weights ``Q`` (state), ``R`` (input) and
    ``Q_f`` (terminal state). Defaults: the system's own (:attr:`System.lqr_weights`, chosen on
    validation episodes by ``benchmarks/tune_tvlqr.py``).

    Args:
        env: the env (see :func:`~chainedform.agents.expert_views`).
        Q: running state weight: a number, 6 diagonal entries or a 6×6 matrix (None: the system's).
        R: input weight: a number, 2 diagonal entries or a 2×2 matrix, positive definite.
        Qf: terminal weight, as ``Q``.
    """

    def __init__(self, env: Any, Q: ArrayLike | None = None, R: ArrayLike | None = None, Qf: ArrayLike | None = None):
        super().__init__(env)
        from chainedform.controllers.tvlqr import check_weights

        view = self.views[0]
        q, r, qf = view.system.lqr_weights
        self.Q = q if Q is None else Q
        self.R = r if R is None else R
        self.Qf = qf if Qf is None else Qf
        check_weights(self.Q, self.R, self.Qf)  # a bad weight is refused here, not at the first step

    def _key(self, view: Any) -> Hashable | None:
        cfg = view.cfg
        return (measured_start(view, "tvlqr"), tuple(map(float, view.target)), cfg.T, cfg.dt)

    def _make(self, view: Any) -> SampledController:
        return self._make_many([view])[0]

    def _make_many(self, views: list[Any]) -> list[SampledController]:
        """The episodes' TV-LQRs, their references and Riccati recursions batched over ``views``."""
        starts = [measured_start(v, "tvlqr") for v in views]
        cfg = views[0].cfg
        experts = [v.make_expert(True, start=s) for v, s in zip(views, starts, strict=True)]
        x0 = np.array([[*s, 0.0, 0.0, 0.0] for s in starts])
        both = tvlqr_for(
            experts, x0, held_input_model(views[0].system.nominal_step), cfg.n_samples, cfg.dt,
            self.Q, self.R, self.Qf, np.array(cfg.action_low), np.array(cfg.action_high),
        )
        return [TVLQR(both.x_ref[j], both.u_ref[j], both.gains[j], both.low, both.high) for j in range(len(views))]
