"""rliable's statistics of a benchmark: probabilities of improvement, normalised scores, their IQM and profiles.

From a benchmark result whose cells hold their episodes (``per_episode``, see
:mod:`chainedform.evaluation.benchmark`):

* per scenario, the probability that each policy's error is below the strongest baseline's
  (:func:`strongest_baseline`), ``P(X < Y)`` with ties counted 1/2
  (:func:`~chainedform.evaluation.statistics.probability_of_improvement`), with its stratified
  bootstrap interval;
* across scenarios, each episode's normalised score in log error between :data:`BASE` (0) and
  :data:`BOUND` (1),

  ``score = (log ẽ_tvlqr − log e_X) / (log ẽ_tvlqr − log ẽ_oracle)``,

  ``ẽ`` the scenario's median of that policy, every error floored at
  :data:`~chainedform.evaluation.statistics.ROUND_OFF` (:func:`~chainedform.evaluation.statistics.floored`);
  a scenario enters where the gap ``ẽ_tvlqr / ẽ_oracle`` is at least :data:`MIN_GAP` (else the
  scale is 0/0: both at round-off, or the oracle no better), and a policy enters where it ran on
  every such scenario. The IQM of the pooled scores has a stratified bootstrap interval (each
  scenario's episodes a stratum, rliable's ``StratifiedBootstrap``); the performance profile is the
  fraction of the pooled episodes whose score exceeds τ, at :data:`TAU`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from chainedform.evaluation.statistics import (
    MIN_EPISODES,
    ROUND_OFF,
    floored,
    improvement_ci,
    iqm,
    performance_profile,
    stratified_interval,
)

__all__ = [
    "BASE",
    "BOUND",
    "MIN_GAP",
    "MODEL_BASED",
    "TAU",
    "benchmark_statistics",
    "cell_errors",
    "log_share",
    "normalised_scores",
    "strongest_baseline",
]

BASE = "tvlqr"
"""The policy whose median scores 0."""

BOUND = "tvlqr-oracle"
"""The policy given the episode's true plant: its median scores 1; a bound, not a baseline."""

MODEL_BASED = (
    "expert",
    "expert-theta",
    "replan",
    "tvlqr",
    "tvlqr-tuned",
    "tvlqr-observer",
    "tvlqr-kalman",
    "tvlqr-adaptive",
)
"""The baselines a learned result is held against: every model-based policy that knows no more than the
env measures (:data:`BOUND`, given the drawn parameters, is the bound, not a baseline)."""

MIN_GAP = 1.01
"""The least ``ẽ_tvlqr / ẽ_oracle`` of a scenario whose scores are defined (as the oracle gap's ``NO_GAP``)."""

TAU = tuple(float(t) for t in np.round(np.linspace(-1.0, 1.5, 51), 10))
"""The thresholds of the performance profiles: normalised scores from −1 (``tvlqr``'s log error once more
above ``tvlqr``) to 1.5 (half the gap below the oracle), in steps of 0.05."""


def cell_errors(cell: Mapping[str, Any]) -> NDArray[np.float64] | None:
    """A cell's per-episode terminal position errors, or None if the cell holds no episodes (an older file)."""
    episodes = cell.get("per_episode")
    if not episodes:
        return None
    return np.asarray(episodes["terminal_position_error"], dtype=np.float64)


def _known_errors(cell: Mapping[str, Any]) -> NDArray[np.float64]:
    """:func:`cell_errors` of a cell that holds its episodes (the callers checked)."""
    errors = cell_errors(cell)
    if errors is None:
        raise ValueError("a benchmark cell without its per-episode errors")
    return errors


def _median(cell: Mapping[str, Any]) -> float:
    return float(cell["terminal_position_error"]["median"])


def strongest_baseline(cells: Mapping[str, Any]) -> str:
    """The policy of :data:`MODEL_BASED` with the lowest median in one scenario's cells (the first of equals).

    Medians at round-off count as equal (floored), so the first listed of them is the baseline.
    """
    present = [p for p in MODEL_BASED if p in cells]
    if not present:
        raise ValueError(f"cells must hold one of the model-based policies {', '.join(MODEL_BASED)}")
    return min(present, key=lambda p: max(_median(cells[p]), ROUND_OFF))


def log_share(base: Any, bound: Any, error: Any) -> Any:
    """``(log b − log e) / (log b − log o)``, every error floored at round-off: the share of the gap in log error.

    The one statement of the normalisation: :func:`normalised_scores` of each episode, and the oracle
    gap's share closed by a policy's median (:mod:`chainedform.evaluation.oracle_gap`). Arrays broadcast.
    """
    b = np.log(floored(base))
    return (b - np.log(floored(error))) / (b - np.log(floored(bound)))


def normalised_scores(errors: Any, base_median: float, bound_median: float) -> NDArray[np.float64]:
    """``(log ẽ_base − log e) / (log ẽ_base − log ẽ_bound)`` of each error, floored at round-off (:func:`log_share`).

    Raises:
        ValueError: the floored ``base_median`` is not above the floored ``bound_median`` (no scale).
    """
    if not floored(base_median) > floored(bound_median):
        raise ValueError(f"base_median ({base_median:.3g}) must be above bound_median ({bound_median:.3g})")
    return np.asarray(log_share(base_median, bound_median, errors), dtype=np.float64)


def _pooled_iqm(*strata: NDArray[np.float64], axis: int = -1) -> NDArray[np.float64]:
    from scipy import stats

    return np.asarray(stats.trim_mean(np.concatenate(strata, axis=axis), 0.25, axis=axis))


def _improvements(cells: Mapping[str, Any], seed: int) -> dict[str, Any]:
    baseline = strongest_baseline(cells)
    ref = floored(_known_errors(cells[baseline]))
    out = {}
    for policy, cell in cells.items():
        if policy == baseline:
            continue
        out[policy] = improvement_ci(floored(_known_errors(cell)), ref, seed=seed)
    return {"baseline": baseline, "policies": out}


def _normalised(results: Mapping[str, Mapping[str, Any]], seed: int) -> dict[str, Any]:
    included, excluded = [], {}
    for scenario, cells in results.items():
        if BASE not in cells or BOUND not in cells:
            excluded[scenario] = f"{BASE} or {BOUND} not run"
            continue
        b, o = float(floored(_median(cells[BASE]))), float(floored(_median(cells[BOUND])))
        if b == ROUND_OFF:
            excluded[scenario] = f"{BASE} at round-off"
            continue
        if b < MIN_GAP * o:
            excluded[scenario] = f"no gap: {BASE} {b:.2e}, {BOUND} {o:.2e}"
            continue
        included.append(scenario)
    if not included:
        return {"scenarios": [], "excluded": excluded, "policies": [], "iqm": {}, "profile": {}}
    policies = [p for p in results[included[0]] if all(p in results[s] for s in included)]
    scores = {
        p: [
            normalised_scores(cell_errors(results[s][p]), _median(results[s][BASE]), _median(results[s][BOUND]))
            for s in included
        ]
        for p in policies
    }
    pooled = {p: np.concatenate(v) for p, v in scores.items()}
    summary = {
        p: {"iqm": iqm(pooled[p]), "ci95": stratified_interval(scores[p], _pooled_iqm, seed=seed)} for p in policies
    }
    return {
        "scenarios": included,
        "excluded": excluded,
        "policies": policies,
        "iqm": summary,
        "profile": {"tau": list(TAU), "fraction": performance_profile(pooled, TAU)},
    }


def benchmark_statistics(result: Mapping[str, Any], seed: int = 0) -> dict[str, Any] | None:
    """The statistics of the module docstring for a benchmark result; None if a cell holds no episodes.

    Args:
        result: a benchmark result whose every cell has ``per_episode`` (at least
            :data:`~chainedform.evaluation.statistics.MIN_EPISODES` of them).
        seed: seeds every bootstrap.

    Returns:
        A JSON-ready dict: ``round_off`` (the floor), ``normalisation`` (the formula, in words),
        ``improvement`` (per scenario, ``baseline`` and per other policy ``{"probability", "ci95"}``)
        and ``normalised`` (``scenarios`` pooled, ``excluded`` with the reason, ``policies``, per
        policy the ``iqm`` ``{"iqm", "ci95"}``, and ``profile`` ``{"tau", "fraction": {POLICY: [...]}}``).
    """
    results = result["results"]
    if any(cell_errors(c) is None for cells in results.values() for c in cells.values()):
        return None
    if any(len(_known_errors(c)) < MIN_EPISODES for cells in results.values() for c in cells.values()):
        return None
    improvement = {
        s: _improvements(cells, seed) for s, cells in results.items() if any(p in cells for p in MODEL_BASED)
    }
    return {
        "round_off": ROUND_OFF,
        "normalisation": (
            f"score = (log e_{BASE} - log e) / (log e_{BASE} - log e_{BOUND}), e_{BASE} and e_{BOUND} the scenario's "
            f"medians, every error floored at {ROUND_OFF:.0e}: {BASE}'s median scores 0, {BOUND}'s 1"
        ),
        "improvement": improvement,
        "normalised": _normalised(results, seed),
    }
