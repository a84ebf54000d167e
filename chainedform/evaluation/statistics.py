"""Statistics of a benchmark: robust point estimates with bootstrap confidence intervals.

The methodology is rliable's (Agarwal et al., "Deep Reinforcement Learning at the Edge of the
Statistical Precipice", NeurIPS 2021): report the median and the interquartile mean (IQM) with
percentile-bootstrap confidence intervals, the probability of improvement of one policy over
another, and performance profiles instead of a single number. rliable itself is not a dependency
(its ``arch`` requirement does not import under pandas 3); its definitions are implemented here on
scipy and checked against hand counts and ``scipy.stats.trim_mean`` in the tests. The measure is
an error (lower is better): the probability of improvement is ``P(X < Y)``, and the profiles are
of normalised scores (:mod:`chainedform.evaluation.scores`), higher better as rliable's.

The bootstrap is :func:`scipy.stats.bootstrap` with ``method="percentile"``, rliable's choice:

* the median is a non-smooth statistic (an order statistic), and BCa's acceleration is estimated
  by the jackknife, which is inconsistent for the median: BCa's second-order correction does not
  hold there, while the percentile interval is transformation-respecting and range-preserving
  (never below 0 for an error);
* it needs only the resampled statistics, computed vectorised, and no jackknife pass of ``n``
  extra evaluations; results are comparable with rliable's published intervals.

Every interval is deterministic under ``seed`` (a :class:`numpy.random.Generator` is drawn from
it). A sample whose values are all equal has the interval ``[v, v]`` without any resampling.
"""

from __future__ import annotations

import functools
import inspect
import numbers
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from chainedform._validation import plain

__all__ = [
    "MAX_EPISODES",
    "MIN_EPISODES",
    "N_RESAMPLES",
    "ROUND_OFF",
    "at_round_off",
    "distinct_count",
    "floored",
    "improvement_ci",
    "iqm",
    "performance_profile",
    "probability_of_improvement",
    "ratio_ci",
    "stratified_interval",
    "summarize_errors",
]

ROUND_OFF = 1e-12
"""The error floor: a terminal error below it is floating-point round-off, not a controller's error.

The envs' states are of order 1 and float64's epsilon is 2.2e-16, so an exact controller ends a
few hundred ulps from its target at most, ~1e-14; 1e-12 leaves two orders of margin, and every
error a controller leaves by its design (a model error, noise) is above 1e-10 here. Tables show
such an error as "at round-off" and give no ratio against it; the comparisons of
:mod:`chainedform.evaluation.scores` count it as :data:`ROUND_OFF` (:func:`floored`), so two
policies at round-off tie.
"""


def at_round_off(error: float) -> bool:
    """Whether ``error`` is below :data:`ROUND_OFF`."""
    return error < ROUND_OFF


def floored(values: ArrayLike) -> NDArray[np.float64]:
    """``max(e, ROUND_OFF)`` of each error: every error at round-off counted as :data:`ROUND_OFF`."""
    return np.maximum(np.asarray(values, dtype=np.float64), ROUND_OFF)


def distinct_count(values: ArrayLike) -> int:
    """How many distinct values ``values`` holds, compared exactly (as floats).

    An episode repeated ``n`` times gives 1: its interval would be ``[v, v]``, a width of zero that
    says nothing about the spread of the policy's error, only that the episodes do not differ.
    """
    return int(np.unique(_sample("values", values)).size)


MIN_EPISODES = 10
"""Fewest episodes a confidence interval is computed from.

With ``n`` episodes the widest distribution-free interval of the median, ``[x_(1), x_(n)]``,
covers it with probability ``1 − 2^(1−n)``: below 6 episodes no interval drawn from the data
reaches 95 % at all, and the percentile bootstrap, narrower than the range, undercovers even
more. At 10 episodes the exact order-statistic interval ``[x_(2), x_(9)]`` covers 97.9 %, and the
IQM averages 6 values (2 trimmed at each end) instead of degenerating into a plain mean.
"""

MAX_EPISODES = 100_000
"""The most held-out episodes of one evaluation (a benchmark's cell, a sweep's trial, ``evaluate``, ``compare``)."""

N_RESAMPLES = 10_000
"""Default bootstrap resamples: the Monte-Carlo error of a 2.5 % percentile is then ≈ 0.16 % in
probability, well below the sampling error of 100 episodes, at ≈ 0.1 s per summary."""

_BATCH_ELEMENTS = 2**22
"""Resampled values held in memory at once (32 MiB of float64), whatever the sample size."""

# scipy.stats is imported where it is used: it costs every command that imports this module 1-2 s


@functools.cache
def _rng_keyword() -> str:
    """The bootstrap's keyword of the Generator: ``rng`` from scipy 1.15, ``random_state`` before."""
    from scipy import stats

    return "rng" if "rng" in inspect.signature(stats.bootstrap).parameters else "random_state"


def _sample(name: str, values: ArrayLike) -> NDArray[np.float64]:
    try:
        v = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a 1-D sequence of finite numbers, got {values!r}") from None
    if v.ndim != 1:
        raise ValueError(f"{name} must be a 1-D sequence of finite numbers, got shape {v.shape}")
    if v.size == 0:
        raise ValueError(f"{name} must not be empty")
    if not np.all(np.isfinite(v)):
        bad = int(np.count_nonzero(~np.isfinite(v)))
        raise ValueError(f"{name} must be finite, got {bad} non-finite value(s) among {v.size}")
    return v


def _interval_sample(name: str, values: ArrayLike) -> NDArray[np.float64]:
    v = _sample(name, values)
    if v.size < MIN_EPISODES:
        raise ValueError(f"episodes must be at least {MIN_EPISODES} for a confidence interval, got {v.size} ({name})")
    return v


def _bootstrap_options(confidence: Any, n_resamples: Any, seed: Any) -> dict[str, Any]:
    if not (isinstance(confidence, numbers.Real) and not isinstance(confidence, bool) and 0 < float(confidence) < 1):
        raise ValueError(f"confidence must be a number in (0, 1), got {plain(confidence)}")
    if not (isinstance(n_resamples, numbers.Integral) and not isinstance(n_resamples, bool) and int(n_resamples) >= 1):
        raise ValueError(f"n_resamples must be an integer >= 1, got {plain(n_resamples)}")
    if not (isinstance(seed, numbers.Integral) and not isinstance(seed, bool) and int(seed) >= 0):
        raise ValueError(f"seed must be an integer >= 0, got {plain(seed)}")
    return {
        "confidence_level": float(confidence),
        "n_resamples": int(n_resamples),
        _rng_keyword(): np.random.default_rng(int(seed)),
    }


def _iqm(x: NDArray[np.float64], axis: int = -1) -> NDArray[np.float64]:
    from scipy import stats

    return np.asarray(stats.trim_mean(x, 0.25, axis=axis))


def _median(x: NDArray[np.float64], axis: int = -1) -> NDArray[np.float64]:
    return np.asarray(np.median(x, axis=axis))


def _percentile_interval(
    data: tuple[NDArray[np.float64], ...],
    statistic: Callable[..., NDArray[np.float64]],
    options: dict[str, Any],
) -> list[float]:
    from scipy import stats

    n = max(x.size for x in data)
    if len(data) > 4:  # many strata (scenarios, say): bound the resampled values held at once by their total
        n = sum(x.size for x in data)
    res = stats.bootstrap(
        data,
        statistic,
        method="percentile",
        vectorized=True,
        paired=False,
        batch=max(1, _BATCH_ELEMENTS // n),
        **options,
    )
    return [float(res.confidence_interval.low), float(res.confidence_interval.high)]


def iqm(values: ArrayLike) -> float:
    """The interquartile mean: the mean of the middle 50 % of ``values``.

    As rliable and ``scipy.stats.trim_mean(values, 0.25)``: ``⌊n/4⌋`` values are trimmed from each
    end (none for ``n < 4``, where the IQM is the mean).

    Args:
        values: a 1-D sample of finite numbers, not empty.

    Returns:
        The IQM; exactly ``v`` if every value is ``v``.

    Raises:
        ValueError: ``values`` is empty, not 1-D, or not finite.
    """
    v = _sample("values", values)
    if v.min() == v.max():
        # the mean of n copies of v is not always v in floating point (3 × 0.1 / 3 ≠ 0.1)
        return float(v[0])
    return float(_iqm(v))


def summarize_errors(
    values: ArrayLike,
    *,
    confidence: float = 0.95,
    n_resamples: int = N_RESAMPLES,
    seed: int = 0,
) -> dict[str, Any]:
    """Point estimates of an error sample and percentile-bootstrap intervals of its median and IQM.

    Args:
        values: one error per episode, at least :data:`MIN_EPISODES` finite numbers.
        confidence: the confidence level of both intervals; the keys stay ``ci95_*`` (the schema
            of a benchmark result), so change it only knowingly.
        n_resamples: bootstrap resamples.
        seed: seeds the resampling; the same seed gives the same intervals.

    Returns:
        ``{"median", "iqm", "mean", "p95", "max": float, "ci95_median", "ci95_iqm": [lo, hi]}``
        and ``"distinct"`` (:func:`distinct_count`), plain Python numbers, JSON-ready. If every
        value is ``v``, every float entry is ``v``.

    Raises:
        ValueError: fewer than :data:`MIN_EPISODES` values, a non-finite value, or an invalid
            ``confidence``, ``n_resamples`` or ``seed``.
    """
    v = _interval_sample("values", values)
    options = _bootstrap_options(confidence, n_resamples, seed)
    if v.min() == v.max():
        c = float(v[0])
        point = dict.fromkeys(("median", "iqm", "mean", "p95", "max"), c)
        return {**point, "ci95_median": [c, c], "ci95_iqm": [c, c], "distinct": 1}
    return {
        "median": float(np.median(v)),
        "iqm": float(_iqm(v)),
        "mean": float(np.mean(v)),
        "p95": float(np.percentile(v, 95)),
        "max": float(np.max(v)),
        "ci95_median": _percentile_interval((v,), _median, options),
        "ci95_iqm": _percentile_interval((v,), _iqm, options),
        "distinct": distinct_count(v),
    }


def ratio_ci(
    base_values: ArrayLike,
    other_values: ArrayLike,
    *,
    confidence: float = 0.95,
    n_resamples: int = N_RESAMPLES,
    seed: int = 0,
) -> dict[str, Any]:
    """The ratio of medians ``median(base) / median(other)`` with a percentile-bootstrap interval.

    "``other`` cuts ``base``'s median error ``ratio``× (CI lo–hi)". The two samples are resampled
    independently (``paired=False``): they are different policies' episodes, and their sizes may
    differ.

    Args:
        base_values: the reference policy's errors, at least :data:`MIN_EPISODES` finite numbers.
        other_values: the compared policy's errors, at least :data:`MIN_EPISODES` finite numbers,
            all > 0: a resampled median is one of the sample's values, so this is exactly what keeps
            every resampled denominator positive.
        confidence: the confidence level of the interval.
        n_resamples: bootstrap resamples.
        seed: seeds the resampling; the same seed gives the same interval.

    Returns:
        ``{"ratio": float, "ci95": [lo, hi]}``, plain Python floats, JSON-ready; ``[r, r]`` if both
        samples are constant.

    Raises:
        ValueError: too few or non-finite values, a value of ``other_values`` ≤ 0, or an invalid
            ``confidence``, ``n_resamples`` or ``seed``.
    """
    b = _interval_sample("base_values", base_values)
    o = _interval_sample("other_values", other_values)
    if o.min() <= 0:
        raise ValueError(f"other_values must all be > 0 (the denominator of the ratio), got min {plain(o.min())}")
    options = _bootstrap_options(confidence, n_resamples, seed)
    ratio = float(np.median(b) / np.median(o))
    if b.min() == b.max() and o.min() == o.max():
        return {"ratio": ratio, "ci95": [ratio, ratio]}

    def statistic(x: NDArray[np.float64], y: NDArray[np.float64], axis: int = -1) -> NDArray[np.float64]:
        return _median(x, axis) / _median(y, axis)

    return {"ratio": ratio, "ci95": _percentile_interval((b, o), statistic, options)}


def stratified_interval(
    strata: Sequence[ArrayLike],
    statistic: Callable[..., NDArray[np.float64]],
    *,
    confidence: float = 0.95,
    n_resamples: int = N_RESAMPLES,
    seed: int = 0,
) -> list[float]:
    """A percentile-bootstrap interval of ``statistic(*strata)``, each stratum resampled on its own.

    The stratified bootstrap: every resample draws, with replacement, as many values from each
    stratum as it has (the episodes of one training seed, say), never mixing two strata, and
    evaluates ``statistic`` on the resampled strata. :func:`ratio_ci` is the two-stratum case of
    the ratio of medians.

    Args:
        strata: the samples, one per stratum, each at least :data:`MIN_EPISODES` finite numbers.
        statistic: ``statistic(*samples, axis=-1)``, vectorised over a leading batch axis (scipy's
            convention): each sample has shape ``(..., n_i)``.
        confidence: the confidence level.
        n_resamples: bootstrap resamples.
        seed: seeds the resampling; the same seed gives the same interval.

    Returns:
        ``[lo, hi]``, plain Python floats; ``[s, s]`` without resampling when every stratum is
        constant (``s`` the statistic of the data).

    Raises:
        ValueError: no stratum, too few or non-finite values in one, or an invalid ``confidence``,
            ``n_resamples`` or ``seed``.
    """
    if len(strata) == 0:
        raise ValueError("strata must hold at least one sample")
    data = tuple(_interval_sample(f"strata[{i}]", s) for i, s in enumerate(strata))
    options = _bootstrap_options(confidence, n_resamples, seed)
    if all(x.min() == x.max() for x in data):
        s = float(statistic(*data, axis=-1))
        return [s, s]
    return _percentile_interval(data, statistic, options)


def performance_profile(
    scores_by_policy: Mapping[str, ArrayLike],
    thresholds: ArrayLike,
) -> dict[str, list[float]]:
    """The performance profile of rliable: the fraction of runs whose score exceeds τ.

    ``P(τ) = #{i : s_i > τ} / n`` for each threshold τ, a non-increasing step function of τ. The
    scores are higher-is-better (the normalised scores of :mod:`chainedform.evaluation.scores`).

    Args:
        scores_by_policy: each policy's scores, one per episode (finite, not empty).
        thresholds: the τ at which the profile is evaluated (finite, not empty), any order.

    Returns:
        For each policy, ``P(τ)`` at each threshold, in the order of ``thresholds``.

    Raises:
        ValueError: no policy, or an empty or non-finite sample or ``thresholds``.
    """
    if not scores_by_policy:
        raise ValueError("scores_by_policy must name at least one policy")
    tau = _sample("thresholds", thresholds)
    profile = {}
    for name, values in scores_by_policy.items():
        x = np.sort(_sample(f"scores_by_policy[{name!r}]", values))
        profile[name] = ((x.size - np.searchsorted(x, tau, side="right")) / x.size).tolist()
    return profile


def _improvement(x: NDArray[np.float64], y: NDArray[np.float64], axis: int = -1) -> NDArray[np.float64]:
    """``P(X < Y) + P(X = Y) / 2`` of the samples along ``axis``, by midranks (the Mann-Whitney U)."""
    from scipy import stats

    x, y = np.moveaxis(x, axis, -1), np.moveaxis(y, axis, -1)
    n, m = x.shape[-1], y.shape[-1]
    ranks = stats.rankdata(np.concatenate([x, y], axis=-1), axis=-1)
    u = ranks[..., n:].sum(axis=-1) - m * (m + 1) / 2  # pairs with y above x, ties counted 1/2
    return np.asarray(u / (n * m))


def probability_of_improvement(x: ArrayLike, y: ArrayLike) -> float:
    """The probability of improvement of rliable, on errors: ``P(X < Y)``, ties counted 1/2.

    ``(1 / (n m)) Σ_i Σ_j [1(x_i < y_j) + ½ 1(x_i = y_j)]``: the probability that an episode of
    ``X`` ends with a lower error than an episode of ``Y`` (rliable's ``P(X > Y)`` on the scores
    ``−error``, the Mann-Whitney U divided by ``n m``). 0.5: neither is better.

    Args:
        x: the errors of ``X``, one per episode (finite, not empty).
        y: the errors of ``Y``.

    Returns:
        The probability, in [0, 1].

    Raises:
        ValueError: an empty or non-finite sample.
    """
    return float(_improvement(_sample("x", x), _sample("y", y)))


def improvement_ci(
    x: ArrayLike,
    y: ArrayLike,
    *,
    confidence: float = 0.95,
    n_resamples: int = N_RESAMPLES,
    seed: int = 0,
) -> dict[str, Any]:
    """:func:`probability_of_improvement` with its stratified percentile-bootstrap interval.

    As rliable's: ``x``'s and ``y``'s episodes resampled each on their own (:func:`stratified_interval`).

    Args:
        x: the errors of ``X``, at least :data:`MIN_EPISODES` finite numbers.
        y: the errors of ``Y``, at least :data:`MIN_EPISODES` finite numbers.
        confidence: the confidence level.
        n_resamples: bootstrap resamples.
        seed: seeds the resampling; the same seed gives the same interval.

    Returns:
        ``{"probability": float, "ci95": [lo, hi]}``, JSON-ready.

    Raises:
        ValueError: too few or non-finite values, or an invalid ``confidence``, ``n_resamples`` or ``seed``.
    """
    a, b = _interval_sample("x", x), _interval_sample("y", y)
    interval = stratified_interval([a, b], _improvement, confidence=confidence, n_resamples=n_resamples, seed=seed)
    return {"probability": probability_of_improvement(a, b), "ci95": interval}
