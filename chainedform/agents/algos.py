"""The algorithm registry: one entry per stable-baselines3 algorithm a run can train with.

An :class:`Algo` says which SB3 class learns from scratch, which one learns a residual (the
zero warm-up classes of :mod:`chainedform.agents._sb3`, for off-policy algorithms), how the
residual policy is made to start at exactly zero, where ``log_std_init`` goes, and which block of
``chainedform/configs/<system>.yaml`` holds its hyperparameters. :func:`chainedform.agents.train`,
:func:`chainedform.agents.evaluation.load_agent`, the config checks and the CLI's ``--algo``
choices read :data:`ALGOS` and nothing else.

Adding an algorithm is one entry here plus its block in each config file::

    register_algo(Algo("ddpg", sb3="stable_baselines3:DDPG", residual="mypkg:ResidualDDPG",
                       zero_policy="chainedform.agents._sb3:zero_deterministic_actor", off_policy=True))

Classes are named as ``"module:attribute"`` (Gymnasium's entry-point style) and imported when
asked for, so that reading the registry does not import torch.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

__all__ = ["ALGOS", "Algo", "algo_names", "get_algo", "load_model", "register_algo"]


def _load(entry: str) -> Any:
    module, _, attr = entry.partition(":")
    return getattr(importlib.import_module(module), attr)


@dataclass(frozen=True)
class Algo:
    """One algorithm of the registry.

    Attributes:
        name: the registry key, the ``--algo`` value and the block of the config files.
        sb3: ``"module:Class"`` of the SB3 class (what a saved model is loaded with, and what learns
            from scratch).
        residual: ``"module:Class"`` of the class that learns a residual (None: :attr:`sb3`). Off-policy
            residual classes take ``actor_delay`` and ``actor_learning_rate``.
        zero_policy: ``"module:function"``, ``f(model, log_std_init)`` that makes the model's
            deterministic action exactly zero, so that a residual policy starts at the expert.
        off_policy: has a replay buffer (saved with a checkpoint, reloaded on resume).
        log_std: where the config's ``log_std_init`` goes: ``"policy"`` (a policy argument, for
            ``ActorCriticPolicy``), ``"zero_policy"`` (the bias of the actor's ``log_std`` layer, set
            by :attr:`zero_policy`) or ``"none"`` (a deterministic actor).
        action_noise: explores with Gaussian action noise of std ``action_noise_std`` (TD3).
    """

    name: str
    sb3: str
    residual: str | None
    zero_policy: str
    off_policy: bool
    log_std: Literal["policy", "zero_policy", "none"] = "none"
    action_noise: bool = False

    @property
    def config_section(self) -> str:
        """The block of ``chainedform/configs/<system>.yaml`` that holds this algorithm's hyperparameters."""
        return self.name

    @property
    def sb3_class(self) -> Any:
        """The SB3 class (imported now)."""
        return _load(self.sb3)

    def model_class(self, residual: bool) -> Any:
        """The class that trains a residual (``residual``) or an agent from scratch."""
        return _load(self.residual) if residual and self.residual is not None else self.sb3_class

    def init_residual(self, model: Any, log_std_init: float | None = None) -> None:
        """Make ``model``'s deterministic action exactly zero (see :attr:`zero_policy`)."""
        _load(self.zero_policy)(model, log_std_init)

    def hyperparameters(
        self,
        cfg: dict[str, Any],
        *,
        residual: bool,
        log_std_init: float | None,
        action_noise_std: float,
        actor_delay: int,
        actor_learning_rate: float | None,
    ) -> dict[str, Any]:
        """The constructor arguments of :meth:`model_class` from the config's remaining keys ``cfg``.

        Adds what the chainedform keys of the config stand for: the residual class's actor delay and
        learning rate, the action noise, ``log_std_init`` as a policy argument.
        """
        out = dict(cfg)
        if residual and self.residual is not None:
            out["actor_delay"] = actor_delay
            out["actor_learning_rate"] = None if actor_learning_rate is None else float(actor_learning_rate)
        if self.action_noise:
            from stable_baselines3.common.noise import NormalActionNoise

            out["action_noise"] = NormalActionNoise(np.zeros(2), action_noise_std * np.ones(2))
        if self.log_std == "policy" and log_std_init is not None:
            out["policy_kwargs"] = {**out.get("policy_kwargs", {}), "log_std_init": float(log_std_init)}
        return out


ALGOS: dict[str, Algo] = {}
"""The registered algorithms by name, in registration order."""


def register_algo(algo: Algo, *, replace: bool = False) -> Algo:
    """Add ``algo`` to :data:`ALGOS` (once; ``replace`` to redefine it) and return it."""
    if not isinstance(algo, Algo):
        raise TypeError(f"register_algo takes an Algo, got {type(algo).__name__}")
    if algo.name in ALGOS and not replace and ALGOS[algo.name] != algo:
        raise ValueError(f"algo {algo.name!r} is registered already (pass replace=True to redefine it)")
    ALGOS[algo.name] = algo
    return algo


def algo_names() -> list[str]:
    """The registered algorithms' names."""
    return list(ALGOS)


def get_algo(name: str | Algo) -> Algo:
    """The registered algorithm ``name``, case-insensitive (an :class:`Algo` is returned as is).

    Raises:
        ValueError: no algorithm of that name; the message lists the registered ones.
    """
    if isinstance(name, Algo):
        return name
    try:
        return ALGOS[str(name).lower()]
    except KeyError:
        raise ValueError(f"unknown algo {name!r}: allowed {', '.join(ALGOS)}") from None


def load_model(path: str | Path, algo: str | Algo, *, residual: bool = False, **kwargs: Any) -> Any:
    """Load the SB3 model saved at ``path`` by a run of ``algo``.

    Args:
        path: the ``.zip`` file.
        algo: its algorithm.
        residual: load it as the residual training class (to continue a run) rather than the SB3 one.
        **kwargs: passed to SB3's ``load`` (``env``, ``device``, ``tensorboard_log``, ...).
    """
    return get_algo(algo).model_class(residual).load(path, **kwargs)


_SB3 = "chainedform.agents._sb3"

register_algo(Algo("sac", "stable_baselines3:SAC", f"{_SB3}:ResidualSAC", f"{_SB3}:zero_squashed_gaussian_actor",
                   off_policy=True, log_std="zero_policy"))
register_algo(Algo("td3", "stable_baselines3:TD3", f"{_SB3}:ResidualTD3", f"{_SB3}:zero_deterministic_actor",
                   off_policy=True, action_noise=True))
register_algo(Algo("ppo", "stable_baselines3:PPO", None, f"{_SB3}:zero_action_net", off_policy=False,
                   log_std="policy"))
register_algo(Algo("a2c", "stable_baselines3:A2C", None, f"{_SB3}:zero_action_net", off_policy=False,
                   log_std="policy"))
register_algo(Algo("tqc", "sb3_contrib:TQC", f"{_SB3}:ResidualTQC", f"{_SB3}:zero_squashed_gaussian_actor",
                   off_policy=True, log_std="zero_policy"))
