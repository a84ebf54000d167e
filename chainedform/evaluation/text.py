"""How the result tables write their numbers: errors, ratios, intervals, policy names and the legend.

One place for the rules every table follows (the CLI's, ``benchmark.md``, the documentation's):

* an error below :data:`~chainedform.evaluation.statistics.ROUND_OFF` is written
  :data:`ROUND_OFF_TEXT`, and no ratio is given against it (:func:`ratio`);
* a cell whose episodes all ended with the same error says so (:func:`spread`) instead of
  giving an interval of zero width;
* :data:`~chainedform.evaluation.scores.BOUND` is named as a bound, not a baseline (:func:`policy_label`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from chainedform.envs.task import TaskConfig
from chainedform.evaluation.scores import BOUND
from chainedform.evaluation.statistics import ROUND_OFF, at_round_off

__all__ = [
    "BOUND_NOTE",
    "LEGEND",
    "ROUND_OFF_TEXT",
    "distinct",
    "error",
    "legend",
    "median_cell",
    "policy_label",
    "ratio",
    "round_off_note",
    "spread",
]

ROUND_OFF_TEXT = "at round-off"
"""How an error below :data:`~chainedform.evaluation.statistics.ROUND_OFF` is written."""

_TASK = TaskConfig()

BOUND_NOTE = f"{BOUND} is given the episode's true plant: a bound on model-based control, not a baseline"

LEGEND = {
    "pos. err": "terminal position error, max over coordinates of |position - target| at the end",
    "vel. err": "the same of the velocities",
    "med": "median over the episodes",
    "p95": "95th percentile",
    "max": "largest",
    "success": "share of episodes ending within the env's tolerances (by default "
    f"{_TASK.position_tolerance:g} on every position, {_TASK.velocity_tolerance:g} on every velocity)",
    "effort": "mean over the episodes of sum |u|^2 dt, the applied inputs",
    "return": "mean over the episodes of the summed env reward",
}
"""What each column word of the CLI's tables means (printed under them by :func:`legend`)."""


def round_off_note() -> str:
    """The sentence stating the floor."""
    return f"{ROUND_OFF_TEXT}: below {ROUND_OFF:.0e}, floating-point round-off (no ratio given against it)"


def legend(words: Sequence[str]) -> str:
    """The legend lines of the columns named by ``words`` (keys of :data:`LEGEND`), then the floor's."""
    return "\n".join([*(f"{w}: {LEGEND[w]}" for w in words), round_off_note()])


def error(value: float, digits: int = 2) -> str:
    """An error in ``%.{digits}e``, or :data:`ROUND_OFF_TEXT` below the floor."""
    return ROUND_OFF_TEXT if at_round_off(value) else f"{value:.{digits}e}"


def ratio(numerator: float, denominator: float) -> float | None:
    """``numerator / denominator``, or None where either error is at round-off (the ratio means nothing)."""
    if at_round_off(numerator) or at_round_off(denominator):
        return None
    return numerator / denominator


def distinct(stats: Mapping[str, Any]) -> int | None:
    """How many episodes of a cell ended with distinct errors: its ``distinct``, or 1 or None for older files.

    A summary written before the count was kept still shows when its episodes were all alike: the
    mean equals the largest value (to 1e-15 relative) only if every value is that value. Otherwise
    None: not known.
    """
    if "distinct" in stats:
        return int(stats["distinct"])
    if "mean" in stats and "max" in stats and abs(stats["mean"] - stats["max"]) <= 1e-15 * abs(stats["max"]):
        return 1
    return None


def spread(stats: Mapping[str, Any], episodes: int, key: str = "ci95_median", digits: int = 2) -> str:
    """The interval ``[lo, hi]`` of ``stats[key]``, or what stands for it where the episodes do not differ.

    ``1 distinct episode`` when every episode ended with the same error (the interval would have
    zero width); ``[lo, hi], N distinct`` when fewer than ``episodes`` errors differ; the interval
    alone otherwise, or when the count is not known (:func:`distinct`). Ends at round-off are
    written :data:`ROUND_OFF_TEXT`.
    """
    count = distinct(stats)
    if count == 1:
        return "1 distinct episode"
    lo, hi = stats[key]
    text = f"[{error(lo, digits)}, {error(hi, digits)}]"
    if count is not None and count < episodes:
        text += f", {count} distinct"
    return text


def median_cell(stats: Mapping[str, Any], episodes: int) -> str:
    """A cell's median with the interval of the median (:func:`spread`), or :data:`ROUND_OFF_TEXT` alone.

    ``1.03e-05 (1 distinct episode)``, ``2.27e-03 [1.33e-03, 3.82e-03]``, ``4.17e-06 [4.17e-06, 4.17e-06], 3 distinct``.
    """
    if at_round_off(stats["median"]):
        return ROUND_OFF_TEXT
    interval = spread(stats, episodes)
    return (
        f"{stats['median']:.2e} ({interval})"
        if interval == "1 distinct episode"
        else f"{stats['median']:.2e} {interval}"
    )


def policy_label(name: str) -> str:
    """The policy's name, with ``(bound)`` after :data:`~chainedform.evaluation.scores.BOUND`."""
    return f"{name} (bound)" if name == BOUND else name
