"""stable-baselines3 pieces of residual training.

Zero-warm-up algorithms, the zero initialisations of a residual policy (one per policy family;
:mod:`chainedform.agents.algos` says which algorithm uses which), the standardising
features extractor, the NaN guard and the last-checkpoint callback.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from sb3_contrib import TQC
from stable_baselines3 import SAC, TD3
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from chainedform.agents.errors import NonFiniteError

__all__ = [
    "CheckpointLast",
    "NonFiniteGuard",
    "ResidualSAC",
    "ResidualTD3",
    "ResidualTQC",
    "Standardize",
    "observation_statistics",
    "zero_action_net",
    "zero_deterministic_actor",
    "zero_squashed_gaussian_actor",
]

STANDARDIZED_CLIP = 10.0
"""Standardised entries are clipped to ±this (a state far outside the training distribution)."""


class Standardize(BaseFeaturesExtractor):
    """Features ``clip((obs − mean) / std, ±10)``, with fixed statistics stored in the model.

    An entry that did not vary when the statistics were taken (``std < 1e-6``: the target and
    nominal start of a fixed-case scenario) is mapped to 0: with Adam, every weight of the first
    layer moves by about the learning rate per step whatever its input's size, so a constant
    input of size 3 would act as a bias learning three times too fast, pushing a residual that
    should stay small off the expert.

    Args:
        observation_space: a flat ``Box``.
        mean: per-entry mean.
        std: per-entry standard deviation.
    """

    def __init__(self, observation_space: Any, mean: Any, std: Any) -> None:
        n = int(observation_space.shape[0])
        super().__init__(observation_space, features_dim=n)
        m = torch.as_tensor(np.asarray(mean, dtype=np.float32).reshape(n))
        sd = np.asarray(std, dtype=np.float64).reshape(n)
        inv = np.where(sd < 1e-6, 0.0, 1.0 / np.maximum(sd, 1e-6)).astype(np.float32)
        self.register_buffer("mean", m)
        self.register_buffer("inv_std", torch.as_tensor(inv))

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        """The standardised observations ``(batch, n)``."""
        z = (observations.flatten(1) - self.mean) * self.inv_std
        return z.clamp(-STANDARDIZED_CLIP, STANDARDIZED_CLIP)


def observation_statistics(env: Any, act: Any, episodes: int, seed: int) -> tuple[list[float], list[float]]:
    """Mean and std of the observations of ``episodes`` episodes of ``env`` (reset with ``seed + j``).

    Args:
        env: a Gymnasium env (the training env, before any agent acts).
        act: ``act(obs) -> action`` for the episodes (a zero residual: the expert's own motion).
        episodes: how many episodes.
        seed: seed of the first.
    """
    rows = []
    for j in range(episodes):
        obs, _ = env.reset(seed=seed + j)
        rows.append(obs)
        done = False
        while not done:
            obs, _, terminated, truncated, _ = env.step(act(obs))
            rows.append(obs)
            done = terminated or truncated
    data = np.asarray(rows, dtype=np.float64)
    return data.mean(axis=0).tolist(), data.std(axis=0).tolist()


class _ZeroWarmup:
    """Off-policy warm-up with the residual held at zero (the expert acts alone), then a critic burn-in.

    For the first ``learning_starts`` steps the residual is exactly zero instead of SB3's uniform
    random actions, so the replay buffer starts with the expert's own episodes. After that, for
    ``actor_delay`` gradient steps, only the critic learns (the actor's learning rate is held at
    zero) while the policy explores around zero: an actor following the gradient of a critic
    that has only seen ``a = 0`` would walk away from the expert. A slow actor
    (``actor_learning_rate`` below the critic's) keeps it inside the region the critic knows.
    """

    num_timesteps: int
    action_space: Any
    _n_updates: int
    actor_delay: int = 0
    actor_learning_rate: float | None = None

    def __init__(
        self, *args: Any, actor_delay: int = 0, actor_learning_rate: float | None = None, **kwargs: Any
    ) -> None:
        self.actor_delay = int(actor_delay)
        self.actor_learning_rate = actor_learning_rate
        super().__init__(*args, **kwargs)

    def _update_learning_rate(self, optimizers: Any) -> None:
        super()._update_learning_rate(optimizers)  # type: ignore[misc]
        lr = 0.0 if self._n_updates < self.actor_delay else self.actor_learning_rate
        if lr is not None:
            for group in self.actor.optimizer.param_groups:  # type: ignore[attr-defined]
                group["lr"] = lr

    def _sample_action(self, learning_starts: int, action_noise: Any = None, n_envs: int = 1) -> tuple[Any, Any]:
        if self.num_timesteps < learning_starts:
            a = np.zeros((n_envs, *self.action_space.shape), dtype=np.float32)
            return a, a.copy()
        return super()._sample_action(learning_starts, action_noise, n_envs)  # type: ignore[misc]


class ResidualSAC(_ZeroWarmup, SAC):
    """SAC whose warm-up holds the residual at zero.

    Then ``actor_delay`` critic-only gradient steps, then the actor at ``actor_learning_rate``
    (None: the critic's).
    """


class ResidualTD3(_ZeroWarmup, TD3):
    """TD3 whose warm-up holds the residual at zero.

    Then ``actor_delay`` critic-only gradient steps, then the actor at ``actor_learning_rate``
    (None: the critic's).
    """


class ResidualTQC(_ZeroWarmup, TQC):
    """TQC whose warm-up holds the residual at zero.

    Then ``actor_delay`` critic-only gradient steps, then the actor at ``actor_learning_rate``
    (None: the critic's).
    """


def zero_squashed_gaussian_actor(model: Any, log_std_init: float | None = None) -> None:
    """SAC, TQC: the actor's ``mu`` layer zero, and its ``log_std`` layer zero with bias ``log_std_init``.

    So the deterministic action is exactly zero, with a state-independent exploration std to start.
    """
    with torch.no_grad():
        actor = model.actor
        actor.mu.weight.zero_()
        actor.mu.bias.zero_()
        if log_std_init is not None and isinstance(actor.log_std, torch.nn.Linear):
            actor.log_std.weight.zero_()
            actor.log_std.bias.fill_(float(log_std_init))


def zero_deterministic_actor(model: Any, log_std_init: float | None = None) -> None:
    """TD3: the actor's last linear layer zero, copied to the target actor (``log_std_init`` unused)."""
    with torch.no_grad():
        last = [m for m in model.actor.mu if isinstance(m, torch.nn.Linear)][-1]
        last.weight.zero_()
        last.bias.zero_()
        model.actor_target.load_state_dict(model.actor.state_dict())


def zero_action_net(model: Any, log_std_init: float | None = None) -> None:
    """PPO, A2C: the policy's ``action_net`` zero (``log_std_init`` is a policy argument there)."""
    with torch.no_grad():
        net = model.policy.action_net
        net.weight.zero_()
        net.bias.zero_()


class NonFiniteGuard(BaseCallback):
    """Stop training at the first NaN or infinity in an observation or a reward, naming the step.

    Raised before the transition reaches the replay buffer, so the last checkpoint stays good.
    """

    def _on_step(self) -> bool:
        for name in ("new_obs", "rewards"):
            value = self.locals.get(name)
            if value is None:
                continue
            arr = np.asarray(value, dtype=np.float64)
            if not np.all(np.isfinite(arr)):
                bad = np.argwhere(~np.isfinite(arr))[0].tolist()
                what = "observation" if name == "new_obs" else "reward"
                raise NonFiniteError(
                    f"non-finite {what} at step {self.num_timesteps} (index {bad}): training stopped, "
                    "the last good checkpoint is kept"
                )
        return True


class CheckpointLast(BaseCallback):
    """Every ``freq`` env steps, save the model, the replay buffer and the step count to ``path``.

    The previous checkpoint is replaced file by file with ``os.replace``, so an interruption
    never leaves a half-written file.
    """

    def __init__(self, path: Path, freq: int, wall_before: float, start: float) -> None:
        super().__init__()
        self.path, self.freq = Path(path), max(int(freq), 1)
        self.wall_before, self.start = wall_before, start

    def _on_step(self) -> bool:
        if self.num_timesteps % self.freq < self.training_env.num_envs:
            self.save()
        return True

    def save(self) -> None:
        """Write the checkpoint now."""
        self.path.mkdir(parents=True, exist_ok=True)
        tmp = self.path / "tmp"
        tmp.mkdir(exist_ok=True)
        self.model.save(tmp / "model.zip")
        files = ["model.zip"]
        if hasattr(self.model, "replay_buffer") and self.model.replay_buffer is not None:
            self.model.save_replay_buffer(tmp / "replay_buffer.pkl")
            files.append("replay_buffer.pkl")
        state = {"num_timesteps": int(self.num_timesteps),
                 "wall_time_s": round(self.wall_before + time.time() - self.start, 1)}
        (tmp / "state.json").write_text(json.dumps(state) + "\n")
        files.append("state.json")
        for f in files:
            os.replace(tmp / f, self.path / f)
