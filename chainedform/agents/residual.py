"""Residual RL on top of the paper's expert: ``u = u_expert + g_k ⊙ s ⊙ a``.

The agent does not learn the motion, only a correction to the state-transition expert: its action
``a ∈ [−1, 1]²`` is scaled per input by ``s``, gated by the plan step (``g_k``, below) and added to
the expert's held input, then the env clips the sum to its action bounds. With ``a = 0`` the
wrapped env replays the expert's episode bit for bit, so a residual policy whose output layer
starts at zero starts *at* the expert.

Why a residual can beat the expert (SPEC §3, "known weakness"): the plan is made from the nominal
start, and each step corrects only its active coordinate with ``k_p = k_d = 1``. On
``theta-error`` the arm starts with ξ2 = tan θ off the plan by up to ≈0.19; the PD of step 1
leaves most of it (``ë + ė + e = 0`` decays by only ≈e^{−1/2} in one period) and that error
then scales the ξ3 displacement of step 2 and drifts while ξ2 is inactive. A correction that
drives the tracking error of the active coordinate to zero within a fraction of a period needs
at most 3.0 rad/s² on α2 (step 1, ε = +30 %) and 1.1 m/s² on α1 (step 4): that is the
difference between the paper's PD (``k_p = k_d = 1``) and one of ``k_p = 25, k_d = 10``, which
ends within 5e-3 over the whole ε range. It acts only on the input of the active coordinate of
each step; a correction on the other input (α1 in steps 1, 3, 5 moves the arm along the link)
is what the plan's structure rules out, and exploring it costs far more terminal error than it
can buy. Hence the gate ``g_k`` (``gate="active"``: the active input of step k only; after
``5T`` nothing) and the default scale ``s`` = a tenth of the action bound (3 on Manipulator-v0).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from chainedform._validation import plain
from chainedform.controllers.planner import _INPUT_OF_STEP, ACTIVE, N_STEPS

__all__ = [
    "DEFAULT_SCALE_FRACTION",
    "ERROR_GAIN",
    "TRACKING_RATE",
    "GATES",
    "REWARDS",
    "ResidualWrapper",
    "default_scale",
    "observation_layout",
]

DEFAULT_SCALE_FRACTION = 0.1
"""Default ``s`` as a fraction of each input's half-range: 3 m/s², 3 rad/s² on Manipulator-v0
(bound 30), 2 on ChainedForm-v0 (bound 20): the size of a high-gain correction of the worst
start error of ``theta-error`` (module docstring)."""

GATES = ("active", "none")
"""``active``: the residual acts on the input of the step's active coordinate only (u2 in steps
1, 3, 5; u1 in steps 2, 4; nothing after ``5T``); ``none``: on both inputs at all times."""

TRACKING_RATE = 5.0
"""``λ`` [1/s] of the tracking distance ``D = sqrt(|e|² + w_v |ė + λ e|²)`` (e = ξ − ξ_ref).

Not ``|e|² + w_v |ė|²``: under that one the greedy correction kills the velocity error first,
which fights the expert's pull on the position (an agent learns ``a ∝ +e``). Along
``σ = ė + λ e`` the greedy correction is the PD ``ë = −(ė + λ e)·gain`` that drives ``σ``, then
``e``, to zero at the rate λ (a critically damped ``k_p = λ², k_d = 2λ`` for λ = 5: the high-gain
correction of the module docstring). ``D`` is zero iff ``e = ė = 0``, so the return still
telescopes to the terminal error."""

ERROR_GAIN = 10.0
"""The tracking error enters the observation multiplied by this, so that the errors that matter
(1e-3 … 0.2) are not lost against O(1) features."""

REWARDS = ("tracking", "env")
"""``tracking``: ``Φ = −log(D_track + δ)`` shaping on the distance to the expert's reference
(aligned with the terminal error at every time, since the reference ends at the target);
``env``: the env's own reward (distance to the target, which a discounted learner would
rather reduce early, off the plan)."""

_BASE = (
    ["state[0]", "state[1]", "state[2]", "state[3]", "state[4]", "state[5]"]
    + ["target[0]", "target[1]", "target[2]", "nominal_start[0]", "nominal_start[1]", "nominal_start[2]"]
    + ["t/5T", "sin(wt)", "cos(wt)"]
)


def observation_layout() -> list[str]:
    """Names of the entries of the residual observation, in order (37 entries)."""
    return (
        _BASE
        + [f"xi_ref[{i}]" for i in range(6)]
        + [f"{ERROR_GAIN:g}*(xi-xi_ref)[{i}]" for i in range(6)]
        + ["u_expert[0]/b", "u_expert[1]/b"]
        + [f"step=={i + 1}" for i in range(N_STEPS)]
        + ["tau/T"]
        + [f"{ERROR_GAIN:g}*e_active", f"{ERROR_GAIN:g}*de_active"]
    )


OBS_SIZE = len(observation_layout())


def default_scale(env: gym.Env[Any, Any]) -> NDArray[np.float64]:
    """``s = DEFAULT_SCALE_FRACTION × (high − low) / 2`` per input of ``env``'s action space."""
    space = env.action_space
    assert isinstance(space, gym.spaces.Box)
    return DEFAULT_SCALE_FRACTION * (space.high.astype(np.float64) - space.low.astype(np.float64)) / 2


class _ResidualCore:
    """What the residual adds for one (sub-)env.

    The expert of the episode, its reference, the features and the tracking distance.
    """

    def __init__(self, view: Any, env: Any, theta_aware: bool, gate: str, scale: NDArray[np.float64]) -> None:
        self.view = view  # sample_index, measured_state, episode_id, make_expert
        self.cfg = env.cfg  # the task config of the (single) env: bounds, reward constants
        self.theta_aware = theta_aware
        self.gated = gate == "active"
        self.scale = scale
        self.u = np.zeros(2)  # the expert's input at the current sample
        self.g = np.ones(2)  # the gate at the current sample
        self.d = 0.0  # the tracking distance at the current sample
        self.half = (np.array(env.cfg.action_high) - np.array(env.cfg.action_low)) / 2
        self.system, self.params = env.system, env.params
        self.expert: Any = None
        self.episode = -2

    def replan(self) -> None:
        """Re-plan if the view started a new episode."""
        if self.view.episode_id != self.episode:
            self.expert = self.view.make_expert(self.theta_aware)
            self.episode = self.view.episode_id
            self.ref = self.expert.reference_xi  # (K + 1, 6), ξ
            self.step_of = self.expert.plan_steps
            self.npp = (len(self.ref) - 1) // N_STEPS

    def xi(self, m: Sequence[float]) -> tuple[float, ...]:
        return tuple(self.system.chained_components(*m[:6], self.params))

    def observe(self) -> NDArray[np.float32]:
        """Re-plan if needed, then the 22 extra features of the view's current sample.

        Keeps the expert's input, the gate and the tracking distance for the next step.
        """
        self.replan()
        k = self.view.sample_index
        extra, self.u, self.d = self.features(k, self.view.measured_state)
        if self.gated:
            self.g = self.gate(k)
        return extra.astype(np.float32)

    def action(self, a: Any) -> NDArray[np.float64]:
        """``u_expert + g ⊙ s ⊙ clip(a, −1, 1)`` for the current sample."""
        a = np.clip(np.asarray(a, dtype=np.float64).reshape(2), -1.0, 1.0)
        return self.u + self.g * self.scale * a  # type: ignore[no-any-return]

    def gate(self, k: int) -> NDArray[np.float64]:
        """``g_k``: 1 on the input of step k's active coordinate, 0 elsewhere (all 0 after ``5T``)."""
        g = np.zeros(2)
        if k < len(self.step_of):
            g[_INPUT_OF_STEP[int(self.step_of[k]) - 1]] = 1.0
        return g

    def features(self, k: int, m: Sequence[float]) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
        """``(extra observation (22,), expert input (2,), tracking distance)`` at sample ``k``."""
        K = len(self.step_of)
        kk = min(k, K)
        ref = self.ref[kk]
        e = np.subtract(self.xi(m), ref)
        u = np.array(self.expert.input_at(k, m), dtype=np.float64)
        onehot = np.zeros(N_STEPS)
        active = np.zeros(2)  # the tracking error of the step's active coordinate (what its PD acts on)
        if k < K:
            step = int(self.step_of[k])
            onehot[step - 1] = 1.0
            i = ACTIVE[step - 1]
            active[:] = e[i], e[3 + i]
        phase = (k % self.npp) / self.npp if k < K else 0.0
        extra = np.concatenate([ref, ERROR_GAIN * e, u / self.half, onehot, [phase], ERROR_GAIN * active])
        sigma = e[3:] + TRACKING_RATE * e[:3]
        d = math.sqrt(float(e[:3] @ e[:3]) + self.cfg.velocity_weight * float(sigma @ sigma))
        return extra, u, d


class ResidualWrapper(
    gym.Wrapper[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32], NDArray[np.float32]],
    gym.utils.RecordConstructorArgs,
):
    """A chainedform env whose action is a correction to the expert's.

    The law::

        u = clip(u_expert(k, x_k) + g_k ⊙ s ⊙ a, low, high),   a ∈ [−1, 1]²

    ``u_expert`` is the paper's sampled-data expert (or the θ-aware variant), planned at every
    reset from the nominal start, reading the measured state in full precision; ``g_k`` is the
    gate (see :data:`GATES`).

    Observation (``Box((37,), float32)``, see :func:`observation_layout`): the env's 15 entries;
    the expert's reference ``ξ_ref[k]`` (6, the sampled plan in ξ coordinates — equal to the
    state on ChainedForm-v0); the tracking error ``ERROR_GAIN · (ξ − ξ_ref[k])`` (6); the expert's
    input divided by the action half-range (2); the plan step, one-hot (5, all zero after
    ``5T``); the phase ``τ/T`` in the step (1); the tracking error of the step's active
    coordinate and of its velocity, times ``ERROR_GAIN`` (2, zero after ``5T``): what the step's
    PD acts on, so that a high-gain correction is linear in two entries.

    Reward (``reward="tracking"``, the default): with ``D = sqrt(|e|² + w_v |ė + λ e|²)`` of the
    tracking error ``e = ξ − ξ_ref`` (λ = :data:`TRACKING_RATE`),
    ``r = log(D_k + δ) − log(D_{k+1} + δ) − β |u|² dt`` (the env's ``δ``,
    ``β``, ``w_v``, failure penalty). After ``5T`` the reference is the target at rest, so the
    undiscounted return is the log of the terminal error, as with the env's reward. ``"env"``
    passes the env's reward through. ``info`` gains ``expert_action``, ``applied_action``
    (before the env's clipping) and ``env_reward`` (the env's own reward).

    Args:
        env: a chainedform env (``ChainedForm-v0`` or ``Manipulator-v0``, wrapped or not).
        scale: ``s``, a number or one per input, > 0 (default :func:`default_scale`).
        theta_aware: on the manipulator, correct the θ-aware expert instead of the paper's law.
        reward: one of :data:`REWARDS`.
        gate: one of :data:`GATES`.
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        scale: float | Sequence[float] | None = None,
        theta_aware: bool = False,
        reward: str = "tracking",
        gate: str = "active",
    ) -> None:
        # recorded in env.spec, so that gym.make(env.spec) (and Gymnasium's check_env) rebuilds the wrapper
        gym.utils.RecordConstructorArgs.__init__(self, scale=scale, theta_aware=theta_aware, reward=reward, gate=gate)
        gym.Wrapper.__init__(self, env)
        base = env.unwrapped
        inner: Any = env
        while isinstance(inner, gym.Wrapper):
            if isinstance(inner, ResidualWrapper):
                raise ValueError("ResidualWrapper: env is residual-wrapped already; wrap the plain env once")
            inner = inner.env
        if not hasattr(base, "make_expert"):
            raise ValueError(f"ResidualWrapper needs a chainedform env, got {type(base).__name__}")
        if reward not in REWARDS:
            raise ValueError(f"reward must be one of {', '.join(REWARDS)}, got {reward!r}")
        if gate not in GATES:
            raise ValueError(f"gate must be one of {', '.join(GATES)}, got {gate!r}")
        self.gate = gate
        self.scale = check_scale(scale, default_scale(env))
        self.theta_aware = bool(theta_aware)
        self.reward_mode = reward
        self._core = _ResidualCore(base, base, self.theta_aware, gate, self.scale)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.observation_space = augmented_space(env.observation_space)

    def reset(self, **kwargs: Any) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Reset the env and re-plan the expert."""
        obs, info = self.env.reset(**kwargs)
        return np.concatenate([obs, self._core.observe()]), info

    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        """Apply ``u_expert + g ⊙ s ⊙ clip(action, −1, 1)``; see the class docstring."""
        core = self._core
        a = np.asarray(action)
        if a.size != 2 or not np.issubdtype(a.dtype, np.number):
            raise ValueError(f"ResidualWrapper.step: action must be 2 numbers (the residual), got shape {a.shape} "
                             f"of {a.dtype}")
        u_expert, d_prev = core.u, core.d
        u = core.action(action)
        obs, reward, terminated, truncated, info = self.env.step(u)
        reward_env = float(reward)
        out = np.concatenate([obs, core.observe()])
        if self.reward_mode == "tracking":
            reward = tracking_reward(core.cfg, d_prev, core.d, u, terminated)
        info["env_reward"] = reward_env
        info["expert_action"] = u_expert
        info["applied_action"] = u
        return out, float(reward), terminated, truncated, info


def tracking_reward(cfg: Any, d_prev: float, d: float, u: NDArray[np.float64], failed: bool) -> float:
    """``log(D_prev + δ) − log(D + δ) − β |u|² dt``, or ``−failure_penalty`` on a failure."""
    if failed or not math.isfinite(d):
        return -float(cfg.failure_penalty)
    lo, hi = cfg.action_low, cfg.action_high
    u1 = min(max(float(u[0]), lo[0]), hi[0])
    u2 = min(max(float(u[1]), lo[1]), hi[1])
    delta = cfg.error_floor
    return math.log(d_prev + delta) - math.log(d + delta) - cfg.effort_weight * (u1 * u1 + u2 * u2) * cfg.dt


def augmented_space(space: gym.Space[Any]) -> gym.spaces.Box:
    """The residual observation space: ``space`` (the env's 15 entries) and the 20 features."""
    assert isinstance(space, gym.spaces.Box)
    n = OBS_SIZE - len(_BASE)  # the features, after however many entries the env has (15; 21 on Arm3Link-v0)
    big = np.full(n, np.inf, dtype=np.float32)
    return gym.spaces.Box(np.concatenate([space.low, -big]), np.concatenate([space.high, big]), dtype=np.float32)


def check_scale(scale: float | Sequence[float] | None, default: NDArray[np.float64]) -> NDArray[np.float64]:
    """Validate ``scale``: None (``default``), a number or a pair, all finite and > 0."""
    if scale is None:
        return default.copy()
    try:
        s = np.array(np.broadcast_to(np.asarray(scale, dtype=np.float64), (2,))) if np.ndim(scale) == 0 else (
            np.asarray(scale, dtype=np.float64)
        )
    except (TypeError, ValueError):
        s = np.full(1, np.nan)
    if s.shape != (2,) or not np.all(np.isfinite(s)) or not np.all(s > 0):
        raise ValueError(f"scale must be a number or a pair of numbers, finite and > 0, got {plain(scale)}")
    return s
