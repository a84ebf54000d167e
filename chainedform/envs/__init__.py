"""Gymnasium environments of the chained form and the manipulator, and their scenarios."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from gymnasium.envs.registration import register, registry

from chainedform._lazy import lazy_names
from chainedform.envs.task import N_STEPS, TaskConfig
from chainedform.scenarios import (
    SCENARIOS,
    SCENARIOS_V1,
    VERSIONS,
    Perturbation,
    Scenario,
    describe_scenarios,
    get_scenario,
    scenario_registry,
)
from chainedform.systems import SYSTEMS, System, register_system

if TYPE_CHECKING:
    from chainedform.envs.rest_to_rest import RestToRestEnv
    from chainedform.envs.vector import RestToRestVectorEnv


def _register_builtin_systems() -> None:
    """The built-in systems, in this order; their env modules are imported when the systems are first read."""
    for module, name in (("chained_form", "CHAINED"), ("manipulator", "MANIPULATOR")):
        register_system(getattr(importlib.import_module(f"chainedform.envs.{module}"), name))


SYSTEMS.defer(_register_builtin_systems)

__all__ = [
    "ARM_ENV_ID",
    "ARM_ENV_IDS",
    "DEFAULT_ENV_ID",
    "ENV_IDS",
    "MAX_EPISODE_STEPS",
    "SCENARIOS",
    "SCENARIOS_V1",
    "ChainedFormEnv",
    "ChainedFormVectorEnv",
    "ManipulatorEnv",
    "ManipulatorVectorEnv",
    "Perturbation",
    "RestToRestEnv",
    "RestToRestVectorEnv",
    "Scenario",
    "describe_scenarios",
    "get_scenario",
    "id_version",
    "register_envs",
    "register_system_env",
    "scenario_registry",
]

MAX_EPISODE_STEPS = N_STEPS * round(TaskConfig.T / TaskConfig.dt)
"""The registered time limit: ``5T / dt`` of the default ``T = 1`` s and ``dt = 0.01`` s, 500 steps."""

ENV_IDS = (
    "chainedform/ChainedForm-v0",
    "chainedform/Manipulator-v0",
    "chainedform/ChainedForm-v1",
    "chainedform/Manipulator-v1",
)
"""The native ids, in registration order: ``-v0`` (the paper's start and target, the 0.2.0 benchmark's
fixed magnitudes), then ``-v1`` (start, target and every scenario's magnitude drawn per episode)."""
ARM_ENV_IDS = ("chainedform/Arm3Link-v1", "chainedform/Arm3Link-v0")
ARM_ENV_ID = "chainedform/Arm3Link-v1"
"""The full arm in MuJoCo (the ``arm`` extra); its module is imported by ``gym.make`` only, so
``import chainedform`` needs no mujoco."""
DEFAULT_ENV_ID = "chainedform/Manipulator-v1"
"""The env every command and function defaults to."""


def id_version(env_id: str) -> int:
    """The version of a registered id, from its ``-vN`` suffix (0 for an id without one)."""
    head, _, tail = env_id.rpartition("-v")
    return int(tail) if head and tail.isdigit() else 0


def register_envs() -> None:
    """Register the env ids with Gymnasium (idempotent): ``-v0`` and ``-v1`` of each system and the arm.

    A ``-v1`` id makes its env with ``version=1`` (start, target and every scenario's magnitude drawn
    per episode); ``-v0`` with the constructor's default, ``version=0``.

    With ``max_episode_steps = 500`` (:data:`MAX_EPISODE_STEPS`, ``5T / dt`` of the default ``T``
    and ``dt``): ``gym.make`` adds Gymnasium's ``TimeLimit`` and ``make_vec`` passes it to the
    native vector env; :func:`~chainedform.envs.rest_to_rest.own_horizon` says how it and the
    task's own end ``5T / dt`` relate when ``T`` or ``dt`` change.
    """
    vector = "chainedform.envs.vector:"
    entries = {  # the arm has no native vector env: make_vec steps it with vectorization_mode="sync"
        "ChainedForm": ("chainedform.envs.chained_form:ChainedFormEnv", f"{vector}ChainedFormVectorEnv"),
        "Manipulator": ("chainedform.envs.manipulator:ManipulatorEnv", f"{vector}ManipulatorVectorEnv"),
        "Arm3Link": ("chainedform.envs.arm3link.env:Arm3LinkEnv", None),
    }
    for version in VERSIONS:
        for name, (entry, vector_entry) in entries.items():
            env_id = f"chainedform/{name}-v{version}"
            if env_id not in registry:
                register(
                    id=env_id,
                    entry_point=entry,
                    vector_entry_point=vector_entry,
                    max_episode_steps=MAX_EPISODE_STEPS,
                    kwargs={"version": version} if version else {},
                )


def register_system_env(
    system: System, env_id: str | None = None, *, replace: bool = False
) -> tuple[type[RestToRestEnv], type[RestToRestVectorEnv]]:
    """Register ``system`` (:func:`~chainedform.systems.register_system`) and give it a Gymnasium id.

    The id's env is the rest-to-rest task on that plant (a :class:`RestToRestEnv` whose ``system``
    is this entry), with its native vector env as the ``vector_entry_point``: ``gym.make(env_id)``
    and ``gym.make_vec(env_id, num_envs, vectorization_mode="vector_entry_point")`` then work as for
    the built-in ids.

    Args:
        system: the plant's registry entry.
        env_id: the Gymnasium id; default ``system.env_id``.
        replace: redefine a system (and id) registered already.

    Returns:
        The env class and the vector env class made for it.

    Raises:
        ValueError: the system or the id is registered already (and not ``replace``).
    """
    env_id = system.env_id if env_id is None else env_id
    if env_id in registry and not replace:
        raise ValueError(f"env id {env_id!r} is registered already (pass replace=True to redefine it)")
    from chainedform.envs.rest_to_rest import RestToRestEnv
    from chainedform.envs.vector import RestToRestVectorEnv

    register_system(system, replace=replace)
    name = "".join(part.capitalize() for part in system.name.replace("-", "_").split("_"))
    doc = f"The rest-to-rest task on the system {system.name!r} (``{env_id}``); see :class:`RestToRestEnv`."
    env_class: Any = type(f"{name}Env", (RestToRestEnv,), {"system": system, "__doc__": doc})
    vector_class: Any = type(
        f"{name}VectorEnv", (RestToRestVectorEnv,), {"env_class": env_class, "__doc__": f"``{env_id}`` as arrays."}
    )
    if env_id in registry:
        del registry[env_id]
    register(id=env_id, entry_point=env_class, vector_entry_point=vector_class, max_episode_steps=MAX_EPISODE_STEPS)
    return env_class, vector_class


# the env classes come from their modules on first use: registering the ids needs none of them, so
# ``import chainedform`` (and the command's help) does not load the dynamics' and controllers' code
_CLASSES = {
    "ChainedFormEnv": "chainedform.envs.chained_form",
    "ManipulatorEnv": "chainedform.envs.manipulator",
    "RestToRestEnv": "chainedform.envs.rest_to_rest",
    "ChainedFormVectorEnv": "chainedform.envs.vector",
    "ManipulatorVectorEnv": "chainedform.envs.vector",
    "RestToRestVectorEnv": "chainedform.envs.vector",
}


__getattr__ = lazy_names(__name__, _CLASSES)
