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

from chainedform.evaluation.scores import BOUND
from chainedform.evaluation.statistics import ROUND_OFF, at_round_off

__all__ = [
    "BOUND_NOTE",
    "LEGEND",
    "ROUND_OFF_TEXT",
    "error",
    "legend",
    "policy_label",
    "ratio",
    "round_off_note",
    "spread",
]

ROUND_OFF_TEXT = "at round-off"
"""How an error below :data:`~chainedform.evaluation.statistics.ROUND_OFF` is written."""

BOUND_NOTE = f"{BOUND} is given the episode's true plant: a bound on model-based control, not a baseline"

LEGEND = {
    "pos. err": "terminal position error, max over coordinates of |position - target| at the end",
    "vel. err": "the same of the velocities",
    "med": "median over the episodes",
    "p95": "95th percentile",
    "max": "largest",
    "success": "share of episodes ending within the env's tolerances (default 1e-2 on every position and velocity)",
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


def spread(stats: Mapping[str, Any], episodes: int, key: str = "ci95_median", digits: int = 2) -> str:
    """The interval ``[lo, hi]`` of ``stats[key]``, or what stands for it where the episodes do not differ.

    ``1 distinct episode`` when every episode ended with the same error (the interval would have
    zero width); ``[lo, hi], N distinct`` when fewer than ``episodes`` errors differ; the interval
    alone otherwise, or when ``stats`` predates the count (no ``distinct``). Ends at round-off are
    written :data:`ROUND_OFF_TEXT`.
    """
    distinct = stats.get("distinct")
    if distinct == 1:
        return "1 distinct episode"
    lo, hi = stats[key]
    text = f"[{error(lo, digits)}, {error(hi, digits)}]"
    if distinct is not None and distinct < episodes:
        text += f", {distinct} distinct"
    return text


def policy_label(name: str) -> str:
    """The policy's name, with ``(bound)`` after :data:`~chainedform.evaluation.scores.BOUND`."""
    return f"{name} (bound)" if name == BOUND else name
