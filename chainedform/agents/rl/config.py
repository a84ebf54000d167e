"""A training run's configuration: the shipped YAML per env and algorithm, overrides, and their validation.

:class:`RunConfig` is everything :func:`~chainedform.agents.rl.train.train` needs, checked before any
env, model or file is made; :func:`load_config` reads the shipped hyperparameters
(``chainedform/configs/<env>.yaml``) overridden key by key by a user's file.
"""

from __future__ import annotations

import copy
import inspect
import os
import platform
import shlex
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import gymnasium as gym

from chainedform._validation import plain
from chainedform.agents.residual.bases import check_base_system, get_base, resolve_base
from chainedform.agents.residual.wrapper import ResidualWrapper
from chainedform.agents.rl.algos import ALGOS, MAX_TIMESTEPS, Algo, check_config, get_algo
from chainedform.envs import get_scenario
from chainedform.systems import CONFIG_FILES, check_env_id

__all__ = [
    "ENV_KWARGS",
    "EXTRA_KEYS",
    "TRAIN_SEED_LIMIT",
    "VALIDATION_SEED",
    "RunConfig",
    "default_out",
    "load_config",
    "machine",
    "make_env",
]

TRAIN_SEED_LIMIT = 5000
VALIDATION_SEED = 5000
EXTRA_KEYS = {
    "n_timesteps": "training budget (env steps)",
    "residual_scale": "s of the residual, a number or a pair (default: residual.default_scale)",
    "reward": "residual reward, 'tracking' or 'env'",
    "residual_gate": "which inputs the residual corrects, 'active' (the step's active input) or 'none' (both); "
    "default: the base's",
    "residual_base": "the controller the residual corrects: expert, expert-theta, replan, tvlqr, tvlqr-observer or "
    "tvlqr-kalman, the tvlqr ones with the policy's settings if given (tvlqr:R=1e-4:Qf=1e5; "
    "default expert)",
    "residual_history": "past samples (tracking errors and inputs) in the residual's observation (default 0)",
    "residual_plant": "the residual's observation ends with the episode's plant vector (privileged training; "
    "at run time the true vector or an estimator's estimate in its place; default false)",
    "eval_freq": "env steps between two validation evaluations",
    "n_eval_episodes": "validation episodes per evaluation",
    "checkpoint_freq": "env steps between two checkpoints",
    "log_std_init": "initial log std of the residual's exploration (SAC, TQC, PPO, A2C)",
    "action_noise_std": "TD3 Gaussian action noise std (of the [-1, 1] action)",
    "actor_delay": "SAC/TD3/TQC: critic-only gradient steps after learning_starts (the actor stays at zero)",
    "actor_learning_rate": "SAC/TD3/TQC: the actor's learning rate (default: learning_rate)",
    "n_envs": "training sub-envs, stepped together in the env's native vector env (default 1)",
    "normalize": "standardise the observations with statistics of expert episodes, stored in the model",
    "normalize_episodes": "expert episodes the statistics are taken from (default 10)",
    "env_kwargs": "the env's reward arguments for the training and validation envs, a mapping of "
    "error_floor, effort_weight, velocity_weight, failure_penalty (evaluation keeps the env's defaults)",
}
ENV_KWARGS = ("error_floor", "effort_weight", "velocity_weight", "failure_penalty")
"""The env arguments a run may change: the reward's shape, not the task an agent is evaluated on."""


def load_config(env_id: str, algo: str, path: str | Path | None = None) -> dict[str, Any]:
    """Hyperparameters for ``algo`` on ``env_id``: the shipped YAML, overridden key by key by ``path``.

    A file at ``path`` may hold the algorithm's block (``sac: {...}``) or the keys directly.

    Raises:
        ValueError: an unknown env, algo or key (the message lists the allowed keys).
    """
    from chainedform._validation import load_yaml

    env_id, entry = check_env_id(env_id), get_algo(algo)
    section = entry.config_section
    with resources.as_file(resources.files("chainedform.configs").joinpath(CONFIG_FILES[env_id])) as shipped:
        config = dict(load_yaml(shipped, "shipped config")[section])
    if path is not None:
        p = Path(path)
        if not p.is_file():
            raise ValueError(f"config file {p} does not exist")
        user = load_yaml(p, "config file") or {}
        if not isinstance(user, dict):
            raise ValueError(f"config file {p} must hold a mapping of hyperparameters")
        if section in user:
            user = user[section]
            if not isinstance(user, dict):
                raise ValueError(f"config file {p}: block {section!r} is empty or not a mapping of hyperparameters")
        elif set(user) & set(ALGOS):
            raise ValueError(f"config file {p} has blocks {sorted(set(user) & set(ALGOS))} but none for {section!r}")
        config.update(user)
    _numbers(config)
    _check_keys(entry.name, config)
    check_config(entry, config, f"config {path}" if path is not None else "config")
    return config


def _numbers(config: dict[str, Any]) -> None:
    """YAML 1.1 reads ``1e-4`` (no dot) as a string: take such strings as the numbers they spell."""
    for k, v in config.items():
        if isinstance(v, str):
            try:
                config[k] = float(v)
            except ValueError:
                pass


def _check_keys(algo: str, config: dict[str, Any]) -> None:
    cls = get_algo(algo).sb3_class
    internal = {"self", "env", "seed", "verbose", "device", "_init_setup_model"}
    allowed = set(inspect.signature(cls.__init__).parameters) - internal
    allowed |= set(EXTRA_KEYS)
    if "theta_aware" in config:  # chainedform 0.1.0's key for the θ-aware base
        raise ValueError("config key theta_aware is no longer read: write residual_base: expert-theta")
    unknown = sorted(set(config) - allowed)
    if unknown:
        raise ValueError(f"unknown config key(s) {unknown} for {algo}: allowed {', '.join(sorted(allowed))}")


def make_env(
    env_id: str,
    scenario: str,
    residual: bool = True,
    scale: Any = None,
    reward: str = "tracking",
    env_kwargs: dict[str, Any] | None = None,
    gate: str | None = None,
    base: str | None = None,
    history: int = 0,
    plant: bool = False,
) -> gym.Env[Any, Any]:
    """One env of a run: ``gym.make(env_id, scenario=...)``, in a :class:`ResidualWrapper` if ``residual``.

    With ``plant``, the residual's observation ends with the episode's true plant vector
    (:class:`~chainedform.agents.residual.plant.PlantResidualWrapper`).
    """
    env = gym.make(check_env_id(env_id), scenario=scenario, **(env_kwargs or {}))
    if residual:
        env = ResidualWrapper(env, scale=scale, reward=reward, gate=gate, base=base, history=history)
        if plant:
            from chainedform.agents.residual.plant import PlantResidualWrapper

            env = PlantResidualWrapper(env)
    return env


def machine() -> str:
    """The machine a run trained on, as its metadata records it (architecture, processor, cores, OS)."""
    return f"{platform.machine()} {platform.processor() or ''} {os.cpu_count()} cores, {platform.system()}".replace(
        "  ", " "
    )


@dataclass(frozen=True)
class RunConfig:
    """Everything one training run is made of, validated: what :func:`~chainedform.agents.rl.train.train` runs.

    Built by :meth:`from_arguments`, the one place the arguments of a run are named and checked:
    ``train(RunConfig.from_arguments("Manipulator-v1", "damping", "ppo", "runs/mine", timesteps=16_000))``.
    The command line (``chainedform train``), a sweep's trials and the rl-zoo hyperparameter files
    (:func:`~chainedform.agents.rl.rl_zoo.zoo_hyperparameters`) build it the same way. The chainedform
    keys of the config (see :data:`EXTRA_KEYS`) are attributes, and :attr:`hyperparameters` holds the
    algorithm's constructor arguments. A value: ``train`` changes nothing of it, so one config trains
    again (with ``force``) as it did.

    Attributes:
        env_id: the full env id.
        scenario: the scenario name.
        algo: the registry entry.
        out: output folder.
        n_timesteps: training budget (env steps), counting the steps of a resumed run.
        seed: training seed.
        residual: learn a residual on the expert (False: from scratch).
        force: overwrite an existing run.
        resume: continue the run in :attr:`out`.
        progress_bar: show a progress bar.
        command: the command line recorded in the metadata.
        scale: the residual's ``s`` (None: the wrapper's default).
        base: the controller the residual corrects (a name of :data:`~chainedform.agents.residual.bases.BASES`).
        history: past samples in the residual's observation.
        plant: the residual's observation ends with the episode's true plant vector.
        reward: the residual reward, ``"tracking"`` or ``"env"``.
        gate: which inputs the residual corrects (None: the base's).
        eval_freq: env steps between two validation evaluations.
        n_eval: validation episodes per evaluation.
        checkpoint_freq: env steps between two checkpoints.
        log_std_init: initial log std of the exploration (None: the algorithm's default).
        action_noise_std: the Gaussian action noise's std (of the ``[-1, 1]`` action), for an algorithm
            that takes action noise (TD3).
        n_envs: training sub-envs.
        normalize: standardise the observations with expert-episode statistics.
        normalize_episodes: expert episodes the statistics are taken from.
        env_kwargs: the env's reward arguments (:data:`ENV_KWARGS`) for the training and validation envs.
        policy: the SB3 policy name.
        hyperparameters: the algorithm's constructor arguments.
    """

    env_id: str
    scenario: str
    algo: Algo
    out: Path
    n_timesteps: int
    seed: int
    residual: bool
    force: bool
    resume: bool
    progress_bar: bool
    command: str
    scale: Any
    base: str
    history: int
    plant: bool
    reward: str
    gate: str | None
    eval_freq: int
    n_eval: int
    checkpoint_freq: int
    log_std_init: Any
    action_noise_std: float
    n_envs: int
    normalize: bool
    normalize_episodes: int
    env_kwargs: dict[str, float]
    policy: str
    hyperparameters: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_arguments(
        cls,
        env_id: str,
        scenario: str,
        algo: str,
        out: str | Path,
        timesteps: int | None = None,
        seed: int = 0,
        config: str | Path | None = None,
        residual: bool = True,
        force: bool = False,
        resume: bool = False,
        progress_bar: bool = True,
        overrides: dict[str, Any] | None = None,
        command: Sequence[str] | None = None,
        base: str | None = None,
        env_kwargs: dict[str, Any] | None = None,
    ) -> RunConfig:
        """Validate a run's arguments and read its config (the shipped YAML, ``config``, ``overrides``).

        Args:
            env_id: ``Manipulator-v1``, ``chainedform/ChainedForm-v0``, ... (``chainedform list envs``).
            scenario: a scenario name (see :func:`chainedform.envs.get_scenario`).
            algo: a name of :data:`~chainedform.agents.rl.algos.ALGOS`.
            out: output folder.
            timesteps: training budget (default: the config's ``n_timesteps``).
            seed: training seed in ``[0, TRAIN_SEED_LIMIT)``.
            config: a YAML file overriding the shipped hyperparameters.
            residual: learn a residual on the base (False: from scratch on the plain env).
            force: overwrite an existing run in ``out``.
            resume: continue the run in ``out`` from its last checkpoint.
            progress_bar: show a progress bar (on stderr) with the last validation and the best so far.
            overrides: hyperparameters applied after ``config`` (tests use ``net_arch=[16]``).
            command: the command line recorded in the metadata (None: ``sys.argv``).
            base: the controller the residual corrects, a name of :data:`~chainedform.agents.residual.bases.BASES`
                (None: the config's ``residual_base``, else ``expert``).
            env_kwargs: the env's reward arguments (:data:`ENV_KWARGS`), over the config's ``env_kwargs``
                key by key.

        Raises:
            ValueError: an unknown env, algorithm, scenario or config key, or a value out of range.
        """
        env_id, entry = check_env_id(env_id), get_algo(algo)
        scenario = get_scenario(scenario).name
        argument_kwargs = env_kwargs
        if not (isinstance(seed, int) and 0 <= seed < TRAIN_SEED_LIMIT):
            raise ValueError(
                f"seed must be an integer in [0, {TRAIN_SEED_LIMIT}) (evaluation seeds are >= 10000), got {plain(seed)}"
            )
        cfg = load_config(env_id, entry.name, config)
        cfg.update(copy.deepcopy(overrides or {}))  # SB3 writes into policy_kwargs: never share the caller's
        _check_keys(entry.name, cfg)
        check_config(entry, cfg)
        if timesteps is not None and not (
            isinstance(timesteps, int) and not isinstance(timesteps, bool) and timesteps <= MAX_TIMESTEPS
        ):
            raise ValueError(f"timesteps must be an integer in [1, {MAX_TIMESTEPS}] (env steps), got {timesteps}")
        n_timesteps = int(timesteps if timesteps is not None else cfg.pop("n_timesteps", 100_000))
        cfg.pop("n_timesteps", None)
        if n_timesteps <= 0:
            raise ValueError(f"timesteps must be > 0, got {n_timesteps}")
        scale = cfg.pop("residual_scale", None)
        config_base = cfg.pop("residual_base", None)
        history = int(cfg.pop("residual_history", 0))
        plant = bool(cfg.pop("residual_plant", False))
        if plant and not residual:
            raise ValueError(
                "config key residual_plant: the plant vector joins a residual's observation; "
                "an agent trained from scratch (--no-residual) has none"
            )
        base_name = resolve_base(base if base is not None else config_base)
        if residual:  # a base that models the plant is refused on an env whose plant it cannot model
            from chainedform.agents.policies.registry import POLICIES

            try:
                POLICIES[base_name.partition(":")[0]].check_env(env_id)
            except ValueError as e:
                raise ValueError(f"argument --base: {e}") from None
        if not residual and base is not None:
            raise ValueError(
                "argument --base: a residual's base; an agent trained from scratch (--no-residual) has none"
            )
        if residual and get_base(base_name).plant:  # a base that needs the env's plant model: before any file
            probe = gym.make(env_id)
            try:
                check_base_system(get_base(base_name), probe.unwrapped.system, env_id)  # type: ignore[attr-defined]
            except ValueError as e:
                raise ValueError(f"argument --base: {e}") from None
            finally:
                probe.close()
        reward = cfg.pop("reward", "tracking")
        gate = cfg.pop("residual_gate", None)
        eval_freq = int(cfg.pop("eval_freq", 10_000))
        n_eval = int(cfg.pop("n_eval_episodes", 20))
        checkpoint_freq = int(cfg.pop("checkpoint_freq", 25_000))
        log_std_init = cfg.pop("log_std_init", None)
        noise_std = cfg.pop("action_noise_std", 0.1)
        actor_delay = int(cfg.pop("actor_delay", 0))
        actor_lr = cfg.pop("actor_learning_rate", None)
        n_envs = cfg.pop("n_envs", 1)
        normalize = bool(cfg.pop("normalize", False))
        normalize_episodes = int(cfg.pop("normalize_episodes", 10))
        if normalize_episodes < 1:
            raise ValueError(f"normalize_episodes must be >= 1, got {normalize_episodes}")
        # the config's, then the caller's over it key by key; their ranges checked once, on the result
        env_kwargs = _check_env_kwargs(
            env_id, {**_reward_numbers(cfg.pop("env_kwargs", None)), **_reward_numbers(argument_kwargs)}
        )
        if not (isinstance(n_envs, int) and not isinstance(n_envs, bool) and n_envs >= 1):
            raise ValueError(f"n_envs must be an integer >= 1, got {plain(n_envs)}")
        if resume and force:
            raise ValueError("--resume and --force exclude each other")
        cfg = entry.hyperparameters(
            cfg,
            residual=residual,
            log_std_init=log_std_init,
            action_noise_std=noise_std,
            actor_delay=actor_delay,
            actor_learning_rate=actor_lr,
        )
        policy = cfg.pop("policy", "MlpPolicy")
        return cls(
            env_id=env_id,
            scenario=scenario,
            algo=entry,
            out=Path(out),
            n_timesteps=n_timesteps,
            seed=seed,
            residual=residual,
            force=force,
            resume=resume,
            progress_bar=progress_bar,
            command=" ".join(shlex.quote(c) for c in (command if command is not None else sys.argv)),
            scale=scale,
            base=base_name,
            history=history,
            plant=plant,
            reward=reward,
            gate=gate,
            eval_freq=eval_freq,
            n_eval=n_eval,
            checkpoint_freq=checkpoint_freq,
            log_std_init=log_std_init,
            action_noise_std=float(noise_std),
            n_envs=n_envs,
            normalize=normalize,
            normalize_episodes=normalize_episodes,
            env_kwargs=env_kwargs,
            policy=policy,
            hyperparameters=cfg,
        )

    @property
    def checkpoint(self) -> Path:
        """The folder of the last checkpoint (what a resumed run continues from)."""
        return self.out / "checkpoint"

    def make_env(self, reward: str | None = None) -> gym.Env[Any, Any]:
        """One env of the run (with the run's residual reward, or ``reward``)."""
        return make_env(
            self.env_id,
            self.scenario,
            self.residual,
            scale=self.scale,
            reward=self.reward if reward is None else reward,
            env_kwargs=self.env_kwargs,
            gate=self.gate,
            base=self.base,
            history=self.history,
            plant=self.plant,
        )


def _reward_numbers(value: Any) -> dict[str, float]:
    """An ``env_kwargs`` value as a mapping of :data:`ENV_KWARGS` to floats (None: empty)."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ValueError(f"env_kwargs must be a mapping of {', '.join(ENV_KWARGS)} to numbers, got {plain(value)}")
    unknown = sorted(set(value) - set(ENV_KWARGS))
    if unknown:
        raise ValueError(
            f"env_kwargs: unknown key(s) {unknown}: allowed {', '.join(ENV_KWARGS)} (the reward's "
            "arguments; the task itself is the env's)"
        )
    for key, v in value.items():
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ValueError(f"env_kwargs: {key} must be a number, got {plain(v)}")
    return {k: float(v) for k, v in value.items()}


def _check_env_kwargs(env_id: str, kwargs: dict[str, float]) -> dict[str, float]:
    """``kwargs`` in the env's ranges: one env is made with them here, before the run's folder is touched."""
    if not kwargs:
        return kwargs
    make_kwargs: dict[str, Any] = kwargs  # the env's own keywords
    try:
        gym.make(env_id, **make_kwargs).close()
    except ValueError as e:
        raise ValueError(f"env_kwargs: {e}") from None
    return kwargs


def default_out(env_id: str, scenario: str, algo: str, residual: bool, seed: int, base: str | None = None) -> Path:
    """The run folder ``chainedform train`` writes when no ``--out`` is given.

    ``runs/<env>_<scenario>_<algo>_<residual|scratch>_s<seed>``, ``<env>`` the id without its namespace
    (``residual-over-<base>`` for a base other than the expert).
    """
    kind = (
        "scratch"
        if not residual
        else "residual"
        if base in (None, "expert")
        else (f"residual-over-{base.replace(':', '_')}")
    )  # a base with settings: tvlqr_R=0.0001 (no ':' in a path)
    return Path("runs") / f"{check_env_id(env_id).split('/')[-1]}_{scenario}_{algo}_{kind}_s{seed}"
