"""Privileged observations: the episode's plant (:func:`~chainedform.scenarios.plant_vector`) appended.

For training with what the controller cannot measure (a teacher policy, RMA's first phase): the
observation is the env's own ``(15,)`` (or the arm's ``(21,)``) followed by the episode's normalised
plant vector ``(9,)``, the same on a single env and on the native vector env's sub-envs.

    env = PlantObservation(gym.make("chainedform/Manipulator-v1", scenario="family"))
    vec = PlantObservationVector(gym.make_vec("chainedform/Manipulator-v1", 8, vectorization_mode="vector_entry_point"))
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from chainedform.scenarios import PLANT_BOUND

__all__ = ["PlantObservation", "PlantObservationVector"]


def _with_plant(space: gym.spaces.Box) -> gym.spaces.Box[np.float32]:
    bound = np.asarray(PLANT_BOUND, dtype=np.float32)
    low = np.concatenate([space.low, -bound]).astype(np.float32)
    return gym.spaces.Box(low, np.concatenate([space.high, bound]).astype(np.float32), dtype=np.float32)


class PlantObservation(gym.ObservationWrapper[NDArray[np.float32], Any, NDArray[np.float32]]):
    """A single chainedform env whose observation ends with the episode's plant vector (9 entries)."""

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        super().__init__(env)
        if not hasattr(type(env.unwrapped), "plant_vector"):
            raise ValueError(f"PlantObservation wraps a chainedform env, got {type(env.unwrapped).__name__}")
        self.observation_space = _with_plant(env.observation_space)  # type: ignore[arg-type]

    def observation(self, observation: NDArray[np.float32]) -> NDArray[np.float32]:
        """The env's observation, then the plant vector (float32)."""
        plant = self.env.unwrapped.plant_vector  # type: ignore[attr-defined]
        return np.concatenate([observation, plant]).astype(np.float32)


class PlantObservationVector(gym.vector.VectorObservationWrapper):
    """The native vector env (or a chainedform ``SyncVectorEnv``) with each sub-env's plant vector appended."""

    def __init__(self, env: gym.vector.VectorEnv) -> None:
        super().__init__(env)
        base = env.unwrapped
        if not (hasattr(type(base), "plant_vectors") or hasattr(base, "envs")):
            raise ValueError(f"PlantObservationVector wraps a chainedform vector env, got {type(base).__name__}")
        self.single_observation_space = _with_plant(env.single_observation_space)  # type: ignore[arg-type]
        self.observation_space = batch_space(self.single_observation_space, env.num_envs)

    def _plants(self) -> NDArray[np.float64]:
        base = self.env.unwrapped
        if hasattr(type(base), "plant_vectors"):
            return base.plant_vectors  # type: ignore[attr-defined]
        return np.stack([e.unwrapped.plant_vector for e in base.envs])  # type: ignore[attr-defined]

    def observations(self, observations: NDArray[np.float32]) -> NDArray[np.float32]:
        """The sub-envs' observations ``(N, obs)``, then their plant vectors ``(N, 9)``."""
        return np.concatenate([observations, self._plants()], axis=1).astype(np.float32)
