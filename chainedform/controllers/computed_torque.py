"""Computed torque: an ``α``-level expert on the reduced model turned into the full arm's joint torques (theory §7)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from chainedform.dynamics.arm3link import ArmParams, alpha_to_torque_components, inverse_kinematics_components
from chainedform.dynamics.manipulator import manipulator_zoh

__all__ = ["ComputedTorqueExpert"]


class ComputedTorqueExpert:
    """An ``α``-level expert on the reduced model turned into joint torques (computed torque, theory §7).

    ``τ_k = alpha_to_torque(IK(χ_mid), α_k)`` with ``α_k`` the reduced-model expert's input at the
    measured ``χ_k`` and ``χ_mid`` the reduced model's state after holding ``α_k`` for ``dt/2``
    (``hold="midpoint"``; ``"start"``: at ``χ_k`` itself). The arm holds ``τ``, not ``α``: ``α``
    then drifts within a sample, and evaluating the map at the midpoint cancels the first-order
    part of that drift.

    Args:
        inner: the reduced model's sampled expert (``input_at(k, χ) -> α``).
        params: the arm model (the nominal one).
        dt: sample time [s].
        hold: ``"midpoint"`` or ``"start"``.
    """

    def __init__(self, inner: Any, params: ArmParams, dt: float, hold: str = "midpoint") -> None:
        if hold not in ("midpoint", "start"):
            raise ValueError(f"hold must be 'midpoint' or 'start', got {hold!r}")
        self.inner, self.params, self.dt, self.hold = inner, params, dt, hold

    @property
    def reference_xi(self) -> NDArray[np.float64]:
        """The reduced-model plan the inner expert tracks, ``(K + 1, 6)`` in ξ."""
        return self.inner.reference_xi

    @property
    def plan_steps(self) -> NDArray[np.int64]:
        """The plan step (1..5) of each sample."""
        return self.inner.plan_steps

    def alpha_at(self, k: int, chi: Sequence[float]) -> tuple[float, float]:
        """The reduced model's input ``α`` at sample ``k``."""
        return self.inner.input_at(k, chi)

    def input_at(self, k: int, chi: Sequence[float]) -> tuple[float, float]:
        """The held torques ``(τ1, τ2)`` at sample ``k`` for the measured χ-state."""
        a1, a2 = self.alpha_at(k, chi)
        x: tuple[float, ...] = tuple(float(v) for v in chi[:6])
        if self.hold == "midpoint":
            x = manipulator_zoh(x[0], x[1], x[2], x[3], x[4], x[5], a1, a2, self.dt / 2)
        tau = alpha_to_torque_components(inverse_kinematics_components(x, self.params), a1, a2, self.params)
        return tau[0], tau[1]
