"""The model-based baselines a control engineer tries first (theory §6), as policies on chainedform envs.

* :class:`ReplanPolicy` (``replan``): the sampled-data-aware expert (theory §5) planned at reset from
  the *measured* start instead of the nominal one. It removes every error whose only cause is a
  wrong belief about the start (``theta-error``, ``start-error``).
* :class:`TVLQRPolicy` (``tvlqr``): time-varying LQR along the re-planned expert's nominal rollout
  ``x̄_k, ū_k``: the exact held-input step linearised about it, the backward Riccati recursion,
  and ``u_k = clip(ū_k − G_k (x_k − x̄_k))`` (:mod:`chainedform.controllers.tvlqr`). Every
  coordinate's error is corrected over the horizon, not only the active one.
* :class:`ObservedTVLQRPolicy` (``tvlqr-observer``): ``tvlqr`` acting on a constant-gain observer's
  estimate of the state instead of the measurement itself (a filter of measurement noise, on the
  nominal model).
* :class:`KalmanTVLQRPolicy` (``tvlqr-kalman``): ``tvlqr`` acting on an extended Kalman filter's
  estimate (LQG), the filter on the same nominal step and its Jacobians.

All read the env like :class:`~chainedform.agents.ExpertPolicy` (single envs, native and sync
vector envs, SB3 ``VecEnv``) and build their controller once per episode, at its first step.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from chainedform.agents.policies.chosen import chosen_setting, tuned_lqr_weights
from chainedform.agents.policies.expert import ExpertPolicy, ViewPolicy
from chainedform.agents.policies.settings import KALMAN_NOISE, OBSERVER_GAIN, SETTINGS
from chainedform.controllers.estimators import kalman_step, observer_update
from chainedform.controllers.tvlqr import TVLQR, held_input_model, tvlqr_for
from chainedform.types import SampledController

__all__ = [
    "KALMAN_NOISE",
    "OBSERVER_GAIN",
    "KalmanTVLQRPolicy",
    "ObservedTVLQRPolicy",
    "ReplanPolicy",
    "TVLQRPolicy",
    "SETTINGS",
    "TunedTVLQRPolicy",
    "check_settings",
    "check_kalman_noise",
    "check_observer_gain",
    "measured_start",
]


def _number(value: Any, ok: Any, what: str) -> float:
    """``value`` as a float if ``ok(float)`` holds, else a ValueError: ``{what}, got {value!r}``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if not ok(v):
        raise ValueError(f"{what}, got {value!r}")
    return v


def check_observer_gain(gain: Any) -> float:
    """Validate an observer gain: a number in ``(0, 1]``."""
    return _number(gain, lambda g: 0.0 < g <= 1.0, "observer gain must be a number in (0, 1]")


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
        return view.make_expert(self.theta_aware, self.kp, self.kd, self.c, start=start)


class TVLQRPolicy(ViewPolicy):
    """``tvlqr``: time-varying LQR along the re-planned expert's nominal rollout (theory §6).

    The reference ``x̄, ū`` is the sampled-data-aware expert, planned from the measured start (at
    rest), run on the nominal model's exact held-input step; the gains come from the Riccati
    recursion of the step's Jacobians along it, with weights ``Q`` (state), ``R`` (input) and
    ``Q_f`` (terminal state). Defaults: the system's own (:attr:`~chainedform.systems.System.lqr_weights`, chosen on
    validation episodes by ``experiments/tune_tvlqr.py``).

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
        return self._build(views, self.Q, self.R, self.Qf)

    def _build(self, views: list[Any], Q: ArrayLike, R: ArrayLike, Qf: ArrayLike) -> list[SampledController]:
        """The TV-LQRs of ``views``' episodes with the weights ``Q, R, Q_f``, batched."""
        starts = [measured_start(v, "tvlqr") for v in views]
        cfg = views[0].cfg
        experts = [v.make_expert(True, start=s) for v, s in zip(views, starts, strict=True)]
        x0 = np.array([[*s, 0.0, 0.0, 0.0] for s in starts])
        both = tvlqr_for(
            experts,
            x0,
            held_input_model(views[0].system.nominal_step),
            cfg.n_samples,
            cfg.dt,
            Q,
            R,
            Qf,
            np.array(cfg.action_low),
            np.array(cfg.action_high),
        )
        return [TVLQR(both.x_ref[j], both.u_ref[j], both.gains[j], both.low, both.high) for j in range(len(views))]


class TunedTVLQRPolicy(TVLQRPolicy):
    """``tvlqr-tuned``: :class:`TVLQRPolicy` with the weights tuned for the episode's scenario.

    The weights of each scenario were chosen on that scenario's validation episodes alone, on the env
    id's version (``experiments/choose_baselines.py``), and are read from the id's data file
    (:func:`~chainedform.agents.policies.chosen.tuned_lqr_weights`);
    a scenario without its own (``nominal``, a parametrised one such as ``mismatch:0.1``, the arm's)
    takes the system's :attr:`~chainedform.systems.System.lqr_weights`, those of ``tvlqr``. The policy
    knows which scenario the episode was drawn from — what a residual trained on that scenario knows
    too, and what the benchmark's ``tvlqr`` does not — but nothing of the episode's draw.

    Args:
        env: the env (see :func:`~chainedform.agents.expert_views`).
    """

    kind = "tvlqr-tuned"

    def weights_for(self, scenario: str, version: int = 0) -> tuple[Any, Any, Any]:
        """``(Q, R, Q_f)`` on the scenario named ``scenario`` of the env ids' ``version``."""
        weights = tuned_lqr_weights(self.views[0].system, version)
        return weights.get(scenario, (self.Q, self.R, self.Qf))

    def _key(self, view: Any) -> Hashable | None:
        s = view.episode_scenario
        return (*super()._key(view), s.name, s.version)  # type: ignore[misc]

    def _make_many(self, views: list[Any]) -> list[SampledController]:
        rows: dict[tuple[str, int], list[int]] = {}
        for j, view in enumerate(views):
            s = view.episode_scenario
            rows.setdefault((s.name, s.version), []).append(j)
        built: list[Any] = [None] * len(views)
        for key, js in rows.items():
            for j, controller in zip(js, self._build([views[j] for j in js], *self.weights_for(*key)), strict=True):
                built[j] = controller
        return built


class ObservedTVLQRPolicy(TVLQRPolicy):
    """``tvlqr-observer``: :class:`TVLQRPolicy` acting on a constant-gain observer's estimate of the state.

    ``x̂_0 = m_0`` and ``x̂_k = (1 − λ) f(x̂_{k−1}, u_{k−1}) + λ m_k``: ``m_k`` the measured state, ``f``
    the nominal model's exact held-input step (the system's ``nominal_step``) and ``u_{k−1}`` the
    input sent at the last sample (clipped to the action bounds, as the env applies it). The
    controller acts on ``x̂_k``. ``λ = 1`` is ``tvlqr`` on the measurement, the same inputs bit for
    bit; a smaller ``λ`` filters measurement noise at the cost of trusting the nominal model, so it
    helps where the measurement is noisy and the model right (``noisy``) and costs where the model
    is wrong.

    The estimate advances once per sample, so the policy must be asked at every sample of an
    episode (asking again at the same sample returns the same input).

    Args:
        env: the env (see :func:`~chainedform.agents.expert_views`).
        gain: the observer's ``λ`` in ``(0, 1]`` (None: the one chosen on the env id's validation episodes,
            :mod:`~chainedform.agents.policies.chosen`; :data:`OBSERVER_GAIN` where none was).
        Q, R, Qf: ``tvlqr``'s weights (see :class:`TVLQRPolicy`).
    """

    kind = "tvlqr-observer"  # the policy's name in its messages

    def __init__(
        self,
        env: Any,
        gain: float | None = None,
        Q: ArrayLike | None = None,
        R: ArrayLike | None = None,
        Qf: ArrayLike | None = None,
    ) -> None:
        super().__init__(env, Q, R, Qf)
        if gain is None:
            gain = chosen_setting(self.views[0], "tvlqr-observer", "gain", OBSERVER_GAIN)
        self.gain = check_observer_gain(gain)
        n = len(self.views)
        self._episode = np.full(n, -2, dtype=np.int64)  # the episode and sample of each sub-env's estimate
        self._k = np.full(n, -1, dtype=np.int64)
        self._estimate = np.zeros((n, 6))  # x̂
        self._input = np.zeros((n, 2))  # the controller's last input
        self._sent = np.zeros((n, 2))  # the last input sent: the controller's, or one a residual corrected (sent)

    def estimate(self, i: int = 0) -> NDArray[np.float64] | None:
        """Sub-env ``i``'s current estimate ``x̂`` (None before its first input)."""
        return self._estimate[i].copy() if self._k[i] >= 0 else None

    def sent(self, rows: Sequence[int] | NDArray[np.int64], inputs: ArrayLike) -> None:
        """Sub-envs ``rows`` were sent ``inputs`` ``(n, 2)`` at their current samples: the estimate advances with them.

        The next sample's model step takes ``clip(inputs)`` (what the env applied) instead of this
        policy's own input; asked again at the same sample, the policy still returns its own.
        """
        self._sent[np.asarray(rows, dtype=np.int64)] = np.asarray(inputs, dtype=np.float64).reshape(-1, 2)

    def _start(self, rows: NDArray[np.int64]) -> None:
        """Sub-envs ``rows`` start an episode (their estimate: the first measurement; nothing else to reset here)."""

    def _advance(
        self,
        rows: NDArray[np.int64],
        applied: NDArray[np.float64],
        measured: NDArray[np.float64],
        system: Any,
        dt: float,
    ) -> NDArray[np.float64]:
        """The next estimates of sub-envs ``rows`` from their inputs ``applied`` and measurements."""
        return observer_update(system, self._estimate[rows], applied, measured, self.gain, dt)

    def _inputs(self, rows: NDArray[np.int64], measured: list[Any]) -> NDArray[np.float64]:
        """Advance the estimates of sub-envs ``rows`` to their current samples (one model step for all) and act."""
        views = [self.views[i] for i in rows.tolist()]
        m = np.array(measured, dtype=np.float64).reshape(len(rows), -1)
        episode = np.array([v.episode_id for v in views], dtype=np.int64)
        k = np.array([v.sample_index for v in views], dtype=np.int64)
        same = self._episode[rows] == episode
        again = same & (self._k[rows] == k)  # asked again at the same sample: the same input
        moving = ~again & (k > 0)
        lost = moving & ~(same & (self._k[rows] == k - 1))
        if lost.any():
            j = int(np.flatnonzero(lost)[0])
            raise RuntimeError(
                f"{self.kind} must act at every sample of an episode: sub-env {rows[j]} is at sample {k[j]}, its "
                f"estimate at sample {self._k[rows[j]]} (build the policy before the episode's first step and call it "
                "at each)"
            )
        x = m  # a new episode's estimate is its first measurement
        cfg = views[0].cfg
        starting = ~again & ~moving
        if starting.any():
            self._start(rows[starting])
        if moving.any():  # the nominal model's step from every moving row's estimate, at once
            r = rows[moving]
            applied = np.clip(self._sent[r], cfg.action_low, cfg.action_high)
            x[moving] = self._advance(r, applied, m[moving], views[0].system, cfg.dt)
        out = self._input[rows]
        act = np.flatnonzero(~again)
        for j in act.tolist():
            out[j] = self.controller(int(rows[j])).input_at(int(k[j]), tuple(x[j].tolist()))
        r = rows[act]
        self._estimate[r], self._episode[r], self._k[r], self._input[r] = x[act], episode[act], k[act], out[act]
        self._sent[r] = out[act]
        return out


def check_kalman_noise(q: Any) -> float:
    """Validate ``tvlqr-kalman``'s process noise ``q``: a finite number > 0."""
    return _number(q, lambda v: 0.0 < v < math.inf, "kalman noise q must be a finite number > 0")


def check_settings(settings: dict[str, float]) -> None:
    """Validate a tvlqr policy's settings: the observer's ``gain``, the filter's ``q``, the LQR weights.

    Those present are checked; the defaults stand in for the weights not given.

    Raises:
        ValueError: the first bad setting, named.
    """
    from chainedform.controllers.tvlqr import DEFAULT_Q, DEFAULT_QF, DEFAULT_R, check_weights

    if "gain" in settings:
        check_observer_gain(settings["gain"])
    if "q" in settings:
        check_kalman_noise(settings["q"])
    check_weights(settings.get("Q", DEFAULT_Q), settings.get("R", DEFAULT_R), settings.get("Qf", DEFAULT_QF))


class KalmanTVLQRPolicy(ObservedTVLQRPolicy):
    """``tvlqr-kalman``: :class:`TVLQRPolicy` acting on an extended Kalman filter's estimate (LQG).

    The filter of :func:`~chainedform.controllers.estimators.kalman_update` on the nominal model's exact
    held-input step and its Jacobians
    (the ones ``tvlqr``'s gains are built from), at the estimate and the input applied: the
    measurement noise on every component of the state, the process noise the inputs' (``q`` per
    unit of the measurement's), ``x̂_0 = m_0`` with ``P_0 = I``. Where the constant-gain observer's
    gain is fixed, the filter's follows the model and shrinks as the estimate firms up: it trusts
    the nominal model more, for better (``noisy``) and worse (a model error).

    Args:
        env: the env (see :func:`~chainedform.agents.expert_views`).
        q: the inputs' noise per unit of the measurement's, > 0 (None: the one chosen on the env id's
            validation episodes, :mod:`~chainedform.agents.policies.chosen`; :data:`KALMAN_NOISE` where none was).
        Q, R, Qf: ``tvlqr``'s weights (see :class:`TVLQRPolicy`).
    """

    kind = "tvlqr-kalman"

    def __init__(
        self,
        env: Any,
        q: float | None = None,
        Q: ArrayLike | None = None,
        R: ArrayLike | None = None,
        Qf: ArrayLike | None = None,
    ) -> None:
        super().__init__(env, 1.0, Q, R, Qf)
        self.q = check_kalman_noise(
            chosen_setting(self.views[0], "tvlqr-kalman", "q", KALMAN_NOISE) if q is None else q
        )
        self._P = np.zeros((len(self.views), 6, 6))

    def _start(self, rows: NDArray[np.int64]) -> None:
        self._P[rows] = np.eye(6)  # the first estimate is the first measurement: its noise

    def _advance(
        self,
        rows: NDArray[np.int64],
        applied: NDArray[np.float64],
        measured: NDArray[np.float64],
        system: Any,
        dt: float,
    ) -> NDArray[np.float64]:
        x, self._P[rows] = kalman_step(system, self._estimate[rows], applied, self._P[rows], measured, self.q, dt)
        return x
