"""Planner, tracking law and experts (depend on :mod:`chainedform.dynamics` only)."""

from chainedform.controllers.expert import (
    ChainedExpert,
    ManipulatorExpert,
    SampledChainedExpert,
    SampledManipulatorExpert,
    chained_expert,
    manipulator_expert,
    manipulator_plan,
)
from chainedform.controllers.planner import ACTIVE, N_STEPS, Plan, PlanPoint, SampledPlan, plan_rest_to_rest
from chainedform.controllers.tracking import PDGains, pd_input

__all__ = [
    "ACTIVE",
    "N_STEPS",
    "ChainedExpert",
    "ManipulatorExpert",
    "PDGains",
    "Plan",
    "PlanPoint",
    "SampledChainedExpert",
    "SampledManipulatorExpert",
    "SampledPlan",
    "chained_expert",
    "manipulator_expert",
    "manipulator_plan",
    "pd_input",
    "plan_rest_to_rest",
]
