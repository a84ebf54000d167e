"""Native vector environments: N sub-envs as arrays over the batch, in one process.

``ChainedFormVectorEnv`` and ``ManipulatorVectorEnv`` run the hooks of the single envs
(:class:`~chainedform.envs.ChainedFormEnv`, :class:`~chainedform.envs.ManipulatorEnv`) and the task
functions of :mod:`chainedform.envs.rest_to_rest` on arrays of shape ``(N,)``: the same plant step,
reward, perturbation sampling, measurement map, termination and info as the single env, not a copy.
Sub-env ``i`` has its own generator, seeded as a single env reset with ``seed + i`` and drawing in
the same order, so the vector env equals N single envs under the same seeds (a Gymnasium
``SyncVectorEnv`` of them), episode after episode with autoreset.

```python
import gymnasium as gym
import chainedform
envs = gym.make_vec("chainedform/ChainedForm-v0", num_envs=4096, vectorization_mode="vector_entry_point")
```
"""

from __future__ import annotations

import copy
from dataclasses import fields
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from chainedform.dynamics._batch import nonzero, stacked
from chainedform.envs.chained_form import ChainedFormEnv
from chainedform.envs.manipulator import ManipulatorEnv
from chainedform.envs.rest_to_rest import (
    RestToRestEnv,
    draw_episodes,
    error_distance,
    is_failure,
    kick,
    noisy_input,
    potential,
    reward_terms,
    within_tolerance,
)

__all__ = ["ChainedFormVectorEnv", "ExpertView", "ManipulatorVectorEnv", "RestToRestVectorEnv"]

_INFO_KEYS = ("position_error", "velocity_error", "is_success", "step", "time")


def _assign(full: Any, idx: NDArray[np.intp], part: Any) -> None:
    """Write the batch dataclass ``part`` (over sub-envs ``idx``) into ``full`` (over all sub-envs)."""
    for f in fields(full):
        a, b = getattr(full, f.name), getattr(part, f.name)
        if isinstance(a, tuple):
            for aa, bb in zip(a, b):
                aa[idx] = bb
        elif isinstance(a, np.ndarray):
            a[idx] = b


def _head(full: Any, k: int) -> Any:
    """The batch dataclass ``full`` over its first ``k`` sub-envs (views).

    A copy with its array fields sliced: views of validated values, so not validated again.
    """
    part = copy.copy(full)
    for f in fields(full):
        a = getattr(full, f.name)
        if isinstance(a, tuple):
            object.__setattr__(part, f.name, tuple(aa[:k] if isinstance(aa, np.ndarray) else aa for aa in a))
        elif isinstance(a, np.ndarray):
            object.__setattr__(part, f.name, a[:k])
    return part


class RestToRestVectorEnv(VectorEnv[NDArray[np.float32], NDArray[np.float32], NDArray[Any]]):
    """N sub-envs of a :class:`~chainedform.envs.rest_to_rest.RestToRestEnv` subclass, as arrays.

    Observations ``(N, 15)`` float32, actions ``(N, 2)``, rewards ``(N,)`` float64, ``terminated`` and
    ``truncated`` ``(N,)`` bool; spaces ``single_observation_space``/``single_action_space`` (those of
    the single env) batched by :func:`gymnasium.vector.utils.batch_space`. Autoreset ``NEXT_STEP``
    (Gymnasium's default): the step after a sub-env's episode ended resets it, ignoring its action,
    with reward 0 and both flags ``False``. ``reset(options={"reset_mask": mask})`` resets only the
    sub-envs of a boolean ``(N,)`` mask (as Gymnasium's ``SyncVectorEnv``).

    ``info`` follows Gymnasium's vector convention, a dict of arrays each with a ``_key`` mask:
    ``position_error`` ``(N, 3)``, ``velocity_error`` ``(N, 3)``, ``is_success``, ``step``, ``time`` ``(N,)``.

    Args:
        num_envs: number of sub-envs N.
        **kwargs: the single env's arguments (``scenario``, ``start``, ``target``, ``T``, ``dt``, ...),
            validated by it; ``render_mode`` must be ``None`` (render a single env instead).
    """

    env_class: ClassVar[type[RestToRestEnv]]
    metadata: ClassVar[dict[str, Any]] = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, **kwargs: Any) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if kwargs.get("render_mode") is not None:
            raise ValueError(
                f"render_mode must be None for the vector env, got {kwargs['render_mode']!r}: render a single "
                "env (gym.make(..., render_mode='rgb_array')) instead"
            )
        self.env = self.env_class(**kwargs)  # validates the arguments, holds the task config and options
        env = self.env
        self.num_envs = n = int(num_envs)
        self.render_mode = None
        self.cfg = env.cfg
        self.single_observation_space = env.observation_space
        self.single_action_space = env.action_space
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        self._n, self._npp = env._n, env._npp
        # the single env's per-sample tables, as arrays indexed by k
        self._phase = np.array(env._phase, dtype=np.float32).T.copy()  # (3, n + 1)
        self._plan_step = np.array([c[0] for c in env._clock], dtype=np.int64)
        self._time = np.array([c[1] for c in env._clock], dtype=np.float64)
        lo, hi = self.cfg.action_low, self.cfg.action_high
        # the bounds as full (2, N) arrays: faster to compare with than (2, 1) columns
        self._lo = np.repeat(np.array(lo, dtype=np.float64)[:, None], n, axis=1)
        self._hi = np.repeat(np.array(hi, dtype=np.float64)[:, None], n, axis=1)
        self._obs_lo = env.observation_space.low[:, None]
        self._obs_hi = env.observation_space.high[:, None]
        self._u = np.empty((2, n))
        # the last observation, transposed (rows are contiguous); a step writes a new one, which it
        # hands out as its (N, 15) view, so this array is never written once handed out
        self._obs = np.zeros((15, n), dtype=np.float32)
        self._obs_goal = np.zeros((6, n), dtype=np.float32)  # its rows 6-11: target, nominal start
        self._k = np.zeros(n, dtype=np.int64)
        self._episode_id = np.full(n, -1, dtype=np.int64)
        self._phi = np.zeros(n)  # the potential Φ(s) of the current state
        self._goal = np.zeros((6, n))  # the target at rest: the errors are the measurement minus this
        self._target = self._goal[:3]
        self._nominal = np.zeros((3, n))
        self._prev_done = np.zeros(n, dtype=bool)
        self._all = np.ones(n, dtype=bool)  # copied for the info's masks
        # one generator per sub-env, as an object array: a fancy index picks those of a partial reset
        self._rngs: NDArray[np.object_] | None = None
        # the plant's state, its measurement and what the observation shows (noise added), each (6, N)
        self._x = np.zeros((6, n))
        self._m_true = self._m = self._x
        self._pert: Any = None
        self._plant: Any = None
        self._same_plant = False  # partial resets keep the perturbation and plant in place
        self._heads: dict[int, tuple[Any, Any]] = {}  # those of the first K sub-envs, by K

    # ------------------------------------------------------------------ API
    def step(
        self, actions: Any
    ) -> tuple[NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]]:
        """Hold each sub-env's action (clipped to the bounds) for ``dt``; autoreset the ended ones."""
        if self._rngs is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        a = np.asarray(actions)
        if a.shape != (self.num_envs, 2) or a.dtype.kind not in "fiu":
            raise ValueError(
                f"actions must be a real array of shape ({self.num_envs}, 2), got shape {a.shape} and dtype {a.dtype}"
            )
        if not np.isfinite(a).all():
            bad = int(np.flatnonzero(~np.isfinite(a).all(axis=1))[0])
            raise ValueError(f"actions must be finite, got {a[bad].tolist()} for sub-env {bad}; the state is unchanged")
        u = self._u
        u[:] = a.T  # contiguous rows: faster to clip and to compute with than columns of `a`
        np.maximum(u, self._lo, out=u)  # np.clip, without its wrapper's overhead
        np.minimum(u, self._hi, out=u)
        a1, a2 = u[0], u[1]
        effort = a1 * a1
        effort += a2 * a2
        env, cfg, pert = self.env, self.cfg, self._pert
        reset = self._prev_done
        if self._actuator_noise:
            z = np.zeros((self.num_envs, 2))
            for i in np.flatnonzero(~reset).tolist():
                self._rngs[i].standard_normal(out=z[i])
            lo, hi = cfg.action_low, cfg.action_high
            a1 = noisy_input(a1, pert.actuator_noise, lo[0], hi[0], z[:, 0])
            a2 = noisy_input(a2, pert.actuator_noise, lo[1], hi[1], z[:, 1])
        x = stacked(env.system.plant_step(self._x, a1, a2, self._plant, self._frictionless, cfg.dt))
        k = self._k
        k += 1
        if self._impulse:
            hit = k == pert.impulse_step
            if hit.any():
                x = np.array(kick(x, tuple(c * hit for c in pert.impulse)))
        self._x = x
        restarted = np.flatnonzero(reset) if reset.any() else None
        if restarted is not None:
            self._reset_subset(restarted, None)
        obs = np.empty_like(self._obs)
        obs[6:12] = self._obs_goal
        e = self._observe(obs, None)
        d = error_distance(e, None, cfg.velocity_weight)
        failed = is_failure(d, self._m_true, env._plim, env._vlim)
        if restarted is not None:  # their Φ is that of the start: this phi, their reward 0
            self._check_starts(restarted, failed)
        phi = potential(d, cfg)
        reward = reward_terms(phi, self._phi, effort, cfg)
        if failed.any():
            np.copyto(reward, -cfg.failure_penalty, where=failed)
            np.copyto(phi, self._phi, where=failed)  # Φ stays that of the last state before the failure
            rows = np.flatnonzero(failed)
            # as the single env, clip the observation of a failed state and NaN to 0 (only its
            # measurement can be out of bounds: the target, start and time features are within)
            block = np.clip(obs[:6, rows], self._obs_lo[:6], self._obs_hi[:6])
            np.copyto(block, 0.0, where=block != block)
            obs[:6, rows] = block
        self._phi = phi
        if restarted is not None:
            reward[restarted] = 0.0
        truncated = np.greater(k >= self._n, failed)  # and not failed
        info = self._info(None, e, failed)
        self._prev_done = failed | truncated
        return obs.T, reward, failed, truncated, info

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Reset all sub-envs, or those of ``options["reset_mask"]``.

        Args:
            seed: ``None``, an int (sub-env ``i`` is seeded with ``seed + i``) or a list of N seeds.
            options: as the single env's (``start``, ``target``, ``scenario``: for every sub-env, now
                and after; ``nominal_start``: this reset only), or ``reset_mask``, a boolean ``(N,)``
                array of the sub-envs to reset (alone: the other options apply to all sub-envs).
        """
        n = self.num_envs
        super().reset(seed=seed if isinstance(seed, int) else None)
        opts = dict(options or {})
        mask = opts.pop("reset_mask", None)
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"seed as a list must have num_envs={n} entries, got {len(seeds)}")
        if mask is not None:
            if not isinstance(mask, np.ndarray) or mask.shape != (n,) or mask.dtype != np.bool_:
                raise ValueError(f"options['reset_mask'] must be a boolean numpy array of shape ({n},), got {mask!r}")
            if not mask.any():
                raise ValueError("options['reset_mask'] must select at least one sub-env")
            if opts:
                raise ValueError(
                    f"options['reset_mask'] cannot be combined with {sorted(opts)}: these apply to every sub-env"
                )
            if self._rngs is None:
                raise gym.error.ResetNeeded("call reset() without reset_mask first")
            idx = np.flatnonzero(mask)
        else:
            idx = np.arange(n)
        nominal_arg = self.env._apply_options(opts)
        if self._rngs is None:
            self._rngs = np.empty(n, dtype=object)
            self._rngs[:] = [seeding.np_random(s)[0] for s in seeds]
        else:
            for i in idx.tolist():
                if seeds[i] is not None:
                    self._rngs[i] = seeding.np_random(seeds[i])[0]
        self._reset_subset(idx, nominal_arg)
        self._prev_done[idx] = False
        rows = None if mask is None else idx
        obs = self._obs.copy()  # the sub-envs not reset keep their last observation
        obs[6:12, idx] = self._obs_goal[:, idx]
        e = self._observe(obs, rows)
        d = error_distance(e, None, self.cfg.velocity_weight)
        self._check_starts(idx, is_failure(d, self._m_true, self.env._plim, self.env._vlim))
        self._phi[idx] = potential(d[idx], self.cfg)
        info = self._info(rows, e, np.zeros(n, dtype=bool))
        return obs.T, info

    # ------------------------------------------------------------------ internals
    def _reset_subset(self, idx: NDArray[np.intp], nominal_arg: Any) -> None:
        """Start new episodes in sub-envs ``idx``: the single env's reset, vectorised over them."""
        env, n = self.env, self.num_envs
        rngs = self._rngs
        assert rngs is not None
        full = len(idx) == n  # all sub-envs: the batch arrays are these
        start, target, nominal, u, g = draw_episodes(
            rngs if full else rngs[idx],
            env._start_arg,
            env._target_arg,
            nominal_arg,
            env.START_RANGE,
            env.TARGET_RANGE,
            env.scenario,
        )
        if full or not self._same_plant:
            pert = env.scenario.perturbation(u, g, self._n, self._npp)
            plant = env.system.make_plant(pert, env.params)
        else:  # the perturbation and plant of every episode are those in place: take K of them
            heads = self._heads.get(len(idx))
            if heads is None:
                heads = self._heads[len(idx)] = (_head(self._pert, len(idx)), _head(self._plant, len(idx)))
            pert, plant = heads
        x0 = env.system.true_start(start, pert, plant)
        x = np.array(x0, dtype=np.float64)
        # the start's potential and the check that it is in the workspace: the caller's, once it
        # has measured every sub-env
        if full:
            self._x = x
            self._pert, self._plant = pert, plant
            self._k[:] = 0
            # which code paths run; partial resets below may switch one on
            self._frictionless = plant.is_frictionless
            self._actuator_noise = nonzero(pert.actuator_noise)
            self._obs_noise = nonzero(pert.obs_noise)
            self._impulse = bool((pert.impulse_step >= 0).any())
            # A scenario that perturbs nothing draws the default perturbation whatever its raw
            # draws (up to the sign of its zero start offset and impulse: start + (-0.0) is start),
            # so its partial resets need not make the perturbation and the plant anew.
            self._same_plant = env.scenario.is_nominal
            self._heads = {}
        elif self._same_plant:
            self._x[:, idx] = x
            self._k[idx] = 0
        else:
            self._x[:, idx] = x
            _assign(self._pert, idx, pert)
            _assign(self._plant, idx, plant)
            self._k[idx] = 0
            # a code path, once on, stays on: it is exact for sub-envs that do not need it
            self._frictionless = self._frictionless and plant.is_frictionless
            self._actuator_noise = self._actuator_noise or nonzero(pert.actuator_noise)
            self._obs_noise = self._obs_noise or nonzero(pert.obs_noise)
            self._impulse = self._impulse or bool((pert.impulse_step >= 0).any())
        self._target[:, idx] = target
        self._nominal[:, idx] = nominal
        self._obs_goal[:3, idx] = target
        self._obs_goal[3:, idx] = nominal
        self._episode_id[idx] += 1

    def _check_starts(self, idx: NDArray[np.intp], failed: NDArray[np.bool_]) -> None:
        """As the single env's reset: a start outside the workspace (``failed`` there) is an error."""
        bad = np.flatnonzero(failed[idx])
        if bad.size:
            j = int(idx[bad[0]])
            raise ValueError(
                f"the scenario {self.env.scenario.name!r} put the start {self._m_true[:3, j].tolist()} of sub-env "
                f"{j} outside the workspace"
            )

    def _observe(self, obs: NDArray[np.float32], rows: NDArray[np.intp] | None) -> NDArray[np.float64]:
        """Measure every sub-env; write the measurement and time features of ``rows`` (``None``: all) into ``obs``.

        ``obs`` ``(15, N)`` becomes the last observation. Obs noise is drawn for each sub-env
        observed. Returns the errors ``(6, N)`` of the true (noise-free) measurement: position minus
        target, then velocity (the target is at rest).
        """
        env = self.env
        m = env.system.measure(self._x, self._plant)
        if m is not self._x:
            m = np.array(m)
        self._m_true = m
        if self._obs_noise:
            assert self._rngs is not None
            z = np.zeros((self.num_envs, 6))
            for i in range(self.num_envs) if rows is None else rows.tolist():
                self._rngs[i].standard_normal(out=z[i])
            noisy = m + self._pert.obs_noise * z.T
            if rows is None:
                self._m = noisy
            else:
                self._m = self._m.copy()
                self._m[:, rows] = noisy[:, rows]
        else:
            self._m = m
        k = self._k
        if rows is None:
            obs[:6] = self._m
            for j in range(3):  # a 1-d table per row: faster than one 2-d take
                self._phase[j].take(k, out=obs[12 + j], mode="clip")
        else:
            obs[:6, rows] = self._m[:, rows]
            obs[12:, rows] = self._phase[:, k[rows]]
        if self._obs_noise:
            np.clip(obs, self._obs_lo, self._obs_hi, out=obs)
            np.copyto(obs, 0.0, where=obs != obs)  # np.nan_to_num once clipped, 5x faster
        self._obs = obs
        return np.subtract(m, self._goal)  # fresh: the info hands out its rows as (N, 3) views

    def _info(self, rows: NDArray[np.intp] | None, e: NDArray[np.float64], failed: NDArray[np.bool_]) -> dict[str, Any]:
        """The vector info of ``rows`` (``None``: all) from the errors ``(6, N)``."""
        cfg, k = self.cfg, self._k
        success = within_tolerance(e, None, cfg.position_tolerance, cfg.velocity_tolerance)
        np.greater(success, failed, out=success)  # and not failed
        values = (e[:3].T, e[3:].T, success, self._plan_step.take(k, mode="clip"), self._time.take(k, mode="clip"))
        info: dict[str, Any] = {}
        if rows is None:
            for key, v in zip(_INFO_KEYS, values):
                info[key] = v
                info[f"_{key}"] = self._all.copy()
            return info
        mask = np.zeros(self.num_envs, dtype=bool)
        mask[rows] = True
        for key, v in zip(_INFO_KEYS, values):
            out = np.zeros_like(v)
            out[rows] = v[rows]
            info[key] = out
            info[f"_{key}"] = mask.copy()
        return info

    # ------------------------------------------------------------------ expert access
    def expert_views(self) -> list[ExpertView]:
        """One view per sub-env with what :class:`~chainedform.agents.ExpertPolicy` reads."""
        return [ExpertView(self, i) for i in range(self.num_envs)]

    @property
    def sample_index(self) -> NDArray[np.int64]:
        """Samples taken in each sub-env's episode ``(N,)``."""
        return self._k.copy()

    @property
    def measured_state(self) -> NDArray[np.float64]:
        """The measured states ``(N, 6)`` in full precision (the observations' first 6 columns)."""
        return self._m.T.copy()


class ExpertView:
    """Sub-env ``i`` of a vector env, seen as the single env's expert interface.

    Attributes:
        vec: the vector env.
        i: the sub-env's index.
    """

    __slots__ = ("i", "vec")

    def __init__(self, vec: RestToRestVectorEnv, i: int) -> None:
        self.vec = vec
        self.i = i

    @property
    def cfg(self) -> Any:
        """The task config (shared by every sub-env)."""
        return self.vec.env.cfg

    @property
    def params(self) -> Any:
        """The nominal model the experts use."""
        return self.vec.env.params

    @property
    def system(self) -> Any:
        """The system entry of the registry."""
        return self.vec.env.system

    @property
    def sample_index(self) -> int:
        """Samples taken in this sub-env's episode (``t = k dt``)."""
        return int(self.vec._k[self.i])

    @property
    def measured_state(self) -> tuple[float, ...]:
        """The measured state, 6 floats in full precision."""
        i = self.i
        return tuple(float(c[i]) for c in self.vec._m)

    @property
    def episode_id(self) -> int:
        """Counts this sub-env's resets."""
        return int(self.vec._episode_id[self.i])

    @property
    def nominal_start(self) -> tuple[float, float, float]:
        """Where the expert believes the episode started."""
        return tuple(float(v) for v in self.vec._nominal[:, self.i])  # type: ignore[return-value]

    @property
    def target(self) -> tuple[float, float, float]:
        """The episode's target."""
        return tuple(float(v) for v in self.vec._target[:, self.i])  # type: ignore[return-value]

    def make_expert(
        self,
        theta_aware: bool = False,
        kp: float = 1.0,
        kd: float = 1.0,
        c: float = 1.0,
        start: Any = None,
    ) -> Any:
        """The single env's expert for this sub-env's episode (see ``RestToRestEnv.make_expert``)."""
        env = self.vec.env
        s = self.nominal_start if start is None else start
        return env.system.expert(s, self.target, env.cfg.T, env.cfg.dt, env.params, theta_aware, kp, kd, c)


class ChainedFormVectorEnv(RestToRestVectorEnv):
    """``chainedform/ChainedForm-v0`` as a native vector env (see :class:`RestToRestVectorEnv`)."""

    env_class = ChainedFormEnv


class ManipulatorVectorEnv(RestToRestVectorEnv):
    """``chainedform/Manipulator-v0`` as a native vector env (see :class:`RestToRestVectorEnv`)."""

    env_class = ManipulatorEnv
