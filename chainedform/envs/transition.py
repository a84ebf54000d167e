"""The episode transition of the rest-to-rest task, written once for the single and the vector env.

As gymnax's ``reset_env`` / ``step_env``: functions of frozen parameters (:class:`EnvParams`), an
explicit episode state (:class:`EpisodeState`) and the random numbers drawn for them, which
return a new state and never change the one they are given. The shells draw the numbers (the
single env from its ``np_random``; the vector env from each sub-env's generator, in the same order
per generator) and keep what is theirs: validation, autoreset, the rendering path.

The state (:class:`EpisodeState`) is what a step changes (the plant's state, the sample count,
``Φ``, the measurement, the delay line, the plant under a drift) and the :class:`Episode` it
belongs to (what a reset fixes); a step makes a new one by name. Its fields are Python floats for
one env, or arrays over the sub-envs of a vector env (positions ``(3, N)``, the plant's state
``(6, N)``). A step is::

    actuate:  (only with a delay, dead zone or drift) delay line → dead zone → this sample's plant
    advance:  actuator noise → plant step (the held, clipped action) → k + 1 → impulse
    observe:  measurement → observation noise → dropout → distance D → failure → reward, Φ
              → truncation → observation, info

and a reset is :func:`start_episode` (perturbation, true plant, true start) then :func:`observe`.
The reward and the termination are those of :mod:`chainedform.envs.task`.

On a batch, :func:`observe` and the actions' clip (:func:`clip_actions`) are compiled loops over
the sub-envs (numba, the end of this module; :func:`~chainedform.dynamics._kernels.jit`) that do
:mod:`chainedform.envs.task`'s operations in its order, around numpy's ``log``. A numpy statement
of the same step is kept in the tests as their oracle (``tests/transition_oracle.py``).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, replace
from functools import cached_property
from operator import attrgetter
from typing import Any

import numpy as np
from numpy.typing import NDArray

from chainedform.dynamics._batch import nonzero, stacked
from chainedform.dynamics._kernels import jit
from chainedform.envs.task import (
    N_STEPS,
    OBS_SIZE,
    Point,
    TaskConfig,
    error_distance,
    is_failure,
    kick,
    noisy_input,
    phase_features,
    plan_step,
    potential,
    reward_terms,
    within_tolerance,
)
from chainedform.scenarios import Perturbation, Scenario
from chainedform.systems import System

__all__ = [
    "INFO_KEYS",
    "EnvParams",
    "EpisodeState",
    "actuate",
    "advance",
    "clip_action",
    "carried",
    "clip_actions",
    "dead_zoned",
    "drifted",
    "exact_step",
    "last_observation",
    "observe",
    "start_episode",
]

INFO_KEYS = ("position_error", "velocity_error", "is_success", "step", "time")
"""The keys of a step's ``info``, in order."""


@dataclass(frozen=True)
class EnvParams:
    """What an env fixes at construction: the system, its nominal model, the task and the bounds.

    Attributes:
        system: the plant's registry entry.
        params: the nominal model (the expert's; the plant's unperturbed parameters).
        cfg: the task.
        position_limit: ``|p_i| ≤`` this, else the episode terminates (and the observation bound).
        velocity_limit: the same for the velocities.
        obs_low: the observation space's lower bound ``(15,)`` float32.
        obs_high: its upper bound.
        horizon: the env's own end: the episode is truncated after this many steps (None: after
            :attr:`n_samples`, the task's ``5T / dt``; a larger one steps on after the plan).
    """

    system: System
    params: Any
    cfg: TaskConfig
    position_limit: Point
    velocity_limit: Point
    obs_low: NDArray[np.float32]
    obs_high: NDArray[np.float32]
    horizon: int | None = None

    @cached_property
    def end(self) -> int:
        """Steps after which the env truncates an episode (:attr:`horizon`, or :attr:`n_samples`)."""
        return self.n_samples if self.horizon is None else self.horizon

    @cached_property
    def n_samples(self) -> int:
        """Samples in an episode, ``5T / dt``: it is truncated after them."""
        return self.cfg.n_samples

    @cached_property
    def samples_per_period(self) -> int:
        """Samples per plan step, ``T / dt``."""
        return self.n_samples // N_STEPS

    @cached_property
    def phase(self) -> list[tuple[float, float, float]]:
        """The observation's time features at each sample ``k = 0..K`` (:func:`phase_features`)."""
        return [phase_features(k, self.cfg) for k in range(self.n_samples + 1)]

    @cached_property
    def clock(self) -> list[tuple[int, float]]:
        """The info's ``(plan step, time)`` at each sample ``k = 0..K``."""
        return [(plan_step(k, self.samples_per_period), k * self.cfg.dt) for k in range(self.n_samples + 1)]

    @cached_property
    def tables(self) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
        """:attr:`phase` ``(3, K + 1)`` float32 and :attr:`clock`'s plan steps, arrays over ``k`` (the batch path)."""
        return np.array(self.phase, dtype=np.float32).T.copy(), np.array([c[0] for c in self.clock], dtype=np.int64)

    @cached_property
    def kernel_args(self) -> tuple[Any, ...]:
        """The constants of the compiled batch path (:func:`_observe_batch`), as contiguous arrays.

        ``(c, limits, phase, steps, obs_low, obs_high)``: ``c = (w_v, δ, β, dt, penalty, tol_p,
        tol_v)``, the 6 bounds of :func:`~chainedform.envs.task.is_failure`, the tables of
        :attr:`tables` and the observation bounds.
        """
        cfg = self.cfg
        c = np.array([cfg.velocity_weight, cfg.error_floor, cfg.effort_weight, cfg.dt, cfg.failure_penalty,
                      cfg.position_tolerance, cfg.velocity_tolerance], dtype=np.float64)  # fmt: skip
        limits = np.array([*self.position_limit, *self.velocity_limit], dtype=np.float64)
        phase, steps = self.tables
        return c, limits, phase, steps, self.obs_low.copy(), self.obs_high.copy()


@dataclass(frozen=True, slots=True)
class Episode:
    """What an episode fixes at its start (in a batch: arrays over the sub-envs; the flags over all of them).

    Attributes:
        target: the target positions (at rest), 3 components (``(3, N)`` in a batch).
        nominal: where the expert believes the episode started, 3 components.
        goal_obs: :attr:`target` and :attr:`nominal`, the observation's entries 6-11, made once per
            episode, not per step: 6 floats for one env, float32 rows ``(6, N)`` in a batch.
        pert: the episode's perturbation.
        scenario: the scenario the perturbation was drawn from.
        episode_id: counts the (sub-)env's resets.
        frictionless: the plant steps exactly (:func:`exact_step`; in a batch: every sub-env's).
        actuator_noise: whether the actuator noise is on (in a batch: in some sub-env).
        obs_noise: whether the observation noise is on (likewise).
        impulse: whether an impulse is to come (likewise).
        effects: a delay, a dead zone or a drift is on (likewise): the shells call :func:`actuate`
            before :func:`advance`.
        dropout: the measurement dropout is on (likewise).
    """

    target: Any
    nominal: Any
    goal_obs: Any
    pert: Perturbation
    scenario: Scenario
    episode_id: Any
    frictionless: bool
    actuator_noise: bool
    obs_noise: bool
    impulse: bool
    effects: bool
    dropout: bool


@dataclass(slots=True)
class EpisodeState:
    """Where an episode is: what a step changes, and the :class:`Episode` it belongs to.

    A step makes a new state by name (``EpisodeState(x=..., ...)`` or ``dataclasses.replace``);
    the episode's constants are read through it (``s.pert`` is ``s.episode.pert``).

    Attributes:
        x: the plant's true state, 6 components (a ``(6, N)`` array in a batch).
        k: samples taken (``t = k dt``).
        phi: the potential ``Φ`` of the last state that did not fail.
        measurement: what the measurement map gives of ``x`` (no noise), 6 components.
        measured: what the observation shows: :attr:`measurement` plus the observation noise.
        plant: the true plant (:attr:`System.make_plant` of the perturbation; a drift changes it
            every sample).
        lag: the delay line: the actions of the last ``D`` samples, newest first, ``(u1, u2)`` each
            (``2D`` floats; ``(2D, N)`` in a batch), ``D`` the scenario's longest delay; None
            without a delay.
        episode: the episode's constants.
    """

    x: Any
    k: Any
    phi: Any
    measurement: Any
    measured: Any
    plant: Any
    lag: Any
    episode: Episode

    # the episode's fields, read through the state (C-level getters: the single env's step reads them)
    target = property(attrgetter("episode.target"), doc=":attr:`Episode.target`.")
    nominal = property(attrgetter("episode.nominal"), doc=":attr:`Episode.nominal`.")
    goal_obs = property(attrgetter("episode.goal_obs"), doc=":attr:`Episode.goal_obs`.")
    pert = property(attrgetter("episode.pert"), doc=":attr:`Episode.pert`.")
    scenario = property(attrgetter("episode.scenario"), doc=":attr:`Episode.scenario`.")
    episode_id = property(attrgetter("episode.episode_id"), doc=":attr:`Episode.episode_id`.")
    frictionless = property(attrgetter("episode.frictionless"), doc=":attr:`Episode.frictionless`.")
    actuator_noise = property(attrgetter("episode.actuator_noise"), doc=":attr:`Episode.actuator_noise`.")
    obs_noise = property(attrgetter("episode.obs_noise"), doc=":attr:`Episode.obs_noise`.")
    impulse = property(attrgetter("episode.impulse"), doc=":attr:`Episode.impulse`.")
    effects = property(attrgetter("episode.effects"), doc=":attr:`Episode.effects`.")
    dropout = property(attrgetter("episode.dropout"), doc=":attr:`Episode.dropout`.")


def clip_action(p: EnvParams, a1: Any, a2: Any) -> tuple[Any, Any]:
    """The action clipped to the task's bounds (floats, or arrays over the batch)."""
    lo, hi = p.cfg.action_low, p.cfg.action_high
    if isinstance(a1, np.ndarray):  # np.maximum/np.minimum: np.clip without its wrapper's overhead
        return np.minimum(np.maximum(a1, lo[0]), hi[0]), np.minimum(np.maximum(a2, lo[1]), hi[1])
    a1 = lo[0] if a1 < lo[0] else hi[0] if a1 > hi[0] else a1
    a2 = lo[1] if a2 < lo[1] else hi[1] if a2 > hi[1] else a2
    return a1, a2


def clip_actions(p: EnvParams, a: NDArray[Any], u: NDArray[np.float64]) -> tuple[Any, Any, Any, int]:
    """A batch's actions ``a`` ``(N, 2)`` clipped (:func:`clip_action`) into the rows of ``u`` ``(2, N)``.

    Returns ``(u1, u2, effort, bad)``: the clipped inputs (rows of ``u``), ``|a|²`` of them and the
    first sub-env whose action is not finite (-1: none; then the inputs are not to be used).
    """
    lo, hi = p.cfg.action_low, p.cfg.action_high
    effort = np.empty(u.shape[1])
    if a.dtype != np.float32 and a.dtype != np.float64:  # one compiled loop per dtype: these two
        a = a.astype(np.float64)
    bad = _clip_rows(np.ascontiguousarray(a), lo[0], hi[0], lo[1], hi[1], u, effort)  # and one layout
    return u[0], u[1], effort, bad


def start_episode(
    p: EnvParams,
    scenario: Scenario,
    start: Any,
    target: Any,
    nominal: Any,
    u: Any,
    g: Any,
    episode_id: Any,
    pert: Perturbation | None = None,
    plant: Any = None,
    flags: tuple[bool, bool, bool, bool] | None = None,
) -> EpisodeState:
    """A new episode from its draws (:func:`~chainedform.envs.episodes.draw_episode`), not yet measured.

    The perturbation that the raw draws ``u, g`` give, the true plant it makes, and the plant's
    true start; :func:`observe` with ``fresh`` then measures and checks it.

    Args:
        p: the env's parameters.
        scenario: the episode's scenario.
        start: the plant's nominal start positions (the scenario moves the true one).
        target: the target positions.
        nominal: where the expert believes the plant starts.
        u: the scenario's uniform draws.
        g: its normal draws.
        episode_id: the new episode's id.
        pert: the perturbation, if known already (then ``plant`` too): a batch of episodes of a
            scenario that perturbs nothing has the default one whatever its draws.
        plant: the true plant that goes with ``pert``.
        flags: ``(frictionless, actuator_noise, obs_noise, impulse)`` of that known ``pert`` and
            ``plant``, if known too (else computed from them).
    """
    if pert is None:
        pert = scenario.perturbation(u, g, p.n_samples, p.samples_per_period)
        plant = p.system.make_plant(pert, p.params)
    x: Any = p.system.true_start(start, pert, plant)  # floats, or (6, N) rows of a batch
    batch = isinstance(pert.impulse_step, np.ndarray)
    if batch:
        x = np.array(x, dtype=np.float64)
        k: Any = np.zeros(x.shape[1], dtype=np.int64)
        phi: Any = np.zeros(x.shape[1])
        goal_obs: Any = np.concatenate([target, nominal]).astype(np.float32)
    else:
        k, phi = 0, 0.0
        goal_obs = (*target, *nominal)
    if flags is None:
        impulse = bool(np.any(pert.impulse_step >= 0)) if batch else pert.impulse_step >= 0
        flags = (exact_step(plant, scenario), nonzero(pert.actuator_noise), nonzero(pert.obs_noise), impulse)
    n_lag = 2 * scenario.max_delay
    lag = None if not n_lag else np.zeros((n_lag, x.shape[1])) if batch else (0.0,) * n_lag
    frictionless, actuator_noise, obs_noise, impulse = flags
    episode = Episode(
        target=target,
        nominal=nominal,
        goal_obs=goal_obs,
        pert=pert,
        scenario=scenario,
        episode_id=episode_id,
        frictionless=frictionless,
        actuator_noise=actuator_noise,
        obs_noise=obs_noise,
        impulse=impulse,
        effects=lag is not None or nonzero(pert.deadzone) or nonzero(pert.drift),
        dropout=nonzero(pert.dropout),
    )
    return EpisodeState(x=x, k=k, phi=phi, measurement=None, measured=None, plant=plant, lag=lag, episode=episode)


def actuate(p: EnvParams, s: EpisodeState, u1: Any, u2: Any) -> tuple[Any, Any, EpisodeState]:
    """What the plant receives of the clipped action over this sample: delay, then dead zone; drift's plant.

    Called before :func:`advance` when :attr:`EpisodeState.effects` is on (theory §8):

    * delay ``d``: the input applied over sample ``k`` is the action of sample ``k − d`` (zero
      before the first), read from the delay line, which takes the new action;
    * dead zone ``f``: a component with ``|u_i| < f b_i`` is zero, ``b_i`` the action bound
      (the larger of its two bounds' magnitudes);
    * drift ``R``: the plant of this sample is that of ``ρ_k = ρ_0 + R min(k / K, 1)`` (``K = 5T / dt``),
      and the plant's state is re-expressed for it so that what the env measures (the model's
      CoP, fixed on the link) stays where it was (:attr:`System.to_true`).

    Returns:
        ``(u1, u2, state)``: the inputs for :func:`advance` and the state with the new delay line
        and this sample's plant (effort and reward stay those of the action).
    """
    pert, lag, x, plant = s.pert, s.lag, s.x, s.plant
    batch = isinstance(s.k, np.ndarray)
    if lag is not None:
        d: Any = pert.delay  # an int, or (N,) of a batch
        if batch:
            new = np.empty_like(lag)
            new[0], new[1], new[2:] = u1, u2, lag[:-2]
            late = d > 0
            if late.any():
                cols = np.arange(len(d))
                j = 2 * np.maximum(d - 1, 0)
                u1, u2 = np.where(late, lag[j, cols], u1), np.where(late, lag[j + 1, cols], u2)
        else:
            new = (u1, u2, *lag[:-2])
            if d:
                u1, u2 = lag[2 * d - 2], lag[2 * d - 1]
        lag = new
    if nonzero(pert.deadzone):
        u1, u2 = dead_zoned(p, pert.deadzone, u1, u2)
    if nonzero(pert.drift):
        plant = p.system.make_plant(drifted(pert, s.k, p.n_samples), p.params)
        x = carried(p.system, x, s.plant, plant)
        x = np.array(x, dtype=np.float64) if batch else list(x)
    state = replace(s, x=x, plant=plant, lag=lag)
    return u1, u2, state


def exact_step(plant: Any, scenario: Scenario) -> bool:
    """Whether the plant steps exactly under the hold (frictionless), else by RK4.

    A family's members step by RK4 alike, frictionless or not: one integrator over the family, as its
    vector env steps every sub-env by one.
    """
    return bool(plant.is_frictionless and not scenario.family)


def drifted(pert: Perturbation, k: Any, n_samples: int) -> Perturbation:
    """The perturbation of sample ``k`` under a drift: ``ρ_k = ρ_0 + R min(k / K, 1)`` (``k`` an int or an array)."""
    t = np.minimum(k / n_samples, 1.0) if isinstance(k, np.ndarray) else min(k / n_samples, 1.0)
    model_error: Any = pert.model_error + pert.drift * t  # a float, or (N,) of a batch
    return replace(pert, model_error=model_error)


def carried(system: System, x: Any, old: Any, new: Any) -> Any:
    """The plant state ``x`` of plant ``old`` re-expressed for plant ``new``, the measured point held still."""
    return x if system.to_true is None or new is old else system.to_true(system.measure(x, old), new)


def dead_zoned(p: EnvParams, f: Any, u1: Any, u2: Any) -> tuple[Any, Any]:
    """The inputs through a dead zone ``f``: a component with ``|u_i| < f b_i`` is zero (floats or arrays).

    ``b_i`` is the action bound (the larger of its two bounds' magnitudes).
    """
    b1, b2 = (max(-lo, hi) for lo, hi in zip(p.cfg.action_low, p.cfg.action_high))
    if isinstance(u1, np.ndarray):
        return np.where(np.abs(u1) < f * b1, 0.0, u1), np.where(np.abs(u2) < f * b2, 0.0, u2)
    return (0.0 if abs(u1) < f * b1 else u1), (0.0 if abs(u2) < f * b2 else u2)


def advance(p: EnvParams, s: EpisodeState, u1: Any, u2: Any, z: Any) -> tuple[Any, Any]:
    """Hold the clipped action ``(u1, u2)`` for ``dt``: actuator noise, plant step, ``k + 1``, impulse.

    Returns the plant's new state and sample count ``(x, k)``, which :func:`observe` measures (the
    rest of the state is unchanged until then).

    Args:
        p: the env's parameters.
        s: the state.
        u1: the first input, clipped (:func:`clip_action`).
        u2: the second.
        z: with :attr:`EpisodeState.actuator_noise`, two standard normals per (sub-)env (``(2, N)``
            in a batch); else unused.
    """
    pert = s.pert
    if s.actuator_noise:
        lo, hi = p.cfg.action_low, p.cfg.action_high
        u1 = noisy_input(u1, pert.actuator_noise, lo[0], hi[0], z[0])
        u2 = noisy_input(u2, pert.actuator_noise, lo[1], hi[1], z[1])
    x: Any = p.system.plant_step(s.x, u1, u2, s.plant, s.frictionless, p.cfg.dt)  # floats, or (6, N) rows
    k = s.k + 1
    batch = isinstance(k, np.ndarray)
    if batch:
        x = stacked(x)
    if s.impulse:
        if batch:
            hit = k == pert.impulse_step
            if hit.any():
                x = np.array(kick(x, tuple(c * hit for c in pert.impulse)))
        elif k == pert.impulse_step:
            x = kick(x, pert.impulse)
    return x, k


def observe(
    p: EnvParams,
    s: EpisodeState,
    x: Any,
    k: Any,
    effort: Any,
    z: Any,
    fresh: Any = False,
    sub_envs: NDArray[np.intp] | None = None,
    w: Any = None,
) -> tuple[Any, EpisodeState, Any, Any, Any, dict[str, Any]]:
    """Measure the state reached; the observation, reward, termination, truncation and info there.

    Args:
        p: the env's parameters.
        s: the state before :func:`advance` (or that of :func:`start_episode`).
        x: the plant's state reached (:func:`advance`'s, or ``s.x``).
        k: the samples taken then.
        effort: ``|a|²`` of the clipped action (the reward's effort term).
        z: with :attr:`EpisodeState.obs_noise`, six standard normals per (sub-)env (``(6, N)`` in
            a batch); else unused.
        fresh: the episode has just started (a batch: a boolean mask of those sub-envs): its
            ``Φ`` is that of the start, its reward 0, and a start outside the workspace raises.
        sub_envs: the sub-envs' indices in the vector env, for the error message (``None``: ``0..N-1``).
        w: with :attr:`EpisodeState.dropout`, one uniform per (sub-)env (``(N,)`` in a batch): the
            observation shows the previous measurement where ``w < p`` (never at a fresh start).
            The reward, termination and info are the state's, whatever the observation shows.

    Returns:
        ``(obs, state, reward, terminated, truncated, info)``; in a batch, the observation is
        ``(N, 15)`` (Fortran order: built as ``(15, N)`` rows) and ``info`` a dict of arrays over the batch, of
        :data:`INFO_KEYS`. A batch runs as compiled loops (:func:`_failure_rows`,
        :func:`_reward_rows`, ...) around numpy's ``log``.

    Raises:
        ValueError: a fresh episode's start is outside the workspace (the scenario put it there).
    """
    m = p.system.measure(x, s.plant)
    if isinstance(k, np.ndarray):
        return _observe_batch(p, s, x, k, m, effort, z, fresh, sub_envs, w)
    cfg = p.cfg
    # the errors: position minus target, and the velocity (the target is at rest)
    g = s.target
    dp = (m[0] - g[0], m[1] - g[1], m[2] - g[2])
    dv = (m[3], m[4], m[5])
    d = error_distance(dp, dv, cfg.velocity_weight)
    failed = is_failure(d, m, p.position_limit, p.velocity_limit)
    if s.obs_noise:
        measured = tuple(v + s.pert.obs_noise * n for v, n in zip(m, z))
    else:
        measured = m if type(m) is tuple else tuple(m)
    if s.dropout and w is not None:
        measured = _dropped(s, measured, w, fresh)
    if fresh and failed:
        raise ValueError(f"the scenario {s.scenario.name!r} put the start {list(m[:3])} outside the workspace")
    # the reward (task.reward_terms) and Φ; a failed step: the penalty, and Φ stays
    if failed:
        reward, phi = -cfg.failure_penalty, s.phi
    else:
        phi = potential(d, cfg)
        reward = 0.0 if fresh else reward_terms(phi, s.phi, effort, cfg)
    truncated = k >= p.end and not failed
    obs = _observation(p, s, k, measured, failed)
    info = _info(p, k, dp, dv, failed)
    state = EpisodeState(
        x=x, k=k, phi=phi, measurement=m, measured=measured, plant=s.plant, lag=s.lag, episode=s.episode
    )
    return obs, state, reward, failed, truncated, info


def _dropped(s: EpisodeState, measured: Any, w: Any, fresh: Any) -> Any:
    """``measured``, or the previous measurement where the sample's is dropped (``w < p``, not fresh)."""
    if isinstance(w, np.ndarray):
        drop = w < s.pert.dropout
        if fresh is not False:
            drop &= ~fresh
        return np.where(drop, s.measured, measured) if drop.any() else measured
    return s.measured if not fresh and w < s.pert.dropout else measured


def last_observation(p: EnvParams, s: EpisodeState) -> NDArray[np.float32]:
    """The observation of a batch's state ``s`` again, as :func:`observe` gave it (a new ``(N, 15)``).

    Clipped everywhere: a state that did not fail is within the bounds (so its observation is as
    it was), one that failed was clipped.
    """
    n = len(s.k)
    _, _, phase, steps, lo, hi = p.kernel_args
    out = np.empty((n, OBS_SIZE), dtype=np.float32, order="F")  # the caller's: owns its data
    obs = out.T
    _measured_rows(np.ascontiguousarray(s.measured, dtype=np.float64), obs)
    obs[6:12] = s.goal_obs
    _clock_rows(s.k, steps, phase, p.cfg.dt, np.empty(n, dtype=np.int64), np.empty(n), obs)
    _clip_columns(np.arange(n), lo, hi, obs)
    return out


def _observation(p: EnvParams, s: EpisodeState, k: Any, m: Any, failed: Any) -> Any:
    """One env's observation: measured state, target, nominal start, time features (float32).

    A failed state's, and a noisy one's, is clipped to the bounds with NaN as 0 (only the
    measurement can be out of them: the target, the start and the time features are within).
    """
    ph = p.phase[k] if k < len(p.phase) else p.phase[-1]  # after 5T: those of 5T (as the batch's clipped take)
    obs = np.array((*m, *s.goal_obs, *ph), dtype=np.float32)
    if failed or s.obs_noise:
        np.clip(obs, p.obs_low, p.obs_high, out=obs)
        np.nan_to_num(obs, copy=False)
    return obs


def _info(p: EnvParams, k: Any, dp: Any, dv: Any, failed: Any) -> dict[str, Any]:
    """One env's step info (:data:`INFO_KEYS`): the errors, success, plan step and time."""
    cfg = p.cfg
    success = not failed and within_tolerance(dp, dv, cfg.position_tolerance, cfg.velocity_tolerance)
    step, time = p.clock[k] if k < len(p.clock) else (plan_step(k, p.samples_per_period), k * cfg.dt)
    e = np.array((*dp, *dv))  # one array, two views: fresh, the caller's
    return {"position_error": e[:3], "velocity_error": e[3:], "is_success": success, "step": step, "time": time}


# ---------------------------------------------------------------------- the compiled batch path
# observe() on a batch as loops over the sub-envs (numba): chainedform.envs.task's operations in
# their order; tests/test_transition_oracle.py holds them equal to a numpy statement of the step
# on every scenario.


@jit
def _clip_rows(a: Any, lo0: float, hi0: float, lo1: float, hi1: float, u: Any, effort: Any) -> int:  # pragma: no cover
    """The actions ``a`` ``(N, 2)`` clipped into ``u`` ``(2, N)``, ``effort = |u|²``; the first non-finite one (-1)."""
    n = a.shape[0]
    finite = True
    for i in range(n):  # a reduction without an exit: it vectorises
        finite &= (abs(a[i, 0]) < np.inf) & (abs(a[i, 1]) < np.inf)  # NaN too
    if not finite:
        for i in range(n):
            if not ((abs(a[i, 0]) < np.inf) & (abs(a[i, 1]) < np.inf)):
                return i
    for i in range(n):
        a1 = min(max(np.float64(a[i, 0]), lo0), hi0)  # np.minimum(np.maximum(a, lo), hi)
        a2 = min(max(np.float64(a[i, 1]), lo1), hi1)
        u[0, i], u[1, i] = a1, a2
        e = a1 * a1
        e += a2 * a2
        effort[i] = e
    return -1


@jit
def _clipped(v: Any, lo: Any, hi: Any) -> Any:  # pragma: no cover  (compiled)
    """A float32 ``v`` clipped to ``[lo, hi]``, NaN as 0 (``np.clip``, then ``np.nan_to_num``).

    A function with returns of one type: the same as a chain of conditional expressions, which
    made the loop around it 20x slower.
    """
    if v != v:
        return np.float32(0.0)
    if v < lo:
        return lo
    if v > hi:
        return hi
    return v


@jit
def _failure_rows(  # pragma: no cover  (compiled)
    m: Any,
    target: Any,
    k: Any,
    c: Any,
    limits: Any,
    end: int,
    e: Any,
    dist: Any,
    failed: Any,
    truncated: Any,
    success: Any,
) -> int:
    """From the measurements ``m`` ``(6, N)``: the errors ``e``, ``D + δ``, failure, truncation, success.

    Returns the number of failed sub-envs. The constants are read into locals first: then LLVM
    knows the outputs do not change them, and the loop vectorises.
    """
    w_v, delta, tol_p, tol_v = c[0], c[1], c[5], c[6]
    l0, l1, l2, l3, l4, l5 = limits[0], limits[1], limits[2], limits[3], limits[4], limits[5]
    n_failed = 0
    for i in range(m.shape[1]):
        e0, e1, e2 = m[0, i] - target[0, i], m[1, i] - target[1, i], m[2, i] - target[2, i]
        e3, e4, e5 = m[3, i], m[4, i], m[5, i]  # the target is at rest
        e[0, i], e[1, i], e[2, i], e[3, i], e[4, i], e[5, i] = e0, e1, e2, e3, e4, e5
        p2 = e0 * e0 + e1 * e1  # error_distance's sums, in its order
        p2 += e2 * e2
        v2 = e3 * e3 + e4 * e4
        v2 += e5 * e5
        p2 += v2 * w_v
        d = np.sqrt(p2)
        ok = (  # is_failure: NaN fails every comparison
            (d < np.inf) & (abs(m[0, i]) <= l0) & (abs(m[1, i]) <= l1) & (abs(m[2, i]) <= l2)
            & (abs(e3) <= l3) & (abs(e4) <= l4) & (abs(e5) <= l5)
        )  # fmt: skip
        dist[i] = d + delta
        failed[i] = not ok
        n_failed += not ok
        truncated[i] = (k[i] >= end) & ok
        success[i] = ok & (  # within_tolerance, and not failed
            (abs(e0) <= tol_p) & (abs(e1) <= tol_p) & (abs(e2) <= tol_p)
            & (abs(e3) <= tol_v) & (abs(e4) <= tol_v) & (abs(e5) <= tol_v)
        )  # fmt: skip
    return n_failed


@jit
def _reward_rows(  # pragma: no cover  (compiled)
    log_d: Any, phi_prev: Any, effort: Any, fresh: Any, failed: Any, c: Any, phi: Any, reward: Any
) -> None:
    """``Φ`` and the reward from ``log(D + δ)``: ``−penalty`` and the last ``Φ`` on failure, 0 when fresh."""
    beta, dt, penalty = c[2], c[3], c[4]
    for i in range(log_d.shape[0]):
        f = failed[i]
        p = phi_prev[i] if f else -log_d[i]
        phi[i] = p
        r = -penalty if f else p - phi_prev[i] - beta * effort[i] * dt
        reward[i] = 0.0 if fresh[i] else r


@jit
def _clock_rows(k: Any, steps: Any, phase: Any, dt: float, step: Any, time: Any, obs: Any) -> None:  # pragma: no cover
    """The info's plan step and time, the observation's time features (rows 12-14), at ``k`` (clipped to the tables)."""
    last = steps.shape[0] - 1
    for i in range(k.shape[0]):
        kk = min(max(k[i], 0), last)
        step[i] = steps[kk]
        time[i] = k[i] * dt
        obs[12, i], obs[13, i], obs[14, i] = phase[0, kk], phase[1, kk], phase[2, kk]


@jit
def _measured_rows(m: Any, obs: Any) -> None:  # pragma: no cover  (compiled)
    """The observation's rows 0-5: ``m`` ``(6, N)`` as float32."""
    for j in range(6):
        for i in range(m.shape[1]):
            obs[j, i] = m[j, i]


@jit
def _noisy_rows(m: Any, noise: Any, z: Any, measured: Any, obs: Any) -> None:  # pragma: no cover  (compiled)
    """``measured = m + noise · z`` ``(6, N)``, and as the observation's rows 0-5."""
    for j in range(6):
        for i in range(m.shape[1]):
            v = m[j, i] + noise[i] * z[j, i]
            measured[j, i] = v
            obs[j, i] = v


@jit
def _clip_columns(columns: Any, lo: Any, hi: Any, obs: Any) -> None:  # pragma: no cover  (compiled)
    """Clip the measured rows of the observation ``(15, N)`` in the sub-envs ``columns``.

    Over the indices, not a scan of a mask: a scan that tested every sub-env for the few that failed
    took 25 us a step at N = 4096, the indices (``np.flatnonzero``) 4 us.
    """
    for c in range(columns.shape[0]):
        i = columns[c]
        for j in range(6):
            obs[j, i] = _clipped(obs[j, i], lo[j], hi[j])


@jit
def _first_common(a: Any, b: Any) -> int:  # pragma: no cover  (compiled)
    """The first index where both boolean arrays hold, or -1."""
    for i in range(a.shape[0]):
        if a[i] & b[i]:
            return i
    return -1


def _observe_batch(
    p: EnvParams, s: EpisodeState, x: Any, k: Any, m: Any, effort: Any, z: Any, fresh: Any, sub_envs: Any, w: Any
) -> tuple[Any, EpisodeState, Any, Any, Any, dict[str, Any]]:
    """:func:`observe` of a batch, its loops compiled and numpy's ``log``.

    Several small loops called one after the other rather than one fused loop: each vectorises
    (one fused loop, or those loops called from one compiled function, ran 2-3x slower).
    """
    m = np.ascontiguousarray(stacked(m) if m is not x else x, dtype=np.float64)
    n = m.shape[1]
    c, limits, phase, steps, lo, hi = p.kernel_args
    e = np.empty((6, n))  # fresh: the info hands out its rows as (N, 3) views
    dist, phi, reward, time = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    failed, truncated, success = np.empty(n, dtype=bool), np.empty(n, dtype=bool), np.empty(n, dtype=bool)
    target = np.ascontiguousarray(s.target, dtype=np.float64)
    n_failed = _failure_rows(m, target, k, c, limits, p.end, e, dist, failed, truncated, success)
    if n_failed and fresh is not False and (first := _first_common(failed, fresh)) >= 0:
        which = first if sub_envs is None else int(sub_envs[first])
        raise ValueError(
            f"the scenario {s.scenario.name!r} put the start {m[:3, first].tolist()} of sub-env {which} outside "
            "the workspace"
        )
    np.log(dist, out=dist)  # numpy's, vectorised: the single env's potential takes it too
    if not isinstance(effort, np.ndarray):
        effort = np.full(n, effort, dtype=np.float64)
    _reward_rows(dist, s.phi, effort, _NO_FRESH(n) if fresh is False else fresh, failed, c, phi, reward)
    out = np.empty((n, OBS_SIZE), dtype=np.float32, order="F")  # the caller's: owns its data
    obs = out.T  # (15, N) rows, contiguous
    if s.obs_noise:
        measured = np.empty((6, n))
        noise = np.ascontiguousarray(np.broadcast_to(s.pert.obs_noise, (n,)), dtype=np.float64)
        _noisy_rows(m, noise, np.ascontiguousarray(z, dtype=np.float64), measured, obs)
    else:
        measured = m
        _measured_rows(m, obs)
    if s.dropout and w is not None:
        held = _dropped(s, measured, w, fresh)
        if held is not measured:
            measured = held
            obs[:6] = measured
    obs[6:12] = s.goal_obs
    step = np.empty(n, dtype=np.int64)
    _clock_rows(k, steps, phase, p.cfg.dt, step, time, obs)
    if s.obs_noise or n_failed:
        _clip_columns(np.arange(n) if s.obs_noise else np.flatnonzero(failed), lo, hi, obs)
    info = dict(zip(INFO_KEYS, (e[:3].T, e[3:].T, success, step, time)))
    state = EpisodeState(
        x=x, k=k, phi=phi, measurement=m, measured=measured, plant=s.plant, lag=s.lag, episode=s.episode
    )
    return out, state, reward, failed, truncated, info


@functools.lru_cache(maxsize=8)
def _NO_FRESH(n: int) -> NDArray[np.bool_]:
    """``n`` times False: no sub-env is fresh (writeable: a read-only array would be another compile)."""
    return np.zeros(n, dtype=bool)
