"""The policy kinds of trained agents: ``residual:PATH_OR_NAME`` and ``scratch:PATH_OR_NAME``.

They join the torch-free kinds of :mod:`chainedform.agents.policies.registry` when this module is
imported (:mod:`chainedform.evaluation.rollout` does, so every command that runs a policy knows them);
loading a model imports SB3 then, not before.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from chainedform.agents.policies.registry import PolicyKind, Runner, register_policy
from chainedform.agents.residual.core import ResidualCore, check_scale, default_scale
from chainedform.agents.residual.plant import (
    Estimator,
    PlantFeatures,
    PlantResidualWrapper,
    get_estimator,
    true_plants,
)
from chainedform.agents.residual.wrapper import ResidualWrapper
from chainedform.agents.rl.models import load_agent, resolve_model

__all__: list[str] = []


def _agent(kind: str, privileged: bool = False) -> Callable[[Any, str | None], Runner]:
    def build(env: Any, arg: str | None) -> Runner:
        assert arg is not None
        env_id = env.spec.id if env.spec is not None else None
        model, meta = load_agent(resolve_model(arg), env_id, kind, policy_only=True)  # acting needs no optimizer
        if privileged and not meta.get("plant"):
            raise ValueError(
                f"model {arg}: residual-privileged runs a residual trained with the plant vector; "
                f"this one has none: use residual:{arg}"
            )
        normalize = _vecnormalize(meta.get("vecnormalize"))
        estimator = _estimator(meta, privileged)
        if hasattr(env, "num_envs"):  # a native vector env: one predict for every sub-env
            return _vector_agent(env, model, meta, normalize, estimator)
        if kind == "residual":
            env = ResidualWrapper(
                env,
                scale=meta.get("scale"),
                base=meta["base"],
                history=meta["history"],
                reward=meta.get("reward", "tracking"),
                gate=meta.get("gate"),
            )
            if meta.get("plant"):
                env = PlantResidualWrapper(env, estimator)
        return Runner(env, lambda o: model.predict(normalize(o), deterministic=True)[0], "", meta)

    return build


def _estimator(meta: dict[str, Any], privileged: bool) -> Estimator | None:
    """The estimate a residual trained with the plant vector runs with: its ``plant_estimator``'s (None: the truth)."""
    name = meta.get("plant_estimator")
    if privileged or not meta.get("plant") or name is None:
        return None
    return get_estimator(name, meta["env"])


def _vector_agent(
    vec: Any, model: Any, meta: dict[str, Any], normalize: Callable[[Any], Any], estimator: Estimator | None
) -> Runner:
    """An SB3 agent on a native vector env: ``predict`` takes and returns one row per sub-env.

    A residual's runner returns the physical input ``u_base + g ⊙ s ⊙ a`` (what the single-env
    :class:`~chainedform.agents.residual.wrapper.ResidualWrapper` sends to its env), its features computed
    for all sub-envs at once by one :class:`~chainedform.agents.residual.core.ResidualCore`.
    """
    if meta["kind"] != "residual":
        return Runner(vec, lambda o: model.predict(normalize(o), deterministic=True)[0], "", meta)
    scale = check_scale(meta.get("scale"), default_scale(vec))
    core = ResidualCore(vec, meta["base"], meta.get("gate"), scale, meta["history"])
    truth = true_plants(vec) if estimator is None else None
    plant = PlantFeatures(core.n, core.K, (core.lo, core.hi), truth, estimator) if meta.get("plant") else None

    def predict(obs: Any) -> Any:
        aug = np.concatenate([obs, core.observe()], axis=1)
        if plant is not None:
            k, m, _ = core.read()
            aug = np.concatenate([aug, plant.observe(k, m)], axis=1)
        a = model.predict(normalize(aug), deterministic=True)[0]
        u = core.action(a).copy()
        if plant is not None:
            plant.record(u)
        return u

    return Runner(vec, predict, "", meta)


def _vecnormalize(path: str | None) -> Callable[[Any], Any]:
    """The observation map of an rl-zoo model's saved ``VecNormalize`` statistics (identity if none)."""
    if path is None:
        return lambda o: o
    from chainedform.agents.rl.safe_files import load_vecnormalize

    return load_vecnormalize(path).normalize_obs


register_policy(
    PolicyKind(
        "residual",
        "a residual agent on its base controller: a model written by train, or a shipped agent's name",
        _agent("residual"),
        needs_model=True,
        check_arg=resolve_model,
        vector=True,
    )
)
register_policy(
    PolicyKind(
        "residual-privileged",
        "a residual trained with the plant vector, run with the episode's true one (a bound: not its estimate)",
        _agent("residual", privileged=True),
        needs_model=True,
        check_arg=resolve_model,
        vector=True,
    )
)
register_policy(
    PolicyKind(
        "scratch",
        "an agent trained from scratch on the plain env: a model file, or a shipped agent's name",
        _agent("scratch"),
        needs_model=True,
        check_arg=resolve_model,
        vector=True,
    )
)
