"""TV-LQR on the true plant (``tvlqr-oracle``) and on the identified one (``tvlqr-adaptive``), theory §8.

Both build ``tvlqr`` in the plant's true coordinates and send the compensated input:

    x = to_true(m_k),   β_k = ū_k − G_k (x − x̄_k),   u_k = clip(compensate(β_k, x, plant))

``x̄, ū, G`` the plan and the TV-LQR of theory §6 on the nominal model from the true start to the true
goal (the measured start and the goal mapped through the plant's known offset), ``compensate`` the
system's (:attr:`~chainedform.systems.System.compensate`: gains divided out, the centripetal and the
known friction terms cancelled). The goal is the target moved by the miss that the closed loop on the
controller's plant predicts (:func:`model_ends`, the env's transition without noise): what the input
cannot reach (the friction across the link, a dead zone) is aimed past. With a known delay the plan is
that many samples shorter and the law acts on the state predicted through the inputs in flight
(:class:`CompensatedTVLQR`). On the nominal plant this is ``tvlqr`` itself, input for input.

* :class:`OracleTVLQRPolicy` (``tvlqr-oracle``) is given the episode's drawn perturbation (the
  plant's true parameters, a drift's ``ρ(t)`` at each sample, a delay, a dead zone): the upper bound
  of model-based control on these errors. A dropout and the noise it knows too but has no use for.
* :class:`AdaptiveTVLQRPolicy` (``tvlqr-adaptive``) identifies the parameters online by recursive
  least squares (:mod:`chainedform.controllers.identification`) and, at each plan-step boundary
  ``k = jT/dt``, re-plans with the identified plant when it predicts the measured transitions better
  than the nominal model (by the identifier's ``margin``), re-linearising the TV-LQR about the new
  plan (the plan of the whole episode from the measured start, aimed from the current sample and
  state, followed from the current sample).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from chainedform.agents.policies.baselines import ObservedTVLQRPolicy, TVLQRPolicy, measured_start
from chainedform.agents.policies.chosen import chosen_setting
from chainedform.controllers.identification import N_PARAMS, Identifier, RLSSettings, check_rls_settings
from chainedform.controllers.tvlqr import TVLQR, held_input_model, tvlqr_for
from chainedform.envs.task import plan_step_at
from chainedform.envs.transition import actuate, advance, carried, dead_zoned, drifted, exact_step, start_episode
from chainedform.scenarios import Perturbation
from chainedform.types import SampledController

__all__ = ["ADAPTIVE_SETTINGS", "AdaptiveTVLQRPolicy", "CompensatedTVLQR", "OracleTVLQRPolicy", "compensated_tvlqrs"]

ADAPTIVE_SETTINGS = ("forgetting", "noise", "prior", "margin", "drift_margin")
"""``tvlqr-adaptive``'s settings (:class:`~chainedform.controllers.identification.RLSSettings`)."""

REPLAN_GAIN = 1.1
"""A plan is rebuilt only on an estimate that fits the past samples this much better than the estimate the
current plan was built on: a static plant's estimate, settled, rebuilds nothing (half the re-plans on
``mismatch``), a drifting plant's still does."""


@dataclass(frozen=True, eq=False)
class CompensatedTVLQR:
    """``u_k = clip(compensate(ū_k − G_k (x − x̄_k), x, plant_k))``, ``x = to_true(m_k, plant_k)`` (one episode).

    With a known delay of ``d`` samples the input sent at ``k`` acts at ``k + d``: ``x`` is then the
    state predicted there (:meth:`predicted`: the plant stepped from the measured one through the
    ``d`` inputs in flight, each through the dead zone) and the plan's sample ``k`` is that of
    ``k + d`` (the plan is ``d`` samples shorter, :func:`compensated_tvlqrs`). The controller keeps the
    inputs it sent, so it must be asked in the order of the samples (:meth:`fresh`: one as it started).
    A controller that takes over within an episode (a re-plan at sample ``k``) is given the inputs
    sent before it in ``in_flight``: else its prediction at ``k`` would take the inputs of samples
    ``k − d .. k − 1``, which are acting on the plant, for zero.

    Attributes:
        law: the TV-LQR in the true coordinates, unclipped (bounds ±inf).
        system: the system (its ``to_true`` and ``compensate``).
        plant_at: ``k -> plant`` of sample ``k``.
        low: the action's lower bound ``(2,)``.
        high: its upper bound.
        delay: ``d``, the samples an input takes to act.
        env: the env's parameters (the plant step and the dead zone of the prediction); needed with a delay.
        dead_zone: the dead zone ``f`` of the prediction.
        exact: the prediction steps the plant exactly (frictionless, as the env), else by RK4.
        in_flight: sample ``i -> (u1, u2)``, the inputs sent (clipped to the action bounds, before the
            dead zone: what the env's delay line holds) at samples before the controller's first, at
            least those of the last ``d`` samples before it; a sample not given was sent zero. Empty:
            the controller starts the episode.
    """

    law: TVLQR
    system: Any
    plant_at: Callable[[int], Any]
    low: tuple[float, float]
    high: tuple[float, float]
    delay: int = 0
    env: Any = None
    dead_zone: float = 0.0
    exact: bool = True
    in_flight: Mapping[int, tuple[float, float]] = field(default_factory=dict, repr=False)
    sent: dict[int, tuple[float, float]] = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        self.sent.update(self.in_flight)

    def fresh(self) -> CompensatedTVLQR:
        """The same controller as it started: only the inputs :attr:`in_flight` in flight."""
        return replace(self)

    def input_at(self, k: int, x: Sequence[float] | NDArray[np.float64]) -> tuple[float, float]:
        """The held input at sample ``k`` for the measured state ``x`` (6 floats)."""
        if k >= self.law.n_samples:
            return (0.0, 0.0)
        d = self.delay
        sys = self.system
        plant = self.plant_at(k)
        xt = tuple(sys.to_true(x, plant)) if sys.to_true is not None else tuple(x)
        if d:
            plant = self.plant_at(k + d)
            xt = self.predicted(k, xt)
        b1, b2 = self.law.input_at(k, xt)
        u1, u2 = sys.compensate(b1, b2, xt, plant) if sys.compensate is not None else (b1, b2)
        (lo1, lo2), (hi1, hi2) = self.low, self.high
        u = (lo1 if u1 < lo1 else hi1 if u1 > hi1 else u1, lo2 if u2 < lo2 else hi2 if u2 > hi2 else u2)
        if d:
            self.sent[k] = u
            self.sent.pop(k - d, None)
        return u

    def predicted(self, k: int, x: Sequence[float]) -> tuple[float, ...]:
        """The true state at ``k + d`` from the true state ``x`` at ``k``, through the inputs sent since ``k − d``."""
        sys, p = self.system, self.env
        plant = self.plant_at(k)
        state: Sequence[float] = x
        for i in range(k - self.delay, k):
            u1, u2 = self.sent.get(i, (0.0, 0.0))
            if self.dead_zone:
                u1, u2 = dead_zoned(p, self.dead_zone, u1, u2)
            now = self.plant_at(i + self.delay)
            state, plant = carried(sys, state, plant, now), now
            state = sys.plant_step(state, u1, u2, plant, self.exact, p.cfg.dt)
        return tuple(map(float, state))


def _plant_at(view: Any, pert: Perturbation) -> Callable[[int], Any]:
    """``k ->`` the true plant of sample ``k`` (a drift's ``ρ_k``, as :func:`~chainedform.envs.transition.actuate`)."""
    system, params = view.system, view.params
    plant = system.make_plant(pert, params)
    if not pert.drift:
        return lambda k: plant
    K = view.cfg.n_samples
    cache: dict[int, Any] = {}

    def at(k: int) -> Any:
        if k not in cache:
            cache[k] = system.make_plant(drifted(pert, k, K), params)
        return cache[k]

    return at


SHOOTING_ITERATIONS = 2
"""At most this many corrections of a plan's goal by the model's predicted miss (:func:`compensated_tvlqrs`):
one takes ``damping``'s oracle from 5e-7 to 2e-13, the second makes sure."""

SHOOTING_TOLERANCE = 1e-12
"""A predicted terminal miss below this (the largest position component) corrects nothing."""


def compensated_tvlqrs(
    views: list[Any],
    perts: list[Perturbation],
    starts: list[Any],
    Q: ArrayLike,
    R: ArrayLike,
    Qf: ArrayLike,
    now: list[tuple[int, Sequence[float]]] | None = None,
    in_flight: Sequence[Mapping[int, tuple[float, float]]] | None = None,
) -> list[CompensatedTVLQR]:
    """The controllers of ``views``' episodes on the plants of ``perts``, planned from the measured ``starts``.

    The plan runs from the true start (the measured one at rest, through the plant of sample 0) to the
    true goal (through the plant of the last sample), on the nominal model: in the true coordinates
    the plant with the compensated input is the nominal model, up to what the input cannot reach
    (the friction across the link, the centripetal term's variation within a sample, a delay, a dead
    zone). So each controller is then run on the plant of ``perts`` (:func:`model_ends`) from ``now``
    (sample ``k`` and the measured state there; None: the start at rest), and the goal moved by the
    predicted terminal miss, up to :data:`SHOOTING_ITERATIONS` times: the plan is aimed so that the
    closed loop on that plant ends at the target.

    ``in_flight`` (per episode, sample ``i -> (u1, u2)``; None: none) are the inputs sent before
    ``now``'s sample, clipped, before the dead zone: with a delay ``d`` those of the last ``d``
    samples still act after it. Each controller predicts through them
    (:attr:`CompensatedTVLQR.in_flight`) and :func:`model_ends` fills the model's delay line with them.
    """
    plant_fns = [_plant_at(v, p) for v, p in zip(views, perts, strict=True)]
    flights: list[Mapping[int, tuple[float, float]]] = list(in_flight) if in_flight is not None else [{}] * len(views)
    targets = [np.array(v.target, dtype=float) for v in views]
    goals = [t.copy() for t in targets]
    at = now if now is not None else [(0, (*map(float, s), 0.0, 0.0, 0.0)) for s in starts]
    rows = list(range(len(views)))
    controllers = _compensated(views, plant_fns, perts, starts, goals, Q, R, Qf, flights)

    def pick(items: list[Any]) -> list[Any]:
        return [items[j] for j in rows]

    for _ in range(SHOOTING_ITERATIONS):
        ends = model_ends(pick(views), pick(perts), pick(controllers), pick(at), pick(flights))
        misses = {j: end[:3] - targets[j] for j, end in zip(rows, ends, strict=True)}
        rows = [j for j, miss in misses.items() if np.abs(miss).max() > SHOOTING_TOLERANCE]
        if not rows:
            break
        for j in rows:
            goals[j] = goals[j] - misses[j]
        rebuilt = _compensated(
            pick(views), pick(plant_fns), pick(perts), pick(starts), pick(goals), Q, R, Qf, pick(flights)
        )
        for j, c in zip(rows, rebuilt, strict=True):
            controllers[j] = c
    return controllers


def _compensated(
    views: list[Any],
    plant_fns: list[Callable[[int], Any]],
    perts: list[Perturbation],
    starts: list[Any],
    goals: list[Any],
    Q: ArrayLike,
    R: ArrayLike,
    Qf: ArrayLike,
    in_flight: list[Mapping[int, tuple[float, float]]],
) -> list[CompensatedTVLQR]:
    """The plans and TV-LQRs from the true starts to the true ``goals`` (positions at rest, measured).

    With a delay of ``d`` samples the plan's five steps take ``(K − d) // 5`` samples each and the
    TV-LQR ``K − d``: what is sent at ``k`` acts at ``k + d``, so the plant ends the plan by ``K``.
    """
    view = views[0]
    system, cfg = view.system, view.cfg
    K = cfg.n_samples
    low, high = tuple(cfg.action_low), tuple(cfg.action_high)
    model = held_input_model(system.nominal_step)

    def true_point(p: Sequence[float], plant: Any) -> tuple[float, float, float]:
        x = (*map(float, p), 0.0, 0.0, 0.0)
        t = system.to_true(x, plant) if system.to_true is not None else x
        return (float(t[0]), float(t[1]), float(t[2]))

    by_delay: dict[int, list[int]] = {}
    for j, q in enumerate(perts):
        by_delay.setdefault(int(q.delay), []).append(j)
    out: list[Any] = [None] * len(views)
    for d, rows in by_delay.items():
        T = cfg.T if not d else (K - d) // 5 * cfg.dt
        x0 = [true_point(starts[j], plant_fns[j](0)) for j in rows]
        ends = [true_point(goals[j], plant_fns[j](K - 1)) for j in rows]
        experts = [system.expert(s, g, T, cfg.dt, view.params, True) for s, g in zip(x0, ends)]
        X0 = np.array([[*s, 0.0, 0.0, 0.0] for s in x0])
        both = tvlqr_for(experts, X0, model, K - d, cfg.dt, Q, R, Qf, -math.inf, math.inf)
        for i, j in enumerate(rows):
            law = TVLQR(both.x_ref[i], both.u_ref[i], both.gains[i], both.low, both.high)
            exact = exact_step(plant_fns[j](0), views[j].episode_scenario)
            out[j] = CompensatedTVLQR(
                law, system, plant_fns[j], low, high, d, views[j].env_params, float(perts[j].deadzone), exact,
                in_flight[j],
            )  # fmt: skip
    return out


def model_ends(
    views: list[Any],
    perts: list[Perturbation],
    controllers: list[Any],
    now: list[tuple[int, Sequence[float]]],
    in_flight: Sequence[Mapping[int, tuple[float, float]]] | None = None,
) -> NDArray[np.float64]:
    """The measured states ``(n, 6)`` at the plan's end ``5T / dt`` when ``controllers`` drive the plants of ``perts``.

    The env's own transition (:func:`~chainedform.envs.transition.actuate`,
    :func:`~chainedform.envs.transition.advance`) without its noise or impulse: the plant a
    model-based controller believes in, from ``now`` (sample ``k`` and the measured state there, 6
    floats), the delay line holding ``in_flight``'s inputs of the samples before ``k`` (per episode,
    sample ``i -> (u1, u2)``; None, or a sample not given: zero). The episodes step as one batch per
    start sample and integrator (the exact step on a frictionless plant, as the env's).
    """
    p = views[0].env_params
    models = [replace(q, actuator_noise=0.0, obs_noise=0.0, impulse_step=-1) for q in perts]
    groups: dict[tuple[int, bool], list[int]] = {}
    for j, (v, q) in enumerate(zip(views, models, strict=True)):
        exact = exact_step(p.system.make_plant(q, p.params), v.episode_scenario)
        groups.setdefault((int(now[j][0]), exact), []).append(j)
    out = np.empty((len(views), 6))
    for (k, exact), rows in groups.items():
        pert = _stacked([models[j] for j in rows])
        plant = p.system.make_plant(drifted(pert, k, p.n_samples), p.params)
        target = np.array([views[j].target for j in rows]).T
        s = start_episode(
            p, views[rows[0]].episode_scenario, target, target, target, None, None, 0, pert, plant,
            (exact, False, False, False),
        )  # fmt: skip
        m = np.array([now[j][1] for j in rows], dtype=float).T
        x = np.array(p.system.to_true(m, plant) if p.system.to_true is not None else m, dtype=float)
        s = replace(s, x=x, k=np.full(len(rows), k))
        if np.any(pert.delay):  # the model's own delay line: its delay need not be the scenario's
            sent = [in_flight[j] if in_flight is not None else {} for j in rows]
            lag = _delay_line(sent, k, int(np.max(pert.delay)))
            s = replace(s, lag=lag, episode=replace(s.episode, effects=True))
        out[rows] = _run_model(p, s, [controllers[j] for j in rows], k)
    return out


def _delay_line(in_flight: list[Mapping[int, tuple[float, float]]], k: int, D: int) -> NDArray[np.float64]:
    """The delay line ``(2D, n)`` at sample ``k``, newest first.

    As :attr:`~chainedform.envs.transition.EpisodeState.lag`.
    """
    lag = np.zeros((2 * D, len(in_flight)))
    for c, sent in enumerate(in_flight):
        for i in range(1, min(D, k) + 1):
            lag[2 * i - 2 : 2 * i, c] = sent.get(k - i, (0.0, 0.0))
    return lag


def _run_model(p: Any, s: Any, controllers: list[Any], k: int) -> NDArray[np.float64]:
    """Step the batch ``s`` from sample ``k`` to the plan's end ``5T / dt``, ``controllers`` acting on it."""
    system = p.system
    laws = [c.fresh() if isinstance(c, CompensatedTVLQR) else c for c in controllers]  # their own inputs in flight
    u = np.empty((2, len(laws)))
    for i in range(k, p.n_samples):
        m = np.array(system.measure(s.x, s.plant), dtype=float)
        for c, law in enumerate(laws):
            u[:, c] = law.input_at(i, m[:, c])
        u1, u2 = u[0].copy(), u[1].copy()
        if s.effects:
            u1, u2, s = actuate(p, s, u1, u2)
        x, k1 = advance(p, s, u1, u2, None)
        s = replace(s, x=x, k=k1)
    return np.array(system.measure(s.x, s.plant), dtype=float).T


def _stacked(perts: list[Perturbation]) -> Perturbation:
    """One batch perturbation of one-episode ones (arrays over the episodes, tuples of such)."""
    values: dict[str, Any] = {}
    for f in fields(Perturbation):
        v = [getattr(q, f.name) for q in perts]
        values[f.name] = tuple(np.array(c) for c in zip(*v)) if isinstance(v[0], tuple) else np.array(v)
    return Perturbation(**values)


class OracleTVLQRPolicy(TVLQRPolicy):
    """``tvlqr-oracle``: ``tvlqr`` and its plan on the episode's true plant (its drawn parameters given).

    Args:
        env: the env (see :func:`~chainedform.agents.policies.expert.expert_views`).
        Q, R, Qf: ``tvlqr``'s weights (see :class:`~chainedform.agents.policies.baselines.TVLQRPolicy`).
    """

    kind = "tvlqr-oracle"

    def _key(self, view: Any) -> Hashable | None:
        return None  # a function of the episode's draw: never reused

    def _make_many(self, views: list[Any]) -> list[SampledController]:
        starts = [measured_start(v, self.kind) for v in views]
        return compensated_tvlqrs(views, [v.perturbation for v in views], starts, self.Q, self.R, self.Qf)  # type: ignore[return-value]


class AdaptiveTVLQRPolicy(ObservedTVLQRPolicy):
    """``tvlqr-adaptive``: ``tvlqr`` re-planned at each step boundary on the plant identified online.

    At every sample the transition from the last measurement updates the identifier
    (:class:`~chainedform.controllers.identification.Identifier`): a bank of recursive-least-squares
    estimates, one per candidate delay ``d = 0 .. 4``, each fed the input sent ``d`` samples earlier
    (clipped, as the env applies it) through its own dead zone, on a regressor linear in the gain errors,
    the CoP offset, the friction and the drift's rates (the gains' and the offset's columns times
    ``t = k / K``). The delay is the candidate whose a-priori one-step errors, forgotten as the estimates
    are, are smallest; its dead zone the width that best separates the input components that acted from
    those that did not (:func:`~chainedform.controllers.identification.dead_zone_width`). At
    ``k = jT/dt`` (``j = 1..4``) the controller is rebuilt on that identified plant (delay, dead zone,
    ``ρ_0`` and the drift's rate at ``t``, gains, friction; :func:`compensated_tvlqrs`, with the inputs
    still in flight) if its forgotten errors are below the nominal model's divided by ``margin``, and
    it says something the current plan's did not (another delay or dead zone, or a fit of the past
    samples better by :data:`REPLAN_GAIN`); else the last controller stays (at first ``tvlqr``
    itself). It acts on the measurement
    (:class:`~chainedform.agents.policies.baselines.ObservedTVLQRPolicy` with ``λ = 1``, whose
    bookkeeping it shares), so it must be asked at every sample of an episode.

    Args:
        env: the env (see :func:`~chainedform.agents.policies.expert.expert_views`).
        forgetting, noise, prior, margin, drift_margin: the identifier's settings (None: ``forgetting``,
            ``margin`` and ``drift_margin`` as chosen on the env id's validation episodes,
            :mod:`~chainedform.agents.policies.chosen`, else the defaults of
            :class:`~chainedform.controllers.identification.RLSSettings`).
        Q, R, Qf: ``tvlqr``'s weights.
    """

    kind = "tvlqr-adaptive"

    def __init__(
        self,
        env: Any,
        forgetting: float | None = None,
        noise: float | None = None,
        prior: float | None = None,
        margin: float | None = None,
        drift_margin: float | None = None,
        Q: ArrayLike | None = None,
        R: ArrayLike | None = None,
        Qf: ArrayLike | None = None,
    ) -> None:
        super().__init__(env, 1.0, Q, R, Qf)
        view = self.views[0]
        given = {
            "forgetting": forgetting,
            "noise": noise,
            "prior": prior,
            "margin": margin,
            "drift_margin": drift_margin,
        }
        for key in ("forgetting", "margin", "drift_margin"):  # the env id's validated choice, where it has one
            if given[key] is None:
                given[key] = chosen_setting(view, self.kind, key, getattr(RLSSettings, key))
        self.settings = check_rls_settings(**{k: v for k, v in given.items() if v is not None})
        cfg = view.cfg
        bound = tuple(max(-lo, hi) for lo, hi in zip(cfg.action_low, cfg.action_high, strict=True))
        n = len(self.views)
        self.identifier = Identifier(
            n, self.settings, view.system.nominal_step, bound, view.params.coulomb_speed, 2 * cfg.n_samples
        )
        self._start_m = np.zeros((n, 3))  # the measured start
        # what the current plan was built on: the candidate, the dead zone and φ (0, 0, 0: the nominal model)
        self._planned_candidate = np.zeros(n, dtype=np.int64)
        self._planned_width = np.zeros(n)
        self._planned = np.zeros((n, N_PARAMS))

    def _key(self, view: Any) -> Hashable | None:
        return None  # re-planned within the episode: never reused

    def parameters(self, i: int = 0) -> NDArray[np.float64]:
        """Sub-env ``i``'s ``φ̂`` (:data:`~chainedform.controllers.identification.PARAMETERS`), its delay's."""
        return self.identifier.phi[i, self.identifier.chosen(i)].copy()

    def covariance(self, i: int = 0) -> NDArray[np.float64]:
        """Its ``P``: the covariance of ``φ̂`` in the units of the assumed noise (for ``λ = 1``)."""
        return self.identifier.P[i, self.identifier.chosen(i)].copy()

    def delay(self, i: int = 0) -> int:
        """Sub-env ``i``'s identified delay [samples]."""
        return self.identifier.delay(i)

    def deadzone(self, i: int = 0) -> float:
        """Sub-env ``i``'s identified dead zone (a fraction of the action bound)."""
        return float(self.identifier.width[i, self.identifier.chosen(i)])

    def identified(self, i: int = 0) -> Perturbation:
        """The perturbation that names sub-env ``i``'s identified plant (gains > 0.1, friction >= 0, ``|ρ| <= 0.9``)."""
        named = self.identifier.fields(i, self.views[i].params)
        fields: dict[str, Any] = {k: (tuple(map(float, v)) if isinstance(v, tuple) else v) for k, v in named.items()}
        rho0 = min(max(float(fields["model_error"]), -0.9), 0.9)
        fields["model_error"], fields["drift"] = rho0, min(max(float(fields["drift"]), -0.9 - rho0), 0.9 - rho0)
        return Perturbation(**fields)

    def _start(self, rows: NDArray[np.int64]) -> None:
        self.identifier.start(rows)
        self._planned[rows] = 0.0
        self._planned_candidate[rows] = 0
        self._planned_width[rows] = 0.0
        self._start_m[rows] = [self.views[i].measured_state[:3] for i in rows.tolist()]

    def _advance(
        self,
        rows: NDArray[np.int64],
        applied: NDArray[np.float64],
        measured: NDArray[np.float64],
        system: Any,
        dt: float,
    ) -> NDArray[np.float64]:
        """The identifier's step for sub-envs ``rows`` (from their last measurement); at a boundary, the re-plan."""
        cfg = self.views[0].cfg
        k = np.array([self.views[i].sample_index for i in rows.tolist()])
        self.identifier.update(rows, self._estimate[rows], applied, measured, (k - 1) / cfg.n_samples, dt)
        at = rows[plan_step_at(k, cfg.n_samples) >= 0]
        if len(at):
            self._replan(at.tolist())
        return measured

    def _replan(self, rows: list[int]) -> None:
        """Rebuild sub-envs ``rows``' controllers on their identified plants, where these predict better."""
        mu, ident = self.settings.margin, self.identifier
        better = [i for i in rows if ident.errors[i, ident.chosen(i)] * mu < ident.nominal[i] and self._moved(i)]
        if not better:
            return
        for i in better:
            self.controller(i)  # the episode's own controller slot, before it is replaced
        views = [self.views[i] for i in better]
        perts = [self.identified(i) for i in better]
        starts = [tuple(self._start_m[i]) for i in better]
        now = [(v.sample_index, v.measured_state) for v in views]
        flights = [self._in_flight(i) for i in better]
        made = compensated_tvlqrs(views, perts, starts, self.Q, self.R, self.Qf, now, flights)
        for i, c in zip(better, made, strict=True):
            j = ident.chosen(i)
            self._controllers[i] = c
            self._planned[i], self._planned_candidate[i], self._planned_width[i] = ident.phi[i, j], j, ident.width[i, j]

    def _in_flight(self, i: int) -> dict[int, tuple[float, float]]:
        """Sub-env ``i``'s inputs sent at the samples before its current one (as many as the identifier keeps)."""
        k = self.views[i].sample_index
        sent = self.identifier.sent[i]
        return {k - 1 - j: (float(sent[j, 0]), float(sent[j, 1])) for j in range(len(sent)) if k - 1 - j >= 0}

    def _moved(self, i: int) -> bool:
        """Whether sub-env ``i``'s identified plant says something its plan's did not.

        Another candidate (delay, drift) or dead zone, or an estimate that fits the past samples
        :data:`REPLAN_GAIN` times better: the squared error of a ``φ`` over them is
        ``Σ|r|² − 2 φ·Σ Φᵀr + φᵀ (Σ ΦᵀΦ) φ`` (forgotten alike, on the plan's candidate).
        """
        ident = self.identifier
        d = ident.chosen(i)
        if d != self._planned_candidate[i] or ident.width[i, d] != self._planned_width[i]:
            return True
        A, b, c = (a[i, d] for a in ident.normal)

        def error(phi: NDArray[np.float64]) -> float:
            return float(c - 2 * phi @ b + phi @ A @ phi)

        return error(ident.phi[i, d]) * REPLAN_GAIN < error(self._planned[i])
