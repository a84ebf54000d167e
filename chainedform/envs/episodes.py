"""Episode draws: what a reset takes from a (sub-)env's generator, and in which order.

:func:`draw_episodes` draws a batch of generators' resets (one per sub-env of a vector env) as
arrays over them; :func:`draw_episode` is the batch of one, as floats (the single env's).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from chainedform import _validation as check
from chainedform.envs.task import Point
from chainedform.scenarios import DRAW_NORMALS, DRAW_UNIFORMS, Scenario, get_scenario

if TYPE_CHECKING:
    from chainedform.systems import Task

__all__ = ["RESET_OPTIONS", "EpisodeOptions", "draw_episode", "draw_episodes", "needs_draws", "options_dict"]

RESET_OPTIONS = ("start", "target", "nominal_start", "scenario")


class EpisodeOptions:
    """What the next episodes are drawn from: scenario, start and target, validated.

    Set by the env's constructor and changed by ``reset(options=...)`` (:meth:`apply`); the single
    env and the vector env each own one.

    Args:
        scenario: a scenario or its name (:func:`~chainedform.envs.get_scenario`).
        start: the plant's start, 3 numbers, ``"random"`` or None (the task's ``default_start``).
        target: likewise (``default_target``).
        task: the system's task: the default start and target, the boxes a ``"random"`` one is drawn
            from, and ``start_limit``, ``|p_i| ≤`` it for a start or target given by the user.
        coordinates: the names of the 3 positions (for the messages).
        n_samples: samples in an episode (``5T / dt``), the longest input delay allowed (None: unchecked).
        version: the env id's version: the scenario registry names are read from
            (:func:`~chainedform.scenarios.scenario_registry`), and what an omitted start or target
            is (0: ``default_start``/``default_target``, the paper's; 1: ``"random"``).
    """

    def __init__(
        self,
        scenario: str | Scenario,
        start: Any,
        target: Any,
        task: Task,
        coordinates: Sequence[str],
        n_samples: int | None = None,
        version: int = 0,
    ) -> None:
        self.n_samples = n_samples
        self.version = version
        self.task = task
        self.coordinates = tuple(coordinates)
        self.scenario = self.check_scenario(scenario)
        self.start = self.check_point("start", start)
        self.target = self.check_point("target", target)

    def check_scenario(self, scenario: str | Scenario) -> Scenario:
        """The scenario parsed, its input delay no longer than an episode (:attr:`n_samples`, if known)."""
        s = get_scenario(scenario, self.version)
        n = self.n_samples
        if n is not None and s.max_delay > n:
            raise ValueError(
                f"scenario {s.name!r}: a delay of {s.max_delay} samples is longer than the episode: allowed 0..{n}"
            )
        return s

    def check_point(self, name: str, value: Any) -> Any:
        """``value`` validated: None (the default; version 1: ``"random"``), ``"random"`` or 3 numbers in the limit.

        ``name`` is ``start``, ``target`` or ``nominal_start`` (whose default and box are the start's).
        The default point, and the box a random one is drawn from, are checked against the limit
        too: a limit that excludes them (the manipulator's ``theta_limit``) is refused here, not
        at a later reset.
        """
        task = self.task
        lim = np.array(task.start_limit)
        region = f"the allowed region |{', '.join(self.coordinates)}| <= {lim.tolist()}"
        if value is None and self.version >= 1 and name != "nominal_start":
            value = "random"
        if value is None:
            default = task.default_target if name == "target" else task.default_start
            if np.any(np.abs(default) > lim):
                raise ValueError(f"the default {name} {list(default)} is outside {region}: give a {name}")
            return tuple(default)
        if isinstance(value, str):
            if value != "random":
                raise ValueError(f"{name} must be 3 numbers or 'random', got {value!r}")
            box = task.target_range if name == "target" else task.start_range
            if np.any(np.abs(np.asarray(box, dtype=float)) > lim):
                raise ValueError(f"{name}='random' draws from {np.asarray(box).tolist()}, which leaves {region}")
            return "random"
        p = check.vector(name, value, 3)
        if np.any(np.abs(p) > lim):
            raise ValueError(f"{name} = {p.tolist()} is outside {region}")
        return tuple(float(v) for v in p)

    def apply(self, options: dict[str, Any] | None) -> Any:
        """Validate and apply reset options; returns the episode's ``nominal_start`` argument.

        ``start``, ``target`` and ``scenario`` hold for this and later episodes; ``nominal_start``
        for this one only (None: the start).
        """
        opts = options_dict(options)
        unknown = set(opts) - set(RESET_OPTIONS)
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}: allowed {', '.join(RESET_OPTIONS)}")
        if "scenario" in opts:
            self.scenario = self.check_scenario(opts["scenario"])
        for name in ("start", "target"):
            if name in opts:
                setattr(self, name, self.check_point(name, opts[name]))
        if opts.get("nominal_start") is None:
            return None
        return self.check_point("nominal_start", opts["nominal_start"])

    def draw(
        self, rng: np.random.Generator, nominal_start: Any
    ) -> tuple[Point, Point, Point, list[float], list[float]]:  # noqa: E501
        """:func:`draw_episode` from these options."""
        t = self.task
        return draw_episode(rng, self.start, self.target, nominal_start, t.start_range, t.target_range, self.scenario)

    def draw_batch(
        self, rngs: Sequence[np.random.Generator] | NDArray[np.object_], nominal_start: Any
    ) -> tuple[NDArray[np.float64], ...]:
        """:func:`draw_episodes` from these options."""
        t = self.task
        return draw_episodes(rngs, self.start, self.target, nominal_start, t.start_range, t.target_range, self.scenario)


def options_dict(options: Any, allowed: Sequence[str] = RESET_OPTIONS) -> dict[str, Any]:
    """``reset``'s ``options`` as a new dict (None: empty), or a ValueError naming the allowed keys."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise ValueError(
            f"reset options must be a dict or None, got {type(options).__name__}: allowed keys {', '.join(allowed)}"
        )
    return dict(options)


def draw_episode(
    rng: np.random.Generator,
    start: Any,
    target: Any,
    nominal_start: Any,
    start_range: Any,
    target_range: Any,
    scenario: Scenario | None = None,
) -> tuple[Point, Point, Point, list[float], list[float]]:
    """:func:`draw_episodes` of one generator (the single env's reset), as floats.

    Returns:
        ``(start, target, nominal_start, u, g)``: three points and the raw scenario draws of
        :meth:`Scenario.draw`.
    """
    s, g, nominal, u, z = draw_episodes([rng], start, target, nominal_start, start_range, target_range, scenario)
    point = s[:, 0].tolist(), g[:, 0].tolist(), nominal[:, 0].tolist()
    return (*(tuple(v) for v in point), u[:, 0].tolist(), z[:, 0].tolist())  # type: ignore[return-value]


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
    rngs: Sequence[np.random.Generator] | NDArray[np.object_],
    start: Any,
    target: Any,
    nominal_start: Any,
    start_range: Any,
    target_range: Any,
    scenario: Scenario | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Everything a reset draws from each (sub-)env's generator of ``rngs``, in this order, as arrays over them.

    Each generator fills its uniforms in one call: the random points' (start, target, nominal
    start, those that are ``"random"``: ``low + (high − low) U`` per component), then the
    scenario's; then the scenario's normals in another call. Two calls per episode, the least a
    generator of its own allows; the numbers of a generator do not depend on the others.

    Args:
        rngs: the (sub-)envs' generators.
        start: the plant's start, 3 numbers or ``"random"`` (drawn uniformly from ``start_range``).
        target: 3 numbers or ``"random"`` (from ``target_range``).
        nominal_start: where the expert believes the plant starts: ``None`` (= ``start``), 3 numbers
            or ``"random"``.
        start_range: ``(low, high)`` of the random start.
        target_range: ``(low, high)`` of the random target.
        scenario: the episodes' scenario; its numbers are drawn unless :func:`needs_draws` says
            no (then zeros, the generators untouched). None: always drawn.

    Returns:
        ``(start, target, nominal_start, u, g)``: the points ``(3, K)`` and the raw scenario draws
        ``u`` ``(5, K)`` (``family``: more, :attr:`Scenario.n_uniforms`) and ``g`` ``(6, K)``, for ``K = len(rngs)``.
    """
    drawn = [arg == "random" for arg in (start, target, nominal_start)]
    n_scenario = DRAW_UNIFORMS if scenario is None else scenario.n_uniforms
    n_u = 3 * sum(drawn) + n_scenario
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
    return s, g, nominal, u[n_u - n_scenario :], normals.T


@functools.lru_cache(maxsize=16)
def _box_columns(box: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(low, high − low)`` of the box ``(low, high)`` as read-only ``(3, 1)`` columns."""
    low, high = np.array(box, dtype=np.float64)[:, :, None]
    width = high - low
    low.flags.writeable = width.flags.writeable = False
    return low, width
