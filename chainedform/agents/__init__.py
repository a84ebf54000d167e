"""Everything that acts on an env, one subpackage per concept.

- :mod:`chainedform.agents.policies`: torch-free policies (the expert, ``replan``, the ``tvlqr``
  family) and the policy registry;
- :mod:`chainedform.agents.residual`: residual bases, the batched residual core, the single-env
  wrapper and the native vector env;
- :mod:`chainedform.agents.rl`: training with stable-baselines3, the algorithm registry, model
  loading, the rl-baselines3-zoo client.

The names below are imported on first use, so that ``import chainedform.agents`` costs nothing.
"""

from __future__ import annotations

from chainedform._lazy import lazy_names

__all__ = ["ExpertPolicy", "ResidualWrapper", "RunConfig", "expert_views", "make_runner", "train"]

_HOME = {
    "ExpertPolicy": "chainedform.agents.policies.expert",
    "expert_views": "chainedform.agents.policies.expert",
    "make_runner": "chainedform.agents.policies.registry",
    "ResidualWrapper": "chainedform.agents.residual.wrapper",
    "RunConfig": "chainedform.agents.rl.config",
    "train": "chainedform.agents.rl.train",
}


__getattr__ = lazy_names(__name__, _HOME)
