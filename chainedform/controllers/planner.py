"""The state-transition feedforward plan, rest to rest (theory §2).

Five steps of one period ``T`` each, ``ω = 2π/T``, ``τ`` the time since the step began. In each
step one coordinate is active and driven by ``q(τ) = a ω² sin(ωτ)``; the other input is zero:

==== ==== ==== ====== =====================================================
step  u1   u2  active moves
==== ==== ==== ====== =====================================================
1     0    q2   ξ2    from its start to ``c``
2     q3   0    ξ3    to its target; ξ1 moves by the same amount over ``c``
3     0    q2   ξ2    from ``c`` to 0
4     q1   0    ξ1    to its target; ξ3 stays (ξ2 = 0)
5     0    q2   ξ2    from 0 to its target
==== ==== ==== ====== =====================================================

A full period of ``q`` moves its double integrator by ``2πa`` and returns its velocity to the
start value, so the amplitude of a step is its displacement over ``2π`` (over ``2πc`` in step 2).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from chainedform import _validation as check
from chainedform._validation import plain
from chainedform.dynamics.chained import chained_zoh

__all__ = ["ACTIVE", "INPUT_OF_STEP", "N_STEPS", "Plan", "PlanPoint", "SampledPlan", "plan_rest_to_rest"]

N_STEPS = 5
ACTIVE = (1, 2, 1, 0, 1)
"""Index (0-based: ξ1, ξ2, ξ3) of the active coordinate of steps 1..5."""
INPUT_OF_STEP = (1, 0, 1, 0, 1)
"""Which input (0: u1, 1: u2) carries ``q`` in steps 1..5 (0-based, as :data:`ACTIVE`).

Step ``j`` drives its active coordinate (:data:`ACTIVE`) through this input alone: ``u2`` in steps 1,
3 and 5 (ξ2), ``u1`` in step 2 (ξ3, through ``ξ̈3 = ξ2 u1``) and step 4 (ξ1). A residual gated to the
step's active input (``gate="active"``) corrects this input only."""


class PlanPoint(NamedTuple):
    """The plan at some time(s); every field has a leading shape of the times ``t``.

    Attributes:
        q: sinusoidal input of each coordinate ``(..., 3)``: ``q_i`` is nonzero only for the
            active coordinate ``i`` of the step (``u1 = q1`` in step 4, ``u1 = q3`` in step 2,
            ``u2 = q2`` in steps 1, 3, 5).
        xi: reference positions ``(..., 3)``.
        xi_dot: reference velocities ``(..., 3)``.
        u: feedforward input ``(..., 2)``.
        step: plan step 1..5, or 6 once the motion is over (``t ≥ 5T``; inputs zero).
    """

    q: NDArray[np.float64]
    xi: NDArray[np.float64]
    xi_dot: NDArray[np.float64]
    u: NDArray[np.float64]
    step: NDArray[np.int64]


def _onehot(columns: tuple[int, ...], width: int) -> NDArray[np.float64]:
    """Per step 1..6 a row with 1 in the step's column (row 6, at rest: zeros)."""
    table = np.zeros((N_STEPS + 1, width))
    table[np.arange(N_STEPS), columns] = 1.0
    return table


_ACTIVE_ONEHOT = _onehot(ACTIVE, 3)  # which coordinate q drives
_INPUT_ONEHOT = _onehot(INPUT_OF_STEP, 2)  # which input carries it


@dataclass(frozen=True)
class Plan:
    """A rest-to-rest state-transition plan; build it with :func:`plan_rest_to_rest`.

    Attributes:
        xi0: start positions ``(3,)`` (at rest).
        xi_target: target positions ``(3,)`` (at rest).
        T: period of one step [s].
        c: transition value held by ξ2 in step 2.
        amplitudes: ``a`` of steps 1..5, ``(5,)``.
        waypoints: positions at the boundaries ``t = kT``, ``k = 0..5``, shape ``(6, 3)``.
    """

    xi0: NDArray[np.float64]
    xi_target: NDArray[np.float64]
    T: float
    c: float
    amplitudes: NDArray[np.float64]
    waypoints: NDArray[np.float64]

    @property
    def omega(self) -> float:
        """``ω = 2π / T`` [rad/s]."""
        return 2 * np.pi / self.T

    @property
    def duration(self) -> float:
        """``5T`` [s]."""
        return N_STEPS * self.T

    @property
    def active(self) -> tuple[int, ...]:
        """Active coordinate (0-based) of steps 1..5."""
        return ACTIVE

    def _gains(self) -> NDArray[np.float64]:
        """How each coordinate follows the step's unit motion, ``(6, 3)`` (row 5: at rest)."""
        g = np.zeros((N_STEPS + 1, 3))
        g[0, 1] = g[2, 1] = g[4, 1] = 1.0
        g[1, 0], g[1, 2] = 1.0, self.c
        g[3, 0] = 1.0
        return g

    def step_at(self, t: ArrayLike) -> NDArray[np.int64]:
        """Plan step 1..5 at time(s) ``t`` (6 once ``t ≥ 5T``); a boundary belongs to the later step."""
        t = np.asarray(t, dtype=float)
        return np.clip(np.floor(t / self.T), 0, N_STEPS).astype(np.int64) + 1

    def evaluate(self, t: ArrayLike, step: ArrayLike | None = None) -> PlanPoint:
        """The references at time(s) ``t`` [s], ``t ≥ 0``.

        Args:
            t: time(s), any shape.
            step: evaluate as if in this step (1..6) instead of the one ``t`` falls in: the
                continuous-time simulator passes it to take a boundary from the left.

        Returns:
            A :class:`PlanPoint` with leading shape ``np.shape(t)``.
        """
        t = np.asarray(t, dtype=float)
        if np.any(~(t >= 0)):
            raise ValueError(f"t must be finite and >= 0, got {plain(t)}")
        s = self.step_at(t) if step is None else np.broadcast_to(np.asarray(step), t.shape)
        k = s - 1
        tau = np.where(k < N_STEPS, t - np.minimum(k, N_STEPS - 1) * self.T, 0.0)
        w = self.omega
        amplitudes, gains = self._step_tables
        a = amplitudes[k]
        disp = a * (w * tau - np.sin(w * tau))
        vel = a * w * (1 - np.cos(w * tau))
        acc = a * w * w * np.sin(w * tau)
        g = gains[k]
        xi = self.waypoints[k] + g * disp[..., None]
        xi_dot = g * vel[..., None]
        q = _ACTIVE_ONEHOT[k] * acc[..., None]
        u = _INPUT_ONEHOT[k] * acc[..., None]
        return PlanPoint(q=q, xi=xi, xi_dot=xi_dot, u=u, step=np.asarray(s, dtype=np.int64))

    @functools.cached_property
    def _step_tables(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Per step 1..6: the amplitude (0 at rest) and :meth:`_gains`, made once (an ODE evaluates often)."""
        return np.append(self.amplitudes, 0.0), self._gains()

    def sampled(self, dt: float) -> SampledPlan:
        """The zero-order-hold version of this plan at sample time ``dt`` (theory §5)."""
        return SampledPlan.from_plan(self, dt)


def plan_rest_to_rest(xi0: ArrayLike, xi_target: ArrayLike, T: float = 1.0, c: float = 1.0) -> Plan:
    """Plan the five-step rest-to-rest motion of the chained form (theory §2).

    Args:
        xi0: start ``(ξ1, ξ2, ξ3)`` at rest.
        xi_target: target ``(ξ1*, ξ2*, ξ3*)`` at rest.
        T: period of one step [s], > 0.
        c: transition value that ξ2 holds in step 2, ≠ 0 (the paper uses 1).

    Returns:
        The :class:`Plan`.
    """
    xi0 = check.vector("xi0", xi0, 3)
    xi_target = check.vector("xi_target", xi_target, 3)
    T = check.positive("T", T)
    c = check.finite("c", c)
    if c == 0:
        raise ValueError("c (transition value) must be nonzero: with ξ2 = 0 in step 2, ξ3 cannot move")
    w = np.empty((N_STEPS + 1, 3))
    w[0] = xi0
    d3 = xi_target[2] - xi0[2]
    w[1] = (xi0[0], c, xi0[2])
    w[2] = (xi0[0] + d3 / c, c, xi_target[2])
    w[3] = (w[2, 0], 0.0, xi_target[2])
    w[4] = (xi_target[0], 0.0, xi_target[2])
    w[5] = xi_target
    disp = np.array([w[k + 1, ACTIVE[k]] - w[k, ACTIVE[k]] for k in range(N_STEPS)])
    amplitudes = disp / (2 * np.pi)
    amplitudes[1] /= c
    return Plan(xi0=xi0, xi_target=xi_target, T=T, c=c, amplitudes=amplitudes, waypoints=w)


@dataclass(frozen=True)
class SampledPlan:
    """The plan under zero-order hold at sample time ``dt`` (theory §5).

    The held input over ``[t_k, t_k + dt)`` is the interval average of the sinusoid,
    ``ū_k = a ω (cos ωτ_k − cos ω(τ_k + dt)) / dt``; the references are the exact discrete
    trajectory that this input produces from the plan's start, so that nominal tracking
    error, and hence the feedback term, is zero at every sample.

    Attributes:
        plan: the continuous plan.
        dt: sample time [s]; ``T`` is a whole multiple of it.
        q: held sinusoid of each coordinate ``(K, 3)`` for samples ``k = 0..K−1``, ``K = 5T/dt``.
        u: held feedforward input ``(K, 2)``.
        x: reference state ``(ξ, ξ̇)`` at samples ``k = 0..K``, shape ``(K + 1, 6)``.
        step: plan step of each sample ``(K,)``, 1..5.
    """

    plan: Plan
    dt: float
    q: NDArray[np.float64]
    u: NDArray[np.float64]
    x: NDArray[np.float64]
    step: NDArray[np.int64]

    @classmethod
    def from_plan(cls, plan: Plan, dt: float) -> SampledPlan:
        """Sample ``plan`` at ``dt`` (``T`` must be a whole multiple of ``dt``)."""
        dt = check.positive("dt", dt)
        n = check.steps_per_period(plan.T, dt)
        k_all = np.arange(N_STEPS * n)
        step = k_all // n + 1
        tau0 = (k_all % n) * dt
        w = plan.omega
        a = plan.amplitudes[step - 1]
        avg = a * w * (np.cos(w * tau0) - np.cos(w * (tau0 + dt))) / dt
        q = np.zeros((len(k_all), 3))
        q[k_all, np.asarray(ACTIVE)[step - 1]] = avg
        u = np.zeros((len(k_all), 2))
        u[k_all, np.asarray(INPUT_OF_STEP)[step - 1]] = avg
        p1, p2, p3 = (float(v) for v in plan.xi0)
        rows = [(p1, p2, p3, 0.0, 0.0, 0.0)]
        for u1, u2 in u.tolist():  # floats: 50x faster than stepping (6,) arrays
            rows.append(chained_zoh(*rows[-1], u1, u2, dt))
        return cls(plan=plan, dt=dt, q=q, u=u, x=np.array(rows), step=step)

    @property
    def n_samples(self) -> int:
        """Number of held inputs ``K = 5T / dt``."""
        return len(self.u)
