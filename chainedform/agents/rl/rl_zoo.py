r"""rl-baselines3-zoo as a client: its hyperparameter files, its residual env wrapper, its run folders.

Train, watch and score a residual agent with rl-zoo (``pip install 'chainedform[zoo]'``)::

    python -m rl_zoo3.train --algo ppo --env chainedform/Manipulator-v1 --gym-packages chainedform \
        --conf-file chainedform/configs/rl_zoo/ppo.yml
    python -m rl_zoo3.enjoy --algo ppo --env chainedform/Manipulator-v1 --gym-packages chainedform \
        --folder logs/ --load-best --no-render -n 5000
    chainedform evaluate --env Manipulator-v1 --policy residual:logs/ppo/chainedform-Manipulator-v1_1

The files ``chainedform/configs/rl_zoo/<algo>.yml`` are derived from ``chainedform/configs/*.yaml``
by :func:`zoo_hyperparameters` (``python -m chainedform.agents.rl.rl_zoo`` rewrites them; a test checks
that they agree). What does not carry over is listed in :data:`NOT_IN_ZOO`.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import gymnasium as gym

from chainedform.agents.residual.wrapper import ResidualWrapper

__all__ = ["NOT_IN_ZOO", "ZOO_ALGOS", "load_zoo_run", "residual_env", "zoo_hyperparameters", "zoo_yaml"]

ZOO_ALGOS = ("ppo", "sac", "td3")
"""The algorithms a ``chainedform/configs/rl_zoo/<algo>.yml`` is shipped for."""

WRAPPER = "chainedform.agents.rl.rl_zoo.residual_env"
RESIDUAL_WRAPPERS = (
    "chainedform.agents.residual.wrapper.ResidualWrapper",
    "chainedform.agents.residual.ResidualWrapper",
)
"""The residual wrapper's class path now and as 0.1.0 wrote it in an rl-zoo run's config."""
"""rl-zoo's ``env_wrapper`` of a residual agent."""

NOT_IN_ZOO = {
    "actor_delay": "chainedform's residual SAC/TD3 classes only (rl-zoo trains SB3's own)",
    "actor_learning_rate": "chainedform's residual SAC/TD3 classes only",
    "eval_freq": "rl-zoo's command line: --eval-freq",
    "n_eval_episodes": "rl-zoo's command line: --eval-episodes",
    "checkpoint_freq": "rl-zoo's command line: --save-freq",
    "normalize_episodes": "rl-zoo normalises with running statistics (VecNormalize), not expert episodes",
}
"""chainedform config keys with no rl-zoo hyperparameter, and where their role goes instead."""


def residual_env(
    env: gym.Env[Any, Any],
    scale: Any = None,
    reward: str = "tracking",
    gate: str | None = None,
    base: str | None = None,
    history: int = 0,
) -> gym.Env[Any, Any]:
    """rl-zoo's ``env_wrapper`` for a residual agent: a :class:`ResidualWrapper` *under* rl-zoo's Monitor.

    rl-zoo (SB3's ``make_vec_env``) wraps each env in a ``Monitor`` first and in ``env_wrapper``
    after, so a plain ``ResidualWrapper`` would sit above the Monitor: the training logs, the
    ``monitor.csv`` files and the ``EvalCallback`` would report the env's own return while ``enjoy``
    (which sums the rewards the agent gets) reports the residual's, and the two differ by the
    log-distances at the start (3.18 against −0.65 on Manipulator-v0). Put beneath the Monitor,
    the residual's reward is what every one of them reports: the return the agent learns. The
    env's own reward of each step stays in ``info["env_reward"]``.

    Args:
        env: the env rl-zoo made (a ``Monitor`` over the chainedform env).
        scale: ``s`` of the residual (see :class:`ResidualWrapper`).
        reward: the residual's reward, ``"tracking"`` or ``"env"``.
        gate: ``"active"`` or ``"none"`` (None: the base's).
        base: the controller the residual corrects (None: ``expert``).
        history: past samples in the residual's observation.
    """
    from stable_baselines3.common.monitor import Monitor

    def wrap(inner: gym.Env[Any, Any]) -> ResidualWrapper:
        return ResidualWrapper(inner, scale=scale, reward=reward, gate=gate, base=base, history=history)

    if isinstance(env, Monitor):
        env.env = wrap(env.env)
        return env
    return wrap(env)


def _dict_literal(d: dict[str, Any]) -> str:
    """``{"a": 1, "b": {"c": [2]}}`` → ``"dict(a=1, b=dict(c=[2]))"``: rl-zoo's form of ``policy_kwargs``."""
    parts = [f"{k}={_dict_literal(v) if isinstance(v, dict) else repr(v)}" for k, v in d.items()]
    return f"dict({', '.join(parts)})"


_WRAPPER_KEYS = {
    "residual_base": "base",
    "residual_scale": "scale",
    "reward": "reward",
    "residual_gate": "gate",
    "residual_history": "history",
}
"""The config keys of the residual's settings, and the keyword of :func:`residual_env` (and the attribute of
:class:`~chainedform.agents.rl.config.RunConfig`) each is."""

_WRAPPER_DEFAULTS = {"base": "expert", "scale": None, "reward": "tracking", "gate": None, "history": 0}
"""The keyword arguments of :func:`residual_env` and their defaults: a zoo file names only the others."""


def zoo_hyperparameters(algo: str) -> dict[str, dict[str, Any]]:
    """The rl-zoo hyperparameters of ``algo`` for every env id, from the run chainedform trains.

    Each env id's :class:`~chainedform.agents.rl.config.RunConfig` of the shipped config (built as
    ``chainedform train`` builds it) in rl-zoo's words: the algorithm's constructor arguments pass
    through, ``log_std_init`` with them in ``policy_kwargs`` (PPO, A2C; SAC and TQC use it only with
    gSDE, so it is left out there); the action noise becomes rl-zoo's ``noise_type``/``noise_std``;
    ``normalize`` becomes observation-only ``VecNormalize``; the residual's settings that differ from
    their defaults become the kwargs of :func:`residual_env`; ``n_envs`` is written for an on-policy
    algorithm and wherever it is not rl-zoo's 1; the keys of :data:`NOT_IN_ZOO` are left out.
    """
    from chainedform.agents.rl.algos import get_algo
    from chainedform.agents.rl.config import RunConfig
    from chainedform.systems import CONFIG_FILES

    entry = get_algo(algo)
    out: dict[str, dict[str, Any]] = {}
    for env_id in CONFIG_FILES:
        run = RunConfig.from_arguments(env_id, "nominal", entry.name, Path("unused"), command=[])
        hp = {k: v for k, v in run.hyperparameters.items() if k not in (*NOT_IN_ZOO, "action_noise")}
        hp["policy"], hp["n_timesteps"] = run.policy, run.n_timesteps
        if not entry.off_policy or run.n_envs != 1:  # on-policy, a rollout is n_steps × n_envs: both written
            hp["n_envs"] = run.n_envs
        if entry.action_noise:
            hp["noise_type"] = "normal"
            hp["noise_std"] = run.action_noise_std
        if run.normalize:
            hp["normalize"] = "{'norm_obs': True, 'norm_reward': False}"
        if hp.get("policy_kwargs"):
            hp["policy_kwargs"] = _dict_literal(hp["policy_kwargs"])
        else:
            hp.pop("policy_kwargs", None)
        settings = {kw: getattr(run, kw) for kw in _WRAPPER_KEYS.values()}
        wrapper = {k: v for k, v in settings.items() if v != _WRAPPER_DEFAULTS[k]}
        hp["env_wrapper"] = [{WRAPPER: wrapper}] if wrapper else WRAPPER
        out[env_id] = dict(sorted(hp.items()))
    return out


def zoo_yaml(algo: str) -> str:
    """The text of ``chainedform/configs/rl_zoo/<algo>.yml``."""
    import yaml

    header = (
        f"# rl-baselines3-zoo hyperparameters of residual {algo.upper()} agents, keyed by env id:\n"
        f"#   python -m rl_zoo3.train --algo {algo} --env chainedform/Manipulator-v1 --gym-packages chainedform \\\n"
        f"#     --conf-file chainedform/configs/rl_zoo/{algo}.yml\n"
        "# Derived from chainedform/configs/*.yaml by chainedform.agents.rl.rl_zoo.zoo_hyperparameters; do not\n"
        "# edit, rewrite with `python -m chainedform.agents.rl.rl_zoo` (tests/test_zoo.py checks they agree).\n"
        "# Left out (see rl_zoo.NOT_IN_ZOO): " + ", ".join(NOT_IN_ZOO) + ".\n"
    )
    return header + yaml.safe_dump(zoo_hyperparameters(algo), sort_keys=False, default_flow_style=False)


def zoo_config_dir() -> Path:
    """Where the rl-zoo files live in the package."""
    from importlib import resources

    return Path(str(resources.files("chainedform.configs"))) / "rl_zoo"


def _zoo_loader() -> Any:
    """A safe YAML loader that also reads the ``OrderedDict`` rl-zoo writes into ``config.yml`` (each key once)."""
    from chainedform._validation import unique_key_loader

    class Loader(unique_key_loader()):  # type: ignore[misc]
        pass

    def ordered(loader: Any, node: Any) -> dict[str, Any]:
        pairs = loader.construct_sequence(node.value[0], deep=True) if node.value else []
        return {k: v for k, v in pairs}

    Loader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", ordered)
    return Loader


def load_zoo_run(path: str | Path) -> tuple[Path, dict[str, Any], Path | None] | None:
    """The model, metadata and ``vecnormalize.pkl`` of an rl-zoo run, or None if ``path`` is not one.

    ``path`` is a run folder (``logs/ppo/chainedform-Manipulator-v0_1``: its ``best_model.zip`` if
    there, else the final model) or a model file in one. rl-zoo's ``<env>/config.yml`` (the
    hyperparameters) and ``<env>/args.yml`` (the command line) say the env, the algorithm and the
    wrapper; the metadata has the keys of chainedform's (``env``, ``algo``, ``kind``, ``scale``, ...).

    Raises:
        ValueError: the run is not of a chainedform env, or its algorithm or wrapper is not one
            chainedform can evaluate.
    """
    from chainedform._validation import load_yaml

    p = Path(path)
    run = p if p.is_dir() else p.parent
    args_files = sorted(run.glob("*/args.yml"))
    if not args_files:
        return None
    params = args_files[0].parent
    args = load_yaml(params / "args.yml", "rl-zoo file", _zoo_loader())
    config = load_yaml(params / "config.yml", "rl-zoo file", _zoo_loader()) or {}
    env_id, algo = str(args.get("env", "")), str(args.get("algo", ""))
    from chainedform.agents.rl.algos import ALGOS
    from chainedform.systems import check_env_id

    try:
        env_id = check_env_id(env_id)
    except ValueError as e:
        raise ValueError(f"rl-zoo run {run}: {e}") from None
    if algo not in ALGOS:
        raise ValueError(f"rl-zoo run {run}: algo {algo!r} is not one chainedform loads (allowed {', '.join(ALGOS)})")
    if p.is_dir():
        model = run / "best_model.zip"
        if not model.is_file():
            model = run / f"{params.name}.zip"
        if not model.is_file():
            raise ValueError(f"rl-zoo run {run}: no best_model.zip and no {params.name}.zip in it")
    else:
        model = p
    wrappers = config.get("env_wrapper")
    wrappers = wrappers if isinstance(wrappers, list) else [] if wrappers is None else [wrappers]
    kwargs: dict[str, Any] = {}
    kind = "scratch"
    for w in wrappers:
        name, kw = next(iter(w.items())) if isinstance(w, dict) else (w, {})
        if name in (WRAPPER, *RESIDUAL_WRAPPERS):
            kind, kwargs = "residual", dict(kw or {})
        else:
            raise ValueError(
                f"rl-zoo run {run}: env_wrapper {name} is not one chainedform evaluate rebuilds "
                f"(allowed: {WRAPPER}, {RESIDUAL_WRAPPERS[0]})"
            )
    env_kwargs = args.get("env_kwargs") or config.get("env_kwargs") or {}
    meta = {
        "env": env_id,
        "algo": algo,
        "kind": kind,
        "scenario": env_kwargs.get("scenario", "nominal"),
        "scale": kwargs.get("scale"),
        # an rl-zoo run saved by chainedform 0.1.0 may name the base by its older flag theta_aware
        "base": kwargs.get("base") or ("expert-theta" if kwargs.get("theta_aware") else "expert"),
        "history": int(kwargs.get("history") or 0),
        "reward": kwargs.get("reward", "tracking"),
        "gate": kwargs.get("gate"),
        "source": "rl-zoo",
        "rl_zoo_run": str(run),
    }
    stats = params / "vecnormalize.pkl"
    return model, meta, (stats if stats.is_file() else None)


def main(argv: list[str] | None = None) -> int:
    """Rewrite ``chainedform/configs/rl_zoo/<algo>.yml`` from the shipped configs."""
    folder = zoo_config_dir()
    folder.mkdir(exist_ok=True)
    for algo in ZOO_ALGOS:
        (folder / f"{algo}.yml").write_text(zoo_yaml(algo))
        print(folder / f"{algo}.yml")
    return 0


if __name__ == "__main__":
    sys.exit(main())
