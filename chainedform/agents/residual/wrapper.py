"""The residual on a single env: a Gymnasium wrapper around one row of the batched residual core.

See :class:`~chainedform.agents.residual.core.ResidualCore` for the features, the gate and the reward.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from chainedform.agents.residual.bases import GATES, resolve_base
from chainedform.agents.residual.core import REWARDS, ResidualCore, augmented_space, check_scale, default_scale

__all__ = ["ResidualWrapper"]


class ResidualWrapper(
    gym.Wrapper[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32], NDArray[np.float32]],
    gym.utils.RecordConstructorArgs,
):
    """A chainedform env whose action is a correction to a base controller's.

    The law::

        u = clip(u_base(k, x_k) + g_k ⊙ s ⊙ a, low, high),   a ∈ [−1, 1]²

    ``u_base`` is the base (:data:`~chainedform.agents.residual.bases.BASES`: by default the paper's
    sampled-data expert, planned at every reset from the nominal start), reading the measured state
    in full precision; ``g_k`` is the gate (see :data:`GATES`; by default the base's own).

    Observation (``Box((37 + 8 H,), float32)``, see
    :func:`~chainedform.agents.residual.core.observation_layout`): the env's 15 entries; the base's
    reference ``ξ_ref[k]`` (6, in ξ coordinates — equal to the state on ChainedForm-v0); the tracking
    error ``ERROR_GAIN · (ξ − ξ_ref[k])`` (6); the base's input divided by the action half-range
    (2); the plan step, one-hot (5, all zero after ``5T``); the
    phase ``τ/T`` in the step (1); the tracking error of the step's active coordinate and of its
    velocity, times ``ERROR_GAIN`` (2, zero after ``5T``): what the step's PD acts on, so that a
    high-gain correction is linear in two entries; with ``history = H``, the tracking errors and
    the applied inputs ``u / b`` of the ``H`` previous samples (newest first, zero before the
    episode's start): what a residual needs to see an error of the model's parameters.

    Reward (``reward="tracking"``, the default): with ``D = sqrt(|e|² + w_v |ė + λ e|²)`` of the
    tracking error ``e = ξ − ξ_ref`` (λ = :data:`~chainedform.agents.residual.core.TRACKING_RATE`),
    ``r = log(D_k + δ) − log(D_{k+1} + δ) − β |u|² dt`` (the env's ``δ``,
    ``β``, ``w_v``, failure penalty). After ``5T`` the reference is the target at rest, so the
    undiscounted return is the log of the terminal error, as with the env's reward. ``"env"``
    passes the env's reward through. ``info`` gains ``expert_action`` (the base's input),
    ``applied_action`` (before the env's clipping) and ``env_reward`` (the env's own reward).

    Args:
        env: a chainedform env (``ChainedForm-v0`` or ``Manipulator-v0``, wrapped or not).
        scale: ``s``, a number or one per input, > 0 (default :func:`default_scale`).
        reward: one of :data:`REWARDS`.
        gate: one of :data:`GATES` (None: the base's own).
        base: one of :data:`~chainedform.agents.residual.bases.BASES` (None: ``expert``).
        history: past samples in the observation, ``0 ≤ H ≤ HISTORY_LIMIT``.
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        scale: float | Sequence[float] | None = None,
        reward: str = "tracking",
        gate: str | None = None,
        base: str | None = None,
        history: int = 0,
    ) -> None:
        # recorded in env.spec, so that gym.make(env.spec) (and Gymnasium's check_env) rebuilds the wrapper
        gym.utils.RecordConstructorArgs.__init__(
            self, scale=scale, reward=reward, gate=gate, base=base, history=history
        )
        gym.Wrapper.__init__(self, env)
        inner: Any = env
        while isinstance(inner, gym.Wrapper):
            if isinstance(inner, ResidualWrapper):
                raise ValueError("ResidualWrapper: env is residual-wrapped already; wrap the plain env once")
            inner = inner.env
        if not hasattr(env.unwrapped, "make_expert"):
            raise ValueError(f"ResidualWrapper needs a chainedform env, got {type(env.unwrapped).__name__}")
        if reward not in REWARDS:
            raise ValueError(f"reward must be one of {', '.join(REWARDS)}, got {reward!r}")
        if gate is not None and gate not in GATES:
            raise ValueError(f"gate must be one of {', '.join(GATES)}, got {gate!r}")
        self.base = resolve_base(base)
        self.scale = check_scale(scale, default_scale(env))
        self.reward_mode = reward
        self._core = ResidualCore(env.unwrapped, self.base, gate, self.scale, history)
        self.gate = self._core.gate
        self.history = self._core.history
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.observation_space = augmented_space(env.observation_space, self._core.size)

    def reset(self, **kwargs: Any) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Reset the env and re-plan the base."""
        obs, info = self.env.reset(**kwargs)
        return np.concatenate([obs, self._core.reset()[0]]), info

    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        """Apply ``u_base + g ⊙ s ⊙ clip(action, −1, 1)``; see the class docstring."""
        core = self._core
        a = np.asarray(action)
        if a.size != 2 or not np.issubdtype(a.dtype, np.number):
            raise ValueError(
                f"ResidualWrapper.step: action must be 2 numbers (the residual), got shape {a.shape} of {a.dtype}"
            )
        u_base, d_prev = core.u[0].copy(), core.d.copy()
        u = core.action(a)[0].copy()
        obs, reward, terminated, truncated, info = self.env.step(u)
        reward_env = float(reward)
        out = np.concatenate([obs, core.observe()[0]])
        if self.reward_mode == "tracking":
            reward = float(core.rewards(d_prev, core.d, u[None], np.array([terminated]))[0])
        info["env_reward"] = reward_env
        info["expert_action"] = u_base
        info["applied_action"] = u
        return out, float(reward), terminated, truncated, info
