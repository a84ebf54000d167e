from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from scipy import stats

from chainedform.evaluation.statistics import (
    MIN_EPISODES,
    ROUND_OFF,
    distinct_count,
    improvement_ci,
    iqm,
    performance_profile,
    probability_of_improvement,
    ratio_ci,
    summarize_errors,
)

KEYS = {"median", "iqm", "mean", "p95", "max", "ci95_median", "ci95_iqm", "distinct"}


def lognormal(n: int, seed: int = 0, scale: float = 1.0) -> np.ndarray:
    return scale * np.random.default_rng(seed).lognormal(-8.0, 1.0, n)


@pytest.mark.parametrize("n", [1, 3, 4, 7, 10, 101, 1000])
def test_iqm_is_scipy_trim_mean(n):
    x = lognormal(n, seed=n)
    assert iqm(x) == pytest.approx(stats.trim_mean(x, 0.25), rel=1e-14)


@pytest.mark.parametrize(
    "values, expected",
    [
        ([8, 1, 7, 2, 6, 3, 5, 4], 4.5),  # middle 4 of 8: 3, 4, 5, 6
        ([0, 0, 1, 2, 3, 100, 100, 100], 26.5),  # 1, 2, 3, 100
        ([1, 2, 3, 4, 1000], (2 + 3 + 4) / 3),  # ⌊5/4⌋ = 1 trimmed per end
        ([1, 2, 3], 2.0),  # nothing trimmed
    ],
)
def test_iqm_hand_computed(values, expected):
    assert iqm(values) == pytest.approx(expected)


def test_summary_is_json_ready_with_all_keys():
    s = summarize_errors(lognormal(100), n_resamples=500)
    assert set(s) == KEYS
    assert json.loads(json.dumps(s)) == s
    assert all(type(s[k]) is float for k in KEYS - {"ci95_median", "ci95_iqm", "distinct"})
    assert s["distinct"] == 100
    assert all(type(v) is float for k in ("ci95_median", "ci95_iqm") for v in s[k])
    assert s["max"] == pytest.approx(lognormal(100).max())


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("n", [MIN_EPISODES, 37, 100])
def test_interval_contains_point_estimate(n, seed):
    s = summarize_errors(lognormal(n, seed), n_resamples=1000, seed=seed)
    for key in ("median", "iqm"):
        lo, hi = s[f"ci95_{key}"]
        assert lo <= s[key] <= hi
        assert lo < hi


def test_interval_shrinks_with_more_episodes():
    few = summarize_errors(lognormal(20, seed=3), n_resamples=500)
    many = summarize_errors(lognormal(2000, seed=3), n_resamples=500)
    for key in ("ci95_median", "ci95_iqm"):
        assert np.diff(many[key])[0] < 0.4 * np.diff(few[key])[0]


def test_same_seed_same_interval_other_seed_other_interval():
    x = lognormal(50)
    assert summarize_errors(x, seed=7, n_resamples=500) == summarize_errors(x, seed=7, n_resamples=500)
    assert summarize_errors(x, seed=7, n_resamples=500) != summarize_errors(x, seed=8, n_resamples=500)
    assert ratio_ci(2 * x, x, seed=7, n_resamples=500) == ratio_ci(2 * x, x, seed=7, n_resamples=500)


@pytest.mark.parametrize("v", [0.0, 0.1, 3.3e-16])
def test_degenerate_sample_gives_point_interval_without_warning(v):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s = summarize_errors([v] * 20)
        r = ratio_ci([2 * v + 1] * 20, [v + 1] * 12)
    assert s == {
        "median": v,
        "iqm": v,
        "mean": v,
        "p95": v,
        "max": v,
        "ci95_median": [v, v],
        "ci95_iqm": [v, v],
        "distinct": 1,
    }
    assert iqm([v] * 7) == v
    assert r["ci95"] == [r["ratio"], r["ratio"]]


def test_nearly_degenerate_sample_does_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s = summarize_errors([1e-16] * 19 + [2e-16], n_resamples=500)
    assert s["ci95_median"] == [1e-16, 1e-16]


@pytest.mark.parametrize("n", [1, 2, MIN_EPISODES - 1])
def test_too_few_episodes_raise(n):
    with pytest.raises(ValueError, match=rf"^episodes must be at least {MIN_EPISODES} .*got {n} \(values\)$"):
        summarize_errors(lognormal(n))
    with pytest.raises(ValueError, match=rf"^episodes must be at least {MIN_EPISODES} .*got {n} \(other_values\)$"):
        ratio_ci(lognormal(20), lognormal(n))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_values_raise_naming_the_argument(bad):
    x = lognormal(20)
    x[5] = bad
    for call, name in [
        (lambda: summarize_errors(x), "values"),
        (lambda: iqm(x), "values"),
        (lambda: ratio_ci(x, lognormal(20)), "base_values"),
        (lambda: ratio_ci(lognormal(20), x), "other_values"),
        (lambda: performance_profile({"expert": x}, [1.0]), "scores_by_policy\\['expert'\\]"),
        (lambda: performance_profile({"expert": [1.0]}, [1.0, bad]), "thresholds"),
    ]:
        with pytest.raises(ValueError, match=rf"^{name} must be finite"):
            call()


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: iqm([]), "values must not be empty"),
        (lambda: summarize_errors([]), "values must not be empty"),
        (lambda: ratio_ci([], lognormal(20)), "base_values must not be empty"),
        (lambda: iqm([[1.0, 2.0]]), "values must be a 1-D"),
        (lambda: iqm(["a"]), "values must be a 1-D"),
        (lambda: performance_profile({}, [1.0]), "scores_by_policy must name"),
        (lambda: performance_profile({"a": []}, [1.0]), "must not be empty"),
        (lambda: performance_profile({"a": [1.0]}, []), "thresholds must not be empty"),
        (lambda: summarize_errors(lognormal(20), confidence=1.0), "confidence"),
        (lambda: summarize_errors(lognormal(20), confidence=True), "confidence"),
        (lambda: summarize_errors(lognormal(20), n_resamples=10.0), "n_resamples"),
        (lambda: summarize_errors(lognormal(20), n_resamples=0), "n_resamples"),
        (lambda: summarize_errors(lognormal(20), seed=-1), "seed"),
        (lambda: ratio_ci(lognormal(20), np.r_[0.0, lognormal(19)]), "other_values must all be > 0"),
    ],
)
def test_invalid_input_raises(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_ratio_ci_contains_the_ratio_and_clears_one():
    base, other = lognormal(60, seed=1, scale=10.0), lognormal(40, seed=2)
    r = ratio_ci(base, other, n_resamples=2000)
    assert r["ratio"] == pytest.approx(np.median(base) / np.median(other))
    lo, hi = r["ci95"]
    assert 1.0 < lo <= r["ratio"] <= hi
    assert 3.0 < r["ratio"] < 30.0


def test_ratio_ci_of_equal_distributions_covers_one():
    lo, hi = ratio_ci(lognormal(80, seed=4), lognormal(80, seed=5), n_resamples=2000)["ci95"]
    assert lo < 1.0 < hi


def test_performance_profile_hand_count():
    scores = {"expert": [0.3, 0.1, 0.2, 0.4], "residual": [0.05, 0.5, 0.05, 0.05, 0.2]}
    profile = performance_profile(scores, [0.0, 0.05, 0.2, 1.0, 0.1])
    # the fraction of runs whose score is above τ (rliable's definition)
    assert profile == {"expert": [1.0, 1.0, 0.5, 0.0, 0.75], "residual": [1.0, 0.4, 0.2, 0.0, 0.4]}
    assert json.loads(json.dumps(profile)) == profile


@pytest.mark.parametrize(
    "x, y, expected",
    [
        ([1, 2], [1.5, 3], 3 / 4),  # pairs (x, y) with x < y: (1, 1.5), (1, 3), (2, 3)
        ([1, 2], [2, 1], 2 / 4),  # (1, 2) below, (2, 1) above, two ties of ½
        ([5], [1, 2, 3], 0.0),
        ([1, 1, 1], [1], 0.5),  # every pair a tie
        ([0.1, 0.2, 0.3], [0.2, 0.2], (2 + 2 * 0.5 + 0) / 6),  # 0.1 < both, 0.2 ties both, 0.3 above both
    ],
)
def test_probability_of_improvement_is_the_hand_count(x, y, expected):
    assert probability_of_improvement(x, y) == pytest.approx(expected, abs=1e-15)


def test_probability_of_improvement_equals_the_pairwise_count_and_its_interval_holds_it():
    rng = np.random.default_rng(3)
    x, y = rng.lognormal(-10, 1, 60).round(5), rng.lognormal(-8.5, 1, 40).round(5)  # rounded: ties occur
    pairs = (x[:, None] < y[None, :]) + 0.5 * (x[:, None] == y[None, :])
    assert probability_of_improvement(x, y) == pytest.approx(pairs.mean(), abs=1e-14)
    r = improvement_ci(x, y, n_resamples=2000, seed=1)
    lo, hi = r["ci95"]
    assert r["probability"] == pytest.approx(pairs.mean(), abs=1e-14) and lo < r["probability"] < hi
    assert 0.5 < lo  # x's errors are clearly lower
    assert improvement_ci(x, y, n_resamples=2000, seed=1) == r  # same seed, same interval


def test_improvement_interval_agrees_with_a_direct_stratified_resampling():
    rng = np.random.default_rng(4)
    x, y = rng.normal(0, 1, 30), rng.normal(0.5, 1, 25)
    lo, hi = improvement_ci(x, y, n_resamples=20_000, seed=2)["ci95"]
    draws = np.random.default_rng(9)
    direct = []
    for _ in range(4000):
        a, b = draws.choice(x, x.size), draws.choice(y, y.size)
        direct.append(((a[:, None] < b[None, :]) + 0.5 * (a[:, None] == b[None, :])).mean())
    assert lo == pytest.approx(np.percentile(direct, 2.5), abs=0.02)
    assert hi == pytest.approx(np.percentile(direct, 97.5), abs=0.02)


def test_distinct_count_is_exact():
    assert distinct_count([1.0] * 100) == 1
    assert distinct_count([1.0, 1.0 + 2.2e-16, 1.0]) == 2  # one ulp apart: distinct
    assert distinct_count([0.1 + 0.2, 0.3]) == 2
    assert summarize_errors([2e-5] * 50 + [3e-5] * 50, n_resamples=200)["distinct"] == 2


def test_round_off_floor_is_far_below_every_designed_error():
    assert 1e-15 < ROUND_OFF <= 1e-12
