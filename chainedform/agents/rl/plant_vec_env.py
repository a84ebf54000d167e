"""The plant vector appended to a residual ``VecEnv``'s observations (see :mod:`chainedform.agents.residual.plant`)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.vec_env import VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

from chainedform.agents.residual.plant import Estimator, PlantFeatures, plant_space, true_plants
from chainedform.agents.rl.residual_vec_env import ResidualVecEnv

__all__ = ["PlantResidualVecEnv"]


class PlantResidualVecEnv(VecEnvWrapper):
    """A :class:`~chainedform.agents.rl.residual_vec_env.ResidualVecEnv` whose observations end with the plant vector.

    Each row: the residual's observation, then its episode's plant vector ``(9,)``, the env's own
    (privileged training) or ``estimator``'s estimate. An ended episode's ``terminal_observation``
    ends with the vector its residual saw at its last step.

    Args:
        venv: a residual ``VecEnv``.
        estimator: the estimate in place of the true vector (None: the true vector).
    """

    def __init__(self, venv: ResidualVecEnv, estimator: Estimator | None = None) -> None:
        if not isinstance(venv, ResidualVecEnv):
            raise ValueError(f"PlantResidualVecEnv wraps a ResidualVecEnv, got {type(venv).__name__}")
        self.core = core = venv.core
        truth = true_plants(venv.venv) if estimator is None else None
        self.features = PlantFeatures(venv.num_envs, core.K, (core.lo, core.hi), truth, estimator)
        space = venv.observation_space
        assert isinstance(space, gym.spaces.Box)
        super().__init__(venv, observation_space=plant_space(space))

    def _with_plant(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        k, m, _ = self.core.read()
        return np.concatenate([obs, self.features.observe(k, m)], axis=1).astype(np.float32)

    def reset(self) -> NDArray[np.float32]:
        """Reset every sub-env; every history starts empty."""
        obs = self.venv.reset()
        return self._with_plant(obs)  # type: ignore[arg-type]

    def step_wait(self) -> VecEnvStepReturn:
        """Step; the inputs sent join the histories, and the plant vectors join the observations."""
        obs, rewards, dones, infos = self.venv.step_wait()
        self.features.record(self.core.applied)
        last = self.features.last.astype(np.float32)
        for i in np.flatnonzero(dones).tolist():
            infos[i]["terminal_observation"] = np.concatenate([infos[i]["terminal_observation"], last[i]])
        return self._with_plant(obs), rewards, dones, infos  # type: ignore[arg-type]
