"""The rest-to-rest env shared by both systems: a thin shell over the episode transition.

The step/reset sequence is :mod:`chainedform.envs.transition` (the vector env runs the same);
the task's formulas are :mod:`chainedform.envs.task`, the episode draws
:mod:`chainedform.envs.episodes`. Each system (chained form, manipulator) is an entry of the
registry (:mod:`chainedform.systems`) that its env class names as ``system``.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Sequence
from dataclasses import replace
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.envs.registration import registry
from numpy.typing import NDArray

from chainedform import _validation as check
from chainedform.envs.episodes import EpisodeOptions
from chainedform.envs.task import TaskConfig, _bounds, check_timing
from chainedform.envs.transition import (
    EnvParams,
    EpisodeState,
    actuate,
    advance,
    clip_action,
    observe,
    start_episode,
)
from chainedform.scenarios import VERSIONS, Perturbation, Scenario, plant_vector
from chainedform.systems import System

__all__ = ["RestToRestEnv", "own_horizon", "registered_limit"]


UNBOUNDED = 2**62
"""A horizon no episode reaches: the env leaves the end to Gymnasium's ``TimeLimit``."""


def registered_limit(env_id: str | None) -> int | None:
    """The ``max_episode_steps`` that ``env_id`` is registered with (None: unknown id or no limit)."""
    spec = registry.get(env_id) if env_id is not None else None
    return None if spec is None else spec.max_episode_steps


def own_horizon(n_samples: int, limit: int | None, max_episode_steps: int | None) -> int | None:
    """The env's own end (:attr:`EnvParams.horizon`) under a Gymnasium time limit.

    The registered limit ``limit`` is ``5T/dt`` of the default ``T`` and ``dt`` (500). With the
    task's length equal to it, the time limit ``max_episode_steps`` (the user's, or ``limit``)
    alone ends the episode, so it may run past ``5T`` (the plan over). With ``T`` or ``dt``
    changed, the task's own end ``5T/dt`` holds too: the episode ends after
    ``min(5T/dt, max_episode_steps)`` steps.

    Args:
        n_samples: the task's ``5T / dt``.
        limit: the id's registered ``max_episode_steps`` (None: not made through the registry).
        max_episode_steps: the time limit, if the env applies it itself (the vector env); None:
            a ``TimeLimit`` wrapper applies it (or none); ``-1``: none.

    Returns:
        The horizon; None: the task's ``5T/dt``.
    """
    if limit is None or n_samples != limit:
        if max_episode_steps is None or max_episode_steps == -1:
            return None
        return min(n_samples, max_episode_steps)
    if max_episode_steps is None or max_episode_steps == -1:
        return UNBOUNDED
    return max_episode_steps


class RestToRestEnv(gym.Env[NDArray[np.float32], NDArray[np.float32]]):
    """The base of the single envs; see their docstrings.

    The envs: :class:`~chainedform.envs.chained_form.ChainedFormEnv`,
    :class:`~chainedform.envs.manipulator.ManipulatorEnv`.

    A shell over :mod:`chainedform.envs.transition`: it validates the arguments and the actions,
    draws the random numbers from ``self.np_random`` and keeps the episode's state
    (:attr:`episode_state`) and its path (for rendering).
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": 50}  # noqa: RUF012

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
        version: int = 0,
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
        if isinstance(version, bool) or version not in VERSIONS:
            raise ValueError(f"version must be one of {', '.join(map(str, VERSIONS))} (the env id's), got {version!r}")
        self.version = int(version)
        system, task = self.system, self.system.task
        self.coordinates = system.coordinates
        self.DEFAULT_START, self.DEFAULT_TARGET = task.default_start, task.default_target
        self.START_RANGE, self.TARGET_RANGE = task.start_range, task.target_range
        self.POSITION_LIMIT = getattr(self, "POSITION_LIMIT", task.position_limit)
        self.START_LIMIT = getattr(self, "START_LIMIT", task.start_limit)
        self.VELOCITY_LIMIT = task.velocity_limit
        if self.params is None:
            self.params = system.params
        T, dt = check_timing(T, dt)
        bound = task.action_bound if action_bound is None else action_bound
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
            effort_weight=check.nonnegative("effort_weight", effort_weight),
            failure_penalty=check.finite("failure_penalty", failure_penalty),
            position_tolerance=check.positive("position_tolerance", position_tolerance),
            velocity_tolerance=check.positive("velocity_tolerance", velocity_tolerance),
        )
        task = replace(task, start_limit=self.START_LIMIT)  # the start limit a subclass may narrow
        self.options = EpisodeOptions(scenario, start, target, task, self.coordinates, self.cfg.n_samples, self.version)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        fps = 1.0 / self.cfg.dt  # a frame per step: a video of an episode plays in real time
        self.metadata = {**self.metadata, "render_fps": round(fps) if abs(fps - round(fps)) < 1e-9 * fps else fps}

        self.action_space = gym.spaces.Box(np.array(low, np.float32), np.array(high, np.float32), dtype=np.float32)
        plim = np.array(self.POSITION_LIMIT)
        vlim = np.array(self.VELOCITY_LIMIT)
        lo = np.concatenate([-plim, -vlim, -plim, -plim, [0.0, -1.0, -1.0]]).astype(np.float32)
        hi = np.concatenate([plim, vlim, plim, plim, [1.0, 1.0, 1.0]]).astype(np.float32)
        self.observation_space = gym.spaces.Box(lo, hi, dtype=np.float32)
        self.env_params = EnvParams(
            system=system,
            params=self.params,
            cfg=self.cfg,
            position_limit=tuple(float(v) for v in plim),  # type: ignore[arg-type]
            velocity_limit=tuple(float(v) for v in vlim),  # type: ignore[arg-type]
            obs_low=self.observation_space.low,
            obs_high=self.observation_space.high,
        )
        self._spec_seen: Any = None
        self._state: EpisodeState | None = None
        self._path: list[Sequence[float]] = []  # the measured positions of the episode, for rendering
        self._renderer: Any = None

    # ------------------------------------------------------------------ API
    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        """Hold ``action`` (clipped to the bounds) for ``dt``; see the class docstring."""
        s = self._state
        if s is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        a = np.asarray(action)
        if a.shape != (2,) or a.dtype.kind not in "fiu":
            raise ValueError(f"action must be a real array of shape (2,), got shape {a.shape} and dtype {a.dtype}")
        a1, a2 = a.tolist()
        a1, a2 = float(a1), float(a2)
        if not (math.isfinite(a1) and math.isfinite(a2)):
            raise ValueError(f"action must be finite, got {a.tolist()}; the state is unchanged")
        p = self.env_params
        a1, a2 = clip_action(p, a1, a2)
        effort = a1 * a1 + a2 * a2
        if s.effects:
            a1, a2, s = actuate(p, s, a1, a2)
        # the draws in the order of the sequence: actuator noise, observation noise, dropout
        rng = self.np_random
        z_act = rng.standard_normal(2).tolist() if s.actuator_noise else None
        z_obs = rng.standard_normal(6).tolist() if s.obs_noise else None
        w = rng.random() if s.dropout else None
        x, k = advance(p, s, a1, a2, z_act)
        obs, s, reward, terminated, truncated, info = observe(p, s, x, k, effort, z_obs, w=w)
        self._state = s
        self._path.append(s.measurement[:3])
        return obs, reward, terminated, truncated, info

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Start an episode.

        Args:
            seed: seeds ``self.np_random`` (start/target sampling and the scenario's draws).
            options: ``start``, ``target`` (3 numbers, ``"random"``, or None: the id's default) and
                ``scenario`` (a name of the id's version) hold for this and later episodes;
                ``nominal_start`` (this episode only) is where the expert believes the plant starts
                (default: ``start``).
        """
        super().reset(seed=seed)
        if self.spec is not self._spec_seen:  # made by gym.make: its TimeLimit ends the episode
            self._spec_seen = self.spec
            self._set_horizon()
        nominal_arg = self.options.apply(options)
        rng = self.np_random
        start, target, nominal, u, g = self.options.draw(rng, nominal_arg)
        episode_id = -1 if self._state is None else self._state.episode_id
        p = self.env_params
        s = start_episode(p, self.options.scenario, start, target, nominal, u, g, episode_id + 1)
        z = rng.standard_normal(6).tolist() if s.obs_noise else None
        obs, s, _, _, _, info = observe(p, s, s.x, s.k, 0.0, z, fresh=True)
        self._state = s
        self._path = [s.measurement[:3]]
        if self.version >= 1:  # -v1's reset info: the episode's plant (plant_vector)
            info["plant"] = plant_vector(s.pert)
        return obs, info

    def _set_horizon(self) -> None:
        """The env's own end, from the registered time limit of its id (:func:`own_horizon`)."""
        spec = self.spec
        limit = registered_limit(spec.id) if spec is not None else None
        n = self.cfg.n_samples
        if limit is not None and n > limit:
            gym.logger.warn(
                f"5T/dt = {n} samples, more than the registered max_episode_steps = {limit}: pass "
                f"gym.make(..., max_episode_steps={n}) for the whole task, or the TimeLimit cuts it"
            )
        horizon = own_horizon(n, limit, None)
        if horizon != self.env_params.horizon:
            self.env_params = replace(self.env_params, horizon=horizon)

    @property
    def scenario(self) -> Scenario:
        """The scenario of the next episodes (``reset(options={"scenario": ...})`` changes it)."""
        return self.options.scenario

    @property
    def episode_state(self) -> EpisodeState:
        """The episode's state (read only: the transition makes a new one at every step)."""
        if self._state is None:
            raise gym.error.ResetNeeded("call reset() first")
        return self._state

    @property
    def path(self) -> list[Sequence[float]]:
        """The measured positions of this episode so far (noise-free), one per sample."""
        return self._path

    # ------------------------------------------------------------------ expert access
    @property
    def sample_index(self) -> int:
        """Samples taken in this episode (``t = k dt``)."""
        return self.episode_state.k

    @property
    def measured_state(self) -> tuple[float, ...]:
        """The measured state in full precision (the observation's first 6 entries, before float32)."""
        return self.episode_state.measured

    @property
    def nominal_start(self) -> tuple[float, float, float]:
        """Where the expert believes the episode started (positions, at rest)."""
        return self.episode_state.nominal

    @property
    def target(self) -> tuple[float, float, float]:
        """The episode's target (positions, at rest)."""
        return self.episode_state.target

    @property
    def episode_id(self) -> int:
        """Counts resets; an expert re-plans when it changes."""
        return self.episode_state.episode_id

    @property
    def episode_scenario(self) -> Scenario:
        """The scenario this episode was drawn from (:attr:`scenario` is the next episodes')."""
        return self.episode_state.scenario

    @property
    def perturbation(self) -> Perturbation:
        """This episode's draw from the scenario."""
        return self.episode_state.pert

    @property
    def plant_vector(self) -> NDArray[np.float64]:
        """This episode's plant as a normalised vector ``(9,)`` (:func:`~chainedform.scenarios.plant_vector`)."""
        return plant_vector(self.episode_state.pert)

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
        if self._state is None:
            raise gym.error.ResetNeeded("call reset() before render()")
        from chainedform.envs.rendering import Renderer

        if self._renderer is None:
            self._renderer = Renderer(self, human=self.render_mode == "human")
        return self._renderer.draw(self)

    def __getstate__(self) -> dict[str, Any]:
        # a renderer's figure (or MuJoCo's) is not picklable: a copy or an unpickled env draws its own on render()
        return {k: None if k.endswith("_renderer") else v for k, v in self.__dict__.items()}

    def close(self) -> None:
        """Close the rendering window, if any."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
