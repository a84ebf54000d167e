"""Policies and agents: the expert as a policy, residual RL, evaluation."""

from chainedform.agents.expert_policy import ExpertPolicy, expert_views

__all__ = ["ExpertPolicy", "expert_views"]
