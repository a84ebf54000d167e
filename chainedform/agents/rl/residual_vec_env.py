"""The residual on a stable-baselines3 ``VecEnv`` of chainedform envs (native vector env or DummyVecEnv)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

from chainedform.agents.residual.bases import GATES, resolve_base
from chainedform.agents.residual.core import DEFAULT_SCALE_FRACTION, REWARDS, ResidualCore, augmented_space, check_scale

__all__ = ["ResidualVecEnv"]


class ResidualVecEnv(VecEnvWrapper):
    """:class:`~chainedform.agents.residual.wrapper.ResidualWrapper` over every sub-env of a ``VecEnv``.

    Same law, observation and reward as the single-env wrapper, computed for all sub-envs at once
    by one :class:`~chainedform.agents.residual.core.ResidualCore`; for
    ``NativeVecEnvAdapter(gym.make_vec(..., vectorization_mode="vector_entry_point"))`` and
    ``DummyVecEnv``. An ended episode's ``terminal_observation`` gets its features from that
    observation (float32, as stored) since the sub-env has already been reset, and so does the
    tracking reward of that last step.

    Args:
        venv: a VecEnv of chainedform envs (see :func:`~chainedform.agents.expert_views`).
        scale: ``s``, a number or one per input (default: a tenth of the action bound).
        reward: one of :data:`~chainedform.agents.residual.core.REWARDS`.
        gate: one of :data:`~chainedform.agents.residual.core.GATES` (None: the base's).
        base: one of :data:`~chainedform.agents.residual.bases.BASES` (None: ``expert``).
        history: past samples in the observation.
    """

    def __init__(
        self,
        venv: VecEnv,
        scale: Any = None,
        reward: str = "tracking",
        gate: str | None = None,
        base: str | None = None,
        history: int = 0,
    ) -> None:
        if reward not in REWARDS:
            raise ValueError(f"reward must be one of {', '.join(REWARDS)}, got {reward!r}")
        if gate is not None and gate not in GATES:
            raise ValueError(f"gate must be one of {', '.join(GATES)}, got {gate!r}")
        space = venv.action_space
        assert isinstance(space, gym.spaces.Box)
        half = (space.high.astype(np.float64) - space.low.astype(np.float64)) / 2
        self.scale = check_scale(scale, DEFAULT_SCALE_FRACTION * half)
        self.reward_mode = reward
        self.base = resolve_base(base)
        self.core = ResidualCore(venv, self.base, gate, self.scale, history)
        self.gate, self.history = self.core.gate, self.core.history
        super().__init__(
            venv,
            observation_space=augmented_space(venv.observation_space, self.core.size),
            action_space=gym.spaces.Box(-1.0, 1.0, (2,), np.float32),
        )

    def reset(self) -> NDArray[np.float32]:
        """Reset every sub-env and re-plan their bases."""
        obs = self.venv.reset()
        return np.concatenate([obs, self.core.reset()], axis=1)

    def step_async(self, actions: np.ndarray) -> None:
        """Turn the residuals ``(N, 2)`` into the inputs ``u_base + g ⊙ s ⊙ a`` and send them."""
        core = self.core
        self._prev = (core.u, core.d, core.k)  # observe() replaces these arrays, never writes into them
        self.venv.step_async(core.action(actions).copy())

    def step_wait(self) -> VecEnvStepReturn:
        """Step, augment the observations and compute the residual's reward."""
        core = self.core
        obs, rewards, dones, infos = self.venv.step_wait()
        u_base, d_prev, k = self._prev
        applied = core.applied  # action() made it; nothing writes into it
        ended = np.flatnonzero(dones)
        failed = np.zeros(core.n, dtype=bool)
        if len(ended):  # before observe() re-plans them
            term = np.stack([infos[i]["terminal_observation"] for i in ended.tolist()])
            extra, d_end = core.terminal_features(ended, k[ended] + 1, term[:, :6].astype(np.float64))
            for j, i in enumerate(ended.tolist()):
                infos[i]["terminal_observation"] = np.concatenate([term[j], extra[j]])
                failed[i] = not infos[i].get("TimeLimit.truncated", False)
        out = np.concatenate([obs, core.observe()], axis=1)
        d = core.d
        if len(ended):
            d = d.copy()
            d[ended] = d_end
        for info, r, u, a in zip(infos, rewards.tolist(), u_base, applied, strict=True):
            info["env_reward"] = r
            info["expert_action"] = u
            info["applied_action"] = a
        if self.reward_mode == "tracking":
            rewards = core.rewards(d_prev, d, applied, failed).astype(np.float32)
        return out, rewards, dones, infos
