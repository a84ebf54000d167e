"""The oracle gap per scenario and the share of it a policy closes (theory §8), with bootstrap intervals.

``κ = e(tvlqr) / e(tvlqr-oracle)`` (median terminal position errors) is how much of a scenario's
error is information the controller lacks; a policy ``X`` closes the share
``log(e(tvlqr) / e(X)) / log κ`` of it (1: all of it, 0: none, < 0: worse than ``tvlqr``), every
median floored at round-off (:func:`~chainedform.evaluation.scores.log_share`: where the oracle
ends at round-off, the share does not depend on how many ulps it is off). The
intervals are percentile-bootstrap ones, each policy's episodes resampled on their own
(:func:`~chainedform.evaluation.statistics.stratified_interval`). Where ``κ`` or its interval's
lower end is below :data:`NO_GAP` there is no gap to close and the share is not defined (None).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from chainedform.evaluation.rollout import EVAL_SEED, evaluate_episodes
from chainedform.evaluation.scores import BASE, MIN_GAP, MODEL_BASED, log_share
from chainedform.evaluation.scores import BOUND as ORACLE
from chainedform.evaluation.statistics import ROUND_OFF, ratio_ci, stratified_interval

__all__ = ["gap_table", "learning_table", "oracle_gap", "run_oracle_gap", "versus_best"]

NO_GAP = MIN_GAP
"""Below this ``κ`` (or its interval's lower end) there is no gap: the oracle is ``tvlqr`` to round-off (a
delay, a dead zone: nothing it can use) or within the episodes' spread, and a share of it means nothing."""


def _share(base: NDArray[np.float64], oracle: NDArray[np.float64], x: NDArray[np.float64], axis: int = -1) -> Any:
    return log_share(np.median(base, axis=axis), np.median(oracle, axis=axis), np.median(x, axis=axis))


def oracle_gap(errors: Mapping[str, Sequence[float]], seed: int = 0) -> dict[str, Any]:
    """``κ`` and each other policy's share of it, from the terminal position errors per policy.

    Args:
        errors: policy -> its episodes' errors; holds :data:`BASE` and :data:`ORACLE`.
        seed: seeds the bootstrap.

    Returns:
        ``{"kappa": {"ratio", "ci95"}, "share": {POLICY: {"share", "ci95"} or None}}``.
    """
    base, oracle = np.asarray(errors[BASE], float), np.asarray(errors[ORACLE], float)
    kappa = ratio_ci(base, oracle, seed=seed)
    shares: dict[str, Any] = {}
    for name, values in errors.items():
        if name in (BASE, ORACLE):
            continue
        x = np.asarray(values, float)
        if kappa["ci95"][0] <= NO_GAP or kappa["ratio"] <= NO_GAP:
            shares[name] = None
            continue
        shares[name] = {
            "share": float(_share(base, oracle, x)),
            "ci95": stratified_interval([base, oracle, x], _share, seed=seed),
        }
    return {"kappa": kappa, "share": shares}


def versus_best(errors: Mapping[str, Sequence[float]], seed: int = 0) -> dict[str, Any]:
    """Each learned policy against the strongest model-based one of the scenario, from the errors per policy.

    The strongest is the policy of :data:`~chainedform.evaluation.scores.MODEL_BASED` among ``errors``
    with the lowest median (the oracle is a bound, not one of them); every other policy but the
    oracle is a learned one (a residual agent, ``tvlqr-learned``) and gets the ratio of medians
    ``e(best) / e(X)`` with its bootstrap interval (:func:`~chainedform.evaluation.statistics.ratio_ci`):
    above 1, ``X`` ends below the best model-based policy. No ratio (None) where the best ends at
    round-off.

    Returns:
        ``{"best": NAME or None, "ratio": {LEARNED: {"ratio", "ci95"} or None}}``.
    """
    model_based = [p for p in errors if p in MODEL_BASED]
    best = min(model_based, key=lambda p: float(np.median(errors[p]))) if model_based else None
    learned = [p for p in errors if p not in MODEL_BASED and p != ORACLE]
    ratios: dict[str, Any] = {}
    for name in learned:
        if best is None or float(np.median(errors[best])) < ROUND_OFF:
            ratios[name] = None
            continue
        floor = np.maximum(np.asarray(errors[name], float), ROUND_OFF)  # a ratio against round-off means nothing
        ratios[name] = ratio_ci(np.asarray(errors[best], float), floor, seed=seed)
    return {"best": best, "ratio": ratios}


def run_oracle_gap(
    env_id: str,
    scenarios: Sequence[str],
    policies: Sequence[str],
    episodes: int = 100,
    seed: int = EVAL_SEED,
    residuals: Mapping[str, Sequence[str]] | None = None,
) -> dict[str, Any]:
    """:func:`oracle_gap` of every scenario, on the benchmark's held-out episodes (episode ``j``: ``seed + j``).

    Args:
        env_id: the env.
        scenarios: the scenarios.
        policies: the policies whose share is reported on every scenario (:data:`BASE` and
            :data:`ORACLE` are always run).
        episodes: held-out episodes per cell.
        seed: the first one's seed.
        residuals: scenario -> the trained agents to score there (``residual:NAME`` specs); the one
            with the lowest median is the scenario's ``best_residual``, its share reported too.
    """
    pols = [BASE, ORACLE, *[p for p in policies if p not in (BASE, ORACLE)]]
    out: dict[str, Any] = {}
    for s in scenarios:
        errors, success = {}, {}
        for p in [*pols, *(residuals or {}).get(s, ())]:
            eps = evaluate_episodes(env_id, p, s, episodes, seed, progress_bar=False)
            errors[p] = [e["terminal_position_error"] for e in eps]
            success[p] = float(np.mean([bool(e["success"]) for e in eps]))
        row = {
            "median": {p: float(np.median(v)) for p, v in errors.items()},
            "success": success,
            **oracle_gap(errors),
            "versus": versus_best(errors),
        }
        trained = [p for p in errors if p not in pols]
        row["best_residual"] = min(trained, key=lambda p: row["median"][p]) if trained else None
        out[s] = row
    return {"env": env_id, "seed": seed, "episodes": episodes, "policies": pols[2:], "results": out}


def _share_cell(v: Mapping[str, Any] | None) -> str:
    return "— (no gap)" if v is None else f"{v['share']:.2f} [{v['ci95'][0]:.2f}, {v['ci95'][1]:.2f}]"


def gap_table(result: Mapping[str, Any]) -> str:
    """The results of :func:`run_oracle_gap` as a Markdown table: ``κ`` and the shares, with their 95 % intervals.

    Where the oracle's median is at round-off, ``κ`` is given as its lower bound ``e(tvlqr) / 1e-12``;
    where ``tvlqr``'s is, not at all.
    """
    rows = result["results"]
    others = result.get("policies") or [p for p in next(iter(rows.values()))["share"] if not p.startswith("residual:")]
    trained = any(r.get("best_residual") for r in rows.values())
    head = ["scenario", "κ = e(tvlqr)/e(oracle)", *[f"share closed: {p}" for p in others]]
    head += ["share closed: best residual"] if trained else []
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s, r in rows.items():
        k, medians = r["kappa"], r.get("median", {})
        if medians.get(BASE, 1.0) < ROUND_OFF:  # no ratio against round-off
            cells = [s, "— (both at round-off)" if medians.get(ORACLE, 1.0) < ROUND_OFF else "— (tvlqr at round-off)"]
        elif medians.get(ORACLE, 1.0) < ROUND_OFF:  # only its lower bound
            cells = [s, f"≥ {medians[BASE] / ROUND_OFF:.3g} (the oracle at round-off)"]
        else:
            cells = [s, f"{k['ratio']:.3g} [{k['ci95'][0]:.3g}, {k['ci95'][1]:.3g}]"]
        cells += [_share_cell(r["share"][p]) for p in others]
        if trained:
            best = r.get("best_residual")
            cells.append("—" if best is None else f"{_share_cell(r['share'][best])}: `{best.partition(':')[2]}`")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _ratio_cell(v: Mapping[str, Any] | None) -> str:
    return "—" if v is None else f"{v['ratio']:.3g} [{v['ci95'][0]:.3g}, {v['ci95'][1]:.3g}]"


def learning_table(result: Mapping[str, Any], costs: Mapping[str, str] | None = None) -> str:
    """Where learning adds, as a Markdown table: one row per scenario and policy.

    Every policy's share of the scenario's oracle gap, and each learned one against the strongest
    model-based policy of the scenario (:func:`versus_best`), with the success rates.

    Args:
        result: :func:`run_oracle_gap`'s, run with the learned policies among its policies or residuals.
        costs: policy -> its training cost as a cell (e.g. ``"3 × 9 min"``); model-based policies cost nothing.
    """
    head = ["scenario: κ", "policy", "median", "success", "share of the gap closed", "e(strongest) / e(X)", "training"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s, r in result["results"].items():
        medians, success = r.get("median", {}), r.get("success", {})
        k = r["kappa"]
        if medians.get(ORACLE, 1.0) < ROUND_OFF <= medians.get(BASE, 0.0):
            gap = f"≥ {medians[BASE] / ROUND_OFF:.3g}"
        elif medians.get(BASE, 1.0) < ROUND_OFF:
            gap = "— (at round-off)"
        else:
            gap = f"{k['ratio']:.3g}"
        versus = r.get("versus", {"best": None, "ratio": {}})
        first = True
        for p in [q for q in medians if q not in (BASE, ORACLE)]:
            name = f"`{p.partition(':')[2] if p.startswith('residual:') else p}`"
            if p == versus["best"]:
                name += " (strongest model-based)"
            learned = p in versus["ratio"]
            cells = [
                f"`{s}`: {gap}" if first else "",
                name,
                f"{medians[p]:.3g}" if medians[p] >= ROUND_OFF else "at round-off",
                f"{100 * success[p]:.0f} %" if p in success else "—",
                _share_cell(r["share"].get(p)),
                _ratio_cell(versus["ratio"].get(p)) if learned else "",
                (costs or {}).get(p, "—") if learned else "",
            ]
            first = False
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
