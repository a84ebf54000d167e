"""chainedform: the second-order chained form and the underactuated manipulator it models.

With the Nakayama & Ito state-transition expert, Gymnasium environments and residual RL.
"""

from chainedform import _signals

if _signals.is_command():  # the chainedform command: a signal while it imports ends it with one line
    _signals.install_early()

from chainedform._lazy import lazy_names
from chainedform.envs import register_envs

register_envs()

__version__ = "0.2.0"

__all__ = [
    "ChainedExpert",
    "ChainedParams",
    "ManipulatorExpert",
    "ManipulatorParams",
    "PDGains",
    "Plan",
    "SampledChainedExpert",
    "SingularityError",
    "Trajectory",
    "__version__",
    "chained_expert",
    "manipulator_expert",
    "plan_rest_to_rest",
    "run_expert",
    "simulate",
]

# the names above come from their modules on first use: ``import chainedform`` registers the envs and
# no more, so the command's help and a library user's import do not load the controllers
_LAZY = {
    "ChainedExpert": "chainedform.controllers",
    "ManipulatorExpert": "chainedform.controllers",
    "PDGains": "chainedform.controllers",
    "Plan": "chainedform.controllers",
    "SampledChainedExpert": "chainedform.controllers",
    "chained_expert": "chainedform.controllers",
    "manipulator_expert": "chainedform.controllers",
    "plan_rest_to_rest": "chainedform.controllers",
    "ChainedParams": "chainedform.dynamics",
    "ManipulatorParams": "chainedform.dynamics",
    "SingularityError": "chainedform.dynamics",
    "Trajectory": "chainedform.paper.simulation",
    "run_expert": "chainedform.paper.simulation",
    "simulate": "chainedform.paper.simulation",
}


__getattr__ = lazy_names(__name__, _LAZY)
