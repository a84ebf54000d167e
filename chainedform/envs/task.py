"""The rest-to-rest task: its configuration, reward, distance, termination, success and time features.

## Rewards

With the distance to the target at rest ``D = sqrt(|p − p*|² + w_v |ṗ|²)`` (:func:`error_distance`,
in the system's own coordinates) and the potential ``Φ = −log(D + δ)`` (:func:`potential`)::

    r_k = Φ(s_{k+1}) − Φ(s_k) − β |a_k|² dt            (:func:`reward_terms`)

so the undiscounted return is ``log(D_0 + δ) − log(D_K + δ) − β Σ|a|² dt``: a monotone function of
how close the motion ends to the target at rest, up to effort (``a`` the clipped action). A
terminating step (:func:`is_failure`) gives ``−failure_penalty`` instead, and ``Φ`` stays that of the
last state before it. Defaults (:class:`TaskConfig`): ``w_v = 1``, ``δ = 1e-3``, ``β = 1e-3``,
penalty 10. This is the one statement of the reward; the env manuals refer to it.

Every function here is component-wise, on Python floats (the single env's step) or arrays (the
rows of a batch); the vector env's compiled loops (:mod:`chainedform.envs.transition`) do the same
operations in the same order, and the tests hold the two equal bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from chainedform import _validation as check

__all__ = [
    "DT_MIN",
    "MAX_SAMPLES",
    "N_STEPS",
    "plan_step_at",
    "OBS_SIZE",
    "T_MAX",
    "TaskConfig",
    "error_distance",
    "is_failure",
    "kick",
    "noisy_input",
    "phase_features",
    "plan_step",
    "potential",
    "reward_terms",
    "within_tolerance",
]

N_STEPS = 5
"""Steps of the plan; an episode lasts ``N_STEPS · T``."""


def plan_step_at(k: Any, n_samples: int) -> Any:
    """The plan step that sample index ``k`` (an int or an array) begins, -1 where it begins none.

    An episode of ``n_samples`` samples has :data:`N_STEPS` steps of ``n_samples // N_STEPS``; sample
    ``n_samples`` (the end) begins none.
    """
    per_step = n_samples // N_STEPS
    k = np.asarray(k)
    return np.where((k % per_step == 0) & (k < n_samples), k // per_step, -1)


OBS_SIZE = 15
"""Entries of an observation: measured state (6), target (3), nominal start (3), time features (3)."""
Point = tuple[float, float, float]
T_MAX = 100.0
"""The largest period ``T`` [s] an env accepts: ``T`` in ``(0, T_MAX]``."""
DT_MIN = 1e-4
"""The smallest sample time ``dt`` [s] an env accepts: ``dt`` in ``[DT_MIN, T]``."""
MAX_SAMPLES = 100_000
"""The most samples ``5T / dt`` an episode may have (the env keeps per-sample tables of them)."""


@dataclass(frozen=True)
class TaskConfig:
    """Everything that defines the task apart from the system; validated once in the env.

    Attributes:
        T: period of one plan step [s], in ``(0, T_MAX]``; the episode lasts ``5T``.
        dt: sample time [s], in ``[DT_MIN, T]``; ``T`` must be a whole multiple of it, and
            ``5T / dt ≤ MAX_SAMPLES``.
        action_low: lower action bound ``(2,)``.
        action_high: upper action bound ``(2,)``.
        velocity_weight: weight ``w_v`` of the velocity error in the distance ``D``.
        error_floor: ``δ`` in the potential ``Φ = −log(D + δ)``.
        effort_weight: ``β`` of the effort term ``β |u|² dt``.
        failure_penalty: reward on termination.
        position_tolerance: success when every ``|position error| ≤`` this.
        velocity_tolerance: and every ``|velocity error| ≤`` this.
    """

    T: float = 1.0
    dt: float = 0.01
    action_low: tuple[float, float] = (-20.0, -20.0)
    action_high: tuple[float, float] = (20.0, 20.0)
    velocity_weight: float = 1.0
    error_floor: float = 1e-3
    effort_weight: float = 1e-3
    failure_penalty: float = 10.0
    position_tolerance: float = 1e-2
    velocity_tolerance: float = 1e-2

    @property
    def n_samples(self) -> int:
        """Samples in an episode, ``5T / dt``."""
        return N_STEPS * check.steps_per_period(self.T, self.dt)


def check_timing(T: Any, dt: Any) -> tuple[float, float]:
    """``(T, dt)`` validated against the documented ranges, or a ValueError naming the argument.

    ``T`` in ``(0, T_MAX]`` s, ``dt`` in ``[DT_MIN, T]`` s, ``T / dt`` whole, ``5T / dt ≤ MAX_SAMPLES``:
    the env keeps tables of ``5T / dt + 1`` entries, so an accepted value must not exhaust memory.
    """
    T = check.in_range("T", T, 0.0, T_MAX, low_open=True, unit=" s")
    dt = check.in_range("dt", dt, DT_MIN, T, unit=f" s (up to T = {T:g})")
    n = N_STEPS * check.steps_per_period(T, dt)
    if n > MAX_SAMPLES:
        raise ValueError(
            f"dt = {dt:g} s gives 5T/dt = {n} samples per episode, more than {MAX_SAMPLES}: "
            f"dt must be >= 5T/{MAX_SAMPLES} = {N_STEPS * T / MAX_SAMPLES:g} s"
        )
    return T, dt


def potential(distance: Any, cfg: TaskConfig) -> Any:
    """The potential ``Φ = −log(D + δ)`` of the distance ``D`` to the target at rest (floats or arrays).

    numpy's ``log`` on a float too: its vectorised loop gives a batch's entries the same numbers
    as one float, which libm's ``log`` does not always.
    """
    if isinstance(distance, np.ndarray):
        return -np.log(distance + cfg.error_floor)
    return -float(np.log(distance + cfg.error_floor))


def reward_terms(phi: Any, phi_previous: Any, effort: Any, cfg: TaskConfig) -> Any:
    """The shaped reward ``r = Φ(s') − Φ(s) − β |a|² dt`` from the potentials (floats or arrays).

    Summed over an episode it telescopes: the return is ``log(D_0 + δ) − log(D_K + δ) − β Σ|a|² dt``.

    Args:
        phi: ``Φ(s')`` after the step.
        phi_previous: ``Φ(s)`` before it.
        effort: ``|a|²`` of the (clipped) action.
        cfg: the task (``β = effort_weight``, ``dt``).
    """
    return phi - phi_previous - cfg.effort_weight * effort * cfg.dt


def error_distance(dp: Sequence[Any], dv: Sequence[Any], velocity_weight: float) -> Any:
    """The distance to the target at rest, ``D = sqrt(|Δp|² + w_v |v|²)`` (floats or arrays).

    Args:
        dp: position error, 3 components (or a ``(3, N)`` array, its rows the components).
        dv: velocity (the target is at rest), 3 components (or ``(3, N)``).
        velocity_weight: ``w_v``.
    """
    sqrt = np.sqrt if isinstance(dp[0], np.ndarray) else math.sqrt
    p2 = dp[0] * dp[0]
    p2 += dp[1] * dp[1]  # in place on arrays; the same sums as written out
    p2 += dp[2] * dp[2]
    v2 = dv[0] * dv[0]
    v2 += dv[1] * dv[1]
    v2 += dv[2] * dv[2]
    p2 += velocity_weight * v2
    return sqrt(p2)


def is_failure(distance: Any, m: Sequence[Any], plim: Sequence[float], vlim: Sequence[float]) -> Any:
    """Termination: the state is non-finite, or a measured component leaves its bound.

    Floats or arrays, component-wise. ``distance`` is non-finite with the state; bounds
    ``|m_i| ≤ plim_i`` (positions), ``≤ vlim_i`` (velocities).
    """
    return (
        (distance != distance)
        | (distance == math.inf)
        | (abs(m[0]) > plim[0])
        | (abs(m[1]) > plim[1])
        | (abs(m[2]) > plim[2])
        | (abs(m[3]) > vlim[0])
        | (abs(m[4]) > vlim[1])
        | (abs(m[5]) > vlim[2])
    )


def within_tolerance(dp: Sequence[Any], dv: Sequence[Any], tol_p: float, tol_v: float) -> Any:
    """Success test: every ``|position error| ≤ tol_p`` and ``|velocity error| ≤ tol_v`` (floats or arrays)."""
    return (
        (abs(dp[0]) <= tol_p)
        & (abs(dp[1]) <= tol_p)
        & (abs(dp[2]) <= tol_p)
        & (abs(dv[0]) <= tol_v)
        & (abs(dv[1]) <= tol_v)
        & (abs(dv[2]) <= tol_v)
    )


def plan_step(k: Any, samples_per_period: int) -> Any:
    """The plan step (1..5) that sample ``k`` belongs to; 6 once the plan is over."""
    minimum = np.minimum if isinstance(k, np.ndarray) else min
    return minimum(k // samples_per_period + 1, N_STEPS + 1)


def phase_features(k: int, cfg: TaskConfig) -> tuple[float, float, float]:
    """The time features of the observation at sample ``k``: ``(t / 5T, sin ωt, cos ωt)``, ``t = k dt``."""
    t = k * cfg.dt
    ph = 2 * math.pi / cfg.T * t
    return (t / (N_STEPS * cfg.T), math.sin(ph), math.cos(ph))


def noisy_input(u: Any, std: Any, low: float, high: float, n: Any) -> Any:
    """Actuator noise: ``u + std · (high − low)/2 · n`` for a standard normal draw ``n``."""
    return u + std * (high - low) / 2 * n


def kick(state: Sequence[Any], impulse: Sequence[Any]) -> tuple[Any, ...]:
    """The state after a velocity impulse (3 components added to the velocities)."""
    return (*state[:3], state[3] + impulse[0], state[4] + impulse[1], state[5] + impulse[2])


def _bounds(name: str, value: Any) -> tuple[float, float]:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (2,)) if np.ndim(value) == 0 else check.vector(name, value, 2)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {check.plain(value)}")
    return float(arr[0]), float(arr[1])
