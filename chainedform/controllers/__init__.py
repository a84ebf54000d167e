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
from chainedform.controllers.tvlqr import (
    CHAINED_HOLD,
    MANIPULATOR_HOLD,
    TVLQR,
    HeldInputModel,
    check_weights,
    held_input_model,
    reference_rollout,
    riccati_gains,
    tvlqr_for,
    tvlqr_from_reference,
)

__all__ = [
    "CHAINED_HOLD",
    "MANIPULATOR_HOLD",
    "TVLQR",
    "HeldInputModel",
    "check_weights",
    "held_input_model",
    "reference_rollout",
    "riccati_gains",
    "tvlqr_for",
    "tvlqr_from_reference",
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
