"""Torch-free policies: the expert as a policy, ``replan``, the ``tvlqr`` family, and the policy registry.

The expert's names are imported on first use: the registry (which a command's help reads) does not
load the controllers.
"""

from __future__ import annotations

import importlib
from typing import Any

from chainedform.agents.policies.registry import (
    POLICIES,
    PolicyKind,
    Runner,
    get_policy_kind,
    make_runner,
    parse_policy,
    register_policy,
)

__all__ = [
    "POLICIES",
    "ExpertPolicy",
    "PolicyKind",
    "Runner",
    "ViewPolicy",
    "expert_views",
    "get_policy_kind",
    "make_runner",
    "parse_policy",
    "register_policy",
]


def __getattr__(name: str) -> Any:
    if name in ("ExpertPolicy", "ViewPolicy", "expert_views"):
        return getattr(importlib.import_module("chainedform.agents.policies.expert"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
