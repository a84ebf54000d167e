"""rliable's statistics of a benchmark: the normalisation, the IQM, the profiles, the probability of improvement."""

import json

import numpy as np
import pytest
from scipy import stats

from chainedform.evaluation.scores import TAU, benchmark_statistics, normalised_scores, strongest_baseline
from chainedform.evaluation.statistics import ROUND_OFF, probability_of_improvement


def cell(errors) -> dict:
    errors = [float(e) for e in errors]
    return {
        "terminal_position_error": {"median": float(np.median(errors))},
        "per_episode": {"seed": list(range(len(errors))), "terminal_position_error": errors},
    }


def result(**scenarios) -> dict:
    return {"env": "chainedform/ChainedForm-v0", "seed": 0, "episodes": 20, "results": scenarios}


def lognormal(mu: float, seed: int, n: int = 20) -> np.ndarray:
    return np.random.default_rng(seed).lognormal(mu, 0.5, n)


def grid() -> dict:
    return result(
        damping={
            "expert": cell(lognormal(-3, 1)),
            "tvlqr": cell(lognormal(-9, 2)),
            "tvlqr-tuned": cell(lognormal(-10, 3)),
            "tvlqr-oracle": cell(lognormal(-20, 4)),
            "residual:agent": cell(lognormal(-11, 5)),
        },
        mismatch={
            "expert": cell(lognormal(-4, 6)),
            "tvlqr": cell(lognormal(-8, 7)),
            "tvlqr-tuned": cell(lognormal(-7, 8)),
            "tvlqr-oracle": cell(lognormal(-16, 9)),
        },
        nominal={  # both at round-off: no scale, left out of the scores
            "expert": cell([1e-15] * 20),
            "tvlqr": cell([2e-15] * 20),
            "tvlqr-tuned": cell([3e-15] * 20),
            "tvlqr-oracle": cell([1e-15] * 20),
        },
    )


def test_normalised_score_is_zero_at_tvlqr_and_one_at_the_oracle_in_log_error():
    s = normalised_scores([1e-4, 1e-8, 1e-6, 1e-10, 0.0], base_median=1e-4, bound_median=1e-8)
    assert s[:4] == pytest.approx([0.0, 1.0, 0.5, 1.5])
    assert s[4] == pytest.approx((np.log(1e-4) - np.log(ROUND_OFF)) / (np.log(1e-4) - np.log(1e-8)))  # floored
    with pytest.raises(ValueError, match="base_median"):
        normalised_scores([1.0], base_median=1e-15, bound_median=1e-14)


def test_iqm_of_normalised_scores_is_scipys_trim_mean_of_the_pooled_scenarios():
    r = grid()
    out = benchmark_statistics(r)
    normalised = out["normalised"]
    assert normalised["scenarios"] == ["damping", "mismatch"]
    assert normalised["excluded"]["nominal"] == "tvlqr at round-off"
    assert normalised["policies"] == ["expert", "tvlqr", "tvlqr-tuned", "tvlqr-oracle"]  # the agent ran on one only
    for policy in normalised["policies"]:
        pooled = np.concatenate(
            [
                normalised_scores(
                    r["results"][s][policy]["per_episode"]["terminal_position_error"],
                    r["results"][s]["tvlqr"]["terminal_position_error"]["median"],
                    r["results"][s]["tvlqr-oracle"]["terminal_position_error"]["median"],
                )
                for s in ("damping", "mismatch")
            ]
        )
        entry = normalised["iqm"][policy]
        assert entry["iqm"] == pytest.approx(stats.trim_mean(pooled, 0.25), rel=1e-12)
        lo, hi = entry["ci95"]
        assert lo <= entry["iqm"] <= hi
        profile = normalised["profile"]["fraction"][policy]
        assert profile == [float(np.mean(pooled > t)) for t in TAU]
    iqms = {p: normalised["iqm"][p]["iqm"] for p in normalised["policies"]}
    assert iqms["expert"] < iqms["tvlqr"] < iqms["tvlqr-oracle"]
    assert iqms["tvlqr-oracle"] == pytest.approx(1.0, abs=0.15) and iqms["tvlqr"] == pytest.approx(0.0, abs=0.15)
    assert json.loads(json.dumps(out)) == out
    assert benchmark_statistics(r) == out  # seeded: the same figures again


def test_probability_of_improvement_is_against_each_scenarios_strongest_baseline():
    r = grid()
    improvement = benchmark_statistics(r)["improvement"]
    assert improvement["damping"]["baseline"] == "tvlqr-tuned" == strongest_baseline(r["results"]["damping"])
    assert improvement["mismatch"]["baseline"] == "tvlqr"  # the oracle is lower, but a bound
    agent = improvement["damping"]["policies"]["residual:agent"]
    errors = r["results"]["damping"]
    expected = probability_of_improvement(
        errors["residual:agent"]["per_episode"]["terminal_position_error"],
        errors["tvlqr-tuned"]["per_episode"]["terminal_position_error"],
    )
    assert agent["probability"] == expected and agent["ci95"][0] <= expected <= agent["ci95"][1]
    assert "tvlqr-tuned" not in improvement["damping"]["policies"]
    # at round-off every policy ties: floored, their probabilities are exactly 1/2
    assert improvement["nominal"]["baseline"] == "expert"
    assert improvement["nominal"]["policies"]["tvlqr"] == {"probability": 0.5, "ci95": [0.5, 0.5]}


def test_a_file_without_episodes_has_no_statistics():
    r = grid()
    del r["results"]["mismatch"]["expert"]["per_episode"]
    assert benchmark_statistics(r) is None
