"""A Gymnasium native vector env seen as a stable-baselines3 ``VecEnv``.

```python
import gymnasium as gym
from stable_baselines3 import PPO
import chainedform
from chainedform.agents.rl.vec_adapter import NativeVecEnvAdapter

vec_env = gym.make_vec("chainedform/ChainedForm-v0", num_envs=64, vectorization_mode="vector_entry_point")
venv = NativeVecEnvAdapter(vec_env)
PPO("MlpPolicy", venv).learn(10_000)
```
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from numpy.typing import NDArray
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn

__all__ = ["NativeVecEnvAdapter", "SeededResets"]


class NativeVecEnvAdapter(VecEnv):
    """stable-baselines3's ``VecEnv`` API over a Gymnasium ``VectorEnv`` with ``NEXT_STEP`` autoreset.

    SB3 resets a sub-env in the step that ends its episode: the returned observation is the new
    episode's first, the last one is in ``infos[i]["terminal_observation"]``, and
    ``infos[i]["TimeLimit.truncated"]`` tells a truncation. The adapter gets that from the vector
    env by resetting the ended sub-envs at once (``reset(options={"reset_mask": done})``), so the
    vector env never autoresets by itself. ``reset()`` returns the observations only and keeps the
    infos in ``reset_infos``; infos are a list of dicts, one per sub-env.

    ``get_attr``, ``set_attr`` and ``env_method`` act on the vector env itself (the same value for
    every index); ``env_is_wrapped`` is ``False`` (the sub-envs are arrays, not wrapped envs).
    ``expert_views()`` passes the vector env's through (or a ``SyncVectorEnv``'s sub-envs), so
    ``ExpertPolicy(adapter)`` works; not over an ``AsyncVectorEnv``, whose sub-envs the expert
    cannot read from this process.

    Args:
        venv: the vector env, e.g. ``gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``.
    """

    def __init__(self, venv: VectorEnv) -> None:
        mode = venv.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        if AutoresetMode(mode) != AutoresetMode.NEXT_STEP:
            raise ValueError(f"venv must autoreset with AutoresetMode.NEXT_STEP, got {mode!r}")
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self.render_mode = None
        self._actions: np.ndarray | None = None

    def reset(self) -> VecEnvObs:
        """Reset every sub-env, with the seeds given to :meth:`seed` (used once) if any."""
        seed = self._seeds if any(s is not None for s in self._seeds) else None
        options = self._options[0] if self._options and self._options[0] else None
        obs, info = self.venv.reset(seed=seed, options=options)  # type: ignore[arg-type]  # the native env takes N seeds
        self.reset_infos = self._split(info, np.ones(self.num_envs, dtype=bool))
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """Store the actions ``(N, 2)`` for :meth:`step_wait`."""
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        """Step every sub-env; reset those whose episode ended (SB3 semantics)."""
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        done = terminated | truncated
        infos = self._split(info, np.ones(self.num_envs, dtype=bool))
        if done.any():
            idx = np.flatnonzero(done)
            for i in idx.tolist():
                infos[i]["terminal_observation"] = obs[i].copy()
                infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            new_obs, reset_info = self.venv.reset(options={"reset_mask": done})
            obs = np.array(obs)
            obs[idx] = new_obs[idx]
            for i, d in zip(idx.tolist(), self._split(reset_info, done, idx)):
                self.reset_infos[i] = d
        for i in np.flatnonzero(~done).tolist():
            infos[i]["TimeLimit.truncated"] = False
        return obs, np.asarray(reward, dtype=np.float32), done, infos

    @staticmethod
    def _split(
        info: dict[str, Any], mask: np.ndarray, idx: Sequence[int] | NDArray[np.integer] | None = None
    ) -> list[dict[str, Any]]:
        """Gymnasium's vector info (arrays with ``_key`` masks) → one dict per sub-env (of ``idx``)."""
        rows = range(len(mask)) if idx is None else idx
        out: list[dict[str, Any]] = [{} for _ in rows]
        for key, value in info.items():
            if key.startswith("_"):
                continue
            has = info.get(f"_{key}", mask)
            for j, i in enumerate(rows):
                if has[i]:
                    v = value[i]
                    out[j][key] = v.item() if isinstance(v, np.generic) else v
        return out

    def close(self) -> None:
        """Close the vector env."""
        self.venv.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The vector env's attribute, once per index."""
        value = getattr(self.venv, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of the vector env (shared by every sub-env, so only for all indices)."""
        if len(list(self._get_indices(indices))) != self.num_envs:
            raise ValueError("set_attr on a native vector env sets it for every sub-env: pass indices=None")
        setattr(self.venv, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        """Call a method of the vector env once, and return its result once per index."""
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """``False`` for every index: a native vector env has no wrapped sub-envs."""
        return [False for _ in self._get_indices(indices)]

    def expert_views(self) -> list[Any]:
        """The vector env's expert views (see :func:`~chainedform.agents.policies.expert.expert_views`).

        A native vector env's own, or a ``SyncVectorEnv``'s sub-envs; an ``AsyncVectorEnv`` is
        refused with a ``ValueError`` (its sub-envs live in other processes).
        """
        from chainedform.agents.policies.expert import expert_views

        return expert_views(self.venv)


class SeededResets(VecEnvWrapper):
    """Every ``reset`` seeds sub-env ``j`` with ``seed0 + j``: each periodic evaluation replays the same episodes.

    :attr:`steps` counts the vector steps taken through it.
    """

    def __init__(self, venv: Any, seed0: int) -> None:
        super().__init__(venv)
        self.seed0 = seed0
        self.steps = 0

    def reset(self) -> Any:
        """Seed the sub-envs ``seed0 + j``, then reset them."""
        self.venv.seed(self.seed0)
        return self.venv.reset()

    def step_wait(self) -> Any:
        """The wrapped env's step."""
        self.steps += 1
        return self.venv.step_wait()
