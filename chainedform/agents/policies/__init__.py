"""Torch-free policies: the expert as a policy, ``replan``, the ``tvlqr`` family, and the policy registry.

The expert's names are imported on first use: the registry (which a command's help reads) does not
load the controllers.
"""

from __future__ import annotations

from chainedform._lazy import lazy_names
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


__getattr__ = lazy_names(
    __name__,
    {name: "chainedform.agents.policies.expert" for name in ("ExpertPolicy", "ViewPolicy", "expert_views")},
)
