"""Policies and agents: the expert as a policy, residual RL, training, evaluation."""

from chainedform.agents.comparison import compare
from chainedform.agents.evaluation import evaluate, make_runner
from chainedform.agents.expert_policy import ExpertPolicy, expert_views
from chainedform.agents.residual import ResidualWrapper
from chainedform.agents.training import train

__all__ = ["ExpertPolicy", "ResidualWrapper", "compare", "evaluate", "expert_views", "make_runner", "train"]
