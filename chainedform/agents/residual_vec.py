"""The residual on a stable-baselines3 ``VecEnv`` of chainedform envs (native vector env or DummyVecEnv)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

from chainedform.agents.expert_policy import expert_views
from chainedform.agents.residual import (
    DEFAULT_SCALE_FRACTION,
    GATES,
    REWARDS,
    _ResidualCore,
    augmented_space,
    check_scale,
    tracking_reward,
)

__all__ = ["ResidualVecEnv"]


def _task_env(view: Any) -> Any:
    """The object holding ``cfg``, ``system`` and ``params`` for a view.

    The single env itself, or the native vector env of a view (it has all three).
    """
    vec = getattr(view, "vec", None)
    return vec if vec is not None else view


class ResidualVecEnv(VecEnvWrapper):
    """:class:`~chainedform.agents.residual.ResidualWrapper` over every sub-env of a ``VecEnv``.

    Same law, observation and reward as the single-env wrapper, sub-env by sub-env; for
    ``NativeVecEnvAdapter(gym.make_vec(..., vectorization_mode="vector_entry_point"))`` and
    ``DummyVecEnv``. An ended episode's ``terminal_observation`` gets its features from that
    observation (float32, as stored) since the sub-env has already been reset, and so does the
    tracking reward of that last step.

    Args:
        venv: a VecEnv of chainedform envs (see :func:`~chainedform.agents.expert_views`).
        scale: ``s``, a number or one per input (default: a tenth of the action bound).
        theta_aware: correct the θ-aware expert.
        reward: one of :data:`~chainedform.agents.residual.REWARDS`.
        gate: one of :data:`~chainedform.agents.residual.GATES`.
    """

    def __init__(
        self,
        venv: VecEnv,
        scale: Any = None,
        theta_aware: bool = False,
        reward: str = "tracking",
        gate: str = "active",
    ) -> None:
        if reward not in REWARDS:
            raise ValueError(f"reward must be one of {', '.join(REWARDS)}, got {reward!r}")
        if gate not in GATES:
            raise ValueError(f"gate must be one of {', '.join(GATES)}, got {gate!r}")
        space = venv.action_space
        assert isinstance(space, gym.spaces.Box)
        half = (space.high.astype(np.float64) - space.low.astype(np.float64)) / 2
        self.scale = check_scale(scale, DEFAULT_SCALE_FRACTION * half)
        self.reward_mode = reward
        views = expert_views(venv)
        self.cores = [_ResidualCore(v, _task_env(v), bool(theta_aware), gate, self.scale) for v in views]
        super().__init__(
            venv,
            observation_space=augmented_space(venv.observation_space),
            action_space=gym.spaces.Box(-1.0, 1.0, (2,), np.float32),
        )
        self._applied = np.zeros((venv.num_envs, 2))

    def reset(self) -> NDArray[np.float32]:
        """Reset every sub-env and re-plan their experts."""
        obs = self.venv.reset()
        return np.stack([np.concatenate([o, c.observe()]) for o, c in zip(obs, self.cores, strict=True)])

    def step_async(self, actions: np.ndarray) -> None:
        """Turn the residuals ``(N, 2)`` into the inputs ``u_expert + g ⊙ s ⊙ a`` and send them."""
        self._prev = [(c.u, c.d, c.view.sample_index) for c in self.cores]
        self._applied = np.stack([c.action(a) for c, a in zip(self.cores, actions, strict=True)])
        self.venv.step_async(self._applied)

    def step_wait(self) -> VecEnvStepReturn:
        """Step, augment the observations and compute the residual's reward."""
        obs, rewards, dones, infos = self.venv.step_wait()
        out = np.empty((len(obs), self.observation_space.shape[0]), dtype=np.float32)
        new_rewards = np.array(rewards, dtype=np.float32)
        for i, core in enumerate(self.cores):
            u_expert, d_prev, k = self._prev[i]
            info = infos[i]
            info["env_reward"] = float(rewards[i])
            info["expert_action"] = u_expert
            info["applied_action"] = self._applied[i]
            failed = False
            if dones[i]:
                term = info["terminal_observation"]
                extra, _, d = core.features(k + 1, term[:6].astype(np.float64).tolist())
                info["terminal_observation"] = np.concatenate([term, extra.astype(np.float32)])
                failed = not info.get("TimeLimit.truncated", False)
            out[i] = np.concatenate([obs[i], core.observe()])
            if not dones[i]:
                d = core.d
            if self.reward_mode == "tracking":
                new_rewards[i] = tracking_reward(core.cfg, d_prev, d, self._applied[i], failed)
        return out, new_rewards, dones, infos
