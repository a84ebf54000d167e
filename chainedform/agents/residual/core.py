"""Residual RL on top of a base controller: ``u = clip(u_base + g_k ⊙ s ⊙ a)``.

The base is one of :data:`~chainedform.agents.residual.bases.BASES`: the paper's expert
(``expert``), its sampled-data-aware variant (``expert-theta``), the re-planned expert (``replan``)
or time-varying LQR (``tvlqr``, theory §6). Each carries its own gate (the paper's expert: the step's
active input; ``tvlqr``: both inputs) and its own reference, which the residual sees. The
features, the gate and the reward are computed for all sub-envs at once (:class:`ResidualCore`), by
the single-env wrapper (one row) and by the vector-env wrappers (one row per sub-env) alike.

The rest of this docstring is about the paper's expert as the base.

The agent does not learn the motion, only a correction to the state-transition expert: its action
``a ∈ [−1, 1]²`` is scaled per input by ``s``, gated by the plan step (``g_k``, below) and added to
the expert's held input, then the env clips the sum to its action bounds. With ``a = 0`` the
wrapped env replays the expert's episode bit for bit, so a residual policy whose output layer
starts at zero starts *at* the expert.

Why a residual can beat the expert (theory §3, "known weakness"): the plan is made from the nominal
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
from chainedform.agents.policies.expert import expert_views
from chainedform.agents.residual.bases import GATES, check_base_system, get_base
from chainedform.controllers.planner import ACTIVE, INPUT_OF_STEP, N_STEPS
from chainedform.dynamics._kernels import jit_loop, kernels
from chainedform.envs.task import potential, reward_terms

__all__ = [
    "DEFAULT_SCALE_FRACTION",
    "ERROR_GAIN",
    "GATES",
    "REWARDS",
    "TRACKING_RATE",
    "augmented_space",
    "check_scale",
    "ResidualCore",
    "default_scale",
    "observation_layout",
    "tracking_rewards",
]

DEFAULT_SCALE_FRACTION = 0.1
"""Default ``s`` as a fraction of each input's half-range: 3 m/s², 3 rad/s² on Manipulator-v0
(bound 30), 2 on ChainedForm-v0 (bound 20): the size of a high-gain correction of the worst
start error of ``theta-error`` (module docstring)."""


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
"""``tracking``: ``Φ = −log(D_track + δ)`` shaping on the distance to the base's reference
(aligned with the terminal error at every time, since the reference ends at the target);
``env``: the env's own reward (distance to the target, which a discounted learner would
rather reduce early, off the plan)."""

HISTORY_LIMIT = 50
"""Most past samples a residual observation may carry (``history``)."""


# ---------------------------------------------------------------------------------------------- the layout
_ENV = (
    ["state[0]", "state[1]", "state[2]", "state[3]", "state[4]", "state[5]"]
    + ["target[0]", "target[1]", "target[2]", "nominal_start[0]", "nominal_start[1]", "nominal_start[2]"]
    + ["t/5T", "sin(wt)", "cos(wt)"]
)


def observation_layout(history: int = 0, env_size: int = len(_ENV)) -> list[str]:
    """Names of the entries of the residual observation, in order (37 entries, and 8 per past sample).

    The same for every base: ``xi_ref`` is the base's reference, ``u_base`` its input. ``env_size``:
    the env's own observation (15; an env with more, e.g. ``Arm3Link-v0``'s 21, has its extra
    entries named ``obs[i]``).
    """
    g = f"{ERROR_GAIN:g}"
    names = (
        _ENV[:env_size]
        + [f"obs[{i}]" for i in range(len(_ENV), env_size)]
        + [f"xi_ref[{i}]" for i in range(6)]
        + [f"{g}*(xi-xi_ref)[{i}]" for i in range(6)]
        + ["u_expert[0]/b", "u_expert[1]/b"]
        + [f"step=={i + 1}" for i in range(N_STEPS)]
        + ["tau/T"]
        + [f"{g}*e_active", f"{g}*de_active"]
    )
    for j in range(1, history + 1):
        names += [f"{g}*(xi-xi_ref)[{i}](k-{j})" for i in range(6)] + [f"u[{i}]/b(k-{j})" for i in range(2)]
    return names


OBS_SIZE = len(observation_layout())


def check_history(history: Any) -> int:
    """Validate ``history``: an integer in ``[0, HISTORY_LIMIT]``."""
    if not (isinstance(history, (int, np.integer)) and not isinstance(history, bool) and 0 <= history <= HISTORY_LIMIT):
        raise ValueError(f"history must be an integer in [0, {HISTORY_LIMIT}], got {plain(history)}")
    return int(history)


def default_scale(env: Any) -> NDArray[np.float64]:
    """``s = DEFAULT_SCALE_FRACTION × (high − low) / 2`` per input of ``env``'s (single) action space."""
    space = getattr(env, "single_action_space", None) or env.action_space
    assert isinstance(space, gym.spaces.Box)
    return DEFAULT_SCALE_FRACTION * (space.high.astype(np.float64) - space.low.astype(np.float64)) / 2


# ---------------------------------------------------------------------------------------------- the core
class _Reader:
    """Reads ``(k (N,), measured (N, 6), episode ids (N,))`` of a list of views at once.

    The views of one native vector env, in order, are read from its arrays; any other list (single
    envs of a ``DummyVecEnv``, ...) view by view.
    """

    def __init__(self, views: Sequence[Any]) -> None:
        self.views = list(views)
        vec = getattr(self.views[0], "vec", None)
        same = (
            vec is not None
            and len(self.views) == vec.num_envs
            and all(getattr(v, "vec", None) is vec and getattr(v, "i", -1) == i for i, v in enumerate(self.views))
        )
        self.vec = vec if same else None

    def __call__(self) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.int64]]:
        vec = self.vec
        if vec is not None:
            s = vec.episode_state
            return np.asarray(vec.sample_index), np.asarray(vec.measured_state), np.array(s.episode_id)
        k = np.array([v.sample_index for v in self.views], dtype=np.int64)
        m = np.array([v.measured_state for v in self.views], dtype=np.float64)
        ids = np.array([v.episode_id for v in self.views], dtype=np.int64)
        return k, m, ids


class ResidualCore:
    """What the residual adds, for ``N`` sub-envs at once: the base's input, the features, the gate, ``D``.

    One row per view of ``env`` (a single env: one row). At each :meth:`observe` the base
    controllers of the sub-envs that started an episode are rebuilt (the base's own policy), and
    the features of every row are computed by array arithmetic; :meth:`action` turns the residuals
    into inputs.

    Args:
        env: the env the base acts on (a chainedform env, a native or sync vector env, an SB3 ``VecEnv``).
        base: a name of :data:`~chainedform.agents.residual.bases.BASES`.
        gate: one of :data:`GATES` (None: the base's).
        scale: ``s`` ``(2,)``.
        history: past samples in the observation (their tracking errors and applied inputs).
    """

    def __init__(self, env: Any, base: str, gate: str | None, scale: NDArray[np.float64], history: int = 0) -> None:
        self.base = get_base(base)
        self.gate = self.base.gate if gate is None else gate
        if self.gate not in GATES:
            raise ValueError(f"gate must be one of {', '.join(GATES)}, got {plain(gate)}")
        self.history = check_history(history)
        check_base_system(self.base, expert_views(env)[0].system, getattr(getattr(env, "spec", None), "id", None))
        self.policy = self.base.policy(env)
        views = self.policy.views
        self.read = _Reader(views)
        v0 = views[0]
        self.cfg, self.system, self.params = v0.cfg, v0.system, v0.params
        self.n = n = len(views)
        self.K = K = int(self.cfg.n_samples)
        self.npp = K // N_STEPS
        self.scale = np.asarray(scale, dtype=np.float64)
        self.lo, self.hi = np.array(self.cfg.action_low, dtype=np.float64), np.array(self.cfg.action_high)
        self.half = (self.hi - self.lo) / 2
        self.rows = np.arange(n)
        self.controllers: list[Any] = [None] * n
        self.episodes = np.full(n, -2, dtype=np.int64)
        self.ref = np.zeros((n, K + 1, 6))
        self.u = np.zeros((n, 2))  # the base's input at the current sample
        self.g = np.ones((n, 2))  # the gate at the current sample
        self.d = np.zeros(n)  # the tracking distance at the current sample
        self.e = np.zeros((n, 6))  # the tracking error at the current sample
        self.applied = np.zeros((n, 2))  # the last input sent (before the env's clipping)
        self.k = np.zeros(n, dtype=np.int64)  # the sample of every row at the last observe
        self.past = np.zeros((n, self.history, 8))  # (ERROR_GAIN e, u / b) of the last samples, newest first
        self.estimate = np.zeros((n, 6))  # the estimate x̂ of every row (a base with an observer or a Kalman filter)
        self.cov = np.zeros((n, 6, 6))  # the Kalman filter's covariance of x̂ (a base with one)
        self._law: Any = None  # the controllers' compiled law, their tables and constants (_tabulate)
        self._tables: NDArray[np.float64] | None = None
        self._law_constants = np.zeros(0)
        self._schedule(K)

    def _schedule(self, K: int) -> None:
        """What depends on the sample ``k`` alone, for ``k = 0..K`` (``K``: after ``5T``), looked up per row.

        The plan step one-hot, the phase ``τ/T`` in the step, the active coordinate, whether the
        motion is live, and the gate.
        """
        k = np.arange(K + 1)
        live = k < K
        step = np.where(live, np.minimum(k // self.npp, N_STEPS - 1), 0)
        self._onehot = np.zeros((K + 1, N_STEPS))
        self._onehot[k[live], step[live]] = 1.0
        self._phase = np.where(live, (k % self.npp) / self.npp, 0.0)
        self._i_act = np.asarray(ACTIVE)[step]
        self._live = live.astype(np.float64)
        if self.gate == "active":
            self._gate = np.zeros((K + 1, 2))
            self._gate[k[live], np.asarray(INPUT_OF_STEP)[step[live]]] = 1.0
        else:
            self._gate = np.ones((K + 1, 2))

    @property
    def size(self) -> int:
        """Entries the core adds to the env's observation."""
        return OBS_SIZE - 15 + 8 * self.history

    def _refresh(self, ids: NDArray[np.int64]) -> NDArray[np.intp]:
        """Rebuild the controllers of the rows whose episode changed; return those rows."""
        new = np.flatnonzero(ids != self.episodes)
        if len(new):
            for i, c in zip(new.tolist(), self.policy.controllers(new.tolist()), strict=True):
                self.controllers[i] = c
                self.ref[i] = self.base.reference(c, self.system, self.params)
            self._tabulate(new)
        self.episodes[new] = ids[new]
        return new

    def _tabulate(self, new: NDArray[np.intp]) -> None:
        """Keep the new rows' law tables for the base's compiled law (its controllers' ``rows_law``).

        The compiled law runs when every row's controller is of one class that has one, with the same
        constants (gains, bounds); otherwise, or on the numpy path, each row's ``input_at``.
        """
        first = self.controllers[0]
        law = None if self.base.stateful else getattr(type(first), "rows_law", None)
        if law is None or any(type(c) is not type(first) for c in self.controllers):
            self._law = None
            return
        constants = first.law_constants
        if self._law is None or not np.array_equal(constants, self._law_constants):
            new = self.rows  # a new law: every row's table
        for i in new.tolist():
            c = self.controllers[i]
            if not np.array_equal(c.law_constants, constants):
                self._law = None
                return
            table = c.law_table
            if self._tables is None or self._tables.shape[1:] != table.shape:
                self._tables = np.empty((self.n, *table.shape))
            self._tables[i] = table
        self._law, self._law_constants = law, constants

    def base_inputs(self, k: NDArray[np.int64], m: NDArray[np.float64], rows: NDArray[np.intp]) -> NDArray[np.float64]:
        """The base's inputs ``(n, 2)`` of ``rows`` at samples ``k`` and measured states ``m``.

        The controllers' compiled law over the rows where there is one (see :meth:`_tabulate`), the same
        numbers as each row's ``input_at``, which runs otherwise. A stateful base's policy is asked once per
        sample (:meth:`observe`): its inputs of that sample.
        """
        n = len(rows)
        if self.base.stateful:
            return self.u[rows]
        if self._law is not None and self._tables is not None and kernels() == "numba":
            u = np.empty((n, 2))
            tables = self._tables if rows is self.rows else self._tables[rows]
            self._law(tables, k, m, self._law_constants, u)
            return u
        mm, kl = m.tolist(), k.tolist()
        return np.array(
            [self.controllers[i].input_at(kl[j], mm[j]) for j, i in enumerate(rows.tolist())], dtype=np.float64
        ).reshape(n, 2)

    def features(
        self,
        k: NDArray[np.int64],
        m: NDArray[np.float64],
        rows: NDArray[np.intp] | None = None,
        u: NDArray[np.float64] | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(extra (n, 22), base input (n, 2), D (n,), gate (n, 2), e (n, 6))`` of ``rows``.

        At samples ``k`` ``(n,)`` and measured states ``m`` ``(n, 6)``, with the rows' current controllers
        and references (no re-planning) and the base's inputs ``u`` (None: :meth:`base_inputs`); the
        history is not included. One pass over the rows (:func:`_features_rows`).
        """
        rows = self.rows if rows is None else rows
        n = len(rows)
        kk = np.minimum(k, self.K)  # the schedule's row K is every sample after 5T
        e = np.empty((n, 6))
        for j, c in enumerate(self.system.chained_components(*m.T, self.params)):
            e[:, j] = c  # ξ, a column at a time
        if u is None:
            u = self.base_inputs(k, m, rows)
        extra, d, g = np.empty((n, 22)), np.empty(n), np.empty((n, 2))
        kernel = _features_rows if kernels() == "numba" else getattr(_features_rows, "py_func", _features_rows)
        kernel(
            e,
            self.ref[rows, kk],
            u,
            kk,
            self.half,
            self._onehot,
            self._phase,
            self._i_act,
            self._live,
            self._gate,
            float(self.cfg.velocity_weight),
            extra,
            d,
            g,
        )
        return extra, u, d, g, e

    def observe(self) -> NDArray[np.float32]:
        """Re-plan the sub-envs that started an episode, then the extra features of every row ``(N, size)``.

        Keeps the base's input, the gate, ``D`` and the history for the next step.
        """
        k, m, ids = self.read()
        self.k = k  # the sample of every row now (what the next step's terminal features continue from)
        new = self._refresh(ids)
        if self.base.estimates:  # the base's view of the state: its estimator's estimate
            measured, (m, cov) = m, self._observed(self.rows, m)
            m[new] = measured[new]  # a new episode's estimate starts at its measurement
            self.estimate = m
            if cov is not None:
                cov[new] = np.eye(6)  # ... with the measurement's (unit) noise
                self.cov = cov
        if self.history:
            past = self.past
            past[:, 1:] = past[:, :-1].copy()
            past[:, 0, :6] = ERROR_GAIN * self.e
            past[:, 0, 6:] = self.applied / self.half
            past[new] = 0.0
        # a stateful base's policy advances with the inputs it was told were sent (action), at every sample
        u = self.policy.inputs(self.rows, m) if self.base.stateful else None
        extra, self.u, self.d, self.g, self.e = self.features(k, m, u=u)
        if self.history:
            extra = np.concatenate([extra, self.past.reshape(self.n, -1)], axis=1)
        return extra.astype(np.float32)

    def reset(self) -> NDArray[np.float32]:
        """The env was reset (every row starts an episode): no input applied yet, then :meth:`observe`.

        The applied inputs are a new array: the last step's infos hold rows of the old one.
        """
        self.applied = np.zeros((self.n, 2))
        return self.observe()

    def terminal_features(
        self, rows: NDArray[np.intp], k: NDArray[np.int64], m: NDArray[np.float64]
    ) -> tuple[NDArray[np.float32], NDArray[np.float64]]:
        """Features and ``D`` of ended episodes' last observations (before :meth:`observe` re-plans them)."""
        if self.base.estimates:
            m = self._observed(rows, m)[0]
        u = None
        if self.base.stateful:  # its policy acts at an episode's samples, and this last one has none: 0 after 5T
            u = np.where((k >= self.K)[:, None], 0.0, self.u[rows])
        extra, _, d, _, e = self.features(k, m, rows, u)
        if self.history:
            past = np.concatenate(
                [
                    np.concatenate([ERROR_GAIN * self.e[rows], self.applied[rows] / self.half], axis=1)[:, None],
                    self.past[rows, :-1],
                ],
                axis=1,
            )
            extra = np.concatenate([extra, past.reshape(len(rows), -1)], axis=1)
        return extra.astype(np.float32), d

    def _observed(
        self, rows: NDArray[np.intp], m: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
        """The estimator's next estimates of ``rows`` (and the Kalman filter's covariances, else None).

        From their measured states ``m`` and the inputs applied; the same update functions as the
        bases' policies (:func:`~chainedform.controllers.estimators.observer_update`, ``kalman_step``).
        """
        from chainedform.controllers.estimators import kalman_step, observer_update

        applied = np.clip(self.applied[rows], self.lo, self.hi)  # what the env applied
        estimate, dt = self.estimate[rows], self.cfg.dt
        if self.base.kalman is None:
            assert self.base.observer is not None  # a base estimates with one of the two
            return observer_update(self.system, estimate, applied, m, float(self.base.observer), dt), None
        return kalman_step(self.system, estimate, applied, self.cov[rows], m, float(self.base.kalman), dt)

    def action(self, a: Any) -> NDArray[np.float64]:
        """``u_base + g ⊙ s ⊙ clip(a, −1, 1)`` for every row ``(N, 2)`` (kept as :attr:`applied`)."""
        a = np.clip(np.asarray(a, dtype=np.float64).reshape(self.n, 2), -1.0, 1.0)
        self.applied = self.u + self.g * self.scale * a
        if self.base.stateful:
            self.policy.sent(self.rows, self.applied)
        return self.applied

    def rewards(
        self, d_prev: NDArray[np.float64], d: NDArray[np.float64], u: NDArray[np.float64], failed: NDArray[np.bool_]
    ) -> NDArray[np.float64]:
        """The tracking reward of every row (:func:`tracking_rewards` with this env's task)."""
        if kernels() == "numba":  # the same arithmetic, one compiled pass over the rows
            cfg, r = self.cfg, np.empty(len(d))
            _rewards_rows(
                d_prev,
                d,
                u,
                np.asarray(failed, dtype=np.bool_),
                self.lo,
                self.hi,
                float(cfg.error_floor),
                float(cfg.effort_weight),
                float(cfg.dt),
                float(cfg.failure_penalty),
                r,
            )
            return r
        return tracking_rewards(self.cfg, d_prev, d, u, failed)


@jit_loop
def _features_rows(
    e: Any,
    ref: Any,
    u: Any,
    kk: Any,
    half: Any,
    onehot: Any,
    phase: Any,
    i_act: Any,
    live: Any,
    gate: Any,
    velocity_weight: float,
    extra: Any,
    d: Any,
    g: Any,
) -> None:  # pragma: no cover
    """The residual's features of every row, one loop over the rows (numba; plain Python on the numpy path).

    With ``e = ξ − ξ_ref`` (``ref`` the rows' reference at their samples ``kk``), ``b`` the action's
    half-range and ``i`` the step's active coordinate: ``extra = [ξ_ref, G e, u / b, onehot(step), τ/T,
    G e_i live, G ė_i live]`` (``G`` = :data:`ERROR_GAIN`; ``live`` 0 after ``5T``), the tracking distance
    ``D = sqrt(|e|² + w_v |ė + λ e|²)`` (:data:`TRACKING_RATE`, :func:`~chainedform.envs.task.error_distance`)
    and the gate ``g``. ``e`` holds ξ on entry and ``ξ − ξ_ref`` on exit; ``extra`` ``(n, 22)``, ``d``
    ``(n,)`` and ``g`` ``(n, 2)`` are written.
    """
    for r in range(e.shape[0]):
        k = kk[r]
        for j in range(6):
            ej = e[r, j] - ref[r, j]
            e[r, j] = ej
            extra[r, j] = ref[r, j]
            extra[r, 6 + j] = ERROR_GAIN * ej
        extra[r, 12] = u[r, 0] / half[0]
        extra[r, 13] = u[r, 1] / half[1]
        for j in range(5):
            extra[r, 14 + j] = onehot[k, j]
        extra[r, 19] = phase[k]
        i = i_act[k]
        extra[r, 20] = ERROR_GAIN * (e[r, i] * live[k])
        extra[r, 21] = ERROR_GAIN * (e[r, 3 + i] * live[k])
        s0 = e[r, 3] + TRACKING_RATE * e[r, 0]
        s1 = e[r, 4] + TRACKING_RATE * e[r, 1]
        s2 = e[r, 5] + TRACKING_RATE * e[r, 2]
        d[r] = np.sqrt(
            (e[r, 0] * e[r, 0] + e[r, 1] * e[r, 1] + e[r, 2] * e[r, 2])
            + velocity_weight * (s0 * s0 + s1 * s1 + s2 * s2)
        )
        g[r, 0] = gate[k, 0]
        g[r, 1] = gate[k, 1]


@jit_loop
def _rewards_rows(
    d_prev: Any,
    d: Any,
    u: Any,
    failed: Any,
    lo: Any,
    hi: Any,
    delta: float,
    beta: float,
    dt: float,
    penalty: float,
    r: Any,
) -> None:  # pragma: no cover  (compiled)
    """:func:`tracking_rewards`' arithmetic as one loop over the rows into ``r`` (numba; numpy is the reference)."""
    for i in range(d.shape[0]):
        u0 = min(max(u[i, 0], lo[0]), hi[0])  # np.clip
        u1 = min(max(u[i, 1], lo[1]), hi[1])
        effort = u0 * u0 + u1 * u1
        phi, phi_prev = -math.log(d[i] + delta), -math.log(d_prev[i] + delta)  # potential
        value = phi - phi_prev - beta * effort * dt  # reward_terms
        r[i] = -penalty if failed[i] or not abs(d[i]) < math.inf else value


def tracking_rewards(
    cfg: Any, d_prev: NDArray[np.float64], d: NDArray[np.float64], u: NDArray[np.float64], failed: NDArray[np.bool_]
) -> NDArray[np.float64]:
    """The task's shaped reward (:func:`~chainedform.envs.task.reward_terms`) on the tracking distance.

    ``Φ(D) − Φ(D_prev) − β |clip(u)|² dt = log(D_prev + δ) − log(D + δ) − β |clip(u)|² dt`` per row,
    or ``−failure_penalty`` on a failure.
    """
    uc = np.clip(u, cfg.action_low, cfg.action_high)
    with np.errstate(invalid="ignore"):
        r = reward_terms(potential(d, cfg), potential(d_prev, cfg), np.einsum("ij,ij->i", uc, uc), cfg)
    r[np.asarray(failed) | ~np.isfinite(d)] = -float(cfg.failure_penalty)
    return r


def augmented_space(space: gym.Space[Any], extra: int = OBS_SIZE - 15) -> gym.spaces.Box[np.float32]:
    """The residual observation space: ``space`` (the env's 15 entries) and ``extra`` unbounded features."""
    assert isinstance(space, gym.spaces.Box)
    big = np.full(extra, np.inf, dtype=np.float32)
    return gym.spaces.Box(np.concatenate([space.low, -big]), np.concatenate([space.high, big]), dtype=np.float32)


def check_scale(scale: float | Sequence[float] | None, default: NDArray[np.float64]) -> NDArray[np.float64]:
    """Validate ``scale``: None (``default``), a number or a pair, all finite and > 0."""
    if scale is None:
        return default.copy()
    try:
        s = (
            np.array(np.broadcast_to(np.asarray(scale, dtype=np.float64), (2,)))
            if np.ndim(scale) == 0
            else (np.asarray(scale, dtype=np.float64))
        )
    except (TypeError, ValueError):
        s = np.full(1, np.nan)
    if s.shape != (2,) or not np.all(np.isfinite(s)) or not np.all(s > 0):
        raise ValueError(f"scale must be a number or a pair of numbers, finite and > 0, got {plain(scale)}")
    return s
