"""The residual for the whole family of plants, against the model-based policies, on ``family`` and each member.

    python experiments/family_residual.py --runs runs/family/s0 runs/family/s1 runs/family/s2
        [--episodes 100] [--validation 30] [--out results/reference/family_residual]

The runs are ``chainedform train --env Manipulator-v0 --scenario family --algo ars --base BASE --config
experiments/family.yaml --seed S --out runs/family/sS`` (``experiments/family.yaml`` names the bases tried).
Each run's ``best_model.zip`` (selected on its validation episodes, seeds 5000 + j) and every model-based
policy are scored on the same ``--episodes`` held-out episodes (seeds 10000 + j) of ``family`` and of each
member scenario alone (:data:`SCENARIOS`). The model-based policies are those of :data:`POLICIES`, and
``tvlqr`` with its weights chosen on ``family``'s ``--validation`` episodes (``tvlqr-family``: on ``family``
it is ``tvlqr-tuned``, whose weights for ``family`` these are; on a member it is the policy that knows
only that the plant is one of the family). Per scenario and policy: the median terminal position error
with its 95 % bootstrap interval and the success rate; per run, the ratio of the best non-oracle
model-based policy's median to the run's (its 95 % interval) and whether the run's success rate is not
below that policy's. The bar: ratio ≥ 2 with the interval above 1 and success not lower, on ``family``
and on one of ``delay``, ``deadzone``, ``drift``, for every run. Writes ``family_residual.json``,
``family_residual.md`` and ``family_curves.png`` (every run's validation curve) into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

ENV = "chainedform/Manipulator-v0"
SCENARIOS = ("family", "mismatch", "damping", "actuator", "delay", "deadzone", "drift")
"""``family`` and each of its members alone (their default magnitudes)."""
POLICIES = ("replan", "tvlqr", "tvlqr-tuned", "tvlqr-observer", "tvlqr-kalman", "tvlqr-adaptive", "tvlqr-oracle")
"""The model-based policies scored beside the residual (``tvlqr-family`` is added: see the module's doc)."""
ORACLE = "tvlqr-oracle"
UNSTRUCTURED = ("delay", "deadzone", "drift")
"""The members without a named structure, one of which the bar asks for."""
BAR = 2.0


def family_weights(validation: int, episodes: int, rs: list[float], qfs: list[float]) -> str:
    """``tvlqr``'s weights with the lowest median terminal error on ``family``'s validation episodes (a spec).

    ``experiments/over_tvlqr.py per-scenario`` on ``family`` (``Q = I``, ``R = r I``, ``Q_f = q_f I``).
    """
    sys.path.insert(0, str(Path(__file__).parent))
    from over_tvlqr import per_scenario

    return str(
        per_scenario("Manipulator-v0", ["family"], rs, qfs, validation, episodes)["scenarios"]["family"]["chosen"]
    )


def curve(run: Path) -> dict[str, Any]:
    """The run's validation curve (``evaluations.npz``): steps, mean return and success per evaluation, the best."""
    with np.load(run / "evaluations.npz") as z:
        steps, ret = z["timesteps"].tolist(), z["results"].mean(axis=1)
        success = z["successes"].mean(axis=1).tolist() if z["successes"].size else None
    best = int(np.argmax(ret))
    return {
        "timesteps": steps,
        "mean_return": ret.tolist(),
        "success_rate": success,
        "best_timesteps": steps[best],
        "best_return": float(ret[best]),
    }


def cell(errors: list[float], success: list[bool]) -> dict[str, Any]:
    """One policy on one scenario: the median error, its interval, the success rate, the errors."""
    from chainedform.evaluation.statistics import summarize_errors

    s = summarize_errors(errors)
    return {
        "median": s["median"],
        "ci95_median": s["ci95_median"],
        "success_rate": float(np.mean(success)),
        "errors": errors,
    }


def score(spec: str, scenario: str, episodes: int) -> dict[str, Any]:
    from chainedform.evaluation.rollout import evaluate_episodes

    eps = evaluate_episodes(ENV, spec, scenario, episodes, progress_bar=False)
    return cell([e["terminal_position_error"] for e in eps], [bool(e["success"]) for e in eps])


def against_best(cells: dict[str, dict[str, Any]], runs: list[str]) -> dict[str, Any]:
    """The best non-oracle model-based policy of one scenario and every run's ratio to it."""
    from chainedform.evaluation.statistics import ratio_ci

    model_based = [p for p in cells if p not in runs and p != ORACLE]
    best = min(model_based, key=lambda p: cells[p]["median"])
    out: dict[str, Any] = {"best_model_based": best, "runs": {}}
    for run in runs:
        r = ratio_ci(cells[best]["errors"], cells[run]["errors"])
        ok = r["ratio"] >= BAR and r["ci95"][0] > 1 and cells[run]["success_rate"] >= cells[best]["success_rate"]
        out["runs"][run] = {"ratio": r["ratio"], "ci95": r["ci95"], "meets_bar": bool(ok)}
    gap = ratio_ci(cells[best]["errors"], cells[ORACLE]["errors"])
    out["oracle_gap_left"] = {"ratio": gap["ratio"], "ci95": gap["ci95"]}  # best model-based / oracle
    return out


def table(result: dict[str, Any]) -> str:
    """Markdown: per scenario and policy the median (interval) and success; per run the ratio to the best."""
    runs = list(result["runs"])
    policies = [*result["policies"], *runs]
    head = ["scenario", *[f"`{p}`" for p in policies]]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s, r in result["scenarios"].items():
        row = [f"`{s}`"]
        for p in policies:
            c = r["cells"][p]
            lo, hi = c["ci95_median"]
            mark = "**" if p == r["best_model_based"] else ""
            row.append(f"{mark}{c['median']:.3g}{mark} [{lo:.3g}, {hi:.3g}] ({100 * c['success_rate']:.0f} %)")
        lines.append("| " + " | ".join(row) + " |")
    head = "| scenario | best model-based | oracle gap left | " + " | ".join(f"ratio, {r}" for r in runs) + " |"
    lines += ["", head, "|" + "---|" * (3 + len(runs))]
    for s, r in result["scenarios"].items():
        ratios = [
            f"{v['ratio']:.2g} [{v['ci95'][0]:.2g}, {v['ci95'][1]:.2g}]{' ✓' if v['meets_bar'] else ''}"
            for v in r["runs"].values()
        ]
        g = r["oracle_gap_left"]
        gap = f"{g['ratio']:.3g}× [{g['ci95'][0]:.3g}, {g['ci95'][1]:.3g}]"
        lines.append(f"| `{s}` | `{r['best_model_based']}` | {gap} | " + " | ".join(ratios) + " |")
    return "\n".join(lines) + "\n"


def plot_curves(result: dict[str, Any], path: Path) -> None:
    """Each run's validation curve: mean return and success rate against the steps (step 0: its base)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ret, succ) = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
    colours: dict[str, Any] = {}
    for name, run in result["runs"].items():
        group = name.rsplit("-s", 1)[0]  # a run's seeds share a colour, and one label
        label = group if group not in colours else None
        colour = colours.setdefault(group, f"C{len(colours)}")
        steps = np.array(run["timesteps"]) / 1e6
        ret.plot(steps, run["mean_return"], color=colour, marker="o", ms=3, label=label)
        if run["success_rate"] is not None:
            succ.plot(steps, np.array(run["success_rate"]) * 100, color=colour, marker="o", ms=3, label=label)
    ret.set(xlabel="training steps [millions]", ylabel="validation return (mean)", title="return (step 0: the base)")
    succ.set(xlabel="training steps [millions]", ylabel="validation success [%]", title="success rate")
    for ax in (ret, succ):
        ax.grid(alpha=0.3)
    ret.legend(title="residual", fontsize=8)
    fig.suptitle("ARS residuals on family: validation curves of every training seed", fontsize=10)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", type=Path, nargs="+", required=True)
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--validation", type=int, default=30)
    p.add_argument("--r", type=float, nargs="+", default=[1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1])
    p.add_argument("--qf", type=float, nargs="+", default=[1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9])
    p.add_argument("--out", type=Path, required=True)
    a = p.parse_args()
    missing = [str(r) for r in a.runs if not (r / "best_model.zip").is_file()]
    if missing:
        p.error(f"--runs: no best_model.zip in {', '.join(missing)}")
    tuned = family_weights(a.validation, a.episodes, a.r, a.qf)
    specs = {**{q: q for q in POLICIES}, "tvlqr-family": tuned}
    specs.update({r.name: f"residual:{r / 'best_model.zip'}" for r in a.runs})
    runs = [r.name for r in a.runs]
    result: dict[str, Any] = {
        "env": ENV,
        "episodes": a.episodes,
        "seed": 10000,
        "tvlqr_family": tuned,
        "policies": [q for q in specs if q not in runs],
        "runs": {r.name: {"folder": str(r), **curve(r)} for r in a.runs},
        "scenarios": {},
    }
    for s in SCENARIOS:
        cells = {name: score(spec, s, a.episodes) for name, spec in specs.items()}
        result["scenarios"][s] = {"cells": cells, **against_best(cells, runs)}
        print(json.dumps({s: {k: v["median"] for k, v in cells.items()}}), flush=True)
    per_run = {
        r: result["scenarios"]["family"]["runs"][r]["meets_bar"]
        and any(result["scenarios"][s]["runs"][r]["meets_bar"] for s in UNSTRUCTURED)
        for r in runs
    }
    result["meets_bar"] = {"runs": per_run, "all": all(per_run.values())}
    result["best_on_validation"] = max(runs, key=lambda r: result["runs"][r]["best_return"])
    a.out.mkdir(parents=True, exist_ok=True)
    for name, text in (
        ("family_residual.json", json.dumps(result, indent=1) + "\n"),
        ("family_residual.md", table(result)),
    ):
        tmp = a.out / (name + ".tmp")
        tmp.write_text(text)
        tmp.replace(a.out / name)
    tmp_png = a.out / "family_curves.tmp.png"
    plot_curves(result, tmp_png)
    tmp_png.replace(a.out / "family_curves.png")
    print(table(result))


if __name__ == "__main__":
    main()
