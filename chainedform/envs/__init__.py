"""Gymnasium environments of the chained form and the manipulator, and their scenarios."""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from chainedform.envs.chained_form import ChainedFormEnv
from chainedform.envs.manipulator import ManipulatorEnv
from chainedform.envs.scenarios import SCENARIOS, Perturbation, Scenario, describe_scenarios, get_scenario
from chainedform.envs.vector import ChainedFormVectorEnv, ManipulatorVectorEnv

__all__ = [
    "ENV_IDS",
    "SCENARIOS",
    "ChainedFormEnv",
    "ChainedFormVectorEnv",
    "ManipulatorEnv",
    "ManipulatorVectorEnv",
    "Perturbation",
    "Scenario",
    "describe_scenarios",
    "get_scenario",
    "register_envs",
]

ENV_IDS = ("chainedform/ChainedForm-v0", "chainedform/Manipulator-v0")


def register_envs() -> None:
    """Register both env ids with Gymnasium (idempotent).

    The episode limit (``5T / dt`` steps) is counted by the envs themselves, since ``T`` and
    ``dt`` are arguments.
    """
    entries = {
        "chainedform/ChainedForm-v0": ("chainedform.envs.chained_form:ChainedFormEnv", "ChainedFormVectorEnv"),
        "chainedform/Manipulator-v0": ("chainedform.envs.manipulator:ManipulatorEnv", "ManipulatorVectorEnv"),
    }
    for env_id, (entry, vector) in entries.items():
        if env_id not in registry:
            register(id=env_id, entry_point=entry, vector_entry_point=f"chainedform.envs.vector:{vector}")
