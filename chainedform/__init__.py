"""chainedform: the second-order chained form and the underactuated manipulator it models.

With the Nakayama & Ito state-transition expert, Gymnasium environments and residual RL.
"""

from chainedform import _signals

if _signals.is_command():  # the chainedform command: a signal while it imports ends it with one line
    _signals.install_early()

from chainedform.controllers import (
    ChainedExpert,
    ManipulatorExpert,
    PDGains,
    Plan,
    SampledChainedExpert,
    chained_expert,
    manipulator_expert,
    plan_rest_to_rest,
)
from chainedform.dynamics import ChainedParams, ManipulatorParams, SingularityError
from chainedform.envs import register_envs
from chainedform.paper.simulation import Trajectory, run_expert, simulate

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
