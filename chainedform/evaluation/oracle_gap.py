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
from chainedform.evaluation.scores import BASE, MIN_GAP, log_share
from chainedform.evaluation.scores import BOUND as ORACLE
from chainedform.evaluation.statistics import ROUND_OFF, ratio_ci, stratified_interval

__all__ = ["gap_table", "oracle_gap", "run_oracle_gap"]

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
        errors = {}
        for p in [*pols, *(residuals or {}).get(s, ())]:
            eps = evaluate_episodes(env_id, p, s, episodes, seed, progress_bar=False)
            errors[p] = [e["terminal_position_error"] for e in eps]
        row = {"median": {p: float(np.median(v)) for p, v in errors.items()}, **oracle_gap(errors)}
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
