"""The result of one continuous-time run of the paper's expert: its trajectory, errors and JSON record."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from chainedform.controllers.expert import ChainedExpert, ManipulatorExpert
from chainedform.dynamics.maps import u_to_alpha, xi_to_chi
from chainedform.paper.simulation import Trajectory

if TYPE_CHECKING:
    from chainedform.paper.experiments import Case

__all__ = ["Result"]


@dataclass(frozen=True)
class Result:
    """A simulated :class:`Case`.

    Attributes:
        case: what was run.
        rtol: the integrator's relative tolerance.
        trajectory: the motion over ``[0, 5T]``.
        expert: the controller (its plan gives the references).
    """

    case: Case
    rtol: float
    trajectory: Trajectory
    expert: ChainedExpert | ManipulatorExpert

    @property
    def terminal_error(self) -> NDArray[np.float64]:
        """Positions at ``5T`` minus the target, ``(3,)``."""
        return self.trajectory.final[:3] - np.asarray(self.case.target, dtype=float)

    @property
    def terminal_velocity(self) -> NDArray[np.float64]:
        """Velocities at ``5T``, ``(3,)`` (the target is at rest)."""
        return self.trajectory.final[3:]

    def reference(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The plan's references at the trajectory's times, in the system's coordinates.

        Returns:
            ``(x_ref, u_ref)``: reference states ``(n, 6)`` and feedforward inputs ``(n, 2)``
            (``α`` for the manipulator, through the maps at the reference state).
        """
        traj = self.trajectory
        ref = self.expert.plan.evaluate(traj.t, traj.step)
        xi = np.concatenate([ref.xi, ref.xi_dot], axis=-1)
        if isinstance(self.expert, ChainedExpert):
            return xi, ref.u
        chi = xi_to_chi(xi, self.expert.params)
        return chi, u_to_alpha(ref.u, chi)

    def to_dict(self) -> dict[str, Any]:
        """The JSON record of the run (the schema of ``chainedform simulate --json``)."""
        case = self.case
        nominal = case.start if case.nominal_start is None else case.nominal_start
        return {
            "system": case.system,
            "start": [float(v) for v in case.start],
            "target": [float(v) for v in case.target],
            "nominal_start": [float(v) for v in nominal],
            "period": float(case.T),
            "kp": float(case.kp),
            "kd": float(case.kd),
            "transition_value": float(case.c),
            "rtol": float(self.rtol),
            "terminal_error": self.terminal_error.tolist(),
            "terminal_velocity": self.terminal_velocity.tolist(),
            "final_state": self.trajectory.final.tolist(),
        }
