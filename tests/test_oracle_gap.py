"""The oracle gap and the shares of it closed (theory §8), against their closed forms."""

import numpy as np
import pytest

from chainedform.evaluation.oracle_gap import gap_table, learning_table, oracle_gap, versus_best


def test_share_is_the_log_ratio_of_the_gap_closed():
    rng = np.random.default_rng(0)
    spread = np.exp(rng.normal(0, 0.1, 200))
    errors = {"tvlqr": 1.0 * spread, "tvlqr-oracle": 1e-2 * spread, "half": 1e-1 * spread, "worse": 10 * spread}
    out = oracle_gap(errors)
    assert out["kappa"]["ratio"] == pytest.approx(100, rel=1e-9)
    assert out["share"]["half"]["share"] == pytest.approx(0.5, rel=1e-9)
    assert out["share"]["worse"]["share"] == pytest.approx(-0.5, rel=1e-9)
    lo, hi = out["share"]["half"]["ci95"]
    assert lo < 0.5 < hi and hi - lo < 0.2


def test_no_gap_leaves_the_share_undefined():
    rng = np.random.default_rng(1)
    e = np.exp(rng.normal(0, 1, 50))
    out = oracle_gap({"tvlqr": e, "tvlqr-oracle": e * 1.001, "x": e / 2})
    assert out["share"]["x"] is None


def test_table_names_each_scenarios_best_residual():
    def row(best):
        share = {"tvlqr-adaptive": {"share": 0.9, "ci95": [0.8, 1.0]}}
        if best:
            share[best] = {"share": 0.25, "ci95": [0.1, 0.4]}
        return {"kappa": {"ratio": 10.0, "ci95": [8.0, 12.0]}, "share": share, "best_residual": best}

    result = {"policies": ["tvlqr-adaptive"], "results": {"mismatch": row("residual:agent-a"), "drift": row(None)}}
    lines = gap_table(result).splitlines()
    assert lines[0].endswith("share closed: tvlqr-adaptive | share closed: best residual |")
    assert lines[2] == "| mismatch | 10 [8, 12] | 0.90 [0.80, 1.00] | 0.25 [0.10, 0.40]: `agent-a` |"
    assert lines[3].endswith("| — |")


def test_an_oracle_at_round_off_counts_as_the_floor_and_its_ratio_is_a_bound():
    rng = np.random.default_rng(2)
    spread = np.exp(rng.normal(0, 0.1, 100))
    errors = {"tvlqr": 1e-4 * spread, "tvlqr-oracle": 3e-15 * spread, "x": 1e-8 * spread}
    out = oracle_gap(errors)
    medians = {p: float(np.median(v)) for p, v in errors.items()}
    m = np.median(spread)  # the oracle's 3e-15 m counts as 1e-12: ~ half of 1e-4 .. 1e-12 in log error
    assert out["share"]["x"]["share"] == pytest.approx(np.log(1e4) / np.log(1e-4 * m / 1e-12), rel=1e-12)
    table = gap_table({"policies": ["x"], "results": {"damping": {**out, "median": medians, "best_residual": None}}})
    row = table.splitlines()[2]
    assert f"≥ {medians['tvlqr'] / 1e-12:.3g} (the oracle at round-off)" in row
    both = {"tvlqr": 3e-15, "tvlqr-oracle": 2e-15, "x": 1.0}
    table = gap_table({"policies": ["x"], "results": {"nominal": {**out, "median": both, "best_residual": None}}})
    assert "| nominal | — (both at round-off) |" in table


def test_versus_best_holds_each_learned_policy_against_the_lowest_model_based_median():
    rng = np.random.default_rng(3)
    errors = {
        "tvlqr": rng.lognormal(-6, 1, 50),
        "tvlqr-oracle": rng.lognormal(-20, 1, 50),
        "tvlqr-tuned": rng.lognormal(-7, 1, 50),
        "tvlqr-adaptive": rng.lognormal(-8, 1, 50),
        "tvlqr-learned": rng.lognormal(-10, 1, 50),
        "residual:agent": rng.lognormal(-7, 1, 50),
    }
    out = versus_best(errors)
    assert out["best"] == "tvlqr-adaptive"
    assert set(out["ratio"]) == {"tvlqr-learned", "residual:agent"}  # the oracle is a bound, not compared
    r = out["ratio"]["tvlqr-learned"]
    assert r["ratio"] == pytest.approx(np.median(errors["tvlqr-adaptive"]) / np.median(errors["tvlqr-learned"]))
    assert r["ci95"][0] < r["ratio"] < r["ci95"][1]
    table = learning_table(
        {
            "results": {
                "family": {
                    **oracle_gap(errors),
                    "median": {p: float(np.median(v)) for p, v in errors.items()},
                    "success": {p: 0.5 for p in errors},
                    "versus": out,
                }
            }
        },
        {"tvlqr-learned": "1 min"},
    )
    rows = table.splitlines()[2:]
    assert [row.split("|")[2].strip() for row in rows] == [
        "`tvlqr-tuned`", "`tvlqr-adaptive` (strongest model-based)", "`tvlqr-learned`", "`agent`"
    ]  # fmt: skip
    assert "1 min" in rows[2] and rows[0].split("|")[6].strip() == ""  # a ratio and a cost for learned rows only


def test_versus_best_gives_no_ratio_against_round_off():
    e = np.full(20, 1e-3)
    out = versus_best({"tvlqr": e, "tvlqr-oracle": e / 10, "tvlqr-adaptive": np.full(20, 1e-14), "tvlqr-learned": e})
    assert out["best"] == "tvlqr-adaptive" and out["ratio"]["tvlqr-learned"] is None
