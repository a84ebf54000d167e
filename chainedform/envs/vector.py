"""Native vector environments: N sub-envs as arrays over the batch, in one process.

``ChainedFormVectorEnv`` and ``ManipulatorVectorEnv`` run the episode transition of the single envs
(:mod:`chainedform.envs.transition`) on arrays over the sub-envs: the same plant step, reward,
perturbation sampling, measurement map, termination and info, the same code. What is the vector
env's own is here: autoreset, partial resets and one generator per sub-env.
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
from dataclasses import fields, replace
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from chainedform._validation import check_memory, is_int, plain
from chainedform.envs.chained_form import ChainedFormEnv
from chainedform.envs.episodes import RESET_OPTIONS, EpisodeOptions, needs_draws, options_dict
from chainedform.envs.manipulator import ManipulatorEnv
from chainedform.envs.rest_to_rest import RestToRestEnv, own_horizon, registered_limit
from chainedform.envs.task import TaskConfig
from chainedform.envs.transition import (
    EnvParams,
    EpisodeState,
    actuate,
    advance,
    clip_actions,
    last_observation,
    observe,
    start_episode,
)
from chainedform.scenarios import PLANT_FIELDS, Perturbation, Scenario, plant_vector
from chainedform.systems import System

__all__ = ["ChainedFormVectorEnv", "ExpertView", "ManipulatorVectorEnv", "RestToRestVectorEnv"]


def _assign(full: Any, idx: NDArray[np.intp], part: Any) -> None:
    """Write the batch dataclass ``part`` (over sub-envs ``idx``) into ``full`` (over all sub-envs)."""
    for f in fields(full):
        a, b = getattr(full, f.name), getattr(part, f.name)
        if isinstance(a, tuple):
            for aa, bb in zip(a, b):
                aa[idx] = bb
        elif isinstance(a, np.ndarray):
            a[idx] = b


def _copied(s: EpisodeState) -> EpisodeState:
    """``s`` with copies of its arrays and its episode's (a partial reset writes into them; not the plant's)."""

    def arrays(d: Any) -> dict[str, Any]:
        return {f.name: v.copy() for f in fields(d) if isinstance(v := getattr(d, f.name), np.ndarray)}

    return replace(s, **arrays(s), episode=replace(s.episode, **arrays(s.episode)))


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
    ``truncated`` ``(N,)`` bool (the observations are the caller's, a copy of the env's buffer);
    spaces ``single_observation_space``/``single_action_space`` (those of the single env) batched
    by :func:`gymnasium.vector.utils.batch_space`. Autoreset ``NEXT_STEP``
    (Gymnasium's default): the step after a sub-env's episode ended resets it, ignoring its action,
    with reward 0 and both flags ``False``. ``reset(options={"reset_mask": mask})`` resets only the
    sub-envs of a boolean ``(N,)`` mask (as Gymnasium's ``SyncVectorEnv``).

    ``info`` follows Gymnasium's vector convention, a dict of arrays each with a ``_key`` mask:
    ``position_error`` ``(N, 3)``, ``velocity_error`` ``(N, 3)``, ``is_success``, ``step``, ``time`` ``(N,)``.

    The episodes are those of :mod:`chainedform.envs.transition` over an :class:`EpisodeState` of
    arrays; this class adds what is its own: autoreset, partial resets, one generator per sub-env.

    Args:
        num_envs: number of sub-envs N.
        max_episode_steps: the time limit (``make_vec`` passes the registered 500, or the ``N``
            it is given): each sub-env is truncated as a single env made by ``gym.make`` with it
            (:func:`~chainedform.envs.rest_to_rest.own_horizon`). None: after ``5T / dt``.
        **kwargs: the single env's arguments (``scenario``, ``start``, ``target``, ``T``, ``dt``, ...),
            validated by it; ``render_mode`` ``None`` or ``"rgb_array"`` (:meth:`render`: a list of
            the sub-envs' frames, which Gymnasium's vector ``RecordVideo`` tiles).
    """

    env_class: ClassVar[type[RestToRestEnv]]
    metadata: dict[str, Any] = {  # noqa: RUF012
        "render_modes": ["rgb_array"],
        "render_fps": 50,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(self, num_envs: int = 1, max_episode_steps: int | None = None, **kwargs: Any) -> None:
        if not is_int(1)(num_envs):
            raise ValueError(f"num_envs must be an integer >= 1, got {plain(num_envs)}")
        check_memory("num_envs", int(num_envs), 4096)  # 1.4 kB per sub-env measured, a step's temporaries on top
        if max_episode_steps is not None and not (is_int(1)(max_episode_steps) or is_int(-1, -1)(max_episode_steps)):
            raise ValueError(f"max_episode_steps must be an integer >= 1, -1 or None, got {plain(max_episode_steps)}")
        render_mode = kwargs.pop("render_mode", None)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None for the vector env, got "
                f"{render_mode!r}"
            )
        env = self.env_class(**kwargs)  # validates the arguments once; read through its public members, not kept
        # the time limit is the vector env's own (make_vec passes the registered one): as a
        # TimeLimit on the single env made by gym.make, with the same rule (own_horizon)
        limit = registered_limit(self.env_class.system.env_id) if max_episode_steps is not None else None
        horizon = own_horizon(env.cfg.n_samples, limit, None if max_episode_steps is None else int(max_episode_steps))
        self.env_params: EnvParams = replace(env.env_params, horizon=horizon)
        self.max_episode_steps = max_episode_steps
        self.options: EpisodeOptions = env.options
        self.num_envs = n = int(num_envs)
        self.render_mode = render_mode
        # with rendering: each sub-env's measured positions this episode, and its renderer
        self._paths: list[list[Any]] | None = None
        self._renderers: list[Any] | None = None
        self.single_observation_space = env.observation_space
        self.single_action_space = env.action_space
        self.metadata = {**self.metadata, "render_fps": env.metadata["render_fps"]}  # the single env's, 1/dt
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        env.close()
        self._u = np.empty((2, n))  # the clipped inputs, as rows
        self._prev_done = np.zeros(n, dtype=bool)
        self._all = np.ones(n, dtype=bool)  # copied for the info's masks
        # one generator per sub-env, as an object array: a fancy index picks those of a partial reset
        self._rngs: NDArray[np.object_] | None = None
        self._state: EpisodeState | None = None
        self._same_plant = False  # partial resets keep the perturbation and plant in place
        self._heads: dict[int, tuple[Any, Any]] = {}  # those of the first K sub-envs, by K
        self._same_start: EpisodeState | None = None  # the one new episode when nothing is random (_restart)
        self._nothing_random = False

    @property
    def cfg(self) -> TaskConfig:
        """The task (the single env's ``cfg``)."""
        return self.env_params.cfg

    @property
    def system(self) -> System:
        """The plant's registry entry."""
        return self.env_params.system

    @property
    def params(self) -> Any:
        """The nominal model (the expert's)."""
        return self.env_params.params

    @property
    def episode_state(self) -> EpisodeState:
        """The sub-envs' episode state, arrays over them (read only)."""
        if self._state is None:
            raise gym.error.ResetNeeded("call reset() first")
        return self._state

    def path(self, i: int) -> list[Any]:
        """Sub-env ``i``'s measured positions this episode, oldest first (with a ``render_mode``; else empty)."""
        return [] if self._paths is None else self._paths[i]

    # ------------------------------------------------------------------ API
    def step(
        self, actions: Any
    ) -> tuple[NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]]:
        """Hold each sub-env's action (clipped to the bounds) for ``dt``; autoreset the ended ones."""
        s = self._state
        if s is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        a = np.asarray(actions)
        if a.shape != (self.num_envs, 2) or a.dtype.kind not in "fiu":
            raise ValueError(
                f"actions must be a real array of shape ({self.num_envs}, 2), got shape {a.shape} and dtype {a.dtype}"
            )
        p = self.env_params
        a1, a2, effort, bad = clip_actions(p, a, self._u)
        if bad >= 0:
            raise ValueError(f"actions must be finite, got {a[bad].tolist()} for sub-env {bad}; the state is unchanged")
        reset = self._prev_done
        restarted = np.flatnonzero(reset) if reset.any() else None
        if s.effects:
            a1, a2, s = actuate(p, s, a1, a2)
        # the draws, per generator in the single env's order: actuator noise (not for a sub-env
        # being reset: it ignores the action), the reset's draws, the observation noise, then the
        # dropout's uniform (not for a sub-env being reset: its first measurement is shown)
        # (a sub-env draws as its single env does: only with its own actuator noise on, which a family varies)
        z = self._normals(2, np.flatnonzero(~reset & (s.pert.actuator_noise > 0))) if s.actuator_noise else None
        x, k = advance(p, s, a1, a2, z)
        if restarted is not None:
            s = self._merge(replace(s, x=x, k=k), restarted, self._restart(s, restarted))
            x, k = s.x, s.k
        z = self._normals(6, None) if s.obs_noise else None
        w = self._uniforms(np.flatnonzero(~reset)) if s.dropout else None
        obs, s, reward, terminated, truncated, values = observe(
            p, s, x, k, effort, z, fresh=reset if restarted is not None else False, w=w
        )
        self._state = s
        self._prev_done = terminated | truncated
        if self.render_mode is not None:
            self._trace(None if restarted is None else restarted.tolist())
        info = self._info(values, None)  # new arrays: the caller's
        if restarted is not None and self.options.version >= 1:  # -v1: the restarted sub-envs' reset info's plant
            info.update(self._info({"plant": self.plant_vectors[restarted]}, restarted))
        return obs, reward, terminated, truncated, info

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
        seeds = _seeds(seed, n)
        super().reset(seed=seed if isinstance(seed, int) else None)
        opts = options_dict(options, (*RESET_OPTIONS, "reset_mask"))
        mask = opts.pop("reset_mask", None)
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
        nominal_arg = self.options.apply(opts)
        if self._rngs is None:
            self._rngs = np.empty(n, dtype=object)
            self._rngs[:] = [seeding.np_random(s)[0] for s in seeds]
        else:
            for i in idx.tolist():
                if seeds[i] is not None:
                    self._rngs[i] = seeding.np_random(seeds[i])[0]
        part = self._start(self._state, idx, nominal_arg)
        z = self._normals(6, idx)[:, idx] if part.obs_noise else None
        obs_part, part, _, _, _, values = observe(
            self.env_params, part, part.x, part.k, 0.0, z, fresh=np.ones(len(idx), dtype=bool), sub_envs=idx
        )
        self._prev_done[idx] = False
        if len(idx) == n:  # all sub-envs: the batch is these episodes
            self._state, obs = part, obs_part
            # a scenario that perturbs nothing draws the default perturbation whatever its raw draws
            # (up to the sign of its zero start offset and impulse: start + (-0.0) is start), so its
            # partial resets need not make the perturbation and the plant anew
            self._same_plant = self.options.scenario.is_nominal
            self._heads = {}
            self._same_start = None
            now = self.options
            self._nothing_random = self._same_plant and not needs_draws(now.scenario, now.start, now.target, None)
        else:
            assert self._state is not None
            s = self._merge(_copied(self._state), idx, part)
            s.phi[idx] = part.phi
            s.measurement[:, idx] = part.measurement
            s.measured[:, idx] = part.measured
            # the sub-envs not reset keep their last observation: that of their state, clipped (a
            # state that did not fail is within the bounds, so clipping leaves it as it was)
            obs = last_observation(self.env_params, s)
            obs[idx] = obs_part
            self._state = s
        if self.render_mode is not None:
            self._trace(idx.tolist(), fresh_only=True)
        if self.options.version >= 1:  # -v1's reset info: each new episode's plant (plant_vector)
            values = {**values, "plant": np.broadcast_to(plant_vector(part.pert), (len(idx), len(PLANT_FIELDS))).copy()}
        return obs, self._info(values, None if mask is None else idx)  # new arrays: the caller's

    # ------------------------------------------------------------------ rendering
    def render(self) -> list[NDArray[np.uint8]] | None:  # type: ignore[override]  # a list, as CartPole's vector env
        """A frame of each sub-env (``rgb_array``), a list of N ``(480, 480, 3)`` arrays, as CartPole's vector env.

        Each is the single env's drawing (:class:`~chainedform.envs.rendering.Renderer`) of that
        sub-env; Gymnasium's vector ``RecordVideo`` tiles them.
        """
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if self._state is None:
            raise gym.error.ResetNeeded("call reset() before render()")
        from chainedform.envs.rendering import Renderer

        views = self.expert_views()
        if self._renderers is None:
            self._renderers = [Renderer(v) for v in views]
        return [r.draw(v) for r, v in zip(self._renderers, views)]

    def close_extras(self, **kwargs: Any) -> None:
        """Release the renderers."""
        if self._renderers is not None:
            for r in self._renderers:
                r.close()
            self._renderers = None

    def _trace(self, restarted: list[int] | None, fresh_only: bool = False) -> None:
        """Add the measured positions to the sub-envs' paths; a restarted sub-env's starts anew.

        ``fresh_only``: only the sub-envs ``restarted`` (a partial reset; None: all) changed.
        """
        assert self._state is not None
        pos = self._state.measurement[:3].T.tolist()
        n = self.num_envs
        if self._paths is None or (fresh_only and restarted is None) or (restarted is not None and len(restarted) == n):
            self._paths = [[p] for p in pos]
            return
        new = set(restarted or ())
        for i in range(n):
            if i in new:
                self._paths[i] = [pos[i]]
            elif not fresh_only:
                self._paths[i].append(pos[i])

    # ------------------------------------------------------------------ internals
    def _normals(self, k: int, rows: NDArray[np.intp] | None) -> NDArray[np.float64]:
        """``k`` standard normals from the generator of each sub-env of ``rows`` (``None``: all), ``(k, N)``.

        Zeros for the other sub-envs; one call per generator.
        """
        assert self._rngs is not None
        z = np.zeros((self.num_envs, k))
        for i in range(self.num_envs) if rows is None else rows.tolist():
            self._rngs[i].standard_normal(out=z[i])
        return z.T

    def _uniforms(self, rows: NDArray[np.intp]) -> NDArray[np.float64]:
        """One uniform from the generator of each sub-env of ``rows``, ``(N,)``; 1 (above any probability) elsewhere."""
        assert self._rngs is not None
        w = np.ones(self.num_envs)
        for i in rows.tolist():
            w[i] = self._rngs[i].random()
        return w

    def _start(self, s: EpisodeState | None, idx: NDArray[np.intp], nominal_arg: Any) -> EpisodeState:
        """New episodes in sub-envs ``idx``: their draws and :func:`start_episode`, a state over them."""
        rngs = self._rngs
        assert rngs is not None
        full = len(idx) == self.num_envs
        start, target, nominal, u, g = self.options.draw_batch(rngs if full else rngs[idx], nominal_arg)
        pert = plant = flags = None
        if not full and self._same_plant and s is not None:  # the perturbation and plant in place: K of them
            heads = self._heads.get(len(idx))
            if heads is None:
                heads = self._heads[len(idx)] = (_head(s.pert, len(idx)), _head(s.plant, len(idx)))
            pert, plant = heads
            flags = (s.frictionless, s.actuator_noise, s.obs_noise, s.impulse)
        ids = (-1 if s is None else s.episode_id[idx]) + np.ones(len(idx), dtype=np.int64)
        return start_episode(
            self.env_params, self.options.scenario, start, target, nominal, u, g, ids, pert, plant, flags
        )

    def _restart(self, s: EpisodeState, idx: NDArray[np.intp]) -> EpisodeState:
        """The new episodes of an autoreset of sub-envs ``idx``, for :meth:`_merge`.

        When nothing is random (:func:`~chainedform.envs.episodes.needs_draws`: the nominal
        scenario, a fixed start and target), every new episode is the same one and draws nothing:
        it is made once (for one sub-env, as :meth:`_start` makes it) and its ``(·, 1)`` columns
        broadcast into the sub-envs; only the episode ids are per sub-env. Else :meth:`_start`.
        """
        if not self._nothing_random:
            return self._start(s, idx, None)
        one = self._same_start
        if one is None:
            one = self._same_start = self._start(s, idx[:1], None)
        return replace(one, episode=replace(one.episode, episode_id=s.episode_id[idx] + 1))

    def _merge(self, s: EpisodeState, idx: NDArray[np.intp], part: EpisodeState) -> EpisodeState:
        """``s`` with the new episodes ``part`` in sub-envs ``idx``, written into ``s``'s arrays.

        The caller owns those arrays (a step's are new; a reset copies them). ``Φ`` and the
        measurement are ``observe``'s to set. A code path, once on, stays on: it is exact for
        sub-envs that do not need it.
        """
        e, new = s.episode, part.episode
        s.x[:, idx] = part.x
        s.k[idx] = part.k
        e.target[:, idx] = new.target
        e.nominal[:, idx] = new.nominal
        e.goal_obs[:, idx] = new.goal_obs
        e.episode_id[idx] = new.episode_id
        if s.lag is not None:
            s.lag[:, idx] = part.lag
        if new.pert is not e.pert and not self._same_plant:
            _assign(e.pert, idx, new.pert)
            _assign(s.plant, idx, part.plant)
        merged = replace(
            e,
            frictionless=e.frictionless and new.frictionless,
            actuator_noise=e.actuator_noise or new.actuator_noise,
            obs_noise=e.obs_noise or new.obs_noise,
            impulse=e.impulse or new.impulse,
            effects=e.effects or new.effects,
            dropout=e.dropout or new.dropout,
        )
        return replace(s, episode=merged)

    def _info(self, values: dict[str, Any], rows: NDArray[np.intp] | None) -> dict[str, Any]:
        """The vector info (Gymnasium's convention, each key with a ``_key`` mask) from ``values``.

        ``values`` are over all sub-envs, or (``rows`` given) over those of ``rows``: zeros elsewhere.
        """
        mask = self._all
        if rows is not None:
            mask = np.zeros(self.num_envs, dtype=bool)
            mask[rows] = True
        info: dict[str, Any] = {}
        for key, v in values.items():
            if rows is not None:
                v, part = np.zeros((self.num_envs, *v.shape[1:]), dtype=v.dtype), v
                v[rows] = part
            info[key], info[f"_{key}"] = v, mask.copy()
        return info

    # ------------------------------------------------------------------ expert access
    @property
    def version(self) -> int:
        """The env id's version (the single env's ``version``)."""
        return self.options.version

    @property
    def plant_vectors(self) -> NDArray[np.float64]:
        """Each sub-env's episode plant as a vector ``(N, 9)`` (:func:`~chainedform.scenarios.plant_vector`)."""
        return np.broadcast_to(plant_vector(self.episode_state.pert), (self.num_envs, len(PLANT_FIELDS))).copy()

    def expert_views(self) -> list[ExpertView]:
        """One view per sub-env with what :class:`~chainedform.agents.ExpertPolicy` reads."""
        return [ExpertView(self, i) for i in range(self.num_envs)]

    @property
    def sample_index(self) -> NDArray[np.int64]:
        """Samples taken in each sub-env's episode ``(N,)``."""
        return self.episode_state.k.copy()

    @property
    def measured_state(self) -> NDArray[np.float64]:
        """The measured states ``(N, 6)`` in full precision (the observations' first 6 columns)."""
        return self.episode_state.measured.T.copy()


class ExpertView:
    """Sub-env ``i`` of a vector env, seen as the single env's expert interface (and its renderer's).

    Attributes:
        vec: the vector env.
        i: the sub-env's index.
    """

    __slots__ = ("i", "vec")
    SHARED = ("version", "cfg", "system", "params", "env_params")
    """What every sub-env shares, read from the vector env: its ``version``, ``cfg``, ``system``, ``params``
    and ``env_params``."""

    def __init__(self, vec: RestToRestVectorEnv, i: int) -> None:
        self.vec = vec
        self.i = i

    def __getattr__(self, name: str) -> Any:
        """One of :attr:`SHARED`, the vector env's (called only for a name the view does not have)."""
        if name in ExpertView.SHARED:
            return getattr(self.vec, name)
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    @property
    def path(self) -> list[Any]:
        """This sub-env's measured positions this episode (with a ``render_mode``; else empty)."""
        return self.vec.path(self.i)

    @property
    def sample_index(self) -> int:
        """Samples taken in this sub-env's episode (``t = k dt``)."""
        return int(self.vec.episode_state.k[self.i])

    @property
    def measured_state(self) -> tuple[float, ...]:
        """The measured state, 6 floats in full precision."""
        i = self.i
        return tuple(float(c[i]) for c in self.vec.episode_state.measured)

    @property
    def episode_id(self) -> int:
        """Counts this sub-env's resets."""
        return int(self.vec.episode_state.episode_id[self.i])

    @property
    def episode_scenario(self) -> Scenario:
        """The scenario this sub-env's episode was drawn from."""
        return self.vec.episode_state.scenario

    @property
    def perturbation(self) -> Perturbation:
        """This sub-env's episode's draw from the scenario (floats)."""
        pert = self.vec.episode_state.pert
        i = self.i
        values: dict[str, Any] = {}
        for f in fields(pert):
            v = getattr(pert, f.name)
            values[f.name] = (
                tuple(np.asarray(c)[i].item() for c in v) if isinstance(v, tuple) else np.asarray(v)[i].item()
            )
        return Perturbation(**values)

    @property
    def nominal_start(self) -> tuple[float, float, float]:
        """Where the expert believes the episode started."""
        return tuple(float(v) for v in self.vec.episode_state.nominal[:, self.i])  # type: ignore[return-value]

    @property
    def target(self) -> tuple[float, float, float]:
        """The episode's target."""
        return tuple(float(v) for v in self.vec.episode_state.target[:, self.i])  # type: ignore[return-value]

    make_expert = RestToRestEnv.make_expert  # the single env's: it reads nominal_start, target, cfg, system, params


class ChainedFormVectorEnv(RestToRestVectorEnv):
    """``chainedform/ChainedForm-v0`` as a native vector env (see :class:`RestToRestVectorEnv`)."""

    env_class = ChainedFormEnv


class ManipulatorVectorEnv(RestToRestVectorEnv):
    """``chainedform/Manipulator-v0`` as a native vector env (see :class:`RestToRestVectorEnv`)."""

    env_class = ManipulatorEnv


def _seeds(seed: Any, n: int) -> list[int | None]:
    """Each sub-env's seed: ``seed + i`` for an int, the list's entries, or None; one line for anything else."""
    if seed is None or is_int(0)(seed):
        return [None if seed is None else int(seed) + i for i in range(n)]
    if isinstance(seed, (list, tuple)) and all(s is None or is_int(0)(s) for s in seed):
        if len(seed) != n:
            raise ValueError(f"seed as a list must have num_envs={n} entries, got {len(seed)}")
        return list(seed)
    raise ValueError(f"seed must be None, an integer >= 0 or a list of {n} such (or None), got {seed!r}")
