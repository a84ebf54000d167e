"""The paper's expert as a policy with stable-baselines3's ``predict`` signature."""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Hashable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import ArrayLike, NDArray

from chainedform._validation import plain
from chainedform.types import SampledController

__all__ = ["ExpertPolicy", "ViewPolicy", "expert_views"]


def expert_views(env: Any) -> list[Any]:
    """The per-sub-env views an expert reads: the unwrapped single envs, or a vector env's views.

    Accepts a Gymnasium env (wrapped or not), a Gymnasium vector env (native or ``SyncVectorEnv``)
    or a stable-baselines3 ``VecEnv`` (``DummyVecEnv``, or an adapter of a native vector env).
    A view has ``sample_index``, ``measured_state``, ``episode_id`` and ``make_expert(...)``.

    Raises:
        ValueError: ``env`` steps its sub-envs in other processes (Gymnasium's ``AsyncVectorEnv``,
            SB3's ``SubprocVecEnv``): the expert reads the full-precision state and the plan's
            sample index in-process, which a pipe to a worker does not carry.
    """
    from gymnasium.vector import AsyncVectorEnv

    # an SB3 SubprocVecEnv exists only once SB3 is imported: importing it (and torch) to check costs 5 s
    sb3_vec_env = sys.modules.get("stable_baselines3.common.vec_env")
    in_workers = (AsyncVectorEnv,) if sb3_vec_env is None else (AsyncVectorEnv, sb3_vec_env.SubprocVecEnv)
    if isinstance(env, in_workers):
        raise ValueError(
            f"an expert cannot act on a {type(env).__name__}: it reads each sub-env's state in-process, and "
            "these sub-envs run in worker processes; use vectorization_mode='sync' (SyncVectorEnv), "
            "'vector_entry_point' (the native vector env) or a DummyVecEnv"
        )
    if hasattr(env, "expert_views"):
        return list(env.expert_views())
    for attr in ("envs",):  # DummyVecEnv, SyncVectorEnv
        if hasattr(env, attr):
            return [v for e in getattr(env, attr) for v in expert_views(e)]
    if hasattr(env, "venv"):  # SB3 VecEnv wrappers (VecMonitor, VecNormalize, ...)
        return expert_views(env.venv)
    base = getattr(env, "unwrapped", env)
    if hasattr(base, "expert_views"):
        return list(base.expert_views())
    if not hasattr(base, "make_expert"):
        raise ValueError(f"ExpertPolicy needs a chainedform env (or a vector env of them), got {type(env).__name__}")
    return [base]


def action_map(env: Any, policy: str = "the policy") -> Callable[[NDArray[np.float64]], NDArray[np.float64]] | None:
    """How a physical input reaches ``env`` through its action wrappers, or None if it needs no map.

    A model-based policy computes the input in the env's own units; an action wrapper between it
    and the env would transform it again. ``RescaleAction`` is inverted (the affine map between
    the wrapper's box and the wrapped env's), ``ClipAction`` passes an in-bounds input unchanged;
    any other action wrapper is refused, since the policy cannot know what it does.

    Raises:
        ValueError: an action wrapper other than those two sits on ``env``.
    """
    from gymnasium.wrappers import ClipAction, RescaleAction

    maps = []
    e = env
    while isinstance(e, gym.Wrapper):
        if isinstance(e, RescaleAction):
            outer, inner = e.action_space, e.env.action_space
            assert isinstance(outer, gym.spaces.Box) and isinstance(inner, gym.spaces.Box)  # RescaleAction's spaces
            lo_w, hi_w = outer.low.astype(np.float64), outer.high.astype(np.float64)
            lo, hi = inner.low.astype(np.float64), inner.high.astype(np.float64)
            maps.append((lo_w, (hi_w - lo_w) / (hi - lo), lo))
        elif isinstance(e, gym.ActionWrapper) and not isinstance(e, ClipAction):
            raise ValueError(
                f"{policy} cannot act through the action wrapper {type(e).__name__}: it computes the input in the "
                "env's units and cannot undo an unknown transform; allowed action wrappers: RescaleAction, ClipAction"
            )
        e = e.env
    if not maps:
        return None

    def to_action(u: NDArray[np.float64]) -> NDArray[np.float64]:
        for lo_w, scale, lo in reversed(maps):  # innermost wrapper first
            u = lo_w + scale * (u - lo)
        return u

    return to_action


class ViewPolicy:
    """A model-based policy on chainedform envs: one controller per sub-env episode, SB3's ``predict``.

    It builds a controller for each sub-env whenever that sub-env starts an episode (the hook
    :meth:`_make`, from what the env exposes: start, target, ``T``, ``dt``, the nominal model), and
    reads the measured state in full precision (the float32 observation would cost a model-based
    controller its 1e-9 accuracy). So it acts on the env it was built from: ``predict`` must be
    given that env's current observation.

    Args:
        env: the env (see :func:`expert_views`).
    """

    def __init__(self, env: Any) -> None:
        self.env = env
        self.views = expert_views(env)
        self._to_action = action_map(env, type(self).__name__)
        self._controllers: list[Any] = [None] * len(self.views)
        self._episodes: list[int] = [-2] * len(self.views)
        base = getattr(env, "unwrapped", env)  # the env's own observation (15 entries; 21 on Arm3Link-v0)
        space = getattr(base, "single_observation_space", base.observation_space)
        self._obs_size = space.shape[-1]
        # the observation is the measurement clipped to the space (an episode that left it has ended on it)
        self._first_bounds = (float(space.low[0]), float(space.high[0]))

    CACHE_SIZE = 64
    """Controllers kept by :meth:`_key`: an episode that starts where an earlier one did (a scenario with
    a fixed start and target) reuses its controller instead of planning it again."""

    def _make(self, view: Any) -> SampledController:
        """The controller of ``view``'s current episode (called once per episode)."""
        raise NotImplementedError

    def _make_many(self, views: list[Any]) -> list[SampledController]:
        """The controllers of several views' current episodes (a subclass may build them at once)."""
        return [self._make(v) for v in views]

    def _key(self, view: Any) -> Hashable | None:
        """What ``view``'s controller is a function of (None: do not reuse it); the controllers are pure."""
        return None

    def _built(self, views: list[Any]) -> list[SampledController]:
        """The controllers of ``views``' current episodes: reused by key, the others made together (one per key)."""
        cache: dict[Any, SampledController] = self.__dict__.setdefault("_cache", {})
        keys = [self._key(v) for v in views]
        first: dict[Any, int] = {}  # the first view of each key not in the cache: the one made
        todo = [j for j, k in enumerate(keys) if k is None or (k not in cache and first.setdefault(k, j) == j)]
        made = dict(zip(todo, self._make_many([views[j] for j in todo]) if todo else [], strict=True))
        # every controller is taken before the cache changes: a new key may evict one a later view reads
        out = [made[j] if j in made else made[first[k]] if k in first else cache[k] for j, k in enumerate(keys)]
        for k, c in zip(keys, out, strict=True):
            if k is not None and k not in cache:
                if len(cache) >= self.CACHE_SIZE:
                    cache.pop(next(iter(cache)))
                cache[k] = c
        return out

    def controllers(self, rows: Sequence[int]) -> list[SampledController]:
        """The controllers of sub-envs ``rows``' current episodes; the new ones are built together."""
        stale = [i for i in rows if self.views[i].episode_id != self._episodes[i]]
        if stale:
            for i, c in zip(stale, self._built([self.views[i] for i in stale]), strict=True):
                self._controllers[i] = c
                self._episodes[i] = self.views[i].episode_id
        return [self._controllers[i] for i in rows]

    def controller(self, i: int = 0) -> SampledController:
        """The controller of sub-env ``i``'s current episode."""
        view = self.views[i]
        eid = view.episode_id
        if eid != self._episodes[i]:
            self._controllers[i] = self._built([view])[0]
            self._episodes[i] = eid
        return self._controllers[i]

    def action(self, i: int = 0) -> tuple[float, float]:
        """The held input for sub-env ``i`` now."""
        u = self._inputs(np.array([i]), [self.views[i].measured_state])[0]
        return (float(u[0]), float(u[1]))

    def inputs(self, rows: Sequence[int] | NDArray[np.int64], measured: ArrayLike) -> NDArray[np.float64]:
        """The held inputs ``(n, 2)`` of sub-envs ``rows`` now, in the env's units, for their measured states.

        ``measured`` ``(n, 6)`` in full precision (the views' ``measured_state``): what :meth:`predict`
        computes, without its checks of an observation. A residual core asks its base here.
        """
        return self._inputs(np.asarray(rows, dtype=np.int64), list(np.asarray(measured, dtype=np.float64)))

    def sent(self, rows: Sequence[int] | NDArray[np.int64], inputs: ArrayLike) -> None:
        """Sub-envs ``rows`` were sent ``inputs`` ``(n, 2)`` at their current samples, not this policy's own.

        A residual adds its correction to the base's input: a policy that keeps state over an episode
        (an estimator, an identifier) must advance with the input the env applied (it clips ``inputs``
        to the action bounds, as the env does). This one keeps none: nothing to do.
        """

    def _inputs(self, rows: NDArray[np.int64], measured: list[Any]) -> NDArray[np.float64]:
        """The held inputs ``(n, 2)`` of sub-envs ``rows`` now, given their measured states (a subclass may batch)."""
        out = np.empty((len(rows), 2))
        for j, i in enumerate(rows.tolist()):
            out[j] = self.controller(i).input_at(self.views[i].sample_index, measured[j])
        return out

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.float64], None]:
        """Actions for the observation(s) of the env(s), as in stable-baselines3.

        Args:
            observation: ``(15,)`` for a single env or ``(n_envs, 15)``.
            state: unused (no recurrent state).
            episode_start: unused (episodes are detected from the env).
            deterministic: unused (the policy is deterministic).

        Returns:
            ``(actions, None)``; actions are float64 ``(2,)`` or ``(n_envs, 2)``.
        """
        size = self._obs_size
        obs = np.asarray(observation)
        if obs.dtype.kind not in "fiu":
            try:
                obs = np.asarray(observation, dtype=np.float64)
            except (TypeError, ValueError):
                raise ValueError(
                    f"observation must be an array of numbers of shape ({size},) or ({len(self.views)}, {size}), "
                    f"got {type(observation).__name__} {plain(observation)[:60]}"
                ) from None
        single = obs.ndim == 1
        n = 1 if single else obs.shape[0] if obs.ndim == 2 else -1
        if n != len(self.views) or obs.shape[-1] != size:
            raise ValueError(
                f"observation must have shape ({size},) or ({len(self.views)}, {size}) for this env, got {obs.shape}"
            )
        flat = obs.reshape(-1)
        # a dot product is finite when every entry is (the cheap test of the hot path), else look closer
        if not math.isfinite(float(flat @ flat)) and not np.isfinite(flat).all():
            bad = np.argwhere(~np.isfinite(obs))[0].tolist()
            raise ValueError(f"observation must be finite, got {obs[tuple(bad)]} at index {bad}")
        rows = obs[None] if single else obs
        measured = []
        if n > 1:
            try:
                self.controllers(range(n))  # the sub-envs that started an episode, built together
            except (AttributeError, gym.error.ResetNeeded):
                pass  # not reset yet: the loop below says so, naming the sub-env
        for i in range(n):
            view = self.views[i]
            if not _has_episode(view):
                raise RuntimeError(
                    f"{type(self).__name__}.predict before the env's first reset: call env.reset() first "
                    "(the policy plans from the episode's start)"
                )
            m = view.measured_state
            lo, hi = self._first_bounds
            m0 = lo if m[0] < lo else hi if m[0] > hi else m[0]
            if abs(float(rows[i, 0]) - m0) > 1e-5 * (1 + abs(m0)):
                raise ValueError(
                    f"observation of sub-env {i} does not match that env's state: {type(self).__name__} acts on "
                    "the env it was built from, and predict needs that env's current observation"
                )
            measured.append(m)
        out = self._inputs(np.arange(n), measured)
        if self._to_action is not None:
            out = self._to_action(out)
        return (out[0] if single else out), None


def _has_episode(view: Any) -> bool:
    """Whether ``view`` (an env or a sub-env view) has been reset at least once."""
    try:
        view.episode_id  # noqa: B018
    except (AttributeError, gym.error.ResetNeeded):
        return False
    return True


class ExpertPolicy(ViewPolicy):
    """The state-transition plan with PD tracking (the paper's expert), planned from the nominal start.

    Args:
        env: the env (see :func:`expert_views`).
        theta_aware: on the manipulator, the sampled-data-aware variant instead of the paper's law.
        kp: PD proportional gain.
        kd: PD derivative gain.
        c: transition value of the plan.
    """

    def __init__(self, env: Any, theta_aware: bool = False, kp: float = 1.0, kd: float = 1.0, c: float = 1.0):
        super().__init__(env)
        self.theta_aware = bool(theta_aware)
        self.kp, self.kd, self.c = kp, kd, c

    def _make(self, view: Any) -> SampledController:
        return view.make_expert(self.theta_aware, self.kp, self.kd, self.c)

    def _key(self, view: Any) -> Hashable | None:
        cfg = view.cfg
        return (tuple(map(float, view.nominal_start)), tuple(map(float, view.target)), cfg.T, cfg.dt)
