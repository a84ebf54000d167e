"""The rest-to-rest task shared by both environments: episode, reward, perturbations.

Each system (chained form, manipulator) supplies its plant, plant step, start state, measurement
map, bounds and expert as static hooks on its env class. The hooks and the task functions of this
module (:func:`error_distance`, :func:`is_failure`, :func:`reward_terms`, ...) are component-wise:
the single environment runs them on Python floats (fast for one env); the vector environment
(:mod:`chainedform.envs.vector`) runs the very same functions on arrays over the batch.
"""

from __future__ import annotations

import functools
import inspect
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from chainedform import _validation as check
from chainedform.dynamics import rk4_hold
from chainedform.envs.scenarios import DRAW_NORMALS, DRAW_UNIFORMS, Perturbation, Scenario, get_scenario
from chainedform.systems import System

__all__ = [
    "RestToRestEnv",
    "TaskConfig",
    "draw_episode",
    "draw_episodes",
    "error_distance",
    "is_failure",
    "kick",
    "noisy_input",
    "phase_features",
    "plan_step",
    "potential",
    "reward_terms",
    "rk4_components",
    "within_tolerance",
]

N_STEPS = 5
OBS_SIZE = 15
Point = tuple[float, float, float]


@dataclass(frozen=True)
class TaskConfig:
    """Everything that defines the task apart from the system; validated once in the env.

    Attributes:
        T: period of one plan step [s]; the episode lasts ``5T``.
        dt: sample time [s]; ``T`` must be a whole multiple of it.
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


def potential(distance: Any, cfg: TaskConfig) -> Any:
    """The potential ``Φ = −log(D + δ)`` of the distance ``D`` to the target at rest (floats or arrays)."""
    log = np.log if isinstance(distance, np.ndarray) else math.log
    return -log(distance + cfg.error_floor)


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


def error_distance(dp: Sequence[Any], dv: Sequence[Any] | None, velocity_weight: float) -> Any:
    """The distance to the target at rest, ``D = sqrt(|Δp|² + w_v |v|²)`` (floats or arrays).

    Args:
        dp: position error, 3 components (or stacked as a ``(3, N)`` array); or, with ``dv`` ``None``,
            both errors stacked as a ``(6, N)`` array.
        dv: velocity (the target is at rest), 3 components (or ``(3, N)``).
        velocity_weight: ``w_v``.
    """
    if isinstance(dp, np.ndarray) and dp.ndim == 2:  # stacked (3, N): the same sums, fewer calls
        p = dp * dp
        v = p[3:] if dv is None else dv * dv  # (6, N): one product
        p2 = p[0] + p[1]
        p2 += p[2]
        v2 = v[0] + v[1]
        v2 += v[2]
        if velocity_weight != 1.0:  # w_v v² is v² for w_v = 1
            v2 *= velocity_weight
        p2 += v2
        return np.sqrt(p2, out=p2)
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

    Floats or arrays; ``m`` may also be the 6 components stacked as one ``(6, N)`` array (one
    pass over them, the same result). ``distance`` is non-finite with the state; bounds
    ``|m_i| ≤ plim_i`` (positions), ``≤ vlim_i`` (velocities).
    """
    if isinstance(m, np.ndarray) and m.ndim == 2:  # not (every |m_i| <= its bound and D finite): NaN fails both
        ok = (np.abs(m) <= _limits((*plim, *vlim), m.shape[1])).all(axis=0)
        ok &= distance < math.inf
        return np.logical_not(ok, out=ok)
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


def within_tolerance(dp: Sequence[Any], dv: Sequence[Any] | None, tol_p: float, tol_v: float) -> Any:
    """Success test: every ``|position error| ≤ tol_p`` and ``|velocity error| ≤ tol_v``.

    Floats or arrays; ``dp``, ``dv`` may also be stacked as ``(3, N)`` arrays, or both errors as one
    ``(6, N)`` array ``dp`` with ``dv`` ``None``.
    """
    if isinstance(dp, np.ndarray) and dp.ndim == 2:
        if dv is None:  # (6, N): one test against the tolerances' columns
            return (np.abs(dp) <= _limits((tol_p, tol_p, tol_p, tol_v, tol_v, tol_v), dp.shape[1])).all(axis=0)
        out = (np.abs(dp) <= tol_p).all(axis=0)
        out &= (np.abs(dv) <= tol_v).all(axis=0)
        return out
    return (
        (abs(dp[0]) <= tol_p)
        & (abs(dp[1]) <= tol_p)
        & (abs(dp[2]) <= tol_p)
        & (abs(dv[0]) <= tol_v)
        & (abs(dv[1]) <= tol_v)
        & (abs(dv[2]) <= tol_v)
    )


@functools.lru_cache(maxsize=16)
def _limits(values: tuple[float, ...], n: int) -> NDArray[np.float64]:
    """``values`` as the read-only columns of a ``(len, n)`` array: compares twice as fast as a ``(len, 1)``."""
    out = np.repeat(np.array(values, dtype=np.float64)[:, None], n, axis=1)
    out.flags.writeable = False
    return out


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


def rk4_components(f: Any, state: Sequence[Any], u1: Any, u2: Any, params: Any, dt: float) -> Sequence[Any]:
    """:func:`~chainedform.dynamics.rk4_hold` of ``f`` on a component-wise state.

    The state is 6 floats (returns a list) or 6 arrays over the batch (returns a tuple of 6
    contiguous arrays).
    """
    if isinstance(state[0], np.ndarray):
        x = np.stack(state, axis=-1)
        u = np.stack(np.broadcast_arrays(u1, u2), axis=-1)
        return tuple(rk4_hold(f, 0.0, x, u, dt, params).T.copy())
    return rk4_hold(f, 0.0, np.array(state), np.array((u1, u2)), dt, params).tolist()  # type: ignore[no-any-return]


def _draw(arg: Any, box: Any, rng: np.random.Generator) -> tuple[float, float, float]:
    if arg == "random":  # rng.uniform(low, high) as low + (high − low) U, the same numbers, faster
        u = rng.random(3).tolist()
        return (
            box[0][0] + (box[1][0] - box[0][0]) * u[0],
            box[0][1] + (box[1][1] - box[0][1]) * u[1],
            box[0][2] + (box[1][2] - box[0][2]) * u[2],
        )
    return arg  # type: ignore[no-any-return]


def draw_episode(
    rng: np.random.Generator,
    start: Any,
    target: Any,
    nominal_start: Any,
    start_range: Any,
    target_range: Any,
    scenario: Scenario | None = None,
) -> tuple[Point, Point, Point, list[float], list[float]]:
    """Everything an episode draws from the env's generator at reset, in this order.

    Args:
        rng: the (sub-)env's generator.
        start: the plant's start, 3 numbers or ``"random"`` (drawn uniformly from ``start_range``).
        target: 3 numbers or ``"random"`` (from ``target_range``).
        nominal_start: where the expert believes the plant starts: ``None`` (= ``start``), 3 numbers
            or ``"random"``.
        start_range: ``(low, high)`` of the random start.
        target_range: ``(low, high)`` of the random target.
        scenario: the episode's scenario; its numbers are drawn unless :func:`needs_draws` says
            no (then zeros). None: always drawn.

    Returns:
        ``(start, target, nominal_start, u, g)``, with ``u, g`` the raw scenario draws of
        :meth:`Scenario.draw`.
    """
    s = _draw(start, start_range, rng)
    g = _draw(target, target_range, rng)
    nominal = s if nominal_start is None else _draw(nominal_start, start_range, rng)
    if scenario is not None and not needs_draws(scenario, start, target, nominal_start):
        return s, g, nominal, [0.0] * DRAW_UNIFORMS, [0.0] * DRAW_NORMALS
    u, n = Scenario.draw(rng)
    return s, g, nominal, u, n


def needs_draws(scenario: Scenario, start: Any, target: Any, nominal_start: Any) -> bool:
    """Whether a reset draws the scenario's numbers from the generator.

    Always, except when nothing of the episode is random: the ``nominal`` scenario with a fixed
    start, target and nominal start. Then no draw could change the episode, and skipping them
    keeps the generator untouched (which is what makes mass resets of a vector env cheap). In
    every other case the scenario's numbers are drawn whatever the scenario, so episodes of two
    scenarios under one seed share their random starts.
    """
    return not (scenario.is_nominal and "random" not in (start, target, nominal_start))


def draw_episodes(
    rngs: Sequence[np.random.Generator],
    start: Any,
    target: Any,
    nominal_start: Any,
    start_range: Any,
    target_range: Any,
    scenario: Scenario | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """:func:`draw_episode` for each generator of ``rngs``: the same numbers, as arrays over them.

    Each generator fills its uniforms in one call (consecutive ``random`` calls give the numbers
    of one longer call, in order), then the scenario's normals in another: two calls per episode,
    the least a generator of its own allows.

    Returns:
        ``(start, target, nominal_start, u, g)``: the points ``(3, K)`` and the raw scenario draws
        ``u`` ``(5, K)`` and ``g`` ``(6, K)``, for ``K = len(rngs)``.
    """
    drawn = [arg == "random" for arg in (start, target, nominal_start)]
    n_u = 3 * sum(drawn) + DRAW_UNIFORMS
    if scenario is None or needs_draws(scenario, start, target, nominal_start):
        uniforms = np.empty((len(rngs), n_u))
        normals = np.empty((len(rngs), DRAW_NORMALS))
        for rng, u_row, g_row in zip(rngs, uniforms, normals):
            rng.random(out=u_row)
            rng.standard_normal(out=g_row)
    else:  # nothing random (needs_draws): the generators stay untouched
        uniforms = np.zeros((len(rngs), n_u))
        normals = np.zeros((len(rngs), DRAW_NORMALS))
    u = uniforms.T
    rows = iter(range(0, n_u, 3))

    def point(arg: Any, box: Any) -> NDArray[np.float64]:  # (3, K)
        if arg != "random":  # the same point in every sub-env
            return np.repeat(np.array(arg, dtype=np.float64)[:, None], len(rngs), axis=1)
        j = next(rows)  # as _draw: low + (high − low) U, component by component
        low, width = _box_columns(tuple(tuple(b) for b in box))
        return low + width * u[j : j + 3]

    s = point(start, start_range)
    g = point(target, target_range)
    nominal = s if nominal_start is None else point(nominal_start, start_range)
    return s, g, nominal, u[n_u - DRAW_UNIFORMS :], normals.T


@functools.lru_cache(maxsize=16)
def _box_columns(box: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(low, high − low)`` of the box ``(low, high)`` as read-only ``(3, 1)`` columns."""
    low, high = np.array(box, dtype=np.float64)[:, :, None]
    width = high - low
    low.flags.writeable = width.flags.writeable = False
    return low, width


def _bounds(name: str, value: Any) -> tuple[float, float]:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (2,)) if np.ndim(value) == 0 else check.vector(name, value, 2)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return float(arr[0]), float(arr[1])


class RestToRestEnv(gym.Env[NDArray[np.float32], NDArray[np.float32]]):
    """Base of :class:`ChainedFormEnv` and :class:`ManipulatorEnv`; see their docstrings."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["human", "rgb_array"], "render_fps": 50}

    system: ClassVar[System]  # set by the subclasses: the plant of the registry
    params: Any = None  # the nominal model the expert uses (and the plant's unperturbed parameters)

    def __init__(
        self,
        start: Sequence[float] | str | None = None,
        target: Sequence[float] | str | None = None,
        scenario: str | Scenario = "nominal",
        T: float = 1.0,
        dt: float = 0.01,
        action_bound: float | Sequence[float] | None = None,
        velocity_weight: float = 1.0,
        error_floor: float = 1e-3,
        effort_weight: float = 1e-3,
        failure_penalty: float = 10.0,
        position_tolerance: float = 1e-2,
        velocity_tolerance: float = 1e-2,
        render_mode: str | None = None,
        **unknown: Any,
    ) -> None:
        if unknown:  # a ValueError naming the argument, as for a bad value
            skip = ("self", "args", "kwargs", "unknown")
            allowed = [p for c in (type(self), RestToRestEnv) for p in inspect.signature(c.__init__).parameters]
            allowed = [p for p in allowed if p not in skip]
            raise ValueError(
                f"unknown argument(s) {sorted(unknown)} for {type(self).__name__}: "
                f"allowed {', '.join(dict.fromkeys(allowed))}"
            )
        system = self.system
        self.coordinates = system.coordinates
        self.DEFAULT_START, self.DEFAULT_TARGET = system.default_start, system.default_target
        self.START_RANGE, self.TARGET_RANGE = system.start_range, system.target_range
        self.POSITION_LIMIT = getattr(self, "POSITION_LIMIT", system.position_limit)
        self.START_LIMIT = getattr(self, "START_LIMIT", system.start_limit)
        self.VELOCITY_LIMIT = system.velocity_limit
        if self.params is None:
            self.params = system.params
        T = check.positive("T", T)
        dt = check.positive("dt", dt)
        check.steps_per_period(T, dt)
        bound = system.action_bound if action_bound is None else action_bound
        if np.ndim(bound) == 0:
            b = check.positive("action_bound", bound)
            low, high = (-b, -b), (b, b)
        else:
            arr = np.asarray(bound, dtype=float)
            if arr.shape == (2,):
                high = (check.positive("action_bound[0]", arr[0]), check.positive("action_bound[1]", arr[1]))
                low = (-high[0], -high[1])
            elif arr.shape == (2, 2):
                low, high = _bounds("action_bound low", arr[0]), _bounds("action_bound high", arr[1])
                if not (low[0] < high[0] and low[1] < high[1]):
                    raise ValueError(f"action_bound must have low < high per input, got low={low}, high={high}")
            else:
                raise ValueError(
                    "action_bound must be a number b > 0 (bounds ±b), a pair (b1, b2) or [[low1, low2], "
                    f"[high1, high2]], got shape {arr.shape}"
                )
        self.cfg = TaskConfig(
            T=T,
            dt=dt,
            action_low=low,
            action_high=high,
            velocity_weight=check.positive("velocity_weight", velocity_weight),
            error_floor=check.positive("error_floor", error_floor),
            effort_weight=float(effort_weight)
            if effort_weight == 0
            else check.positive("effort_weight", effort_weight),
            failure_penalty=check.finite("failure_penalty", failure_penalty),
            position_tolerance=check.positive("position_tolerance", position_tolerance),
            velocity_tolerance=check.positive("velocity_tolerance", velocity_tolerance),
        )
        self.scenario = get_scenario(scenario)
        self._start_arg = self._check_point("start", start, self.DEFAULT_START)
        self._target_arg = self._check_point("target", target, self.DEFAULT_TARGET)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode

        self.action_space = gym.spaces.Box(np.array(low, np.float32), np.array(high, np.float32), dtype=np.float32)
        plim = np.array(self.POSITION_LIMIT)
        vlim = np.array(self.VELOCITY_LIMIT)
        lo = np.concatenate([-plim, -vlim, -plim, -plim, [0.0, -1.0, -1.0]]).astype(np.float32)
        hi = np.concatenate([plim, vlim, plim, plim, [1.0, 1.0, 1.0]]).astype(np.float32)
        self.observation_space = gym.spaces.Box(lo, hi, dtype=np.float32)
        self._plim = tuple(float(v) for v in plim)
        self._vlim = tuple(float(v) for v in vlim)
        self._n = self.cfg.n_samples
        self._npp = self._n // N_STEPS
        # per sample k: the observation's time features and the info's (plan step, time)
        self._phase = [phase_features(k, self.cfg) for k in range(self._n + 1)]
        self._clock = [(plan_step(k, self._npp), k * dt) for k in range(self._n + 1)]
        self._k: int | None = None
        self._renderer: Any = None

    # ------------------------------------------------------------------ hooks
    def _check_point(self, name: str, value: Any, default: tuple[float, float, float]) -> Any:
        if value is None:
            return tuple(default)
        if isinstance(value, str):
            if value != "random":
                raise ValueError(f"{name} must be 3 numbers or 'random', got {value!r}")
            return "random"
        p = check.vector(name, value, 3)
        self._check_in_region(name, p)
        return tuple(float(v) for v in p)

    def _check_in_region(self, name: str, p: NDArray[np.float64]) -> None:
        lim = np.array(self.START_LIMIT)
        if np.any(np.abs(p) > lim):
            raise ValueError(
                f"{name} = {p.tolist()} is outside the allowed region |{', '.join(self.coordinates)}| <= {list(lim)}"
            )

    # ------------------------------------------------------------------ API
    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        """Hold ``action`` (clipped to the bounds) for ``dt``; see the class docstring."""
        if self._k is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        a = np.asarray(action)
        if a.shape != (2,) or a.dtype.kind not in "fiu":
            raise ValueError(f"action must be a real array of shape (2,), got shape {a.shape} and dtype {a.dtype}")
        a1, a2 = a.tolist()
        a1, a2 = float(a1), float(a2)
        if not (math.isfinite(a1) and math.isfinite(a2)):
            raise ValueError(f"action must be finite, got {a.tolist()}; the state is unchanged")
        lo, hi = self.cfg.action_low, self.cfg.action_high
        a1 = lo[0] if a1 < lo[0] else hi[0] if a1 > hi[0] else a1
        a2 = lo[1] if a2 < lo[1] else hi[1] if a2 > hi[1] else a2
        u1, u2 = a1, a2
        pert = self._pert
        if pert.actuator_noise:
            n = self.np_random.standard_normal(2)
            u1 = noisy_input(u1, pert.actuator_noise, lo[0], hi[0], float(n[0]))
            u2 = noisy_input(u2, pert.actuator_noise, lo[1], hi[1], float(n[1]))
        state = self.system.plant_step(self._state, u1, u2, self._plant, self._frictionless, self.cfg.dt)
        self._k += 1
        if self._k == pert.impulse_step:
            state = kick(state, pert.impulse)
        self._state = state
        m = self.system.measure(state, self._plant)
        self._path.append(m[:3])
        return self._finish_step(m, a1 * a1 + a2 * a2)

    def _finish_step(
        self, m: Sequence[float], effort: float
    ) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        g = self._target
        dp = (m[0] - g[0], m[1] - g[1], m[2] - g[2])
        dv = (m[3], m[4], m[5])
        d = error_distance(dp, dv, self.cfg.velocity_weight)
        failed = is_failure(d, m, self._plim, self._vlim)
        if failed:
            reward = -self.cfg.failure_penalty
        else:
            phi = potential(d, self.cfg)
            reward = reward_terms(phi, self._phi, effort, self.cfg)
            self._phi = phi
        truncated = self._k >= self._n and not failed
        return self._observation(m, failed), reward, failed, truncated, self._info(dp, dv, failed)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Start an episode.

        Args:
            seed: seeds ``self.np_random`` (start/target sampling and the scenario's draws).
            options: ``start``, ``target`` (3 numbers or ``"random"``) and ``scenario`` (a name)
                override the constructor's for this and later episodes; ``nominal_start`` (this
                episode only) is where the expert believes the plant starts (default: ``start``).
        """
        super().reset(seed=seed)
        nominal_arg = self._apply_options(options)
        start, target, nominal, u, g = draw_episode(
            self.np_random, self._start_arg, self._target_arg, nominal_arg, self.START_RANGE, self.TARGET_RANGE,
            self.scenario,
        )
        self._pert = self.scenario.perturbation(u, g, self._n, self._npp)
        self._plant = self.system.make_plant(self._pert, self.params)
        self._frictionless = self._plant.is_frictionless
        self._nominal = nominal
        self._target = target
        # the expert plans from the nominal start; the plant starts at `start` (then perturbed)
        self._state = self.system.true_start(start, self._pert, self._plant)
        m = self.system.measure(self._state, self._plant)
        dp = (m[0] - target[0], m[1] - target[1], m[2] - target[2])
        dv = (m[3], m[4], m[5])
        d = error_distance(dp, dv, self.cfg.velocity_weight)
        if is_failure(d, m, self._plim, self._vlim):
            raise ValueError(f"the scenario {self.scenario.name!r} put the start {list(m[:3])} outside the workspace")
        self._phi = potential(d, self.cfg)
        self._k = 0
        self._episode_id = getattr(self, "_episode_id", -1) + 1
        self._path = [m[:3]]
        return self._observation(m, False), self._info(dp, dv, False)

    def _apply_options(self, options: dict[str, Any] | None) -> Any:
        """Validate and apply reset options; returns the episode's ``nominal_start`` argument."""
        opts = dict(options or {})
        unknown = set(opts) - {"start", "target", "nominal_start", "scenario"}
        if unknown:
            raise ValueError(
                f"unknown reset option(s) {sorted(unknown)}: allowed start, target, nominal_start, scenario"
            )
        if "scenario" in opts:
            self.scenario = get_scenario(opts["scenario"])
        if "start" in opts:
            self._start_arg = self._check_point("start", opts["start"], self.DEFAULT_START)
        if "target" in opts:
            self._target_arg = self._check_point("target", opts["target"], self.DEFAULT_TARGET)
        if opts.get("nominal_start") is None:
            return None
        return self._check_point("nominal_start", opts["nominal_start"], self.DEFAULT_START)

    def _observation(self, m: Sequence[float], clip: bool) -> NDArray[np.float32]:
        pert = self._pert
        if pert.obs_noise:
            m = [v + pert.obs_noise * float(n) for v, n in zip(m, self.np_random.standard_normal(6))]
        self._measured = tuple(m)
        k = self._k
        ph = self._phase[k] if k < len(self._phase) else phase_features(k, self.cfg)
        g, s = self._target, self._nominal
        obs = np.array([*m, g[0], g[1], g[2], s[0], s[1], s[2], *ph], dtype=np.float32)
        if clip or pert.obs_noise:
            np.clip(obs, self.observation_space.low, self.observation_space.high, out=obs)
            np.nan_to_num(obs, copy=False)
        return obs

    def _info(self, dp: Sequence[float], dv: Sequence[float], failed: bool) -> dict[str, Any]:
        success = not failed and within_tolerance(dp, dv, self.cfg.position_tolerance, self.cfg.velocity_tolerance)
        k = self._k
        step, time = self._clock[k] if k < len(self._clock) else (plan_step(k, self._npp), k * self.cfg.dt)
        return {
            "position_error": np.array(dp),
            "velocity_error": np.array(dv),
            "is_success": success,
            "step": step,
            "time": time,
        }

    # ------------------------------------------------------------------ expert access
    @property
    def sample_index(self) -> int:
        """Samples taken in this episode (``t = k dt``)."""
        if self._k is None:
            raise gym.error.ResetNeeded("call reset() first")
        return self._k

    @property
    def measured_state(self) -> tuple[float, ...]:
        """The measured state in full precision (the observation's first 6 entries, before float32)."""
        return self._measured

    @property
    def nominal_start(self) -> tuple[float, float, float]:
        """Where the expert believes the episode started (positions, at rest)."""
        return self._nominal

    @property
    def target(self) -> tuple[float, float, float]:
        """The episode's target (positions, at rest)."""
        return self._target

    @property
    def episode_id(self) -> int:
        """Counts resets; an expert re-plans when it changes."""
        return self._episode_id

    @property
    def perturbation(self) -> Perturbation:
        """This episode's draw from the scenario."""
        return self._pert

    def make_expert(
        self,
        theta_aware: bool = False,
        kp: float = 1.0,
        kd: float = 1.0,
        c: float = 1.0,
        start: Sequence[float] | None = None,
    ) -> Any:
        """The sampled-data expert for this episode (see :attr:`System.expert`).

        Args:
            theta_aware: on the manipulator, the variant that accounts for the hold on ``α``.
            kp: PD proportional gain.
            kd: PD derivative gain.
            c: transition value of the plan.
            start: the positions to plan from; None: the nominal start (the paper's expert).
        """
        s = self.nominal_start if start is None else start
        return self.system.expert(s, self.target, self.cfg.T, self.cfg.dt, self.params, theta_aware, kp, kd, c)

    # ------------------------------------------------------------------ rendering
    def render(self) -> NDArray[np.uint8] | None:
        """Draw the current frame (``rgb_array``: returned; ``human``: shown in a window)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        from chainedform.envs.rendering import render_env

        return render_env(self)

    def close(self) -> None:
        """Close the rendering window, if any."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
