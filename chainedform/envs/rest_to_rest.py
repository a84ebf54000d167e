"""The rest-to-rest task shared by both environments: episode, reward, perturbations.

Each system (chained form, manipulator) supplies a :class:`System`: its plant step, coordinate
maps and bounds. The single environment runs it on Python floats (fast for one env); the vector
environment runs the very same functions on arrays over the batch.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from chainedform import _validation as check
from chainedform.envs.scenarios import Perturbation, Scenario, get_scenario

__all__ = ["RestToRestEnv", "TaskConfig", "reward_terms"]

N_STEPS = 5
OBS_SIZE = 15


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


def reward_terms(distance: Any, previous: Any, effort: Any, cfg: TaskConfig) -> Any:
    """The shaped reward ``r = Φ(s') − Φ(s) − β |u|² dt`` with ``Φ = −log(D + δ)``.

    Works on floats (single env) and arrays (vector env).
    """
    log = np.log if isinstance(distance, np.ndarray) else math.log
    return log(previous + cfg.error_floor) - log(distance + cfg.error_floor) - cfg.effort_weight * effort * cfg.dt


def _bounds(name: str, value: Any) -> tuple[float, float]:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (2,)) if np.ndim(value) == 0 else check.vector(name, value, 2)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return float(arr[0]), float(arr[1])


class RestToRestEnv(gym.Env[NDArray[np.float32], NDArray[np.float32]]):
    """Base of :class:`ChainedFormEnv` and :class:`ManipulatorEnv`; see their docstrings."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["human", "rgb_array"], "render_fps": 50}

    # set by the subclasses
    system: ClassVar[str]
    coordinates: ClassVar[tuple[str, str, str]]
    DEFAULT_START: ClassVar[tuple[float, float, float]]
    DEFAULT_TARGET: ClassVar[tuple[float, float, float]]
    START_RANGE: ClassVar[tuple[tuple[float, float, float], tuple[float, float, float]]]
    TARGET_RANGE: ClassVar[tuple[tuple[float, float, float], tuple[float, float, float]]]
    POSITION_LIMIT: ClassVar[tuple[float, float, float]]
    VELOCITY_LIMIT: ClassVar[tuple[float, float, float]]
    DEFAULT_ACTION_BOUND: ClassVar[float] = 20.0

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
    ) -> None:
        T = check.positive("T", T)
        dt = check.positive("dt", dt)
        check.steps_per_period(T, dt)
        bound = self.DEFAULT_ACTION_BOUND if action_bound is None else action_bound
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
            effort_weight=float(effort_weight) if effort_weight == 0 else check.positive("effort_weight", effort_weight),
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
        self._omega = 2 * math.pi / T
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

    START_LIMIT: ClassVar[tuple[float, float, float]]

    def _make_plant(self, p: Perturbation) -> Any:
        raise NotImplementedError

    def _plant_step(self, state: Sequence[float], u1: float, u2: float) -> Sequence[float]:
        raise NotImplementedError

    def _true_start(self, start: tuple[float, float, float], p: Perturbation) -> list[float]:
        raise NotImplementedError

    def _measure(self, state: Sequence[float]) -> Sequence[float]:
        """Measured state in the env's coordinates, from the plant's true state."""
        return state

    def _out_of_bounds(self, m: Sequence[float]) -> bool:
        pl, vl = self._plim, self._vlim
        return not (
            abs(m[0]) <= pl[0] and abs(m[1]) <= pl[1] and abs(m[2]) <= pl[2]
            and abs(m[3]) <= vl[0] and abs(m[4]) <= vl[1] and abs(m[5]) <= vl[2]
        )

    # ------------------------------------------------------------------ API
    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        """Hold ``action`` (clipped to the bounds) for ``dt``; see the class docstring."""
        if self._k is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        a = np.asarray(action)
        if a.shape != (2,) or a.dtype.kind not in "fiu":
            raise ValueError(f"action must be a real array of shape (2,), got shape {a.shape} and dtype {a.dtype}")
        a1, a2 = float(a[0]), float(a[1])
        if not (math.isfinite(a1) and math.isfinite(a2)):
            raise ValueError(f"action must be finite, got {a.tolist()}; the state is unchanged")
        lo, hi = self.cfg.action_low, self.cfg.action_high
        a1 = lo[0] if a1 < lo[0] else hi[0] if a1 > hi[0] else a1
        a2 = lo[1] if a2 < lo[1] else hi[1] if a2 > hi[1] else a2
        u1, u2 = a1, a2
        pert = self._pert
        if pert.actuator_noise:
            n = self.np_random.standard_normal(2)
            u1 += pert.actuator_noise * (hi[0] - lo[0]) / 2 * float(n[0])
            u2 += pert.actuator_noise * (hi[1] - lo[1]) / 2 * float(n[1])
        state = self._plant_step(self._state, u1, u2)
        self._k += 1
        if self._k == pert.impulse_step:
            state = list(state)
            for i in range(3):
                state[3 + i] += pert.impulse[i]
        self._state = state
        self._path.append(self._measure(state)[:3])
        return self._finish_step(a1 * a1 + a2 * a2)

    def _finish_step(self, effort: float) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        m = self._measure(self._state)
        g = self._target
        dp = (m[0] - g[0], m[1] - g[1], m[2] - g[2])
        dv = (m[3], m[4], m[5])
        d = math.sqrt(
            dp[0] * dp[0] + dp[1] * dp[1] + dp[2] * dp[2]
            + self.cfg.velocity_weight * (dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2])
        )
        failed = not math.isfinite(d) or self._out_of_bounds(m)
        if failed:
            reward = -self.cfg.failure_penalty
        else:
            reward = reward_terms(d, self._distance, effort, self.cfg)
            self._distance = d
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
        rng = self.np_random
        start = self._draw(self._start_arg, self.START_RANGE, rng)
        target = self._draw(self._target_arg, self.TARGET_RANGE, rng)
        # the expert plans from the nominal start; the plant starts at `start` (then perturbed)
        nominal = start
        if opts.get("nominal_start") is not None:
            nominal = self._draw(self._check_point("nominal_start", opts["nominal_start"], start), self.START_RANGE, rng)
        self._pert = self.scenario.sample(rng, self._n, self._npp)
        self._plant = self._make_plant(self._pert)
        self._nominal = nominal
        self._target = target
        self._state = self._true_start(start, self._pert)
        m = self._measure(self._state)
        if self._out_of_bounds(m) or not all(math.isfinite(v) for v in m):
            raise ValueError(f"the scenario {self.scenario.name!r} put the start {list(m[:3])} outside the workspace")
        self._k = 0
        self._episode_id = getattr(self, "_episode_id", -1) + 1
        self._path = [m[:3]]
        dp = tuple(m[i] - target[i] for i in range(3))
        dv = tuple(m[3:6])
        self._distance = math.sqrt(sum(v * v for v in dp) + self.cfg.velocity_weight * sum(v * v for v in dv))
        return self._observation(m, False), self._info(dp, dv, False)

    @staticmethod
    def _draw(arg: Any, box: Any, rng: np.random.Generator) -> tuple[float, float, float]:
        if arg == "random":
            return tuple(float(v) for v in rng.uniform(box[0], box[1]))  # type: ignore[return-value]
        return arg  # type: ignore[no-any-return]

    def _observation(self, m: Sequence[float], clip: bool) -> NDArray[np.float32]:
        pert = self._pert
        if pert.obs_noise:
            m = [v + pert.obs_noise * float(n) for v, n in zip(m, self.np_random.standard_normal(6))]
        self._measured = tuple(m)
        t = self._k * self.cfg.dt
        ph = self._omega * t
        g, s = self._target, self._nominal
        obs = np.array(
            [*m, g[0], g[1], g[2], s[0], s[1], s[2], t / (N_STEPS * self.cfg.T), math.sin(ph), math.cos(ph)],
            dtype=np.float32,
        )
        if clip or pert.obs_noise:
            np.clip(obs, self.observation_space.low, self.observation_space.high, out=obs)
            np.nan_to_num(obs, copy=False)
        return obs

    def _info(self, dp: Sequence[float], dv: Sequence[float], failed: bool) -> dict[str, Any]:
        tol_p, tol_v = self.cfg.position_tolerance, self.cfg.velocity_tolerance
        success = (
            not failed
            and abs(dp[0]) <= tol_p and abs(dp[1]) <= tol_p and abs(dp[2]) <= tol_p
            and abs(dv[0]) <= tol_v and abs(dv[1]) <= tol_v and abs(dv[2]) <= tol_v
        )
        return {
            "position_error": np.array(dp),
            "velocity_error": np.array(dv),
            "is_success": success,
            "step": min(self._k // self._npp, N_STEPS - 1) + 1 if self._k < self._n else N_STEPS + 1,
            "time": self._k * self.cfg.dt,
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

    def make_expert(self, theta_aware: bool = False, kp: float = 1.0, kd: float = 1.0, c: float = 1.0) -> Any:
        """The sampled-data expert for this episode, planned from the nominal start."""
        raise NotImplementedError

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
