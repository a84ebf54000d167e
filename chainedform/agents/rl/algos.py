"""The algorithm registry: one entry per stable-baselines3 algorithm a run can train with.

An :class:`Algo` says which SB3 class learns from scratch, which one learns a residual (the
zero warm-up classes of :mod:`chainedform.agents.rl.sb3`, for off-policy algorithms), how the
residual policy is made to start at exactly zero, where ``log_std_init`` goes, and which block of
``chainedform/configs/<system>.yaml`` holds its hyperparameters. :func:`chainedform.agents.train`,
:func:`chainedform.evaluation.rollout.load_agent`, the config checks and the CLI's ``--algo``
choices read :data:`ALGOS` and nothing else.

Adding an algorithm is one entry here plus its block in each config file::

    register_algo(Algo("ddpg", sb3="stable_baselines3:DDPG", residual="mypkg:ResidualDDPG",
                       zero_policy="chainedform.agents.rl.sb3:zero_deterministic_actor", off_policy=True))

Classes are named as ``"module:attribute"`` (Gymnasium's entry-point style) and imported when
asked for, so that reading the registry does not import torch.
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from chainedform.agents.residual.bases import BASES
from chainedform.agents.residual.core import HISTORY_LIMIT
from chainedform.registry import Registry

__all__ = [
    "ALGOS",
    "COMMON_SCHEMA",
    "SCHEMAS",
    "Algo",
    "Param",
    "algo_names",
    "check_config",
    "get_algo",
    "load_model",
    "register_algo",
]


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
    def schema(self) -> dict[str, Param]:
        """Types and ranges of this algorithm's own config keys (see :func:`check_config`)."""
        return SCHEMAS.get(self.name, {})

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


# --------------------------------------------------------------------------- config schema


@dataclass(frozen=True)
class Param:
    """The type and range of one config value.

    Attributes:
        kind: ``"int"``, ``"float"``, ``"bool"``, ``"choice"`` (one of :attr:`choices`),
            ``"net_arch"`` (a list of layer widths, or a dict of such lists), ``"mapping"``,
            ``"ent_coef"`` (a number ≥ 0 or ``"auto"`` / ``"auto_<x>"``), ``"train_freq"`` (an int ≥ 1
            or ``[n, "step" | "episode"]``), ``"scale"`` (a number > 0 or a pair of them).
        low: the least allowed value (None: unbounded).
        high: the greatest allowed value (None: unbounded).
        low_open: ``low`` itself is excluded.
        choices: the allowed values of a ``"choice"``.
        optional: None is allowed too.
    """

    kind: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    choices: tuple[Any, ...] = ()
    optional: bool = False

    def describe(self) -> str:
        """The allowed values in words, for a message."""
        if self.kind == "choice":
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.kind == "bool":
            return "true or false"
        if self.kind == "net_arch":
            return f"a list of at most {MAX_LAYERS} integers in [1, {MAX_WIDTH}] (or a dict of such lists)"
        if self.kind == "mapping":
            return "a mapping of keys to values"
        if self.kind == "ent_coef":
            return "a number >= 0 or 'auto'"
        if self.kind == "train_freq":
            return "an integer >= 1 or [n, 'step' | 'episode']"
        if self.kind == "scale":
            return "a number > 0 or a pair of numbers > 0"
        what = "an integer" if self.kind == "int" else "a number"
        lo = "" if self.low is None else f"{'>' if self.low_open else '>='} {_bound(self.low)}"
        hi = "" if self.high is None else f"<= {_bound(self.high)}"
        return f"{what} {' and '.join(x for x in (lo, hi) if x)}".strip()

    def ok(self, v: Any) -> bool:
        """Whether ``v`` is allowed."""
        if v is None:
            return self.optional
        if self.kind == "bool":
            return isinstance(v, bool)
        if self.kind == "choice":
            return v in self.choices
        if self.kind == "mapping":
            return isinstance(v, dict)
        if self.kind == "net_arch":
            if isinstance(v, dict):
                return bool(v) and all(Param("net_arch").ok(x) for x in v.values())
            return isinstance(v, list) and len(v) <= MAX_LAYERS and all(_is_int(x) and 1 <= x <= MAX_WIDTH for x in v)
        if self.kind == "ent_coef":
            return (isinstance(v, str) and (v == "auto" or v.startswith("auto_"))) or Param("float", 0).ok(v)
        if self.kind == "train_freq":
            if isinstance(v, (list, tuple)):
                return len(v) == 2 and _is_int(v[0]) and v[0] >= 1 and v[1] in ("step", "episode")
            return _is_int(v) and v >= 1
        if self.kind == "scale":
            if isinstance(v, (list, tuple)):
                return len(v) == 2 and all(Param("float", 0, low_open=True).ok(x) for x in v)
            return Param("float", 0, low_open=True).ok(v)
        if self.kind == "int" and not _is_int(v):
            return False
        if self.kind == "float" and not (_is_number(v) and math.isfinite(v)):
            return False
        if self.low is not None and (v < self.low or (self.low_open and v == self.low)):
            return False
        return self.high is None or v <= self.high


def _bound(x: float) -> str:
    return f"{int(x)}" if float(x).is_integer() else f"{x:g}"


def _is_int(v: Any) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


MAX_TIMESTEPS = 1_000_000_000
"""The largest training budget ``n_timesteps`` (env steps)."""
MAX_ENVS = 4096
"""The most training envs ``n_envs``."""
MAX_TRANSITIONS = 2**22
"""The most transitions one allocation may hold: an on-policy rollout (``n_steps × n_envs``), a
replay buffer (``buffer_size``), a minibatch (``batch_size``). 4,194,304 transitions of the largest
observation (the residual's on the arm, under 100 floats) stay under 4 GiB."""
MAX_WIDTH, MAX_LAYERS = 4096, 16
"""The widest hidden layer and the most hidden layers of ``policy_kwargs.net_arch``."""
MAX_EPISODES = 1000
"""The most episodes of one validation (``n_eval_episodes``) or of the normalisation (``normalize_episodes``)."""
MAX_REPEATS = 1000
"""The most passes over one rollout (``n_epochs``) or gradient steps after one collection (``gradient_steps``)."""
MAX_DELTAS, MAX_CANDIDATE_EPISODES = 1024, 100
"""ARS: the most perturbations per update (``n_delta``: each a copy of the policy's parameters, evaluated
twice) and the most episodes per candidate (``candidate_episodes``)."""

_POS_INT, _NONNEG_INT = Param("int", 1), Param("int", 0)
_TRANSITIONS = Param("int", 1, MAX_TRANSITIONS)
_UNIT = Param("float", 0, 1)
_POS = Param("float", 0, low_open=True)
_LR = Param("float", 0, 1, low_open=True)

COMMON_SCHEMA: dict[str, Param] = {
    "n_timesteps": Param("int", 1, MAX_TIMESTEPS),
    "residual_scale": Param("scale", optional=True),
    "reward": Param("choice", choices=("tracking", "env")),
    "residual_gate": Param("choice", choices=("active", "none")),
    "residual_base": Param("choice", choices=tuple(BASES)),
    "residual_history": Param("int", 0, HISTORY_LIMIT),
    "residual_plant": Param("bool"),
    "eval_freq": _POS_INT,
    "n_eval_episodes": Param("int", 1, MAX_EPISODES),
    "checkpoint_freq": _POS_INT,
    "log_std_init": Param("float", -20, 2, optional=True),
    "n_envs": Param("int", 1, MAX_ENVS),
    "normalize": Param("bool"),
    "normalize_episodes": Param("int", 1, MAX_EPISODES),
    "policy": Param("choice", choices=("MlpPolicy",)),
    "policy_kwargs": Param("mapping"),
    "learning_rate": _LR,
    "gamma": _UNIT,
    "seed": Param("int", 0, optional=True),
}
"""Types and ranges of the keys every algorithm's config block may hold."""

_OFF_POLICY_SCHEMA: dict[str, Param] = {
    "buffer_size": _TRANSITIONS,
    "learning_starts": _NONNEG_INT,
    "batch_size": _TRANSITIONS,
    "tau": Param("float", 0, 1, low_open=True),
    "train_freq": Param("train_freq"),
    "gradient_steps": Param("int", -1, MAX_REPEATS),
    "actor_delay": _NONNEG_INT,
    "actor_learning_rate": Param("float", 0, 1, optional=True),
}
_ON_POLICY_SCHEMA: dict[str, Param] = {
    "n_steps": Param("int", 2, MAX_TRANSITIONS),
    "gae_lambda": _UNIT,
    "ent_coef": Param("float", 0),
    "vf_coef": Param("float", 0),
    "max_grad_norm": _POS,
}
SCHEMAS: dict[str, dict[str, Param]] = {
    "sac": {**_OFF_POLICY_SCHEMA, "ent_coef": Param("ent_coef"), "target_update_interval": _POS_INT},
    "tqc": {
        **_OFF_POLICY_SCHEMA,
        "ent_coef": Param("ent_coef"),
        "target_update_interval": _POS_INT,
        "top_quantiles_to_drop_per_net": _NONNEG_INT,
    },
    "td3": {
        **_OFF_POLICY_SCHEMA,
        "policy_delay": _POS_INT,
        "target_policy_noise": Param("float", 0),
        "target_noise_clip": Param("float", 0),
        "action_noise_std": Param("float", 0),
    },
    "ppo": {
        **_ON_POLICY_SCHEMA,
        "batch_size": Param("int", 2, MAX_TRANSITIONS),
        "n_epochs": Param("int", 1, MAX_REPEATS),
        "clip_range": Param("float", 0, 1, low_open=True),
        "clip_range_vf": Param("float", 0, low_open=True, optional=True),
        "target_kl": Param("float", 0, low_open=True, optional=True),
    },
    "a2c": {**_ON_POLICY_SCHEMA, "n_steps": _TRANSITIONS, "rms_prop_eps": _POS},
    "ars": {
        "policy": Param("choice", choices=("LinearPolicy", "MlpPolicy")),
        "n_delta": Param("int", 1, MAX_DELTAS),
        "n_top": Param("int", 1, optional=True),
        "delta_std": _POS,
        "candidate_episodes": Param("int", 1, MAX_CANDIDATE_EPISODES),
        "zero_policy": Param("bool"),
        "learning_rate": _POS,
    },
}
"""Per algorithm, the types and ranges of its own keys (beside :data:`COMMON_SCHEMA`)."""


def check_config(algo: str | Algo, config: dict[str, Any], source: str = "config") -> None:
    """Check every value of ``config`` (an algorithm's block) by type and range, before anything is built.

    Keys without a schema (other constructor arguments) pass through to SB3.

    Raises:
        ValueError: ``<source>: <key> must be <allowed>, got <value>`` for the first bad value.
    """
    entry = get_algo(algo)
    schema = {**COMMON_SCHEMA, **entry.schema}
    for key, value in config.items():
        param = schema.get(key)
        if param is not None and not param.ok(value):
            raise ValueError(f"{source}: {key} must be {param.describe()}, got {_plain(value)}")
    kwargs = config.get("policy_kwargs") or {}
    if "net_arch" in kwargs and not Param("net_arch").ok(kwargs["net_arch"]):
        raise ValueError(
            f"{source}: policy_kwargs.net_arch must be {Param('net_arch').describe()}, got {_plain(kwargs['net_arch'])}"
        )
    if kwargs:
        _check_policy_kwargs(entry, str(config.get("policy", "MlpPolicy")), kwargs, source)
    rollout = int(config.get("n_steps") or 0) * int(config.get("n_envs") or 1)
    if not entry.off_policy and rollout > MAX_TRANSITIONS:
        raise ValueError(
            f"{source}: n_steps × n_envs must be <= {MAX_TRANSITIONS} (the rollout buffer's transitions), "
            f"got {config.get('n_steps')} × {config.get('n_envs', 1)} = {rollout}"
        )


def _check_policy_kwargs(entry: Algo, policy: str, kwargs: dict[str, Any], source: str) -> None:
    """Refuse a ``policy_kwargs`` key that the algorithm's policy class does not take (SB3 would raise a TypeError)."""
    import inspect

    aliases = getattr(entry.sb3_class, "policy_aliases", {})
    cls = aliases.get(policy)
    if cls is None:
        return
    params = inspect.signature(cls.__init__).parameters
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return
    allowed = sorted(set(params) - {"self", "observation_space", "action_space", "lr_schedule"})
    unknown = sorted(set(kwargs) - set(allowed))
    if unknown:
        raise ValueError(
            f"{source}: policy_kwargs.{unknown[0]} is not an argument of {entry.name}'s {policy} "
            f"({cls.__name__}); allowed: {', '.join(allowed)}"
        )


def _plain(value: Any) -> str:
    """``value`` as the user wrote it (numpy scalars as plain numbers)."""
    if isinstance(value, (np.generic,)):
        value = value.item()
    return repr(value) if isinstance(value, str) else str(value)


ALGOS: Registry[Algo] = Registry("algo", help=lambda algo: algo.sb3.replace(":", "."), key=str.lower)
"""The registered algorithms by name (looked up case-insensitively), in registration order."""


def register_algo(algo: Algo, *, replace: bool = False) -> Algo:
    """Add ``algo`` to :data:`ALGOS` (once; ``replace`` to redefine it) and return it."""
    if not isinstance(algo, Algo):
        raise TypeError(f"register_algo takes an Algo, got {type(algo).__name__}")
    return ALGOS.register(algo.name, algo, replace=replace)


def algo_names() -> list[str]:
    """The registered algorithms' names."""
    return ALGOS.names()


def get_algo(name: str | Algo) -> Algo:
    """The registered algorithm ``name``, case-insensitive (an :class:`Algo` is returned as is).

    Raises:
        ValueError: no algorithm of that name; the message lists the registered ones.
    """
    if isinstance(name, Algo):
        return name
    return ALGOS.get(name)


def load_model(path: str | Path, algo: str | Algo, *, residual: bool = False, **kwargs: Any) -> Any:
    """Load the SB3 model saved at ``path`` by a run of ``algo``.

    Args:
        path: the ``.zip`` file.
        algo: its algorithm.
        residual: load it as the residual training class (to continue a run) rather than the SB3 one.
        **kwargs: passed to SB3's ``load`` (``env``, ``device``, ``tensorboard_log``, ...).

    Raises:
        ValueError: an entry of the zip is too large, or needs code to be read
            (:func:`~chainedform.agents.rl.safe_files.model_custom_objects`: SB3 unpickles nothing).
    """
    from chainedform.agents.rl.safe_files import model_custom_objects

    _alias_legacy_modules()
    custom = {**model_custom_objects(path), **kwargs.pop("custom_objects", {})}
    return get_algo(algo).model_class(residual).load(path, custom_objects=custom, **kwargs)


def load_policy(path: str | Path) -> Any:
    """The policy of the SB3 model saved at ``path``, to act with (``predict``), without its algorithm.

    See :func:`~chainedform.agents.rl.sb3.load_acting_policy`: no optimizer is built, so a fresh
    process that only evaluates imports neither it nor the graph compiler torch's optimizers pull in.
    """
    _alias_legacy_modules()
    from chainedform.agents.rl.sb3 import load_acting_policy

    return load_acting_policy(path)


LEGACY_MODULES = {"chainedform.agents._sb3": "chainedform.agents.rl.sb3"}
"""Module paths that models saved by an earlier release pickle, and where those classes live now."""


def _alias_legacy_modules() -> None:
    """Make the old module paths of :data:`~chainedform.agents.rl.safe_files.LEGACY_MODULES` resolve."""
    import importlib
    import sys

    from chainedform.agents.rl.safe_files import LEGACY_MODULES

    for old, new in LEGACY_MODULES.items():
        if old not in sys.modules:
            sys.modules[old] = importlib.import_module(new)


_SB3 = "chainedform.agents.rl.sb3"

register_algo(
    Algo(
        "sac",
        "stable_baselines3:SAC",
        f"{_SB3}:ResidualSAC",
        f"{_SB3}:zero_squashed_gaussian_actor",
        off_policy=True,
        log_std="zero_policy",
    )
)
register_algo(
    Algo(
        "td3",
        "stable_baselines3:TD3",
        f"{_SB3}:ResidualTD3",
        f"{_SB3}:zero_deterministic_actor",
        off_policy=True,
        action_noise=True,
    )
)
register_algo(Algo("ppo", "stable_baselines3:PPO", None, f"{_SB3}:zero_action_net", off_policy=False, log_std="policy"))
register_algo(Algo("a2c", "stable_baselines3:A2C", None, f"{_SB3}:zero_action_net", off_policy=False, log_std="policy"))
register_algo(
    Algo(
        "tqc",
        "sb3_contrib:TQC",
        f"{_SB3}:ResidualTQC",
        f"{_SB3}:zero_squashed_gaussian_actor",
        off_policy=True,
        log_std="zero_policy",
    )
)
register_algo(Algo("ars", f"{_SB3}:CommonEpisodesARS", None, f"{_SB3}:zero_ars_policy", off_policy=False))
